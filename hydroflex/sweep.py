"""Parameter sweeps: one compiled model, many runs, one Dataset over ``(run, time)``.

    ds = sweep("rig", grid={"orifice.A": [5e-6, 1e-5, 2e-5]}, t_end=2.0, dt=1e-3)
    ds["x"].sel(run=ds["orifice.A"] == 1e-5)          # or ds.set_index(run="orifice.A")

Build once, solve many: the model is compiled once (once per worker process), a swept parameter
is a value of the CasADi parameter vector ``p`` of the cached integrator, and every run is
initialised by :func:`hydroflex.initialize.initial_point`, as in :func:`hydroflex.simulate`.

A thesis experiment on a loader under its controller sweeps the same way (closed loop,
:func:`hydroflex.discrete.simulate_closed_loop`), with the scenario metrics per run::

    ds = sweep("loader-digital", "lift-tilt", grid={"digital.k_vib": [0.5e-10, 1e-10, 2e-10],
                                                    "load.m": [100.0, 200.0],
                                                    "init.boom_joint.phi_rel": [-0.35, 0.0]})
    ds["rms_azimuth"]                                  # along run, next to status and error

Paths: plant parameters, controller parameters prefixed by the controller's name (or
``controller.``), values held by the static initialisation prefixed by ``init.``. The
controller object is kept per process, so the closed loop it compiles on the plant
(``model.cache``) is built once per process or worker and reused by every later run.

Executors (results do not depend on the executor or the number of workers):

``serial``     in this process, one run after another: the runs of a chunk go through the
               integrator :func:`simulate` uses as one CasADi map, their outputs evaluated
               without building a Dataset per run; a run that does not come out finite is
               re-run alone through :func:`simulate`, which reports its failure.
``threads``    in this process; the runs of a chunk integrate side by side in CasADi's thread map
               (``Function.map(n, "thread", workers)``). A Python thread pool does not help:
               CasADi's buffer calls hold the GIL, and its DM calls release it but are not safe
               when two threads use one integrator. Initialisation and result evaluation stay
               serial Python, which bounds the speed-up. Closed-loop scenario runs go one
               after another (only their native C loop releases the GIL; the initial point
               and the results are Python): run them in parallel with processes or Dask.
``processes``  a spawned process pool; each process receives the compiled model once (pickled)
               and caches it with its integrators. A worker that dies (a crash, out of
               memory) costs only its own chunk: the pool is restarted for the others. A
               script starts such a sweep under ``if __name__ == "__main__":``.
``dask``       ``dask.distributed``: a LocalCluster of ``workers`` processes, or the scheduler at
               ``scheduler``.
An existing ``concurrent.futures`` executor or ``distributed.Client`` may be given as
``executor`` to reuse warm workers.

A run that fails (solver, initialisation) is recorded with ``status`` "failed", its error
message and its partial data (NaN after the failure); the others go on. With ``out=DIR`` each
finished chunk is written to ``DIR/chunks/`` at once and the result to ``DIR/sweep.nc``; called
again with the same arguments, the sweep computes only the runs that are not there yet.
"""
from __future__ import annotations

import concurrent.futures as cf
import hashlib
import inspect
import itertools
import json
import multiprocessing
import os
import pickle
import time as _time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np
import xarray as xr

from .compile import CompiledModel, check_param_map, compile_model
from .core import Component, ModelError
from .initialize import InitializationError, initial_point
from .model_cache import compiled_model
from .cli import parse_assignments
from .atomic import atomic_write, check_output
from .progress import bar as progress_bar
from .simulate import (SimulationError, input_jumps, _bounds_violations, _choose_solver,
                       _scaled_dae, _values, _warn_bounds, check_result_size, check_tolerances,
                       input_profile, integrator_for, output_steps, result_bytes, simulate)

EXECUTORS = ("serial", "threads", "processes", "dask")
SIMULATE_OPTIONS = ("solver", "rtol", "atol", "init", "start", "fix", "free", "t0", "options")
SCENARIO_KEYS = ("t_end", "dt", "inputs", "params", "outputs", "metrics")
_DEFAULTS = {k: v.default for k, v in inspect.signature(simulate).parameters.items()
             if k in SIMULATE_OPTIONS}


# ----------------------------------------------------------------------------- one chunk of runs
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


def _outputs_of(ds, names, nt):
    """(len(names), nt) array of a run's outputs; NaN past the end of a partial result, and
    everywhere without one (``ds`` None)."""
    Y = np.full((len(names), nt), np.nan)
    for k, name in enumerate(names if ds is not None else ()):
        v = ds[name].values
        Y[k, :v.size] = v
    return Y


def _guarded_run(i, names, nt, run):
    """Run ``run()`` -> (Dataset, extra tuple) as one run of a sweep: (index, status, error,
    warning, outputs, *extra). A solver failure keeps its partial result; a failed
    initialisation or anything else the run raises stays with this run; any other ModelError
    (a bad argument, the same for every run) stops the sweep."""
    extra = ()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            ds, extra = run()
            result = (i, "ok", "", _outputs_of(ds, names, nt))
        except SimulationError as err:
            result = (i, "failed", str(err), _outputs_of(err.partial, names, nt))
        except InitializationError as err:
            result = (i, "failed", f"initialisation: {err}", _outputs_of(None, names, nt))
        except ModelError:
            raise
        except Exception as err:
            result = (i, "failed", f"{type(err).__name__}: {err}", _outputs_of(None, names, nt))
    return result[:3] + ("; ".join(str(w.message) for w in caught),) + result[3:] + extra


def _run_one(model, s: Settings, i, row):
    """One run through :func:`simulate`: (index, status, error, warning, outputs)."""
    return _guarded_run(i, s.outputs, s.grid.size, lambda: (s.simulate(model, row), ()))


def _run_batch(model, s: Settings, rows, threads):
    """The runs of a chunk through one CasADi map of the integrator (``threads`` > 1: its thread
    map), segment by segment as simulate integrates (restarts at input jumps); a run that does
    not come out finite is re-run alone through simulate, which reports its failure."""
    solver = _choose_solver(model, s.get("solver"))
    grid, t0 = s.grid, s.get("t0")
    n = grid.size - 1
    U, u0, slope = input_profile(model, s.inputs, grid)
    _, Nx, Nz = _scaled_dae(model)
    runs, done = [], {}
    for i, row in rows:
        p = model.param_values({**s.params, **row})
        try:
            x0, z0, _ = initial_point(model, p, U[:, 0], t0, mode=s.get("init"),
                                      start=s.get("start"), fix=s.get("fix"),
                                      free=s.get("free") or ())
        except Exception:
            done[i] = _run_one(model, s, i, row)
            continue
        runs.append((i, row, p, x0, z0))
    c = len(runs)
    X, Z = np.full((c, Nx.size, n + 1), np.nan), np.full((c, Nz.size, n + 1), np.nan)
    for j, (_, _, _, x0, z0) in enumerate(runs):
        X[j, :, 0], Z[j, :, 0] = x0, z0
    P = np.array([r[2] for r in runs]).T.reshape(len(model.params), c)
    jumps = np.flatnonzero(np.any(input_jumps(model, s.inputs, grid), axis=0))
    bounds = [0, *[int(k) for k in jumps if 0 < k < n], n]
    for a, b in zip(bounds[:-1], bounds[1:]) if c else []:
        F = integrator_for(model, solver, b - a, s.dt, s.get("rtol"), s.get("atol"),
                           s.get("options"))
        key = ("sweep_map", id(F), c, threads)
        if key not in model.cache:
            model.cache[key] = (F, F.map(c, "thread", threads) if threads > 1 else F.map(c))
        Fm = model.cache[key][1]
        args = {"x0": (X[:, :, a] / Nx).T, "z0": (Z[:, :, a] / Nz).T,
                "p": np.vstack([P, np.full((1, c), grid[a])])}
        if model.u.numel():         # encoded as simulate encodes it: one reference time
            ref = grid[a]
            args["u"] = np.tile(np.vstack([u0[:, a:b] + slope[:, a:b] * (ref - grid[None, a:b]),
                                           slope[:, a:b], np.full((1, b - a), ref)]), (1, c))
        res = dict(zip(Fm.name_out(), _call_nan(Fm, [
            args[k] if k in args and args[k].size else np.zeros((Fm.size1_in(q), Fm.size2_in(q)))
            for q, k in enumerate(Fm.name_in())])))
        X[:, :, a + 1:b + 1] = res["xf"].reshape(Nx.size, c, b - a).transpose(1, 0, 2) \
            * Nx[None, :, None]
        if Nz.size:
            Z[:, :, a + 1:b + 1] = res["zf"].reshape(Nz.size, c, b - a).transpose(1, 0, 2) \
                * Nz[None, :, None]
    everything = s.variables == "all"
    where = {**{fv.path: ("V", k) for k, fv in enumerate(model.variables)},
             **{fv.path: ("U", k) for k, fv in enumerate(model.inputs)},
             **{o[0]: ("Y", k) for k, o in enumerate(model.outputs)}}
    for j, (i, row, p, _, _) in enumerate(runs):
        if not (np.isfinite(X[j]).all() and np.isfinite(Z[j]).all()):
            done[i] = _run_one(model, s, i, row)
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            V, Y = _values(model, grid, X[j], Z[j], U, p, everything=everything)
            if everything:
                _warn_bounds(model, _bounds_violations(model, grid, V, p))
        rows_of = {"V": V, "U": U, "Y": Y}
        done[i] = (i, "ok", "", "; ".join(str(w.message) for w in caught),
                   np.array([rows_of[where[name][0]][where[name][1]] for name in s.outputs]))
    return [done[i] for i, _ in rows]


