"""Simulate: integrate a compiled model with SUNDIALS CVODES (ODE) or IDAS (DAE) through CasADi.

``simulate(model, t_end, dt, ...)`` returns an :class:`xarray.Dataset` over ``time`` with every
variable by dotted path, the outputs and the inputs, units in ``attrs``.  The compiled model and
its integrator are cached, so repeated calls with other parameter values rebuild nothing.

Inputs are given per input path as a constant, a table ``(times, values)`` interpolated
linearly (repeat a time for a step), ``{"t": ..., "v": ..., "hold": True}`` for a
piecewise-constant table, or a callable ``f(t)``.  Between output points the integrator sees
each input as the straight line between its values there, so put table breakpoints on the
output grid to have them exactly.
"""
from __future__ import annotations

import json
import os
import time as _time
import warnings

import casadi as ca
import numpy as np
import xarray as xr

from .compile import CompiledModel, check_param_map, compile_model
from .core import Component, ModelError
from .eliminate import PIVOT_WARN_RATIO, PivotWarning
from .initialize import initial_point
from .model_cache import compiled_model
from .vectorized import VectorFunction


class SimulationError(RuntimeError):
    """The solver failed; ``.partial`` holds the result up to ``.t_reached``."""

    def __init__(self, message, partial=None, t_reached=None, variables=()):
        super().__init__(message)
        self.partial, self.t_reached, self.variables = partial, t_reached, list(variables)


class BoundsWarning(UserWarning):
    """A variable left its declared [min, max] range during a run."""


class InputWarning(UserWarning):
    """A model input (a signal input left unconnected) was not given and keeps its start value."""


def warn_missing_inputs(model, inputs, stacklevel=3):
    """Warn once per model and input about the inputs that ``inputs`` does not give: an
    unconnected signal input (a Pump's V_cmd) otherwise silently stays at its start value."""
    warned = model.cache.setdefault("warned_inputs", set())
    missing = [fv for fv in model.inputs if fv.path not in (inputs or {}) and fv.path not in warned]
    if missing:
        warned.update(fv.path for fv in missing)
        warnings.warn(f"model {model.name!r}: no value given for the input(s) "
                      + ", ".join(f"{fv.path} (held at {fv.start:g}"
                                  + (f" {fv.unit})" if fv.unit != "1" else ")")
                                  for fv in missing[:8])
                      + (f" and {len(missing) - 8} more" if len(missing) > 8 else "")
                      + "; these are signal inputs left unconnected: connect them to a source "
                      "(e.g. Constant) or pass inputs={path: value or table}", InputWarning,
                      stacklevel=stacklevel)


