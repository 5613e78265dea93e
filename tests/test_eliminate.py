"""Large linear blocks solved in generated code (linear_blocks="eliminate") against the solver
path ("solver": IDAS keeps them) and against independent solutions."""
import warnings

import casadi as ca
import numpy as np
import pytest

import hydroflex as hf
from hydroflex.components import planar as pl
from hydroflex.eliminate import EliminationError, sparse_lu_solve

from test_planar import _connect_chain, _fourbar_kinematics, _minimal_coordinate_solution


def _agree(a, b, names, tol=1e-4, floor=1e-6):
    """Largest deviation of b from a over ``names``, relative to each one's range; an output
    that (almost) does not move is measured against ``floor`` times its magnitude instead
    (both runs at rtol 1e-8: their noise is far below that)."""
    worst = (0.0, "")
    for k in names:
        x, y = np.asarray(a[k].values, float), np.asarray(b[k].values, float)
        scale = max(np.ptp(x), floor * np.max(np.abs(x)), 1e-300)
        d = float(np.max(np.abs(x - y)) / scale)
        worst = max(worst, (d, k))
    assert worst[0] <= tol, f"{worst[1]} deviates by {worst[0]:.3g} of its range"
    return worst


# ------------------------------------------------------------------ the sparse LU itself
def test_sparse_lu_matches_numpy_on_a_badly_scaled_sparse_system():
    """A sparse system mixing a compliance of 1e-13 with unit entries and an entry that is
    zero on the diagonal (it needs a pivot off the diagonal): the symbolic LU, evaluated at
    other values of its symbols than the ones the pivots were chosen at, equals numpy's
    dense solve to rounding."""
    rng = np.random.default_rng(3)
    n = 30
    a = ca.SX.sym("a", n)
    J = ca.SX(n, n)
    for i in range(n):
        J[i, i] = 1.0 + a[i] ** 2
        J[i, (i + 1) % n] = a[(i + 3) % n]
        J[(i + 7) % n, i] = 0.5 * ca.cos(a[i])
    J[4, 4] = 1e-13 * (1 + a[4] ** 2)          # a compliance
    J[9, 9] = 0                                  # no diagonal entry: must pivot off it
    J[9, 3] = 2.0 + a[9]
    b = ca.sin(a) + 1e-3 * ca.DM(rng.normal(size=n))
    a0 = rng.normal(size=n)
    Jn = np.array(ca.Function("J", [a], [ca.densify(J)])(a0))
    x, stats = sparse_lu_solve(J, b, Jn)
    f = ca.Function("f", [a], [x, J, b])
    for val in (a0, a0 + 0.05 * rng.normal(size=n)):
        xs, Js, bs = (np.array(v).ravel() if k != 1 else np.array(v) for k, v in enumerate(f(val)))
        ref = np.linalg.solve(Js, bs)
        assert np.max(np.abs(xs - ref)) <= 1e-9 * np.max(np.abs(ref))
        assert np.max(np.abs(Js @ xs - bs)) <= 1e-12 * np.max(np.abs(bs))
    assert stats.n == n and stats.min_pivot_ratio >= 0.1


def test_sparse_lu_refuses_a_block_singular_at_the_start_values():
    a = ca.SX.sym("a", 2)
    J = ca.vertcat(ca.horzcat(a[0], a[1]), ca.horzcat(2 * a[0], 2 * a[1]))
    with pytest.raises(EliminationError, match="singular"):
        sparse_lu_solve(J, ca.vertcat(1, 2), np.array([[1.0, 1.0], [2.0, 2.0]]))


def test_unknown_mode_is_a_clear_error():
    with pytest.raises(hf.ModelError, match="linear_blocks"):
        hf.compile_model(_pendulum_pair(), linear_blocks="qr")


# ------------------------------------------------------------------ mechanisms
def _pendulum_pair():
    """A double pendulum (an open chain): its accelerations and joint forces form one linear
    block; eliminated, every algebraic unknown is gone."""
    s = hf.System("double_pendulum")
    s.add(g=pl.Fixed(), j1=pl.Revolute(c=0.02), j2=pl.Revolute(),
          b1=pl.Bar(m=1.0, L=0.5, guess={"x": 0.25, "y": 0.0, "phi": 0.0}),
          b2=pl.Bar(m=2.0, L=0.4, guess={"x": 0.7, "y": 0.0, "phi": 0.0}))
    s.j1.set_start(phi_rel=0.3)
    s.j2.set_start(phi_rel=-0.5)
    _connect_chain(s, (s.g.frame, s.j1.frame_a), (s.j1.frame_b, s.b1.frame_a),
                   (s.b1.frame_b, s.j2.frame_a), (s.j2.frame_b, s.b2.frame_a))
    return s


