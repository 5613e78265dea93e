"""Options that mean nothing are refused by name (issue 25, items 7 and 8): step sizes, counts,
tolerances and confidence levels are checked before any work (hydroflex.options, the CLI's
argparse types); --scenario references resolve to a scenario object or are refused saying what
was found; Saltelli sizes, confidence levels, constant metrics, start angles and tuning bounds
are refused up front, and the values that pass are honoured."""
import json
import math
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import xarray as xr

from hydroflex.core import ModelError
from hydroflex.options import fraction, interval, positive, whole

ENV = dict(os.environ, PYTHONWARNINGS="ignore")


def not_allowed(*_, **__):
    raise AssertionError("the work started before the option was checked")


def hydroflex_cli(*argv, cwd=None, env=None):
    """(exit status, stdout, stderr lines) of ``python -m hydroflex.cli ARGV`` in a new process."""
    r = subprocess.run([sys.executable, "-m", "hydroflex.cli", *map(str, argv)], cwd=cwd,
                       capture_output=True, text=True, timeout=600, env=env or ENV)
    return r.returncode, r.stdout, [line for line in r.stderr.splitlines() if line.strip()]


def refused(rc, err, *names):
    """Exit 2 with exactly one line on stderr, the error, naming every one of ``names``."""
    assert rc == 2 and len(err) == 1 and err[0].startswith("hydroflex: error:"), (rc, err)
    for name in names:
        assert str(name) in err[0], (name, err[0])
    assert "Traceback" not in err[0]
    return err[0]


# ----------------------------------------------------------------------------- the checks
def test_the_checks_take_what_they_name_and_refuse_the_rest():
    assert positive("dt", 1e-3) == 1e-3 and whole("workers", np.int64(3)) == 3
    assert fraction("confidence_level", 0.9) == 0.9 and interval("b", (0, 1e-6)) == (0.0, 1e-6)
    for bad in (0.0, -1.0, math.nan, math.inf, "1", True, None):
        with pytest.raises(ModelError, match=r"^dt"):
            positive("dt", bad)
    for bad in (0, -1, 2.0, 1.5, True, "3"):
        with pytest.raises(ModelError, match=r"^workers"):
            whole("workers", bad)
    for bad in (0.0, 1.0, 2.0, -0.5, math.nan):
        with pytest.raises(ModelError, match=r"^c = .*strictly between 0 and 1"):
            fraction("c", bad)
    for bad in ((math.nan, 1.0), (1.0, 1.0), (2.0, 1.0), (0.0, math.inf), (1.0,), 3.0):
        with pytest.raises(ModelError, match=r"^bounds"):
            interval("bounds", bad)


# ----------------------------------------------------------------------------- 7. the CLI
@pytest.mark.parametrize("argv, names", [
    # crosscheck: a zero step ran at 1 ms; -1 and a zero dt were "not a multiple of cs_step"
    (["crosscheck", "rig", "--kind", "cs", "--cs-step", "0"], ["--cs-step", "0 s", "> 0"]),
    (["crosscheck", "rig", "--kind", "cs", "--cs-step", "-1"], ["--cs-step", "-1 s", "> 0"]),
    (["crosscheck", "rig", "--kind", "cs", "--dt", "0"], ["--dt", "0 s", "> 0"]),
    (["crosscheck", "prop-controller", "--cs-step", "0"], ["--cs-step", "0 s"]),
    (["crosscheck", "rig", "--t-end", "nan"], ["--t-end", "nan"]),
    # the other numeric options, checked the same way
    (["sweep", "rig", "--grid", "load.m=500", "--workers", "0", "--out", "s"], ["--workers", "0"]),
    (["sweep", "rig", "--grid", "load.m=500", "--chunk", "-2", "--out", "s"], ["--chunk", "-2"]),
    (["sweep", "rig", "--grid", "load.m=500", "--keep-every", "0", "--out", "s"],
     ["--keep-every", "0"]),
    (["sweep", "rig", "--range", "load.m=400:600", "--samples", "0", "--out", "s"],
     ["--samples", "0"]),
    (["sweep", "rig", "--range", "load.m=400:600", "--samples", "4", "--seed", "-1", "--out",
      "s"], ["--seed", "-1", ">= 0"]),
    (["sweep", "rig", "--grid", "load.m=500", "--t-end", "0", "--out", "s"], ["--t-end", "0 s"]),
    (["sweep", "rig", "--grid", "load.m=500", "--workers", "1.5", "--out", "s"],
     ["--workers", "'1.5' is not a whole number"]),
    (["simulate", "rig", "--atol", "0", "--out", "o.csv"], ["--atol", "0", "> 0"]),
    (["draw", "rig", "--time", "-1", "--out", "d.png"], ["--time", "-1 s", ">= 0"]),
    (["simulate", "rig", "--solver", "euler", "--out", "o.csv"], ["--solver", "euler"]),
])
def test_a_bad_numeric_option_is_refused_in_one_line_naming_it(tmp_path, argv, names):
    rc, out, err = hydroflex_cli(*argv, cwd=tmp_path)
    refused(rc, err, *names)
    assert out == "" and list(tmp_path.iterdir()) == []          # nothing ran, nothing written


