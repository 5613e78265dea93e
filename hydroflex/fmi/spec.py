"""The narrow interface between the compiler and the FMU exporter.

The exporter never sees a component: it takes an :class:`ExportSpec`, a semi-explicit index-1
DAE in CasADi SX with the metadata that goes into modelDescription.xml::

    der(x) = ode(t, x, z, u, p)
         0 = alg(t, x, z, u, p)        (z solved by Newton inside the FMU)
         y = out(t, x, z, u, p)

All quantities are physical (unscaled) SI values; ``nominal`` carries the scale of each state.

A sampled (discrete-time) part, :class:`DiscretePart`, is updated at the sample instants
``t_k = t_start + k*Ts`` (time events) and holds its outputs in between (zero-order hold)::

    xd(t_k+) = next(t_k, xd, u(t_k), p),   yd = out(t_k, xd, u(t_k), p),   sd = signals(...)

It is what a hydroflex discrete :class:`~hydroflex.discrete.Controller` exports to
(:func:`hydroflex.fmi.spec_from_controller`); for now a model has either continuous states or a
sampled part, not both (a plant and its controller are two FMUs, connected by a master).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca


@dataclass
class VariableInfo:
    """One scalar variable of the exported model (a state, input, parameter or output)."""

    name: str                   # dotted path, e.g. "cylinder.x" (FMI structured name)
    unit: str = "1"             # SI unit string, e.g. "Pa", "m^3/s"
    description: str = ""
    start: float = 0.0
    nominal: float = 1.0
    min: float | None = None
    max: float | None = None


@dataclass
class DiscretePart:
    """The sampled part of an exported model: ``next``, ``out`` and ``signals`` are SX expressions of
    the ExportSpec's t, u, p and of ``xd`` (the discrete states at the sample)."""

    Ts: float                   # sample time [s]
    xd: ca.SX
    next: ca.SX
    out: ca.SX
    signals: ca.SX
    states: list[VariableInfo]  # start = the value before the first sample
    outputs: list[VariableInfo]
    signal_info: list[VariableInfo]

    def __post_init__(self):
        for label, vec, infos in (("xd", self.xd, self.states), ("out", self.out, self.outputs),
                                  ("signals", self.signals, self.signal_info)):
            if vec.numel() != len(infos):
                raise ValueError(f"DiscretePart: {label} has {vec.numel()} entries but {len(infos)} variable "
                                 f"descriptions")
        if self.next.numel() != self.xd.numel():
            raise ValueError("DiscretePart: next and xd sizes differ")
        if not (self.Ts > 0):
            raise ValueError(f"DiscretePart: sample time Ts = {self.Ts} must be positive")


@dataclass
class Initialization:
    """The initial point the FMU solves in initialization mode (fmi2ExitInitializationMode /
    fmi3ExitInitializationMode) for the parameters and inputs set then: ``residual`` = 0 in the
    unknowns ``[x; z]``, an SX expression of the ExportSpec's t, x, z, u, p and of ``x_entry``
    (the states' values when the solve starts: the start values, or what the importer set).
    ``labels``: one line per residual row, for the error message; ``computed``: per state, True
    if the solve determines it (exported ``initial="approx"``: its start value is a guess)."""

    mode: str                   # "steady" or "start" (for the messages)
    residual: ca.SX
    x_entry: ca.SX
    labels: list[str]
    computed: list[bool]

    def __post_init__(self):
        if len(self.labels) != self.residual.numel():
            raise ValueError(f"Initialization: {self.residual.numel()} residual rows but {len(self.labels)} labels")


@dataclass
class ExportSpec:
    """A compiled model ready for export (see module docstring for the equations)."""

    name: str
    t: ca.SX
    x: ca.SX
    z: ca.SX
    u: ca.SX
    p: ca.SX
    ode: ca.SX
    alg: ca.SX
    out: ca.SX
    states: list[VariableInfo]
    algebraics: list[VariableInfo]
    inputs: list[VariableInfo]
    parameters: list[VariableInfo]
    outputs: list[VariableInfo]
    description: str = ""
    start_time: float = 0.0
    stop_time: float = 10.0
    step_size: float = 1e-3
    tolerance: float = 1e-6
    extra: dict = field(default_factory=dict)
    discrete: DiscretePart | None = None
    init: Initialization | None = None    # None: the start values are the initial point

    def __post_init__(self):
        pairs = [("x", self.x, self.states), ("z", self.z, self.algebraics),
                 ("u", self.u, self.inputs), ("p", self.p, self.parameters),
                 ("out", self.out, self.outputs)]
        for label, vec, infos in pairs:
            if vec.numel() != len(infos):
                raise ValueError(f"ExportSpec {self.name!r}: {label} has {vec.numel()} entries "
                                 f"but {len(infos)} variable descriptions")
        if self.ode.numel() != self.x.numel() or self.alg.numel() != self.z.numel():
            raise ValueError(f"ExportSpec {self.name!r}: ode/alg sizes do not match x/z")
        if self.discrete is not None and (self.x.numel() or self.z.numel()):
            raise ValueError(f"ExportSpec {self.name!r}: a sampled part together with continuous states or "
                             f"algebraic variables is not supported (export the plant and the controller as "
                             f"two FMUs and connect them in a co-simulation master)")
        if self.init is not None:
            if self.init.x_entry.numel() != self.x.numel() or len(self.init.computed) != self.x.numel():
                raise ValueError(f"ExportSpec {self.name!r}: init.x_entry and init.computed need one entry per state")
            free = ca.Function("init", [self.t, self.x, self.z, self.u, self.p, self.init.x_entry],
                               [self.init.residual])
            if free.has_free():
                raise ValueError(f"ExportSpec {self.name!r}: the initialization residual uses symbols that are not "
                                 f"t, x, z, u, p or x_entry: {free.free_sx()}")