def test_open_chain_becomes_an_ode_and_runs_on_cvodes():
    s = _pendulum_pair()
    old = hf.compile_model(s, linear_blocks="solver")
    new = hf.compile_model(s, linear_blocks="eliminate")
    assert not old.is_ode and new.is_ode
    assert len(new.states) == len(old.states) == 4
    assert any("eliminated (block" in line for line in new.log)
    a = hf.simulate(old, 3.0, 1e-2, rtol=1e-10, atol=1e-10)
    b = hf.simulate(new, 3.0, 1e-2, rtol=1e-10, atol=1e-10)
    assert a.attrs["solver"] == "idas" and b.attrs["solver"] == "cvodes"
    assert np.ptp(a["j2.phi_rel"].values) > 0.5                    # it really swung
    _agree(a, b, [v.path for v in old.variables if np.ptp(a[v.path].values) > 0],
           tol=1e-6)


def _fourbar(s, a=0.3, b=1.0, c=0.8, d=0.9, th0=1.0, masses=(2.0, 3.0, 2.5), damping=0.05,
             prefix=""):
    P = np.array(_fourbar_kinematics(th0, a, b, c, d))
    n = lambda k: prefix + k
    s.add(**{n("g2"): pl.Fixed(), n("g4"): pl.Fixed(x0=d), n("j2"): pl.Revolute(c=damping),
             n("j3"): pl.Revolute(), n("j4"): pl.Revolute(), n("j5"): pl.Revolute(),
             n("crank"): pl.Bar(m=masses[0], L=a, start={"phi": th0}),
             n("coupler"): pl.Bar(m=masses[1], L=b, guess=dict(zip("xy", P[1][:2]), phi=P[1][2])),
             n("rocker"): pl.Bar(m=masses[2], L=c, guess=dict(zip("xy", P[2][:2]), phi=P[2][2]))})
    g = lambda k: getattr(s, n(k))
    g("crank").set_start(fixed=False, x=P[0][0], y=P[0][1])
    _connect_chain(s, (g("g2").frame, g("j2").frame_a), (g("j2").frame_b, g("crank").frame_a),
                   (g("crank").frame_b, g("j3").frame_a), (g("j3").frame_b, g("coupler").frame_a),
                   (g("coupler").frame_b, g("j4").frame_a), (g("j4").frame_b, g("rocker").frame_b),
                   (g("rocker").frame_a, g("j5").frame_b), (g("j5").frame_a, g("g4").frame))
    return s


def _one_dof_on_both_paths(s, t_end):
    """A one-degree-of-freedom mechanism compiled on both paths (two states each, fewer
    algebraics once eliminated) and run to ``t_end`` at rtol 1e-10: (solver-path model,
    {path: Dataset})."""
    old = hf.compile_model(s, linear_blocks="solver")
    new = hf.compile_model(s, linear_blocks="eliminate")
    assert len(new.states) == len(old.states) == 2
    assert len(new.algebraics) < len(old.algebraics)
    return old, {m: hf.simulate(model, t_end, 1e-2, rtol=1e-10, atol=1e-10)
                 for m, model in (("solver", old), ("eliminate", new))}


def test_four_bar_eliminated_matches_solver_path_and_minimal_coordinates():
    a, b, c, d, th0 = 0.3, 1.0, 0.8, 0.9, 1.0
    masses, damping = (2.0, 3.0, 2.5), 0.05
    s = _fourbar(hf.System("fourbar"))
    old, ds = _one_dof_on_both_paths(s, 10.0)
    inertias = [m * L ** 2 / 12 for m, L in zip(masses, (a, b, c))]
    ref = _minimal_coordinate_solution(lambda q: _fourbar_kinematics(q, a, b, c, d, ca), masses,
                                       inertias, lambda J: damping, th0, ds["solver"].time.values)
    assert np.ptp(ref) > 1.0
    for m in ds:
        assert np.max(np.abs(ds[m]["crank.phi"].values - ref)) < 1e-5, m
    names = [v.path for v in old.variables if np.ptp(ds["solver"][v.path].values) > 0]
    _agree(ds["solver"], ds["eliminate"], names, tol=1e-6)