def _call_nan(f, args):
    """call_dense with NaN-filled outputs: CasADi's thread map does not raise when one of its
    evaluations fails, it leaves that run's outputs unwritten past the failure."""
    buf, run = f.buffer()
    keep = [np.asfortranarray(a, dtype=float).reshape(f.size1_in(k), f.size2_in(k), order="F")
            for k, a in enumerate(args)]
    for k, a in enumerate(keep):
        buf.set_arg(k, memoryview(a.ravel(order="K")))
    outs = [np.full((f.size1_out(k), f.size2_out(k)), np.nan, order="F") for k in range(f.n_out())]
    for k, o in enumerate(outs):
        buf.set_res(k, memoryview(o.ravel(order="K")))
    try:
        run()
    except RuntimeError:        # a failed evaluation raised after all: every run is re-checked
        for o in outs:
            o[...] = np.nan
    return outs


def run_chunk(model, s: Settings, rows, threads=1):
    """Solve ``rows`` [(run index, {path: value})]: a list of (index, status, error, warning,
    outputs (n_outputs, n_time)[, metrics {name: value}])."""
    if isinstance(s, ClosedLoop):
        # one after another: outside its native C loop a closed-loop run is Python holding
        # the GIL, so threads would mostly wait (processes and Dask run side by side)
        return [_run_closed_loop(model, s, i, row) for i, row in rows]
    if model.x.numel():
        return _run_batch(model, s, rows, threads)
    return [_run_one(model, s, i, row) for i, row in rows]


# ----------------------------------------------------------------------------- closed-loop scenarios
INIT_PREFIX = "init."
CONTROLLER_ALIAS = "controller."
CLOSED_LOOP_OPTIONS = ("solver", "rtol", "atol", "options", "engine")
# SI units of the per-run metrics (hydroflex.experiments.vibration_metrics and the run's wall time)
METRIC_SI = {"t_stop": ("s", "time the residual is measured from"),
             "peak_azimuth": ("rad", "peak residual azimuth"),
             "rms_azimuth": ("rad", "RMS residual azimuth"),
             "zeta": ("1", "damping ratio (logarithmic decrement; NaN with too few swings)"),
             "settling_time": ("s", "settling time after t_stop"),
             "peak_tip_acc": ("m/s^2", "peak tip acceleration after t_stop"),
             "rms_tyre_front": ("m", "RMS front tyre deflection about its final value"),
             "rms_tyre_rear": ("m", "RMS rear tyre deflection about its final value"),
             "min_pressure": ("Pa", "lowest chamber pressure"),
             "first_swing": ("rad", "peak residual azimuth in the first 0.3 s after t_stop"),
             "rms_late": ("rad", "RMS residual azimuth after the first 0.3 s"),
             "min_pB_after": ("Pa", "lowest B-chamber pressure (lift, tilt) after t_stop"),
             "wall_time": ("s", "wall time of the run (not executor-independent)")}
_CONTROLLERS: dict = {}
# each machine's vibration-feedback gain (eq. 6.3 on loader-prop, eq. 6.5 on loader-digital)
FEEDBACK_GAINS = {"loader-prop": "k_PL", "loader-digital": "k_vib"}


def machine_of(model) -> str:
    """The loader variant ("loader-prop", "loader-digital") of a machine name or its compiled
    plant; ModelError for anything else."""
    from .experiments import MACHINES
    name = model if isinstance(model, str) else getattr(model, "name", repr(model))
    machine = name.replace("_", "-")
    if machine not in MACHINES:
        raise ModelError(f"a named scenario runs a loader under its controller; {name!r} is none "
                         f"of {list(MACHINES)} (for other models give a scenario of your own: a "
                         "mapping or object in Python, MODULE:NAME on the command line)")
    return machine


def closed_loop_controller(machine, damping=True, shaping=False):
    """(controller, connect, measure) of ``machine``, built once per process: the compiled
    closed loop is cached on the plant per controller object (``model.cache``), so reusing
    the object is what makes every later run of a sweep skip the loop's construction."""
    from .experiments import controller
    key = (machine, bool(damping), bool(shaping))
    if key not in _CONTROLLERS:
        _CONTROLLERS[key] = controller(machine, bool(damping), bool(shaping))
    return _CONTROLLERS[key]


@dataclass(frozen=True)
class ClosedLoop:
    """What every run of a closed-loop scenario sweep shares (picklable, sent to workers).

    A swept or fixed path is one of: a plant parameter (``"load.m"``); a controller parameter,
    prefixed by the controller's name or by ``"controller."`` (``"prop.k_PL"``,
    ``"digital.k_vib"``, ``"controller.k_vib"``); a value the static initialisation holds,
    prefixed by ``"init."`` (``"init.boom_joint.phi_rel"``: the start boom angle [rad],
    ``"init.attachment.phi"``: the tool angle)."""

    machine: str
    scenario: str
    damping: bool
    shaping: bool
    t_end: float
    dt: float
    outputs: tuple
    variables: str = "outputs"
    params: dict = field(default_factory=dict)       # fixed values, any of the path kinds
    sim: dict = field(default_factory=dict)          # solver, rtol, atol, options

    @property
    def grid(self):
        n = int(round(self.t_end / self.dt))
        return self.dt * np.arange(n + 1)

    def controller(self):
        return closed_loop_controller(self.machine, self.damping, self.shaping)

    def split(self, row):
        """{path: value} -> (plant parameters, controller parameters, init values)."""
        ctrl = self.controller()[0]
        plant, cparams, init = {}, {}, {}
        for path, v in {**self.params, **row}.items():
            kind, key = classify_path(ctrl, path)
            {"plant": plant, "controller": cparams, "init": init}[kind][key] = v
        return plant, cparams, init

    def run(self, model, row, sensitivities=()):
        """One closed-loop run: the simulate_closed_loop Dataset (raises SimulationError);
        ``sensitivities``: controller parameters to differentiate the outputs by."""
        from .discrete import simulate_closed_loop
        from .experiments import scenario
        from .initialize import model_initialization
        ctrl, connect, measure = self.controller()
        sc = scenario(self.scenario)
        plant, cparams, init = self.split(row)
        own = model_initialization(model)
        kw = (dict(init=own["mode"], fix={**own["fix"], **init}, free=own["free"])
              if own["mode"] == "steady" else dict(init="start", start=init))
        plant = {**sc.params, **(plant or {})} or None           # the scenario's own values
        return simulate_closed_loop(model, ctrl, self.t_end, self.dt, connect=connect,
                                    measure=measure, params=plant, controller_params=cparams,
                                    inputs={**sc.joystick, **sc.plant_inputs},
                                    variables=self.variables, sensitivities=sensitivities,
                                    **kw, **self.sim)

    def metrics(self, ds):
        from .experiments import scenario, vibration_metrics
        return vibration_metrics(ds, scenario(self.scenario).t_stop)