# ----------------------------------------------------------------------------- inputs
def _input_table(path, spec, grid):
    """Values of one input at the grid points: (left limits, right limits)."""
    if callable(spec):
        v = np.array([float(spec(t)) for t in grid])
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ModelError(f"input {path}: its function gave {v[bad[0]]} at t = "
                             f"{grid[bad[0]]:g} s; inputs must be finite")
        return v, v
    if np.isscalar(spec):
        v = np.full(grid.size, float(spec))
        if not np.isfinite(float(spec)):
            raise ModelError(f"input {path}: {float(spec)} is not a finite number")
        return v, v
    hold = False
    if isinstance(spec, dict):
        hold = bool(spec.get("hold", False))
        t, v = spec["t"], spec["v"]
    else:
        t, v = spec
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    if t.ndim != 1 or t.shape != v.shape or t.size == 0:
        raise ModelError(f"input {path}: expected equally long increasing time and value arrays")
    for name, a in (("time", t), ("value", v)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ModelError(f"input {path}: row {bad[0]} of its table has the {name} "
                             f"{a[bad[0]]}; times and values must be finite")
    if np.any(np.diff(t) < 0):
        raise ModelError(f"input {path}: expected equally long increasing time and value arrays")
    if hold:
        idx = np.searchsorted(t, grid, side="right") - 1
        right = v[np.clip(idx, 0, None)]
        idx_l = np.searchsorted(t, grid, side="left") - 1
        left = v[np.clip(idx_l, 0, None)]
        return left, right
    # linear; a repeated time is a step: the left limit takes the first, the right the last
    return _interp_limit(t, v, grid, "left"), _interp_limit(t, v, grid, "right")


def _interp_limit(t, v, g, side):
    """Linear interpolation of the table (t, v) at g, one-sided at repeated times."""
    if t.size == 1:
        return np.full(g.size, v[0])
    if side == "right":
        i = np.clip(np.searchsorted(t, g, side="right") - 1, 0, t.size - 2)
    else:
        i = np.clip(np.searchsorted(t, g, side="left"), 1, t.size - 1) - 1
    t0, t1, v0, v1 = t[i], t[i + 1], v[i], v[i + 1]
    w = np.clip((g - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
    return np.where(t1 > t0, v0 + w * (v1 - v0), v1 if side == "left" else v0)


def input_jumps(model, inputs, grid):
    """Boolean (n_inputs, n_points): where an input jumps (left and right limits differ)."""
    if not model.inputs:
        return np.zeros((0, grid.size), bool)
    inputs = inputs or {}
    out = []
    for fv in model.inputs:
        left, right = _input_table(fv.path, inputs.get(fv.path, fv.start), grid)
        out.append(left != right)
    return np.array(out)


def input_profile(model: CompiledModel, inputs: dict | None, grid: np.ndarray):
    """Per-interval input line coefficients: (u at points, u0 per interval, slope per interval)."""
    inputs = dict(inputs or {})
    names = [fv.path for fv in model.inputs]
    unknown = set(inputs) - set(names)
    if unknown:
        raise ModelError(f"model {model.name!r} has no input {sorted(unknown)[0]!r}; its inputs "
                         f"are {names}")
    n = grid.size
    left = np.zeros((len(names), n))
    right = np.zeros((len(names), n))
    for k, fv in enumerate(model.inputs):
        spec = inputs.get(fv.path, fv.start)
        left[k], right[k] = _input_table(fv.path, spec, grid)
    dt = np.diff(grid)
    u0 = right[:, :-1]
    slope = (left[:, 1:] - right[:, :-1]) / dt if n > 1 else np.zeros((len(names), 0))
    return right, u0, slope


# ----------------------------------------------------------------------------- integrator
def _scaled_dae(model: CompiledModel):
    """The DAE in scaled states (x = Nx*xs, z = Nz*zs), inputs as lines u0 + slope*(t - tk)."""
    if "scaled_dae" in model.cache:
        return model.cache["scaled_dae"]
    nx, nz, nu = model.x.numel(), model.z.numel(), model.u.numel()
    Nx = ca.DM([fv.scale for fv in model.states]) if nx else ca.DM(0, 1)
    Nz = ca.DM([fv.scale for fv in model.algebraics]) if nz else ca.DM(0, 1)
    xs, zs = ca.SX.sym("xs", nx), ca.SX.sym("zs", nz)
    t = ca.SX.sym("t")
    shift = ca.SX.sym("t_shift")               # model time = t + t_shift
    u0, slope, tk = ca.SX.sym("u0", nu), ca.SX.sym("slope", nu), ca.SX.sym("tk")
    u_now = u0 + slope * (t + shift - tk)
    old = ca.vertcat(model.t, model.x, model.z, model.u)
    new = ca.vertcat(t + shift, Nx * xs, Nz * zs, u_now)
    ode, alg = ca.substitute([model.ode, model.alg], [old], [new])
    dae = {"x": xs, "t": t, "p": ca.vertcat(model.p, shift), "ode": ode / Nx if nx else ode}
    if nz:
        dae.update(z=zs, alg=alg)
    if nu:
        dae["u"] = ca.vertcat(u0, slope, tk)
    model.cache["scaled_dae"] = (dae, np.asarray(Nx).ravel(), np.asarray(Nz).ravel())
    return model.cache["scaled_dae"]


def integrator_for(model: CompiledModel, solver: str, n_steps: int, dt: float, rtol: float,
                   atol: float, options: dict | None = None) -> ca.Function:
    """Cached CasADi integrator over the grid dt*(1..n_steps) (model time shifted by t_shift)."""
    key = ("integrator", solver, n_steps, dt, rtol, atol, json.dumps(options or {}, sort_keys=True))
    if key not in model.cache:
        dae, _, _ = _scaled_dae(model)
        opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 200000,
                "print_stats": False, "show_eval_warnings": False}
        if solver == "idas":
            # algebraic unknowns (accelerations, constraint forces) are exact to the Newton
            # tolerance at each step; leaving them out of the error test avoids step-size
            # collapse on mechanisms (IDASetSuppressAlg)
            opts["suppress_algebraic"] = True
        opts.update(options or {})
        grid = [dt * k for k in range(1, n_steps + 1)]
        model.cache[key] = ca.integrator(f"{model.name}_{solver}", solver, dae, 0.0, grid, opts)
    return model.cache[key]


def inputs_reach_algebraics(model, rows) -> bool:
    """Whether one of the plant inputs ``rows`` appears in the algebraic equations (then a step
    of it changes the consistent z, and IDAS must search it at the restart)."""
    rows = sorted(int(r) for r in rows)
    if not rows or model.z.numel() == 0:
        return False
    return bool(ca.jacobian_sparsity(model.alg, model.u[rows]).nnz())


def _run_segment(model, solver, n, dt, rtol, atol, options, args, stats):
    """One integrator call over n output steps: {output name: array}."""
    F = integrator_for(model, solver, n, dt, rtol, atol, options)
    return dict(zip(F.name_out(), call_dense(
        F, *[args.get(k) if k in args and args[k].size else
             np.zeros((F.size1_in(i), F.size2_in(i))) for i, k in enumerate(F.name_in())],
        stats=stats)))


def _choose_solver(model, solver):
    if solver == "auto":
        return "cvodes" if model.is_ode else "idas"
    if solver not in ("idas", "cvodes"):
        raise ModelError(f"solver must be 'idas', 'cvodes' or 'auto', not {solver!r}")
    if solver == "cvodes" and not model.is_ode:
        raise ModelError(f"model {model.name!r} keeps {model.z.numel()} algebraic variables "
                         f"({', '.join(v.path for v in model.algebraics[:5])}); CVODES needs an "
                         "ODE: use solver='idas'")
    return solver


# ----------------------------------------------------------------------------- results
def call_dense(f: ca.Function, *args, stats: dict | None = None):
    """Evaluate a CasADi function on numpy arrays without DM copies (dense in- and outputs).

    ``stats``, if given, receives the function's statistics (solver counters).
    """
    buf, run = f.buffer()
    keep = []
    for k, a in enumerate(args):
        a = np.asfortranarray(a, dtype=float).reshape(f.size1_in(k), f.size2_in(k), order="F")
        keep.append(a)
        buf.set_arg(k, memoryview(a.ravel(order="K")))
    outs = [np.empty((f.size1_out(k), f.size2_out(k)), order="F") for k in range(f.n_out())]
    for k, o in enumerate(outs):
        buf.set_res(k, memoryview(o.ravel(order="K")))
    run()
    if stats is not None:
        stats.update(buf.stats())
    return outs


def _value_plan(model, everything=True):
    """How to get each variable's and output's trajectory: copy a state/algebraic/input/
    parameter row, a constant, or evaluate one of the remaining expressions (vectorised).
    With ``everything=False`` only the outputs."""
    key = ("value_plan", everything)
    if key in model.cache:
        return model.cache[key]
    where = {}
    for src, vec in (("x", model.x), ("z", model.z), ("u", model.u), ("p", model.p)):
        for i in range(vec.numel()):
            where[vec[i].name()] = (src, i)
    plan, computed = [], []
    exprs = ca.vertcat(model.var_exprs, model.out_exprs) if everything else model.out_exprs
    for k in range(exprs.numel()):
        e = exprs[k]
        if e.is_symbolic() and e.name() in where:
            plan.append(where[e.name()])
        elif e.is_constant():
            plan.append(("c", float(e)))
        else:
            plan.append(("f", len(computed)))
            computed.append(e)
    args = [model.t, model.x, model.z, model.u, model.p]
    f = ca.Function("computed", args, [ca.densify(ca.vertcat(*computed)) if computed
                                       else ca.DM(0, 1)])
    model.cache[key] = (plan, VectorFunction(f))
    return model.cache[key]


def _values(model, grid, X, Z, U, p, everything=True):
    """(V, Y): every variable's trajectory (none unless ``everything``) and the outputs'."""
    nt = grid.size
    plan, f = _value_plan(model, everything)
    P = p[:, None] if f.supported else np.repeat(p[:, None], nt, axis=1)
    C, = f(grid[None, :], X, Z if Z.size else np.zeros((0, nt)), U, P)
    rows = {"x": X, "z": Z, "u": U, "f": C}
    values = np.empty((len(plan), nt))
    for k, (src, ref) in enumerate(plan):
        values[k] = ref if src == "c" else p[ref] if src == "p" else rows[src][ref]
    nv = len(model.variables) if everything else 0
    return values[:nv], values[nv:]


def _dataset(model, grid, X, Z, U, p, meta, everything=True):
    V, Y = _values(model, grid, X, Z, U, p, everything)
    nv = V.shape[0]
    data = {}
    for k, fv in enumerate(model.variables[:nv]):
        data[fv.path] = ("time", V[k], {"units": fv.unit, "long_name": fv.doc})
    for k, fv in enumerate(model.inputs):
        data[fv.path] = ("time", U[k], {"units": fv.unit, "long_name": fv.doc or "input"})
    for k, (name, unit, doc) in enumerate(model.outputs):
        data[name] = ("time", Y[k], {"units": unit, "long_name": doc or name, "output": 1})
    ds = xr.Dataset(data, coords={"time": ("time", grid, {"units": "s"})})
    ds.attrs["_bounds_violations"] = json.dumps(_bounds_violations(model, grid, V, p)
                                                if nv else [])
    ds.attrs["_pivot_degradations"] = json.dumps(model.pivot_degradations(grid, X, Z, U, p))
    ds.attrs.update(model=model.name, outputs=json.dumps([o[0] for o in model.outputs]),
                    parameters=json.dumps({fv.path: float(v) for fv, v in zip(model.params, p)}),
                    **meta)
    return ds


def variable_bounds(model, p=None):
    """(lo, hi) arrays over ``model.variables`` (-inf/inf where unbounded); a bound that is a
    parameter (``Var(max="stroke")``) takes its value in the parameter vector ``p``."""
    key = ("bound_plan",)
    if key not in model.cache:
        def where(path):
            try:
                return model.param_index(path) if path else None
            except ModelError:
                return None
        model.cache[key] = [(where(fv.min_param), where(fv.max_param))
                            for fv in model.variables]
    lo = np.array([-np.inf if fv.min is None else fv.min for fv in model.variables], float)
    hi = np.array([np.inf if fv.max is None else fv.max for fv in model.variables], float)
    if p is not None:
        for k, (i_lo, i_hi) in enumerate(model.cache[key]):
            if i_lo is not None:
                lo[k] = p[i_lo]
            if i_hi is not None:
                hi[k] = p[i_hi]
    return lo, hi


def _diagnose(model, t, x, z, u, p):
    """Names of variables that are non-finite, out of bounds or have non-finite derivatives."""
    args = (t, x, z, u, p)
    vals = np.asarray(model.function("vars")(*args)).ravel()
    bad = [fv.path for fv, v in zip(model.variables, vals) if not np.isfinite(v)]
    lo, hi = variable_bounds(model, np.asarray(p, float).ravel())
    out = [f"{fv.path} = {v:.4g} outside [{lo[k]:g}, {hi[k]:g}]"
           for k, (fv, v) in enumerate(zip(model.variables, vals))
           if np.isfinite(v) and (v < lo[k] or v > hi[k])]
    xdot = np.asarray(model.function("ode")(*args)).ravel()
    bad += [f"der({fv.path})" for fv, v in zip(model.states, xdot) if not np.isfinite(v)]
    # the states changing fastest relative to their size: where a blow-up or stiffness sits
    rate = np.abs(xdot) / np.maximum(np.abs(np.asarray(x, float)), [fv.scale for fv in model.states])
    fast = [f"{model.states[k].path} = {x[k]:.4g} (d/dt {xdot[k]:.3g})"
            for k in np.argsort(-rate)[:3] if np.isfinite(rate[k])]
    return bad, out, fast


def _bounds_violations(model, grid, V, p=None):
    """[(path, time, value, lo, hi)] for the first excursion of each variable outside its
    [min, max] (parameter bounds at their values in ``p``)."""
    out = []
    lo_all, hi_all = variable_bounds(model, p)
    for k, fv in enumerate(model.variables):
        lo, hi = lo_all[k], hi_all[k]
        if lo == -np.inf and hi == np.inf:
            continue
        v = V[k]
        viol = (v < lo - 1e-9 * max(1, abs(lo))) | (v > hi + 1e-9 * max(1, abs(hi)))
        if viol.any():
            i = int(np.argmax(viol))
            out.append((fv.path, float(grid[i]), float(v[i]), float(lo), float(hi)))
    return out


def _check_bounds(model, ds):
    _warn_bounds(model, json.loads(ds.attrs.pop("_bounds_violations", "[]")))
    for text in pivot_messages(model.name, ds.attrs.pop("_pivot_degradations", "[]")):
        warnings.warn(text, PivotWarning, stacklevel=3)


def pivot_messages(name: str, degradations) -> list[str]:
    """One sentence per degraded pivot of :meth:`CompiledModel.pivot_degradations` (a list,
    or its JSON text as kept in a Dataset's attrs)."""
    if isinstance(degradations, str):
        degradations = json.loads(degradations)
    return [f"{name}: the pivot on {var} of the eliminated linear block (with {block}) "
            f"fell to {ratio:.2g} of its column at t = {t:.6g} s ({r0:.2g} at the start values "
            f"it was chosen at; warning below {PIVOT_WARN_RATIO:g}): the pivot order fixed at "
            f"compile time loses accuracy in this configuration; compile with "
            f"linear_blocks=\"solver\""
            for block, var, t, ratio, r0 in degradations]


def _warn_bounds(model, violations):
    """A BoundsWarning per (path, time, value, lo, hi) of :func:`_bounds_violations`, as a
    Modelica tool asserts on a variable leaving its declared range."""
    index = {f.path: f for f in model.variables}
    for path, t, v, lo, hi in violations:
        fv = index[path]
        names = [f"{side} = {q}" for side, q in (("min", fv.min_param), ("max", fv.max_param))
                 if q]
        warnings.warn(f"{model.name}: {path} left [{lo:g}, {hi:g}] {fv.unit} at t = {t:.6g} s "
                      f"(value {v:.6g} {fv.unit}{'; ' + ', '.join(names) if names else ''})",
                      BoundsWarning, stacklevel=3)


# ----------------------------------------------------------------------------- checks up front
def output_steps(t_end, dt, t0=0.0) -> int:
    """The number of output steps from t0 to t_end; ModelError unless t0, t_end and dt are
    finite, dt > 0, t_end > t0 and t_end - t0 a whole number of dt."""
    for name, v in (("t_end", t_end), ("dt", dt), ("t0", t0)):
        if not np.isfinite(v):
            raise ModelError(f"{name} = {v}: must be a finite number of seconds")
    if not (t_end > t0 and dt > 0):
        raise ModelError(f"need t_end > t0 and dt > 0 (got t0={t0}, t_end={t_end}, dt={dt})")
    n = int(round((t_end - t0) / dt))
    if n < 1 or abs(n * dt - (t_end - t0)) > 1e-9 * max(1.0, t_end):
        raise ModelError(f"t_end - t0 = {t_end - t0:g} s is not a whole number of dt = {dt:g} s")
    return n


def check_tolerances(rtol, atol):
    """ModelError unless 0 < rtol < 1 and atol > 0, both finite numbers."""
    for name, v, hi in (("rtol", rtol, 1.0), ("atol", atol, np.inf)):
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise ModelError(f"{name} must be a number, not {v!r}") from None
        if not (np.isfinite(v) and 0 < v < hi):
            raise ModelError(f"{name} = {v:g}: the {'relative' if name == 'rtol' else 'absolute'}"
                             f" tolerance must be a finite number > 0"
                             + (" and < 1" if name == "rtol" else ""))


def available_memory() -> int:
    """Bytes this process may still allocate: the smallest of the memory the system has
    available (MemAvailable), the cgroup's limit less its use, and the address-space limit
    (RLIMIT_AS) less the process's size."""
    found = []
    try:
        with open("/proc/meminfo") as f:
            found += [int(line.split()[1]) * 1024 for line in f
                      if line.startswith("MemAvailable:")]
    except OSError:
        pass
    if not found:
        try:
            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):
            pass
    try:
        limit = open("/sys/fs/cgroup/memory.max").read().strip()
        if limit != "max":
            found.append(int(limit) - int(open("/sys/fs/cgroup/memory.current").read()))
    except (OSError, ValueError):
        pass
    try:
        import resource
        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            size = 0
            with open("/proc/self/status") as f:
                size = next((int(line.split()[1]) * 1024 for line in f
                             if line.startswith("VmSize:")), 0)
            found.append(soft - size)
    except (ImportError, OSError, ValueError):
        pass
    return max(0, min(found)) if found else 2 ** 62


def _size(nbytes) -> str:
    for unit, f in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20)):
        if nbytes >= f:
            return f"{nbytes / f:.3g} {unit}"
    return f"{nbytes / 2 ** 10:.3g} KiB"


