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
    # four mechanical degrees of freedom (pitch, heave, boom, tool) and six chamber pressures
    assert len(model.states) == 14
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