def test_two_loop_mechanism_eliminated_matches_solver_path_and_minimal_coordinates():
    """One crank drives a four-bar (coupler, rocker) and a slider-crank (rod, slider on a
    rail): two closed loops, one degree of freedom. Reference: Lagrange's equation in the crank
    angle over the closed-form kinematics of both loops."""
    a, b, c, d, th0 = 0.3, 1.0, 0.8, 0.9, 1.0
    masses4, damping = (2.0, 3.0, 2.5), 0.05
    br, m_rod, m_sl = 0.7, 2.0, 4.0
    s = _fourbar(hf.System("two_loops"))

    def slider_kin(th, m=np):
        Bx, By = a * m.cos(th), a * m.sin(th)
        xs = Bx + m.sqrt(br * br - By * By)
        atan2 = np.arctan2 if m is np else ca.atan2
        return [[(Bx + xs) / 2, By / 2, atan2(-By, xs - Bx)], [xs, 0.0 * th, 0.0 * th]]
    R = np.array(slider_kin(th0))
    s.add(jr=pl.Revolute(), rod=pl.Bar(m=m_rod, L=br, guess=dict(zip("xy", R[0][:2]), phi=R[0][2])),
          js=pl.Revolute(), slider=pl.Body(m=m_sl, I=0.01, guess={"x": R[1][0]}),
          rail=pl.Prismatic(ex=1.0, ey=0.0, c=2.0, guess={"s": R[1][0]}))
    _connect_chain(s, (s.crank.frame_b, s.jr.frame_a), (s.jr.frame_b, s.rod.frame_a),
                   (s.rod.frame_b, s.js.frame_a), (s.js.frame_b, s.slider.frame),
                   (s.g2.frame, s.rail.frame_a), (s.rail.frame_b, s.slider.frame))
    old, ds = _one_dof_on_both_paths(s, 6.0)
    kin = lambda q: _fourbar_kinematics(q, a, b, c, d, ca) + slider_kin(q, ca)
    masses = [*masses4, m_rod, m_sl]
    inertias = [m * L ** 2 / 12 for m, L in zip(masses4, (a, b, c))] + [m_rod * br ** 2 / 12, 0.01]
    # generalized damping: the crank joint's c, and the rail's c (dx_slider/dq)^2
    ref = _minimal_coordinate_solution(kin, masses, inertias,
                                       lambda J: damping + 2.0 * J[12] ** 2, th0,
                                       ds["solver"].time.values)
    assert np.ptp(ref) > 0.5
    for m in ds:
        assert np.max(np.abs(ds[m]["crank.phi"].values - ref)) < 1e-5, m
    names = [v.path for v in old.variables if np.ptp(ds["solver"][v.path].values) > 0]
    _agree(ds["solver"], ds["eliminate"], names, tol=1e-6)


# ------------------------------------------------------------------ the shipped models
def _open_loop_pair(name, t_end, inputs=None):
    from hydroflex.model_cache import compiled_model
    out = {}
    for mode in ("solver", "eliminate"):
        model = compiled_model(name, mode)
        out[mode] = (model, hf.simulate(model, t_end, 1e-3, rtol=1e-8, atol=1e-8,
                                        inputs=inputs, variables="outputs"))
    return out


def test_rig_both_paths_agree():
    out = _open_loop_pair("rig", 2.0)
    _agree(out["solver"][1], out["eliminate"][1], [n for n, _, _ in out["solver"][0].outputs])


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::hydroflex.simulate.InputWarning")
@pytest.mark.parametrize("name", ["loader-prop", "loader-digital"])
def test_loader_open_loop_both_paths_agree(name):
    from hydroflex.machines.loader import tilt_step_inputs
    out = _open_loop_pair(name, 5.0, tilt_step_inputs(name))
    old, new = out["solver"][0], out["eliminate"][0]
    assert len(new.algebraics) <= 20 < len(old.algebraics)
    _agree(out["solver"][1], out["eliminate"][1], [n for n, _, _ in old.outputs])


def _closed_loop_pair(machine, name, rtol=1e-8):
    """Scenario ``name`` on ``machine`` under its controller on both paths, at ``rtol``."""
    from hydroflex import experiments as E
    from hydroflex.discrete import simulate_closed_loop
    sc = E.scenario(name)
    ctrl, connect, measure = E.controller(machine, True)
    return sc, {mode: simulate_closed_loop(
        E.plant(machine, mode), ctrl, sc.t_end, 1e-3, connect=connect, measure=measure,
        inputs={**sc.joystick, **sc.plant_inputs}, params=sc.params or None, rtol=rtol,
        atol=rtol, variables="outputs") for mode in ("solver", "eliminate")}


