"""Discrete controllers: a :class:`Controller` is a causal discrete block diagram at sample
time ``Ts`` [s], built in Python from :class:`Block` objects (``hydroflex.components.control``)
and compiled into one CasADi SX function ``step(xd, u, p, t) -> (xd_next, y, signals)``
(discrete states ``xd``, measurements ``u``, tunable parameters ``p`` by dotted path, sample
time ``t``; commands ``y`` and every recorded signal).  The closed loop with a plant is
:func:`hydroflex.discrete.simulate_closed_loop`; the module docstring there shows one.
"""
from __future__ import annotations


import casadi as ca
import numpy as np
import xarray as xr

from .core import ModelError, check_number
from .integrate import call_dense

__all__ = ["Block", "Controller", "Scope"]


class Block:
    """A discrete block. Subclasses implement ``build(b, *u) -> y``.

    ``b`` is a :class:`Scope`: ``b.param(name, value)`` makes a tunable parameter,
    ``x = b.state(name, x0, steady=expr)`` a discrete state (its value at this sample; with
    ``steady`` it starts at that expression of the first inputs instead of ``x0``),
    ``b.update(x, expr)`` its value at the next sample, ``b.signal(name, expr)`` records an
    internal signal, ``b.Ts`` is the sample time [s] and ``b.t`` the sample time instant.
    ``u`` are SX expressions; ``y`` is one SX expression or a dict of them.
    """

    def build(self, b, *u):
        raise NotImplementedError

    @staticmethod
    def _init(init):
        if not (init == "steady" or isinstance(init, (int, float))):
            raise ModelError(f"init must be 'steady' or a number, not {init!r}")
        return init


class Scope:
    """What a block sees while it builds: names are prefixed with the block's name."""

    def __init__(self, ctrl: "Controller", prefix: str):
        self.ctrl, self.prefix = ctrl, prefix

    def _path(self, name):
        return f"{self.prefix}.{name}" if self.prefix else name

    @property
    def Ts(self) -> float:
        return self.ctrl.Ts

    @property
    def t(self):
        return self.ctrl._t

    @property
    def first(self):
        """1 at the first sample, 0 afterwards."""
        return self.ctrl._first

    def param(self, name, value, unit="1", doc="", min=None, max=None):
        """A tunable parameter (a number) or an expression passed through unchanged."""
        if isinstance(value, (ca.SX, ca.MX)):
            return value
        return self.ctrl._new_param(self._path(name), value, unit, doc, min, max)

    def state(self, name, x0=0.0, steady=None, unit="1", doc=""):
        """A discrete state; returns its value at this sample."""
        return self.ctrl._new_state(self._path(name), x0, steady, unit, doc)

    def update(self, x, expr):
        self.ctrl._set_next(x, expr)

    def signal(self, name, expr, unit="1", doc=""):
        return self.ctrl.signal(self._path(name), expr, unit, doc)

    def add(self, name, block, *u):
        """A sub-block named ``<this block>.<name>``."""
        return self.ctrl.add(self._path(name), block, *u)


def _as_sx(v, where):
    if isinstance(v, (int, float, np.floating, np.integer)):
        return ca.SX(float(v))
    if isinstance(v, ca.SX) and v.is_scalar():
        return v
    raise ModelError(f"{where}: expected a scalar SX expression or a number, got "
                     f"{type(v).__name__}")


