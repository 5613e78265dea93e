"""Sampled-data control: discrete controllers and the closed-loop simulation engine.

A :class:`Controller` is a causal discrete block diagram at sample time ``Ts`` [s], built in
Python from blocks (``hydroflex.components.control``) and compiled into one CasADi SX function
``step(xd, u, p, t) -> (xd_next, y, signals)``: discrete states ``xd`` with initial values,
measurements ``u``, tunable parameters ``p`` by dotted path (``"hp.tau"``, ``"k_PL"``), sample
time ``t``; commands ``y`` and every recorded signal. Commands go to the plant through a
zero-order hold::

    c = Controller("prop", Ts=0.02)
    j, pA, pB = c.input("joystick", default=0.0), c.input("pA", "Pa"), c.input("pB", "Pa")
    PL = c.add("PL", LoadPressure(lam=0.5), pA, pB)              # eq. (6.1)
    hp = c.add("hp", HighPass(tau=0.17), PL)                      # eq. (6.2)
    c.output("spool", c.add("sat", Saturation(-1, 1), j - c.param("k_PL", 1e-8) * hp))

:func:`simulate_closed_loop` runs a hydroflex plant under such a controller. At each sample
``t_k = t0 + k*Ts`` the controller reads the measurements (plant outputs or variables at
``t_k``, computed with the commands held from the previous sample, so there is no algebraic
loop) and the table inputs at ``t_k``, updates, and its commands are held while the plant
integrates over ``[t_k, t_k + Ts]``. Two engines run that loop:

- ``engine="native"`` (the default where it builds, :mod:`hydroflex.native`): plant,
  measurements and controller as generated C in one SUNDIALS IDA run that stops at each t_k
  and keeps its step-size and order history across samples (4-5x faster on the loaders,
  docs/bench.md);
- ``engine="casadi"``: one CVODES/IDAS run per sample with ``m = Ts/dt`` output points as one
  MX function; ``loop="mapaccum"`` composes N of them with ``Function.mapaccum`` and makes one
  call, ``loop="python"`` calls it once per sample (slower, but it can locate a failure inside
  a sample). This engine is differentiable (CasADi sensitivities through the loop).

On a failure either engine re-runs the failing sample one output step at a time and returns
the partial result.

Results: one :class:`xarray.Dataset` over ``time`` (step ``dt``) with every plant variable and
output as :func:`hydroflex.simulate` gives them, and every controller signal as
``"<controller>.<signal>"`` held on the ``dt`` grid (the value of the latest sample at or
before each time; the samples themselves are ``ds.isel(time=slice(None, None, m))``).
"""
from __future__ import annotations

import json
import time as _time

import casadi as ca
import numpy as np
import xarray as xr

from .compile import CompiledModel, compile_model
from .core import Component, ModelError, _check_number
from .initialize import initial_point
from .progress import notice
from .vectorized import VectorFunction
from .simulate import (failure, input_jumps, inputs_reach_algebraics, _check_bounds, _choose_solver, _dataset, _diagnose,
                       _input_table, _scaled_dae, call_dense, input_profile, integrator_for)

