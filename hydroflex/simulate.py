"""Simulate: integrate a compiled model with SUNDIALS CVODES (ODE) or IDAS (DAE) through CasADi.

``simulate(model, t_end, dt, ...)`` returns an :class:`xarray.Dataset` over ``time`` with every
variable by dotted path, the outputs and the inputs, units in ``attrs``.  The compiled model and
its integrator are cached, so repeated calls with other parameter values rebuild nothing.

Inputs are given per input path as a constant, a table ``(times, values)`` interpolated
linearly (repeat a time for a step), ``{"t": ..., "v": ..., "hold": True}`` for a
piecewise-constant table, or a callable ``f(t)``; a table must cover the run's start (one
that starts later is refused, naming the input).  Between output points the integrator sees
each input as the straight line between its values there, so put table breakpoints on the
output grid to have them exactly.
"""
from __future__ import annotations

import json
import time as _time
import warnings

import numpy as np
import xarray as xr

from .compile import check_param_map
from .core import Component, ModelError
from .initialize import initial_point
from .inputs import InputProfile, warn_missing_inputs
from .integrate import (SimulationError, SolverOutputWarning, check_result_size,
                        check_tolerances, choose_solver, failure, inputs_reach_algebraics,
                        integrator_for, output_steps, result_bytes, run_segment, scaled_dae)
from .model_cache import as_compiled_model
from .results import check_bounds, diagnose, result_dataset
from .solver_output import captured, relevant
# the names simulate's users have imported from here (their homes: inputs, integrate, results)
from .inputs import InputWarning, input_jumps, input_profile  # noqa: F401,E402
from .integrate import available_memory, call_dense  # noqa: F401,E402
from .results import BoundsWarning, variable_bounds  # noqa: F401,E402


