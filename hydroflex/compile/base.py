"""The compiler's bottom module: its settings, errors and the structures its passes hand on.

Each pass (one module each) is a function from one of these structures to the next::

    flatten(system)                     -> FlatSystem      flatten.py
    eliminate_aliases(FlatSystem)       -> AliasFree       aliases.py
    reduce_index(AliasFree)             -> IndexReduced    index.py  (structure, Pantelides)
    select_states(IndexReduced)         -> StatesSelected  states.py
    sort_and_solve(StatesSelected, ..)  -> Solved          blt.py    (BLT, tearing; linear.py)
    assemble(Solved, system, ..)        -> CompiledModel   assemble.py

Every structure extends the one before it (a dataclass subclass), so a pass reads what the
earlier passes found by the same names.  This module imports nothing else of the compiler.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field, fields

import casadi as ca

from ..core import ModelError

PIVOT_CHECK_POINTS = 33
"""Output points at which a run checks the eliminated blocks' pivots
(:meth:`CompiledModel.pivot_degradations`): 3-4 ms of a loader's 10 s closed-loop lift-tilt
(122 pivots; 1.4-2 % of the whole call, measured; 65 points cost 8-11 ms)."""

DEFAULT_NOMINALS = {"Pa": 1e6, "m^3/s": 1e-4, "m^3": 1e-4, "N": 1e3, "m": 0.1, "m/s": 0.1,
                    "rad": 1.0, "rad/s": 1.0, "N.m": 1e3}
"""Scale [the unit's own] of a variable without a nominal value, by unit."""

SYMBOL = re.compile(r"(?:der\()*[A-Za-z_][\w.]*\)*#\d+")
"""A CasADi symbol's name in an equation's text (replaced by its dotted path in messages)."""

LINEAR_BLOCK_MODES = ("auto", "eliminate", "solver")


class StructureError(ModelError):
    """The model's equations do not determine its variables (names what is wrong)."""


def check_linear_blocks(linear_blocks: str) -> str:
    """``linear_blocks`` if it is one of :data:`LINEAR_BLOCK_MODES` (ModelError otherwise)."""
    if not isinstance(linear_blocks, str) or linear_blocks not in LINEAR_BLOCK_MODES:
        raise ModelError(f"linear_blocks must be one of {', '.join(map(repr, LINEAR_BLOCK_MODES))}"
                         f", not {linear_blocks!r}")
    return linear_blocks


@dataclass(frozen=True)
class Options:
    """What :func:`~hydroflex.compile.compile_model` was asked for: ``alias`` (eliminate
    aliases), ``max_linear_block`` (the largest linear block solved by Gaussian elimination),
    ``linear_blocks`` (one of :data:`LINEAR_BLOCK_MODES`); ``reference``: the reference
    stages' one-at-a-time CasADi calls inside the shared passes (the tests' oracle)."""

    alias: bool = True
    max_linear_block: int = 8
    linear_blocks: str = "auto"
    reference: bool = False


@dataclass
class FlatVar:
    """One variable, parameter or input of the flat model, by dotted path, with its unit."""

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
    unguessed: float | None = None  # the declared start where the user gave a guess

    @property
    def scale(self) -> float:
        """The variable's scale [its unit]: the nominal, else max(|start|, the unit's)."""
        if self.nominal:
            return float(abs(self.nominal))
        return max(abs(self.start), DEFAULT_NOMINALS.get(self.unit, 1.0))


@dataclass
class Equation:
    """One scalar residual ``res == 0`` with where it came from (for messages)."""

    res: ca.SX
    origin: str                     # "cylinder (Cylinder)" or "connection a.p = b.p"
    text: str
    level: int = 0                  # times differentiated by index reduction

    def describe(self, names=None) -> str:
        txt = self.text
        if names:
            txt = SYMBOL.sub(lambda m: names.get(m.group(0), m.group(0)), txt)
        if self.level:
            inner = txt[1:-1] if txt.startswith("(") and txt.endswith(")") else txt
            txt = f"d^{self.level}/dt^{self.level} of [{inner}]"
        return f"{self.origin}: {txt[:200]}"


@dataclass
class FlatSystem:
    """The flattened model: variables (with the derivatives the components used),
    parameters, inputs, equations, outputs ``(name, expression, unit, doc)``; ``by_sym``:
    every FlatVar by its symbol's name (index reduction adds derivatives to it); ``log``: the
    compilation log, which the later passes extend."""

    name: str
    vars: list[FlatVar] = field(default_factory=list)
    params: list[FlatVar] = field(default_factory=list)
    inputs: list[FlatVar] = field(default_factory=list)
    eqs: list[Equation] = field(default_factory=list)
    outputs: list[tuple] = field(default_factory=list)
    by_sym: dict[str, FlatVar] = field(default_factory=dict)
    log: list[str] = field(default_factory=list)
    names_cache: tuple = field(default=(None, -1), repr=False)

    def name_map(self) -> dict[str, str]:
        """{symbol name: dotted path} (cached: by_sym only grows)."""
        if self.names_cache[1] != len(self.by_sym):
            self.names_cache = ({fv.sym.name(): fv.path for fv in self.by_sym.values()},
                                len(self.by_sym))
        return self.names_cache[0]


def extend(cls, earlier, **more):
    """A ``cls`` (a structure extending ``earlier``'s) with ``earlier``'s fields and ``more``."""
    return cls(**{f.name: getattr(earlier, f.name) for f in fields(earlier)}, **more)


@dataclass
class AliasFree:
    """After alias elimination: ``flat.eqs`` without the alias equations, ``aliases`` {symbol
    name: its expression in the remaining variables and parameters}, the compilation log."""

    flat: FlatSystem
    aliases: dict[str, ca.SX]
    log: list[str]


@dataclass
class IndexReduced(AliasFree):
    """After the structure check and Pantelides: the unknowns ``V`` (derivatives added),
    ``vindex`` {symbol name: index in V}, ``A[j]`` the index of der(V[j]) (-1: none), the
    equations ``E`` (differentiated ones added), ``inc`` their incidence (sets of indices in
    V), ``B[i]`` the index of the derivative of E[i] (-1: none)."""

    V: list[FlatVar] = field(default_factory=list)
    vindex: dict[str, int] = field(default_factory=dict)
    A: list[int] = field(default_factory=list)
    E: list[Equation] = field(default_factory=list)
    inc: list[set[int]] = field(default_factory=list)
    B: list[int] = field(default_factory=list)

    def describe_vars(self, idx) -> str:
        return ", ".join(sorted(self.V[j].path for j in idx))


@dataclass
class StatesSelected(IndexReduced):
    """After state selection: ``states`` (indices in V), ``unknowns`` (the variables the
    equations are solved for: the non-candidates and the dummy derivatives), ``eq_of``
    {unknown: its matched equation}."""

    states: list[int] = field(default_factory=list)
    unknowns: list[int] = field(default_factory=list)
    eq_of: dict[int, int] = field(default_factory=dict)


@dataclass
class Solved(StatesSelected):
    """After BLT and tearing: ``defs`` {symbol name: explicit solution}, the implicit
    unknowns ``z`` (FlatVars) with their residuals ``alg`` and equations ``alg_eqs``, the
    blocks' sizes, the counts for the log, the eliminated blocks' pivots and statistics, the
    choices of ``linear_blocks="auto"`` and what it resolved to."""

    defs: dict[str, ca.SX] = field(default_factory=dict)
    z: list[FlatVar] = field(default_factory=list)
    alg: list[ca.SX] = field(default_factory=list)
    alg_eqs: list[Equation] = field(default_factory=list)
    sizes: list[int] = field(default_factory=list)
    n_explicit: int = 0
    n_linear_blocks: int = 0
    eliminated: list[str] = field(default_factory=list)
    pivot_names: list[tuple[str, str, float]] = field(default_factory=list)
    pivot_exprs: list[ca.SX] = field(default_factory=list)
    elimination_stats: list = field(default_factory=list)
    block_choices: list[dict] = field(default_factory=list)
    resolved: str = "none"
    block_report: str = ""
    # (row, column) of every equation the BLT solved and its unknown, in row order: the
    # algebraic part the initialisation checks for rank (CompiledModel.algebraic_part)
    matched: list[tuple[int, int]] = field(default_factory=list)
    readers: dict | None = field(default=None, repr=False)   # unknown -> the unknowns reading it
