"""What every run of a sweep shares (the bottom module of :mod:`hydroflex.sweep`: the other
modules of the package import it, it imports none of them): the option names, the
:class:`Settings` of an open-loop sweep, :class:`RunResult`, one run's result, and
:class:`Keep`, what of a run the sweep keeps."""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import numpy as np

from ..integrate import output_steps
from ..simulate import simulate

EXECUTORS = ("serial", "threads", "processes", "dask")
SIMULATE_OPTIONS = ("solver", "rtol", "atol", "init", "start", "fix", "free", "t0", "options")
SCENARIO_KEYS = ("t_end", "dt", "inputs", "params", "outputs", "metrics")
KEEP = ("outputs", "all", "metrics")
SUMMARIES = ("final", "min", "max")     # the per-output metrics of keep="metrics" by default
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
    keep: "Keep | None" = None          # applied where the runs ran (None: everything)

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



@dataclass(frozen=True)
class Keep:
    """What a sweep keeps of each run. ``what``: "outputs" or "all" (trajectories, every
    ``every``-th output point from t0: ``time[::every]``) or "metrics" (no trajectories, the
    scalars per run only); ``summaries``: with "metrics", each output's final value, minimum
    and maximum as metrics ``<output>_final``, ``_min``, ``_max`` (a plant sweep without
    metrics of its own)."""

    what: str = "outputs"
    every: int = 1
    summaries: bool = False

    def times(self, grid):
        """The kept output times of ``grid``."""
        return grid[:0] if self.what == "metrics" else grid[::self.every]

    def n_times(self, nt: int) -> int:
        """How many of ``nt`` output points are kept (without building the grid)."""
        return 0 if self.what == "metrics" else -(-nt // self.every)

    def apply(self, r: RunResult, names, nt) -> RunResult:
        """``r`` with what is kept of its outputs (over ``nt`` points); a result already
        reduced (its outputs not over ``nt`` points) is returned as it is."""
        Y = r.outputs
        if Y.shape[-1] != nt:
            return r
        if self.summaries:
            with np.errstate(invalid="ignore"):
                for k, name in enumerate(names):
                    y = Y[k]
                    r.metrics.update({f"{name}_final": float(y[-1]), f"{name}_min": float(
                        y.min()), f"{name}_max": float(y.max())})
        if self.what == "metrics":
            r.outputs = Y[:, :0].copy()
        elif self.every > 1:
            r.outputs = Y[:, ::self.every].copy()
        return r