SCENARIOS_MODULE = '''
from hydroflex.experiments import Scenario

PLANT = {"t_end": 0.02, "dt": 0.01}
TYPO = {"t_end": 0.02, "t_stop": 0.01}
PROGRAMME = Scenario("probe", "a tilt pulse of my own", 3.0, 1.0,
                     {"j_tilt": ([0.0, 0.5, 0.5, 0.7, 0.7, 100.0], [0, 0, 0.1, 0.1, 0, 0])})


def factory(model):
    return PLANT
'''


@pytest.fixture
def user_module(tmp_path):
    (tmp_path / "my_scenarios.py").write_text(SCENARIOS_MODULE)
    return dict(ENV, PYTHONPATH=os.pathsep.join([str(tmp_path), ENV.get("PYTHONPATH", "")]))


@pytest.mark.parametrize("ref, names", [
    ("os:getcwd", ["--scenario os:getcwd", "getcwd()", "not a scenario object"]),
    ("math:pi", ["--scenario math:pi", "a float (3.14159", "not a scenario"]),
    ("os:path", ["--scenario os:path", "a module", "not a scenario"]),
    ("my_scenarios:factory", ["my_scenarios:factory", "factory(model)", "named, not called"]),
    ("my_scenarios:TYPO", ["my_scenarios:TYPO", "unknown key 't_stop'"]),
    ("my_scenarios:NOTHING", ["my_scenarios:NOTHING", "has no scenario 'NOTHING'"]),
    ("no_such_module:X", ["no_such_module:X", "No module named 'no_such_module'"])])
def test_a_scenario_reference_that_names_no_scenario_is_refused(tmp_path, user_module, ref,
                                                                names):
    rc, out, err = hydroflex_cli("sweep", "rig", "--scenario", ref, "--grid", "orifice.A=1e-5",
                                 "--t-end", "0.01", "--out", tmp_path / "s", env=user_module)
    refused(rc, err, *names)
    assert not (tmp_path / "s").exists()


def test_a_scenario_reference_is_honoured(tmp_path, user_module):
    """A mapping named by MODULE:NAME sets the sweep's horizon (t_end 0.02 s, dt 0.01 s: three
    output points); simulate --scenario wants a closed-loop Scenario and says what it got."""
    from hydroflex.sweep import open_sweep
    rc, out, err = hydroflex_cli("sweep", "rig", "--scenario", "my_scenarios:PLANT", "--grid",
                                 "orifice.A=1e-5,2e-5", "--out", tmp_path / "s", env=user_module)
    assert rc == 0, err
    ds = open_sweep(tmp_path / "s")
    assert ds.attrs["t_end"] == 0.02 and ds.sizes["time"] == 3 and ds.sizes["run"] == 2
    rc, _, err = hydroflex_cli("simulate", "rig", "--scenario", "my_scenarios:PLANT", "--out",
                               tmp_path / "o.csv", env=user_module)
    refused(rc, err, "my_scenarios:PLANT", "plant scenario", "hydroflex.experiments.Scenario")


def test_a_scenario_object_runs_on_the_command_line(tmp_path, user_module):
    """simulate loader-prop --scenario MODULE:NAME runs the user's Scenario (its name, horizon
    and programme), not a table entry."""
    out = tmp_path / "probe.nc"
    rc, text, err = hydroflex_cli("simulate", "loader-prop", "--scenario",
                                  "my_scenarios:PROGRAMME", "--out", out, env=user_module)
    assert rc == 0, err
    ds = xr.open_dataset(out)
    assert ds.attrs["scenario"] == "probe" and float(ds.time[-1]) == pytest.approx(3.0)
    assert "probe" in text


