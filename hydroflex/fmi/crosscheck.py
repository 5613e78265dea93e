"""Cross-check exported FMUs against the native solver: export, run through fmpy, compare.

``crosscheck(model)`` exports the model (one FMU per FMI version, with ME and CS), runs it through
fmpy (Model Exchange with fmpy's CVode at the FMU's DefaultExperiment tolerance; Co-Simulation at
the communication step ``cs_step`` with the embedded solver), runs the native hydroflex
simulation at rtol = atol = 1e-8 and returns a JSON-able summary: per FMI version x kind, the
largest deviation of every output relative to the output's range in the native result, with the
target (ME 1e-4, CS 1e-3), the ``fmpy.validation.validate_fmu`` problems, the export time and
the wall times / real-time factors (wall time / simulated time) of fmpy and of the native solver.

Inputs are piecewise constant: each input is a constant or a table ``(times, values)`` meaning
"value ``values[i]`` from ``times[i]`` on" (a zero-order hold).  Both sides see exactly that
signal: the native solver restarts at the steps, fmpy gets a table with a repeated time at each
step, where its ME loop stops and resets CVode and its CS loop starts a communication step.  The
step times must lie on the output grid (multiples of ``dt`` and of ``cs_step``).  Linearly
interpolated inputs are not offered on purpose: fmpy's CVode would step over their kinks and CS
holds inputs over a communication step, so neither side would see the same signal as the other.
At a step, the CS rows of fmpy show the outputs before the new input is applied; those instants
are left out of the CS comparison (``excluded_points``).

Every run records the tolerance and solver it used (``tolerance``, ``solver``). A run that misses
its target is run again at tighter tolerances (``retries``: tolerance -> deviation, down to
``TIGHTEST``, at most ``MAX_RETRIES`` runs), and ``hint`` says what to try: the loosest tolerance that passed (export the model
with that ``tolerance=``, or put it in ``default_experiment["tolerance"]``, which becomes the FMU's
DefaultExperiment tolerance that fmpy and other importers use), or, if no tolerance helps, that
the cause lies elsewhere (the communication step of Co-Simulation, the model). The hints of all
failed runs are collected in ``summary["hints"]``.
"""
from __future__ import annotations

import json
import tempfile
import time as _time
from pathlib import Path

import numpy as np

from ..core import ModelError
from ..options import fraction, positive
from ..progress import bar

TARGETS = {"me": 1e-4, "cs": 1e-3}
FMI_TYPES = {"me": "ModelExchange", "cs": "CoSimulation"}
SOLVERS = {"me": "fmpy's CVode (BDF, Newton; atol = rtol x each state's nominal)",
           "cs": "the FMU's embedded SDIRK4 (atol = rtol x each state's nominal)"}
CS_SOLVERS = {"sdirk4": SOLVERS["cs"],
              "bdf": "the FMU's IDAS BDF with KLU (atol = rtol x each state's nominal)"}
TIGHTEST = 1e-10            # the tightest tolerance a failed run is tried again at
RETRY_FACTOR = 10.0         # tolerance steps of the retries: rtol/10, rtol/100, ...
MAX_RETRIES = 4             # at most rtol/1e4 (a retry of a loader costs about a run)


def _version(v) -> str:
    v = {"2": "2.0", "3": "3.0"}.get(str(v), str(v))
    if v not in ("2.0", "3.0"):
        raise ModelError(f"FMI version must be 2.0 or 3.0, not {v!r}")
    return v


def _compiled(model):
    from ..model_cache import as_compiled_model
    return as_compiled_model(model, "crosscheck")


def _steps(model, inputs, grid_steps):
    """{path: (times, values)} piecewise-constant input tables checked against the grids."""
    names = [fv.path for fv in model.inputs]
    unknown = set(inputs or {}) - set(names)
    if unknown:
        raise ModelError(f"model {model.name!r} has no input {sorted(unknown)[0]!r}; its inputs are {names}")
    out = {}
    for fv in model.inputs:
        spec = (inputs or {}).get(fv.path, fv.start)
        if np.isscalar(spec):
            t, v = np.array([0.0]), np.array([float(spec)])
        else:
            t, v = (np.atleast_1d(np.asarray(a, float)) for a in spec)
            if t.ndim != 1 or t.shape != v.shape or t.size == 0 or np.any(np.diff(t) <= 0):
                raise ModelError(f"input {fv.path}: expected strictly increasing step times and as many values")
        for h in grid_steps:
            k = t / h
            if np.any(np.abs(k - np.round(k)) > 1e-6):
                raise ModelError(f"input {fv.path}: step times {t.tolist()} must be multiples of {h:g} s")
        out[fv.path] = (t, v)
    return out


