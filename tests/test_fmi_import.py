"""FMU import (hydroflex.fmi.FMUController): a controller delivered as a Co-Simulation FMU drives a
native hydroflex plant in simulate_closed_loop.

References: the monolithic closed loop with the hydroflex Controller itself (the FMU is its export:
the same arithmetic, compiled C against CasADi's VM), and, for the Dymola Controller.fmu (a Modelica
LimPID, continuous time), the loop written again in numpy and integrated by scipy's LSODA.
"""

import numpy as np
import pytest
from fmpy import read_model_description
from scipy.integrate import solve_ivp

import hydroflex as hf
from hydroflex.components import Mass
from hydroflex.components.translational import Force
from hydroflex.core import ModelError
from hydroflex.discrete import simulate_closed_loop
from hydroflex.experiments import plant
from hydroflex.fmi import FMUController, export_fmu, read_table
from hydroflex.machines.controllers import PROP_CONNECT, PROP_MEASURE, prop_controller
from thirdparty import THIRDPARTY, needs_thirdparty

JT = ([0.0, 0.5, 0.5, 2.0, 2.0, 100.0], [0.0, 0.0, 0.2, 0.2, 0.0, 0.0])   # tilt joystick
LOOP = dict(connect=PROP_CONNECT, measure=PROP_MEASURE, inputs={"j_tilt": JT}, variables="outputs")
# a Python callback cannot go into simulate_closed_loop's compiled C loop (engine="native"):
# the FMU runs in the CasADi engine, so the like-for-like reference does too
SAME_ENGINE = {"engine": "casadi"}
COMPARED = ["azimuth", "tip_acc", "tilt_pA", "tilt_pB", "lift_pA", "tilt_x", "prop.tilt_spool", "prop.lift_spool",
            "prop.hp"]


@pytest.fixture(scope="module")
def controller_fmus(tmp_path_factory):
    root = tmp_path_factory.mktemp("imported")
    return {v: export_fmu(prop_controller(damping=True), root / f"prop_fmi{v[0]}.fmu", v, "cs")
            for v in ("2.0", "3.0")}


@pytest.fixture(scope="module")
def monolithic():
    return simulate_closed_loop(plant("loader-prop"), prop_controller(damping=True), 3.0, 1e-3, **LOOP,
                                **SAME_ENGINE)


def rel_dev(a, b, names):
    return {n: float(np.max(np.abs(a[n].values - b[n].values)) / max(np.ptp(b[n].values), 1e-300)) for n in names}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_exported_controller_fmu_drives_the_native_loader(controller_fmus, monolithic, version):
    """Same sample instants, same held commands, the same controller arithmetic, the same plant
    solver: the closed loop equals the monolithic one to rounding (measured: bit for bit). Run
    twice: the same numbers. Against the default engine (which may differ in the plant solver):
    within the solver tolerance."""
    ctrl = FMUController(controller_fmus[version])
    assert ctrl.Ts == 0.02 and ctrl.name == "prop"
    assert ctrl.outputs == ["lift_spool", "tilt_spool"] and [i["name"] for i in ctrl.inputs][-2:] == ["tilt_pA",
                                                                                                   "tilt_pB"]
    ds = simulate_closed_loop(plant("loader-prop"), ctrl, 3.0, 1e-3, **LOOP)
    names = [n for n in COMPARED if n != "prop.hp"]    # the FMU's signals are its inputs and outputs
    dev = rel_dev(ds, monolithic, names)
    assert max(dev.values()) < 1e-10, dev
    default = simulate_closed_loop(plant("loader-prop"), prop_controller(damping=True), 3.0, 1e-3, **LOOP)
    assert max(rel_dev(ds, default, names).values()) < 1e-3
    again = simulate_closed_loop(plant("loader-prop"), ctrl, 3.0, 1e-3, loop="python", **LOOP)
    assert max(rel_dev(again, ds, names).values()) == 0.0
    # a tunable parameter of the FMU through controller_params: the open loop
    open_loop = simulate_closed_loop(plant("loader-prop"), ctrl, 3.0, 1e-3, controller_params={"k_PL": 0.0}, **LOOP)
    native_open = simulate_closed_loop(plant("loader-prop"), prop_controller(damping=False), 3.0, 1e-3, **LOOP,
                                       **SAME_ENGINE)
    assert max(rel_dev(open_loop, native_open, names).values()) < 1e-10
    assert rel_dev(open_loop, monolithic, ["azimuth"])["azimuth"] > 1e-2
    ctrl.close()


def test_snapshots_restore_any_earlier_sample(controller_fmus):
    """The step function is pure: stepping again from an earlier token (restored from the nearest
    snapshot and replayed) gives what the first pass gave."""
    ctrl = FMUController(controller_fmus["3.0"], checkpoint=7)
    step = ctrl.function()
    p = ctrl.param_values()
    rng = np.random.default_rng(2)
    U = np.c_[rng.uniform(-1, 1, (40, 2)), rng.uniform(1e6, 8e6, (40, 1)), rng.uniform(1e5, 2e6, (40, 1))]
    tokens, ys = [0.0], []
    for k in range(40):
        xn, y, s = step(tokens[-1], U[k], p, k * 0.02)
        tokens.append(float(xn))
        ys.append(np.asarray(y).ravel())
    for k in (3, 13, 14, 39, 21, 0):
        xn, y, _ = step(tokens[k], U[k], p, k * 0.02)
        assert np.array_equal(np.asarray(y).ravel(), ys[k]), k
    with pytest.raises(RuntimeError, match="unknown FMU state token"):   # token 0 began a new run
        step(tokens[5], U[5], p, 5 * 0.02)
    ref = prop_controller().simulate(40, inputs={"j_lift": U[:, 0], "j_tilt": U[:, 1], "tilt_pA": U[:, 2],
                                                 "tilt_pB": U[:, 3]})
    assert np.allclose(np.array(ys), np.c_[ref["lift_spool"], ref["tilt_spool"]], rtol=0, atol=1e-13)
    ctrl.close()


