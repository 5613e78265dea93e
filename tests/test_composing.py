"""Composing one's own machine as a notebook does: edit a value, run again, get the model as it
is now (issue 19); the shipped models' compile cache; initialisation messages."""
import math

import numpy as np
import pytest

import hydroflex as hf
from hydroflex import System, compile_model, simulate
from hydroflex.components import P_ATM, Orifice, PressureSource, Tank, Volume

STIFF = dict(B_o=1.5e9, B_h=1e12, alpha_air=1e-6)


def divider(A_in=1e-7, A_out=2e-7, p_start=10e5):
    """100 bar -> orifice o -> chamber -> orifice leak -> tank: a hydraulic pressure divider."""
    s = System("divider")
    s.add(supply=PressureSource(p=100e5), o=Orifice(A=A_in), vol=Volume(V=1e-5, **STIFF,
                                                                        start={"p": p_start}),
          leak=Orifice(A=A_out), tank=Tank())
    s.connect(s.supply.port, s.o.a)
    s.connect(s.o.b, s.vol.port, s.leak.a)
    s.connect(s.leak.b, s.tank.port)
    return s


def divider_pressure(A_in, A_out, p_s=100e5, p_t=P_ATM):
    """Turbulent orifices in series carry one flow: A_in^2 (p_s - p) = A_out^2 (p - p_t)
    (exact for the regularised root to (dp_t/dp)^2/4 ~ 1e-4 at these drops)."""
    return (A_in ** 2 * p_s + A_out ** 2 * p_t) / (A_in ** 2 + A_out ** 2)


def run(s):
    return simulate(s, t_end=0.5, dt=0.01, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("edit", ["set", "attribute"])
def test_parameter_edit_after_simulate_takes_effect(edit):
    s = divider()
    p1 = float(run(s)["vol.p"][-1])
    assert p1 == pytest.approx(divider_pressure(1e-7, 2e-7), rel=1e-3)
    if edit == "set":
        s.o.set(A=4e-7)
    else:
        s.o.A = 4e-7
    p2 = float(run(s)["vol.p"][-1])
    fresh = float(run(divider(A_in=4e-7))["vol.p"][-1])
    assert p2 == pytest.approx(fresh, rel=1e-9)
    assert p2 == pytest.approx(divider_pressure(4e-7, 2e-7), rel=1e-3)
    assert "o.A = 4e-07" in compile_model(s).summary()


def test_start_edit_after_simulate_recompiles():
    s = divider()
    ds = run(s)
    assert float(ds["vol.p"][0]) == pytest.approx(10e5)
    s.vol.set_start(p=60e5)
    ds2 = run(s)
    assert float(ds2["vol.p"][0]) == pytest.approx(60e5)
    fresh = run(divider(p_start=60e5))
    np.testing.assert_allclose(ds2["vol.p"], fresh["vol.p"], rtol=1e-9)


def test_structure_edit_after_simulate_recompiles():
    s = divider(A_in=4e-7)
    run(s)
    s.add(extra=Orifice(A=2e-7))
    s.connect(s.vol.port, s.extra.a)
    s.connect(s.extra.b, s.tank.port)
    ds = run(s)
    # two equal leaks in parallel: an outlet area of 2*A_out
    assert float(ds["vol.p"][-1]) == pytest.approx(divider_pressure(4e-7, 4e-7), rel=1e-3)


def test_a_held_compiled_model_follows_parameters_and_refuses_when_stale():
    s = divider()
    m = compile_model(s)
    s.o.A = 4e-7
    p = float(simulate(m, t_end=0.5, dt=0.01, rtol=1e-8, atol=1e-8)["vol.p"][-1])
    assert p == pytest.approx(divider_pressure(4e-7, 2e-7), rel=1e-3)
    s.vol.set_start(p=50e5)
    with pytest.raises(hf.ModelError, match="compiled before its System changed"):
        simulate(m, t_end=0.5, dt=0.01)
    assert "STALE" in m.summary()


# ----------------------------------------------------------------------------- compile cache
@pytest.fixture
def model_cache(tmp_path, monkeypatch):
    from hydroflex import model_cache
    monkeypatch.setenv("HYDROFLEX_CACHE", str(tmp_path))
    monkeypatch.delenv("HYDROFLEX_MODEL_CACHE", raising=False)
    model_cache.clear_memory()
    yield model_cache
    model_cache.clear_memory()


def test_shipped_model_compiles_once_per_process_and_once_on_disk(model_cache):
    m1 = model_cache.compiled_model("rig")
    assert m1.stats["origin"] == "compiled"
    assert model_cache.compiled_model("rig") is m1           # the same process: no work
    path = model_cache.cache_path("rig")
    assert path.is_file() and not list(path.parent.glob("*.tmp"))
    model_cache.clear_memory()                                 # as a new process would
    m2 = model_cache.compiled_model("rig")
    assert m2.stats["origin"] == "disk cache"
    fresh = simulate(hf.load_model("rig"), t_end=0.2, dt=0.01)
    again = simulate("rig", t_end=0.2, dt=0.01, params={"orifice.A": 1e-5})
    for name in ("x", "p", "cylinder.v"):
        np.testing.assert_array_equal(again[name], fresh[name])
    assert [fv.path for fv in m2.states] == [fv.path for fv in m1.states]


def test_corrupt_cache_entry_is_ignored_and_rebuilt(model_cache):
    path = model_cache.cache_path("rig")
    path.parent.mkdir(parents=True)
    path.write_bytes(b"\x80\x05 not a pickle")
    m = model_cache.compiled_model("rig")
    assert m.stats["origin"] == "compiled"
    model_cache.clear_memory()
    assert model_cache.compiled_model("rig").stats["origin"] == "disk cache"


def test_cache_key_follows_the_sources(model_cache, monkeypatch):
    before = model_cache.cache_path("rig")
    monkeypatch.setattr(model_cache, "_SOURCE_HASH", ["0" * 64])
    assert model_cache.cache_path("rig") != before
    assert model_cache.cache_path("rig") != model_cache.cache_path("loader-prop")
    with pytest.raises(hf.ModelError, match="no model 'rigg'"):
        model_cache.compiled_model("rigg")