def classify_path(ctrl, path):
    """("plant" | "controller" | "init", key) of a closed-loop sweep path (no checks)."""
    for prefix in (ctrl.name + ".", CONTROLLER_ALIAS):
        if path.startswith(prefix):
            return "controller", path[len(prefix):]
    if path.startswith(INIT_PREFIX):
        return "init", path[len(INIT_PREFIX):]
    return "plant", path


def _check_closed_loop_path(model, ctrl, path):
    kind, key = classify_path(ctrl, path)
    if kind == "plant":
        model.param_index(path)             # names the parameter if there is none
    elif kind == "controller":
        if key not in {q["path"] for q in ctrl.params}:
            ctrl.param_values({key: 0.0})   # raises, naming the parameter and the others
    elif key not in {fv.path for fv in model.variables}:
        raise ModelError(f"{path}: model {model.name!r} has no variable {key!r} to hold at "
                         "the initialisation (init.<variable path>, e.g. "
                         "init.boom_joint.phi_rel)")


def _check_closed_loop_row(model, cl: ClosedLoop, row):
    plant, cparams, init = cl.split(row)
    model.param_values(plant)
    cl.controller()[0].param_values(cparams)
    for key, v in init.items():
        if not np.isfinite(v):
            raise ModelError(f"init.{key}: {v!r} is not a finite number")


def _closed_loop_meta(model, ctrl, names):
    """{name: (units, long_name)} and the variables mode for plant names and controller
    signals ``"<controller>.<signal>"``."""
    sig = {f"{ctrl.name}.{s['name']}": (s["unit"], s["doc"] or s["name"]) for s in ctrl.signals}
    plant_names = [n for n in names if n not in sig]
    meta, mode = _output_meta(model, plant_names) if plant_names else ({}, "outputs")
    return {n: sig[n] if n in sig else meta[n] for n in names}, mode


def _run_closed_loop(model, cl: ClosedLoop, i, row):
    """One closed-loop run: (index, status, error, warning, outputs, metrics)."""
    t = _time.perf_counter()

    def run():
        ds = cl.run(model, row)
        return ds, ({k: float(v) for k, v in cl.metrics(ds).items()},)
    result = _guarded_run(i, cl.outputs, cl.grid.size, run)
    metrics = result[5] if len(result) > 5 else {}
    metrics["wall_time"] = _time.perf_counter() - t
    return result[:5] + (metrics,)


def _closed_loop_fingerprint(model, cl: ClosedLoop, paths, values) -> str:
    from .experiments import scenario
    ctrl = cl.controller()[0]
    desc = {"model": [model.name, [(fv.path, fv.start) for fv in model.params],
                      [fv.path for fv in model.states], [fv.path for fv in model.algebraics]],
            "controller": [ctrl.name, ctrl.Ts, [(q["path"], q["value"]) for q in ctrl.params],
                           [s["path"] for s in ctrl.states], list(ctrl.outputs)],
            "scenario": repr(scenario(cl.scenario)),
            "settings": [cl.machine, cl.scenario, cl.damping, cl.shaping, cl.t_end, cl.dt,
                         list(cl.outputs), cl.variables, sorted(cl.params.items()),
                         json.dumps(cl.sim, sort_keys=True, default=repr)],
            "paths": paths, "values": values.tolist()}
    return hashlib.sha256(json.dumps(desc, default=repr).encode()).hexdigest()


def _check_damping_off(ctrl, machine, damping, paths):
    """With damping off, a given feedback gain would silently turn the feedback back on."""
    gain = FEEDBACK_GAINS.get(machine)
    if damping is False and any(classify_path(ctrl, p) == ("controller", gain) for p in paths):
        raise ModelError(f"damping off sets the feedback gain {ctrl.name}.{gain} to 0; giving "
                         "it as well would turn the feedback back on. Use damping on and the "
                         "gain 0 for the open loop")


def _closed_loop_setup(model, scenario_name, outputs, t_end, dt, params, damping, shaping,
                       options):
    """(plant, ClosedLoop, meta) of a named scenario sweep, every argument checked."""
    from .experiments import plant, scenario
    from .discrete import simulate_closed_loop
    known = set(CLOSED_LOOP_OPTIONS) & set(inspect.signature(simulate_closed_loop).parameters)
    unknown = set(options) - known
    if unknown:
        raise ModelError(f"a closed-loop scenario sweep got unexpected option "
                         f"{sorted(unknown)[0]!r}; its options are {sorted(known)} "
                         "(the start is the static equilibrium; hold values with init.<path>)")
    machine = machine_of(model)
    model = plant(machine) if isinstance(model, (str, Component)) else model
    sc = scenario(scenario_name)
    ctrl = closed_loop_controller(machine, True if damping is None else damping, shaping)[0]
    t_end = float(sc.t_end if t_end is None else t_end)
    dt = float(1e-3 if dt is None else dt)
    output_steps(t_end, dt)                 # finite, positive, a whole number of dt
    for name in ("rtol", "atol"):
        if name in options:
            check_tolerances(**{"rtol": 1e-6, "atol": 1e-6, name: options[name]})
    m, n = ctrl.Ts / dt, t_end / ctrl.Ts
    if not (dt > 0 and abs(m - round(m)) < 1e-9 * m and round(m) >= 1
            and abs(n - round(n)) < 1e-9 * max(n, 1.0) and round(n) >= 1):
        raise ModelError(f"need dt dividing the controller's Ts = {ctrl.Ts:g} s and t_end a whole "
                         f"number of Ts (got t_end={t_end:g}, dt={dt:g})")
    if t_end < sc.t_stop + 1.0:
        raise ModelError(f"scenario {scenario_name!r}: t_end = {t_end:g} s leaves no residual to "
                         f"measure; it must be at least t_stop + 1 s = {sc.t_stop + 1.0:g} s")
    if t_end < sc.t_end:
        warnings.warn(f"scenario {scenario_name!r}: t_end = {t_end:g} s is shorter than the "
                      f"scenario's {sc.t_end:g} s; the metrics are RMS values over t_stop.."
                      "t_end about the last second's mean, so they depend on t_end: compare "
                      "runs of one t_end only", UserWarning, stacklevel=3)
    check_param_map(params)
    _check_damping_off(ctrl, machine, damping, params or {})
    if outputs is None:
        outputs = [o[0] for o in model.outputs] + [f"{ctrl.name}.{o}" for o in ctrl.outputs]
    meta, mode = _closed_loop_meta(model, ctrl, list(outputs))
    params = dict(params or {})
    for path in params:
        _check_closed_loop_path(model, ctrl, path)
    cl = ClosedLoop(machine, scenario_name, True if damping is None else bool(damping),
                    bool(shaping), t_end, dt, tuple(outputs), mode, params, dict(options))
    _check_closed_loop_row(model, cl, {})
    return model, cl, meta


# ----------------------------------------------------------------------------- worker processes
@dataclass(frozen=True)
class _Job:
    """A sweep as a worker process receives it: the pickled compiled model and the settings."""

    key: str
    model: bytes
    settings: Settings


_WORKER_MODELS: dict[str, CompiledModel] = {}


def _pack(model: CompiledModel, s: Settings) -> _Job:
    # pickling a loader takes ~0.2 s of serial time per sweep: keep the blob with the model
    # (keyed by what a user may change after compiling: start values, bounds, the experiment)
    tag = json.dumps([model.default_experiment,
                      [(fv.path, fv.start, fv.min, fv.max)
                       for fv in (*model.params, *model.states, *model.algebraics)]],
                     sort_keys=True, default=repr)
    cached = model.cache.get("sweep_pickle")
    if cached is not None and cached[0] == tag:
        blob = cached[1]
    else:
        bare = replace(model, cache={})
        with ca.global_pickle_context():
            blob = pickle.dumps(bare)
        model.cache["sweep_pickle"] = (tag, blob)
    try:
        pickle.dumps(s)
    except Exception as err:
        raise ModelError(f"the sweep's inputs or options cannot be sent to worker processes "
                         f"({err}); use constants, tables or module-level functions") from None
    return _Job(hashlib.sha256(blob).hexdigest(), blob, s)


