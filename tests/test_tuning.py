"""Gain tuning: the grid-search analysis on known landscapes, a small real search, and the
sensitivity gradient through the closed loop against finite differences."""
import numpy as np
import pytest
import xarray as xr

from hydroflex import ModelError
from hydroflex import experiments as E
from hydroflex.native import available
from hydroflex.tuning import ANGLE_PATH, MASS_PATH, ClosedLoopCost, analyse, grid_search

GAINS = np.linspace(0.0, 4e-7, 9)
ANGLES = np.radians([-35.0, -20.0, 0.0])
MASSES = np.array([50.0, 100.0, 200.0])
# the cost's 5 s horizon is chosen here for speed; the warning that metrics depend on it is
# tested in test_sweep.py
SHORT = pytest.mark.filterwarnings("ignore:scenario 'lift-tilt'. t_end = 5 s")


def landscape(best):
    """A sweep-like Dataset over gain x angle x mass with objective (g - best(a, m))^2 + c."""
    g, a, m = (x.ravel() for x in np.meshgrid(GAINS, ANGLES, MASSES, indexing="ij"))
    obj = ((g - best(a, m)) / 1e-7) ** 2 + 1.0 + 0.1 * m / 100
    return xr.Dataset({"rms_azimuth": ("run", obj), "status": ("run", np.full(g.size, "ok"))},
                      coords={"run": np.arange(g.size), "prop.k_PL": ("run", g),
                              ANGLE_PATH: ("run", a), MASS_PATH: ("run", m)})


def test_analysis_finds_a_gain_that_does_not_depend_on_angle_and_mass():
    res = analyse(landscape(lambda a, m: 2.2e-7 + 0 * a), "prop.k_PL")
    assert not res.depends and res.single_gain == pytest.approx(2e-7)
    assert res.cost.dims == ("gain", "angle_deg", "mass") and len(res.best) == 9
    for row in res.best:
        assert row["best_gain"] == pytest.approx(2e-7)
        assert row["refined_gain"] == pytest.approx(2.2e-7, rel=1e-9)   # the parabola's vertex
    assert sorted({round(r["angle_deg"], 6) for r in res.best}) == [-35.0, -20.0, 0.0]


def test_analysis_sees_a_gain_that_depends_on_the_mass():
    res = analyse(landscape(lambda a, m: 1e-9 * m + 0 * a), "prop.k_PL")   # 0.5e-7 .. 2e-7
    assert res.depends, res.reason
    best = {(round(r["angle_deg"]), r["mass"]): r["best_gain"] for r in res.best}
    assert best[-20, 50.0] == pytest.approx(0.5e-7) and best[-20, 200.0] == pytest.approx(2e-7)
    assert max(r["regret"] for r in res.best) > 0.05


@SHORT
def test_small_real_search_prefers_feedback_to_open_loop():
    gs = grid_search("loader-prop", [0.0, 2.4e-7], t_end=5.0, progress=False)
    assert gs.runs == 2 and gs.best[0]["best_gain"] == 2.4e-7
    assert gs.best[0]["angle_deg"] == pytest.approx(-20.0) and "prop.k_PL" in gs.summary()
    assert gs.depends is None and "undecided" in gs.summary()     # one condition only
    with pytest.raises(ModelError, match="objective 'rms_tilt'"):
        grid_search("loader-prop", [0.0, 1e-7], t_end=5.0, objective="rms_tilt",
                    progress=False)
    with pytest.raises(ModelError, match="at least two increasing"):
        grid_search("loader-prop", [1e-7], t_end=5.0)


NATIVE, WHY_NOT = available()
needs_native = pytest.mark.skipif(not NATIVE, reason=WHY_NOT)


def central_differences(cost, k, steps=(1e-2, 5e-3)):
    """dJ/dk by central differences at two relative steps: (the finer one, their difference).

    Their difference is the noise floor of the reference (truncation at the larger step plus
    the solver's noise amplified by 1/h at the smaller): a comparison is only meaningful
    where it lies well below the tolerance asked of the gradient."""
    fd = [(cost.cost(k * (1 + h)) - cost.cost(k * (1 - h))) / (2 * h * k) for h in steps]
    return fd[-1], abs(fd[0] - fd[-1])