# ----------------------------------------------------------------------------- simulate
def simulate(model, t_end: float | None = None, dt: float | None = None, *, solver="auto",
             rtol=1e-6, atol=1e-6, params=None, inputs=None, start=None, init=None,
             fix=None, free=(), t0=0.0, options=None, variables="all",
             linear_blocks="auto", cyclic=None) -> xr.Dataset:
    """Simulate ``model`` (a System, CompiledModel or shipped model name) from t0 to t_end, step dt.

    ``linear_blocks`` is passed to :func:`~hydroflex.compile.compile_model` when ``model`` is
    a System or a name ("auto", "eliminate" or "solver"); a CompiledModel keeps its own.

    ``rtol``/``atol`` apply to states scaled by their nominal values; ``params`` maps dotted
    parameter paths to values; ``inputs`` maps input paths to constants, tables or callables
    (module docstring; an input not given keeps its start value, with an
    :class:`InputWarning` once per model); ``variables="outputs"`` returns only the declared
    outputs and inputs (faster for sweeps).  Raises :class:`SimulationError` with the partial
    result when the solver fails.

    Initialisation (:mod:`hydroflex.initialize`):

    - ``init="start"`` holds the start values given on the components and in ``start``
      ({path: value}) and solves the rest; ``init="steady"`` finds the static equilibrium
      (every state derivative zero), taking ``start`` values as guesses; None: the model's
      own (static equilibrium for the loaders).
    - ``fix={path: value}``: values held in the steady start (a stroke, an angle).
    - ``free=[path or glob pattern]``: states whose derivative is *not* forced to zero in the
      steady start, e.g. a joint angle (``free=["joint1.phi_rel"]``) or the pressure of a
      chamber closed by a leaking valve that the load decides.  Use it when fixing a value
      leaves a mechanism over-determined ("no consistent initial point").
    - ``cyclic``: states that appear in no equation but their own derivative's (a shaft
      angle) are left out of the steady conditions and keep their start, so a machine in
      steady motion starts at constant speed; None (default) finds them, False turns this
      off, a list of state paths names them (:func:`hydroflex.initialize.cyclic_states`).
    - Guesses are one more starting point: a start that fails from them is tried again from
      the declared start values.
    - Where the plain steady solve fails or lands on a chamber at its floor, the components'
      hints are tried (a cylinder holds its stroke, which gives the pressures that hold the
      load).  A steady start still on a chamber at its floor (0 Pa), or far from a guess
      where the equations leave a direction free (so the guess chose the point), warns
      (:class:`~hydroflex.initialize.InitializationWarning`, naming the free variables); give
      a guess of the pressure that holds the load, e.g. ``start={"cyl.p_a": 40e5}``, or ``fix``.
    """
    if variables not in ("all", "outputs"):
        raise ModelError(f"variables must be 'all' or 'outputs', not {variables!r}")
    if not isinstance(model, Component):    # a System is compiled below, after the checks
        model = as_compiled_model(model, "simulate", linear_blocks)  # a name: compiled once
    if isinstance(model, Component):
        de = model.__dict__.get("default_experiment", {})
    else:
        model.sync()            # the current parameter values of the System it came from
        de = model.default_experiment
    t_end = float(t_end if t_end is not None else de.get("t_end", 10.0))
    dt = float(dt if dt is not None else de.get("dt", 1e-3))
    n = output_steps(t_end, dt, t0)
    check_tolerances(rtol, atol)
    check_param_map(params)
    name = getattr(model, "name", "model")
    # before compiling: the time grid alone must fit; after: every trajectory of the result
    if isinstance(model, Component):
        check_result_size(f"{name}: a run of {n + 1:.4g} output points (t_end = {t_end:g} s, "
                          f"dt = {dt:g} s)", 8 * (n + 1))
    model = as_compiled_model(model, "simulate", linear_blocks)
    check_result_size(f"{name}: a run of {n + 1:.4g} output points (t_end = {t_end:g} s, "
                      f"dt = {dt:g} s)", result_bytes(model, n + 1, variables == "all"))
    solver = choose_solver(model, solver)
    p = model.param_values(params)
    grid = t0 + dt * np.arange(n + 1)
    prof = InputProfile(model, inputs, grid)
    U, u0, slope = prof.U, prof.u0, prof.slope
    warn_missing_inputs(model, inputs)
    x0, z0, init_info = initial_point(model, p, U[:, 0], t0, mode=init, start=start, fix=fix,
                                      free=free, cyclic=cyclic)
    meta = {"solver": solver, "rtol": rtol, "atol": atol, "init": init_info["mode"],
            "init_residual": init_info.get("residual", 0.0)}
    if model.x.numel() == 0:            # purely algebraic: evaluate on the grid
        if model.z.numel():
            raise ModelError(f"model {model.name!r} has no states but implicit algebraic "
                             "equations; add a state or make the equations explicit")
        empty = np.zeros((0, n + 1))
        ds = result_dataset(model, grid, empty, empty, U, p,
                            dict(meta, solver="none", wall_time=0.0))
        check_bounds(model, ds)
        return ds
    _, Nx, Nz = scaled_dae(model)
    # restart the solver wherever an input jumps (the CVODES/IDAS manuals' advice)
    segments = prof.segments()
    # IDAS searches consistent algebraics at the start of each run (IDACalcIC). Where that
    # search fails (a stiff start, e.g. a flexible beam released under gravity) the run is
    # tried again without it if the start is consistent anyway: the initial point is, and
    # after a jump so are the algebraics unless the jumping inputs enter their equations.
    search_after_jumps = solver == "idas" and inputs_reach_algebraics(
        model, prof.jumping_inputs())
    X, Z = np.zeros((Nx.size, n + 1)), np.zeros((Nz.size, n + 1))
    X[:, 0], Z[:, 0] = x0, z0
    t_wall = _time.perf_counter()
    stats = {}
    for a, b in segments:
        args = {"x0": X[:, a] / Nx, "z0": Z[:, a] / Nz, "p": np.r_[p, grid[a]]}
        if model.u.numel():
            args["u"] = prof.encoded(a, b)      # one reference time per segment
        consistent = solver == "idas" and not (a > 0 and search_after_jumps) \
            and "calc_ic" not in (options or {})
        try:
            try:
                res = run_segment(model, solver, b - a, dt, rtol, atol, options, args, stats)
            except RuntimeError as err:
                if not (consistent and "IDACalcIC" in str(err)):
                    raise
                res = run_segment(model, solver, b - a, dt, rtol, atol,
                                   {**(options or {}), "calc_ic": False}, args, stats)
                meta["solver_fallback"] = "started without IDACalcIC (consistent start)"
        except RuntimeError as err:
            found = _locate_failure(model, solver, p, grid, X[:, a], Z[:, a], U, u0, slope, rtol,
                                    atol, options, meta, err, start=a, X=X, Z=Z)
            if isinstance(found, SimulationError):
                raise found from None
            X, Z = found
            warnings.warn(f"{model.name}: the {solver.upper()} run over the whole grid failed "
                          f"({str(err).strip().splitlines()[-1][:120]}); restarting the solver at "
                          "every output point got through", RuntimeWarning, stacklevel=2)
            meta["solver_fallback"] = "restarted at every output point"
            break
        np.multiply(res["xf"].reshape(-1, b - a), Nx[:, None], out=X[:, a + 1:b + 1])
        if Nz.size:
            Z[:, a + 1:b + 1] = res["zf"].reshape(-1, b - a) * Nz[:, None]
    meta["wall_time"] = _time.perf_counter() - t_wall
    meta["solver_restarts"] = len(segments) - 1
    meta["solver_stats"] = json.dumps({k: v for k, v in stats.items()
                                       if isinstance(v, (int, float, bool, str))})
    ds = result_dataset(model, grid, X, Z, U, p, meta, everything=variables == "all")
    finite = np.isfinite(X).all(axis=0) & np.isfinite(Z).all(axis=0)
    if not finite.all():
        k = int(np.argmin(finite))
        bad = [name for name in ds.data_vars if not np.isfinite(ds[name].values[k])]
        raise SimulationError(f"{model.name}: non-finite values at t = {grid[k]:.6g} s: "
                              f"{', '.join(bad[:10])}", ds.isel(time=slice(0, k)),
                              grid[k - 1] if k else t0, bad)
    check_bounds(model, ds)
    return ds