def _remote_chunk(job: _Job, rows):
    """Worker side: unpickle the model once per process, then solve the rows."""
    if job.key not in _WORKER_MODELS:
        with ca.global_unpickle_context():
            _WORKER_MODELS[job.key] = pickle.loads(job.model)
    return run_chunk(_WORKER_MODELS[job.key], job.settings, rows)


# ----------------------------------------------------------------------------- the sweep
def _resolve_model(model) -> CompiledModel:
    if isinstance(model, str):
        model = compiled_model(model)
    if isinstance(model, Component):
        model = compile_model(model)
    if not isinstance(model, CompiledModel):
        raise ModelError(f"sweep needs a System, a CompiledModel or a shipped model name, not "
                         f"{type(model).__name__}")
    return model.sync()         # the current parameter values of its System


def _scenario(scenario, model) -> dict:
    """A scenario's values: a mapping or object with any of SCENARIO_KEYS, or a callable
    ``scenario(model)`` returning one."""
    if scenario is None:
        return {}
    if callable(scenario) and not isinstance(scenario, dict):
        scenario = scenario(model)
    get = scenario.get if isinstance(scenario, dict) else lambda k: getattr(scenario, k, None)
    return {k: get(k) for k in SCENARIO_KEYS if get(k) is not None}


def _table(model, grid, samples, check=None):
    """(paths, values (n_runs, n_paths)) from a grid {path: values} or a samples table;
    ``check(path)`` raises for a path that names nothing (default: a model parameter)."""
    if (grid is None) == (samples is None):
        raise ModelError("sweep needs exactly one of grid={path: values} or samples=table")
    def numbers(where, p, v):
        try:
            return np.atleast_1d(np.asarray(v, float))
        except (TypeError, ValueError):
            raise ModelError(f"{where}: the values of {p!r} must be numbers, got {v!r}") from None

    if grid is not None:
        paths = list(grid)
        values = list(itertools.product(*[numbers("grid", p, grid[p]) for p in paths]))
    else:
        if hasattr(samples, "to_dict") and hasattr(samples, "columns"):     # a DataFrame
            samples = {c: samples[c].to_numpy() for c in samples.columns}
        if isinstance(samples, (list, tuple)):                             # list of dicts
            paths = list(samples[0]) if samples else []
            for k, row in enumerate(samples):
                if set(row) != set(paths):
                    raise ModelError(f"samples: row {k} sets {sorted(row)}, row 0 sets "
                                     f"{sorted(paths)}; every row needs the same paths")
            samples = {p: [row[p] for row in samples] for p in paths}
        paths = list(samples)
        cols = [numbers("samples", p, samples[p]) for p in paths]
        if len({c.size for c in cols}) > 1:
            raise ModelError("samples: every parameter needs the same number of values (got "
                             + ", ".join(f"{p}: {c.size}" for p, c in zip(paths, cols)) + ")")
        values = list(zip(*cols))
    for p in paths:
        (check or model.param_index)(p)          # names the parameter if there is none
    values = np.array(values, float).reshape(-1, len(paths))
    if not paths or not len(values):
        raise ModelError("sweep: the grid or samples table has no runs")
    return paths, values


def _output_meta(model, names):
    """{name: (units, long_name)} and the simulate(variables=...) mode the outputs need."""
    decl = {n: (u, d or n) for n, u, d in model.outputs}
    inputs = {fv.path: (fv.unit, fv.doc or "input") for fv in model.inputs}
    variables = {fv.path: (fv.unit, fv.doc) for fv in model.variables}
    meta = {}
    for name in names:
        found = decl.get(name) or inputs.get(name) or variables.get(name)
        if found is None:
            raise ModelError(f"model {model.name!r} has no output, input or variable {name!r}; "
                             f"its outputs are {list(decl)}")
        meta[name] = found
    mode = "outputs" if all(n in decl or n in inputs for n in names) else "all"
    return meta, mode


def _fingerprint(model, s: Settings, paths, values) -> str:
    """What must match for ``out/`` to be resumed: model structure, settings, inputs, table."""
    grid = s.grid
    U = np.concatenate([a.ravel() for a in input_profile(model, s.inputs, grid)])
    desc = {"model": [model.name, [(fv.path, fv.start) for fv in model.params],
                      [fv.path for fv in model.states], [fv.path for fv in model.algebraics],
                      [o[0] for o in model.outputs]],
            "settings": [s.t_end, s.dt, list(s.outputs), s.variables, sorted(s.params.items()),
                         json.dumps(s.sim, sort_keys=True, default=repr)],
            "inputs": hashlib.sha256(U.tobytes()).hexdigest(),
            "paths": paths, "values": values.tolist()}
    return hashlib.sha256(json.dumps(desc, default=repr).encode()).hexdigest()


class _Store:
    """``out/``: sweep.json (what the sweep is), chunks/*.nc (finished runs), sweep.nc.

    Each chunk carries the sweep's fingerprint and its runs' parameter values; on resume a
    chunk is used only if they match this sweep (a ``chunks/`` left by another sweep is an
    error, with or without its sweep.json), and an unreadable chunk (truncated, garbage) is
    set aside as ``*.corrupt`` and its runs computed again."""

    def __init__(self, out, fingerprint, manifest):
        self.dir = Path(out)
        self.chunks = self.dir / "chunks"
        self.fingerprint, self.manifest = fingerprint, manifest
        try:
            self.chunks.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ModelError(f"out {self.dir}: cannot create {self.chunks} ({err.strerror})") \
                from None
        path = self.dir / "sweep.json"
        if path.exists():
            try:
                old = json.loads(path.read_text())
            except (ValueError, UnicodeDecodeError) as err:
                self._set_aside(path, err)
                return
            if old.get("fingerprint") != fingerprint:
                differ = [k for k in manifest if old.get(k) != manifest[k]]
                raise ModelError(f"{self.dir} holds a different sweep ("
                                 + (", ".join(f"{k}: {old.get(k)!r} there, {manifest[k]!r} here"
                                              for k in differ) if differ else
                                    "the values, settings or model differ")
                                 + "); give another out directory or remove it")

    def _set_aside(self, path, err):
        aside = path.with_name(path.name + ".corrupt")
        k = 1
        while aside.exists():
            aside, k = path.with_name(f"{path.name}.corrupt{k}"), k + 1
        os.replace(path, aside)
        reason = " ".join(str(err).split())[:200] or type(err).__name__
        warnings.warn(f"sweep: {path} is unreadable ({type(err).__name__}: {reason}); set aside "
                      f"as {aside.name}, its runs are computed again", RuntimeWarning,
                      stacklevel=4)

    def _mismatch(self, part, paths, values, s) -> str | None:
        """Why the chunk ``part`` is not runs of this sweep (None if it is)."""
        fp = part.attrs.get("sweep_fingerprint")
        if fp is not None and fp != self.fingerprint:
            return "its runs have another model, settings or parameter table"
        idx = part["run"].values.astype(int)
        if idx.size and (idx.min() < 0 or idx.max() >= len(values)):
            return f"it holds run {int(idx.max())}, this sweep has {len(values)} runs"
        swept = {c for c in part.coords if part[c].dims == ("run",)} - {"run"}
        if swept != set(paths):
            return (f"it sweeps {sorted(swept)}, this sweep {sorted(paths)}")
        for k, p in enumerate(paths):
            there = part[p].values.astype(float)
            if not np.array_equal(there, values[idx, k]):
                j = int(np.flatnonzero(there != values[idx, k])[0])
                return f"its run {int(idx[j])} has {p} = {there[j]:g}, this sweep's " \
                       f"{values[idx[j], k]:g}"
        if part["time"].size != s.grid.size or not np.allclose(part["time"].values, s.grid,
                                                                rtol=1e-12, atol=0):
            return "its time grid differs"
        missing = [n for n in (*s.outputs, "status", "error", "warning") if n not in part]
        if missing:
            return f"it lacks {missing[0]!r}"
        return None

    def load(self, paths, values, s) -> list[xr.Dataset]:
        """The chunks of this sweep already computed (ModelError for another sweep's)."""
        parts = []
        for f in sorted(self.chunks.glob("runs-*.nc")):
            try:
                with xr.open_dataset(f) as ds:
                    part = ds.load()
                if "run" not in part.dims or "status" not in part:
                    raise ValueError("no runs in it")
            except Exception as err:            # truncated, garbage: not a chunk at all
                self._set_aside(f, err)
                continue
            why = self._mismatch(part, paths, values, s)
            if why:
                raise ModelError(f"{f} is not a chunk of this sweep ({why}); give another out "
                                 f"directory or remove {self.chunks}")
            parts.append(part)
        path = self.dir / "sweep.json"
        if not path.exists():
            with atomic_write(path) as tmp:
                tmp.write_text(json.dumps({"fingerprint": self.fingerprint, **self.manifest},
                                          indent=1))
        return parts

    def save(self, ds: xr.Dataset):
        runs = ds.run.values
        path = self.chunks / f"runs-{runs.min():07d}-{runs.max():07d}.nc"
        ds.attrs["sweep_fingerprint"] = self.fingerprint
        with atomic_write(path) as tmp:     # a chunk file is complete or absent
            ds.to_netcdf(tmp)


