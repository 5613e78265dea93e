"""The runs of one chunk of a sweep, each a :class:`RunResult`: open-loop runs batched through
one CasADi map of the integrator :func:`hydroflex.simulate` uses, closed-loop scenario runs
one after another through :class:`hydroflex.experiments.closed_loop.ClosedLoop`."""
from __future__ import annotations

import time as _time
import warnings

import numpy as np

from ..experiments.closed_loop import ClosedLoop
from ..core import ModelError
from ..initialize import InitializationError, initial_point
from ..inputs import InputProfile
from ..integrate import (SimulationError, SolverOutputWarning, choose_solver, integrator_for,
                         scaled_dae)
from ..results import bounds_violations, result_values, warn_bounds, warn_pivots
from ..solver_output import captured, relevant
from .settings import RunResult, Settings


def outputs_of(ds, names, nt):
    """(len(names), nt) array of a run's outputs; NaN past the end of a partial result, and
    everywhere without one (``ds`` None)."""
    Y = np.full((len(names), nt), np.nan)
    for k, name in enumerate(names if ds is not None else ()):
        v = ds[name].values
        Y[k, :v.size] = v
    return Y


def _guarded_run(i, names, nt, run) -> RunResult:
    """Run ``run()`` -> (Dataset, metrics {name: value}) as one run of a sweep. A solver
    failure keeps its partial result; a failed initialisation or anything else the run raises
    stays with this run; any other ModelError (a bad argument, the same for every run) stops
    the sweep."""
    metrics = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            ds, metrics = run()
            status, error, Y = "ok", "", outputs_of(ds, names, nt)
        except SimulationError as err:
            status, error, Y = "failed", str(err), outputs_of(err.partial, names, nt)
        except InitializationError as err:
            status, error, Y = "failed", f"initialisation: {err}", outputs_of(None, names, nt)
        except ModelError:
            raise
        except Exception as err:
            status, error = "failed", f"{type(err).__name__}: {err}"
            Y = outputs_of(None, names, nt)
    return RunResult(i, status, error, "; ".join(str(w.message) for w in caught), Y, metrics)


def _run_one(model, s: Settings, i, row) -> RunResult:
    """One run through :func:`simulate`."""
    return _guarded_run(i, s.outputs, s.grid.size, lambda: (s.simulate(model, row), {}))


def _run_batch(model, s: Settings, rows, threads):
    """The runs of a chunk through one CasADi map of the integrator (``threads`` > 1: its thread
    map), segment by segment as simulate integrates (restarts at input jumps); a run that does
    not come out finite is re-run alone through simulate, which reports its failure."""
    solver = choose_solver(model, s.get("solver"))
    grid, t0 = s.grid, s.get("t0")
    n = grid.size - 1
    prof = InputProfile(model, s.inputs, grid)
    U = prof.U
    _, Nx, Nz = scaled_dae(model)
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
    for a, b in prof.segments() if c else []:
        F = integrator_for(model, solver, b - a, s.dt, s.get("rtol"), s.get("atol"),
                           s.get("options"))
        key = ("sweep_map", id(F), c, threads)
        if key not in model.cache:
            model.cache[key] = (F, F.map(c, "thread", threads) if threads > 1 else F.map(c))
        Fm = model.cache[key][1]
        args = {"x0": (X[:, :, a] / Nx).T, "z0": (Z[:, :, a] / Nz).T,
                "p": np.vstack([P, np.full((1, c), grid[a])])}
        if model.u.numel():         # encoded as simulate encodes it: one reference time
            args["u"] = np.tile(prof.encoded(a, b), (1, c))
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
            V, Y = result_values(model, grid, X[j], Z[j], U, p, everything=everything)
            if everything:
                warn_bounds(model, bounds_violations(model, grid, V, p))
            warn_pivots(model, model.pivot_degradations(grid, X[j], Z[j], U, p))
        rows_of = {"V": V, "U": U, "Y": Y}
        done[i] = RunResult(i, "ok", "", "; ".join(str(w.message) for w in caught),
                            np.array([rows_of[where[name][0]][where[name][1]]
                                      for name in s.outputs]))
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
    # what the solvers print (CasADi's whole "Function ... Input 0 ..." block for a failed
    # evaluation) stays off the terminal: a run that did not come out finite is run again
    # alone through simulate, whose error carries its own lines
    with captured() as printed:
        try:
            run()
        except RuntimeError:    # a failed evaluation raised after all: every run is re-checked
            for o in outs:
                o[...] = np.nan
    lines = relevant(printed.text)
    if lines and all(np.isfinite(o).all() for o in outs):
        warnings.warn(f"{f.name()}: the solver printed: {' | '.join(lines)}",
                      SolverOutputWarning, stacklevel=2)
    return outs


def run_chunk(model, s: Settings, rows, threads=1) -> list[RunResult]:
    """Solve ``rows`` [(run index, {path: value})], one :class:`RunResult` per row (its
    outputs reduced to what the sweep keeps, ``Settings.keep``)."""
    if isinstance(s, ClosedLoop):
        # one after another: outside its native C loop a closed-loop run is Python holding
        # the GIL, so threads would mostly wait (processes and Dask run side by side)
        return [run_closed_loop(model, s, i, row) for i, row in rows]
    if model.x.numel():
        results = _run_batch(model, s, rows, threads)
    else:
        results = [_run_one(model, s, i, row) for i, row in rows]
    if s.keep is not None:      # decimate or summarise where the run ran: less to send back
        nt = s.grid.size
        results = [s.keep.apply(r, s.outputs, nt) for r in results]
    return results



def run_closed_loop(model, cl: ClosedLoop, i, row) -> RunResult:
    """One closed-loop run, its scenario metrics and wall time in ``metrics``."""
    t = _time.perf_counter()

    def run():
        ds = cl.run(model, row)
        return ds, {k: float(v) for k, v in cl.metrics(ds).items()}
    result = _guarded_run(i, cl.outputs, cl.grid.size, run)
    result.metrics["wall_time"] = _time.perf_counter() - t
    return result
