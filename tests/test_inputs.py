"""The input profile (hydroflex.inputs.InputProfile): the lines the integrator sees between grid
points against numpy's own interpolation of the table, steps as restarts, the one-reference-
time encoding, and a hold table."""
import numpy as np
import pytest

from hydroflex import ModelError, System, compile_model
from hydroflex.components import Orifice, SignalFlowSource, Tank, Volume
from hydroflex.inputs import InputProfile

PATH = "src.Q_set.u"


@pytest.fixture(scope="module")
def model():
    s = System("inputs")
    s.add(src=SignalFlowSource(), vol=Volume(V=1e-3), ori=Orifice(A=2e-6), tank=Tank())
    s.connect(s.src.port, s.vol.port, s.ori.a)
    s.connect(s.ori.b, s.tank.port)
    return compile_model(s)


def test_lines_steps_and_encoding_match_the_table(model):
    # a ramp, then a step at t = 0.5 (a repeated time), then constant
    t, v = [0.0, 0.3, 0.5, 0.5, 1.0], [1e-5, 4e-5, 4e-5, 2e-5, 2e-5]
    grid = 0.1 * np.arange(11)
    prof = InputProfile(model, {PATH: (t, v)}, grid)
    # at the grid points: the value after the step (np.interp takes the last of a repeated time)
    np.testing.assert_allclose(prof.U[0], np.interp(grid, t, v), rtol=1e-12, atol=0)
    # each interval's line ends where the table is just before the next point (left limit)
    left = np.interp(grid[1:] - 1e-12, t, v)
    np.testing.assert_allclose(prof.u0[0] + prof.slope[0] * 0.1, left, rtol=1e-9, atol=1e-17)
    assert prof.jumps().tolist() == [5] and prof.jumping_inputs().tolist() == [0]
    assert prof.segments() == [(0, 5), (5, 10)]
    # the encoding: one reference time per segment, the same line at every point of it
    for a, b in prof.segments():
        u = prof.encoded(a, b)
        assert np.all(u[2] == grid[a])
        np.testing.assert_allclose(u[0] + u[1] * (grid[a:b] - grid[a]), prof.U[0, a:b],
                                   rtol=1e-12, atol=1e-20)


def test_a_hold_table_and_a_sampled_controller_input(model):
    grid = 0.25 * np.arange(5)
    prof = InputProfile(model, {PATH: {"t": [0.0, 0.5], "v": [1.0, 3.0], "hold": True}}, grid)
    assert prof.U[0].tolist() == [1.0, 1.0, 3.0, 3.0, 3.0]
    assert np.all(prof.slope == 0.0) and prof.jumps().tolist() == [2]
    assert InputProfile.sampled("k", ([0.0, 0.5, 0.5, 1.0], [0, 0, 1, 1]), grid).tolist() \
        == [0.0, 0.0, 1.0, 1.0, 1.0]
    f = InputProfile.signal(([0.0, 1.0], [0.0, 2.0]), "k")
    assert f(0.25) == 0.5


def test_bad_inputs_are_named(model):
    grid = np.linspace(0.0, 1.0, 3)
    with pytest.raises(ModelError, match="no input 'src.Q'.*src.Q_set.u"):
        InputProfile(model, {"src.Q": 1.0}, grid)
    with pytest.raises(ModelError, match=f"input {PATH}: row 1 of its table has the value nan"):
        InputProfile(model, {PATH: ([0.0, 1.0], [0.0, np.nan])}, grid)
