"""Controller FMUs (hydroflex.fmi.controller): a discrete Controller exported as an FMU (FMI 2.0 and
3.0, Model Exchange with time events and Co-Simulation), run under fmpy against Controller.simulate
(an independent path: the controller's SX function evaluated by CasADi in Python, not the C code),
validation, interface, misuse, FMU state and the CLI."""
import ctypes
import math

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_instance import Logged

from hydroflex.core import ModelError
from hydroflex.fmi import export_fmu, load_controller, spec_from_controller
from hydroflex.machines.controllers import digital_controller, prop_controller

TS = 0.02
VERSIONS = ["2.0", "3.0"]


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    root = tmp_path_factory.mktemp("controllers")
    cache = {}

    def get(name, version):
        if (name, version) not in cache:
            ctrl = {"prop": prop_controller, "digital": digital_controller}[name]()
            cache[name, version] = export_fmu(ctrl, root / f"{name}_fmi{version[0]}.fmu", version, "both")
        return str(cache[name, version])
    return get


# ------------------------------------------------------------------ input tables and the reference

def tables(name, t_end=1.2):
    """Input tables (linearly interpolated) that make every branch of the controller act."""
    rng = np.random.default_rng(7)
    tt = np.linspace(0.0, t_end, 25)
    if name == "prop":
        return tt, {"j_lift": rng.uniform(-1.3, 1.3, tt.size),        # beyond the saturation
                    "j_tilt": rng.uniform(-1.0, 1.0, tt.size),
                    "tilt_pA": rng.uniform(2e6, 9e6, tt.size), "tilt_pB": rng.uniform(1e5, 3e6, tt.size)}
    # digital: the lift engages (its pressures vibrate: the vibration hold keeps it engaged after
    # the joystick returns), disengages, then the tilt engages (retracting, gravity-driven: p_A
    # above p_lower); the supply pressure near the chamber pressures, so that the paths open
    j_lift = np.where((tt > 0.1) & (tt < 0.4), 0.5, 0.0)
    j_tilt = np.where((tt > 0.8) & (tt < 1.1), -0.4, 0.0)
    p = lambda lo, hi: rng.uniform(lo, hi, tt.size)
    lift_pA = 4.5e6 + np.where(tt < 0.45, 8e5, 0) * rng.uniform(-1, 1, tt.size)
    return tt, {"j_lift": j_lift, "j_tilt": j_tilt, "p_supply": p(4.0e6, 5.0e6), "lift_pA": lift_pA,
                "lift_pB": np.full(tt.size, 1e6), "tilt_pA": p(3.8e6, 4.6e6), "tilt_pB": p(0.8e6, 1.5e6),
                "Q_meas": p(-1e-4, 4e-4)}


def fmpy_table(tt, tab):
    return np.array(list(zip(tt, *tab.values())), dtype=[("time", float)] + [(n, float) for n in tab])


def reference(ctrl, tt, tab, n, sampled_at=None, params=None, init=None):
    """Controller.simulate over n samples; the inputs at t_k (or at ``sampled_at(t_k)``: a
    Co-Simulation FMU sees the inputs of the communication point that starts its step)."""
    tk = TS * np.arange(n)
    ts = tk if sampled_at is None else sampled_at(tk)
    return ctrl.simulate(n, inputs={k: np.interp(ts, tt, v) for k, v in tab.items()}, params=params, init=init)


def close(got, ref, scale):
    """Equal to rounding: 1e-12 of the signal's scale (pressures are 1e6 Pa, commands 1)."""
    return np.max(np.abs(got - ref)) <= 1e-12 * scale


def signals_to_check(ctrl):
    return list(ctrl.outputs) + [s["name"] for s in ctrl.signals if s["kind"] == "block"]


# ------------------------------------------------------------------ validation and interface


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", ["prop", "digital"])
def test_validate_fmu(fmu, name, version):
    assert validate_fmu(fmu(name, version)) == []


def test_interface(fmu):
    md = read_model_description(fmu("prop", "2.0"))
    var = {v.name: v for v in md.modelVariables}
    assert md.numberOfContinuousStates == 0 and md.modelExchange and md.coSimulation
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["j_lift", "j_tilt", "tilt_pA", "tilt_pB"]
    assert var["tilt_pA"].unit == "Pa" and var["j_tilt"].unit == "1"
    for o in ("lift_spool", "tilt_spool"):
        assert var[o].causality == "output" and var[o].variability == "discrete" and var[o].initial == "calculated"
    k = var["k_PL"]
    assert (k.causality, k.variability, k.unit, float(k.start)) == ("parameter", "tunable", "1/Pa", 1.2e-7)
    assert float(var["hp.tau"].min) > 0                              # bounds travel
    assert var["hp.x"].causality == "local" and var["hp.x"].variability == "discrete"
    assert var["hp"].variability == "discrete" and var["PL"].unit == "Pa"   # recorded signals
    assert "Ts = 0.02 s" in md.description and float(md.defaultExperiment.stepSize) == TS
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps == {"lift_spool": ["j_lift"], "tilt_spool": ["j_tilt", "tilt_pA", "tilt_pB"]}
    open_loop = read_model_description(str(export_fmu(spec_from_controller(prop_controller(damping=False)),
                                                      fmu("prop", "2.0") + ".open.fmu", "3.0", "cs")))
    assert float(next(v for v in open_loop.modelVariables if v.name == "k_PL").start) == 0.0


