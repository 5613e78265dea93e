"""Compile: turn a component hierarchy into one small semi-explicit index-1 DAE.

Stages (each logged in ``CompiledModel.log``):

1. flatten      every variable, parameter and equation by dotted path; connection sets give
                across-equalities and through-sums; an unconnected port's through variables are 0;
                unconnected signal inputs become model inputs
2. aliases      ``a = b``, ``a = -b`` and ``a = f(parameters)`` are substituted away
3. structure    bipartite matching; an under-/over-determined or structurally singular model is
                reported with the equations and variables involved (Dulmage-Mendelsohn)
4. index        Pantelides' algorithm differentiates the constraint equations that need it
5. states       static state selection (dummy derivatives): a matroid-greedy choice of states,
                preferring variables with user-given start values and the model's own states
6. BLT/tearing  block-lower-triangular ordering; scalar and small linear blocks are solved
                explicitly; a large linear block (a multibody chain's accelerations and
                constraint forces) is solved by a sparse LU in the generated code
                (``linear_blocks="eliminate"``, :mod:`hydroflex.eliminate`) or left to IDAS
                (``"solver"``), or either by an estimate of their cost (``"auto"``,
                the default); nonlinear blocks are torn, their residuals stay implicit

The result, :class:`CompiledModel`, is ``der(x) = ode(t,x,z,u,p)``, ``0 = alg(t,x,z,u,p)``
with every original variable available as an expression of ``(t, x, z, u, p)``.
"""
from __future__ import annotations

import difflib
import re
import sys
import time as _time
import weakref
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import graph
from .core import Component, ModelError, PortInstance, VarInstance, derivative_name, time
from .eliminate import PIVOT_WARN_RATIO, BlockEstimate, EliminationError, sparse_lu_solve
from .progress import stage
from .units import derivative_unit, format_value, is_angle

PIVOT_CHECK_POINTS = 33
"""Output points at which a run checks the eliminated blocks' pivots
(:meth:`CompiledModel.pivot_degradations`): 3-4 ms of a loader's 10 s closed-loop lift-tilt
(122 pivots; 1.4-2 % of the whole call, measured; 65 points cost 8-11 ms)."""

DEFAULT_NOMINALS = {"Pa": 1e6, "m^3/s": 1e-4, "m^3": 1e-4, "N": 1e3, "m": 0.1, "m/s": 0.1,
                    "rad": 1.0, "rad/s": 1.0, "N.m": 1e3}


_SYMBOL = re.compile(r"(?:der\()*[A-Za-z_][\w.]*\)*#\d+")


class StructureError(ModelError):
    """The model's equations do not determine its variables (names what is wrong)."""


@dataclass
class FlatVar:
    path: str
    sym: ca.SX
    unit: str = "1"
    doc: str = ""
    start: float = 0.0
    start_given: bool = False
    min: float | None = None
    max: float | None = None
    nominal: float | None = None
    kind: str = "variable"          # variable | parameter | input
    state_priority: int = 0
    level: int = 0                  # 0: the model's variable, k: its k-th derivative
    base: int = -1                  # index of the level-0 variable of this family
    guess_given: bool = False       # the user gave a guess (a start value not held)
    min_param: str | None = None    # a bound that is a parameter: its path (min, max: its
    max_param: str | None = None    # value at compile time, for the FMU and the checks)

    @property
    def scale(self) -> float:
        if self.nominal:
            return float(abs(self.nominal))
        return max(abs(self.start), DEFAULT_NOMINALS.get(self.unit, 1.0))


@dataclass
class Equation:
    res: ca.SX
    origin: str                     # "cylinder (Cylinder)" or "connection a.p = b.p"
    text: str
    level: int = 0                  # times differentiated by index reduction

    def describe(self, names=None) -> str:
        txt = self.text
        if names:
            txt = _SYMBOL.sub(lambda m: names.get(m.group(0), m.group(0)), txt)
        if self.level:
            inner = txt[1:-1] if txt.startswith("(") and txt.endswith(")") else txt
            txt = f"d^{self.level}/dt^{self.level} of [{inner}]"
        return f"{self.origin}: {txt[:200]}"


def _residuals(value, origin: str) -> list[ca.SX]:
    """``lhs == rhs`` (scalar or vector SX) -> list of residuals ``lhs - rhs``."""
    sides = _equation_sides(value, origin)
    return [lhs - rhs for lhs, rhs in sides]


def _equation_sides(value, origin: str) -> list[tuple[ca.SX, ca.SX]]:
    """``lhs == rhs`` (scalar or vector SX) -> list of its scalar sides ``(lhs, rhs)``."""
    if isinstance(value, (list, tuple)):
        return [r for v in value for r in _equation_sides(v, origin)]
    if isinstance(value, (bool, np.bool_)):
        raise ModelError(f"{origin}: an equation evaluated to the constant {value}; write "
                         "equations with symbols as `lhs == rhs`")
    if not isinstance(value, ca.SX):
        value = ca.SX(value)
    out = []
    for e in ([value] if value.numel() == 1 else ca.vertsplit(ca.vec(value))):
        if not e.is_op(ca.OP_EQ):
            raise ModelError(f"{origin}: equation {str(e)[:80]!r} is not of the form lhs == rhs")
        out.append((e.dep(0), e.dep(1)))
    return out


# ----------------------------------------------------------------------------- flattening
class Flat:
    """The flattened model: variables, parameters, inputs, equations, outputs."""

    def __init__(self, system: Component):
        self.name = system.name
        self.vars: list[FlatVar] = []
        self.params: list[FlatVar] = []
        self.inputs: list[FlatVar] = []
        self.eqs: list[Equation] = []
        self.outputs: list[tuple[str, ca.SX, str, str]] = []
        self.by_sym: dict[str, FlatVar] = {}
        self._flatten(system)

    def _register(self, vi: VarInstance, kind=None):
        fv = FlatVar(vi.path, vi.sym, vi.unit, vi.doc, float(vi.start), vi.start_given,
                     vi.min, vi.max, vi.decl.nominal, kind or vi.kind, vi.decl.state_priority,
                     guess_given=getattr(vi, "guess_given", False),
                     min_param=vi.min_param, max_param=vi.max_param)
        {"parameter": self.params, "input": self.inputs}.get(fv.kind, self.vars).append(fv)
        self.by_sym[vi.sym.name()] = fv
        if vi.der_sym is not None:
            self._register_der(fv, vi.der_sym)
        return fv

    def _register_der(self, fv: FlatVar, sym):
        d = FlatVar(derivative_name(fv.path), sym, derivative_unit(fv.unit), f"time derivative of {fv.path}",
                    0.0, False, kind="variable", level=fv.level + 1)
        self.vars.append(d)
        self.by_sym[sym.name()] = d

    def _flatten(self, system):
        comps = list(system.walk())
        ports: list[PortInstance] = []
        sides: list[tuple[ca.SX, ca.SX]] = []
        for comp in comps:
            where = f"{comp.path or system.name} ({type(comp).__name__})"
            for i, eq in enumerate(comp.equations()):
                for lhs, rhs in _equation_sides(eq, where):
                    sides.append((lhs, rhs))
                    self.eqs.append(Equation(None, where, str(eq)))
            for port in comp._ports.values():
                if port.owner is comp:
                    ports.append(port)
        if sides:        # the residuals lhs - rhs, all in one subtraction
            res = ca.vertsplit(ca.vertcat(*[s[0] for s in sides])
                               - ca.vertcat(*[s[1] for s in sides]))
            for eq, r in zip(self.eqs, res):
                eq.res = r
        # declarations are registered after equations() ran, so every der() symbol exists
        for comp in comps:
            for vi in comp._decls.values():
                self._register(vi)
        # connection sets (union-find over ports)
        parent = {id(p): id(p) for p in ports}

        def root(k):
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        for comp in comps:
            for conn in comp._connections:
                for p in conn:
                    if id(p) not in parent:
                        raise ModelError(f"{comp.path or system.name}: port {p.path} belongs to a "
                                         "component that is not part of this system")
                for p in conn[1:]:
                    parent[root(id(p))] = root(id(conn[0]))
        sets: dict[int, list[PortInstance]] = {}
        for p in ports:
            sets.setdefault(root(id(p)), []).append(p)
        for group in sets.values():
            self._connection_equations(group, system)
        for comp in comps:
            prefix = f"{comp.path}." if comp.path else ""
            for name, (expr, unit, doc) in comp._outputs.items():
                self.outputs.append((prefix + name, expr, unit, doc))

    def _connection_equations(self, group, system):
        ctype = group[0].type
        is_signal = ctype.causality is not None
        if is_signal:
            sources = [p for p in group if p.type.causality == "output"]
            if len(sources) > 1:
                raise ModelError("signal outputs connected together: "
                                 + ", ".join(p.path for p in sources))
            if not sources:       # only inputs: one model input shared by all of them
                first = group[0]
                for name, vi in first.vars.items():
                    self._register(vi, kind="input")
                    for other in group[1:]:
                        self._register(other.vars[name])
                        self.eqs.append(Equation(other.vars[name].sym - vi.sym,
                                                 f"connection {other.path} = {first.path}",
                                                 f"{other.path}.{name} == {first.path}.{name}"))
                return
        for p in group:
            for vi in p.vars.values():
                self._register(vi)
        names = "(" + ", ".join(p.path for p in group) + ")"
        for name, decl in ctype.declarations().items():
            through = type(decl).__name__ == "Through"
            syms = [p.vars[name].sym for p in group]
            if through:
                what = "unconnected port" if len(group) == 1 else "connection"
                self.eqs.append(Equation(ca.sum1(ca.vertcat(*syms)), f"{what} {names}",
                                         f"sum of {name} over {names} == 0"))
            else:
                for p, s in zip(group[1:], syms[1:]):
                    self.eqs.append(Equation(s - syms[0], f"connection {names}",
                                             f"{p.path}.{name} == {group[0].path}.{name}"))


