"""Tuning the loaders' vibration-feedback gains: the thesis's grid search, and gradients.

The thesis (ch. 8) iterated the load-pressure feedback gain k_PL over start angles and load
masses and found that the best gain depended on neither. :func:`grid_search` repeats that
search on either loader (k_PL of eq. 6.3 on loader-prop, k_vib of eq. 6.5 on loader-digital)
as one closed-loop scenario sweep (:func:`hydroflex.sweep.sweep`: any executor, resumable),
with a scenario metric as the objective, and reports the best gain per (angle, mass) and
whether it depends on them::

    gs = grid_search("loader-prop", gains=np.linspace(0, 6e-7, 13), angles_deg=[-35, -20, 0],
                     masses=[50, 100, 200], executor="processes", workers=2)
    print(gs.summary())                      # best gain per condition; one gain for all?

Beyond the thesis, :func:`tune_gradient` minimises the residual oscillation energy

    J(k) = mean over t >= t_stop of r(t)^2,   r = azimuth - (its mean over the last second)

(``rms_azimuth**2`` of :func:`hydroflex.experiments.vibration_metrics`, the same residual)
with its exact derivative dJ/dk from forward sensitivities through the IDAS integration of
the whole sampled loop; scipy's L-BFGS-B uses the exact gradient. :class:`ClosedLoopCost` has
two engines:

``native`` (default)  :func:`hydroflex.discrete.simulate_closed_loop` with
                      ``sensitivities=[gain]``: the compiled loop integrates dy/dk with IDAS's
                      forward sensitivities between the samples, from CasADi-generated
                      directional derivatives of the plant's residual, and carries them
                      through each controller step (its CasADi derivative); a run with
                      sensitivities costs about two plain runs (``hydroflex bench --case
                      tuning``).
``casadi``            the loop that simulate_closed_loop composes with ``mapaccum`` (one MX
                      function per 20 ms sample: an IDAS call and the controller step), the
                      gain fed in symbolically, J differentiated by CasADi (``mode``
                      "forward" or "adjoint") through its IDAS integrators. It needs IDAS's
                      consistent-initialisation search at every sample restart (``calc_ic``)
                      and fails where that search does (the digital loader, large gains);
                      each gradient costs tens of seconds. Kept as the independent check.
"""
from __future__ import annotations

import json
import math
import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import xarray as xr

from .core import ModelError
from .experiments.closed_loop import FEEDBACK_GAINS as GAINS  # machine -> its feedback gain
from .experiments.closed_loop import (BOOM_ANGLE, INIT_PREFIX, boom_angle_limits, classify_path,
                                      closed_loop_setup, gain_path, loader_of)
from .options import interval, nonnegative, positive, whole
from .sweep import sweep

ANGLE_PATH = INIT_PREFIX + BOOM_ANGLE
MASS_PATH = "load.m"
# objectives to maximise (the others are minimised)
MAXIMISE = {"zeta"}


# ----------------------------------------------------------------------------- grid search
@dataclass
class GainSearch:
    """The result of :func:`grid_search`.

    ``ds``: the sweep (runs over gain x angle x mass, metrics per run); ``objective``: the
    metric; ``cost``: the objective over (gain, angle_deg, mass) (NaN for failed runs);
    ``best``: one row per (angle, mass) with the best gain on the grid, its objective, the
    refined best gain (parabola through the best grid point and its neighbours) and, at the
    single gain best over all conditions, the objective and its excess over the condition's
    own best (``regret``); ``single_gain``; ``depends``: whether the best gain depends on
    angle or mass (see :func:`analyse`; None with a single condition)."""

    machine: str
    gain: str
    objective: str
    ds: xr.Dataset
    cost: xr.DataArray
    best: list
    single_gain: float
    depends: bool | None
    reason: str
    wall_time: float = math.nan
    runs: int = 0

    def summary(self) -> str:
        unit, f = _display(self.objective)
        lines = [f"{self.machine}: {self.gain} over {self.cost.sizes['gain']} values x "
                 f"{self.cost.sizes['angle_deg']} start angles x {self.cost.sizes['mass']} "
                 f"load masses ({self.runs} runs, {self.wall_time:.1f} s); objective "
                 f"{self.objective}", "",
                 f"| boom angle [deg] | tip mass [kg] | best {self.gain} | refined | "
                 f"{self.objective} [{unit}] | at single gain | regret |",
                 "|---|---|---|---|---|---|---|"]
        for r in self.best:
            lines.append(f"| {r['angle_deg']:g} | {r['mass']:g} | {r['best_gain']:.3g} | "
                         f"{r['refined_gain']:.3g} | {r['best_cost'] * f:.4g} | "
                         f"{r['cost_at_single'] * f:.4g} | {100 * r['regret']:.1f} % |")
        verdict = {None: "undecided", True: "depends", False: "does not depend"}[self.depends]
        lines += ["", f"single gain for all conditions: {self.single_gain:.3g}; "
                      f"{verdict} on angle and mass: {self.reason}"]
        return "\n".join(lines)


