"""The resume fingerprint, part by part (issue 29 item 1): a sweep into ``out/``, then the same
sweep with exactly one part of what its runs depend on changed (the inputs, the fixed
parameters, the model's defaults and equations, the solver options, the grid in time, what is
kept, the user's metrics, the scenario, the controller's parameters, fixed or its own). The
second sweep must be refused or recompute every run, never return the first one's runs; each
case first checks that the change does change the runs (so that returning the old ones
would be wrong and the test can fail)."""
import warnings

import numpy as np
import pytest

import hydroflex
from hydroflex import ModelError, System, compile_model
from hydroflex.components import Damper, SignalFlowSource, Volume
from hydroflex.experiments.closed_loop import closed_loop_controller
from hydroflex.sweep import sweep

RIG = dict(grid={"orifice.A": [1e-5, 2e-5]}, t_end=0.2, dt=1e-3, progress=False)


@pytest.fixture(scope="module")
def rig():
    return compile_model(hydroflex.load_model("rig"))


def _data(ds):
    """{name: values} of every variable of a sweep result (the run's own values)."""
    return {name: ds[name].values for name in ds.data_vars}


def _same(a, b) -> bool:
    da, db = _data(a), _data(b)
    return da.keys() == db.keys() and all(
        da[k].shape == db[k].shape and (np.array_equal(da[k], db[k], equal_nan=True)
                                        if da[k].dtype.kind == "f" else
                                        np.array_equal(da[k], db[k])) for k in da)


def resumed_safely(first, second, out):
    """``first``, ``second``: sweep keyword arguments (``model`` included) that differ in one
    part. The first is stored in ``out``; the second into ``out`` is refused (ModelError: a
    different sweep) or recomputes every run (equal to the second without a store). Returns
    "refused" or "recomputed"."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)        # a short scenario's t_end
        old = sweep(**first, out=out)
        fresh = sweep(**second)
        assert not _same(old, fresh), "the change does not change the runs: no test"
        try:
            got = sweep(**second, out=out)
        except ModelError as err:
            assert "different sweep" in str(err) or "not a chunk of this sweep" in str(err), err
            return "refused"
    assert got.attrs["runs_loaded"] == 0 and got.attrs["runs_computed"] == got.sizes["run"]
    assert _same(got, fresh)
    return "recomputed"


# ------------------------------------------------------------------ open loop
def fill():
    """A volume fed by a flow source whose flow is the input src.Q_set.u [m^3/s]."""
    s = System("fill")
    s.add(src=SignalFlowSource(), vol=Volume(V=1e-3, start={"p": 10e5}))
    s.connect(s.src.port, s.vol.port)
    return compile_model(s)


@pytest.mark.parametrize("other", [2e-6, {"t": [0.0, 0.1, 0.2], "v": [1e-6, 1e-6, 3e-6]}])
def test_other_inputs(tmp_path, other):
    """Before the fix of issue 29 a store's input hash left out survived the suite."""
    kw = dict(model=fill(), grid={"vol.V": [1e-3, 2e-3]}, t_end=0.2, dt=0.01,
              outputs=["vol.p"], progress=False)
    assert resumed_safely(dict(kw, inputs={"src.Q_set.u": 1e-6}),
                          dict(kw, inputs={"src.Q_set.u": other}), tmp_path) == "refused"


def test_other_fixed_parameters(rig, tmp_path):
    """params= (shown in issue 29: 2 runs loaded, 0 computed, load.m 900 against 500)."""
    assert resumed_safely(dict(RIG, model=rig, params={"load.m": 500.0}),
                          dict(RIG, model=rig, params={"load.m": 900.0}), tmp_path) == "refused"


def test_a_scenario_object_with_other_parameters(rig, tmp_path):
    assert resumed_safely(dict(RIG, model=rig, scenario={"params": {"load.m": 500.0}}),
                          dict(RIG, model=rig, scenario={"params": {"load.m": 900.0}}),
                          tmp_path) == "refused"


def test_a_model_whose_default_changed(rig, tmp_path):
    """The same model with one parameter's value edited in its source (spring.c)."""
    stiffer = hydroflex.load_model("rig")
    stiffer.spring.c = 2e5
    assert resumed_safely(dict(RIG, model=rig), dict(RIG, model=compile_model(stiffer)),
                          tmp_path) == "refused"


class QuadraticDamper(Damper):
    """The damper with another law under the same names: f = d * v * |v| / (1 m/s)."""

    def law(self):
        from hydroflex.core import der
        v = der(self.s_rel)
        yield self.f == self.d * v * abs(v) * 50.0


def test_a_model_whose_equation_changed(tmp_path):
    """Every name and value the same, one equation another (the damper's law)."""
    assert resumed_safely(dict(RIG, model=_rig_with_damper(Damper(d=2000.0))),
                          dict(RIG, model=_rig_with_damper(QuadraticDamper(d=2000.0))),
                          tmp_path) == "refused"