# ----------------------------------------------------------------------------- 7. the API
def test_a_scenario_object_sweeps_as_its_closed_loop_run():
    """sweep(loader, Scenario) runs the Scenario under the machine's controller (it used to run
    the plant open loop with the Scenario's t_end and without its programme): the run equals
    run_scenario of the same object, its metrics those of that run."""
    from hydroflex import experiments as E
    from hydroflex.sweep import sweep
    sc = E.Scenario("probe", "a tilt pulse of my own", 3.0, 1.0,
                    {"j_tilt": ([0.0, 0.5, 0.5, 0.7, 0.7, 100.0], [0, 0, 0.1, 0.1, 0, 0])})
    ds = sweep("loader-prop", sc, grid={"prop.k_PL": [1.2e-7]}, outputs=["azimuth"],
               progress=False)
    ref = E.run_scenario("loader-prop", sc, controller_params={"k_PL": 1.2e-7})
    assert ds.attrs["scenario"] == "probe" and ds["status"].values[0] == "ok"
    np.testing.assert_array_equal(ds.time.values, ref.time.values)
    # the same compiled loop, inputs and start: bit for bit on the machine it was written on;
    # 1e-9 of the swing (far below the rtol 1e-6 of the runs) leaves room for another CPU/BLAS
    swing = float(np.ptp(ref["azimuth"].values))
    assert np.max(np.abs(ds["azimuth"].values[0] - ref["azimuth"].values)) <= 1e-9 * swing
    metrics = json.loads(ref.attrs["metrics"])
    assert float(ds["rms_azimuth"].values[0]) == pytest.approx(metrics["rms_azimuth"], rel=1e-6)


def test_the_sweep_api_checks_its_scenario_before_compiling(monkeypatch):
    from hydroflex.experiments import Scenario
    from hydroflex.sweep import api, sweep
    monkeypatch.setattr(api, "resolve_model", not_allowed)
    grid = {"orifice.A": [1e-5]}
    for scenario, match in [(math.pi, "found a float"),
                            (os.getcwd, r"getcwd\(\), which cannot be called as scenario\(model\)"),
                            ({"t_end": 1.0, "joystick": {}}, "unknown key 'joystick'")]:
        with pytest.raises(ModelError, match=match):
            sweep("rig", scenario, grid=grid)
    # a Scenario with joystick tables needs a controller: on the rig (which has the wiring of no
    # loader: a structure check, so the model is compiled for it) it is refused, not run as
    # the plant with the Scenario's t_end and without its programme
    monkeypatch.undo()
    sc = Scenario("probe", "mine", 3.0, 1.0, {"j_tilt": ([0, 100], [0, 0])})
    with pytest.raises(ModelError, match="'rig' has the wiring of none of"):
        sweep("rig", sc, grid=grid)


def test_a_scenario_callable_must_return_a_scenario(rig_model):
    from hydroflex.sweep import sweep
    with pytest.raises(ModelError, match=r"scenario <lambda>\(model\) returned an int \(5\)"):
        sweep(rig_model, lambda model: 5, grid={"orifice.A": [1e-5]}, t_end=0.01)
    ds = sweep(rig_model, lambda model: {"t_end": 0.02, "dt": 0.01}, grid={"orifice.A": [1e-5]})
    assert ds.sizes["time"] == 3 and ds.attrs["t_end"] == 0.02


@pytest.fixture(scope="module")
def rig_model():
    from hydroflex.compile import compile_model
    from hydroflex.models import load_model
    return compile_model(load_model("rig"))


def test_crosscheck_refuses_step_sizes_by_name_before_the_export(monkeypatch):
    import importlib

    from hydroflex import model_cache
    from hydroflex.fmi import bridge
    X = importlib.import_module("hydroflex.fmi.crosscheck")     # the module, not the function
    monkeypatch.setattr(bridge, "export_model", not_allowed)
    monkeypatch.setattr(model_cache, "as_compiled_model", not_allowed)
    for kw, name in [(dict(cs_step=0.0), "cs_step = 0 s"), (dict(cs_step=-1.0), "cs_step = -1 s"),
                     (dict(dt=0.0), "dt = 0 s"), (dict(t_end=-2.0), "t_end = -2 s"),
                     (dict(rtol=0.0), "rtol = 0")]:
        with pytest.raises(ModelError, match=f"^{name}"):
            X.crosscheck("rig", **kw)
    for kw, name in [(dict(cs_step=0.0), "cs_step = 0 s"), (dict(t_end=0.0), "t_end = 0 s")]:
        with pytest.raises(ModelError, match=f"^{name}"):
            X.crosscheck_controller("prop-controller", **kw)