# ------------------------------------------------------------------ response against Controller.simulate


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", ["prop", "digital"])
def test_model_exchange_time_events_match_controller_simulate(fmu, name, version):
    """fmpy's ME loop stops at nextEventTime = t_k and updates in Event Mode: the outputs at
    t_k (after the event) and held up to t_k+1 are those of the controller's sample k."""
    ctrl = {"prop": prop_controller, "digital": digital_controller}[name]()
    tt, tab = tables(name)
    res = simulate_fmu(fmu(name, version), fmi_type="ModelExchange", stop_time=1.0, output_interval=TS / 4,
                       input=fmpy_table(tt, tab), output=signals_to_check(ctrl))
    t = res["time"]
    after = np.r_[t[1:] != t[:-1], True]       # fmpy records an event time before and after the event
    k = np.floor(t / TS + 1e-9).astype(int)
    ref = reference(ctrl, tt, tab, k.max() + 1)
    assert k.max() == 50 and np.unique(k[after]).size == 51
    for s in signals_to_check(ctrl):
        r = ref[s].values
        assert close(res[s][after], r[k[after]], max(1.0, np.abs(r).max())), s
        before = ~after                        # before the event at t_k: still sample k-1's output
        assert close(res[s][before], r[k[before] - 1], max(1.0, np.abs(r).max())), s
    moving = [s for s in ctrl.outputs if np.ptp(ref[s].values) > 0.1]
    assert len(moving) >= (2 if name == "prop" else 5), moving   # the inputs exercise the logic


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name, h", [("prop", TS), ("prop", TS / 4), ("prop", 3 * TS), ("digital", TS),
                                     ("digital", TS / 2)])
def test_co_simulation_any_step_matches_controller_simulate(fmu, name, version, h):
    """doStep(t, h) takes the samples t_k in [t, t + h) with the inputs set at t; the outputs read
    at t + h are those of the last sample before t + h."""
    ctrl = {"prop": prop_controller, "digital": digital_controller}[name]()
    tt, tab = tables(name)
    res = simulate_fmu(fmu(name, version), fmi_type="CoSimulation", stop_time=1.2, output_interval=h,
                       input=fmpy_table(tt, tab), output=signals_to_check(ctrl))
    t = res["time"]
    assert np.allclose(np.diff(t), h)
    k = np.maximum(np.ceil(t / TS - 1e-9).astype(int) - 1, 0)      # the last sample before t
    ref = reference(ctrl, tt, tab, k.max() + 1, sampled_at=lambda tk: np.floor(tk / h + 1e-9) * h)
    for s in signals_to_check(ctrl):
        r = ref[s].values
        assert close(res[s], r[k], max(1.0, np.abs(r).max())), s
    if h > TS:   # the samples inside a step see the inputs of its start: not those of t_k
        direct = reference(ctrl, tt, tab, k.max() + 1)
        assert not np.allclose(direct["tilt_spool"].values[k], res["tilt_spool"])


@pytest.mark.parametrize("version", VERSIONS)
def test_parameters_and_initial_states_are_settable(fmu, version):
    ctrl = prop_controller()
    tt, tab = tables("prop")
    params, init = {"k_PL": 4e-7, "hp.tau": 0.05}, {"_first": 0.0, "hp.x": 2e6}
    res = simulate_fmu(fmu("prop", version), fmi_type="CoSimulation", stop_time=0.6, output_interval=TS,
                       input=fmpy_table(tt, tab), start_values={**params, **init}, output=["tilt_spool", "hp"])
    k = np.maximum(np.round(res["time"] / TS).astype(int) - 1, 0)
    ref = reference(ctrl, tt, tab, k.max() + 1, params=params, init=init)
    default = reference(ctrl, tt, tab, k.max() + 1)
    assert close(res["tilt_spool"], ref["tilt_spool"].values[k], 1.0)
    assert close(res["hp"], ref["hp"].values[k], 1e7)
    assert not np.allclose(res["tilt_spool"], default["tilt_spool"].values[k])