class _Results:
    """The sweep's results, filled chunk by chunk in run order: outputs (run, output, time),
    status, error and warning per run."""

    def __init__(self, s: Settings, meta, paths, values):
        self.s, self.meta, self.paths, self.values = s, meta, paths, values
        n = len(values)
        self.Y = np.full((n, len(s.outputs), s.grid.size), np.nan)
        self.text = {key: np.full(n, "", dtype=object) for key in ("status", "error", "warning")}
        self.scalars: dict[str, np.ndarray] = {}        # per-run metrics of closed-loop runs
        self.done = np.zeros(n, bool)

    def _scalar(self, name):
        if name not in self.scalars:
            self.scalars[name] = np.full(len(self.values), np.nan)
        return self.scalars[name]

    def add(self, results):
        for i, status, error, warning, Y, *rest in results:
            self.Y[i] = Y
            self.text["status"][i], self.text["error"][i], self.text["warning"][i] = \
                status, error, warning
            for name, v in (rest[0] if rest else {}).items():
                self._scalar(name)[i] = v
            self.done[i] = True

    def add_dataset(self, ds):
        idx = ds.run.values.astype(int)
        for k, name in enumerate(self.s.outputs):
            self.Y[idx, k] = ds[name].values
        for key, arr in self.text.items():
            arr[idx] = ds[key].values.astype(str)
        for name, var in ds.data_vars.items():
            if var.dims == ("run",) and name not in self.text:
                self._scalar(name)[idx] = var.values
        self.done[idx] = True

    def dataset(self, idx=None) -> xr.Dataset:
        """All runs, or the runs ``idx``, as a Dataset over (run, time)."""
        idx = np.arange(len(self.values)) if idx is None else np.asarray(idx, int)
        data = {name: (("run", "time"), self.Y[idx, k],
                       {"units": self.meta[name][0], "long_name": self.meta[name][1]})
                for k, name in enumerate(self.s.outputs)}
        data.update({key: ("run", arr[idx]) for key, arr in self.text.items()})
        data.update({name: ("run", arr[idx], dict(zip(("units", "long_name"),
                                                      METRIC_SI.get(name, ("", name)))))
                     for name, arr in self.scalars.items()})
        coords = {"run": idx, "time": ("time", self.s.grid, {"units": "s"})}
        coords.update({p: ("run", self.values[idx, k]) for k, p in enumerate(self.paths)})
        return xr.Dataset(data, coords=coords)


def _chunks(todo, size):
    return [todo[k:k + size] for k in range(0, len(todo), size)]


def sweep(model, scenario=None, *, grid=None, samples=None, outputs=None, t_end=None, dt=None,
          inputs=None, params=None, metrics=None, damping=None, shaping=False,
          executor="serial", workers=None, scheduler=None, out=None, chunk=None, progress=None,
          **simulate_options) -> xr.Dataset:
    """Simulate ``model`` once per row of a parameter table; one Dataset over (run, time).

    ``model``: System, CompiledModel or shipped model name. ``grid``: {path: values}, every
    combination (the last path varies fastest); ``samples``: {path: values} of equal length, a
    list of {path: value} or a DataFrame, one run per row. ``outputs``: names of declared
    outputs, inputs or variables (default: the declared outputs). ``t_end``, ``dt`` [s],
    ``inputs``, ``params`` (fixed for every run) and further ``simulate`` options
    (solver, rtol, atol, init, start, fix, t0, options) are shared by all runs.
    ``scenario``: a mapping or object with any of t_end, dt, inputs, params, outputs, metrics
    (or a callable ``scenario(model)`` returning one); explicit arguments take precedence.
    ``metrics(ds_run) -> {name: float}`` is called on each successful run's Dataset (its
    outputs over time) and adds one variable per name along ``run``.
    ``executor``: "serial", "threads", "processes", "dask" or an existing
    concurrent.futures executor or distributed.Client; ``workers``: threads or processes
    (default: the CPU count); ``scheduler``: a Dask scheduler address. ``out``: directory for
    incremental results and resuming; ``chunk``: runs per task; ``progress``: show a bar
    (default: when on a terminal).

    **Named closed-loop scenarios.** With ``scenario`` the name of a thesis experiment
    (``hydroflex.experiments.SCENARIOS``: "lift-tilt", "added-mass", ...) and ``model`` a
    loader ("loader-prop", "loader-digital" or its compiled plant), every run is that
    scenario under the machine's controller (``damping``: feedback on, default; ``shaping``:
    the command shaper, loader-prop), started at static equilibrium. Paths in ``grid``,
    ``samples`` and ``params``: plant parameters (``"load.m"``), controller parameters
    prefixed by the controller's name or ``"controller."`` (``"prop.k_PL"``,
    ``"digital.k_vib"``), and values the static initialisation holds, prefixed by
    ``"init."`` (``"init.boom_joint.phi_rel"``: the start boom angle [rad]). ``outputs``
    (default: the plant's outputs and the controller's commands) may name controller signals
    (``"prop.tilt_spool"``); ``t_end`` defaults to the scenario's, ``dt`` to 1 ms; options:
    solver, rtol, atol, options (and engine, where simulate_closed_loop has it). Each run adds the scenario metrics of
    :func:`hydroflex.experiments.vibration_metrics` (SI units) and its ``wall_time`` along
    ``run``. The closed loop is compiled once per process (per worker) and reused.

    The result has the outputs over (run, time), the swept parameters as coordinates along
    ``run``, ``status`` ("ok", "failed", "metrics_failed"), ``error`` and ``warning`` per run.
    """
    if isinstance(scenario, str):
        if inputs is not None:
            raise ModelError("a named scenario sets the inputs; drop inputs=")
        plant, s, meta = _closed_loop_setup(model, scenario, outputs, t_end, dt, params,
                                            damping, shaping, simulate_options)
        ctrl = s.controller()[0]
        paths, values = _table(plant, grid, samples,
                               lambda p: _check_closed_loop_path(plant, ctrl, p))
        _check_damping_off(ctrl, s.machine, damping, paths)
        _check_fixed_and_swept(paths, s.params)
        _check_sweep_size(plant, s, len(values))
        clash = set(paths) & (set(s.outputs) | set(METRIC_SI) |
                              {"status", "error", "warning", "run", "time"})
        if clash:
            raise ModelError(f"swept parameter {sorted(clash)[0]!r} clashes with a result name")
        rows = [dict(zip(paths, map(float, v))) for v in values]
        for i, row in enumerate(rows):      # bad values fail here, naming run and parameter
            try:
                _check_closed_loop_row(plant, s, row)
            except ModelError as err:
                raise ModelError(f"run {i}: {err}") from None
        fingerprint = _closed_loop_fingerprint(plant, s, paths, values)
        from .experiments import scenario as _named
        attrs = dict(model=plant.name, machine=s.machine, scenario=scenario,
                     damping=int(s.damping), shaping=int(s.shaping),
                     t_stop=_named(scenario).t_stop, t_end=s.t_end, dt=s.dt,
                     controller=ctrl.name, controller_sample_time=ctrl.Ts)
        return _run_sweep(plant, s, meta, paths, values, rows, fingerprint, attrs, metrics,
                          executor, workers, scheduler, out, chunk, progress)
    if damping is not None or shaping:
        raise ModelError("damping= and shaping= go with a named closed-loop scenario "
                         "(scenario='lift-tilt', ...)")
    unknown = set(simulate_options) - set(SIMULATE_OPTIONS)
    if unknown:
        raise ModelError(f"sweep got unexpected option {sorted(unknown)[0]!r}; simulate options "
                         f"are {list(SIMULATE_OPTIONS)}")
    model = _resolve_model(model)
    sc = _scenario(scenario, model)
    pick = lambda value, key, default=None: value if value is not None else sc.get(key, default)
    de = model.default_experiment
    outputs = tuple(pick(outputs, "outputs", [o[0] for o in model.outputs]))
    if not outputs:
        raise ModelError(f"model {model.name!r} declares no outputs; pass outputs=[...]")
    meta, mode = _output_meta(model, outputs)
    check_param_map(pick(params, "params"))
    s = Settings(float(pick(t_end, "t_end", de.get("t_end", 10.0))),
                 float(pick(dt, "dt", de.get("dt", 1e-3))), outputs, mode,
                 dict(pick(params, "params", {})), pick(inputs, "inputs"), simulate_options)
    metrics = pick(metrics, "metrics")
    check_tolerances(s.get("rtol"), s.get("atol"))
    paths, values = _table(model, grid, samples)
    _check_fixed_and_swept(paths, s.params)
    _check_sweep_size(model, s, len(values))
    clash = set(paths) & (set(outputs) | {"status", "error", "warning", "run", "time"})
    if clash:
        raise ModelError(f"swept parameter {sorted(clash)[0]!r} clashes with a result name")
    rows = [dict(zip(paths, map(float, v))) for v in values]
    for i, row in enumerate(rows):          # bad values fail here, naming run and parameter
        try:
            model.param_values({**s.params, **row})
        except ModelError as err:
            raise ModelError(f"run {i}: {err}") from None
    attrs = dict(model=model.name, t_end=s.t_end, dt=s.dt)
    return _run_sweep(model, s, meta, paths, values, rows, _fingerprint(model, s, paths, values),
                      attrs, metrics, executor, workers, scheduler, out, chunk, progress)