def test_errors_name_the_fmu_and_variable(controller_fmus, tmp_path):
    with pytest.raises(ModelError, match="no file"):
        FMUController(tmp_path / "nope.fmu")
    with pytest.raises(ModelError, match=r"'tilt_p' is not a Real input of the FMU.*tilt_pA"):
        FMUController(controller_fmus["2.0"], inputs=["tilt_p"])
    me_only = export_fmu(prop_controller(), tmp_path / "me.fmu", "2.0", "me")
    with pytest.raises(ModelError, match="no Co-Simulation interface"):
        FMUController(me_only)
    ctrl = FMUController(controller_fmus["2.0"])
    with pytest.raises(ModelError, match="no parameter 'k_P'"):
        simulate_closed_loop(plant("loader-prop"), ctrl, 0.04, 1e-3, controller_params={"k_P": 1.0}, **LOOP)
    ctrl.close()


# ------------------------------------------------------------------ a third-party (Dymola) controller


def inertia(J, load):
    """An inertia (as a translational mass: speed w = v) driven by a torque input against a constant
    load torque +load (as the mass's weight along +s)."""
    s = hf.System("inertia")
    s.add(mass=Mass(m=J, g_s=load / J), act=Force())
    s.connect(s.mass.flange, s.act.flange)
    s.output("w", s.mass.v, "m/s", "speed")
    return s


@needs_thirdparty
def test_dymola_controller_fmu_drives_a_hydroflex_plant():
    """Controller.fmu (Modelica LimPID as PI: u = k (u_s - u_m + I), y = clamp(u, +-yMax),
    der(I) = (u_s - u_m + (y - u)/(k Ni))/Ti; parameters read from its modelDescription) as a
    sampled block at Ts = 1 ms holding an inertia J = 3 at the set-point table of
    ControlledDrivetrain_in.csv against a load of +10. The sampled loop converges to the continuous
    one at first order in Ts: within 2e-3 of the speed range at 1 ms (measured 5.6e-4)."""
    md = {v.name: v for v in read_model_description(str(THIRDPARTY / "Controller.fmu")).modelVariables}
    k, Ti, Ni, y_max = (float(md[f"PI.{n}"].start) for n in ("k", "Ti", "Ni", "yMax"))
    J, load = 3.0, 10.0
    table = read_table(THIRDPARTY / "ControlledDrivetrain_in.csv")["w_ref"]
    # the table starts after the run's start: held at its first value from t = 0, as np.interp
    # (the reference below) holds it, now written out (hydroflex refuses a table that does not
    # cover the start)
    t_tab, v_tab = map(np.asarray, table)
    if t_tab[0] > 0:
        table = (np.r_[0.0, t_tab], np.r_[v_tab[0], v_tab])
    ctrl = FMUController(THIRDPARTY / "Controller.fmu", Ts=1e-3)
    assert ctrl.outputs == ["y"] and {i["name"] for i in ctrl.inputs} == {"u_s", "u_m"}
    ds = simulate_closed_loop(inertia(J, load), ctrl, 6.0, 1e-3, connect={"y": "act.f.u"}, measure={"u_m": "w"},
                              inputs={"u_s": table}, rtol=1e-9, atol=1e-9)

    def rhs(t, s):
        w, I = s
        e = np.interp(t, *table) - w
        u = k * (e + I)
        y = np.clip(u, -y_max, y_max)
        return [(y + load) / J, (e + (y - u) / (k * Ni)) / Ti]

    grid = ds.time.values
    ref = solve_ivp(rhs, (0.0, 6.0), [0.0, 0.0], "LSODA", t_eval=grid, rtol=1e-10, atol=1e-11, max_step=1e-3).y[0]
    w = ds["w"].values
    assert np.max(np.abs(w - ref)) < 2e-3 * np.ptp(ref)
    assert np.max(np.abs(w[grid >= 4.5])) < 1e-3                       # back on the set-point 0
    sat = (grid >= 2.2) & (grid <= 3.3)                                 # the saturated ramp-down
    assert np.all(ds["Controller.y"].values[sat] == -y_max)
    ctrl.close()


def test_a_missing_thirdparty_folder_skips_outside_ci_and_fails_in_ci(tmp_path):
    """An empty folder stands for a checkout without ../shared/thirdparty-fmus."""
    from thirdparty import check_thirdparty
    with pytest.raises(pytest.skip.Exception, match="third-party FMUs"):
        check_thirdparty(tmp_path, {})
    with pytest.raises(pytest.skip.Exception):
        check_thirdparty(tmp_path, {"CI": "false"})
    with pytest.raises(pytest.fail.Exception, match="CI=true"):
        check_thirdparty(tmp_path, {"CI": "true"})
    (tmp_path / "Controller.fmu").write_bytes(b"PK")
    assert check_thirdparty(tmp_path, {"CI": "true"}) == tmp_path