def _display(objective):
    from .experiments import METRIC_UNITS
    return METRIC_UNITS.get(objective, ("", 1.0))


def grid_search(machine, gains, angles_deg=(-20.0,), masses=(100.0,), *, scenario="lift-tilt",
                objective="rms_azimuth", damping=True, t_end=None, executor="serial",
                workers=None, out=None, progress=None, tolerance=0.05, **sweep_options):
    """The thesis's gain search: ``machine``'s feedback gain over ``gains`` x start boom
    angles ``angles_deg`` [deg] (held by the static initialisation) x tip load masses
    ``masses`` [kg], scenario ``scenario`` under the machine's controller, one closed-loop
    sweep (``executor``, ``workers``, ``out`` as in :func:`hydroflex.sweep.sweep`).
    ``objective``: a scenario metric (minimised; ``zeta`` is maximised). Returns a
    :class:`GainSearch`; ``tolerance``: see :func:`analyse`."""
    machine = loader_of(machine)
    gains = _values("gains", gains)
    if gains.size < 2 or np.any(np.diff(gains) <= 0):
        raise ModelError(f"grid_search: gains must be at least two increasing values, got "
                         f"{gains.tolist()}")
    angles_deg, masses = _values("angles_deg", angles_deg), _values("masses", masses)
    lo, hi = np.degrees(boom_angle_limits())
    outside = angles_deg[~((angles_deg > lo) & (angles_deg < hi))]
    if outside.size:
        raise ModelError(f"grid_search: angles_deg {outside[0]:g} is outside the start boom "
                         f"angles the loader can hold, {lo:.1f}..{hi:.1f} deg (the lift "
                         "cylinder's stroke)")
    if np.any(masses <= 0):
        raise ModelError(f"grid_search: masses {masses[masses <= 0][0]:g} kg: a tip load mass "
                         "must be > 0")
    nonnegative("grid_search: tolerance", tolerance, "")
    path = gain_path(machine)
    from .experiments import METRIC_UNITS
    if objective not in METRIC_UNITS:
        raise ModelError(f"grid_search: objective {objective!r} is not a scenario metric; the "
                         f"metrics are {list(METRIC_UNITS)}")
    t = _time.perf_counter()
    ds = sweep(machine, scenario, grid={path: gains, ANGLE_PATH: np.radians(angles_deg),
                                        MASS_PATH: np.asarray(masses, float)},
               damping=damping, t_end=t_end, executor=executor, workers=workers, out=out,
               progress=progress, **sweep_options)
    wall = _time.perf_counter() - t
    if not (ds["status"] == "ok").any():
        first = " ".join(str(ds["error"].values[0]).split())
        raise RuntimeError(f"grid_search: every one of the {ds.sizes['run']} runs failed (run 0: "
                           f"{first[:300]}); see the error variable of the sweep")
    if objective not in ds.data_vars or ds[objective].dims != ("run",):
        raise ModelError(f"grid_search: objective {objective!r} is not a per-run metric; "
                         f"metrics: {[n for n, v in ds.data_vars.items() if v.dims == ('run',)]}")
    res = analyse(ds, path, objective, tolerance=tolerance)
    res.machine, res.wall_time, res.runs = machine, wall, ds.sizes["run"]
    return res