def _close_paths(path: str, paths: list[str], n: int = 6) -> list[str]:
    """Up to ``n`` of ``paths`` resembling ``path``: case-insensitive exact matches first, then
    :func:`difflib.get_close_matches` on the lower-cased paths, then paths with the same last
    name (a parameter of another component)."""
    lower: dict[str, list[str]] = {}
    for q in paths:
        lower.setdefault(q.lower(), []).append(q)
    close = list(lower.get(path.lower(), []))
    for low in difflib.get_close_matches(path.lower(), list(lower), n=n, cutoff=0.6):
        close.extend(q for q in lower[low] if q not in close)
    leaf = path.lower().rsplit(".", 1)[-1]
    close.extend(q for q in paths if q.lower().rsplit(".", 1)[-1] == leaf and q not in close)
    return close[:n]


# ----------------------------------------------------------------------------- compiled model
def check_param_map(params):
    """TypeError unless ``params`` is None or a mapping {path: value}."""
    if params is not None and not hasattr(params, "items"):
        raise TypeError(f"params must be a mapping {{path: value}}, not {type(params).__name__} "
                        f"({str(params)[:80]}); e.g. params={{'orifice.A': 2e-5}}")
    for key in params or ():
        if not isinstance(key, str):
            raise TypeError(f"params: key {key!r} ({type(key).__name__}) is not a parameter "
                            "path; keys are dotted strings, e.g. params={'orifice.A': 2e-5}")


@dataclass
class CompiledModel:
    """``der(x) = ode``, ``0 = alg``; every variable as an expression of (t, x, z, u, p)."""

    name: str
    t: ca.SX
    x: ca.SX
    z: ca.SX
    u: ca.SX
    p: ca.SX
    ode: ca.SX
    alg: ca.SX
    states: list[FlatVar]
    algebraics: list[FlatVar]
    inputs: list[FlatVar]
    params: list[FlatVar]
    variables: list[FlatVar]          # every variable of the flat model (results)
    var_exprs: ca.SX                  # their values as expressions of (t, x, z, u, p)
    outputs: list[tuple[str, str, str]]   # (name, unit, doc)
    out_exprs: ca.SX
    residual_eqs: list[Equation]      # the implicit equations behind alg
    log: list[str] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    description: str = ""
    default_experiment: dict = field(default_factory=dict)
    steady_hints: list = field(default_factory=list)   # [(held path, (decided paths))]
    # the eliminated blocks' state-dependent pivots: [(block, pivot variable, ratio at the
    # start values)] and their |pivot| / column max as expressions of (t, x, z, u, p)
    # (see pivot_degradations)
    pivot_names: list = field(default_factory=list)
    pivot_exprs: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    # (residuals, their unknowns, the unknowns' values, equations, paths): see blt_and_tear
    algebraic_part: tuple = field(default=(), repr=False)
    cache: dict = field(default_factory=dict, repr=False)

    def sync(self) -> "CompiledModel":
        """Take the current parameter values of the System this model was compiled from.

        Raises :class:`~hydroflex.core.ModelError` if that System's structure or start values
        changed since (then this model no longer describes it: simulate the System, or
        ``compile_model(system)`` again).  A model without a live System (unpickled, loaded
        from the disk cache) is left as it is.
        """
        src = self.cache.get("source")
        system = src["system"]() if src is not None else None
        if system is None:
            return self
        if not _source_is_current(system, src):
            raise ModelError(f"model {self.name!r} was compiled before its System changed "
                             "(a component or connection added, or a start value set); "
                             "simulate the System itself, or compile_model(system) again")
        return self.take_parameters(src)

    def take_parameters(self, src) -> "CompiledModel":
        """The parameter values of the System in ``src`` (``cache["source"]``), its structure
        and start values checked by the caller."""
        for fv, vi in zip(self.params, src["params"]):
            fv.start = float(vi.start)
        return self

    @property
    def is_ode(self) -> bool:
        return self.z.numel() == 0

    def param_index(self, path: str) -> int:
        for i, fv in enumerate(self.params):
            if fv.path == path:
                return i
        close = _close_paths(path, [fv.path for fv in self.params])
        raise ModelError(f"model {self.name!r} has no parameter {path!r}"
                         + (f"; did you mean one of {close}?" if close else ""))

    def param_values(self, overrides: dict | None = None) -> np.ndarray:
        """Parameter vector with ``{path: value}`` overrides, each checked against its bounds."""
        from .core import check_number
        values = np.array([fv.start for fv in self.params], dtype=float)
        check_param_map(overrides)
        for path, v in (overrides or {}).items():
            i = self.param_index(path)
            values[i] = check_number(f"parameter {path}", v, self.params[i].min,
                                      self.params[i].max)
        return values

    def function(self, name: str) -> ca.Function:
        """Cached CasADi functions of (t, x, z, u, p): 'ode', 'alg', 'vars', 'out'."""
        if name not in self.cache:
            args = [self.t, self.x, self.z, self.u, self.p]
            names = ["t", "x", "z", "u", "p"]
            expr = {"ode": self.ode, "alg": self.alg, "vars": self.var_exprs,
                    "out": self.out_exprs}[name]
            self.cache[name] = ca.Function(name, args, [ca.densify(expr)], names, [name])
        return self.cache[name]

    def pivot_degradations(self, grid, X, Z, U, p, limit: float = PIVOT_WARN_RATIO,
                           points: int = PIVOT_CHECK_POINTS) -> list:
        """[(block, pivot variable, time, ratio, ratio at the start values the pivots were
        chosen at)]: each pivot of an eliminated linear block whose ``|pivot| / max |column
        entry|`` falls below ``limit`` on the trajectory (X, Z, U at the times ``grid``), at
        its smallest; [] without any.  Points where X or Z is not finite are skipped.

        The pivot order of ``linear_blocks="eliminate"`` is chosen once at the start values
        (each pivot at >= 0.1 of its column there); this is the run-time check that it still
        suits the configurations the run went through.  It looks at ``points`` output points
        spread evenly over the run, the first and the last included (the configuration moves
        slowly against the output grid; a pivot passing through zero between two of them is
        not seen)."""
        names = self.pivot_names
        nt = int(np.size(grid))
        if not names or nt == 0:
            return []
        k = np.unique(np.linspace(0, nt - 1, min(nt, points)).round().astype(int))
        key = ("pivots", k.size)
        if key not in self.cache:
            f = ca.Function("pivots", [self.t, self.x, self.z, self.u, self.p],
                            [ca.densify(self.pivot_exprs)])
            self.cache[key] = f.map(k.size)
        g = np.asarray(grid, float)[k]
        R = self.cache[key](g[None, :], X[:, k], Z[:, k] if Z.size else np.zeros((0, k.size)),
                            U[:, k], p)
        R = np.asarray(R, float).reshape(len(names), k.size)
        R = np.where(np.isfinite(R), R, 0.0)        # 0/0 at a vanished column: degraded
        finite = np.isfinite(X[:, k]).all(axis=0) & np.isfinite(Z[:, k]).all(axis=0)
        R[:, ~finite] = np.inf
        out = []
        for i in np.flatnonzero(R.min(axis=1) < limit):
            j = int(np.argmin(R[i]))
            out.append((names[i][0], names[i][1], float(g[j]), float(R[i, j]), names[i][2]))
        return out

    def summary(self) -> str:
        """States, algebraic variables, parameters, equation counts and index-reduction steps."""
        stale = ""
        try:
            self.sync()
        except ModelError as err:
            stale = f"STALE: {err}\n"
        lines = [f"{stale}model {self.name}: {self.stats.get('equations', '?')} equations after "
                 f"flattening, {len(self.states)} states, {len(self.algebraics)} algebraic "
                 f"variables (solver sees {'an ODE' if self.is_ode else 'a DAE'}), "
                 f"{len(self.params)} parameters, {len(self.inputs)} inputs, "
                 f"{len(self.outputs)} outputs; compiled in {self.stats.get('seconds', 0):.3f} s"]
        section = lambda title, items: lines.extend([title] + [f"  {s}" for s in items])
        if "linear_blocks" in self.stats:
            lines.append(self.stats["linear_blocks"])
        section("states:", [f"{v.path} [{v.unit}] start {v.start:g}" if not is_angle(v.unit)
                            else f"{v.path} start {format_value(v.start, v.unit)}"
                            for v in self.states])
        section("algebraic variables:", [f"{v.path} [{v.unit}]" for v in self.algebraics])
        section("inputs:", [f"{v.path} [{v.unit}]" for v in self.inputs])
        section("parameters:", [f"{v.path} = {format_value(v.start, v.unit)}  {v.doc}"
                                for v in self.params])
        section("outputs:", [f"{n} [{u}]  {d}" for n, u, d in self.outputs])
        section("compilation log:", self.log)
        return "\n".join(lines)

    def __str__(self):
        return self.summary()