def _check_fixed_and_swept(paths, params):
    """A path both swept and fixed: the fixed value would be silently dropped."""
    both = [p for p in paths if p in (params or {})]
    if both:
        raise ModelError(f"{both[0]} is both swept (grid=/samples=, --grid) and fixed "
                         "(params=, --set); give it in one of them")


def _check_sweep_size(model, s, n_runs):
    """Refuse a sweep whose result (every run's outputs) and one chunk of runs in flight
    would not fit in memory, before anything runs."""
    nt = output_steps(s.t_end, s.dt, s.get("t0") if isinstance(s, Settings) else 0.0) + 1
    nbytes = 8 * nt * n_runs * len(s.outputs) + result_bytes(model, nt * min(n_runs, 16),
                                                             s.variables == "all")
    check_result_size(f"{model.name}: a sweep of {n_runs} runs of {nt:.4g} output points "
                      f"(t_end = {s.t_end:g} s, dt = {s.dt:g} s)", nbytes)


def _worker_count(kind, workers, n_todo):
    """The workers to start: the CPU count by default; processes and Dask workers at most one
    per run to compute; a warning when more would run than there are CPUs."""
    cpus = os.cpu_count() or 1
    n = int(workers or cpus)
    if kind in ("processes", "dask") and n_todo:
        n = min(n, n_todo)
    if workers is not None and kind in ("processes", "dask") and n > cpus:
        warnings.warn(f"sweep: {n} workers ({kind}) on {cpus} CPUs; they share the CPUs, so more "
                      "than the CPU count rarely runs faster and costs memory per worker",
                      RuntimeWarning, stacklevel=4)
    return n


def _run_sweep(model, s, meta, paths, values, rows, fingerprint, attrs, metrics, executor,
               workers, scheduler, out, chunk, progress):
    """The part every sweep shares: resume from ``out``, run what is missing chunk by chunk
    (saving each), assemble, add the user's metrics, write ``out/sweep.nc``."""
    kind = _executor_kind(executor, scheduler)        # before anything is written to out
    if workers is not None and not (isinstance(workers, (int, np.integer)) and workers >= 1):
        raise ModelError(f"workers must be a whole number >= 1 (None: the CPU count), "
                         f"not {workers!r}")
    store = None
    if out is not None:
        check_output(out, "out", directory=True)
        store = _Store(out, fingerprint, {"model": model.name, "parameters": paths,
                                          "runs": len(rows)})
    results = _Results(s, meta, paths, values)
    for part in store.load(paths, values, s) if store else []:
        results.add_dataset(part)
    todo = [(int(i), rows[i]) for i in np.flatnonzero(~results.done)]
    workers = _worker_count(kind, workers, len(todo))

    computed = 0

    def on_done(chunk_results, persist=True):
        nonlocal computed
        results.add(chunk_results)
        if persist:                 # lost runs (a dead worker) are neither computed nor saved
            computed += len(chunk_results)
            if store:
                store.save(results.dataset([r[0] for r in chunk_results]))

    with progress_bar(len(rows), f"sweep {model.name} ({executor})", progress,
             initial=int(results.done.sum())) as bar_:
        if todo:
            _execute(model, s, todo, executor, workers, scheduler, chunk, on_done, bar_)
    ds = results.dataset()
    ds.attrs.update(attrs, swept=json.dumps(paths), outputs=json.dumps(list(s.outputs)),
                    parameters=json.dumps(dict(s.params)), runs=len(rows),
                    runs_loaded=len(rows) - len(todo), runs_computed=computed)
    if metrics is not None:
        ds = _add_metrics(ds, metrics)
    if store:
        with atomic_write(store.dir / "sweep.nc") as tmp:
            ds.to_netcdf(tmp)
    return ds


def _executor_kind(executor, scheduler) -> str:
    """"serial", "threads", "processes", "dask" or "pool" (a given concurrent.futures
    executor); raises ModelError naming what is wrong before anything runs or is written."""
    if isinstance(executor, str):
        kind = executor
    elif type(executor).__module__.startswith("distributed"):
        kind = "dask"
    elif isinstance(executor, cf.Executor):
        kind = "pool"
    else:
        kind = None
    if kind not in EXECUTORS + ("pool",):
        raise ModelError(f"executor must be one of {list(EXECUTORS)}, a concurrent.futures "
                         f"executor or a distributed.Client, not {executor!r}")
    if scheduler is not None and kind != "dask":
        raise ModelError("a scheduler address (scheduler=, --scheduler) needs the dask "
                         "executor")
    return kind