def _values(name, values) -> np.ndarray:
    """A 1-d array of finite numbers (at least one), or ModelError naming ``name``."""
    try:
        v = np.atleast_1d(np.asarray(values, float))
    except (TypeError, ValueError):
        raise ModelError(f"grid_search: {name} must be numbers, got {values!r}") from None
    if v.ndim != 1 or not v.size:
        raise ModelError(f"grid_search: {name} must be a list of numbers, got {values!r}")
    bad = v[~np.isfinite(v)]
    if bad.size:
        raise ModelError(f"grid_search: {name} holds {bad[0]}; every value must be finite")
    return v


def analyse(ds, gain, objective="rms_azimuth", angle=ANGLE_PATH, mass=MASS_PATH,
            tolerance=0.05) -> GainSearch:
    """Best gain per (angle, mass) of a gain x angle x mass sweep ``ds``.

    The best gain depends on angle and mass ("depends") unless one gain serves every
    condition: the single gain minimising the worst relative excess (regret) of the objective
    over each condition's own best grid point keeps that excess within ``tolerance`` (default
    5 %) everywhere, or every condition's best lies within one grid step of it."""
    sign = -1.0 if objective in MAXIMISE else 1.0
    ok = ds["status"].values == "ok"
    g = np.unique(ds[gain].values)
    a = np.unique(ds[angle].values)
    m = np.unique(ds[mass].values)
    C = np.full((g.size, a.size, m.size), np.nan)
    for k in np.flatnonzero(ok):
        C[np.searchsorted(g, ds[gain].values[k]), np.searchsorted(a, ds[angle].values[k]),
          np.searchsorted(m, ds[mass].values[k])] = ds[objective].values[k]
    cost = xr.DataArray(C, dims=("gain", "angle_deg", "mass"),
                        coords={"gain": g, "angle_deg": np.round(np.degrees(a), 9), "mass": m},
                        name=objective)
    S = sign * C                                   # minimise S
    if np.isnan(S).all(axis=0).any():
        raise ModelError("analyse: every run failed at some (angle, mass); see ds['error']")
    ib = np.nanargmin(S, axis=0)                   # (angle, mass)
    best_S = np.nanmin(S, axis=0)
    # regret of using gain j everywhere: relative excess over each condition's best
    scale = np.where(np.abs(best_S) > 0, np.abs(best_S), 1.0)
    regret = (S - best_S[None]) / scale[None]
    worst = np.nanmax(np.where(np.isnan(regret), np.inf, regret).reshape(g.size, -1), axis=1)
    j = int(np.argmin(worst))
    near = np.abs(ib - j) <= 1
    depends = not (worst[j] <= tolerance or near.all())
    if a.size * m.size == 1:
        depends = None
        reason = ("one start angle and one load mass: whether the best gain depends on them "
                  "needs more than one condition")
    elif depends:
        reason = (f"no single gain stays within {100 * tolerance:.0f} % of every condition's "
                  f"best (the best, {g[j]:.3g}, is {100 * worst[j]:.1f} % worse somewhere) and "
                  f"the best gains span {g[ib.min()]:.3g}..{g[ib.max()]:.3g}")
    else:
        reason = (f"the gain {g[j]:.3g} is at most {100 * worst[j]:.1f} % worse than each "
                  f"condition's best grid gain; the best gains span "
                  f"{g[ib.min()]:.3g}..{g[ib.max()]:.3g}"
                  f"{' (all within one grid step of it)' if near.all() else ''}")
    rows = []
    for ia, av in enumerate(a):
        for im, mv in enumerate(m):
            k = ib[ia, im]
            rows.append({"angle_deg": float(np.degrees(av)), "mass": float(mv),
                         "best_gain": float(g[k]), "refined_gain": _refine(g, S[:, ia, im], k),
                         "best_cost": float(C[k, ia, im]),
                         "cost_at_single": float(C[j, ia, im]),
                         "regret": float(regret[j, ia, im])})
    return GainSearch(ds.attrs.get("machine", ""), gain, objective, ds, cost, rows,
                      float(g[j]), None if depends is None else bool(depends), reason)


def _refine(g, s, k):
    """Vertex of the parabola through the best grid point and its two neighbours."""
    if k == 0 or k == g.size - 1 or not np.isfinite(s[k - 1:k + 2]).all():
        return float(g[k])
    x, y = g[k - 1:k + 2], s[k - 1:k + 2]
    A = np.vstack([x ** 2, x, np.ones(3)]).T
    c2, c1, _ = np.linalg.solve(A, y)
    return float(-c1 / (2 * c2)) if c2 > 0 else float(g[k])