def test_a_closed_loop_run_refuses_its_output_step_by_name():
    """dt = 0 was "Ts = 0.02 s is not a whole number of dt = 0 s"; t_end = inf an overflow."""
    from hydroflex import experiments as E
    from hydroflex.discrete import simulate_closed_loop
    for dt in (0.0, -1e-3, math.nan):
        with pytest.raises(ModelError, match=r"^dt = .* s: must be a finite number > 0"):
            E.run_scenario("loader-prop", "lift-tilt", dt=dt)
    ctrl, connect, measure = E.controller("loader-prop")
    with pytest.raises(ModelError, match=r"^t_end = inf s: must be a finite number"):
        simulate_closed_loop(E.plant("loader-prop"), ctrl, math.inf, connect=connect,
                             measure=measure)
    with pytest.raises(ModelError, match=r"band = 0 rad"):
        E.vibration_metrics(xr.Dataset(), 1.0, band=0.0)


def test_cosimulate_refuses_a_step_that_is_not_positive():
    from hydroflex.fmi.cosim import cosimulate
    for step in (0.0, -1e-3, math.nan):
        with pytest.raises(ModelError, match="^step = .*> 0"):
            cosimulate({"c": "no-such.fmu"}, t_end=1.0, step=step)


@pytest.fixture(scope="module")
def controller_fmu(tmp_path_factory):
    """A Co-Simulation FMU of the proportional controller (DefaultExperiment stepSize 0.02 s)
    and a copy whose modelDescription.xml declares stepSize="0"."""
    from hydroflex.fmi import export_fmu
    from hydroflex.machines.controllers import prop_controller
    root = tmp_path_factory.mktemp("options_fmu")
    good = export_fmu(prop_controller(), root / "prop.fmu", "2.0", "cs")
    bad = root / "prop_step0.fmu"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                assert b'stepSize="0.02"' in data
                data = data.replace(b'stepSize="0.02"', b'stepSize="0"')
            dst.writestr(item, data)
    return good, bad


def test_fmu_controller_refuses_a_sample_time_by_name(controller_fmu):
    from hydroflex.fmi.importer import FMUController
    good, bad = controller_fmu
    for Ts in (0, -0.02, math.nan, math.inf):
        with pytest.raises(ModelError, match=r"FMUController: Ts = .* must be a finite number > 0"):
            FMUController(good, Ts=Ts)
    with pytest.raises(ModelError, match="checkpoint = 0"):
        FMUController(good, checkpoint=0)
    with pytest.raises(ModelError, match=r"prop_step0.fmu declares DefaultExperiment stepSize = "
                                         r"'0', not a sample time > 0; give Ts"):
        FMUController(bad)
    ctrl = FMUController(bad, Ts=0.04)                # a given Ts is honoured, not the FMU's
    assert ctrl.Ts == 0.04
    ctrl.close()
    ctrl = FMUController(good)                        # and the FMU's when none is given
    assert ctrl.Ts == 0.02
    ctrl.close()


def test_crosscheck_controller_honours_the_step_it_is_given(controller_fmu):
    """cs_step = 5 ms (a quarter of Ts) is the step fmpy takes: 20 steps over 0.1 s, 5 samples,
    the same numbers as Controller.simulate to its 1e-12 target."""
    from hydroflex.fmi.crosscheck import crosscheck_controller
    good, _ = controller_fmu
    s = crosscheck_controller("prop-controller", fmi_versions=["2.0"], kinds=["cs"],
                              cs_step=0.005, t_end=0.1, fmus={"2.0": good})
    assert s["cs_step"] == 0.005 and s["ok"] and s["results"]["2.0"]["cs"]["samples"] == 5


# ----------------------------------------------------------------------------- 8. sensitivity
def fake_sweep(design, f):
    """The Dataset a sweep over ``design`` returns, its metric ``y = f(points)``."""
    X = design.points
    y = f(X)
    return xr.Dataset({"y": ("run", y), "status": ("run", np.full(len(y), "ok"))},
                      coords={p: ("run", X[:, i]) for i, p in enumerate(design.paths)},
                      attrs=design.attrs())


RANGES = {"a": (0.0, 1.0), "b": (0.0, 1.0)}
ADDITIVE = lambda X: X[:, 0] + 0.3 * X[:, 1] ** 2


