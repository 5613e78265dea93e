"""The sampled loop as two FMUs: the loader-prop plant (CS FMU with its default solver, IDAS BDF
where SUNDIALS is found, else the embedded SDIRK4) and the prop controller (CS FMU, damping on)
in the co-simulation master, against the monolithic closed loop of
hydroflex.discrete.simulate_closed_loop (the same plant equations through CVODES/IDAS, the
controller's SX function through CasADi).

Why the master reproduces the sampled loop: with the controller stepped first (Gauss-Seidel order
["Ctl", "Plant"]), at t_k the controller reads the plant's outputs at t_k, samples in its doStep and
hands the command it computed to the plant for [t_k, t_k + h]: the zero-order hold of
simulate_closed_loop (h = Ts), or the same held command over Ts/h steps. What remains is the
plant's integration: the FMU's solver at its tolerance 1e-7 against the native solver at 1e-8, the
difference the plant cross-check measures (CS within 1e-3 of each output's range, measured 1e-4).
So the outputs must agree within 1e-3 of their range, the spool commands within 1e-3 (of their
range -1..1); leaving the feedback out (k_PL = 0) changes the boom vibration by more than 1e-2 of
its range, so the tolerance tells a working loop from a broken one.
"""
import numpy as np
import pytest

from hydroflex.discrete import simulate_closed_loop
from hydroflex.experiments import plant, scenario
from hydroflex.fmi import cosimulate, export_fmu, export_model
from hydroflex.machines.controllers import PROP_CONNECT, PROP_MEASURE, prop_controller

pytestmark = pytest.mark.slow        # ~1 s of wall time per simulated second under fmpy
OUTPUTS = ["azimuth", "tip_acc", "boom_angle", "tilt_x", "tilt_pA", "tilt_pB", "lift_pA", "P_L"]
LINKS = [("Ctl.lift_spool", "Plant.lift_valve.cmd.u"), ("Ctl.tilt_spool", "Plant.tilt_valve.cmd.u"),
         ("Plant.tilt_pA", "Ctl.tilt_pA"), ("Plant.tilt_pB", "Ctl.tilt_pB")]


def shifted_lift_tilt(shift=1.5):
    """The lift-tilt scenario's joystick (0.2 on the tilt from 2 s to 4 s) moved 1.5 s earlier."""
    t, v = scenario("lift-tilt").joystick["j_tilt"]
    return [max(0.0, x - shift) if x < 50 else x for x in t], v


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    root = tmp_path_factory.mktemp("loop")
    return {"plant2": export_model(plant("loader-prop"), root / "loader-prop_fmi2.fmu", "2.0", "cs"),
            "ctl2": export_fmu(prop_controller(damping=True), root / "prop_fmi2.fmu", "2.0", "cs"),
            "ctl3": export_fmu(prop_controller(damping=True), root / "prop_fmi3.fmu", "3.0", "cs")}


def deviation(ds, native, grid):
    ref = native.interp(time=grid)
    return {n: float(np.max(np.abs(ds[f"Plant.{n}"].values - ref[n].values)) / np.ptp(native[n].values))
            for n in OUTPUTS}


def command_deviation(ds, native):
    """The command read at row k + 1 is the one the controller computed at t_k."""
    t = ds.time.values
    return max(float(np.max(np.abs(ds[f"Ctl.{o}"].values[1:] - native[f"prop.{o}"].interp(time=t[:-1]).values)))
               for o in ("lift_spool", "tilt_spool"))


@pytest.mark.parametrize("ctl, h", [("ctl2", 0.02), ("ctl3", 0.005)])
def test_plant_and_controller_fmus_reproduce_the_sampled_loop(fmus, ctl, h):
    jt = shifted_lift_tilt()
    kw = dict(connect=PROP_CONNECT, measure=PROP_MEASURE, inputs={"j_tilt": jt}, variables="outputs",
              rtol=1e-8, atol=1e-8)
    native = simulate_closed_loop(plant("loader-prop"), prop_controller(damping=True), 3.0, 1e-3, **kw)
    ds = cosimulate({"Ctl": fmus[ctl], "Plant": fmus["plant2"]}, LINKS, t_end=3.0, step=h,
                    inputs={"Ctl.j_tilt": jt}, order=["Ctl", "Plant"])
    dev = deviation(ds, native, ds.time.values)
    assert max(dev.values()) < 1e-3, dev
    assert command_deviation(ds, native) < 1e-3
    assert np.ptp(ds["Ctl.tilt_spool"].values) > 0.15          # the loop did move the spool
    # the feedback matters more than the tolerance: without it the boom vibrates differently
    undamped = simulate_closed_loop(plant("loader-prop"), prop_controller(damping=False), 3.0, 1e-3, **kw)
    az = native["azimuth"].values
    assert np.max(np.abs(undamped["azimuth"].values - az)) / np.ptp(az) > 1e-2


def test_lift_tilt_scenario_as_two_fmus(fmus):
    """The whole lift-tilt scenario (10 s) of experiments.run_scenario, damping on, h = Ts."""
    sc = scenario("lift-tilt")
    assert not sc.plant_inputs and not sc.params and sc.t_end == 10.0
    jt = sc.joystick["j_tilt"]
    # the reference at rtol 1e-8 (run_scenario's default 1e-6 alone costs up to 1e-3 of an
    # output's range over 10 s): what is left is the FMUs' own error, within the plant
    # cross-check's CS target
    native = simulate_closed_loop(plant("loader-prop"), prop_controller(damping=True), 10.0, 1e-3,
                                  connect=PROP_CONNECT, measure=PROP_MEASURE,
                                  inputs={"j_tilt": jt}, variables="outputs", rtol=1e-8, atol=1e-8)
    ds = cosimulate({"Ctl": fmus["ctl2"], "Plant": fmus["plant2"]}, LINKS, t_end=10.0, step=0.02,
                    inputs={"Ctl.j_tilt": jt}, order=["Ctl", "Plant"])
    dev = deviation(ds, native, ds.time.values)
    assert max(dev.values()) < 1e-3, dev
    assert command_deviation(ds, native) < 1e-3