__all__ = ["Block", "Controller", "simulate_closed_loop"]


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
    raise ModelError(f"{where}: expected a scalar SX expression or a number, got {type(v).__name__}")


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
        self.Ts = _check_number(f"controller {name}: Ts", Ts, 1e-9, None)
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
        value = _check_number(f"controller {self.name}: parameter {path}", value, lo, hi)
        sym = ca.SX.sym(path)
        self.params.append(dict(path=path, sym=sym, value=value, unit=unit, doc=doc,
                                min=lo, max=hi))
        return sym

    def _new_state(self, path, x0, steady, unit, doc):
        self._claim("state", path)
        sym = ca.SX.sym(path)
        x0 = _check_number(f"controller {self.name}: initial value of {path}", x0, None, None)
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
        u = [_as_sx(v, f"controller {self.name}: input {k} of block {name}") for k, v in enumerate(u)]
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
            vals[index[path]] = _check_number(f"controller {self.name}: {path}", v, q["min"], q["max"])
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
        return (f"controller {self.name} (Ts = {self.Ts:g} s): inputs {f(i['name'] for i in self.inputs)}; "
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


# ----------------------------------------------------------------------------- closed loop
def _plant_value_exprs(model: CompiledModel, path: str):
    """SX expression of (t, x, z, u, p) for an output name, variable, input or parameter path."""
    for k, (name, _, _) in enumerate(model.outputs):
        if name == path:
            return model.out_exprs[k]
    for vec, fvs in ((model.var_exprs, model.variables), (model.u, model.inputs),
                     (model.p, model.params)):
        for k, fv in enumerate(fvs):
            if fv.path == path:
                return vec[k]
    close = [o[0] for o in model.outputs if path.split(".")[-1] in o[0]] + \
            [fv.path for fv in model.variables if path.split(".")[-1] in fv.path]
    raise ModelError(f"model {model.name!r} has no output or variable {path!r} to measure"
                     + (f"; did you mean one of {close[:8]}?" if close else ""))


class _Loop:
    """The plumbing between one plant and one controller (cached per layout)."""

    def __init__(self, model, ctrl, connect, measure, table_ctrl, m, dt, solver, rtol, atol, options):
        self.model, self.ctrl, self.m, self.dt = model, ctrl, m, dt
        in_paths = [fv.path for fv in model.inputs]
        outs = ctrl.outputs
        for o, targets in connect.items():
            if o not in outs:
                raise ModelError(f"controller {ctrl.name} has no output {o!r} (outputs: {outs})")
            for target in targets:
                if target not in in_paths:
                    raise ModelError(f"connect {o!r} -> {target!r}: model {model.name!r} has no "
                                     f"input {target!r}; its inputs are {in_paths}")
        flat = [t for targets in connect.values() for t in targets]
        if len(set(flat)) != len(flat):
            raise ModelError("connect: two controller outputs drive the same plant input")
        self.cmd_rows = [in_paths.index(connect[o][0]) if o in connect else -1 for o in outs]
        self.driven = {in_paths.index(v): outs.index(o) for o, targets in connect.items()
                       for v in targets}
        self.tab_rows = [k for k in range(len(in_paths)) if k not in self.driven]
        cin = [i["name"] for i in ctrl.inputs]
        for name in measure:
            if name not in cin:
                raise ModelError(f"measure: controller {ctrl.name} has no input {name!r} "
                                 f"(inputs: {cin})")
        self.meas_names = list(measure)
        self.table_ctrl = list(table_ctrl)     # controller inputs fed from tables/defaults
        t, x, z, u, p = model.t, model.x, model.z, model.u, model.p
        g = ca.vertcat(*[_plant_value_exprs(model, measure[n]) for n in self.meas_names]) \
            if measure else ca.SX(0, 1)
        self.g = ca.Function("measure", [t, x, z, u, p], [ca.densify(g)])
        self.solver = solver
        self.F_int = lambda n: integrator_for(model, solver, n, dt, rtol, atol, options)
        self.F_one = lambda: self.F_int(1)
        self.step = ctrl.function()
        self.samples, self.maps = {}, {}
        self.sample = self.sample_function(())

    def sizes(self):
        md = self.model
        return md.x.numel(), md.z.numel(), len(self.ctrl.states), len(self.ctrl.outputs)

    def sample_function(self, cuts=()):
        """One sample as an MX function (acc, d, p, pc) -> (acc_next, traj, s).

        acc = [x; z; xd; y_held] (unscaled), d = [t_k; u0 and slopes of the table inputs over
        the m sub-intervals; controller table inputs at t_k]. ``cuts``: sub-interval indices
        where a table input jumps; the solver restarts there (CasADi only stops at a change
        of u, it does not reinitialise, and a jump in the right-hand side then fails)."""
        if cuts in self.samples:
            return self.samples[cuts]
        md, m, dt = self.model, self.m, self.dt
        nx, nz, nd, ny = self.sizes()
        nu, nt, nc = md.u.numel(), len(self.tab_rows), len(self.table_ctrl)
        _, Nx, Nz = _scaled_dae(md)
        acc = ca.MX.sym("acc", nx + nz + nd + ny)
        d = ca.MX.sym("d", 1 + 2 * nt * m + nc)
        p, pc = ca.MX.sym("p", md.p.numel()), ca.MX.sym("pc", len(self.ctrl.params))
        x, z, xd, yh = ca.vertsplit(acc, np.cumsum([0, nx, nz, nd, ny]).tolist())
        tk = d[0]
        u0t = ca.reshape(d[1:1 + nt * m], nt, m)
        slt = ca.reshape(d[1 + nt * m:1 + 2 * nt * m], nt, m)
        cin_tab = d[1 + 2 * nt * m:]
        rows0 = [None] * nu
        for k, r in enumerate(self.tab_rows):
            rows0[r] = u0t[k, :]
        u_meas = ca.vertcat(*[yh[self.driven[r]] if r in self.driven else u0t[self.tab_rows.index(r), 0]
                              for r in range(nu)]) if nu else ca.MX(0, 1)
        meas = self.g(tk, x, z, u_meas, p)
        cin = [None] * len(self.ctrl.inputs)
        names = [i["name"] for i in self.ctrl.inputs]
        for k, n in enumerate(self.meas_names):
            cin[names.index(n)] = meas[k]
        for k, n in enumerate(self.table_ctrl):
            cin[names.index(n)] = cin_tab[k]
        xd_next, y, s = self.step(xd, ca.vertcat(*cin) if cin else ca.MX(0, 1), pc, tk)
        if nu:
            U0 = ca.vertcat(*[ca.repmat(y[self.driven[r]], 1, m) if r in self.driven else rows0[r]
                              for r in range(nu)])
            S = ca.vertcat(*[ca.MX.zeros(1, m) if r in self.driven else slt[self.tab_rows.index(r), :]
                             for r in range(nu)])
            # one reference time t_k for all sub-intervals (u0 shifted to it): columns then
            # differ only where a table input's line changes, so CVODES does not stop at
            # every output point (CasADi stops the solver where its input u changes)
            U0 = U0 - S * ca.repmat(dt * ca.DM(np.arange(m)).T, nu, 1)
            Uall = ca.vertcat(U0, S, ca.repmat(tk, 1, m))
        bounds = [0, *cuts, m]
        Xs, Zs, xs, zs = [], [], x / Nx, (z / Nz if nz else None)
        for a, b in zip(bounds[:-1], bounds[1:]):
            args = {"x0": xs, "p": ca.vertcat(p, tk + a * dt)}
            if nz:
                args["z0"] = zs
            if nu:
                args["u"] = Uall[:, a:b]
            res = self.F_int(b - a)(**args)
            Xs.append(res["xf"])
            xs = res["xf"][:, -1]
            if nz:
                Zs.append(res["zf"])
                zs = res["zf"][:, -1]
        X = ca.horzcat(*Xs) * ca.DM(Nx)
        Z = ca.horzcat(*Zs) * ca.DM(Nz) if nz else ca.MX(0, m)
        acc_next = ca.vertcat(X[:, -1], Z[:, -1] if nz else ca.MX(0, 1), xd_next, y)
        traj = ca.vec(ca.vertcat(X, Z))
        f = ca.Function("sample", [acc, d, p, pc], [acc_next, traj, s],
                        ["acc", "d", "p", "pc"], ["acc_next", "traj", "s"])
        self.samples[cuts] = f
        return f

    def mapped(self, n):
        if n not in self.maps:
            self.maps[n] = self.sample.mapaccum("loop", n)
        return self.maps[n]


def simulate_closed_loop(plant, controller: Controller, t_end: float, dt: float | None = None, *,
                         connect: dict, measure: dict, params=None, controller_params=None,
                         inputs=None, init=None, start=None, fix=None, free=(), controller_init=None,
                         solver="auto", rtol=1e-6, atol=1e-6, options=None, loop="mapaccum",
                         engine="auto", t0=0.0, variables="all",
                         sensitivities=(), sensitivity_error_control=True,
                         linear_blocks="eliminate") -> xr.Dataset:
    """Simulate ``plant`` (System or CompiledModel) under the sampled-data ``controller``.

    ``connect`` maps controller outputs to plant input paths (zero-order hold), or to a list
    of them (one command driving several inputs, e.g. the five valves of a path); ``measure``
    maps controller inputs to plant output names or variable paths (sampled at t_k);
    ``inputs`` gives the other plant inputs (as in :func:`hydroflex.simulate`) and the other
    controller inputs (by name or ``"<controller>.<name>"``; constants, tables, callables,
    sampled at t_k; a controller input without a source takes its ``default``).
    ``dt`` [s] is the output step (default 1 ms or Ts), ``Ts/dt`` and ``(t_end - t0)/Ts``
    must be whole numbers. ``params``/``controller_params``: values by dotted path (no
    rebuild); ``init``/``start``/``fix`` initialise the plant as in ``simulate`` with the
    commands at the plant inputs' start values; ``controller_init``: initial discrete states.
    ``engine``: "native" runs the loop in C (:mod:`hydroflex.native`: SUNDIALS IDA keeps its
    history across samples, much faster), "casadi" as CasADi functions, where ``loop`` says
    "mapaccum" (one call for the whole run) or "python" (one call per sample); "auto" (default)
    takes "native" where it builds here. ``ds.attrs["engine"]`` says which ran.
    ``sensitivities``: controller parameters (``"k_vib"`` or ``"digital.k_vib"``) whose forward
    sensitivities IDAS integrates along (native engine): each declared output ``o`` gets
    ``ds[sensitivity_name(o, "<controller>.<param>")]``, d(o)/d(param) on the output grid.
    ``sensitivity_error_control`` (default True) puts the sensitivities in IDAS's error test,
    so ``rtol``/``atol`` bound their error as they bound the states' (more steps); False keeps
    the plain run's steps, with the sensitivities' error uncontrolled.
    ``linear_blocks``: passed to :func:`~hydroflex.compile.compile_model` for a System.
    Raises :class:`SimulationError` with the partial result (controller signals included).
    """
    if loop not in ("mapaccum", "python"):
        raise ModelError(f"loop must be 'mapaccum' or 'python', not {loop!r}")
    if engine not in ("auto", "native", "casadi"):
        raise ModelError(f"engine must be 'auto', 'native' or 'casadi', not {engine!r}")
    model = compile_model(plant, linear_blocks=linear_blocks) \
        if isinstance(plant, Component) else plant
    Ts = controller.Ts
    dt = float(dt) if dt is not None else (Ts / round(Ts / 1e-3) if Ts > 1e-3 else Ts)
    m = int(round(Ts / dt))
    N = int(round((t_end - t0) / Ts))
    if m < 1 or abs(m * dt - Ts) > 1e-9 * Ts:
        raise ModelError(f"the sample time Ts = {Ts:g} s is not a whole number of dt = {dt:g} s")
    if N < 1 or abs(N * Ts - (t_end - t0)) > 1e-9 * max(1.0, abs(t_end)):
        raise ModelError(f"t_end - t0 = {t_end - t0:g} s is not a whole number of Ts = {Ts:g} s")
    solver = _choose_solver(model, solver)
    if options and engine == "native":
        raise ModelError("solver options= apply to the CasADi engine; use engine='casadi'")
    sens_index = _sensitivity_params(controller, sensitivities)
    if sens_index and (engine == "casadi" or options):
        raise ModelError("sensitivities= need the native engine (engine='native' or 'auto', "
                         "no solver options=)")
    if sens_index:
        engine = "native"
    user_options = options
    connect = {o: tuple(v) if isinstance(v, (list, tuple)) else (v,)
               for o, v in dict(connect or {}).items()}
    measure = dict(measure or {})
    driven_paths = [path for targets in connect.values() for path in targets]

    # split the inputs: plant inputs, controller inputs
    in_paths = {fv.path for fv in model.inputs}
    cnames = {i["name"] for i in controller.inputs}
    plant_in, ctrl_in = {}, {}
    for key, spec in (inputs or {}).items():
        short = key[len(controller.name) + 1:] if key.startswith(controller.name + ".") else None
        if key in in_paths and key in cnames:
            raise ModelError(f"input {key!r} names both a plant input and a controller input; "
                             f"write {controller.name}.{key} for the controller's")
        if key in in_paths:
            if key in driven_paths:
                raise ModelError(f"plant input {key!r} is driven by the controller; do not give "
                                 "it in inputs=")
            plant_in[key] = spec
        elif key in cnames or short in cnames:
            name = key if key in cnames else short
            if name in measure:
                raise ModelError(f"controller input {name!r} is measured; do not give it in inputs=")
            ctrl_in[name] = spec
        else:
            raise ModelError(f"inputs: {key!r} is neither a plant input ({sorted(in_paths)}) nor "
                             f"a controller input ({sorted(cnames)})")
    table_ctrl = [i["name"] for i in controller.inputs if i["name"] not in measure]
    orphans = [n for n in table_ctrl if n not in ctrl_in and
               controller.inputs[[i["name"] for i in controller.inputs].index(n)]["default"] is None]
    if orphans:
        raise ModelError(f"controller {controller.name}: inputs {orphans} are neither measured "
                         "nor given in inputs= and have no default")

    grid = t0 + dt * np.arange(N * m + 1)
    in_index = {fv.path: k for k, fv in enumerate(model.inputs)}
    stepped = {in_index[t] for targets in connect.values() for t in targets if t in in_index}
    stepped |= set(np.flatnonzero(np.any(input_jumps(model, plant_in, grid), axis=1)))
    reach_algebraics = inputs_reach_algebraics(model, stepped)
    if solver == "idas" and not reach_algebraics:
        # the commands (and any table input that jumps) act through states only (a spool, a
        # valve opening), so the previous sample's z stays consistent: skip IDAS's search
        # for consistent initial values at every sample restart and start at a step the
        # plant takes anyway (loader-prop, 500 samples: 2.2 s -> 1.1-1.5 s, same result to 1e-8)
        options = {"calc_ic": False, "step0": Ts / 200, **(options or {})}
    key = ("closed_loop", id(controller), controller._version, tuple(sorted(connect.items())),
           tuple(measure.items()), tuple(table_ctrl), m, dt, solver, rtol, atol,
           json.dumps(options or {}, sort_keys=True))
    if key not in model.cache:          # the entry holds the controller: its id stays unique
        model.cache[key] = _Loop(model, controller, connect, measure, table_ctrl, m, dt, solver,
                                 rtol, atol, options)
    L = model.cache[key]
    nx, nz, nd, ny = L.sizes()

    # data on the grid
    p = model.param_values(params)
    pc = controller.param_values(controller_params)
    tk = t0 + Ts * np.arange(N + 1)
    U, u0, slope = input_profile(model, plant_in, grid)
    for r, o in L.driven.items():          # commands: the plant inputs' start values before t0
        U[r, :] = model.inputs[r].start
    C = np.zeros((len(table_ctrl), N + 1))
    defaults = {i["name"]: i["default"] for i in controller.inputs}
    for k, name in enumerate(table_ctrl):
        C[k] = _input_table(name, ctrl_in.get(name, defaults[name]), tk)[1]
    tr = L.tab_rows
    D = np.vstack([tk[None, :-1],
                   u0[tr].reshape(len(tr), N, m).transpose(0, 2, 1).reshape(len(tr) * m, N, order="F")
                   if tr else np.zeros((0, N)),
                   slope[tr].reshape(len(tr), N, m).transpose(0, 2, 1).reshape(len(tr) * m, N, order="F")
                   if tr else np.zeros((0, N)),
                   C[:, :-1]])
    x0, z0, info = initial_point(model, p, U[:, 0], t0, mode=init, start=start, fix=fix,
                                 free=free)
    y_before = [model.inputs[r].start if r >= 0 else 0.0 for r in L.cmd_rows]
    acc0 = np.r_[x0, z0, controller.state_values(controller_init), y_before]
    meta = {"solver": solver, "rtol": rtol, "atol": atol, "init": info["mode"],
            "init_residual": info.get("residual", 0.0), "controller": controller.name,
            "Ts": Ts, "loop": loop, "connect": json.dumps(connect), "measure": json.dumps(measure),
            "controller_parameters": json.dumps({q["path"]: float(v) for q, v in
                                                 zip(controller.params, pc)})}

    # table inputs that jump inside a sample: that sample restarts the solver there
    jumps = np.flatnonzero(np.any(input_jumps(model, plant_in, grid)[L.tab_rows], axis=0)) \
        if L.tab_rows else []
    cuts = {}
    for g in jumps:
        if g % m and g < N * m:
            cuts.setdefault(int(g // m), []).append(int(g % m))
    chunks, k = [], 0                       # (first sample, samples, cuts)
    while k < N:
        if k in cuts:
            chunks.append((k, 1, tuple(sorted(cuts[k]))))
            k += 1
        else:
            n = min([c for c in cuts if c > k] + [N]) - k
            chunks.append((k, n, ()))
            k += n
    meta["solver_restarts_inside_samples"] = sum(len(c) for c in cuts.values())
    native = _native_loop(L, engine, user_options, meta)

    wall = _time.perf_counter()
    if native is not None:
        flags = _line_flags(u0[L.tab_rows], slope[L.tab_rows], dt)
        flags[[g for g in jumps if g < N * m]] = 2
        scale = [abs(pc[j]) if pc[j] != 0 else 1.0 for j in sens_index]
        dirs = np.zeros((len(pc), len(sens_index)))
        for c, (j, sc) in enumerate(zip(sens_index, scale)):
            dirs[j, c] = sc                 # relative directions: sensitivities of order y
        ACC, TRAJ, S, fail, done_k, stats, sens = _run_native(
            native, acc0, D, flags, p, pc, rtol, atol, dt, reach_algebraics,
            dirs if sens_index else None, bool(sensitivity_error_control))
        if sens_index:
            meta["sensitivity_error_control"] = int(bool(sensitivity_error_control))
    else:
        ACC, TRAJ, S, fail, done_k = _run_casadi(L, chunks, loop, acc0, D, p, pc, meta)
        # CVODES/IDAS counters are not reachable through the composed MX function; what is known:
        stats = {"solver_calls": N + sum(map(len, cuts.values()))}
    meta["wall_time"] = _time.perf_counter() - wall
    meta["solver_stats"] = json.dumps({"samples": N, **stats, "dt": dt, "points_per_sample": m})

    # assemble: plant on the dt grid, controller signals held
    Xall = np.empty((nx + nz, N * m + 1), order="F")   # TRAJ's own layout: a plain copy
    Xall[:, 0] = np.r_[x0, z0]
    Xall[:, 1:] = TRAJ.reshape(nx + nz, m * N, order="F")
    Y = np.hstack([acc0[nx + nz + nd:, None], ACC[nx + nz + nd:]])     # commands held from t_k
    # controller at t_N (the final point holds its commands)
    Sfin = np.full((len(controller.signals), 1), np.nan)
    done = fail is None and done_k == N and np.isfinite(ACC).all()
    if done:
        a = ACC[:, -1]
        u_meas = U[:, -1].copy()
        for r, j in L.driven.items():
            u_meas[r] = a[nx + nz + nd + j]
        meas = np.asarray(L.g(tk[-1], a[:nx], a[nx:nx + nz], u_meas, p)).ravel()
        cin = _controller_inputs(controller, L, meas, C[:, -1])
        _, yN, Sfin = (np.asarray(v) for v in L.step(a[nx + nz:nx + nz + nd], cin, pc, tk[-1]))
        Y = np.hstack([Y, yN])
    else:
        Y = np.hstack([Y, Y[:, -1:]])
    idx = np.minimum(np.arange(N * m + 1) // m, N)
    for r, j in L.driven.items():
        U[r] = Y[j, 1:][idx]
    Sg = np.hstack([S, Sfin])[:, idx]
    if not done:
        raise _failure(model, controller, L, grid, Xall, U, Sg, p, meta, fail, ACC, S, D, pc,
                       acc0, C, variables)
    ds = _results(model, controller, grid, Xall, U, Sg, p, meta, variables)
    _check_bounds(model, ds)
    if sens_index:
        ds = ds.assign(_output_sensitivities(model, controller, L, native, grid, Xall, U, p, pc,
                                             C, ACC, sens, dirs, sens_index, scale))
    return ds


def sensitivity_name(output, param) -> str:
    """The Dataset variable of d(output)/d(param) (``param`` "<controller>.<name>")."""
    return f"d_{output}_d_{param}"


def _sensitivity_params(ctrl, names):
    """Indices into the controller's parameters of the ``sensitivities=`` names."""
    if isinstance(names, str):
        names = [names]
    paths = [q["path"] for q in ctrl.params]
    out = []
    for name in names or ():
        short = name[len(ctrl.name) + 1:] if name.startswith(ctrl.name + ".") else name
        if short not in paths:
            raise ModelError(f"sensitivities: controller {ctrl.name} has no parameter {name!r}; "
                             f"its parameters are {paths}")
        out.append(paths.index(short))
    return out


def _output_sensitivities(model, ctrl, L, native, grid, Xall, U, p, pc, C, ACC, sens, dirs,
                          sens_index, scale):
    """{sensitivity_name: Variable}: d(output)/d(param) from the state sensitivities and the
    held commands' (the final point's commands by the controller step's derivative)."""
    ACCS, TRAJS = sens
    nx, nz, nd, ny = L.sizes()
    n, m, N = nx + nz, L.m, ACC.shape[1]
    key = "output_sensitivity"
    if key not in model.cache:
        dx, dz, du = (ca.SX.sym(nm, v.numel()) for nm, v in (("dx", model.x), ("dz", model.z),
                                                             ("du", model.u)))
        d = ca.jtimes(model.out_exprs, ca.vertcat(model.x, model.z, model.u),
                      ca.vertcat(dx, dz, du))
        model.cache[key] = VectorFunction(ca.Function(
            "out_sens", [model.t, model.x, model.z, model.u, model.p, dx, dz, du],
            [ca.densify(d)]))
    f = model.cache[key]
    csens, _ = native.sensitivity_functions()
    _, Nx, Nz = _scaled_dae(model)
    sc = np.r_[Nx, Nz]
    idx = np.minimum(np.arange(grid.size) // m, N)
    p_ext = np.r_[p, 0.0]
    a = ACC[:, -1]
    out = {}
    for c, j in enumerate(sens_index):
        XS = np.zeros((n, grid.size))
        XS[:, 1:] = TRAJS[:, :, c].reshape(n, m * N, order="F")
        yhS = ACCS[n + nd:, :, c]
        # the commands computed at t_N (held at the final point) and their sensitivity
        _, yhS_N = csens(grid[-1], a[:n] / sc, ACC[n:n + nd, -1], a[n + nd:],
                         U[L.tab_rows, -1] if L.tab_rows else ca.DM(0, 1), C[:, -1], p_ext, pc,
                         ACCS[:n, -1, c] / sc, ACCS[n:n + nd, -1, c], yhS[:, -1], dirs[:, c])
        Yh = np.hstack([yhS, np.asarray(yhS_N).reshape(-1, 1)])
        US = np.zeros_like(U)
        for r, jj in L.driven.items():
            US[r] = Yh[jj][idx]
        P = p[:, None] if f.supported else np.repeat(p[:, None], grid.size, axis=1)
        D = f(grid[None, :], Xall[:nx], Xall[nx:], U, P, XS[:nx], XS[nx:], US)[0] / scale[c]
        q = ctrl.params[j]
        path = f"{ctrl.name}.{q['path']}"
        for k, (name, unit, _) in enumerate(model.outputs):
            out[sensitivity_name(name, path)] = xr.Variable("time", D[k], {
                "units": f"({unit})/({q.get('unit') or '1'})",
                "long_name": f"d({name})/d({path})", "sensitivity_of": name,
                "with_respect_to": path})
    return out


def _run_native(native, acc0, D, flags, p, pc, rtol, atol, dt, reinit_each_sample,
                directions=None, sens_errcon=True):
    """The whole loop in C: (ACC, TRAJ, S, fail, samples done, solver counters, (ACCS, TRAJS)
    or None)."""
    got = native.run(acc0, D, flags, p, pc, rtol, atol, dt,
                     reinit_each_sample=reinit_each_sample, directions=directions,
                     sens_errcon=sens_errcon)
    ACC, TRAJ, S, status = got[:4]
    sens = got[4:] or None
    done_k, flag = int(status[0]), int(status[1])
    fail = None
    if flag:
        fail = (done_k, RuntimeError(f"IDA returned flag {flag} at t = {status[2]:.6g} s "
                                     "(-3: error test failures, -4: no Newton convergence)"))
    N = D.shape[1]
    stats = {"nsteps": int(status[3]), "nfevals": int(status[4]), "njevals": int(status[5]),
             "netfails": int(status[6]), "nncfails": int(status[7]),
             "restarts": int((flags == 2).sum()) + (N if reinit_each_sample else 0)}
    return ACC, TRAJ, S, fail, done_k, stats, sens


def _run_casadi(L, chunks, loop, acc0, D, p, pc, meta):
    """The loop as CasADi functions, chunk by chunk ((first sample, samples, cuts)): one
    mapaccum call per chunk, or one call per sample (loop="python", a chunk with solver
    restarts inside its sample, or to locate a failure). (ACC, TRAJ, S, fail, samples done)."""
    nx, nz, _, _ = L.sizes()
    N, m = D.shape[1], L.m
    ACC, TRAJ = np.zeros((acc0.size, N)), np.zeros(((nx + nz) * m, N))
    S = np.zeros((len(L.ctrl.signals), N))
    fail, a, done_k = None, acc0, 0
    P, PC = np.repeat(p[:, None], N, axis=1), np.repeat(pc[:, None], N, axis=1)
    for k0, n, cut in chunks:
        if loop == "mapaccum" and not cut and n > 1:
            try:
                out = call_dense(L.mapped(n), a, D[:, k0:k0 + n], P[:, :n], PC[:, :n])
                ACC[:, k0:k0 + n], TRAJ[:, k0:k0 + n], S[:, k0:k0 + n] = out
                a, done_k = ACC[:, k0 + n - 1], k0 + n
                continue
            except RuntimeError:           # rerun sample by sample to locate the failure
                meta["loop_fallback"] = "mapaccum failed; rerun per sample to locate the failure"
        F = L.sample_function(cut)
        for k in range(k0, k0 + n):
            try:
                outs = call_dense(F, a, D[:, k], p, pc)
            except RuntimeError as err:
                fail = (k, err)
                break
            ACC[:, k], TRAJ[:, k], S[:, k] = (o.ravel() for o in outs)
            a, done_k = ACC[:, k], k + 1
            if not np.isfinite(a).all():
                break
        if fail is not None or not np.isfinite(a).all():
            break
    return ACC, TRAJ, S, fail, done_k


def _line_flags(u0, slope, dt):
    """Per output interval of the table inputs (rows of ``u0``/``slope``): 0 where every row
    continues the line of the interval before (to rounding), 1 where one takes a new line."""
    n = u0.shape[1] if u0.ndim == 2 else 0
    flags = np.zeros(n, dtype=np.int32)
    if n < 2 or not u0.shape[0]:
        return flags
    size = np.maximum(np.abs(u0).max(axis=1, keepdims=True), 1e-300)
    s0, s1 = slope[:, :-1], slope[:, 1:]
    kink = np.abs(s1 - s0) > 1e-9 * np.maximum(np.abs(s0), np.abs(s1)) + 1e-13 * size / dt
    off = np.abs(u0[:, 1:] - (u0[:, :-1] + s0 * dt)) > 1e-12 * size
    flags[1:] = np.any(kink | off, axis=0)
    return flags


def _native_loop(L, engine, options, meta):
    """The compiled loop of ``L`` for engine "native"/"auto", or None for the CasADi engine
    (meta records which, and why not native)."""
    meta["engine"] = "casadi"
    if engine == "casadi" or (engine == "auto" and options):
        return None
    from . import native
    if not hasattr(L, "native"):
        if getattr(L.ctrl, "native", True) is False:
            L.native = native.NativeError(f"controller {L.ctrl.name} ({type(L.ctrl).__name__}) "
                                          "runs in Python, the compiled loop cannot call it")
        else:
            try:
                t0 = _time.perf_counter()
                L.native = native.NativeLoop(L)
                meta["native_build_time"] = _time.perf_counter() - t0
            except native.NativeError as err:
                L.native = err
            except RuntimeError as err:          # CasADi could not generate C for a part
                L.native = native.NativeError(str(err).strip().splitlines()[-1][:300])
    if isinstance(L.native, native.NativeError):
        if engine == "native":
            raise ModelError(f"the native closed-loop engine is not available: {L.native}")
        meta["engine_note"] = f"native engine not available: {L.native}"[:500]
        # once per process where the driver is missing, else once per controller that cannot
        key = f"engine-fallback {L.ctrl.name}" if native.available()[0] else "engine-fallback"
        notice(key, native.fallback_notice(str(L.native)))
        return None
    meta["engine"], meta["solver"] = "native", "idas"
    return L.native


def _controller_inputs(ctrl, L, meas, ctab):
    names = [i["name"] for i in ctrl.inputs]
    cin = np.zeros(len(names))
    for k, n in enumerate(L.meas_names):
        cin[names.index(n)] = meas[k]
    for k, n in enumerate(L.table_ctrl):
        cin[names.index(n)] = ctab[k]
    return cin


def _results(model, ctrl, grid, Xall, U, Sg, p, meta, variables):
    nx = model.x.numel()
    ds = _dataset(model, grid, Xall[:nx], Xall[nx:], U, p, meta, everything=variables == "all")
    signals = {f"{ctrl.name}.{s['name']}": xr.Variable("time", Sg[k], {
        "units": s["unit"], "long_name": s["doc"] or s["name"], "controller": ctrl.name,
        "kind": s["kind"], "sample_time": ctrl.Ts}) for k, s in enumerate(ctrl.signals)}
    return ds.assign(signals)              # one merge, not one per signal


def _failure(model, ctrl, L, grid, Xall, U, Sg, p, meta, fail, ACC, S, D, pc, acc0, C, variables):
    """Build the SimulationError: the result up to the last finite point, located to dt inside
    the failing sample by re-running it one output step at a time."""
    nx, nz, nd, ny = L.sizes()
    m = L.m
    if fail is None:                        # non-finite values without a solver error
        good = np.isfinite(Xall).all(axis=0) & np.isfinite(Sg).all(axis=0)
        j = int(np.argmin(good))
        detail = "non-finite values"
    else:
        k, err = fail
        detail = str(err).strip().splitlines()[-1][:300]
        a = acc0 if k == 0 else ACC[:, k - 1]
        j = k * m
        x, z = a[:nx], a[nx:nx + nz]
        _, Nx, Nz = _scaled_dae(model)
        F1 = L.F_one()
        # the commands of sample k: evaluate the controller step alone
        u_meas = U[:, j].copy()
        for r, i in L.driven.items():
            u_meas[r] = a[nx + nz + nd + i]
        meas = np.asarray(L.g(grid[j], x, z, u_meas, p)).ravel()
        cin = _controller_inputs(ctrl, L, meas, C[:, k])
        _, yk, sk = (np.asarray(v).ravel() for v in L.step(a[nx + nz:nx + nz + nd], cin, pc, grid[j]))
        Sg[:, j:j + m + 1] = sk[:, None]
        tr = L.tab_rows
        for i in range(m):
            u0 = np.zeros(model.u.numel())
            sl = np.zeros(model.u.numel())
            for r, c in L.driven.items():
                u0[r] = U[r, j] = yk[c]
            for q, r in enumerate(tr):
                u0[r] = D[1 + q + i * len(tr), k]
                sl[r] = D[1 + len(tr) * m + q + i * len(tr), k]
            args = {"x0": x / Nx, "p": np.r_[p, grid[j]]}
            if nz:
                args["z0"] = z / Nz
            if model.u.numel():
                args["u"] = np.r_[u0, sl, grid[j]]
            try:
                r = F1(**args)
            except RuntimeError:
                break
            xn = np.asarray(r["xf"]).ravel() * Nx
            zn = np.asarray(r["zf"]).ravel() * Nz if nz else z
            if not (np.isfinite(xn).all() and np.isfinite(zn).all()):
                break
            x, z, j = xn, zn, j + 1
            Xall[:, j] = np.r_[x, z]
    keep = slice(0, max(j, 1) if fail is None else j + 1)
    partial = _results(model, ctrl, grid[keep], Xall[:, keep], U[:, keep], Sg[:, keep], p,
                       dict(meta, failed=1), variables)
    partial.attrs.pop("_bounds_violations", None)
    last = keep.stop - 1
    bad, out, fast = _diagnose(model, grid[last], Xall[:nx, last], Xall[nx:, last], U[:, last], p)
    bad_c = [f"{ctrl.name}.{s['name']}" for s, v in zip(ctrl.signals, Sg[:, min(last + 1, Sg.shape[1] - 1)])
             if not np.isfinite(v)]
    head = (f"{model.name} under controller {ctrl.name}: the {L.solver.upper()} solver failed "
            f"after t = {grid[last]:.6g} s")
    return failure(head, detail, partial, float(grid[last]), bad + bad_c, out, fast)
