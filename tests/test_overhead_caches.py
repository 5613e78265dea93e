"""The per-model caches and shortcuts around the integration (issue 15's whole-call cost):
a cached call gives bit for bit what an uncached one gives, and an edit after a cached call
(parameters, controller parameters, inputs) gives the new result, never a stale one."""
import json
import sys

import numpy as np
import pytest

import hydroflex as hf
from hydroflex import ModelError, compile_model
from hydroflex.inputs import InputProfile, input_table
from hydroflex.native import NativeLoop, available

from test_closed_loop import DIST, DT, REF, msd, pid_controller, run

NATIVE, WHY_NOT = available()
ENGINES = [pytest.param("native", marks=pytest.mark.skipif(not NATIVE, reason=WHY_NOT)), "casadi"]
OURS = ("dataset_template", "parameters_json", "variable_index", "free_states")


def forget_caches(model):
    """Drop the caches this file is about (the compiled functions stay)."""
    for key in list(model.cache):
        if key in OURS or isinstance(key, tuple) and key and key[0] in OURS:
            del model.cache[key]


def same(a, b):
    """Bit-identical variables, coordinates and attributes (but the wall times)."""
    assert list(a.variables) == list(b.variables)
    for name in a.variables:
        assert np.array_equal(a.variables[name].values, b.variables[name].values), name
        assert a.variables[name].attrs == b.variables[name].attrs, name
    drop = lambda attrs: {k: v for k, v in attrs.items() if not k.endswith("_time") or k == "t_end"}
    assert drop(a.attrs) == drop(b.attrs)


@pytest.mark.parametrize("engine", ENGINES)
def test_cached_closed_loop_calls_equal_uncached_ones_and_edits_take_effect(engine):
    plant, ctrl = msd(), pid_controller()
    model = compile_model(plant)
    kw = dict(plant=plant, ctrl=ctrl, t_end=1.0, engine=engine, variables="all")
    first = run(**kw)
    again = run(**kw)                            # the template and parameter text cached
    same(first, again)
    forget_caches(model)
    same(first, run(**kw))                       # built afresh: the same bits
    # the signals are built into the Dataset with their attributes
    assert first["pos.F"].attrs["controller"] == "pos"
    assert first["pos.F"].attrs["sample_time"] == ctrl.Ts
    # an edit after a cached call: the new result
    heavy = run(**kw, params={"mass.m": 20.0})
    assert json.loads(heavy.attrs["parameters"])["mass.m"] == 20.0
    assert not np.array_equal(heavy["x"].values, first["x"].values)
    soft = run(**kw, controller_params={"pid.kp": 50.0})
    assert not np.array_equal(soft["pos.F"].values, first["pos.F"].values)
    pushed = run(**kw, inputs={"ref": REF, "dist.f.u": 5.0})
    assert not np.array_equal(pushed["x"].values, first["x"].values)
    same(first, run(**kw))                       # and back: the first result again


def test_native_points_are_the_trajectory_without_a_copy(monkeypatch):
    """The driver writing into the caller's output-grid array gives the trajectory it gives
    into its own."""
    if not NATIVE:
        pytest.skip(WHY_NOT)
    calls = []
    original = NativeLoop.run

    def spy(self, *args, **kw):
        calls.append((self, args, dict(kw)))
        return original(self, *args, **kw)
    monkeypatch.setattr(NativeLoop, "run", spy)
    ds = run(t_end=0.4, engine="native", variables="all")
    loop, args, kw = calls[0]
    points = kw.pop("points")
    own = original(loop, *args, **kw)[1]         # TRAJ in an array of its own
    nxz, n = points.shape
    assert np.array_equal(points[:, 1:], own.reshape(nxz, n - 1, order="F"))
    first_state = loop.L.model.states[0].path
    assert np.array_equal(ds[first_state].values, points[0])    # the result reads them as is
    with pytest.raises(ValueError, match="points"):
        original(loop, *args, **kw, points=np.zeros((nxz, n)))          # C order


def test_constant_inputs_give_what_the_general_table_path_gives():
    model = compile_model(msd())
    grid = DT * np.arange(1101)                   # past the disturbance step at 1.005 s
    specs = {"force.f.u": 3.5, "dist.f.u": DIST}
    prof = InputProfile(model, specs, grid)
    for k, fv in enumerate(model.inputs):
        left, right = input_table(fv.path, specs.get(fv.path, fv.start), grid)
        assert np.array_equal(prof.U[k], right)
        assert np.array_equal(prof.slope[k], (left[1:] - right[:-1]) / np.diff(grid))
        assert np.array_equal(prof.jumping[k], left != right)
    assert prof.jumping.any()                    # the disturbance step is seen
    with pytest.raises(ModelError, match="force.f.u"):
        InputProfile(model, {"force.f.u": float("nan")}, grid)
    one = InputProfile(model, specs, grid[:1])  # a single point: no intervals
    assert one.slope.shape == (len(model.inputs), 0)


def test_a_small_result_does_not_ask_the_system_for_memory(monkeypatch):
    integrate = sys.modules["hydroflex.integrate"]

    def refuse():
        raise AssertionError("asked")
    monkeypatch.setattr(integrate, "available_memory", refuse)
    ds = hf.simulate(hf.load_model("rig"), 0.1, 1e-3)
    assert ds.time.size == 101
    with pytest.raises(AssertionError, match="asked"):
        integrate.check_result_size("a large run", integrate.SMALL_RESULT)


def test_free_state_patterns_are_matched_per_call():
    """The states a free= pattern matches are kept per pattern: another pattern after a
    cached one is matched afresh (one that matches nothing is still refused)."""
    model = compile_model(msd())
    from hydroflex.initialize import initial_point
    p, u = model.param_values(None), np.zeros(model.u.numel())
    x0, _, _ = initial_point(model, p, u, mode="steady", free=["mass.v"])
    assert np.all(np.isfinite(x0))
    with pytest.raises(ModelError, match="no state matches"):
        initial_point(model, p, u, mode="steady", free=["nothing.*"])