@pytest.mark.slow
def test_loader_prop_proportional_controller_both_paths_agree():
    """Every output within 1e-4 of its range, or within twice the solver path's own change
    from rtol 1e-8 to 1e-10 where that is larger: the supply pressure's start transient moves
    by 2.8e-4 of its range on the solver path alone (measured), the paths differ by 2.1e-4."""
    _, ds = _closed_loop_pair("loader-prop", "lift-tilt")
    _, tight = _closed_loop_pair("loader-prop", "lift-tilt", rtol=1e-10)
    names = [k for k in ds["solver"].data_vars if ds["solver"][k].dtype.kind == "f"]
    for k in names:
        noise = _agree(ds["solver"], tight["solver"], [k], tol=np.inf)[0]
        _agree(ds["solver"], ds["eliminate"], [k], tol=max(1e-4, 2 * noise))
        _agree(tight["solver"], tight["eliminate"], [k], tol=max(1e-4, 2 * noise))


@pytest.mark.slow
def test_loader_digital_scenario_metrics_both_paths_within_one_percent():
    """At rtol 1e-8: at the default 1e-6 the damping ratio of lower-tilt moves by 1.6 %
    between tolerances on the solver path alone (measured), more than the 1 % compared."""
    from hydroflex import experiments as E
    for name in E.SCENARIOS:
        sc, ds = _closed_loop_pair("loader-digital", name)
        m = {mode: E.vibration_metrics(d, sc.t_stop) for mode, d in ds.items()}
        for k, v in m["solver"].items():
            w = m["eliminate"][k]
            if v is None or not np.isfinite(v):
                assert w is None or not np.isfinite(w), (name, k)
                continue
            assert abs(w - v) <= 0.01 * abs(v) + 1e-12, (name, k, v, w)


def _linearized_pair(build_or_name, **kw):
    from hydroflex.linearize import linearize
    from hydroflex.model_cache import compiled_model
    models = {mode: (compiled_model(build_or_name, mode) if isinstance(build_or_name, str)
                     else hf.compile_model(build_or_name, linear_blocks=mode))
              for mode in ("solver", "eliminate")}
    assert [v.path for v in models["solver"].states] == [v.path for v in models["eliminate"].states]
    return {mode: linearize(m, **kw) for mode, m in models.items()}


def test_four_bar_linearization_is_the_same_on_both_paths():
    """The implicit-function elimination of the solver path's algebraics (linearize) and the
    symbolic one give the same A, B, C, D: exact algebra on the same point, to rounding."""
    s = _fourbar(hf.System("fourbar_lin"))
    ss = _linearized_pair(s, x0=np.array([v.start for v in hf.compile_model(s).states]))
    for M in "ABCD":
        a, b = getattr(ss["solver"], M), getattr(ss["eliminate"], M)
        assert a.shape == b.shape, M
        if a.size == 0:                     # no inputs: B and D are empty
            continue
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9 * max(np.abs(a).max(), 1.0)), M
    assert np.abs(ss["solver"].A).max() > 1.0          # not a trivial system


@pytest.mark.slow
def test_loader_prop_modes_are_the_same_on_both_paths():
    """At the same point (the solver path's static equilibrium): the same A, row by row to
    rounding of the row's scale (the rows mix 1 with bulk-modulus terms of 2e9), so the
    same modes."""
    from hydroflex.linearize import operating_point
    from hydroflex.model_cache import compiled_model
    from hydroflex.linearize import linearize
    old, new = (compiled_model("loader-prop", mode) for mode in ("solver", "eliminate"))
    x0, z0 = operating_point(old)
    z_of = dict(zip((v.path for v in old.algebraics), z0))
    ss = {"solver": linearize(old, x0=x0, z0=z0),
          "eliminate": linearize(new, x0=x0, z0=np.array([z_of[v.path] for v in new.algebraics]))}
    a, b = ss["solver"].A, ss["eliminate"].A
    row = np.maximum(np.abs(a).max(axis=1, keepdims=True), 1e-300)
    assert np.max(np.abs(a - b) / row) <= 1e-8
    ea, eb = (np.sort_complex(np.linalg.eigvals(M)) for M in (a, b))
    assert np.max(np.abs(ea - eb) / np.maximum(np.abs(ea), 1.0)) < 1e-6