# ----------------------------------------------------------------------------- gradients
class ClosedLoopCost:
    """J(k): the residual oscillation energy of one closed-loop scenario run as a function of
    the feedback gain k, with dJ/dk by CasADi sensitivities through the closed loop.

    ``condition``: fixed values as in a closed-loop sweep (``"load.m"``,
    ``"init.boom_joint.phi_rel"``, ``"prop.hp.tau"``, ...); ``engine``: "native" or "casadi"
    (module docstring); ``mode`` (casadi engine): "forward" (forward sensitivities, one
    direction) or "adjoint" (reverse mode through the integrators).
    Counters: ``n_cost`` and ``n_gradient`` evaluations, ``time_cost`` and ``time_gradient``
    [s]; ``reference`` is the plain run's ``rms_azimuth**2`` at the gain it was built at."""

    def __init__(self, machine, scenario="lift-tilt", condition=None, *, damping=True,
                 t_end=None, dt=1e-3, mode="forward", engine="native", rtol=1e-6, atol=1e-6):
        from .discrete import simulate_closed_loop  # noqa: F401  (the loop it composes)
        from .experiments import scenario as named
        from .initialize import initial_point, model_initialization
        from .inputs import InputProfile
        if mode not in ("forward", "adjoint"):
            raise ModelError(f"mode must be 'forward' or 'adjoint', not {mode!r}")
        if engine not in ("native", "casadi"):
            raise ModelError(f"engine must be 'native' or 'casadi', not {engine!r}")
        if engine == "native" and mode == "adjoint":
            raise ModelError("mode='adjoint' needs engine='casadi' (the native engine "
                             "integrates forward sensitivities)")
        if damping is False:
            raise ModelError("ClosedLoopCost tunes the feedback gain: damping off would set it "
                             "to 0 and the tuned value would turn it back on")
        self.engine = engine
        condition = dict(condition or {})
        if engine == "native":
            self._init_native(machine, scenario, condition, damping, t_end, dt, rtol, atol)
            return
        model, cl, _ = closed_loop_setup(machine, scenario, ["azimuth"], t_end, dt, condition,
                                          damping, False,
                                          {"options": {"calc_ic": True}, "rtol": rtol,
                                           "atol": atol})
        ctrl = cl.controller()[0]
        self.machine, self.scenario, self.mode = cl.machine, scenario, mode
        self.gain = f"{ctrl.name}.{GAINS[cl.machine]}"
        self.condition = condition
        if any(classify_path(ctrl, p) == ("controller", GAINS[cl.machine]) for p in condition):
            raise ModelError(f"condition fixes the tuned gain {self.gain}; leave it out")
        sc = named(scenario)
        self.t_stop, self.t_end = sc.t_stop, cl.t_end
        # one plain run builds (and caches) the loop with these options and gives the check
        t0 = _time.perf_counter()
        ds = cl.run(model, {})
        self.reference = cl.metrics(ds)["rms_azimuth"] ** 2
        self.k_built = float(json.loads(ds.attrs["controller_parameters"])[GAINS[cl.machine]])
        L = self._loop(model, ctrl, cl)
        plant_p, cparams, init = cl.split({})
        p = model.param_values(plant_p)
        pc = ctrl.param_values(cparams)
        self.index = [q["path"] for q in ctrl.params].index(GAINS[cl.machine])
        nx, nz, nd, ny = L.sizes()
        m, Ts = L.m, ctrl.Ts
        N = int(round(cl.t_end / Ts))
        grid = dt * np.arange(N * m + 1)
        tk = Ts * np.arange(N + 1)
        inputs = {**sc.joystick, **sc.plant_inputs}
        in_paths = {fv.path for fv in model.inputs}
        plant_in = {k: v for k, v in inputs.items() if k in in_paths}
        prof = InputProfile(model, plant_in, grid)
        jumps = np.any(prof.jumping[L.tab_rows], axis=0) \
            if L.tab_rows else np.zeros(grid.size, bool)
        if np.any(jumps[np.arange(grid.size) % m != 0][:-1]):
            raise ModelError(f"scenario {scenario!r}: a plant input jumps inside a sample; "
                             "gradient tuning supports scenarios without such jumps")
        U, u0, slope = prof.U, prof.u0, prof.slope
        for r in L.driven:
            U[r, :] = model.inputs[r].start
        defaults = {i["name"]: i["default"] for i in ctrl.inputs}
        Cin = np.zeros((len(L.table_ctrl), N + 1))
        for k, name in enumerate(L.table_ctrl):
            Cin[k] = InputProfile.sampled(name, inputs.get(name, defaults[name]), tk)
        tr = L.tab_rows
        D = L.layout.data(tk, u0[tr], slope[tr], Cin)
        own = model_initialization(model)
        x0, z0, _ = initial_point(model, p, U[:, 0], 0.0, mode=own["mode"],
                                  fix={**own["fix"], **init}, free=own["free"])
        y_before = [model.inputs[r].start if r >= 0 else 0.0 for r in L.cmd_rows]
        acc0 = L.layout.acc(x0, z0, ctrl.state_values(None), y_before)
        # J(k) through the composed loop
        k = ca.MX.sym("k")
        pcs = ca.vertcat(ca.DM(pc[:self.index]), k, ca.DM(pc[self.index + 1:]))
        _, traj, _ = L.mapped(N)(ca.DM(acc0), ca.DM(D), ca.repmat(ca.DM(p), 1, N),
                                 ca.repmat(pcs, 1, N))
        XZ = ca.reshape(traj, nx + nz, m * N)
        names = [o[0] for o in model.outputs]
        expr = model.out_exprs[names.index("azimuth")]
        if ca.depends_on(expr, model.u):
            raise ModelError("ClosedLoopCost: the azimuth output depends on the plant inputs")
        az_f = ca.Function("azimuth", [model.t, model.x, model.z, model.u, model.p], [expr])
        az = az_f.map(m * N)(ca.DM(grid[1:]).T, XZ[:nx, :], XZ[nx:, :],
                             ca.DM.zeros(model.u.numel(), m * N), ca.repmat(ca.DM(p), 1, m * N)).T
        g = grid[1:]                    # the t0 point lies before t_stop and the last second
        after = np.flatnonzero(g >= self.t_stop).tolist()
        final = np.flatnonzero(g >= grid[-1] - 1.0).tolist()
        r = az[after] - ca.sum1(az[final]) / len(final)
        J = ca.sumsqr(r) / len(after)
        self._J = ca.Function("J", [k], [J])
        dJ = ca.jtimes(J, k, ca.DM(1.0), mode == "adjoint")
        self._dJ = ca.Function("dJ", [k], [J, dJ])
        self.n_cost = self.n_gradient = 0
        self.time_cost = self.time_gradient = 0.0
        self.time_build = _time.perf_counter() - t0
        J0 = self.cost(self.k_built)
        if not abs(J0 - self.reference) <= 1e-3 * abs(self.reference) + 1e-18:
            raise RuntimeError(f"ClosedLoopCost: J = {J0:.6g} at the built gain, but the run "
                               f"gives rms_azimuth^2 = {self.reference:.6g}; the layout of the "
                               "closed loop (hydroflex.loop.LoopLayout) has changed")

    def _init_native(self, machine, scenario, condition, damping, t_end, dt, rtol, atol):
        from .experiments import scenario as named
        model, cl, _ = closed_loop_setup(machine, scenario, ["azimuth"], t_end, dt, condition,
                                          damping, False, {"rtol": rtol, "atol": atol})
        ctrl = cl.controller()[0]
        self.machine, self.scenario, self.mode = cl.machine, scenario, "forward"
        self.gain = f"{ctrl.name}.{GAINS[cl.machine]}"
        self.condition = condition
        if any(classify_path(ctrl, p) == ("controller", GAINS[cl.machine]) for p in condition):
            raise ModelError(f"condition fixes the tuned gain {self.gain}; leave it out")
        self.t_stop, self.t_end = named(scenario).t_stop, cl.t_end
        self.n_cost = self.n_gradient = 0
        self.time_cost = self.time_gradient = 0.0
        t0 = _time.perf_counter()
        self._run = lambda k, sens: cl.run(model, {} if k is None else {self.gain: k},
                                           sensitivities=[self.gain] if sens else ())
        ds = self._run(None, False)
        self.reference = cl.metrics(ds)["rms_azimuth"] ** 2
        self.k_built = float(json.loads(ds.attrs["controller_parameters"])[GAINS[cl.machine]])
        self._run(self.k_built, True)          # builds the sensitivity libraries
        self.time_build = _time.perf_counter() - t0

    def _native_J(self, ds, with_gradient):
        """J and dJ/dk from a run (its azimuth and, with sensitivities, d(azimuth)/dk)."""
        from .discrete import sensitivity_name
        from .experiments import residual
        t = ds.time.values
        r = residual(t, ds["azimuth"].values, self.t_stop)
        J = float(np.mean(r ** 2))
        if not with_gradient:
            return J
        dr = residual(t, ds[sensitivity_name("azimuth", self.gain)].values, self.t_stop)
        return J, float(2 * np.mean(r * dr))

    @staticmethod
    def _loop(model, ctrl, cl):
        """The composed loop simulate_closed_loop cached on the plant for this controller and
        these options (its MX sample function, mapaccum'ed)."""
        found = [v for key, v in model.cache.items()
                 if isinstance(key, tuple) and key and key[0] == "closed_loop"
                 and key[1] == id(ctrl) and json.loads(key[-1]).get("calc_ic") is True
                 and getattr(v, "dt", None) == cl.dt]
        need = ("sizes", "mapped", "m", "driven", "tab_rows", "table_ctrl", "cmd_rows")
        if not found or not all(hasattr(found[-1], a) for a in need):
            raise RuntimeError("ClosedLoopCost: the closed loop is not cached on the plant as "
                               "hydroflex.discrete caches it (its internals changed)")
        return found[-1]

    def cost(self, k) -> float:
        """J(k) [rad^2]."""
        t = _time.perf_counter()
        J = self._native_J(self._run(float(k), False), False) if self.engine == "native" \
            else float(self._J(float(k)))
        self.n_cost += 1
        self.time_cost += _time.perf_counter() - t
        return J

    def gradient(self, k):
        """(J(k), dJ/dk) by sensitivities ([rad^2], [rad^2 per unit of k])."""
        t = _time.perf_counter()
        try:
            if self.engine == "native":
                J, dJ = self._native_J(self._run(float(k), True), True)
            else:
                J, dJ = (float(v) for v in self._dJ(float(k)))
        except RuntimeError as err:
            raise RuntimeError(f"ClosedLoopCost: the {self.mode} sensitivity solve failed at "
                               f"{self.gain} = {float(k):.6g}"
                               + ("; mode='forward' is the more robust" if self.mode == "adjoint"
                                  else "") + f": {str(err).strip().splitlines()[-1]}") from None
        self.n_gradient += 1
        self.time_gradient += _time.perf_counter() - t
        return J, dJ


