"""A machine of one's own (tests/models/own_machine.py, not a shipped model) by reference,
``FILE.py:FUNCTION``, through every command and entry point that takes a shipped name; the
compile cache and a sweep's store keyed on the file's content; errors naming the file and the
function; a shipped scenario on a modified loader (issue 27, items 1 and 2)."""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import hydroflex as hf
from hydroflex import ModelError
from hydroflex.experiments import Scenario, machine_of, run_scenario, scenario
from hydroflex.model_cache import clear_memory, compiled_model
from hydroflex.models import load_model, resolve_model, resolve_object
from hydroflex.sweep import open_sweep, sweep

MODEL_FILE = Path(__file__).parent / "models" / "own_machine.py"
REF = f"{MODEL_FILE}:build"
SCENARIO_REF = f"{MODEL_FILE}:tip_push"
PNG = b"\x89PNG\r\n\x1a\n"
P_ATM = 101325.0
# the CSV holds 10 significant digits (results.write, float_format %.10g): each value is
# within half a unit of its 10th digit, 5e-10 relative; x2 margin
CSV_RTOL = 1e-9


def cli(*args, cwd=None, check=True):
    """``hydroflex ARGS`` in a subprocess (this test's cache directory)."""
    proc = subprocess.run([sys.executable, "-m", "hydroflex.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, env=dict(os.environ))
    if check and proc.returncode != 0:
        raise AssertionError(f"hydroflex {' '.join(map(str, args))}: {proc.stderr}")
    return proc


@pytest.fixture(scope="module")
def native():
    """hydroflex.simulate of the same System in this process: the reference of the CLI's."""
    return hf.simulate(resolve_model(REF), inputs={"tip_load.f_y.u": 0.0})


def test_reference_resolves_to_the_files_system():
    system = load_model(REF)
    assert system.name == "own_jib"
    assert resolve_model(f"{MODEL_FILE.parent}/../models/{MODEL_FILE.name}:build").name == \
        "own_jib"                                   # any spelling of the path
    # package.module:FUNCTION, here a module of the library's examples
    assert load_model("hydroflex.machines.examples:two_link_arm").name == "two_link_arm"


def test_static_start_holds_the_jib_by_hand(native):
    """Moments about the pivot at the fixed angle: the jib's and the tip's weight against the
    cylinder force along base -> eye (the rod side vented): p_a = P_ATM + F / A_a."""
    P = resolve_object(f"{MODEL_FILE}:JIB")
    a = P["phi"]
    M = 9.81 * (P["m"] * P["L"] / 2 + P["m_tip"] * P["L"]) * math.cos(a)
    eye = np.array([P["eye"] * math.cos(a), P["eye"] * math.sin(a)])
    u = (eye - np.array(P["base"])) / np.linalg.norm(eye - np.array(P["base"]))
    F = M / (eye[0] * u[1] - eye[1] * u[0])
    # the cylinder's friction is zero at rest and the steady solve converges to its own
    # tolerance (1e-9 relative is well above it); the hose holds the same pressure (no flow)
    assert native["p_a"].values[0] == pytest.approx(P_ATM + F / P["A_a"], rel=1e-9)
    assert native["p_hose"].values[0] == pytest.approx(native["p_a"].values[0], rel=1e-9)


def test_cli_simulate_writes_what_simulate_gives(tmp_path, native):
    out = tmp_path / "run.csv"
    proc = cli("simulate", REF, "--out", out)
    assert "own_machine.py:build" in proc.stdout
    table = pd.read_csv(out)
    assert list(table.columns) == ["time", "phi", "p_a", "p_hose"]
    np.testing.assert_allclose(table["time"].to_numpy(), native.time.values, rtol=CSV_RTOL)
    for name in ("phi", "p_a", "p_hose"):
        np.testing.assert_allclose(table[name].to_numpy(), native[name].values, rtol=CSV_RTOL)
    assert np.ptp(native["phi"].values) > 1e-5          # the pull moves the jib: not a still run


def test_cli_describe_prints_the_structure():
    text = cli("describe", REF).stdout
    assert "model own_jib" in text
    for state in ("pivot.phi_rel", "throttle", "hose.p"):
        assert state in text


def test_cli_draw_writes_a_picture(tmp_path):
    out = tmp_path / "jib.png"
    cli("draw", REF, "--out", out)
    assert out.read_bytes()[:8] == PNG


def test_cli_export_writes_an_fmu_fmpy_runs(tmp_path, native):
    fmpy = pytest.importorskip("fmpy")
    out = tmp_path / "jib.fmu"
    cli("export", REF, "--fmi", "2", "--kind", "me", "--out", out)
    res = fmpy.simulate_fmu(str(out), fmi_type="ModelExchange", stop_time=1.0,
                            output_interval=0.01, output=["phi", "p_a"])
    phi = np.interp(native.time.values, res["time"], res["phi"])
    # both solvers at rtol = 1e-6 (the FMU's default experiment, the native run's default):
    # each keeps its local error within 1e-6 of |phi| (0.5 rad); x2 margin for the two
    assert np.max(np.abs(phi - native["phi"].values)) <= 2e-6 * np.abs(native["phi"]).max()
    assert np.ptp(res["phi"]) > 1e-5                    # and it moved as the native run


def test_export_spec_of_a_reference():
    from hydroflex.fmi import spec_from_model
    spec = spec_from_model(REF)
    assert spec.name == "own_jib"
    assert [o.name for o in spec.outputs] == ["phi", "p_a", "p_hose"]
    assert spec.stop_time == 1.0                        # the file's default experiment


def test_export_refuses_an_output_of_a_name_the_fmu_declares(tmp_path):
    """A state's path as an FMU output would be a second variable of the state's name (before:
    a ValueError from the model description's check): a one-line error naming the output, what
    it is and what to do, from Python and from the CLI, and no file written."""
    from hydroflex.fmi import spec_from_model
    match = (r"model 'own_jib': output 'pivot.phi_rel' is a state the FMU declares already "
             r"\(readable under that name\); to have it as an output, declare one of another name "
             r"\(System.output\('phi_rel', ...\)\)")
    with pytest.raises(ModelError, match=match):
        spec_from_model(REF, outputs=["pivot.phi_rel"])
    with pytest.raises(ModelError, match="'throttle.A' is a parameter"):
        spec_from_model(REF, outputs=["phi", "throttle.A"])
    out = tmp_path / "jib.fmu"
    proc = cli("export", REF, "--fmi", "2", "--kind", "me", "--output", "pivot.phi_rel", "--out",
               out, check=False)
    assert proc.returncode == 2 and re.search(match, proc.stderr), proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and not out.exists()


def test_export_of_a_model_without_outputs_keeps_its_states_readable(tmp_path):
    """A System with no declared outputs (the transmission of tests/test_steady_start.py)
    exports with none (before: every state as an output of the state's own name, refused by
    the model description's check); fmpy reads its states as the native run has them, and
    ``crosscheck`` compares them."""
    fmpy = pytest.importorskip("fmpy")
    from test_steady_start import hst
    from hydroflex.fmi import export_model
    from hydroflex.fmi.crosscheck import TARGETS
    model = hf.compile_model(hst())
    assert len(model.outputs) == 0
    path = export_model(model, tmp_path / "hst.fmu", "2.0", "me")
    md = fmpy.read_model_description(str(path))
    assert [v.name for v in md.modelVariables if v.causality == "output"] == []
    res = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=0.5,
                            output_interval=0.01, output=["shaft.w"])
    ref = hf.simulate(model, t_end=0.5, dt=0.01, rtol=1e-8, atol=1e-8, variables="all")
    got = np.interp(ref.time.values, res["time"], res["shaft.w"])
    w = ref["shaft.w"].values
    # the cross-check's bound for Model Exchange: 1e-4 of the variable's range (the spin-up)
    assert np.max(np.abs(got - w)) <= TARGETS["me"] * np.ptp(w) and np.ptp(w) > 1.0
    # crosscheck compares such a model's states (before: its export failed as above)
    from hydroflex.fmi import crosscheck
    summary = crosscheck(model, fmi_versions=("2.0",), kinds=("me",), t_end=0.5, dt=0.01)
    me = summary["results"]["2.0"]["me"]
    assert summary["ok"] and set(me["deviation"]) == {fv.path for fv in model.states}


def test_cli_crosscheck_passes(tmp_path):
    pytest.importorskip("fmpy")
    summary = tmp_path / "x.json"
    cli("crosscheck", REF, "--fmi", "2", "--kind", "me", "--json", summary)
    got = json.loads(summary.read_text())
    assert got["model"] == "own_jib" and got["ok"] is True


def test_cli_sweep_writes_a_store_open_sweep_reads(tmp_path):
    out = tmp_path / "store"
    cli("sweep", REF, "--grid", "throttle.A=1e-6,4e-6", "--t-end", "0.6", "--out", out)
    ds = open_sweep(out)
    assert ds.sizes["run"] == 2 and list(ds["throttle.A"].values) == [1e-6, 4e-6]
    assert (ds["status"].values == "ok").all()
    for k, area in enumerate((1e-6, 4e-6)):
        ref = hf.simulate(resolve_model(REF), t_end=0.6, params={"throttle.A": area},
                          inputs={"tip_load.f_y.u": 0.0})
        # the same model and solver settings in another process: equal to far below the
        # solver's rtol = 1e-6 (x1e-2), relative to the pressure's range in the run
        dp = np.abs(ds["p_hose"].values[k] - ref["p_hose"].values).max()
        assert dp <= 1e-8 * np.ptp(ref["p_hose"].values) + 1e-9 * ref["p_hose"].values[0]
    # the orifice decides how far the hose lags the chamber
    lag = [np.abs(ds["p_a"].values[k] - ds["p_hose"].values[k]).max() for k in range(2)]
    assert lag[0] > lag[1]


def test_cli_scenario_of_a_file(tmp_path):
    out = tmp_path / "push.csv"
    proc = cli("simulate", REF, "--scenario", SCENARIO_REF, "--out", out)
    assert "peak_swing" in proc.stdout
    ds = run_scenario(REF, SCENARIO_REF)
    metrics = json.loads(ds.attrs["metrics"])
    assert metrics["peak_swing"] > 0 and ds.attrs["scenario"] == "tip-push"
    table = pd.read_csv(out)
    np.testing.assert_allclose(table["phi"].to_numpy(), ds["phi"].values, rtol=CSV_RTOL)
    store = tmp_path / "store"
    cli("sweep", REF, "--scenario", SCENARIO_REF, "--grid", "tip.m=150,300", "--keep",
        "metrics", "--out", store)
    sw = open_sweep(store)
    assert (sw["status"].values == "ok").all()
    # run 0 is the scenario at its own tip mass: the metric the single run gives (same
    # solver, another process: 1e-8 relative, far below its rtol 1e-6)
    assert float(sw["peak_swing"][0]) == pytest.approx(metrics["peak_swing"], rel=1e-8)
    assert float(sw["peak_swing"][1]) != pytest.approx(metrics["peak_swing"], rel=1e-3)


def test_python_entry_points_take_the_reference(tmp_path, native):
    ds = hf.simulate(REF, inputs={"tip_load.f_y.u": 0.0})
    np.testing.assert_array_equal(ds["p_a"].values, native["p_a"].values)
    sw = sweep(REF, SCENARIO_REF, grid={"tip.m": [100.0, 150.0]}, keep="metrics")
    assert set(sw["peak_swing"].dims) == {"run"}
    # the tip mass 150 kg of the model: run 1 is the scenario's own run
    own = json.loads(run_scenario(REF, SCENARIO_REF).attrs["metrics"])
    assert float(sw["peak_swing"][1]) == pytest.approx(own["peak_swing"], rel=1e-9)


def _copy(tmp_path, name="machine.py"):
    path = tmp_path / name
    shutil.copy(MODEL_FILE, path)
    return path


def test_cache_recompiles_after_the_file_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("HYDROFLEX_CACHE", str(tmp_path / "cache"))
    path = _copy(tmp_path)
    ref = f"{path}:build"
    first = compiled_model(ref)
    assert first.stats["origin"] == "compiled"
    assert compiled_model(ref) is first                  # this process keeps it
    clear_memory()
    again = compiled_model(ref)
    assert again.stats["origin"] == "disk cache"         # another process would load it
    p_before = hf.simulate(again, t_end=0.01)["p_a"].values[0]
    path.write_text(path.read_text().replace('"m_tip": 150.0', '"m_tip": 300.0'))
    edited = compiled_model(ref)
    assert edited.stats["origin"] == "compiled" and edited is not again
    p_after = hf.simulate(edited, t_end=0.01)["p_a"].values[0]
    # the tip's share of the holding moment doubles: the gauge pressure rises by the tip
    # mass's share of it, (m L/2 + 2 m_tip L) / (m L/2 + m_tip L) of the old gauge pressure
    ratio = (60 * 0.75 + 300 * 1.5) / (60 * 0.75 + 150 * 1.5)
    assert (p_after - P_ATM) / (p_before - P_ATM) == pytest.approx(ratio, rel=1e-9)


def test_sweep_store_refuses_a_resume_after_the_file_changes(tmp_path):
    path = _copy(tmp_path)
    ref = f"{path}:build"
    out = tmp_path / "store"
    grid = {"throttle.A": [2e-6]}
    sweep(ref, grid=grid, t_end=0.1, out=out)
    again = sweep(ref, grid=grid, t_end=0.1, out=out)
    assert again.attrs["runs_loaded"] == 1                # unchanged: resumed
    # an edit that leaves every name, start value and parameter as it was (the Ramp's
    # height is a parameter; the mass ratio is not): only the content tells
    path.write_text(path.read_text().replace("kv=2e4", "kv=3e4"))
    with pytest.raises(ModelError, match="different sweep"):
        sweep(ref, grid=grid, t_end=0.1, out=out)


@pytest.mark.parametrize("body, call, match", [
    (None, "missing.py:build", r"missing\.py:build: no such file"),
    ("def build():\n    return 1\n", "m.py:nothing", r"m\.py:nothing: .* has no function "
                                                      r"'nothing'; it defines \['build'\]"),
    ("def build():\n    x = {}\n    return x['boom']\n", "m.py:build",
     r"m\.py:build: build\(\) raised KeyError: 'boom' \(at .*m\.py:3 in build: "
     r"return x\['boom'\]\)"),
    ("def build():\n    return 42\n", "m.py:build", r"build\(\) returned a int, not a System"),
    ("import no_such_module_here\n", "m.py:build",
     r"m\.py:build: loading m\.py raised ModuleNotFoundError: .*no_such_module_here"),
    ("build = 3\n", "m.py:build", r"build is a int, not a function"),
])
def test_errors_name_the_file_and_the_function(tmp_path, body, call, match):
    if body is not None:
        (tmp_path / "m.py").write_text(body)
    ref = str(tmp_path / call)
    with pytest.raises(ModelError, match=match):
        resolve_model(ref)
    proc = cli("simulate", ref, "--out", tmp_path / "x.csv", check=False)
    assert proc.returncode == 2 and re.search(match, proc.stderr), proc.stderr
    assert not (tmp_path / "x.csv").exists()


def test_scenario_reference_errors(tmp_path):
    (tmp_path / "s.py").write_text("not_a_scenario = {'t_end': 1.0}\n")
    with pytest.raises(ModelError, match=r"s\.py:not_a_scenario: not_a_scenario is a dict, "
                                         r"not a function returning a "
                                         r"hydroflex\.experiments\.Scenario"):
        scenario(f"{tmp_path}/s.py:not_a_scenario")
    with pytest.raises(ModelError, match="no model 'not-shipped'; shipped models"):
        load_model("not-shipped")


def test_scenario_repr_keeps_the_shipped_fingerprint():
    """A shipped scenario's repr (held in closed-loop sweep stores) is the dataclass repr of
    its seven fields as before the controller, metrics and dt fields were added."""
    sc = scenario("impulse")
    fields = ("name", "description", "t_end", "t_stop", "joystick", "plant_inputs", "params")
    assert repr(sc) == "Scenario(" + ", ".join(f"{k}={getattr(sc, k)!r}" for k in fields) + ")"
    own = scenario(SCENARIO_REF)
    assert "metrics=hydroflex_user_" in repr(own) and "0x" not in repr(own)


def test_own_machine_is_no_loader():
    assert machine_of(compiled_model(REF)) is None
    with pytest.raises(ModelError, match="'lift-tilt' has joystick tables for a controller, "
                                         "but model 'own_jib' has the wiring of none of"):
        sweep(REF, "lift-tilt", grid={"throttle.A": [1e-6]})
    with pytest.raises(ModelError, match="'lift-tilt' has joystick tables for a controller, "
                                         "but model 'rig' has the wiring of none of"):
        run_scenario("rig", "lift-tilt")
    # a scenario without joystick tables runs open loop on any machine with its inputs
    ds = run_scenario(REF, Scenario("still", "no tip force", 0.5, 0.1, dt=0.05,
                                    plant_inputs={"tip_load.f_y.u": ([0.0, 1.0], [0.0, 0.0])}))
    assert ds.attrs["controller"] == "" and json.loads(ds.attrs["metrics"]) == {}
    assert np.ptp(ds["p_hose"].values) > 0              # the model's own pull still acts


def ride_control(A):
    """loader-prop with ride control: a gas accumulator through an orifice of area ``A``
    [m^2] on the lift cylinder's piston side."""
    from hydroflex.components import Accumulator, Orifice
    m = load_model("loader-prop")
    m.add(ride_orifice=Orifice(A=A), ride_acc=Accumulator(V0=1e-3, p0=30e5))
    lift_a = m.lift.a
    m.connect(lift_a, m.ride_orifice.a)
    m.connect(m.ride_orifice.b, m.ride_acc.port)
    return m


@pytest.mark.slow
@pytest.mark.parametrize("damping", [False, True])
def test_shipped_scenario_on_a_modified_loader(damping):
    """lift-tilt on loader-prop with ride control, open loop and under the thesis controller
    (found by the machine's structure); with the orifice all but closed (1e-16 m^2: under
    1e-14 m^3/s at the run's pressure differences, a pressure change of well under 1 Pa in
    the lift chamber over the run) the outputs are the unmodified loader's within the
    solver's noise."""
    modified = hf.compile_model(ride_control(1e-16))
    assert machine_of(modified) == "loader-prop"
    got = run_scenario(modified, "lift-tilt", damping)
    ref = run_scenario("loader-prop", "lift-tilt", damping)
    for name in ("azimuth", "tilt_pA", "lift_pA", "tilt_x", "tyre_front"):
        a, b = got[name].values, ref[name].values
        # measured noise floor: the two more states change the solver's step sequence (rtol
        # 1e-6), which moves these outputs by up to 1.3e-4 of their range (orifice 1e-16 or
        # 1e-20 m^2 alike, so not the leak); x4 margin. An orifice of 2e-7 m^2 moves them by
        # 1e-2 (azimuth) to 0.9 (lift_pA) of their range
        assert np.max(np.abs(a - b)) <= 5e-4 * np.ptp(b), name
    # with the accumulator open (ride control), the boom rides softer: the piston-side
    # pressure swings less after the command stops
    soft = run_scenario(ride_control(2e-5), "lift-tilt", damping)
    after = soft.time.values >= 4.0
    assert np.ptp(soft["lift_pA"].values[after]) < np.ptp(ref["lift_pA"].values[after])


@pytest.mark.slow
def test_scenario_with_its_own_controller_on_a_modified_loader(tmp_path):
    """A user's scenario carrying its controller factory (the thesis controller with a
    halved gain) runs on the modified loader, and by reference through a sweep on a worker
    process (which loads the scenario's file itself)."""
    from hydroflex.experiments import SCENARIOS
    base = SCENARIOS["lift-tilt"]
    sc = Scenario("lift-tilt-own", "lift-tilt under a controller of mine", base.t_end,
                  base.t_stop, base.joystick, controller=_half_gain)
    modified = hf.compile_model(ride_control(1e-16))
    got = run_scenario(modified, sc, True)
    ref = run_scenario("loader-prop", "lift-tilt", True, gains={"k_PL": 0.6e-7})
    a, b = got["azimuth"].values, ref["azimuth"].values
    assert np.max(np.abs(a - b)) <= 5e-4 * np.ptp(b)      # the noise floor above, x4
    path = tmp_path / "mine.py"
    path.write_text(
        "from hydroflex.experiments import SCENARIOS, Scenario\n"
        "from hydroflex.machines import controllers as C\n\n\n"
        "def half_gain(damping, shaping):\n"
        "    return (C.prop_controller(damping=damping, shaping=shaping, k_PL=0.6e-7),\n"
        "            C.PROP_CONNECT, C.PROP_MEASURE)\n\n\n"
        "base = SCENARIOS['lift-tilt']\n"
        "mine = Scenario('lift-tilt-own', 'mine', base.t_end, base.t_stop, base.joystick,\n"
        "                controller=half_gain)\n")
    sw = sweep(modified, f"{path}:mine", grid={"prop.k_PL": [0.6e-7]}, keep="metrics",
               executor="processes", workers=1)
    own = json.loads(got.attrs["metrics"])
    assert sw["status"].values[0] == "ok", sw["error"].values[0]
    # the same closed loop in another process (1e-9 relative: far below the solver's rtol)
    assert float(sw["rms_azimuth"][0]) == pytest.approx(own["rms_azimuth"], rel=1e-9)


def _half_gain(damping, shaping):
    from hydroflex.machines import controllers as C
    return (C.prop_controller(damping=damping, shaping=shaping, k_PL=0.6e-7), C.PROP_CONNECT,
            C.PROP_MEASURE)