def result_bytes(model, n_points, everything=True) -> int:
    """An estimate of the memory a run of ``n_points`` output points holds at once [bytes]:
    the states and algebraics (and the solver's copy of them), every variable (with
    ``everything``) and output, the input profile, the grid, 8 bytes a value."""
    nx, nz, nu = model.x.numel(), model.z.numel(), model.u.numel()
    rows = 2 * (nx + nz) + (len(model.variables) if everything else 0) + len(model.outputs) \
        + 3 * nu + 5
    return 8 * int(n_points) * rows


def check_result_size(what, nbytes):
    """ModelError if ``nbytes`` will not fit in :func:`available_memory`."""
    free = available_memory()
    if nbytes > free:
        raise ModelError(f"{what} would need about {_size(nbytes)} of memory, more than the "
                         f"{_size(free)} available: use a larger dt, a shorter t_end or fewer "
                         "outputs")


# ----------------------------------------------------------------------------- simulate
def simulate(model, t_end: float | None = None, dt: float | None = None, *, solver="auto",
             rtol=1e-6, atol=1e-6, params=None, inputs=None, start=None, init=None,
             fix=None, free=(), t0=0.0, options=None, variables="all",
             linear_blocks="eliminate") -> xr.Dataset:
    """Simulate ``model`` (a System, CompiledModel or shipped model name) from t0 to t_end, step dt.

    ``linear_blocks`` is passed to :func:`~hydroflex.compile.compile_model` when ``model`` is
    a System or a name ("eliminate" or "solver"); a CompiledModel keeps its own.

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
    - A steady start on a chamber at its floor (0 Pa) or far from a given guess warns
      (:class:`~hydroflex.initialize.InitializationWarning`); give a guess of the pressure
      that holds the load, e.g. ``start={"cyl.p_a": 40e5}``.
    """
    if variables not in ("all", "outputs"):
        raise ModelError(f"variables must be 'all' or 'outputs', not {variables!r}")
    if isinstance(model, str):
        model = compiled_model(model, linear_blocks)    # compiled once, kept on disk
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
    check_result_size(f"{name}: a run of {n + 1:.4g} output points (t_end = {t_end:g} s, "
                      f"dt = {dt:g} s)", 8 * (n + 1))
    if isinstance(model, Component):
        model = compile_model(model, linear_blocks=linear_blocks)
    check_result_size(f"{name}: a run of {n + 1:.4g} output points (t_end = {t_end:g} s, "
                      f"dt = {dt:g} s)", result_bytes(model, n + 1, variables == "all"))
    solver = _choose_solver(model, solver)
    p = model.param_values(params)
    grid = t0 + dt * np.arange(n + 1)
    U, u0, slope = input_profile(model, inputs, grid)
    warn_missing_inputs(model, inputs)
    x0, z0, init_info = initial_point(model, p, U[:, 0], t0, mode=init, start=start, fix=fix,
                                      free=free)
    meta = {"solver": solver, "rtol": rtol, "atol": atol, "init": init_info["mode"],
            "init_residual": init_info.get("residual", 0.0)}
    if model.x.numel() == 0:            # purely algebraic: evaluate on the grid
        if model.z.numel():
            raise ModelError(f"model {model.name!r} has no states but implicit algebraic "
                             "equations; add a state or make the equations explicit")
        empty = np.zeros((0, n + 1))
        ds = _dataset(model, grid, empty, empty, U, p, dict(meta, solver="none", wall_time=0.0))
        _check_bounds(model, ds)
        return ds
    _, Nx, Nz = _scaled_dae(model)
    # restart the solver wherever an input jumps (the CVODES/IDAS manuals' advice)
    jumping = input_jumps(model, inputs, grid)
    jumps = np.flatnonzero(np.any(jumping, axis=0))
    bounds = [0, *[int(k) for k in jumps if 0 < k < n], n]
    # IDAS searches consistent algebraics at the start of each run (IDACalcIC). Where that
    # search fails (a stiff start, e.g. a flexible beam released under gravity) the run is
    # tried again without it if the start is consistent anyway: the initial point is, and
    # after a jump so are the algebraics unless the jumping inputs enter their equations.
    search_after_jumps = solver == "idas" and inputs_reach_algebraics(
        model, np.flatnonzero(np.any(jumping, axis=1)))
    X, Z = np.zeros((Nx.size, n + 1)), np.zeros((Nz.size, n + 1))
    X[:, 0], Z[:, 0] = x0, z0
    t_wall = _time.perf_counter()
    stats = {}
    for a, b in zip(bounds[:-1], bounds[1:]):
        args = {"x0": X[:, a] / Nx, "z0": Z[:, a] / Nz, "p": np.r_[p, grid[a]]}
        if model.u.numel():
            # one reference time per segment, so that u changes (and CasADi stops the solver)
            # only where an input's line really changes
            ref = grid[a]
            args["u"] = np.vstack([u0[:, a:b] + slope[:, a:b] * (ref - grid[None, a:b]),
                                   slope[:, a:b], np.full((1, b - a), ref)])
        consistent = solver == "idas" and not (a > 0 and search_after_jumps) \
            and "calc_ic" not in (options or {})
        try:
            try:
                res = _run_segment(model, solver, b - a, dt, rtol, atol, options, args, stats)
            except RuntimeError as err:
                if not (consistent and "IDACalcIC" in str(err)):
                    raise
                res = _run_segment(model, solver, b - a, dt, rtol, atol,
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
        X[:, a + 1:b + 1] = res["xf"].reshape(-1, b - a) * Nx[:, None]
        if Nz.size:
            Z[:, a + 1:b + 1] = res["zf"].reshape(-1, b - a) * Nz[:, None]
    meta["wall_time"] = _time.perf_counter() - t_wall
    meta["solver_restarts"] = len(bounds) - 2
    meta["solver_stats"] = json.dumps({k: v for k, v in stats.items()
                                       if isinstance(v, (int, float, bool, str))})
    ds = _dataset(model, grid, X, Z, U, p, meta, everything=variables == "all")
    finite = np.isfinite(X).all(axis=0) & np.isfinite(Z).all(axis=0)
    if not finite.all():
        k = int(np.argmin(finite))
        bad = [name for name in ds.data_vars if not np.isfinite(ds[name].values[k])]
        raise SimulationError(f"{model.name}: non-finite values at t = {grid[k]:.6g} s: "
                              f"{', '.join(bad[:10])}", ds.isel(time=slice(0, k)), grid[k - 1] if k else t0, bad)
    _check_bounds(model, ds)
    return ds


def _locate_failure(model, solver, p, grid, x0, z0, U, u0, slope, rtol, atol, options, meta, err,
                    start=0, X=None, Z=None):
    """Re-run step by step from grid index ``start`` to find where the solver failed; return a
    SimulationError carrying the result up to there (``X``, ``Z``: what came before start), or
    the whole (X, Z) if restarting the solver at every output point gets through."""
    _, Nx, Nz = _scaled_dae(model)
    dt = grid[1] - grid[0]
    step = integrator_for(model, solver, 1, dt, rtol, atol, options)
    xs = [X[:, k] for k in range(start)] + [x0] if X is not None else [x0]
    zs = [Z[:, k] for k in range(start)] + [z0] if Z is not None else [z0]
    x, z = x0, z0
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
    m = len(xs)
    X = np.array(xs).T
    Z = np.array(zs).T if Nz.size else np.zeros((0, m))
    if m == grid.size:      # restarting at every output point got through: not a failure
        return X, Z
    partial = _dataset(model, grid[:m], X, Z, U[:, :m], p, dict(meta, failed=1))
    partial.attrs.pop("_bounds_violations", None)
    bad, out, fast = _diagnose(model, grid[m - 1], xs[-1], zs[-1], U[:, m - 1], p)
    head = (f"{model.name}: the {solver.upper()} solver failed after t = {grid[m - 1]:.6g} s "
            f"(before t = {min(t_fail + dt, grid[-1]):.6g} s)")
    return failure(head, err, partial, float(grid[m - 1]), bad, out, fast)


def failure(head, err, partial, t_reached, bad, out, fast) -> SimulationError:
    """A SimulationError whose message lists what went wrong (see :func:`_diagnose`)."""
    msg = head
    if bad:
        msg += f"; non-finite: {', '.join(bad[:10])}"
    if out:
        msg += f"; out of bounds: {', '.join(out[:10])}"
    if fast:
        msg += f"; fastest-changing states: {', '.join(fast)}"
    msg += f". Solver said: {str(err).strip().splitlines()[-1][:300]}"
    pivots = pivot_messages(partial.attrs.get("model", "model"),
                            partial.attrs.pop("_pivot_degradations", "[]"))
    if pivots:
        msg += ". Also: " + "; ".join(pivots)
    return SimulationError(msg, partial, t_reached, bad + out)
