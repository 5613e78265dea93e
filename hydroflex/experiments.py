"""The thesis's experiments (ch. 8): named scenarios, the closed-loop runs and their metrics.

A scenario is a joystick programme and a load at the boom tip over a horizon; both machines
start at static equilibrium (their own initialisation), so no settling time is needed::

    ds = run_scenario("loader-prop", "lift-tilt", damping=True)
    ds.attrs["metrics"]                          # JSON: the vibration metrics below
    table = metrics_table(["loader-prop", "loader-digital"], ["lift-tilt", "added-mass"])

Metrics (:func:`vibration_metrics`), all after the command stops (or the load arrives) at
``t_stop``, on the residual r(t) = azimuth(t) - (its mean over the last second):

``peak_azimuth``   max |r| [rad];       ``rms_azimuth``  RMS of r [rad];
``zeta``           damping ratio from the logarithmic decrement of r's successive peaks;
``settling_time``  time from t_stop until |r| stays below ``band`` [s] (default 0.05 mrad);
``peak_tip_acc``   max |tip_acc| [m/s^2];  ``rms_tyre_front`` / ``rms_tyre_rear`` RMS of the
                   tyre deflections about their final values [m];
``min_pressure``   the lowest chamber pressure of the run [Pa] (cavitation risk; absolute).
"""
from __future__ import annotations

import json
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .core import ModelError

MACHINES = ("loader-prop", "loader-digital")


def _step(t_on, t_off, level, ramp=0.0, t_end=100.0):
    """A joystick table: 0, then ``level`` from t_on (reached after ``ramp`` s) to t_off."""
    if ramp > 0:
        return ([0.0, t_on, t_on + ramp, t_off, t_off, t_end], [0.0, 0.0, level, level, 0.0, 0.0])
    return ([0.0, t_on, t_on, t_off, t_off, t_end], [0.0, 0.0, level, level, 0.0, 0.0])


def _pulse(t_on, width, level, edge=0.005, t_end=100.0):
    """A plant-input table with short linear edges (no solver restart at a jump)."""
    return ([0.0, t_on, t_on + edge, t_on + width - edge, t_on + width, t_end],
            [0.0, 0.0, level, level, 0.0, 0.0])


@dataclass(frozen=True)
class Scenario:
    """A named experiment: joystick tables, plant inputs (the tip load), horizon [s] and the
    time ``t_stop`` [s] after which the residual vibration is measured."""

    name: str
    description: str
    t_end: float
    t_stop: float
    joystick: dict = field(default_factory=dict)
    plant_inputs: dict = field(default_factory=dict)


SCENARIOS = {s.name: s for s in [
    Scenario("lift-tilt", "0.2 on the tilt joystick from 2 s for 2 s (tilting up, ch. 8.1)",
             10.0, 4.0, {"j_tilt": _step(2.0, 4.0, 0.2)}),
    Scenario("lower-tilt", "-0.2 on the tilt joystick from 2 s for 2 s, with a 0.3 s initial ramp",
             10.0, 4.0, {"j_tilt": _step(2.0, 4.0, -0.2, ramp=0.3)}),
    Scenario("added-mass", "100 kg added at the boom tip at 2 s (doubling the load), 7 s run",
             7.0, 2.0, plant_inputs={"tip_load.m_add.u": ([0.0, 2.0, 2.01, 100.0],
                                                          [0.0, 0.0, 100.0, 100.0])}),
    Scenario("impulse", "a 100 N s downward impulse at the boom tip at 2 s (2 kN for 50 ms)",
             7.0, 2.05, plant_inputs={"tip_load.f_y.u": _pulse(2.0, 0.05, -2000.0)}),
    Scenario("lift", "0.5 on the lift joystick from 2 s for 2 s (ch. 8.2)",
             10.0, 4.0, {"j_lift": _step(2.0, 4.0, 0.5)}),
    # -0.25: at -0.5 the proportional machine's boom reaches its lowest position within 2 s
    Scenario("lower", "-0.25 on the lift joystick from 2 s for 2 s, with a 0.5 s initial ramp "
             "(ch. 8.2)", 10.0, 4.0, {"j_lift": _step(2.0, 4.0, -0.25, ramp=0.5)}),
]}


def scenario(name) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ModelError(f"no scenario {name!r}; scenarios: {sorted(SCENARIOS)}") from None


_PLANTS: dict = {}


def plant(machine):
    """The compiled plant of a loader variant (compiled once per process)."""
    from .compile import compile_model
    from .models import load_model
    if machine not in MACHINES:
        raise ModelError(f"no loader {machine!r}; the machines are {list(MACHINES)}")
    if machine not in _PLANTS:
        _PLANTS[machine] = compile_model(load_model(machine))
    return _PLANTS[machine]


def controller(machine, damping=True, shaping=False, **gains):
    """The thesis's controller of ``machine`` with the plant wiring: (controller, connect,
    measure)."""
    from .machines import controllers as C
    if machine == "loader-prop":
        return C.prop_controller(damping=damping, shaping=shaping, **gains), C.PROP_CONNECT, \
            C.PROP_MEASURE
    if machine == "loader-digital":
        if shaping:
            raise ModelError("command shaping is a proportional-machine option (fig. 6.1)")
        return C.digital_controller(damping=damping, **gains), C.digital_connect(), \
            C.DIGITAL_MEASURE
    raise ModelError(f"no loader {machine!r}; the machines are {list(MACHINES)}")