def test_export_errors_name_the_problem(tmp_path):
    with pytest.raises(ModelError, match="no parameter 'k_P'"):
        spec_from_controller(prop_controller(), params={"k_P": 1.0})
    with pytest.raises(ModelError, match="no shipped controller 'prop'.*prop-controller"):
        load_controller("prop")
    with pytest.raises(TypeError, match="ExportSpec or a discrete Controller"):
        export_fmu(object(), tmp_path / "x.fmu")


# ------------------------------------------------------------------ misuse and FMU state


SPOOLS = ("lift_spool", "tilt_spool", "hp")
INPUTS = {"j_tilt": lambda t: 0.3 * math.sin(7 * t), "tilt_pA": lambda t: 5e6 + 1e6 * math.sin(31 * t),
          "tilt_pB": lambda t: 1e6}


@pytest.mark.parametrize("version", VERSIONS)
def test_misuse_returns_error_and_names_the_problem(fmu, version):
    a = Logged(fmu("prop", version), version, "cs", start=False)
    f, c, v3 = a.fmu, a.c, a.v3
    get = f.fmi3GetFloat64 if v3 else f.fmi2GetReal
    a.fails(a.set, **{"hp.tau": 0.0}, expect="hp.tau (value reference")          # below its minimum
    a.fails(a.set, **{"k_PL": math.inf}, expect="k_PL")
    a.start()
    vr, out = (ctypes.c_uint32 * 1)(999), (ctypes.c_double * 1)()
    a.fails(get, c, vr, 1, out, *([1] if v3 else []), expect="invalid value reference 999")
    vr[0] = a.vr["tilt_spool"]
    a.fails(get, c, vr, 1, None, *([1] if v3 else []), expect="is NULL")
    a.fails(a.set, **{"tilt_spool": 0.5}, expect="tilt_spool (value reference")
    a.fails(a.set, **{"hp.x": 1.0}, expect="is a discrete state and cannot be set")
    a.fails(a.set, **{"hp": 1.0}, expect="is a discrete signal and cannot be set")
    a.fails(f.doStep, 0.5, TS, expect="is not the FMU time")
    a.fails(f.doStep, 0.0, 0.0, expect="must be positive")
    with pytest.raises(FMICallException):
        get(None, vr, 1, out, *([1] if v3 else []))
    b = Logged(fmu("prop", version), version, "cs")      # a is unharmed: it runs like a fresh one
    assert np.array_equal(a.run(0.0, 30, TS / 2, SPOOLS, INPUTS), b.run(0.0, 30, TS / 2, SPOOLS, INPUTS))
    assert b.log == []


@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_state_round_trip_is_exact(fmu, version):
    a = Logged(fmu("prop", version), version, "cs")
    a.run(0.0, 13, TS / 2, SPOOLS, INPUTS)
    state = a.fmu.getFMUState()
    first = a.run(13 * TS / 2, 20, TS / 2, SPOOLS, INPUTS)
    a.fmu.setFMUState(state)
    assert np.array_equal(a.run(13 * TS / 2, 20, TS / 2, SPOOLS, INPUTS), first)
    a.fmu.freeFMUState(state)
    assert a.log == []


@pytest.mark.parametrize("version", VERSIONS)
def test_model_exchange_event_loop_by_hand(fmu, version):
    """A hand-written ME loop: nextEventTime is the next sample, the update happens once per
    instant (repeated event iterations at the same time do not sample again)."""
    a = Logged(fmu("prop", version), version, "me", start=False)
    f = a.fmu
    a.start(j_tilt=0.2, tilt_pA=5e6, tilt_pB=1e6)
    update = f.updateDiscreteStates if a.v3 else f.newDiscreteStates
    ref = prop_controller().simulate(4, inputs={"j_tilt": [0.2, 0.2, 0.5, 0.5], "tilt_pA": [5e6, 5e6, 6e6, 6e6],
                                                "tilt_pB": 1e6})
    got, t = [], 0.0
    for k in range(4):
        if k == 2:
            a.set(j_tilt=0.5, tilt_pA=6e6)
        for _ in range(3):                      # the importer may iterate: only the first samples
            info = update()
        assert info[0] is False or info[0] == 0
        assert info[4] and info[5] == pytest.approx((k + 1) * TS, abs=1e-15)
        got.append(a.get("tilt_spool", "hp"))
        f.enterContinuousTimeMode()
        t = info[5]
        f.setTime(t)
        f.enterEventMode()
    got = np.array(got)
    assert close(got[:, 0], ref["tilt_spool"].values, 1.0) and close(got[:, 1], ref["hp"].values, 1e7)