def steady_hints(system: Component) -> list:
    """The components' :meth:`~hydroflex.core.Component.steady_hints` as dotted paths:
    [(held path, (paths it decides))], for :func:`hydroflex.initialize.initial_point`."""
    out = []
    for comp in system.walk():
        prefix = f"{comp.path}." if comp.path else ""
        for held, decided in comp.steady_hints().items():
            out.append((prefix + held, tuple(prefix + d for d in decided)))
    return out


def start_fingerprint(system: Component, instances: list | None = None) -> tuple:
    """The start values of ``system``'s variables (and whether each was given) with its
    structure count: what a compiled model depends on besides parameter values (start values
    steer the choice of states and pivots and the scaling).  ``instances``: the System's
    non-parameter :class:`VarInstance` objects as :func:`start_instances` gave them at this
    structure count (saves the walk; the start values are read each time)."""
    if instances is None:
        instances = start_instances(system)
    return (system.generation, tuple((vi.start, vi.start_given, vi.guess_given)
                                     for vi in instances))


def _source_is_current(system: Component, src: dict) -> bool:
    """True while ``system`` has the structure and start values that ``src`` (a compiled
    model's ``cache["source"]``) was compiled from; its kept instances are read only at the
    same structure count, where they are still the System's."""
    return system.generation == src["starts"][0] and \
        start_fingerprint(system, src["start_instances"]) == src["starts"]


def start_instances(system: Component) -> list:
    """The non-parameter :class:`VarInstance` objects of ``system`` in ``declared()`` order
    (fixed while ``system.generation`` is: every structural change bumps it)."""
    return [vi for vi in system.declared() if vi.kind != "parameter"]


LINEAR_BLOCK_MODES = ("auto", "eliminate", "solver")


def check_linear_blocks(linear_blocks: str) -> str:
    """``linear_blocks`` if it is one of :data:`LINEAR_BLOCK_MODES` (ModelError otherwise)."""
    if not isinstance(linear_blocks, str) or linear_blocks not in LINEAR_BLOCK_MODES:
        raise ModelError(f"linear_blocks must be one of {', '.join(map(repr, LINEAR_BLOCK_MODES))}"
                         f", not {linear_blocks!r}")
    return linear_blocks


def compile_model(system: Component, *, alias: bool = True, max_linear_block: int = 8,
                  linear_blocks: str = "auto") -> CompiledModel:
    """Compile ``system``; cached on it and always current.

    ``linear_blocks``: what becomes of a linear block larger than ``max_linear_block`` (the
    multibody accelerations and constraint forces): ``"eliminate"`` solves it in the generated
    code by a sparse LU whose pivots are chosen at the start values
    (:func:`hydroflex.eliminate.sparse_lu_solve`), so the solver never sees it; ``"solver"``
    leaves its unknowns to IDAS as algebraic variables; ``"auto"`` (default) decides per
    block by :class:`hydroflex.eliminate.BlockEstimate`: eliminated while
    ``min(derivative rows, unknowns read) x LU operations / block size`` is at most
    :data:`hydroflex.eliminate.AUTO_WORK_PER_UNKNOWN` (170: the loaders' mechanism block, 111,
    and GBE chains up to 22 elements, 166, are eliminated; longer chains, 40 elements: 337,
    stay with the solver, where they run 2x faster).  ``model.stats["linear_block_choices"]``
    and :meth:`CompiledModel.summary` give each block's figures and the choice.

    The cache is keyed by the System's structure and start values (:func:`start_fingerprint`):
    after ``add``/``connect``/``set_start(...)`` the next call compiles again.  A parameter
    value changed on the System (``s.o.set(A=...)``, ``s.o.A = ...``) needs no recompilation
    (parameters are CasADi symbols): the cached model takes the new value.
    """
    if not isinstance(system, Component):
        raise TypeError(f"compile_model(system): expected a System, not {type(system).__name__} "
                        f"{str(system)[:60]!r}" + ("; a shipped model by name: "
                                                   "hydroflex.load_model(name)"
                                                   if isinstance(system, str) else ""))
    key = (alias, max_linear_block, check_linear_blocks(linear_blocks))
    cached = system.__dict__.get("_compiled")
    if cached is not None and cached.stats.get("key") == key:
        src = cached.cache.get("source")
        if src is not None and _source_is_current(system, src):
            return cached.take_parameters(src)      # the start values just checked
    t0 = _time.perf_counter()
    with stage(f"compiling {system.name}"):
        model = _Compiler(system, alias, max_linear_block, linear_blocks).run()
    model.stats.update(seconds=_time.perf_counter() - t0, key=key)
    params = {vi.sym.name(): vi for vi in system.declared() if vi.kind == "parameter"}
    instances = start_instances(system)
    model.cache["source"] = {"system": weakref.ref(system),
                             "starts": start_fingerprint(system, instances),
                             "start_instances": instances,
                             "params": [params[fv.sym.name()] for fv in model.params]}
    system.__dict__["_compiled"] = model
    return model


def compile_reference(system: Component, *, alias: bool = True, max_linear_block: int = 8,
                       linear_blocks: str = "eliminate") -> CompiledModel:
    """``system`` compiled by the reference implementation of the stages that
    :func:`compile_model` batches (alias elimination and BLT one equation and one block at a
    time, with CasADi calls on each): slower, the same model; not cached (for tests)."""
    return _Compiler(system, alias, max_linear_block, check_linear_blocks(linear_blocks),
                     reference=True).run()