def run_scenario(machine, name, damping=True, shaping=False, *, params=None,
                 controller_params=None, gains=None, dt=1e-3, variables="outputs", loop="mapaccum"):
    """Run scenario ``name`` on ``machine`` under its controller, damping on or off.

    Returns the closed-loop dataset (plant outputs, controller signals) with ``attrs``:
    ``scenario``, ``machine``, ``damping``, ``shaping``, ``metrics`` (JSON) and
    ``wall_time_total`` [s] (the whole call, the plant compiled beforehand).
    """
    from .discrete import simulate_closed_loop
    sc = scenario(name)
    model = plant(machine)
    ctrl, connect, measure = controller(machine, damping, shaping, **(gains or {}))
    inputs = {**sc.joystick, **sc.plant_inputs}
    t0 = _time.perf_counter()
    ds = simulate_closed_loop(model, ctrl, sc.t_end, dt, connect=connect, measure=measure,
                              params=params, controller_params=controller_params, inputs=inputs,
                              variables=variables, loop=loop)
    ds.attrs.update(scenario=name, machine=machine, damping=int(bool(damping)),
                    shaping=int(bool(shaping)), wall_time_total=_time.perf_counter() - t0)
    ds.attrs["metrics"] = json.dumps(vibration_metrics(ds, sc.t_stop))
    return ds


def _peaks(r):
    """Indices of the local extrema of r (sign changes of the slope)."""
    d = np.diff(r)
    return np.flatnonzero((d[:-1] > 0) & (d[1:] <= 0) | (d[:-1] < 0) & (d[1:] >= 0)) + 1


def damping_ratio(r, min_fraction=0.05):
    """Damping ratio from the logarithmic decrement of the successive extrema of r (a
    residual oscillating about 0): delta = mean ln(|peak_k| / |peak_{k+1}|) over half periods
    -> zeta = delta' / sqrt(4 pi^2 + delta'^2), delta' = 2 delta per full period.  Peaks below
    ``min_fraction`` of the first are ignored (noise, drift).  NaN if there are not two."""
    k = _peaks(r)
    if k.size < 2:
        return math.nan
    a = np.abs(r[k])
    keep = a >= min_fraction * a[0]
    # only the leading run of alternating, significant extrema
    a = a[: np.argmin(keep) if not keep.all() else keep.size]
    if a.size < 2:
        return math.nan
    delta = 2 * float(np.mean(np.log(a[:-1] / a[1:])))
    return delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)


def vibration_metrics(ds, t_stop, band=5e-5):
    """The metrics of the module docstring from a dataset with the loader outputs."""
    t = ds.time.values
    after = t >= t_stop
    final = t >= t[-1] - 1.0
    az = ds["azimuth"].values
    r = az[after] - az[final].mean()
    out = {"t_stop": float(t_stop), "peak_azimuth": float(np.abs(r).max()),
           "rms_azimuth": float(np.sqrt(np.mean(r ** 2))), "zeta": damping_ratio(r)}
    outside = np.flatnonzero(np.abs(r) > band)
    out["settling_time"] = float(t[after][outside[-1]] - t_stop) if outside.size else 0.0
    out["peak_tip_acc"] = float(np.abs(ds["tip_acc"].values[after]).max())
    for tyre in ("front", "rear"):
        y = ds[f"tyre_{tyre}"].values
        out[f"rms_tyre_{tyre}"] = float(np.sqrt(np.mean((y[after] - y[final].mean()) ** 2)))
    out["min_pressure"] = float(min(ds[n].values.min() for n in
                                    ("lift_pA", "lift_pB", "tilt_pA", "tilt_pB")))
    return out


METRIC_UNITS = {"peak_azimuth": ("mrad", 1e3), "rms_azimuth": ("mrad", 1e3), "zeta": ("", 1.0),
                "settling_time": ("s", 1.0), "peak_tip_acc": ("m/s^2", 1.0),
                "rms_tyre_front": ("mm", 1e3), "rms_tyre_rear": ("mm", 1e3),
                "min_pressure": ("bar", 1e-5)}


def metrics_row(ds) -> dict:
    """One table row of a :func:`run_scenario` dataset: machine, scenario, damping ("off",
    "on", "on + shaping"), the metrics, the wall time [s] and the real-time factor."""
    a = ds.attrs
    damping = ("on" if a["damping"] else "off") + (" + shaping" if a["shaping"] else "")
    return {"machine": a["machine"], "scenario": a["scenario"], "damping": damping,
            **json.loads(a["metrics"]), "wall_time": a["wall_time_total"],
            "real_time_factor": SCENARIOS[a["scenario"]].t_end / a["wall_time_total"]}


def metrics_table(machines=MACHINES, scenarios=None, *, shaping=False, runs=None):
    """Open loop vs damped for every scenario and machine: a list of :func:`metrics_row`
    rows; ``runs`` (a dict) collects the datasets by (machine, scenario, damping)."""
    rows = []
    for machine in machines:
        for name in scenarios or SCENARIOS:
            for damping in (False, True):
                ds = run_scenario(machine, name, damping, shaping and machine == "loader-prop")
                if runs is not None:
                    runs[machine, name, damping] = ds
                rows.append(metrics_row(ds))
    return rows


def format_table(rows) -> str:
    """Markdown table of :func:`metrics_table` rows, in display units."""
    cols = list(METRIC_UNITS)
    head = ["machine", "scenario", "damping"] + [f"{c} [{METRIC_UNITS[c][0]}]"
                                                 if METRIC_UNITS[c][0] else c for c in cols] + ["RTF"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        vals = [f"{r[c] * METRIC_UNITS[c][1]:.3g}" if np.isfinite(r[c]) else "-" for c in cols]
        lines.append("| " + " | ".join([r["machine"], r["scenario"], r["damping"], *vals,
                                         f"{r['real_time_factor']:.0f}"]) + " |")
    return "\n".join(lines)