def test_a_saltelli_design_too_small_for_the_bootstrap_is_refused():
    """n = 1 failed inside scipy's bootstrap, n = 2 gave S1 = 2.2 (a share of variance > 1);
    the minimum is 4 (designs.SALTELLI_MIN_N: n - 1 >= 2 for BCa's jackknife, a power of 2)."""
    from hydroflex.sweep.designs import SALTELLI_MIN_N, saltelli_design
    from hydroflex.sweep.sensitivity import sobol_indices
    assert SALTELLI_MIN_N == 4
    for n in (1, 2):
        with pytest.raises(ModelError, match=f"base size n >= 4 .*not {n}"):
            saltelli_design(RANGES, n, seed=1)
    table = sobol_indices(fake_sweep(saltelli_design(RANGES, 4, seed=1), ADDITIVE), "y")
    values = table[["S1", "S1_low", "S1_high", "ST", "ST_low", "ST_high"]].to_numpy()
    assert np.isfinite(values).all()
    assert (table.S1_low <= table.S1).all() and (table.S1 <= table.S1_high).all()


def test_the_confidence_level_is_a_probability_and_its_intervals_nest():
    from hydroflex.sweep.designs import saltelli_design
    from hydroflex.sweep.sensitivity import sobol_indices
    ds = fake_sweep(saltelli_design(RANGES, 64, seed=1), ADDITIVE)
    for level in (0, 1, 2, -0.5, math.nan):
        with pytest.raises(ModelError, match=r"confidence_level = .*strictly between 0 and 1"):
            sobol_indices(ds, "y", confidence_level=level)
    with pytest.raises(ModelError, match=r"n_resamples = 10 leaves no resample.*>= 40"):
        sobol_indices(ds, "y", n_resamples=10)
    wide = sobol_indices(ds, "y", confidence_level=0.95)
    narrow = sobol_indices(ds, "y", confidence_level=0.5)
    assert narrow.attrs["confidence_level"] == 0.5
    # the same bootstrap distribution (same seed): a 50 % interval lies inside the 95 % one
    for c in ("S1", "ST"):
        assert (wide[f"{c}_low"] <= narrow[f"{c}_low"]).all()
        assert (narrow[f"{c}_high"] <= wide[f"{c}_high"]).all()
        assert (narrow[f"{c}_low"] < narrow[f"{c}_high"]).all()


def test_a_constant_metric_is_named_constant_not_short_of_samples():
    from hydroflex.sweep.designs import saltelli_design
    from hydroflex.sweep.sensitivity import sobol_indices
    ds = fake_sweep(saltelli_design(RANGES, 64, seed=1), lambda X: np.full(len(X), 3.0))
    with pytest.raises(ModelError, match=r"y is constant over the A and B runs .*undefined") as e:
        sobol_indices(ds, "y")
    assert "larger n" not in str(e.value)


def test_one_parameter_indices_are_one_and_equal_the_saltelli_estimators():
    """With one parameter its AB block is B itself: S1 = mean(f_B (f_B - f_A)) / V and
    ST = mean((f_A - f_B)^2) / 2V (Saltelli 2010, values centred on the mean of A and B; V
    their variance), both estimating 1; scipy's own call failed for d = 1."""
    from hydroflex.sweep.designs import saltelli_design
    from hydroflex.sweep.sensitivity import sobol_indices
    design = saltelli_design({"x": (0.0, 2.0)}, 256, seed=2)
    ds = fake_sweep(design, lambda X: np.exp(X[:, 0]))
    table = sobol_indices(ds, "y")
    y = ds["y"].values
    f_A, f_B = y[design.block("A")], y[design.block("B")]
    assert np.array_equal(y[design.block("x")], f_B)
    m = np.mean([f_A, f_B])
    f_A, f_B = f_A - m, f_B - m
    V = np.var([f_A, f_B])
    # the same sums in another order: a few roundings of values of order 1
    assert table.S1["x"] == pytest.approx(np.mean(f_B * (f_B - f_A)) / V, rel=1e-12)
    assert table.ST["x"] == pytest.approx(0.5 * np.mean((f_A - f_B) ** 2) / V, rel=1e-12)
    assert table.S1_low["x"] <= 1.0 <= table.S1_high["x"]
    assert table.ST_low["x"] <= 1.0 <= table.ST_high["x"]