def _fmpy_table(tables, t_end):
    """The structured array fmpy wants: a repeated time at every step."""
    times = sorted({0.0, t_end, *[float(x) for t, _ in tables.values() for x in t if 0 < x < t_end]})
    rows = []
    for k, tk in enumerate(times):
        held = [float(v[max(np.searchsorted(t, tk, side="right") - 1, 0)]) for t, v in tables.values()]
        before = [float(v[max(np.searchsorted(t, tk, side="left") - 1, 0)]) for t, v in tables.values()]
        if 0 < k < len(times) - 1 and held != before:
            rows.append((tk, *before))
        rows.append((tk, *held))
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in tables])


def _on_grid(res, grid, names):
    """fmpy rows at the grid times (the last row of each time, i.e. after an event)."""
    t = res["time"]
    idx = np.searchsorted(t, grid + 1e-9 * max(1.0, grid[-1]), side="right") - 1
    if np.any(idx < 0) or np.any(np.abs(t[np.clip(idx, 0, None)] - grid) > 1e-9 * max(1.0, grid[-1])):
        raise RuntimeError("fmpy result does not contain every output time")
    return {n: np.asarray(res[n])[idx] for n in names}


def crosscheck(model, fmi_versions=("2.0", "3.0"), kinds=("me", "cs"), cs_step=1e-3, t_end=None, dt=None,
               params=None, inputs=None, out_dir=None, *, fmus=None, rtol=1e-8, verbose=False,
               cs_solver=None) -> dict:
    """Cross-check the FMUs of ``model`` (a shipped model name, a System or a CompiledModel).

    ``cs_step`` [s]: CS communication step; ``t_end``/``dt`` [s]: horizon and output step (default:
    the model's default experiment); ``params``: {path: value} set in both; ``inputs``: {path:
    constant | (step times, values)} (module docstring; default: the model's
    ``default_experiment["check_inputs"]``, if any); ``out_dir``: where the FMUs are written
    (default: a temporary directory); ``fmus``: {version: path} of already exported FMUs (kind
    both) to check instead of exporting; ``rtol``: native tolerance (atol the same);
    ``cs_solver``: the exported FMUs' Co-Simulation solver ("bdf", "sdirk4"; None: the export's
    default, :func:`hydroflex.fmi.export_fmu`). Returns the summary dict (``summary["ok"]``: every target met and no validation problem).
    """
    from fmpy import extract, read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    from ..integrate import whole_steps
    from ..simulate import simulate
    from .bridge import export_model

    # the step sizes first, each by name (a zero step is no default, a negative one no multiple)
    cs_step = positive("cs_step", cs_step)
    for name, v in (("t_end", t_end), ("dt", dt)):
        if v is not None:
            positive(name, v)
    fraction("rtol", rtol, "the native relative tolerance")
    cm = _compiled(model)
    versions = [_version(v) for v in fmi_versions]
    bad = [k for k in kinds if k not in TARGETS]
    if bad or not kinds:
        raise ModelError(f"kinds must be among {sorted(TARGETS)}, got {list(kinds)}")
    de = cm.default_experiment
    t_end = positive("t_end", t_end if t_end is not None else de.get("t_end", 10.0))
    dt = positive("dt", dt if dt is not None else de.get("dt", 1e-3))
    if "cs" in kinds:
        whole_steps(dt, cs_step, f"dt = {dt:g} s must be a multiple of cs_step = {cs_step:g} s",
                    1e-6 * cs_step)
    if inputs is None:                  # the model's own excitation (the loaders: a tilt step)
        inputs = de.get("check_inputs")
    tables = _steps(cm, inputs, [dt] + ([cs_step] if "cs" in kinds else []))
    params = dict(params or {})
    unknown = set(params) - {fv.path for fv in cm.params}
    if unknown:
        raise ModelError(f"model {cm.name!r} has no parameter {sorted(unknown)[0]!r}")
    declared = [n for n, _, _ in cm.outputs]
    names = declared or [fv.path for fv in cm.states]      # compared: the outputs, else the states

    native_in = {p: {"t": t, "v": v, "hold": True} for p, (t, v) in tables.items()}
    kw = dict(params=params, inputs=native_in, rtol=rtol, atol=rtol,
              variables="outputs" if declared else "all")
    simulate(cm, t_end, dt, **kw)                     # build and cache the integrator
    ds = simulate(cm, t_end, dt, **kw)
    grid = ds.time.values
    native = {n: ds[n].values for n in names}
    jumps = np.zeros(grid.size, bool)
    for t, _ in tables.values():
        jumps |= np.isin(np.round(grid / dt), np.round(t[t > 0] / dt))
    summary = {"model": cm.name, "t_end": t_end, "dt": dt, "cs_step": cs_step, "native_rtol": rtol,
               "native": {"solver": ds.attrs["solver"], "wall_time": ds.attrs["wall_time"],
                          "rtf": ds.attrs["wall_time"] / t_end},
               "inputs": {p: {"t": t.tolist(), "v": v.tolist()} for p, (t, v) in tables.items()},
               "targets": TARGETS, "results": {}, "ok": True}
    fmu_table = _fmpy_table(tables, t_end) if tables else None
    progress = bar(len(versions) * (1 + len(kinds)), f"crosscheck {cm.name}", unit="step")
    with progress, tempfile.TemporaryDirectory(prefix="hydroflex_xcheck_") as tmp:
        root = Path(out_dir) if out_dir else Path(tmp)
        for version in versions:
            entry = {}
            progress.set_postfix_str(f"FMI {version}: export")
            if fmus and version in fmus:
                path, entry["export_time"] = Path(fmus[version]), None
            else:
                t0 = _time.perf_counter()
                path = export_model(cm, root / f"{cm.name}_fmi{version[0]}.fmu", version, "both",
                                    outputs=declared, t_end=t_end, dt=dt, cs_solver=cs_solver,
                                    platform="linux")   # the host's binary is what is run
                entry["export_time"] = _time.perf_counter() - t0
            progress.update()
            entry["fmu"] = path.name
            # parsed (and validated, below) once: fmpy's runs get it instead of parsing it again
            description = read_model_description(str(path))
            tunable = {v.name for v in description.modelVariables
                       if v.causality == "parameter" and v.variability == "tunable"}
            if set(params) - tunable:
                raise ModelError(f"FMU {path.name}: {sorted(set(params) - tunable)[0]!r} is not a tunable "
                                 f"parameter of it, so it cannot be set as in the native run")
            entry["validation"] = [str(p) for p in validate_fmu(str(path))]
            unzipped = extract(str(path), unzipdir=str(Path(tmp) / f"x{version[0]}"))
            tol = float(description.defaultExperiment.tolerance)
            solvers = dict(SOLVERS, cs=CS_SOLVERS[fmu_cs_solver(unzipped)])
            for kind in kinds:
                run = dict(fmi_type=FMI_TYPES[kind], stop_time=t_end, output_interval=dt if kind == "me"
                           else cs_step, start_values=params, input=fmu_table, output=names,
                           model_description=description)
                mask = ~jumps if kind == "cs" else np.ones(grid.size, bool)

                def deviation(**extra):
                    res = simulate_fmu(unzipped, **run, **extra)
                    got = _on_grid(res, grid, names)
                    return {n: float(np.max(np.abs(got[n] - native[n])[mask]) / (np.ptp(native[n]) or 1.0))
                            for n in names}
                progress.set_postfix_str(f"FMI {version}: {kind.upper()} under fmpy")
                t0 = _time.perf_counter()
                dev = deviation()
                wall = _time.perf_counter() - t0
                progress.update()
                worst = max(dev, key=dev.get)
                ok = dev[worst] <= TARGETS[kind] and not entry["validation"]
                entry[kind] = {"max_deviation": dev[worst], "worst_output": worst, "deviation": dev,
                               "target": TARGETS[kind], "ok": ok, "wall_time": wall, "rtf": wall / t_end,
                               "fmpy_over_native": wall / max(ds.attrs["wall_time"], 1e-12),
                               "excluded_points": int((~mask).sum()),
                               "tolerance": tol, "solver": solvers[kind] + (f", communication step {cs_step:g} s"
                                                                            if kind == "cs" else "")}
                if dev[worst] > TARGETS[kind]:
                    entry[kind].update(_diagnose(kind, version, tol, dev[worst], worst, cs_step, solvers[kind],
                                                 lambda r: max(deviation(relative_tolerance=r).values())))
                    summary.setdefault("hints", []).append(entry[kind]["hint"])
                summary["ok"] &= ok
            summary["ok"] &= not entry["validation"]
            summary["results"][version] = entry
    if verbose:
        print(json.dumps(summary, indent=2))
    return summary