class Controller:
    """A discrete controller at sample time ``Ts`` [s] (see the module docstring).

    ``input``, ``param``, ``add``, ``signal``, ``output`` and ``state_machine``-like blocks
    build the diagram in evaluation order; ``function()`` compiles it (cached until the
    diagram changes). Parameter values change per run without rebuilding.
    """

    def __init__(self, name: str, Ts: float = 0.02):
        if not name.isidentifier():
            raise ModelError(f"controller name {name!r} must be an identifier")
        self.name = name
        self.Ts = check_number(f"controller {name}: Ts", Ts, 1e-9, None)
        self.inputs: list[dict] = []      # {name, sym, unit, doc, default}
        self.params: list[dict] = []      # {path, sym, value, unit, doc, min, max}
        self.states: list[dict] = []      # {path, sym, x0, unit, doc, next}
        self.signals: list[dict] = []     # {name, expr, unit, doc, kind}
        self.outputs: list[str] = []
        self._names: set[str] = set()
        self._t = ca.SX.sym(f"{name}.t")
        self._version, self._built = 0, None
        self._first = self._new_state("_first", 1.0, None, "1", "1 at the first sample")
        self._set_next(self._first, ca.SX(0.0))

    @property
    def time(self):
        """The sample instant t_k [s] as an SX symbol (for time-dependent logic)."""
        return self._t

    # ------------------------------------------------------------------ building
    def _claim(self, kind, name):
        if (kind, name) in self._names:
            raise ModelError(f"controller {self.name}: {kind} {name!r} is defined twice")
        self._names.add((kind, name))
        self._version += 1

    def _new_param(self, path, value, unit, doc, lo, hi):
        self._claim("parameter", path)
        value = check_number(f"controller {self.name}: parameter {path}", value, lo, hi,
                             infinite=True)     # an output limit may be +-inf (no limit)
        sym = ca.SX.sym(path)
        self.params.append(dict(path=path, sym=sym, value=value, unit=unit, doc=doc,
                                min=lo, max=hi))
        return sym

    def _new_state(self, path, x0, steady, unit, doc):
        self._claim("state", path)
        sym = ca.SX.sym(path)
        x0 = check_number(f"controller {self.name}: initial value of {path}", x0, None, None)
        value = sym if steady is None else ca.if_else(self._first, _as_sx(steady, path), sym)
        self.states.append(dict(path=path, sym=sym, value=value, x0=x0, unit=unit, doc=doc,
                                next=None))
        return value

    def _set_next(self, x, expr):
        for s in self.states:
            if ca.is_equal(s["value"], x) or ca.is_equal(s["sym"], x):
                break
        else:
            raise ModelError(f"controller {self.name}: update() needs a value made by state()")
        self._version += 1
        s["next"] = _as_sx(expr, f"next value of {s['path']}")

    def input(self, name, unit="1", doc="", default=None):
        """A measurement or command input; ``default`` is used when nothing feeds it."""
        self._claim("input", name)
        sym = ca.SX.sym(name)
        self.inputs.append(dict(name=name, sym=sym, unit=unit, doc=doc, default=default))
        self.signal(name, sym, unit, doc or "controller input", kind="input")
        return sym

    def param(self, path, value, unit="1", doc="", min=None, max=None):
        """A tunable parameter of the controller itself (by path, e.g. ``"k_PL"``)."""
        return self._new_param(path, value, unit, doc, min, max)

    def signal(self, name, expr, unit="1", doc="", kind="signal"):
        """Record ``expr`` as signal ``name`` (it appears in results); returns ``expr``."""
        self._claim("signal", name)
        expr = _as_sx(expr, f"controller {self.name}: signal {name}")
        self.signals.append(dict(name=name, expr=expr, unit=unit, doc=doc, kind=kind))
        return expr

    def add(self, name, block: Block, *u):
        """Add ``block`` named ``name`` fed by the expressions ``u``; returns its output(s),
        recorded as ``name`` (or ``name.<key>`` for a dict)."""
        if not isinstance(block, Block):
            raise ModelError(f"controller {self.name}: {name!r} is not a Block")
        u = [_as_sx(v, f"controller {self.name}: input {k} of block {name}")
             for k, v in enumerate(u)]
        y = block.build(Scope(self, name), *u)
        if isinstance(y, dict):
            for key, v in y.items():
                self.signal(f"{name}.{key}", v, getattr(block, "unit", "1"), type(block).__name__)
            return y
        return self.signal(name, y, getattr(block, "unit", "1"), type(block).__name__,
                           kind="block")

    def output(self, name, expr, unit="1", doc=""):
        """A command to the plant (held between samples); recorded as signal ``name``."""
        if name in self.outputs:
            raise ModelError(f"controller {self.name}: output {name!r} is defined twice")
        self.outputs.append(name)
        return self.signal(name, expr, unit, doc or "controller output", kind="output")

    # ------------------------------------------------------------------ compiled form
    def function(self) -> ca.Function:
        """``step(xd, u, p, t) -> (xd_next, y, s)``: states, inputs, parameters, sample time ->
        next states, outputs (commands) and every recorded signal."""
        if self._built and self._built[0] == self._version:
            return self._built[1]
        missing = [s["path"] for s in self.states if s["next"] is None]
        if missing:
            raise ModelError(f"controller {self.name}: states without update(): {missing}")
        xd = ca.vertcat(*[s["sym"] for s in self.states])
        u = ca.vertcat(*[i["sym"] for i in self.inputs]) if self.inputs else ca.SX(0, 1)
        p = ca.vertcat(*[q["sym"] for q in self.params]) if self.params else ca.SX(0, 1)
        by_name = {s["name"]: s["expr"] for s in self.signals}
        y = ca.vertcat(*[by_name[o] for o in self.outputs]) if self.outputs else ca.SX(0, 1)
        sig = ca.vertcat(*[s["expr"] for s in self.signals])
        nxt = ca.vertcat(*[s["next"] for s in self.states])
        free = [v.name() for v in ca.symvar(ca.vertcat(nxt, sig))
                if not ca.depends_on(ca.vertcat(xd, u, p, self._t), v)]
        if free:
            raise ModelError(f"controller {self.name}: expressions use symbols that are not its "
                             f"inputs, states or parameters: {free[:5]}")
        f = ca.Function(f"{self.name}_step", [xd, u, p, self._t],
                        [ca.densify(nxt), ca.densify(y), ca.densify(sig)],
                        ["xd", "u", "p", "t"], ["xd_next", "y", "s"])
        self._built = (self._version, f)
        return f

    def param_values(self, overrides=None) -> np.ndarray:
        """Parameter vector with ``{path: value}`` overrides, checked against bounds."""
        vals = np.array([q["value"] for q in self.params], float)
        index = {q["path"]: k for k, q in enumerate(self.params)}
        for path, v in (overrides or {}).items():
            if path not in index:
                close = [q for q in index if path.split(".")[-1] in q][:6]
                raise ModelError(f"controller {self.name} has no parameter {path!r}; its "
                                 f"parameters are {close or list(index)[:12]}")
            q = self.params[index[path]]
            vals[index[path]] = check_number(f"controller {self.name}: {path}", v, q["min"],
                                             q["max"], infinite=True)
        return vals

    def state_values(self, overrides=None) -> np.ndarray:
        vals = np.array([s["x0"] for s in self.states], float)
        index = {s["path"]: k for k, s in enumerate(self.states)}
        for path, v in (overrides or {}).items():
            if path not in index:
                raise ModelError(f"controller {self.name} has no state {path!r}; its states are "
                                 f"{[s for s in index if s != '_first'][:12]}")
            vals[index[path]] = float(v)
        return vals

    def summary(self) -> str:
        f = lambda items: ", ".join(items) or "-"
        return (f"controller {self.name} (Ts = {self.Ts:g} s): inputs "
                f"{f(i['name'] for i in self.inputs)}; "
                f"outputs {f(self.outputs)}; {len(self.states) - 1} states; parameters "
                f"{f(q['path'] + '=' + format(q['value'], 'g') for q in self.params)}")

    def simulate(self, n: int, inputs=None, params=None, init=None, t0=0.0) -> xr.Dataset:
        """Run the controller alone for ``n`` samples (no plant): ``inputs`` maps input names
        to a constant, an array of n values or a callable f(t). Dataset over ``time`` = t_k."""
        f = self.function()
        tk = t0 + self.Ts * np.arange(n)
        U = np.zeros((len(self.inputs), n))
        inputs = dict(inputs or {})
        unknown = set(inputs) - {i["name"] for i in self.inputs}
        if unknown:
            raise ModelError(f"controller {self.name} has no input {sorted(unknown)[0]!r}")
        for k, i in enumerate(self.inputs):
            spec = inputs.get(i["name"], i["default"] if i["default"] is not None else 0.0)
            U[k] = np.array([spec(t) for t in tk]) if callable(spec) else np.broadcast_to(
                np.asarray(spec, float), (n,))
        F = f.mapaccum(f"{self.name}_run", n)
        pv = np.repeat(self.param_values(params)[:, None], n, axis=1)
        _, _, S = call_dense(F, self.state_values(init), U, pv, tk[None, :])
        return xr.Dataset({s["name"]: ("time", S[k], {"units": s["unit"], "long_name": s["doc"]})
                           for k, s in enumerate(self.signals)},
                          coords={"time": ("time", tk, {"units": "s"})},
                          attrs={"controller": self.name, "Ts": self.Ts})