# ----------------------------------------------------------------------------- 8. tuning
def test_the_boom_angle_range_is_the_lift_cylinders_stroke():
    """At the ends of boom_angle_range the lift cylinder (pin to pin, from the closed-form
    assembly in the world frame) is fully retracted and fully extended; the geometry's own
    note gives -52.5..+28.5 deg."""
    from hydroflex.machines.loader import CYLINDERS, assembly, boom_angle_range
    lo, hi = boom_angle_range()
    for alpha, x in ((lo, 0.0), (hi, CYLINDERS["lift"]["stroke"])):
        A = assembly(alpha=alpha, beta=alpha + 0.05, pitch=0.05)     # the tool along the boom
        length = float(np.linalg.norm(A["lift_eye"] - A["lift_base"]))
        assert length - CYLINDERS["lift"]["L0"] == pytest.approx(x, abs=1e-9)
    assert math.degrees(lo) == pytest.approx(-52.5, abs=0.5)
    assert math.degrees(hi) == pytest.approx(28.5, abs=0.5)


@pytest.mark.parametrize("kw, match", [
    (dict(angles_deg=[400]), r"angles_deg 400 is outside .* -52.7..28.5 deg"),
    (dict(angles_deg=[-20, -60]), r"angles_deg -60 is outside"),
    (dict(angles_deg=[math.nan]), r"angles_deg holds nan"),
    (dict(masses=[100, 0]), r"masses 0 kg"),
    (dict(gains=[0.0, math.nan]), r"gains holds nan"),
    (dict(tolerance=-0.1), r"tolerance = -0.1")])
def test_grid_search_refuses_what_it_cannot_run_before_the_sweep(monkeypatch, kw, match):
    from hydroflex import tuning
    monkeypatch.setattr(tuning, "sweep", not_allowed)
    args = dict(gains=[0.0, 2.4e-7]) | kw
    with pytest.raises(ModelError, match=match):
        tuning.grid_search("loader-prop", **args)


def test_a_closed_loop_sweep_refuses_a_start_angle_outside_the_stroke(monkeypatch):
    import hydroflex.sweep.executors as executors
    from hydroflex.sweep import sweep
    monkeypatch.setattr(executors, "run_chunk", not_allowed)
    with pytest.raises(ModelError, match=r"run 1: init.boom_joint.phi_rel = 1.2 rad \(68.75 deg\)"
                                         r".*-52.7..28.5 deg"):
        sweep("loader-prop", "lift-tilt", grid={"init.boom_joint.phi_rel": [-0.35, 1.2]})


def test_grid_search_whose_runs_all_fail_says_so(monkeypatch):
    from hydroflex import tuning
    failed = xr.Dataset({"status": ("run", ["failed"] * 2),
                         "error": ("run", ["initialisation failed: residual 1e3", "x"])})
    monkeypatch.setattr(tuning, "sweep", lambda *a, **k: failed)
    with pytest.raises(RuntimeError, match=r"every one of the 2 runs failed \(run 0: "
                                           r"initialisation failed: residual 1e3\)"):
        tuning.grid_search("loader-prop", [0.0, 2.4e-7])


@pytest.mark.parametrize("kw, match", [
    (dict(bounds=(math.nan, 1e-6)), r"bounds\[0\] \(lo\) = nan: must be a finite number"),
    (dict(bounds=(0.0, math.inf)), r"bounds\[1\] \(hi\) = inf"),
    (dict(bounds=(1e-6, 1e-7)), r"bounds = \(1e-06, 1e-07\): needs lo < hi"),
    (dict(bounds=1e-6), r"bounds must be a pair"),
    (dict(x0=-1e-7), r"x0 = -1e-07"),
    (dict(maxiter=0), r"maxiter = 0"),
    (dict(gtol=0.0), r"gtol = 0"),
    (dict(conditions=[]), r"conditions must be a non-empty list")])
def test_tune_gradient_refuses_bad_options_before_building_the_loops(monkeypatch, kw, match):
    from hydroflex import tuning
    monkeypatch.setattr(tuning, "ClosedLoopCost", not_allowed)
    with pytest.raises(ModelError, match=match):
        tuning.tune_gradient("loader-prop", **kw)


def test_tune_gradient_refuses_a_start_outside_its_bounds():
    """scipy's L-BFGS-B would move the start into the bounds without a word."""
    from hydroflex import tuning

    class Cost:                     # a stand-in for ClosedLoopCost: never evaluated here
        k_built, machine, gain = 1.2e-7, "loader-prop", "prop.k_PL"
        cost = gradient = staticmethod(not_allowed)
    with pytest.raises(ModelError, match=r"start gain 5e-07 lies outside bounds = \(0, 1e-07\)"):
        tuning.tune_gradient("loader-prop", x0=5e-7, bounds=(0.0, 1e-7), costs=[Cost()])