def fmu_cs_solver(unzipped) -> str:
    """The Co-Simulation solver of an (unzipped) hydroflex FMU: "bdf" if its sources have the
    IDAS solver (hf_bdf.c), else "sdirk4"."""
    return "bdf" if (Path(unzipped) / "sources" / "hf_bdf.c").exists() else "sdirk4"


def _diagnose(kind, version, tol, dev, worst, cs_step, solver, deviation_at) -> dict:
    """Run a failed comparison again at tighter tolerances; say which tolerance and solver it used
    and what to try (``deviation_at(rtol)``: the largest deviation of a run at that tolerance)."""
    target, retries, passes = TARGETS[kind], {}, None
    r = tol / RETRY_FACTOR
    while r >= TIGHTEST * (1 - 1e-9) and len(retries) < MAX_RETRIES:
        retries[f"{r:.0e}"] = d = deviation_at(r)
        if d <= target:
            passes = r
            break
        r /= RETRY_FACTOR
    what = (f"FMI {version} {FMI_TYPES[kind]} deviates {dev:.2e} ({worst}) > target {target:g} at the "
            f"DefaultExperiment tolerance rtol = {tol:g} with {solver}")
    if passes is not None:
        hint = (f"{what}; it passes at rtol = {passes:g} (deviation {retries[f'{passes:.0e}']:.2e}): export the "
                f"model with tolerance={passes:g} (or set default_experiment['tolerance'] = {passes:g}) so that the "
                f"FMU's DefaultExperiment carries it, or run the FMU at that relative tolerance")
    elif kind == "cs":
        hint = (f"{what}; tighter tolerances down to {min(map(float, retries), default=tol):g} do not help "
                f"(deviations {', '.join(f'{v:.2e}' for v in retries.values())}): try a smaller communication step than "
                f"cs_step = {cs_step:g} s (inputs are held over a step), or look at the model")
    else:
        hint = (f"{what}; tighter tolerances down to {min(map(float, retries), default=tol):g} do not help "
                f"(deviations {', '.join(f'{v:.2e}' for v in retries.values())}): the tolerance is not the cause; compare the "
                f"outputs by hand (an event or an input step off the output grid, a start that differs)")
    return {"retries": retries, "passes_at_tolerance": passes, "hint": hint}