def test_model_cache_keys_on_linear_blocks():
    from hydroflex import model_cache
    assert model_cache.cache_path("rig", "solver") != model_cache.cache_path("rig", "eliminate")
    assert model_cache.cache_path("rig", "auto") not in (model_cache.cache_path("rig", "solver"),
                                                         model_cache.cache_path("rig", "eliminate"))
    a, b = model_cache.compiled_model("rig", "solver"), model_cache.compiled_model("rig")
    assert a is not b and b is model_cache.compiled_model("rig", "auto")
    assert b is not model_cache.compiled_model("rig", "eliminate")
    assert a.stats["key"][-1] == "solver" and b.stats["key"][-1] == "auto"
    with pytest.raises(hf.ModelError, match="linear_blocks"):
        model_cache.compiled_model("rig", "dense")


# ------------------------------------------------------------------ the run-time pivot guard
def test_a_pivot_that_vanishes_away_from_the_compile_configuration_warns():
    """The double pendulum compiled at j1 = 0.3 rad: one fixed pivot is proportional to
    cos(j1.phi_rel). Started hanging straight down at rest (j1 = -pi/2) it vanishes (to
    rounding), the matrix itself staying regular: the eliminated run warns, naming the pivot
    variable and the solver path; the solver path (no fixed pivots) stays at rest and says
    nothing, and the same model run near its compile configuration says nothing either."""
    from hydroflex.eliminate import PIVOT_WARN_RATIO, PivotWarning
    s = _pendulum_pair()
    new = hf.compile_model(s, linear_blocks="eliminate")
    old = hf.compile_model(s, linear_blocks="solver")
    assert new.pivot_names and not old.pivot_names
    hanging = {"j1.phi_rel": -np.pi / 2, "j2.phi_rel": 0.0}
    assert hf.PivotWarning is PivotWarning          # importable from the package, as the others
    with pytest.warns(PivotWarning, match=r'b1\.phi.*linear_blocks="solver"') as rec:
        hf.simulate(new, 1.0, 1e-2, init="start", start=hanging)
    ratio = float(str(rec[0].message).split("fell to ")[1].split()[0])
    assert ratio < PIVOT_WARN_RATIO
    with warnings.catch_warnings():
        warnings.simplefilter("error", PivotWarning)
        ref = hf.simulate(old, 1.0, 1e-2, init="start", start=hanging)
        hf.simulate(new, 0.2, 1e-2)                 # a short swing from the start values
    # the exact solution stays at rest: the solver path does, to rounding
    assert np.max(np.abs(ref["j1.phi_rel"].values + np.pi / 2)) < 1e-12


@pytest.mark.filterwarnings("ignore::hydroflex.simulate.InputWarning")
def test_a_normal_loader_run_passes_the_pivot_guard():
    """loader-prop's tilt step (1 s, open loop): the guard evaluates its state-dependent
    pivots (about 120) and none falls below the warning ratio."""
    from hydroflex.eliminate import PivotWarning
    from hydroflex.machines.loader import tilt_step_inputs
    from hydroflex.model_cache import compiled_model
    model = compiled_model("loader-prop", "eliminate")
    assert len(model.pivot_names) > 50
    with warnings.catch_warnings():
        warnings.simplefilter("error", PivotWarning)
        ds = hf.simulate(model, 1.0, 1e-3, inputs=tilt_step_inputs("loader-prop"),
                         variables="outputs")
    assert "_pivot_degradations" not in ds.attrs
    # the check covers every such pivot: at the start values, with a limit above 1, it
    # reports each one at the ratio the compiler chose it at (>= the 0.1 threshold)
    start = lambda vs: np.array([[v.start] for v in vs]).reshape(len(vs), 1)
    rep = model.pivot_degradations(np.zeros(1), start(model.states), start(model.algebraics),
                                   start(model.inputs), model.param_values(), limit=2.0)
    assert len(rep) == len(model.pivot_names)
    for block, var, t, ratio, chosen in rep:
        assert chosen >= 0.1 and abs(ratio - chosen) <= 1e-9 * chosen, (var, ratio, chosen)