def _locate_failure(model, solver, p, grid, x0, z0, U, u0, slope, rtol, atol, options, meta, err,
                    start=0, X=None, Z=None):
    """Re-run step by step from grid index ``start`` to find where the solver failed; return a
    SimulationError carrying the result up to there (``X``, ``Z``: what came before start), or
    the whole (X, Z) if restarting the solver at every output point gets through."""
    _, Nx, Nz = scaled_dae(model)
    dt = grid[1] - grid[0]
    step = integrator_for(model, solver, 1, dt, rtol, atol, options)
    xs = [X[:, k] for k in range(start)] + [x0] if X is not None else [x0]
    zs = [Z[:, k] for k in range(start)] + [z0] if Z is not None else [z0]
    x, z = x0, z0
    with captured() as printed:     # the solver's lines: the whole run's error has its own
        x, z, t_fail = _steps(model, step, grid, start, x, z, xs, zs, u0, slope, p, Nx, Nz)
    m = len(xs)
    X = np.array(xs).T
    Z = np.array(zs).T if Nz.size else np.zeros((0, m))
    if m == grid.size:      # restarting at every output point got through: not a failure
        lines = relevant(printed.text)
        if lines:
            warnings.warn(f"{model.name}: restarting the solver at every output point, it "
                          f"printed: {' | '.join(lines)}", SolverOutputWarning, stacklevel=3)
        return X, Z
    partial = result_dataset(model, grid[:m], X, Z, U[:, :m], p, dict(meta, failed=1))
    partial.attrs.pop("_bounds_violations", None)
    bad, out, fast = diagnose(model, grid[m - 1], xs[-1], zs[-1], U[:, m - 1], p)
    head = (f"{model.name}: the {solver.upper()} solver failed after t = {grid[m - 1]:.6g} s "
            f"(before t = {min(t_fail + dt, grid[-1]):.6g} s)")
    return failure(head, err, partial, float(grid[m - 1]), bad, out, fast)


def _steps(model, step, grid, start, x, z, xs, zs, u0, slope, p, Nx, Nz):
    """One solver call per output step from grid index ``start``, appending to ``xs``, ``zs``
    until a call fails or comes out non-finite: (x, z, the time it failed after)."""
    t_fail = grid[-1]
    for k in range(start, grid.size - 1):
        a = {"x0": x / Nx, "p": np.r_[p, grid[k]]}
        if Nz.size:
            a["z0"] = z / Nz
        if model.u.numel():
            a["u"] = np.r_[u0[:, k], slope[:, k], grid[k]]
        try:
            r = step(**a)
        except RuntimeError:
            t_fail = grid[k]
            break
        x = np.asarray(r["xf"]).ravel() * Nx
        z = np.asarray(r["zf"]).ravel() * Nz if Nz.size else z
        if not (np.isfinite(x).all() and np.isfinite(z).all()):
            t_fail = grid[k]
            break
        xs.append(x)
        zs.append(z)
    return x, z, t_fail

