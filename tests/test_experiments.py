"""The thesis experiments: metrics against analytic signals, the scenarios on both loaders."""
import json
import math

import numpy as np
import pytest
import xarray as xr
from scipy.integrate import trapezoid

from hydroflex import experiments as E
from hydroflex.machines.loader import CYLINDERS


def decaying(zeta, f=3.0, a=1e-3, t_end=6.0, dt=1e-3):
    t = np.arange(0, t_end + dt / 2, dt)
    wn = 2 * math.pi * f
    wd = wn * math.sqrt(1 - zeta ** 2)
    return t, a * np.exp(-zeta * wn * t) * np.cos(wd * t)


@pytest.mark.parametrize("zeta", [0.02, 0.1, 0.3])
def test_damping_ratio_from_the_logarithmic_decrement(zeta):
    _, r = decaying(zeta)
    assert E.damping_ratio(r) == pytest.approx(zeta, rel=0.03)


def test_vibration_metrics_of_a_known_signal():
    """A decaying cosine on azimuth after t_stop = 1 s: peak = amplitude, RMS and settling time
    to the band from the envelope a*exp(-zeta*wn*t)."""
    zeta, f, a = 0.05, 3.0, 1e-3
    tr, r = decaying(zeta, f, a, t_end=9.0)
    t = np.r_[np.arange(0, 1.0, 1e-3), 1.0 + tr]
    az = np.r_[np.zeros(1000), r] + 0.01                       # offset: the final value
    zeros = np.zeros_like(t)
    ds = xr.Dataset({"azimuth": ("time", az), "tip_acc": ("time", zeros),
                     "tyre_front": ("time", zeros - 0.01), "tyre_rear": ("time", zeros - 0.01),
                     **{n: ("time", zeros + 5e5) for n in ("lift_pA", "lift_pB", "tilt_pA",
                                                          "tilt_pB")}}, coords={"time": t})
    m = E.vibration_metrics(ds, 1.0, band=1e-4)
    assert m["peak_azimuth"] == pytest.approx(a, rel=1e-3)
    assert m["zeta"] == pytest.approx(zeta, rel=0.03)
    wn = 2 * math.pi * f
    t_band = math.log(a / 1e-4) / (zeta * wn)                   # envelope reaches the band
    assert m["settling_time"] == pytest.approx(t_band, abs=1 / f)
    rms = math.sqrt(trapezoid(r ** 2, tr) / tr[-1])
    assert m["rms_azimuth"] == pytest.approx(rms, rel=0.01)
    assert m["min_pressure"] == 5e5 and m["rms_tyre_front"] < 1e-15


def test_unknown_scenario_and_machine_are_named():
    with pytest.raises(Exception, match="no scenario 'jump'"):
        E.scenario("jump")
    with pytest.raises(Exception, match="no loader 'rig'"):
        E.controller("rig")


@pytest.fixture(scope="module")
def lift_tilt():
    return {(m, d): E.run_scenario(m, "lift-tilt", d) for m in E.MACHINES for d in (False, True)}


@pytest.mark.slow
def test_pressure_feedback_damps_the_residual_oscillation_on_both_machines(lift_tilt):
    for machine in E.MACHINES:
        off = json.loads(lift_tilt[machine, False].attrs["metrics"])
        on = json.loads(lift_tilt[machine, True].attrs["metrics"])
        assert on["rms_azimuth"] < off["rms_azimuth"], machine
        assert on["rms_tyre_front"] < off["rms_tyre_front"], machine


@pytest.mark.slow
def test_digital_displacement_control_delivers_the_commanded_oil(lift_tilt):
    """0.2 of the joystick for 2 s asks Q_ref = 0.2*Q_max; the flow loop on the pump's flow
    meter delivers that volume (within 10 %: the valves open a sample late, the loop settles)."""
    from hydroflex.machines.controllers import HYDRAULICS
    ds = lift_tilt["loader-digital", False]
    q_max = HYDRAULICS["pm_V_max"] * 2000 / 60
    t = ds.time.values
    moving = (t >= 2.0) & (t <= 4.5)
    oil = trapezoid(np.clip(ds["Q_meas"].values[moving], 0, None), t[moving])
    assert oil == pytest.approx(0.2 * q_max * 2.0, rel=0.10)
    assert float(ds["tilt_x"][-1] - ds["tilt_x"][0]) > 0.02


@pytest.mark.slow
@pytest.mark.parametrize("machine", E.MACHINES)
def test_every_scenario_keeps_the_cylinders_in_their_strokes(machine):
    for name in E.SCENARIOS:
        ds = E.run_scenario(machine, name, True)
        for cyl in ("lift", "tilt"):
            x = ds[f"{cyl}_x"].values
            assert 0 < x.min() and x.max() < CYLINDERS[cyl]["stroke"], (name, cyl)


@pytest.mark.slow
def test_cli_runs_a_scenario_and_prints_its_metrics(tmp_path, capsys):
    import pandas as pd

    from hydroflex.cli import main
    out = tmp_path / "run.csv"
    assert main(["simulate", "loader-prop", "--scenario", "added-mass", "--damping", "off",
                 "--out", str(out)]) == 0
    assert "rms_azimuth" in capsys.readouterr().out
    run = pd.read_csv(out)
    assert run["time"].iloc[-1] == pytest.approx(E.SCENARIOS["added-mass"].t_end)
    assert main(["simulate", "loader-prop", "--scenario", "nope", "--out", str(out)]) == 2