# ------------------------------------------------------------------ the error test on both paths
def test_idas_masked_error_norm_counts_the_suppressed_algebraics():
    """Why the solver path takes fewer steps at the same rtol: with suppress_algebraic IDAS's
    error test is the WRMS norm over the states divided by the length of the whole vector
    (states and algebraics), so every algebraic unknown left to IDAS loosens the error test
    on the states by sqrt(N / n_states).  A damped oscillator with dummy algebraics takes
    fewer steps and ends farther from the exact solution the more of them it carries."""
    x = ca.SX.sym("x", 2)
    ode = ca.vertcat(x[1], -x[0] - 0.1 * x[1])
    t_end = 20.0
    lam = np.roots([1.0, 0.1, 1.0])                 # x'' + 0.1 x' + x = 0, x(0) = 1, x'(0) = 0
    c = np.linalg.solve(np.array([[1, 1], lam]), [1.0, 0.0])
    exact = np.real(c @ np.exp(lam * t_end))
    steps, errors = [], []
    for nz in (1, 236):
        z = ca.SX.sym("z", nz)
        F = ca.integrator("F", "idas", {"x": x, "z": z, "ode": ode, "alg": z - ca.sum1(x)}, 0.0,
                          t_end, {"abstol": 1e-6, "reltol": 1e-6, "suppress_algebraic": True,
                                  "calc_ic": False})
        r = F(x0=[1.0, 0.0], z0=np.ones(nz))
        steps.append(F.stats()["nsteps"])
        errors.append(abs(float(r["xf"][0]) - exact))
    assert steps[1] < 0.9 * steps[0] and errors[1] > 2 * errors[0], (steps, errors)


def test_four_bar_eliminated_is_at_least_as_accurate_as_the_solver_path_at_the_same_rtol():
    """The four-bar leaves 32 algebraics to IDAS on the solver path, 2 eliminated: at the
    same rtol the eliminated run's state error (against rtol 1e-11) is no larger: its steps
    buy accuracy (measured 5.6x and 2.3x smaller at rtol 1e-6 and 1e-7), not rounding noise
    of the LU (the eliminated derivatives match a dense solve to ~1e-12 on the loaders)."""
    s = _fourbar(hf.System("fourbar_rtol"))
    paths = {mode: hf.compile_model(s, linear_blocks=mode) for mode in ("solver", "eliminate")}
    assert paths["solver"].z.numel() > 10 * paths["eliminate"].z.numel()
    names = [v.path for v in paths["solver"].states]
    nominal = np.array([v.scale for v in paths["solver"].states])[:, None]
    ref = hf.simulate(paths["solver"], 4.0, 1e-2, rtol=1e-11, atol=1e-11)
    R = np.vstack([ref[k].values for k in names])
    for rtol in (1e-6, 1e-7):
        err = {}
        for mode, m in paths.items():
            ds = hf.simulate(m, 4.0, 1e-2, rtol=rtol, atol=rtol)
            X = np.vstack([ds[k].values for k in names])
            err[mode] = float(np.max(np.abs(X - R) / (np.abs(R) + nominal)))
        assert err["eliminate"] <= err["solver"], (rtol, err)


def test_a_solver_failure_names_a_degraded_pivot():
    """The hanging double pendulum's degraded pivot, as a failing run's partial result carries
    it: the SimulationError's message names it after the solver's own words."""
    import json
    from hydroflex.integrate import failure
    s = _pendulum_pair()
    new = hf.compile_model(s, linear_blocks="eliminate")
    x = np.array([[-np.pi / 2, 0.0, 0.0, 0.0]] * 3).T
    found = new.pivot_degradations(np.arange(3.0), x, np.zeros((0, 3)), np.zeros((0, 3)),
                                   new.param_values())
    assert [var for _, var, *_ in found] == ["der(b1.phi,2)"]
    partial = hf.simulate(new, 0.02, 1e-2)
    partial.attrs["_pivot_degradations"] = json.dumps(found)
    err = failure("double_pendulum: the CVODES solver failed", RuntimeError("CV_CONV_FAILURE"),
                  partial, 0.02, [], [], [])
    msg = str(err)
    assert msg.index("CV_CONV_FAILURE") < msg.index("der(b1.phi,2)")
    assert 'linear_blocks="solver"' in msg and "_pivot_degradations" not in err.partial.attrs


def test_a_sweep_records_a_degraded_pivot_in_its_runs():
    """The hanging double pendulum of the guard test, swept over the link mass: each run's
    warning names the degraded pivot (the sweep's own batch path checks them, as simulate)."""
    from hydroflex.sweep import sweep
    new = hf.compile_model(_pendulum_pair(), linear_blocks="eliminate")
    mass = next(fv.path for fv in new.params if fv.path.endswith(".m"))
    ds = sweep(new, grid={mass: [1.0, 2.0]}, outputs=["j1.phi_rel"], t_end=0.5, dt=1e-2,
               init="start",
               start={"j1.phi_rel": -np.pi / 2, "j2.phi_rel": 0.0})
    assert list(ds["status"].values) == ["ok", "ok"]
    assert all("der(b1.phi,2)" in w and 'linear_blocks="solver"' in w
               for w in ds["warning"].values), list(ds["warning"].values)


