"""The loader's mechanics (work in progress): static equilibrium against hand statics."""
import numpy as np
import pytest

import hydroflex as hf
from hydroflex.machines.loader import CHASSIS, GEOMETRY, mechanics_only

G = 9.81


@pytest.mark.slow
def test_loader_mechanics_start_at_rest_with_the_weight_on_the_tyres():
    s = mechanics_only()
    model = hf.compile_model(s)
    # pitch, heave, boom, tool and the ten GBE joints (twice: angle and rate) and six chamber
    # pressures
    assert len(model.states) == 2 * (4 + GEOMETRY["flex_n"]) + 6
    ds = hf.simulate(s, 0.5, 1e-3, init="steady",
                     free=["*.cyl.p_a", "*.cyl.p_b"],
                     fix={"boom_joint.phi_rel": GEOMETRY["boom_angle0"], "attachment.phi": 0.0,
                          "lift.cyl.p_b": 10e5, "tilt.cyl.p_b": 10e5, "stab.cyl.p_b": 10e5,
                          "stab.cyl.p_a": 10e5})
    masses = [p.start for p in model.params if p.path.endswith(".m")]
    weight = G * sum(masses)
    reactions = float(ds["ground.frame.fy"][0] + ds["rear_ground.frame.fy"][0])
    assert reactions == pytest.approx(-weight, rel=1e-8)          # the ground carries it all
    # tyres compressed by their share of the weight (k of an axle pair)
    assert float(ds["front_tyre.deflection"][0]) == pytest.approx(
        float(ds["front_tyre.spring.f"][0]) / CHASSIS["tyre_k"], rel=1e-6)
    assert float(ds["front_tyre.deflection"][0]) < 0 and float(ds["rear_tyre.deflection"][0]) < 0
    # nothing moves: closed chambers hold the boom
    for name in ("boom_joint.phi_rel", "attachment.phi", "pitch.phi_rel", "load.y"):
        assert np.ptp(ds[name].values) < 1e-8, name


@pytest.mark.slow
def test_loader_prop_holds_at_rest_and_tilts_on_command():
    from hydroflex.machines.loader import CYLINDERS, loader_prop, static_init
    s = loader_prop()
    rest = hf.simulate(s, 2.0, 1e-3, **static_init("loader_prop"), variables="outputs")
    # valves closed: only the valves' leakage moves the cylinders (< 0.1 mm in 2 s)
    for name in ("lift_x", "tilt_x"):
        assert np.ptp(rest[name].values) < 1e-4, name
    assert np.ptp(rest["tyre_front"].values) < 1e-6
    assert float(rest["tyre_front"][0]) < 0 and float(rest["tyre_rear"][0]) < 0
    # 0.2 on the tilt valve for 2 s: the tilt cylinder extends, the supply follows the load
    # pressure plus the LS margin, and everything stays inside its stroke
    step = ([0, 2, 2, 4, 4, 10], [0, 0, 0.2, 0.2, 0, 0])
    run = hf.simulate(s, 10.0, 1e-3, inputs={"tilt_valve.cmd.u": step},
                      **static_init("loader_prop"), variables="outputs")
    dx = float(run["tilt_x"][-1] - run["tilt_x"][0])
    assert dx > 0.01
    moving = run.sel(time=slice(2.5, 3.9))
    assert float((moving["p_supply"] - moving["tilt_pA"]).min()) > 10e5
    for cyl in ("lift", "tilt"):
        x = run[f"{cyl}_x"].values
        assert 0 < x.min() and x.max() < CYLINDERS[cyl]["stroke"]
    assert float(np.abs(run["azimuth"]).max()) > 0     # the flexible boom bends