@dataclass
class GradientTuning:
    """The result of :func:`tune_gradient`: the optimum ``gain`` and its ``cost`` J [rad^2]
    (``rms`` = sqrt(J) [rad]), iterations, cost and gradient evaluations (each one closed-loop
    simulation, with sensitivities for a gradient), wall time [s], the optimiser's message,
    the history [(gain, J, dJ/dk)] and the gains where the gradient fell back to differences."""

    machine: str
    gain_path: str
    gain: float
    cost: float
    rms: float
    nit: int
    n_cost: int
    n_gradient: int
    wall_time: float
    message: str
    mode: str
    engine: str = "native"
    history: list = field(default_factory=list)
    fallbacks: list = field(default_factory=list)   # [(gain, error)]: gradient by differences

    def summary(self) -> str:
        return (f"{self.machine}: {self.gain_path} = {self.gain:.4g} "
                f"(gradient, {self.engine} {self.mode}), "
                f"rms_azimuth {self.rms * 1e3:.4g} mrad after {self.nit} iterations, "
                f"{self.n_gradient} gradient and {self.n_cost} cost evaluations, "
                f"{self.wall_time:.1f} s ({self.message})"
                + (f"; {len(self.fallbacks)} gradients by central differences where the "
                   "sensitivity solve failed" if self.fallbacks else ""))