def _rig_with_damper(damper):
    """The shipped rig rebuilt with ``damper`` in place of its linear damper."""
    from hydroflex.components import (Cylinder, Fixed, Mass, Orifice, PressureSource, Spring,
                                       Tank)
    m = System("rig")
    m.add(supply=PressureSource(p=100e5), orifice=Orifice(A=1e-5, Cd=0.7, rho=850.0, dp_t=1e5),
          cylinder=Cylinder(A_a=2e-3, A_b=1e-3, V0_a=1e-4, V_h_a=5e-5, B_o=1.5e9, B_h=5e8,
                            Fs=1500, Fc=1000, vs=0.015, kv=1500, k_tanh=4000, i_str=2,
                            stroke=0.5, start={"x": 0.1, "v": 0.0, "p_a": 30e5}),
          load=Mass(m=500.0, g_s=-9.81), spring=Spring(c=1e5, s_rel0=0.1), damper=damper,
          vent=Tank(), ground=Fixed())
    m.connect(m.supply.port, m.orifice.a)
    m.connect(m.orifice.b, m.cylinder.a)
    m.connect(m.cylinder.b, m.vent.port)
    m.connect(m.ground.flange, m.cylinder.flange_a, m.spring.flange_a, m.damper.flange_a)
    m.connect(m.cylinder.flange_b, m.load.flange, m.spring.flange_b, m.damper.flange_b)
    m.output("x", m.cylinder.x, "m", "piston stroke")
    m.output("v", m.cylinder.v, "m/s", "piston velocity")
    m.output("p", m.cylinder.p_a, "Pa", "chamber A pressure")
    return compile_model(m)


@pytest.mark.parametrize("option", [dict(rtol=1e-9), dict(solver="idas")])
def test_other_solver_options(rig, tmp_path, option):
    assert resumed_safely(dict(RIG, model=rig), dict(RIG, model=rig, **option),
                          tmp_path) == "refused"


@pytest.mark.parametrize("change", [dict(t_end=0.3), dict(dt=2e-3)])
def test_another_time_grid(rig, tmp_path, change):
    assert resumed_safely(dict(RIG, model=rig), dict(RIG, model=rig, **change),
                          tmp_path) == "refused"


@pytest.mark.parametrize("keep", [dict(keep_every=5), dict(keep="metrics"), dict(keep="all")])
def test_other_keep_settings(rig, tmp_path, keep):
    assert resumed_safely(dict(RIG, model=rig), dict(RIG, model=rig, **keep),
                          tmp_path) == "refused"


def rise(run):
    return {"score": float(run["x"].values[-1] - run["x"].values[0])}


def peak(run):
    return {"score": float(run["p"].values.max())}


def test_other_metrics(rig, tmp_path):
    assert resumed_safely(dict(RIG, model=rig, metrics=rise, keep="metrics"),
                          dict(RIG, model=rig, metrics=peak, keep="metrics"),
                          tmp_path) == "refused"


# ------------------------------------------------------------------ closed loop (a loader)
LOOP = dict(model="loader-prop", grid={"load.m": [100.0]}, t_end=7.0, progress=False,
            outputs=["azimuth", "prop.tilt_spool"])


def test_another_scenario(tmp_path):
    assert resumed_safely(dict(LOOP, scenario="impulse"), dict(LOOP, scenario="added-mass"),
                          tmp_path) == "refused"


@pytest.mark.parametrize("change", [dict(damping=False), dict(shaping=True)])
def test_another_controller_setting(tmp_path, change):
    assert resumed_safely(dict(LOOP, scenario="impulse"),
                          dict(LOOP, scenario="impulse", **change), tmp_path) == "refused"


def test_other_fixed_controller_parameters(tmp_path):
    assert resumed_safely(dict(LOOP, scenario="impulse", params={"prop.k_PL": 0.6e-7}),
                          dict(LOOP, scenario="impulse", params={"prop.k_PL": 2.4e-7}),
                          tmp_path) == "refused"


def test_a_controller_whose_own_parameter_changed(tmp_path, monkeypatch):
    """The controller's default gain edited (as in its source), nothing given by the user."""
    first = dict(LOOP, scenario="impulse")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        sweep(**first, out=tmp_path)
    ctrl = closed_loop_controller("loader-prop")[0]
    gain = next(q for q in ctrl.params if q["path"] == "k_PL")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        old = sweep(**first)
        monkeypatch.setitem(gain, "value", 2 * gain["value"])
        assert not _same(old, sweep(**first)), "the gain does not change the runs: no test"
        with pytest.raises(ModelError, match="different sweep"):
            sweep(**first, out=tmp_path)