# ------------------------------------------------------------------ linear_blocks="auto"
def _gbe(n):
    from hydroflex.bench.suite import gbe_cantilever
    return lambda: gbe_cantilever(n)


def _rows_reading(expr, syms):
    """The rows of ``expr`` whose structural Jacobian has an entry in the columns ``syms``."""
    S = ca.jacobian_sparsity(expr, syms)
    return sorted(set(S.get_triplet()[0]))


def _columns_read(expr, syms):
    S = ca.jacobian_sparsity(expr, syms)
    return sorted(set(S.get_triplet()[1]))


def _at_random_point(model, seed=0):
    rng = np.random.default_rng(seed)
    args = [0.1, rng.normal(size=model.x.numel()), rng.normal(size=model.z.numel()),
            rng.normal(size=model.u.numel()), model.param_values()]
    return [np.asarray(model.function(k)(*args)).ravel() for k in ("ode", "alg")]


@pytest.mark.parametrize("build, expect", [(_pendulum_pair, "eliminate"), (_gbe(10), "eliminate"),
                                           pytest.param(_gbe(28), "solver",
                                                        marks=pytest.mark.slow)],
                         ids=["double-pendulum", "gbe-10", "gbe-28"])
def test_auto_weighs_each_block_by_what_its_sparsity_says(build, expect):
    """One large linear block each: auto's figures for it, computed again here from the
    solver and eliminate paths' sparsity patterns: ``n`` the algebraics elimination removes,
    ``reads`` the states the block's equations read (solver path), ``rows`` the ODE rows that
    read the block (solver path), and on the eliminated path exactly those rows depend on
    exactly those states (the dense rows: a full structural inverse); ``operations`` as the
    eliminate path reports its LU.  The choice is the rule's on them, and the auto model is
    the chosen path's (the same unknowns, the same functions and a short run to the bit)."""
    import re

    from hydroflex.eliminate import AUTO_WORK_PER_UNKNOWN
    paths = {mode: hf.compile_model(build(), linear_blocks=mode)
             for mode in ("auto", "solver", "eliminate")}
    auto, old, new = paths["auto"], paths["solver"], paths["eliminate"]
    [c] = auto.stats["linear_block_choices"]
    assert [v.path for v in old.states] == [v.path for v in new.states]
    assert new.z.numel() == 0 and c["n"] == old.z.numel()
    assert sorted(c["unknowns"]) == sorted(v.path for v in old.algebraics)
    reads = _columns_read(old.alg, old.x)
    rows = _rows_reading(old.ode, old.z)
    assert (c["reads"], c["rows"]) == (len(reads), len(rows))
    S = ca.jacobian_sparsity(new.ode, new.x)
    r, k = S.get_triplet()
    for row in rows:
        assert sorted(kk for rr, kk in zip(r, k) if rr == row) == reads
    ops = [int(m) for m in re.findall(r"(\d+) multiply-adds", new.stats["linear_blocks"])]
    assert [c["operations"]] == ops
    work = min(len(rows), len(reads)) * ops[0] / c["n"]
    assert c["work_per_unknown"] == pytest.approx(work, rel=1e-12)
    assert c["choice"] == expect == ("eliminate" if work <= AUTO_WORK_PER_UNKNOWN else "solver")
    assert auto.stats["linear_blocks_resolved"] == expect
    chosen = paths[expect]
    assert [v.path for v in auto.algebraics] == [v.path for v in chosen.algebraics]
    for a, b in zip(_at_random_point(auto), _at_random_point(chosen)):
        np.testing.assert_array_equal(a, b)
    ds = {m: hf.simulate(paths[m], 0.02, 1e-3, variables="outputs") for m in ("auto", expect)}
    assert ds["auto"].attrs["solver"] == ("cvodes" if expect == "eliminate" else "idas")
    for k in ds[expect].data_vars:
        np.testing.assert_array_equal(ds["auto"][k].values, ds[expect][k].values)
    summary = auto.summary()
    assert f"linear blocks (auto -> {expect})" in summary
    assert ("eliminated (block" if expect == "eliminate" else "kept for the solver") in summary
    assert f"auto chose {expect}: min({len(rows)} derivative rows, {len(reads)} unknowns " \
           f"read) x {ops[0]} LU operations / {c['n']} unknowns" in summary