TIGHT = dict(rtol=1e-8, atol=1e-8)    # references: the solver's noise far below 1 % in J'


def check_gradient(cost, k, default_gradient):
    """The error-controlled gradient at tight tolerances matches central differences within
    1 %, the reference's own noise floor being below 0.5 %; the gradient at the tuning
    default (rtol 1e-6) matches it within 1 % too; and its J is the plain run's J."""
    J, dJ = cost.gradient(k)
    fd, floor = central_differences(cost, k)
    assert floor < 5e-3 * abs(fd), "central differences too noisy to check the gradient"
    assert dJ == pytest.approx(fd, rel=1e-2) and dJ < 0          # more gain, less residual
    assert default_gradient == pytest.approx(dJ, rel=1e-2)
    # with the sensitivities in the error test, the run takes other steps than a plain one:
    # at rtol 1e-8 both J agree far within 1e-4 (J is a mean square of a residual of order
    # 1e-5 rad, its relative error about twice the residual's)
    assert J == pytest.approx(cost.cost(k), rel=1e-4)
    return J


@SHORT
@needs_native
def test_sensitivity_gradient_matches_central_differences_and_the_plain_run():
    k = 1.8e-7
    default = ClosedLoopCost("loader-prop", "lift-tilt", {"load.m": 150.0}, t_end=5.0)
    cost = ClosedLoopCost("loader-prop", "lift-tilt", {"load.m": 150.0}, t_end=5.0, **TIGHT)
    J = check_gradient(cost, k, default.gradient(k)[1])
    # J is the residual energy the metrics report, of an independent plain run
    ref = E.run_scenario("loader-prop", "lift-tilt", True, params={"load.m": 150.0},
                         controller_params={"k_PL": k}).sel(time=slice(0, 5.0))
    rms = E.vibration_metrics(ref, E.SCENARIOS["lift-tilt"].t_stop)["rms_azimuth"]
    assert J == pytest.approx(rms ** 2, rel=1e-3)
    assert cost.n_gradient == 1 and cost.n_cost >= 4
    with pytest.raises(ModelError, match="mode must be"):
        ClosedLoopCost("loader-prop", mode="backward")
    with pytest.raises(ModelError, match="adjoint.*casadi"):
        ClosedLoopCost("loader-prop", mode="adjoint", engine="native")
    with pytest.raises(ModelError, match="damping off"):
        ClosedLoopCost("loader-prop", damping=False)


@SHORT
@pytest.mark.slow
def test_casadi_engine_gradient_matches_central_differences():
    """The CasADi engine's forward sensitivities (CasADi's IDAS, one call per sample)
    against central differences of the same engine, within 2 % (their floor below 1 %)."""
    k = 1.8e-7
    cost = ClosedLoopCost("loader-prop", "lift-tilt", {"load.m": 150.0}, t_end=5.0,
                          engine="casadi")
    J, dJ = cost.gradient(k)
    fd, floor = central_differences(cost, k)
    assert floor < 1e-2 * abs(fd), "central differences too noisy to check the gradient"
    assert dJ == pytest.approx(fd, rel=2e-2) and dJ < 0


@SHORT
@needs_native
@pytest.mark.parametrize("k, mass", [(2e-10, 100.0), (4e-10, 150.0)])
def test_digital_loader_k_vib_gradient_matches_central_differences(k, mass):
    """The digital loader's k_vib (eq. 6.5), where the CasADi engine's consistent-
    initialisation search fails: native forward sensitivities against central differences."""
    default = ClosedLoopCost("loader-digital", "lift-tilt", {"load.m": mass}, t_end=5.0)
    cost = ClosedLoopCost("loader-digital", "lift-tilt", {"load.m": mass}, t_end=5.0, **TIGHT)
    check_gradient(cost, k, default.gradient(k)[1])