def tune_gradient(machine, scenario="lift-tilt", conditions=None, *, x0=None, bounds=None,
                  mode="forward", engine="native", damping=True, t_end=None, maxiter=15,
                  rtol=1e-6, atol=1e-6, gtol=1e-3, ftol=1e-4, costs=None) -> GradientTuning:
    """Minimise the mean over ``conditions`` (a list of {path: value}, default one nominal
    condition) of J(k), the residual azimuth energy, over ``machine``'s feedback gain k with
    scipy's L-BFGS-B and the exact gradient (:class:`ClosedLoopCost`, ``engine`` "native" or
    "casadi", ``mode`` "forward" or "adjoint" for casadi). ``x0``: start gain (default: the
    controller's); ``bounds``: (lo, hi) (default
    0..10 x0). The gain is scaled by x0 and J by its value at x0; ``gtol`` applies to that
    scaled gradient and ``ftol`` to the decrease of J per iteration in units of J at x0
    (L-BFGS-B's test on J/J(x0); J carries the solver's noise, ~1e-5 relative at rtol 1e-6: a
    smaller ftol only spends line-search evaluations); at most 3 * maxiter evaluations.
    ``costs``: prebuilt ClosedLoopCost objects to reuse. Where the
    sensitivity solve fails (IDAS's consistent-initialisation line search can at large gains)
    that gradient is taken by central differences and listed in ``fallbacks``."""
    from scipy.optimize import minimize
    t = _time.perf_counter()
    # every option checked before the closed loops are built (a minute or more)
    if x0 is not None:
        positive("tune_gradient: the start gain x0", x0, "")
    if bounds is not None:
        bounds = interval("tune_gradient: bounds", bounds)
    whole("tune_gradient: maxiter", maxiter)
    for name, v in (("gtol", gtol), ("ftol", ftol)):
        positive(f"tune_gradient: {name}", v, "")
    if conditions is not None and (not isinstance(conditions, (list, tuple)) or not conditions
                                   or not all(isinstance(c, dict) for c in conditions)):
        raise ModelError(f"tune_gradient: conditions must be a non-empty list of {{path: value}}"
                         f" (None: one nominal condition), got {conditions!r}")
    costs = costs or [ClosedLoopCost(machine, scenario, c, damping=damping, t_end=t_end,
                                     mode=mode, engine=engine, rtol=rtol, atol=atol)
                      for c in (conditions or [{}])]
    k0 = float(costs[0].k_built if x0 is None else x0)
    if not k0 > 0:
        raise ModelError(f"tune_gradient: the start gain x0 must be positive, got {k0!r}")
    lo, hi = bounds if bounds is not None else (0.0, 10 * k0)
    if not lo <= k0 <= hi:
        raise ModelError(f"tune_gradient: the start gain {k0:g} lies outside bounds = "
                         f"({lo:g}, {hi:g}); give x0 inside them")
    history = []

    fallbacks = []

    def one(c, k):
        try:
            return c.gradient(k)
        except RuntimeError as err:         # the sensitivity solve failed: central differences
            fallbacks.append((k, str(err)[:200]))
            h = 1e-3 * k0
            return c.cost(k), (c.cost(k + h) - c.cost(k - h)) / (2 * h)

    def mean_J_dJ(k):
        vals = [one(c, k) for c in costs]
        return float(np.mean([v[0] for v in vals])), float(np.mean([v[1] for v in vals]))

    J0 = float(np.mean([c.cost(k0) for c in costs]))

    def fun(s):
        k = float(s[0]) * k0
        J, dJ = mean_J_dJ(k)
        history.append((k, J, dJ))
        return J / J0, np.array([dJ * k0 / J0])

    res = minimize(fun, [1.0], jac=True, method="L-BFGS-B", bounds=[(lo / k0, hi / k0)],
                   options={"maxiter": maxiter, "maxfun": 3 * maxiter, "gtol": gtol,
                            "ftol": ftol})
    k_opt = float(res.x[0]) * k0
    J = float(res.fun) * J0
    return GradientTuning(costs[0].machine, costs[0].gain, k_opt, J, math.sqrt(J),
                          int(res.nit), sum(c.n_cost for c in costs),
                          sum(c.n_gradient for c in costs), _time.perf_counter() - t,
                          str(res.message), costs[0].mode, costs[0].engine, history,
                          fallbacks)