def test_auto_leaves_a_block_above_the_crossover_to_the_solver(monkeypatch):
    """The short chain's block (67 per unknown) under a crossover of 50: kept for the solver,
    and the model is the solver path's (the 28-element chain does this at 170, slow above)."""
    from hydroflex import eliminate
    monkeypatch.setattr(eliminate, "AUTO_WORK_PER_UNKNOWN", 50.0)
    s = _gbe(10)()
    auto, old = (hf.compile_model(s, linear_blocks=m) for m in ("auto", "solver"))
    [c] = auto.stats["linear_block_choices"]
    assert c["work_per_unknown"] > 50.0 and c["choice"] == "solver"
    assert auto.stats["linear_blocks_resolved"] == "solver" and "> 50 (" in auto.summary()
    assert [v.path for v in auto.algebraics] == [v.path for v in old.algebraics]
    for a, b in zip(_at_random_point(auto), _at_random_point(old)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["loader-prop",
                                  pytest.param("loader-digital", marks=pytest.mark.slow)])
def test_auto_keeps_the_loaders_eliminated(name, capsys):
    """Both loader blocks (the Z-bar's and the mechanism's) are eliminated: the auto model is
    the eliminate path's, and ``hydroflex describe`` says so with the figures."""
    from hydroflex.cli import main
    from hydroflex.model_cache import compiled_model
    auto, new = compiled_model(name, "auto"), compiled_model(name, "eliminate")
    assert auto.stats["linear_blocks_resolved"] == "eliminate"
    choices = auto.stats["linear_block_choices"]
    assert [c["choice"] for c in choices] == ["eliminate"] * len(choices) and len(choices) == 2
    assert [v.path for v in auto.algebraics] == [v.path for v in new.algebraics]
    assert [v.path for v in auto.states] == [v.path for v in new.states]
    for a, b in zip(_at_random_point(auto), _at_random_point(new)):
        np.testing.assert_array_equal(a, b)
    if name == "loader-digital":    # (slow) the unknowns auto weighed: the solver path's extra
        old = compiled_model(name, "solver")
        assert sorted(p for c in choices for p in c["unknowns"]) == \
            sorted(set(v.path for v in old.algebraics) - set(v.path for v in new.algebraics))
    assert main(["describe", name]) == 0
    out = capsys.readouterr().out
    assert "linear blocks (auto -> eliminate)" in out
    for c in choices:
        assert f"min({c['rows']} derivative rows, {c['reads']} unknowns read) x " \
               f"{c['operations']} LU operations / {c['n']} unknowns = " \
               f"{c['work_per_unknown']:.0f} <=" in out


def test_bad_linear_blocks_is_a_one_line_error():
    from hydroflex.model_cache import compiled_model
    for call in (lambda: hf.compile_model(_pendulum_pair(), linear_blocks="Auto"),
                 lambda: compiled_model("rig", None),
                 lambda: hf.simulate(hf.compile_model(_pendulum_pair()), 0.1,
                                     linear_blocks="fast")):
        with pytest.raises(hf.ModelError) as err:
            call()
        msg = str(err.value)
        assert "\n" not in msg and msg.startswith("linear_blocks must be one of 'auto', "
                                                   "'eliminate', 'solver', not ")


@pytest.mark.parametrize("n, density", [(8, 0.5), (40, 0.15)])
def test_batched_updates_build_the_scalar_elimination(n, density):
    """sparse_lu_solve's batched updates (one CasADi call per kind of operation in a step)
    build the same elimination as one call per scalar operation: the same pivots, fill and
    pivot ratios, and the same solution (bit for bit: the same operations on the same
    operands), on random sparse blocks whose entries depend on a symbol."""
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n)) * (rng.random((n, n)) < density) + 3 * np.eye(n)
    x = ca.SX.sym("x", 2)
    J = ca.SX(ca.sparsify(ca.DM(A))) * (1 + x[0] ** 2)
    b = ca.vertcat(*[x[1] * (k + 1) for k in range(n)])
    (s1, st1), (s2, st2) = (sparse_lu_solve(J, b, A, batched=flag) for flag in (False, True))
    assert st1.fill > 0 and st1.describe() == st2.describe()
    assert [r[0] for r in st1.pivot_ratios] == [r[0] for r in st2.pivot_ratios]
    f = ca.Function("f", [x], [s1, s2, ca.vertcat(*[r[1] for r in st1.pivot_ratios]),
                               ca.vertcat(*[r[1] for r in st2.pivot_ratios])])
    v1, v2, r1, r2 = (np.asarray(y, float).ravel() for y in f([0.3, -0.7]))
    assert np.array_equal(v1, v2) and np.array_equal(r1, r2)
    np.testing.assert_allclose(A * (1 + 0.3 ** 2) @ v1, -0.7 * np.arange(1, n + 1), rtol=1e-10)