def table(summaries) -> str:
    """A markdown table (model x FMI version x kind -> max deviation, target, rtf) of summaries."""
    lines = ["| model | FMI | kind | max deviation (worst output) | target | validation | export [s] | "
             "fmpy wall/sim | native wall/sim |", "|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        for version, e in s["results"].items():
            for kind in ("me", "cs"):
                if kind not in e:
                    continue
                r = e[kind]
                export = "-" if e["export_time"] is None else f"{e['export_time']:.2f}"
                lines.append(f"| {s['model']} | {version} | {kind} | {r['max_deviation']:.2e} ({r['worst_output']}) | "
                             f"{r['target']:g} | {len(e['validation'])} problems | {export} | {r['rtf']:.2e} | "
                             f"{s['native']['rtf']:.2e} |")
    return "\n".join(lines)


CONTROLLER_TARGET = 1e-12     # the same arithmetic: only the rounding of C against CasADi's VM


def _controller_tables(ctrl, t_end, seed=0):
    """Default excitation of a controller: every input a linearly interpolated table of seeded
    random values every 0.1 s, in a range by unit (pressures 1-10 MPa, flows +-1 l/s, else +-1)."""
    rng = np.random.default_rng(seed)
    tt = np.linspace(0.0, t_end, int(round(t_end / 0.1)) + 1)
    ranges = {"Pa": (1e6, 1e7), "m^3/s": (-1e-3, 1e-3)}
    return {i["name"]: (tt, rng.uniform(*ranges.get(i["unit"], (-1.0, 1.0)), tt.size)) for i in ctrl.inputs}


def crosscheck_controller(controller, fmi_versions=("2.0", "3.0"), kinds=("me", "cs"), cs_step=None, t_end=2.0,
                          inputs=None, out_dir=None, *, fmus=None) -> dict:
    """Cross-check the FMUs of a discrete controller (a Controller or a shipped controller name)
    against :meth:`Controller.simulate`: ME under fmpy (time events; the rows after each event)
    and CS at the communication step ``cs_step`` (default Ts/2; the samples inside a step see the
    inputs of its start), every output and recorded signal, deviation relative to
    max(1, max |signal|), target 1e-12. ``inputs``: {name: (times, values)} linearly
    interpolated (default: seeded random tables, :func:`_controller_tables`); ``fmus``:
    {version: path} to check instead of exporting. Returns a JSON-able summary."""
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    from ..controller import Controller
    from .controller import load_controller, spec_from_controller
    from .export import export_fmu

    ctrl = load_controller(controller) if isinstance(controller, str) else controller
    if not isinstance(ctrl, Controller):
        raise ModelError(f"crosscheck_controller needs a Controller or a shipped controller name, not "
                         f"{type(controller).__name__}")
    Ts = ctrl.Ts
    h = Ts / 2 if cs_step is None else positive("cs_step", cs_step)
    t_end = positive("t_end", t_end)
    n_out = int(round(t_end / h))
    if abs(n_out * h - t_end) > 1e-9 * max(1.0, t_end):
        raise ModelError(f"t_end = {t_end:g} s must be a whole number of cs_step = {h:g} s")
    tabs = inputs if inputs is not None else _controller_tables(ctrl, t_end)
    unknown = set(tabs) - {i["name"] for i in ctrl.inputs}
    if unknown:
        raise ModelError(f"controller {ctrl.name} has no input {sorted(unknown)[0]!r}")
    tt = np.unique(np.concatenate([np.asarray(t, float) for t, _ in tabs.values()] + [[0.0, t_end]]))
    signal = {n: np.interp(tt, *(np.asarray(a, float) for a in tab)) for n, tab in tabs.items()}
    table = np.array(list(zip(tt, *signal.values())), dtype=[("time", float)] + [(n, float) for n in signal])
    spec = spec_from_controller(ctrl)
    names = list(ctrl.outputs) + [v.name for v in spec.discrete.signal_info]

    def ref(n, sample_times):
        t0 = _time.perf_counter()
        ds = ctrl.simulate(n, inputs={k: np.interp(sample_times, tt, v) for k, v in signal.items()})
        return ds, _time.perf_counter() - t0

    summary = {"model": ctrl.name, "Ts": Ts, "t_end": t_end, "cs_step": h, "target": CONTROLLER_TARGET,
               "results": {}, "ok": True}
    with tempfile.TemporaryDirectory(prefix="hydroflex_xcheck_") as tmp:
        root = Path(out_dir) if out_dir else Path(tmp)
        for version in [_version(v) for v in fmi_versions]:
            entry = {}
            if fmus and version in fmus:
                path, entry["export_time"] = Path(fmus[version]), None
            else:
                t0 = _time.perf_counter()
                path = export_fmu(spec, root / f"{ctrl.name}_fmi{version[0]}.fmu", version, "both",
                                  platform="linux")
                entry["export_time"] = _time.perf_counter() - t0
            entry["fmu"] = path.name
            if {v.name for v in read_model_description(str(path)).modelVariables} < set(names):
                raise ModelError(f"FMU {path.name} is not an FMU of controller {ctrl.name}")
            entry["validation"] = [str(p) for p in validate_fmu(str(path))]
            for kind in kinds:
                t0 = _time.perf_counter()
                res = simulate_fmu(str(path), fmi_type=FMI_TYPES[kind], stop_time=t_end, input=table, output=names,
                                   output_interval=Ts / 2 if kind == "me" else h)
                wall = _time.perf_counter() - t0
                t = res["time"]
                if kind == "me":       # the row after each event; sample k holds on [t_k, t_k+1)
                    keep = np.r_[t[1:] != t[:-1], True]
                    k = np.floor(t / Ts + 1e-9).astype(int)
                    sampled = None
                else:                  # read at t: the last sample before t; inputs of the step's start
                    keep = np.ones(t.size, bool)
                    k = np.maximum(np.ceil(t / Ts - 1e-9).astype(int) - 1, 0)
                    sampled = np.floor(Ts * np.arange(k.max() + 1) / h + 1e-9) * h
                ds, native = ref(k.max() + 1, Ts * np.arange(k.max() + 1) if sampled is None else sampled)
                dev = {}
                for name in names:
                    r = ds[name].values
                    dev[name] = float(np.max(np.abs(np.asarray(res[name])[keep] - r[k[keep]])) /
                                      max(1.0, float(np.abs(r).max())))
                worst = max(dev, key=dev.get)
                ok = dev[worst] <= CONTROLLER_TARGET and not entry["validation"]
                entry[kind] = {"max_deviation": dev[worst], "worst_output": worst, "deviation": dev, "ok": ok,
                               "target": CONTROLLER_TARGET, "samples": int(k.max() + 1), "wall_time": wall,
                               "rtf": wall / t_end, "native_wall_time": native}
                summary["ok"] &= ok
            summary["ok"] &= not entry["validation"]
            summary["results"][version] = entry
    return summary