def _execute(model, s, todo, executor, workers, scheduler, chunk, on_done, bar):
    """Run the todo rows in chunks on the executor; ``on_done(results)`` as each chunk ends."""
    kind = _executor_kind(executor, scheduler)
    local = kind in ("serial", "threads")
    if chunk:
        size = int(chunk)
    elif isinstance(s, ClosedLoop):     # a run takes seconds: small chunks, saved as they end
        size = 1 if local else max(1, min(4, -(-len(todo) // (4 * workers))))
    elif local:
        size = max(16, 4 * workers)
    else:                       # about four tasks per worker, at most 32 runs each
        size = max(1, min(32, -(-len(todo) // (4 * workers))))
    pieces = _chunks(todo, size)
    if local:
        threads = workers if kind == "threads" else 1
        for piece in pieces:
            on_done(run_chunk(model, s, piece, threads))
            bar.update(len(piece))
        return
    job = _pack(model, s)
    if kind == "dask":
        _execute_dask(job, pieces, executor, workers, scheduler, on_done, bar)
        return
    if kind == "processes":
        _execute_own_pool(job, pieces, workers, s, on_done, bar)
        return
    pool, futures, lost = executor, {}, []      # a pool of the caller's: used as it is
    try:
        for piece in pieces:
            try:
                futures[pool.submit(_remote_chunk, job, piece)] = piece
            except RuntimeError as err:     # a broken pool takes no more work
                lost.append(_lost(piece, err, s, on_done))
                bar.update(len(piece))
        if not _collect(cf.as_completed(futures), futures, s, on_done, bar, lost) and lost:
            _nothing_came_back(lost)
    finally:
        for fut in futures:
            fut.cancel()


def _execute_own_pool(job, pieces, workers, s, on_done, bar):
    """The sweep's own process pool. A worker that dies (a crash in compiled code, out of
    memory) breaks the pool and every unfinished chunk with it: those chunks run again on a
    new pool, and if that breaks too, one at a time on a pool of one, so that only the chunk
    that kills its worker is lost (recorded as failed, not saved)."""
    from concurrent.futures.process import BrokenProcessPool
    ctx = multiprocessing.get_context("spawn")
    state = {"ok": 0}
    lost = []

    def run(group, n):
        """Run ``group`` on a new pool of ``n``; the chunks a broken pool took with it."""
        broken, futures = [], {}
        pool = cf.ProcessPoolExecutor(n, mp_context=ctx)
        try:
            for piece in group:
                try:
                    futures[pool.submit(_remote_chunk, job, piece)] = piece
                except BrokenProcessPool as err:
                    broken.append((piece, err))
            state["ok"] += _collect(cf.as_completed(futures), futures, s, on_done, bar, lost,
                                    broken)
        finally:
            for fut in futures:
                fut.cancel()
            pool.shutdown(cancel_futures=True)
        return broken

    broken = run(pieces, workers)
    if broken:
        broken = run([piece for piece, _ in broken], workers)
    if broken:                              # isolate the chunk that kills its worker
        left, broken = [piece for piece, _ in broken], []
        for k, piece in enumerate(left):
            if len(broken) >= 2 and not state["ok"]:
                broken += [(p, broken[-1][1]) for p in left[k:]]    # every worker dies:
                break                                               # no use trying each
            broken += run([piece], 1)
    for piece, err in broken:
        lost.append(_lost(piece, err, s, on_done))
        bar.update(len(piece))
    if lost and not state["ok"]:
        _nothing_came_back(lost)


def _collect(done_futures, futures, s, on_done, bar, lost, broken=None):
    """Hand each finished chunk to ``on_done``; a chunk whose worker failed is recorded as
    failed (:func:`_lost`) and the others go on (with a ``broken`` list, chunks a broken
    process pool took with it go there instead, to run again). Returns how many came back."""
    from concurrent.futures.process import BrokenProcessPool
    ok = 0
    for fut in done_futures:
        try:
            results = fut.result()
        except ModelError:
            raise                           # a bad argument: the same for every run
        except BrokenProcessPool as err:
            if broken is None:
                lost.append(_lost(futures[fut], err, s, on_done))
                bar.update(len(futures[fut]))
            else:
                broken.append((futures[fut], err))
            continue
        except Exception as err:            # the worker died or raised, a lost task
            lost.append(_lost(futures[fut], err, s, on_done))
            bar.update(len(futures[fut]))
            continue
        ok += 1
        on_done(results)
        bar.update(len(results))
    return ok


def _nothing_came_back(lost):
    raise RuntimeError(
        f"sweep: every worker failed ({lost[0]}); nothing was computed. If this is a "
        "script, it must start a sweep on processes or Dask under "
        "`if __name__ == \"__main__\":` (the workers import the script); otherwise a "
        "worker process died, e.g. out of memory")


def _lost(piece, err, s, on_done) -> str:
    """Record the runs of a chunk whose worker failed as failed (not saved: a resumed sweep
    computes them again) and warn; returns the message. (A pool given by the caller whose
    worker dies is broken: every chunk not finished by then ends here; the sweep's own pool is
    restarted instead, :func:`_execute_own_pool`.)"""
    msg = f"worker failed: {type(err).__name__}: {err}"
    warnings.warn(f"sweep: runs {[i for i, _ in piece]} not computed ({msg})", RuntimeWarning,
                  stacklevel=5)
    on_done([(i, "failed", msg, "", _outputs_of(None, s.outputs, s.grid.size))
             for i, _ in piece], persist=False)
    return msg


def _execute_dask(job, pieces, client, workers, scheduler, on_done, bar):
    import logging

    from distributed import Client, LocalCluster, as_completed
    own = isinstance(client, str)
    if own:
        # CRITICAL: a worker's lost connection while the cluster shuts down is logged as an
        # error with a CommClosedError traceback; a task's own failure comes back through
        # its future (and is recorded with the run) either way
        client = Client(scheduler) if scheduler else Client(LocalCluster(
            n_workers=workers, threads_per_worker=1, dashboard_address=None,
            silence_logs=logging.CRITICAL))
    try:
        # hash=False: a key of its own, so a warm cluster releasing an earlier sweep's copy of
        # the same job cannot take this one with it
        job_f = client.scatter(job, broadcast=True, hash=False)
        futures = {client.submit(_remote_chunk, job_f, piece, pure=False): piece
                   for piece in pieces}
        lost = []
        if not _collect(as_completed(futures), futures, job.settings, on_done, bar, lost) \
                and lost:
            _nothing_came_back(lost)
    finally:
        if own:
            cluster = client.cluster
            quiet = [logging.getLogger(n) for n in ("distributed", "tornado", "asyncio")]
            levels = [q.level for q in quiet]
            for q in quiet:                 # the shutdown's own connection errors
                q.setLevel(logging.CRITICAL)
            try:
                client.close()
                if cluster is not None:
                    cluster.close()
            finally:
                for q, level in zip(quiet, levels):
                    q.setLevel(level)


def _add_metrics(ds, metrics):
    """Per-run metrics(ds_run) -> {name: float} as variables along run; NaN where not ok."""
    n = ds.sizes["run"]
    values: dict[str, np.ndarray] = {}
    status, error = ds["status"].values.copy(), ds["error"].values.copy()
    for k in range(n):
        if status[k] != "ok":
            continue
        try:
            got = {name: float(v) for name, v in metrics(ds.isel(run=k)).items()}
        except Exception as err:
            status[k], error[k] = "metrics_failed", f"metrics: {type(err).__name__}: {err}"
            continue
        for name, v in got.items():
            if name in ds.variables:
                raise ModelError(f"metric {name!r} clashes with a result variable of the sweep")
            values.setdefault(name, np.full(n, np.nan))[k] = v
    ds = ds.assign({name: ("run", v) for name, v in values.items()})
    ds["status"], ds["error"] = ("run", status), ("run", error)
    return ds


# ----------------------------------------------------------------------------- command line
def _load_scenario(spec):
    import importlib
    mod, sep, name = spec.partition(":")
    try:
        return getattr(importlib.import_module(mod), name) if sep else None
    except (ImportError, AttributeError) as err:
        raise ModelError(f"--scenario {spec}: {err}") from None


def _cmd_sweep(args):
    named = None
    if args.scenario and ":" not in args.scenario:      # a thesis experiment by name
        from .experiments import scenario as _named
        named = _named(args.scenario).name
    elif args.damping or args.shaping:
        raise ModelError("--damping and --shaping go with a named --scenario (lift-tilt, ...)")
    scenario = named or (_load_scenario(args.scenario) if args.scenario else None)
    check_output(args.out, "--out", directory=True)
    t = _time.perf_counter()
    extra = {} if named is None else dict(damping=(args.damping or "on") == "on",
                                          shaping=args.shaping)
    ds = sweep(args.model, scenario, grid=parse_assignments(args.grid, "--grid", True),
               params=parse_assignments(args.set, "--set", False) or None,
               outputs=args.output, t_end=args.t_end, dt=args.dt, executor=args.executor,
               workers=args.workers, scheduler=args.scheduler, out=args.out, **extra)
    ok = int((ds["status"] == "ok").sum())
    loaded = int(ds.attrs.get("runs_loaded", 0))
    print(f"{args.model}: {ds.sizes['run']} runs ({ok} ok, {ds.sizes['run'] - ok} failed"
          + (f"; {loaded} already in {args.out}, {ds.sizes['run'] - loaded} computed"
             if loaded else "")
          + f") in {_time.perf_counter() - t:.2f} s; wrote {Path(args.out) / 'sweep.nc'}")
    if ok == 0:
        first = " ".join(str(ds["error"].values[0]).split())
        raise RuntimeError(f"sweep: every one of the {ds.sizes['run']} runs failed (run 0: "
                           f"{first[:300]}); see the error variable of "
                           f"{Path(args.out) / 'sweep.nc'}")
    if named is not None and "rms_azimuth" in ds:
        best = int(np.nanargmin(np.where(ds["status"] == "ok", ds["rms_azimuth"], np.nan))) \
            if ok else None
        if best is not None:
            at = ", ".join(f"{p}={float(ds[p][best]):.4g}" for p in json.loads(ds.attrs["swept"]))
            print(f"  lowest rms_azimuth {float(ds['rms_azimuth'][best]) * 1e3:.4g} mrad at {at}")


def register_cli(subparsers):
    """Add ``hydroflex sweep MODEL --grid PATH=v1,v2 ... --out DIR`` to an argparse parser."""
    s = subparsers.add_parser("sweep", help="sweep parameters of a shipped model; write "
                                            "DIR/sweep.nc (resumable)")
    s.add_argument("model", help="a shipped model (hydroflex models), e.g. rig, loader-prop")
    s.add_argument("--grid", action="append", required=True, metavar="PATH=v1,v2,...",
                   help="swept parameter values, or PATH=lo:hi:n; repeat for a product grid")
    s.add_argument("--set", action="append", metavar="PATH=VALUE", help="fixed parameter value")
    s.add_argument("--output", action="append", help="result variable (default: the outputs)")
    s.add_argument("--scenario", metavar="NAME|MODULE:NAME",
                   help="a thesis experiment on a loader under its controller (lift-tilt, "
                        "lower-tilt, added-mass, impulse, lift, lower, lower-fast; grid paths: plant "
                        "parameters, <controller>.<param> e.g. prop.k_PL, init.<variable> e.g. "
                        "init.boom_joint.phi_rel), or a scenario object or callable")
    s.add_argument("--damping", choices=["on", "off"],
                   help="pressure feedback (with a named --scenario; default on)")
    s.add_argument("--shaping", action="store_true", help="command shaping (loader-prop)")
    s.add_argument("--t-end", type=float, default=None,
                   help="end time [s] (default: the scenario's or the model's)")
    s.add_argument("--dt", type=float, default=None,
                   help="output step [s] (default: the model's; 1 ms with --scenario)")
    s.add_argument("--executor", default="serial", choices=EXECUTORS,
                   help="where the runs go (default serial)")
    s.add_argument("--workers", type=int, default=None,
                   help="threads, processes or Dask workers (default: the number of CPUs)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler (default: local)")
    s.add_argument("--out", required=True, help="result directory (chunks/, sweep.nc)")
    s.set_defaults(func=_cmd_sweep)
    return s


# ----------------------------------------------------------------------------- benchmark
def _best(fn, repeat):
    """(shortest wall time of ``repeat`` calls of ``fn``, the last result)."""
    times, ds = [], None
    for _ in range(repeat):
        t = _time.perf_counter()
        ds = fn()
        times.append(_time.perf_counter() - t)
    return min(times), ds


def _time_executors(run, warm_up, workers, repeat):
    """Wall time and result of ``run(executor)`` per executor: serial, threads, processes and
    dask (cold: the sweep starts its own pool or cluster) and warm (a pool / LocalCluster that
    has run ``warm_up(executor)`` first)."""
    from distributed import Client, LocalCluster
    timing, results = {}, {}
    for name in ("serial", "threads", "processes", "dask"):
        timing[name], results[name] = _best(lambda: run(name), repeat)
    with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        warm_up(pool)
        timing["processes_warm"], results["processes_warm"] = _best(lambda: run(pool), repeat)
    with LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=None) as cl, \
            Client(cl) as client:
        warm_up(client)
        timing["dask_warm"], results["dask_warm"] = _best(lambda: run(client), repeat)
    return timing, results


def benchmark_sweep(n_runs=64, t_end=10.0, dt=1e-3, workers=2, model="rig",
                    path="orifice.A", values=(5e-6, 2e-5), repeat=3) -> dict:
    """Throughput [runs/s] of an ``n_runs`` sweep of ``path`` over ``values`` (lo, hi), per
    executor; "cold" includes starting the pool or cluster, "warm" reuses one. Best of
    ``repeat``. Also the time of one ``simulate`` call [s] and the sweep's serial overhead per
    run [s] over it, the speed-ups over serial and the largest difference from serial."""
    m = _resolve_model(model)
    grid = {path: np.linspace(values[0], values[1], n_runs)}
    kw = dict(grid=grid, t_end=t_end, dt=dt, progress=False)
    simulate(m, t_end, dt, variables="outputs")
    t_sim = _best(lambda: [simulate(m, t_end, dt, variables="outputs", params={path: v})
                           for v in grid[path][:8]], repeat)[0] / 8
    timing, results = _time_executors(
        lambda ex: sweep(m, executor=ex, workers=workers, **kw),
        lambda ex: sweep(m, executor=ex, **dict(kw, grid={path: grid[path][:2 * workers]})),
        workers, repeat)
    ref = results["serial"]
    outs = json.loads(ref.attrs["outputs"])
    return {"n_runs": n_runs, "workers": workers, "simulate_s": t_sim,
            "overhead_per_run_s": timing["serial"] / n_runs - t_sim,
            "runs_per_s": {k: n_runs / v for k, v in timing.items()},
            "speedup": {k: timing["serial"] / v for k, v in timing.items()},
            "max_diff": {k: max(float(np.nanmax(np.abs(ds[o].values - ref[o].values)))
                                for o in outs) for k, ds in results.items()}}


def benchmark_closed_loop_sweep(n_runs=16, machine="loader-digital", scenario="lift-tilt",
                                path=None, values=None, workers=2, t_end=None,
                                repeat=1) -> dict:
    """Throughput [runs/s] of an ``n_runs`` closed-loop scenario sweep (default: the digital
    loader's lift-tilt over its feedback gain k_vib) per executor, as
    :func:`benchmark_sweep` reports it: "cold" includes starting the pool or cluster (and
    building the closed loop in each worker), "warm" reuses one that has run it. Also one
    closed-loop ``simulate_closed_loop`` call [s] (the loop built before) and the serial
    overhead per run over it."""
    from .experiments import plant
    from .tuning import gain_path
    model = plant(machine_of(machine))
    path = path or gain_path(machine)
    if values is None:
        values = (0.5e-10, 2e-10) if "k_vib" in path else (0.5e-7, 3e-7)
    grid = {path: np.linspace(values[0], values[1], n_runs)}
    kw = dict(grid=grid, t_end=t_end, outputs=["azimuth", "tilt_pA"], progress=False)
    _, cl, _ = _closed_loop_setup(model, scenario, ["azimuth"], t_end, None, {}, True, False, {})
    cl.run(model, {path: grid[path][0]})                 # builds the loop in this process
    t_sim = _best(lambda: [cl.run(model, {path: v}) for v in grid[path][:2]], repeat)[0] / 2
    warm = dict(kw, grid={path: grid[path][:workers]})
    timing, results = _time_executors(
        lambda ex: sweep(model, scenario, executor=ex, workers=workers, **kw),
        lambda ex: sweep(model, scenario, executor=ex, chunk=1, **warm), workers, repeat)
    ref = results["serial"]
    return {"n_runs": n_runs, "machine": machine_of(machine), "scenario": scenario,
            "swept": path, "t_end": cl.t_end, "workers": workers, "simulate_s": t_sim,
            "overhead_per_run_s": timing["serial"] / n_runs - t_sim,
            "runs_per_s": {k: n_runs / v for k, v in timing.items()},
            "speedup": {k: timing["serial"] / v for k, v in timing.items()},
            "failed_runs": {k: int((ds["status"] != "ok").sum()) for k, ds in results.items()},
            "max_diff": {k: max(float(np.nanmax(np.abs(ds[o].values - ref[o].values)))
                                for o in ("azimuth", "tilt_pA", "rms_azimuth"))
                         for k, ds in results.items()}}
