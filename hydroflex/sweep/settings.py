"""What every run of a sweep shares (the bottom module of :mod:`hydroflex.sweep`: the other
modules of the package import it, it imports none of them): the option names, the
:class:`Settings` of an open-loop sweep and :class:`RunResult`, one run's result."""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import numpy as np

from ..integrate import output_steps
from ..simulate import simulate

EXECUTORS = ("serial", "threads", "processes", "dask")
SIMULATE_OPTIONS = ("solver", "rtol", "atol", "init", "start", "fix", "free", "t0", "options")
SCENARIO_KEYS = ("t_end", "dt", "inputs", "params", "outputs", "metrics")
_DEFAULTS = {k: v.default for k, v in inspect.signature(simulate).parameters.items()
             if k in SIMULATE_OPTIONS}



@dataclass(frozen=True)
class Settings:
    """What every run of a sweep shares; ``simulate`` keyword arguments plus the outputs."""

    t_end: float
    dt: float
    outputs: tuple
    variables: str = "outputs"          # simulate(variables=...): "outputs" or "all"
    params: dict = field(default_factory=dict)
    inputs: dict | None = None
    sim: dict = field(default_factory=dict)

    def get(self, option):
        """A simulate option: given for this sweep or simulate's default."""
        return self.sim.get(option, _DEFAULTS[option])

    @property
    def grid(self):
        """The output times [s], checked as simulate checks them."""
        t0 = self.get("t0")
        return t0 + self.dt * np.arange(output_steps(self.t_end, self.dt, t0) + 1)

    def simulate(self, model, row):
        return simulate(model, self.t_end, self.dt, params={**self.params, **row},
                        inputs=self.inputs, variables=self.variables, **self.sim)



@dataclass
class RunResult:
    """One run of a sweep: its index, ``status`` ("ok", "failed"), ``error`` and ``warning``
    text, ``outputs`` (n_outputs, n_time) and, for closed-loop scenario runs, its scalar
    ``metrics`` {name: value}."""

    index: int
    status: str
    error: str
    warning: str
    outputs: np.ndarray
    metrics: dict = field(default_factory=dict)