class _Compiler:
    def __init__(self, system, alias, max_linear_block, linear_blocks="auto",
                 reference=False):
        self.system, self.use_alias, self.max_block = system, alias, max_linear_block
        self.reference = reference          # the one-equation-at-a-time stages (tests)
        self.linear_blocks = linear_blocks
        self.elimination_stats = []
        self.block_choices: list[dict] = []     # linear_blocks="auto": each block's figures
        # (block, pivot variable, its ratio at the start values) and the ratio's expression
        self.pivot_names: list[tuple[str, str, float]] = []
        self.pivot_exprs: list[ca.SX] = []
        self.log: list[str] = []

    # -- helpers
    def name_map(self):
        # cached: by_sym only grows (index reduction adds derivatives)
        if getattr(self, "_names", (None, -1))[1] != len(self.flat.by_sym):
            self._names = ({fv.sym.name(): fv.path for fv in self.flat.by_sym.values()},
                           len(self.flat.by_sym))
        return self._names[0]

    def describe_vars(self, idx):
        return ", ".join(sorted(self.V[j].path for j in idx))

    def run(self) -> CompiledModel:
        flat = self.flat = Flat(self.system)
        n_eq0 = len(flat.eqs)
        self.log.append(f"flatten: {len(flat.vars)} variables (with derivatives), "
                        f"{len(flat.params)} parameters, {len(flat.inputs)} inputs, {n_eq0} equations")
        self.aliases: dict[str, ca.SX] = {}       # sym name -> expression
        if self.use_alias:
            if self.reference:
                self.eliminate_aliases_reference()
            else:
                self.eliminate_aliases()
        self.setup_structure()
        self.check_structure()
        self.pantelides()
        self.select_states()
        model = self.blt_and_tear()
        model.stats["equations"] = n_eq0
        model.stats["linear_blocks"] = self.block_report
        model.stats["linear_blocks_resolved"] = self.resolved
        if self.linear_blocks == "auto":
            model.stats["linear_block_choices"] = self.block_choices
        return model

    def resolved_linear_blocks(self) -> str:
        """What ``linear_blocks`` came to: "eliminate" or "solver" (every block chosen alike
        by "auto"; the mode itself otherwise), "mixed", or "none" (no block was weighed)."""
        if self.linear_blocks != "auto":
            return self.linear_blocks
        chosen = {c["choice"] for c in self.block_choices}
        return chosen.pop() if len(chosen) == 1 else ("mixed" if chosen else "none")

    # -- 2. alias elimination
    def eliminate_aliases(self):
        """Alias elimination, equation by equation in flattening order, as
        :meth:`eliminate_aliases_reference` does it, but decided on numbers: one Jacobian of
        all equations gives each equation's unknowns and (constant) coefficients, the aliases
        are kept as ``a = alpha * root + offset`` (alpha a number, the offset a combination of
        the equations' parameter parts), and the expressions are built once at the end.  An
        equation where substituting the aliases could cancel terms (two of its unknowns are
        aliases of one variable, or one is an alias of parameters alone), or where the choice
        of variable depends on the order CasADi lists the symbols (a tie), takes the reference
        path on its substituted residual."""
        flat = self.flat
        eqs = flat.eqs
        if not eqs:
            return self.eliminate_aliases_reference()
        known_der = {fv.path[4:-1] for fv in flat.vars if fv.level > 0}
        diffed = {fv.sym.name() for fv in flat.vars if fv.level == 0 and fv.path in known_der}
        V = flat.vars
        nv, n_eq = len(V), len(eqs)
        X = ca.vertcat(*[fv.sym for fv in V])
        R = ca.vertcat(*[e.res for e in eqs])
        TU = ca.vertcat(time, *[fv.sym for fv in flat.inputs])
        P = ca.vertcat(*[fv.sym for fv in flat.params]) if flat.params else ca.SX(0, 1)
        # each equation's unknowns; the coefficients (constant or not, and their values) of
        # the equations with at most two (only those can be aliases without a cancellation)
        sr, sc = ca.jacobian_sparsity(R, X).get_triplet()
        rows: list[list[tuple[int, float | None]]] = [[] for _ in range(n_eq)]
        for r, c in zip(sr, sc):
            rows[r].append((c, None))
        few = [k for k in range(n_eq) if len(rows[k]) <= 2]
        if few:
            J = ca.jacobian(R[few], X)
            jr, jc = J.sparsity().get_triplet()
            Jnz = J.nz[:]
            everything = ca.vertcat(X, P, TU)
            nonconst = set(ca.jacobian_sparsity(Jnz, everything).get_triplet()[0])
            jval = np.asarray(ca.Function("jval", [everything], [Jnz])(
                np.zeros(everything.numel())), float).ravel()
            coef = {(few[r], c): None if m in nonconst else float(jval[m])
                    for m, (r, c) in enumerate(zip(jr, jc))}
            for k in few:
                rows[k] = [(c, coef.get((k, c))) for c, _ in rows[k]]
        tdep = set(ca.jacobian_sparsity(R, TU).get_triplet()[0])
        R0 = ca.substitute(R, X, ca.DM.zeros(nv))
        basis = [R0]                     # offsets are combinations of these SX entries
        n_basis = n_eq
        alpha: dict[int, float] = {}     # aliased variable -> alpha, root (-1: none), offset
        root: dict[int, int] = {}
        offset: dict[int, dict[int, float]] = {}
        users: dict[int, set[int]] = {}
        keep: list[Equation] = []
        unknown = {fv.sym.name() for fv in V}
        vidx = {fv.sym.name(): i for i, fv in enumerate(V)}
        score = [self._keep_score(fv.sym, diffed) for fv in V]

        def add(acc, coef, off):
            for b, w in off.items():
                acc[b] = acc.get(b, 0.0) + coef * w

        def make_alias(v, o, cv_v, cv_o, rest):
            """v = -(cv_o * o + rest) / cv_v, rest a combination of the basis."""
            a = -cv_o / cv_v if o >= 0 else 0.0
            off = {b: -w / cv_v for b, w in rest.items()}
            for u in users.pop(v, ()):
                add(offset[u], alpha[u], off)
                alpha[u] *= a
                root[u] = o
                if o >= 0:
                    users.setdefault(o, set()).add(u)
            alpha[v], root[v], offset[v] = a, o, off
            if o >= 0:
                users.setdefault(o, set()).add(v)
            unknown.discard(V[v].sym.name())

        def expressions(idx):
            """The current alias expressions of the variables ``idx`` (SX column)."""
            ri, ci, av, mi, mj, mv, xi, xj, xv = [], [], [], [], [], [], [], [], []
            for k, u in enumerate(idx):
                if root[u] >= 0:
                    ri.append(k), ci.append(root[u]), av.append(alpha[u])
                for b, w in offset[u].items():
                    if b < n_eq:
                        mi.append(k), mj.append(b), mv.append(w)
                    else:
                        xi.append(k), xj.append(b - n_eq), xv.append(w)
            A = ca.DM.triplet(ri, ci, ca.DM(av), len(idx), nv)
            M = ca.DM.triplet(mi, mj, ca.DM(mv), len(idx), n_eq)
            out = ca.mtimes(A, X) + ca.mtimes(M, R0)
            if xi:      # the parameter parts of aliases found on the reference path
                if len(basis) > 1:           # (a few: one vertcat of them, when new)
                    basis[1:] = [ca.vertcat(*basis[1:])]
                out += ca.mtimes(ca.DM.triplet(xi, xj, ca.DM(xv), len(idx), n_basis - n_eq),
                                 basis[1])
            return out

        n_alias = 0
        for k, eq in enumerate(eqs):
            fast = True
            roots: dict[int, float | None] = {}
            for u, c in rows[k]:
                if u in alpha:
                    w = root[u]
                    c = None if c is None else alpha[u] * c
                else:
                    w = u
                if w < 0 or w in roots:         # a cancellation is possible
                    fast = False
                    break
                roots[w] = c
            if fast:
                vs = list(roots)
                cv = list(roots.values())
                if len(vs) not in (1, 2) or any(c is None or c == 0 for c in cv) or \
                        (len(vs) == 2 and abs(abs(cv[0]) - abs(cv[1])) > 1e-14 * abs(cv[0])) \
                        or k in tdep:
                    keep.append(eq)
                    continue
                if len(vs) == 2 and score[vs[0]] == score[vs[1]]:
                    # a tie: the first in CasADi's order of symbols is eliminated
                    if any(u in alpha for u, _ in rows[k]):
                        fast = False            # (its order after the substitution)
                    else:
                        first = next(vidx[s.name()] for s in ca.symvar(eq.res)
                                     if s.name() in vidx)
                        j = vs.index(first)
                else:
                    j = min(range(len(vs)), key=lambda i: score[vs[i]])
                if fast:
                    v = vs[j]
                    if V[v].sym.name() in diffed or V[v].level > 0:
                        keep.append(eq)
                        continue
                    rest = {k: 1.0}
                    for u, c in rows[k]:
                        if u in alpha:
                            add(rest, c, offset[u])
                    o = vs[1 - j] if len(vs) == 2 else -1
                    make_alias(v, o, cv[j], cv[1 - j] if o >= 0 else 0.0, rest)
                    n_alias += 1
                    continue
            # the reference path on the substituted residual
            r = eq.res
            sub = [u for u, _ in rows[k] if u in alpha]
            if sub:
                r = ca.substitute(r, ca.vertcat(*[V[u].sym for u in sub]), expressions(sub))
            vs = [s for s in ca.symvar(r) if s.name() in unknown]
            parts = self._alias_parts(r, vs, diffed)
            if parts is None:
                keep.append(Equation(r, eq.origin, eq.text, eq.level))
                continue
            v, o, cv_v, cv_o, rest = parts
            basis.append(rest)
            make_alias(vidx[v.name()], -1 if o is None else vidx[o.name()], cv_v, cv_o,
                       {n_basis: 1.0})
            n_basis += 1
            n_alias += 1
        # substitute all aliases into the kept equations in one pass
        idx = list(alpha)
        if idx:
            vals = expressions(idx)
            self.aliases = dict(zip([V[u].sym.name() for u in idx], ca.vertsplit(vals)))
            if keep:
                res = ca.vertsplit(ca.substitute(ca.vertcat(*[e.res for e in keep]),
                                                 ca.vertcat(*[V[u].sym for u in idx]), vals))
                keep = self._after_aliases(keep, res)
        flat.eqs = keep
        self.log.append(f"aliases: {n_alias} variables eliminated by trivial equations")

    def _after_aliases(self, keep, res):
        """The equations ``keep`` with their residuals ``res`` after alias substitution: those
        that became 0 == 0 dropped, one that became c == 0 (c != 0) refused by name."""
        out = []
        for r, e in zip(res, keep):
            r = ca.simplify(r) if r.is_constant() else r
            if r.is_constant():
                if abs(float(r)) > 0:
                    raise StructureError(f"equation reduces to {float(r):g} == 0 after alias "
                                         f"elimination: {e.describe(self.name_map())}")
                continue
            out.append(Equation(r, e.origin, e.text, e.level))
        return out

    def eliminate_aliases_reference(self):
        """Alias elimination one equation at a time with CasADi calls on each (the reference
        :meth:`eliminate_aliases` is tested against)."""
        flat = self.flat
        known_der = {fv.path[4:-1] for fv in flat.vars if fv.level > 0}
        diffed = {fv.sym.name() for fv in flat.vars if fv.level == 0 and fv.path in known_der}
        unknown = {fv.sym.name() for fv in flat.vars}
        keep = []
        n_alias = 0
        users: dict[str, set[str]] = {}
        for eq in flat.eqs:
            r = eq.res
            if self.aliases:
                syms = [s for s in ca.symvar(r) if s.name() in self.aliases]
                if syms:
                    r = ca.substitute(r, ca.vertcat(*syms),
                                      ca.vertcat(*[self.aliases[s.name()] for s in syms]))
            vs = [s for s in ca.symvar(r) if s.name() in unknown]
            target = self._alias_target(r, vs, diffed)
            if target is None:
                keep.append(Equation(r, eq.origin, eq.text, eq.level))
                continue
            v, expr = target
            # re-express earlier aliases that pointed at v (users: symbol -> the aliases
            # whose expression contains it, so this is not a scan over all aliases)
            expr_syms = [s.name() for s in ca.symvar(expr)]
            for k in users.pop(v.name(), ()):
                if k in self.aliases:
                    self.aliases[k] = ca.substitute(self.aliases[k], v, expr)
                    for n in expr_syms:
                        users.setdefault(n, set()).add(k)
            self.aliases[v.name()] = expr
            for n in expr_syms:
                users.setdefault(n, set()).add(v.name())
            unknown.discard(v.name())
            n_alias += 1
        # substitute all aliases into the kept equations in one pass
        if self.aliases:
            names = list(self.aliases)
            syms = ca.vertcat(*[flat.by_sym[n].sym for n in names])
            vals = ca.vertcat(*[self.aliases[n] for n in names])
            res = ca.substitute(ca.vertcat(*[e.res for e in keep]), syms, vals) if keep else ca.SX()
            keep = self._after_aliases(keep, [res[k] for k in range(len(keep))])
        flat.eqs = keep
        self.log.append(f"aliases: {n_alias} variables eliminated by trivial equations")

    def _alias_target(self, r, vs, diffed):
        """(var, expression) if r is a = +-b + c or a = c (c: parameters only), else None."""
        parts = self._alias_parts(r, vs, diffed)
        if parts is None:
            return None
        v, o, cv_v, cv_o, rest = parts
        others = cv_o * o if o is not None else ca.SX(0)
        return v, -(others + rest) / cv_v

    def _alias_parts(self, r, vs, diffed):
        """(var, other var or None, their coefficients, the parameter part) of an alias
        equation ``cv_v var + cv_o other + rest = 0`` (see :meth:`_alias_target`), or None."""
        if len(vs) not in (1, 2) or not ca.is_linear(r, ca.vertcat(*vs)):
            return None
        coeffs = [ca.jacobian(r, v) for v in vs]
        if not all(c.is_constant() for c in coeffs):
            return None
        cv = [float(c) for c in coeffs]
        if any(c == 0 for c in cv):      # a variable that cancels out: not a plain alias
            return None
        if len(vs) == 2 and abs(abs(cv[0]) - abs(cv[1])) > 1e-14 * abs(cv[0]):
            return None
        rest = ca.substitute(r, ca.vertcat(*vs), ca.DM.zeros(len(vs)))
        if "_input_names" not in self.__dict__:         # the same set for every equation
            self._input_names = {fv.sym.name() for fv in self.flat.inputs}
        inputs = self._input_names
        if ca.depends_on(rest, time) or any(s.name() in inputs for s in ca.symvar(rest)):
            return None
        # choose which variable to eliminate: never a differentiated one or a derivative
        order = sorted(range(len(vs)), key=lambda k: self._keep_score(vs[k], diffed))
        k = order[0]
        v = vs[k]
        if v.name() in diffed or self.flat.by_sym[v.name()].level > 0:
            return None
        o = vs[1 - k] if len(vs) == 2 else None
        return v, o, cv[k], cv[1 - k] if o is not None else 0.0, rest

    def _keep_score(self, s, diffed):
        fv = self.flat.by_sym[s.name()]
        # lower score = eliminated first: plain port variables before component variables
        return (s.name() in diffed, fv.level > 0, fv.start_given, fv.path.count(".") <= 1 and
                "." not in fv.path.split(".")[-1], -len(fv.path))

    # -- 3. structure
    def setup_structure(self):
        flat = self.flat
        elim = set(self.aliases)
        self.V: list[FlatVar] = [fv for fv in flat.vars if fv.sym.name() not in elim]
        self.vindex = {fv.sym.name(): j for j, fv in enumerate(self.V)}
        # derivative links
        by_path = {fv.path: j for j, fv in enumerate(self.V)}
        self.A = [-1] * len(self.V)
        for j, fv in enumerate(self.V):
            if fv.level > 0:
                base = by_path.get(fv.path[4:-1])
                if base is None:
                    raise ModelError(f"internal: derivative {fv.path} without its variable")
                self.A[base] = j
        for j, fv in enumerate(self.V):
            fv.base = j if fv.level == 0 else -1
        for j, fv in enumerate(self.V):
            if self.A[j] >= 0:
                k, lvl = self.A[j], 1
                while k >= 0:
                    self.V[k].base, self.V[k].level = j, lvl
                    k, lvl = self.A[k], lvl + 1
        self.E = list(flat.eqs)
        self.inc = [self.incidence(e.res) for e in self.E]

    def incidence(self, res) -> set[int]:
        return {self.vindex[s.name()] for s in ca.symvar(res) if s.name() in self.vindex}

    def check_structure(self):
        """Counts and a perfect matching on variable families (a variable and its derivatives)."""
        fam = lambda j: self.V[j].base
        families = sorted({fam(j) for j in range(len(self.V))})
        finc = [{fam(j) for j in s} for s in self.inc]
        n_e, n_v = len(self.E), len(families)
        mc, mr = graph.max_matching(finc, n_e)
        if len(mr) == n_e == n_v:
            return
        over_r, over_c, under_r, under_c = graph.dulmage_mendelsohn(finc, n_e, families, mc, mr)
        names = self.name_map()
        msg = [f"model {self.flat.name!r} is not well determined: {n_e} equations for {n_v} "
               "unknowns" + (" (a structurally singular subset)" if n_e == n_v else "")]
        if over_r:
            msg.append(f"over-determined: {len(over_r)} equations for {len(over_c)} variables "
                       f"[{self.describe_vars(over_c)}]:")
            msg += ["    " + self.E[i].describe(names) for i in sorted(over_r)[:12]]
        if under_c:
            msg.append(f"under-determined: no equation left for "
                       f"[{self.describe_vars(c for c in under_c if c not in mc)}]; "
                       f"involved: [{self.describe_vars(under_c)}] in equations:")
            msg += ["    " + self.E[i].describe(names) for i in sorted(under_r)[:12]]
        raise StructureError("\n".join(msg))

    # -- 4. Pantelides
    def new_derivative(self, j: int) -> int:
        fv = self.V[j]
        sym = ca.SX.sym(derivative_name(fv.path))
        d = FlatVar(derivative_name(fv.path), sym, derivative_unit(fv.unit), f"time derivative of {fv.path}",
                    0.0, False, level=fv.level + 1, base=fv.base)
        self.V.append(d)
        self.vindex[sym.name()] = len(self.V) - 1
        self.flat.by_sym[sym.name()] = d
        self.A.append(-1)
        self.A[j] = len(self.V) - 1
        return self.A[j]

    def differentiate_rows(self, rows: list[int]):
        """:meth:`differentiate` each of ``rows`` in turn (the same derivatives and
        equations, in the same order), with one ``jtimes`` and one time Jacobian for all."""
        if len(set(rows)) != len(rows) or len(rows) < 2:
            for r in rows:
                self.differentiate(r)
            return
        js_of = []
        for i in rows:
            js = sorted(self.inc[i])
            for j in js:
                if self.A[j] < 0:
                    self.new_derivative(j)
            js_of.append(js)
        res = ca.vertcat(*[self.E[i].res for i in rows])
        if self.flat.inputs:
            if "_input_vector" not in self.__dict__:
                self._input_vector = ca.vertcat(*[fv.sym for fv in self.flat.inputs])
            hit = set(ca.jacobian_sparsity(res, self._input_vector).get_triplet()[0])
            if hit:
                self.differentiate(rows[min(hit)])        # raises, naming the input
                raise StructureError("internal: an input in a differentiated equation")
        js = sorted({j for s in js_of for j in s})
        v = ca.vertcat(*[self.V[j].sym for j in js])
        dv = ca.vertcat(*[self.V[self.A[j]].sym for j in js])
        dres = ca.vertsplit(ca.jtimes(res, v, dv) + ca.jacobian(res, time))
        for i, d in zip(rows, dres):
            eq = self.E[i]
            self.E.append(Equation(d, eq.origin, eq.text, eq.level + 1))
            self.inc.append(self.incidence(d))
            self.B.append(-1)
            self.B[i] = len(self.E) - 1

    def differentiate(self, i: int) -> int:
        eq = self.E[i]
        js = sorted(self.inc[i])
        for j in js:
            if self.A[j] < 0:
                self.new_derivative(j)
        syms = [s for s in ca.symvar(eq.res) if s.name() in self.flat.by_sym
                and self.flat.by_sym[s.name()].kind == "input"]
        if syms:
            raise StructureError(f"index reduction would differentiate the input "
                                 f"{self.flat.by_sym[syms[0].name()].path} in "
                                 f"{eq.describe(self.name_map())}; give its derivative as a "
                                 "separate input or add a filter")
        v = ca.vertcat(*[self.V[j].sym for j in js])
        dv = ca.vertcat(*[self.V[self.A[j]].sym for j in js])
        dres = ca.jtimes(eq.res, v, dv) + ca.jacobian(eq.res, time)
        self.E.append(Equation(dres, eq.origin, eq.text, eq.level + 1))
        self.inc.append(self.incidence(dres))
        self.B.append(-1)
        self.B[i] = len(self.E) - 1
        return self.B[i]

    def pantelides(self):
        sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(self.E) + 1000))
        self.B = [-1] * len(self.E)
        match_col, match_row = {}, {}
        n0 = len(self.E)
        n_diff = 0
        for k in range(n0):
            i = k
            for _ in range(50):
                seen_cols = set()
                allowed = lambda c: self.A[c] < 0
                colored_rows = []
                ok = self._augment_colored(i, allowed, match_col, match_row, seen_cols, colored_rows)
                if ok:
                    break
                for j in sorted(seen_cols):
                    self.new_derivative(j)
                if self.reference:
                    for r in colored_rows:
                        self.differentiate(r)
                else:
                    self.differentiate_rows(colored_rows)
                n_diff += len(colored_rows)
                for j in sorted(seen_cols):
                    match_col[self.A[j]] = self.B[match_col[j]]
                    match_row[self.B[match_col[j]]] = self.A[j]
                i = self.B[i]
            else:
                raise StructureError(f"index reduction did not terminate at "
                                     f"{self.E[k].describe(self.name_map())}")
        self.log.append(f"index reduction (Pantelides): {n_diff} equation(s) differentiated"
                        + "".join(f"\n    differentiated {self.E[i].describe(self.name_map())}"
                                  for i in range(n0, len(self.E))))

    def _augment_colored(self, row, allowed, match_col, match_row, seen_cols, colored_rows):
        """Augmenting path search that records the coloured rows and columns (Pantelides)."""
        colored_rows.append(row)
        for c in sorted(self.inc[row]):
            if allowed(c) and c not in match_col:
                match_col[c], match_row[row] = row, c
                return True
        for c in sorted(self.inc[row]):
            if allowed(c) and c not in seen_cols:
                seen_cols.add(c)
                if self._augment_colored(match_col[c], allowed, match_col, match_row,
                                         seen_cols, colored_rows):
                    match_col[c], match_row[row] = row, c
                    return True
        return False

    # -- 5. state selection
    def numeric_incidence(self):
        """The incidence without the entries that vanish at the start values (with the
        parameter values): states and pivots are chosen where they are nonzero there."""
        if not self.E:          # nothing left (every equation a constant or an alias)
            return []
        res = ca.vertcat(*[e.res for e in self.E])
        syms = [fv.sym for fv in self.V] + [fv.sym for fv in self.flat.params + self.flat.inputs]
        vals = [fv.start for fv in self.V] + [fv.start for fv in self.flat.params + self.flat.inputs]
        J = ca.Function("J", [ca.vertcat(*syms[:len(self.V)]), ca.vertcat(*syms[len(self.V):]),
                              time], [ca.jacobian(res, ca.vertcat(*syms[:len(self.V)]))])
        Jn = J(vals[:len(self.V)], vals[len(self.V):], 0.0)
        inc = [set() for _ in self.E]
        rows, cols = Jn.sparsity().get_triplet()
        for r, c, v in zip(rows, cols, Jn.nonzeros()):
            if v != 0 and np.isfinite(v):
                inc[r].add(c)
        return inc

    def select_states(self):
        n_e, n_v = len(self.E), len(self.V)
        cand = [j for j in range(n_v) if self.A[j] >= 0]
        noncand = [j for j in range(n_v) if self.A[j] < 0]
        n_dummy = n_e - len(noncand)
        for attempt, inc in enumerate((self.numeric_incidence(), self.inc)):
            col_inc = {j: set() for j in range(n_v)}
            for i, s in enumerate(inc):
                for j in s:
                    col_inc[j].add(i)
            mrow, mcol = {}, {}          # row -> col, col -> row
            if all(graph.augment_from_column(j, col_inc, lambda r: True, mcol, mrow)
                   for j in noncand):
                break
            if attempt == 0:
                self.log.append("state selection: singular at the start values; using the "
                                "structure alone (give guesses near the real configuration)")
        else:
            raise StructureError("structurally singular after index reduction")

        # a velocity w with an equation der(p) = w inherits the preference of its position p,
        # so that a position and its own velocity become states together
        partner = {}
        for i, inc in enumerate(self.inc):
            if len(inc) == 2 and self.E[i].level == 0:
                d, w = sorted(inc, key=lambda j: -self.V[j].level)
                if self.V[d].level == 1 and self.V[w].level == 0 and \
                        ca.is_linear(self.E[i].res, ca.vertcat(self.V[d].sym, self.V[w].sym)):
                    partner[w] = self.V[d].base

        def preference(j):
            """Sort key, lowest first made a dummy: second and higher derivatives, then no
            user-fixed start value, then lower declared state priority; ties: the variables
            declared later first; a position before its own velocity (der(p) or a w with
            der(p) = w), so that positions and their velocities stay states together."""
            fv = self.V[j]
            if j in partner:
                pos, order = partner[j], 1
            else:
                pos, order = (fv.base, fv.level) if fv.base >= 0 else (j, fv.level)
            pv = self.V[pos]
            return (order < 2, fv.start_given or pv.start_given,
                    max(fv.state_priority, pv.state_priority), -pos, order)
        dummies = []
        for j in sorted(cand, key=preference):
            if len(dummies) == n_dummy:
                break
            if graph.augment_from_column(j, col_inc, lambda r: True, mcol, mrow):
                dummies.append(j)
        if len(dummies) != n_dummy:
            raise StructureError("no consistent choice of states exists (structurally singular "
                                 "constraint equations)")
        dset = set(dummies)
        self.states = [j for j in cand if j not in dset]
        self.unknowns = noncand + dummies
        self.eq_of = mcol                 # col -> row
        if dummies:
            self.log.append("state selection: dummy (algebraic) states "
                            + self.describe_vars(j for j in dummies if self.V[j].level == 0)
                            + "".join("; dummy derivative " + self.V[j].path
                                      for j in dummies if self.V[j].level > 0))
        self.log.append("states: " + self.describe_vars(self.states))

    # -- 6. BLT ordering and explicit elimination
    def start_value(self, expr):
        """Numeric value of an expression at the start values (variables) and parameters."""
        syms = [s for s in ca.symvar(expr)]
        vals = [self.flat.by_sym[s.name()].start if s.name() in self.flat.by_sym else 0.0
                for s in syms]
        return np.asarray(ca.Function("v", [ca.vertcat(*syms)], [ca.densify(expr)])(vals)) \
            if syms else np.asarray(ca.DM(expr))

    def solve_linear(self, J, b):
        """x with J x = b, by symbolic Gaussian elimination whose row pivots are chosen by
        partial pivoting on J at the start values (a symbolic QR without pivoting loses all
        digits on blocks mixing compliances of 1e-13 with ones)."""
        n = J.shape[0]
        A = [[J[i, j] for j in range(n)] for i in range(n)]
        rhs = [b[i] for i in range(n)]
        An = np.array(self.start_value(J), dtype=float)
        for k in range(n):
            piv = k + int(np.argmax(np.abs(An[k:, k])))
            A[k], A[piv] = A[piv], A[k]
            rhs[k], rhs[piv] = rhs[piv], rhs[k]
            An[[k, piv]] = An[[piv, k]]
            for i in range(k + 1, n):
                if An[i, k] == 0 and A[i][k].is_zero():
                    continue
                f = A[i][k] / A[k][k]
                fn = An[i, k] / An[k, k] if An[k, k] != 0 else 0.0
                for j in range(k, n):
                    A[i][j] = A[i][j] - f * A[k][j]
                An[i, k:] -= fn * An[k, k:]
                rhs[i] = rhs[i] - f * rhs[k]
        x = [None] * n
        for i in reversed(range(n)):
            acc = rhs[i]
            for j in range(i + 1, n):
                if not A[i][j].is_zero():
                    acc = acc - A[i][j] * x[j]
            x[i] = acc / A[i][i]
        return ca.vertcat(*x)

    def eliminate_block(self, J, res, v, bcols, eliminated):
        """The solution of the large linear block ``res(v) = J v + r0 = 0`` as expressions
        (sparse LU, :func:`~hydroflex.eliminate.sparse_lu_solve`), or None where it is singular
        at the start values or ``linear_blocks="auto"`` leaves it to the solver (then the
        solver keeps it)."""
        r0 = ca.substitute(res, v, ca.DM.zeros(v.numel()))
        Jn = np.array(self.start_value(J), dtype=float)
        const = np.zeros(J.shape, dtype=bool)
        rr, cc = J.sparsity().get_triplet()
        if self.reference:
            unknown = {fv.sym.name() for fv in self.V} | {fv.sym.name() for fv in self.flat.inputs}
            for r, c, e in zip(rr, cc, J.nonzeros()):
                const[r, c] = not ca.depends_on(e, time) and \
                    not any(s.name() in unknown for s in ca.symvar(e))
        else:
            # an entry is constant unless it depends on time, a variable or an input: one
            # structural Jacobian of all entries
            varying = ca.vertcat(time, *[fv.sym for fv in self.V + self.flat.inputs])
            dep = set(ca.jacobian_sparsity(J.nz[:], varying).get_triplet()[0])
            for m, (r, c) in enumerate(zip(rr, cc)):
                const[r, c] = m not in dep
        first = self.V[bcols[0]].path
        try:
            sol, st = sparse_lu_solve(J, -r0, Jn, const_mask=const, batched=not self.reference)
        except EliminationError as err:
            eliminated.append(f"kept for the solver (block with {first}): {err}")
            if self.linear_blocks == "auto":
                self.block_choices.append({"block": first, "n": len(bcols),
                                           "choice": "solver", "singular": True})
            return None
        how = ""
        if self.linear_blocks == "auto":
            est = self.block_estimate(res, v, bcols, st.operations)
            self.block_choices.append({"block": first,
                                       "unknowns": [self.V[j].path for j in bcols],
                                       "n": est.n, "reads": est.reads,
                                       "rows": est.rows, "operations": est.operations,
                                       "work_per_unknown": est.work_per_unknown,
                                       "choice": est.choice})
            if est.choice == "solver":
                eliminated.append(f"kept for the solver (block with {first}): "
                                  f"{est.describe()}")
                return None
            how = f"; {est.describe()}"
        eliminated.append(f"eliminated (block with {first}): {st.describe()}{how}")
        self.elimination_stats.append(st)
        for j, ratio, ratio0 in st.pivot_ratios:
            self.pivot_names.append((first, self.V[bcols[j]].path, ratio0))
            self.pivot_exprs.append(ratio)
        return sol

    def block_estimate(self, res, v, bcols, operations) -> BlockEstimate:
        """The figures of :class:`~hydroflex.eliminate.BlockEstimate` for the block ``res(v)``:
        ``reads`` from its equations with the blocks before it substituted (they read states
        and the algebraics left implicit before it); ``rows``: the state derivatives among
        the variables that depend on the block, itself included (the BLT successors reached
        from its variables through the equations that read them)."""
        own = {s.name() for s in ca.symvar(v)}
        unknowns = {fv.sym.name() for fv in self.V}
        reads = {s.name() for s in ca.symvar(res)} & unknowns - own
        if getattr(self, "_readers", None) is None:
            readers: dict[int, list[int]] = {}
            for j in self.unknowns:
                for k in self.inc[self.eq_of[j]]:
                    readers.setdefault(k, []).append(j)     # j's equation reads k
            self._readers = readers
        reached, stack = set(bcols), list(bcols)
        while stack:
            for j in self._readers.get(stack.pop(), ()):
                if j not in reached:
                    reached.add(j)
                    stack.append(j)
        derivatives = {self.A[j] for j in self.states}
        return BlockEstimate(n=len(bcols), reads=len(reads), rows=len(reached & derivatives),
                             operations=operations)

    @staticmethod
    def tear(res, syms):
        """Solve what can be solved explicitly inside an implicit block.

        Each residual k is matched to variable k; where it is linear in that variable with a
        coefficient free of the block's unknowns, the variable is expressed explicitly and
        substituted into the rest.  Returns ({sym name: expression in the remaining (tearing)
        variables}, {k: residual of the k-th equation that stays implicit}).
        """
        left = dict(enumerate(res))
        solved: dict[int, ca.SX] = {}
        progress = True
        while progress and len(left) > 1:
            progress = False
            unknown = ca.vertcat(*[syms[k] for k in left])
            for k, r in left.items():
                c = ca.jacobian(r, syms[k])
                if ca.depends_on(c, unknown) or c.is_zero():
                    continue
                expr = -ca.substitute(r, syms[k], 0) / c
                del left[k]
                others = list(left)
                vals = ca.substitute([left[i] for i in others] + [solved[i] for i in solved],
                                     [syms[k]], [expr])
                for i, v in zip(others + list(solved), vals):
                    (left if i in left else solved)[i] = v
                solved[k] = expr
                progress = True
                break
        return {syms[k].name(): e for k, e in solved.items()}, left

    def resolve_all(self, exprs, outputs, defs):
        """``exprs`` with the explicit solutions ``defs`` substituted, and ``outputs`` with the
        aliases and then ``defs`` substituted: two ``substitute`` calls on all of them (what
        ``resolve`` does to each).  Scalar SX lists in, lists out."""
        def sub(es, table):
            names = [n for n in table]
            if not es or not names:
                return list(es)
            syms = ca.vertcat(*[self.flat.by_sym[n].sym for n in names])
            vals = ca.vertcat(*[table[n] for n in names])
            sizes = [e.numel() for e in es]
            out = ca.substitute(ca.vertcat(*[e if s == 1 else ca.vec(e) for e, s in zip(es, sizes)]),
                                syms, vals)
            if all(s == 1 for s in sizes):
                return ca.vertsplit(out)
            ends = np.cumsum(sizes)
            return [ca.reshape(out[int(b - s):int(b)], e.shape)
                    for e, s, b in zip(es, sizes, ends)]
        outputs = sub(sub(outputs, self.aliases), defs)
        return sub(exprs, defs), outputs

    def blocks_by_level(self, blocks, rows, var_of, pos, succ, defs, records, solve_block):
        """The blocks in levels (a block's level is one more than the highest of the blocks
        it uses, so the blocks of one level are independent): each level's residuals are
        resolved by one ``substitute`` (of the solutions it uses), and its scalar linear blocks (most of them) are
        solved together (one Jacobian, one linearity test, one division); the other blocks of
        the level go through ``solve_block`` one by one.  Fills ``records`` (by block)."""
        block_of = [0] * len(rows)
        for b, block in enumerate(blocks):
            for k in block:
                block_of[k] = b
        level = [0] * len(blocks)
        for b, block in enumerate(blocks):       # every block after the blocks it uses
            level[b] = 1 + max((level[block_of[s]] for k in block for s in succ[k]
                                if block_of[s] != b), default=-1)
        by_level: dict[int, list[int]] = {}
        for b in range(len(blocks)):
            by_level.setdefault(level[b], []).append(b)
        for lev in sorted(by_level):
            bs = by_level[lev]
            brows = {b: [rows[k] for k in blocks[b]] for b in bs}
            bcols = {b: [var_of[r] for r in brows[b]] for b in bs}
            allrows = [r for b in bs for r in brows[b]]
            res = ca.vertcat(*[self.E[r].res for r in allrows])
            used = [s for s in ca.symvar(res) if s.name() in defs] if defs else []
            if used:
                res = ca.substitute(res, ca.vertcat(*used),
                                    ca.vertcat(*[defs[s.name()] for s in used]))
            res = ca.vertsplit(res)
            start, at = {}, 0
            for b in bs:
                start[b], at = at, at + len(brows[b])
            scalar = [b for b in bs if len(brows[b]) == 1] if self.max_block >= 1 else []
            if scalar:
                rs = ca.vertcat(*[res[start[b]] for b in scalar])
                vs = ca.vertcat(*[self.V[bcols[b][0]].sym for b in scalar])
                J = ca.jacobian(rs, vs)
                jr, jc = J.sparsity().get_triplet()
                if len(jr) == len(scalar) and all(r == c for r, c in zip(jr, jc)):
                    d = ca.diag(J)
                    nonlinear = ca.which_depends(d, vs, 1, True)
                    sol = ca.vertsplit(-ca.substitute(rs, vs, ca.DM.zeros(len(scalar))) / d)
                    for k, b in enumerate(scalar):
                        if nonlinear[k]:
                            continue
                        defs[self.V[bcols[b][0]].sym.name()] = sol[k]
                        records[b] = {"z": [], "explicit": 1, "linear": False,
                                      "eliminated": [], "pivots": ([], [], [], [])}
            for b in bs:
                if records[b] is None:
                    r = ca.vertcat(*res[start[b]:start[b] + len(brows[b])])
                    v = ca.vertcat(*[self.V[j].sym for j in bcols[b]])
                    J = ca.jacobian(r, v)
                    records[b] = solve_block(brows[b], bcols[b], r, J, not ca.depends_on(J, v))

    def blt_and_tear(self) -> CompiledModel:
        flat = self.flat
        unk = self.unknowns
        var_of = {self.eq_of[j]: j for j in unk}          # row -> col
        rows = sorted(var_of)
        pos = {r: k for k, r in enumerate(rows)}
        succ = [[pos[self.eq_of[j]] for j in self.inc[r] if j in self.eq_of and
                 self.eq_of[j] != r] for r in rows]
        blocks = graph.tarjan(len(rows), succ)
        state_syms = [self.V[j].sym for j in self.states]
        defs: dict[str, ca.SX] = {}
        z_syms, z_info, alg, alg_eqs = [], [], [], []
        n_explicit = n_linear_blocks = 0
        sizes = []
        eliminated: list[str] = []

        def resolve(expr):
            syms = [s for s in ca.symvar(expr) if s.name() in defs]
            if not syms:
                return expr
            return ca.substitute(expr, ca.vertcat(*syms), ca.vertcat(*[defs[s.name()] for s in syms]))

        def solve_block(brows, bcols, res, J, linear):
            """One block, its residuals ``res`` resolved and ``J`` their Jacobian: what it adds
            to ``defs`` (here) and to the model (the returned record)."""
            rec = {"z": [], "explicit": 0, "linear": False, "eliminated": [], "pivots": ([], [], [], [])}
            v = ca.vertcat(*[self.V[j].sym for j in bcols])
            if linear and len(brows) <= self.max_block:
                r0 = ca.substitute(res, v, ca.DM.zeros(v.numel()))
                sol = -r0 / J if len(brows) == 1 else self.solve_linear(J, -r0)
                for k, j in enumerate(bcols):
                    defs[self.V[j].sym.name()] = sol[k]
                rec["explicit"] = len(brows)
                rec["linear"] = len(brows) > 1
                return rec
            n_piv = (len(self.pivot_names), len(self.pivot_exprs), len(self.elimination_stats),
                     len(self.block_choices))
            sol = self.eliminate_block(J, res, v, bcols, rec["eliminated"]) if \
                linear and self.linear_blocks != "solver" else None
            # the pivots of this block, taken out to be put back in the order of the blocks
            rec["pivots"] = (self.pivot_names[n_piv[0]:], self.pivot_exprs[n_piv[1]:],
                             self.elimination_stats[n_piv[2]:], self.block_choices[n_piv[3]:])
            del self.pivot_names[n_piv[0]:], self.pivot_exprs[n_piv[1]:]
            del self.elimination_stats[n_piv[2]:], self.block_choices[n_piv[3]:]
            if sol is not None:
                for k, j in enumerate(bcols):
                    defs[self.V[j].sym.name()] = sol[k]
                rec["explicit"] = len(brows)
            elif linear:
                # a large linear block (a multibody chain's accelerations and constraint
                # forces): symbolic elimination would grow the expressions without bound, so
                # IDAS solves it (its Newton iteration converges in one step on it)
                rec["z"] = [(self.V[j], res[k], self.E[brows[k]]) for k, j in enumerate(bcols)]
            else:
                torn, residuals = self.tear([res[k] for k in range(len(brows))],
                                            [self.V[j].sym for j in bcols])
                defs.update(torn)
                rec["explicit"] = len(torn)
                rec["z"] = [(self.V[j], residuals[k], self.E[brows[k]])
                            for k, j in enumerate(bcols) if k in residuals]
            return rec

        records: list[dict] = [None] * len(blocks)
        if self.reference:
            for b, block in enumerate(blocks):
                brows = [rows[k] for k in block]
                bcols = [var_of[r] for r in brows]
                res = resolve(ca.vertcat(*[self.E[r].res for r in brows]))
                v = ca.vertcat(*[self.V[j].sym for j in bcols])
                J = ca.jacobian(res, v)
                records[b] = solve_block(brows, bcols, res, J, not ca.depends_on(J, v))
        else:
            self.blocks_by_level(blocks, rows, var_of, pos, succ, defs, records, solve_block)
        for block, rec in zip(blocks, records):
            sizes.append(len(block))
            n_explicit += rec["explicit"]
            n_linear_blocks += rec["linear"]
            eliminated += rec["eliminated"]
            for fv, r, eq in rec["z"]:
                z_syms.append(fv.sym)
                z_info.append(fv)
                alg.append(r)
                alg_eqs.append(eq)
            names, exprs, stats, choices = rec["pivots"]
            self.block_choices += choices
            self.pivot_names += names
            self.pivot_exprs += exprs
            self.elimination_stats += stats
        if n_torn := sum(len(b) for b in blocks) - n_explicit - len(z_syms):
            raise StructureError(f"internal: {n_torn} variables lost in tearing")
        # the ODE: der(state) is a state, an implicit unknown, or explicit
        ode = []
        for j in self.states:
            d = self.V[self.A[j]]
            ode.append(defs.get(d.sym.name(), d.sym))
        # every model variable (including aliases) as an expression of (t, x, z, u, p)
        results = [fv for fv in flat.vars if fv.level == 0]
        if self.reference:
            exprs = []
            for fv in results:
                e = self.aliases.get(fv.sym.name(), fv.sym)
                exprs.append(resolve(e))
            out_exprs = []
            for name, e, unit, doc in flat.outputs:
                e = ca.SX(e)
                syms = [s for s in ca.symvar(e) if s.name() in self.aliases]
                if syms:
                    e = ca.substitute(e, ca.vertcat(*syms), ca.vertcat(*[self.aliases[s.name()] for s in syms]))
                out_exprs.append(resolve(e))
        else:
            exprs, out_exprs = self.resolve_all(
                [self.aliases.get(fv.sym.name(), fv.sym) for fv in results],
                [ca.SX(e) for _, e, _, _ in flat.outputs], defs)
        names = {fv.sym.name() for fv in flat.params + flat.inputs} | {s.name() for s in state_syms} \
            | {s.name() for s in z_syms}
        everything = ca.vertcat(*[e if isinstance(e, ca.SX) else ca.SX(e)
                                  for e in ode + alg + exprs + out_exprs])
        leftover = [s for s in ca.symvar(everything)
                    if s.name() not in names and not ca.is_equal(s, time)]
        if leftover:
            nm = self.name_map()
            raise StructureError("internal: unresolved symbols " +
                                 ", ".join(sorted({nm.get(s.name(), s.name()) for s in leftover})))
        self.log.append(f"BLT: {len(blocks)} blocks (largest {max(sizes, default=0)}); "
                        f"{n_explicit} variables solved explicitly ({n_linear_blocks} linear "
                        f"systems), {len(z_syms)} left implicit")
        big = [n for n in sizes if n > self.max_block]
        self.resolved = self.resolved_linear_blocks()
        mode = self.linear_blocks if self.linear_blocks != "auto" else \
            f"auto -> {self.resolved}" if self.resolved != "none" else "auto: none to weigh"
        self.block_report = (f"linear blocks ({mode}): blocks larger than "
                             f"{self.max_block} before: {sorted(big, reverse=True)}; after: "
                             f"the solver sees {len(z_syms)} algebraic unknowns"
                             + "".join(f"\n    {e}" for e in eliminated))
        self.log.append(self.block_report)
        vec = lambda xs: ca.vertcat(*xs) if xs else ca.SX(0, 1)
        # the algebraic part, for the rank check at initialisation
        # (hydroflex.initialize.check_algebraic_part): every matched equation, its unknowns
        # (all but the states) and their values as expressions of (t, x, z, u, p)
        w = [self.V[var_of[r]] for r in rows]
        algebraic_part = (vec([self.E[r].res for r in rows]), vec([fv.sym for fv in w]),
                          vec([defs.get(fv.sym.name(), fv.sym) for fv in w]),
                          [self.E[r] for r in rows], [fv.path for fv in w])
        # common subexpressions (sin(phi) built by several components, the same product in
        # two equations) shared once over everything: exact, and 13-19 % fewer instructions
        # in every generated function (measured on the loaders)
        parts = [vec(ode), vec(alg), vec(exprs), vec(out_exprs)]
        sizes = np.cumsum([0] + [q.numel() for q in parts])
        shared = ca.cse(ca.vertcat(*parts)) if sizes[-1] else ca.SX(0, 1)
        ode_e, alg_e, var_e, out_e = (shared[int(a):int(b)] if b > a else ca.SX(0, 1)
                                      for a, b in zip(sizes[:-1], sizes[1:]))
        return CompiledModel(
            name=flat.name, t=time, x=vec(state_syms), z=vec(z_syms),
            u=vec([fv.sym for fv in flat.inputs]), p=vec([fv.sym for fv in flat.params]),
            ode=ode_e, alg=alg_e, states=[self.V[j] for j in self.states],
            algebraics=z_info, inputs=list(flat.inputs), params=list(flat.params),
            variables=results, var_exprs=var_e,
            outputs=[(n, u, d) for n, _, u, d in flat.outputs], out_exprs=out_e,
            residual_eqs=alg_eqs, log=self.log, algebraic_part=algebraic_part,
            description=getattr(self.system, "description", ""),
            default_experiment=dict(getattr(self.system, "default_experiment", {})),
            steady_hints=steady_hints(self.system), pivot_names=list(self.pivot_names),
            pivot_exprs=vec(self.pivot_exprs))
