"""Sweeps: agreement with single simulate calls, executors, failures, resuming, physics, CLI."""
import argparse
import concurrent.futures as cf
import subprocess
import sys
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pytest

import hydroflex
import hydroflex.sweep.executors as hx
import hydroflex.sweep.runs as hr
from hydroflex import Component, ModelError, Param, System, Var, compile_model, der, simulate
from hydroflex.cli import register_sweep as register_cli
from hydroflex.sweep import open_sweep, sweep

AREAS = [5e-6, 1e-5, 2e-5]


@pytest.fixture(scope="module")
def rig():
    return compile_model(hydroflex.load_model("rig"))


class KBlowup(Component):
    """dx/dt = k x^2, x(0) = 1: x = 1/(1 - k t) blows up at t = 1/k."""
    x = Var(1.0, max=1e6)
    k = Param(1.0, unit="1/s")

    def equations(self):
        yield der(self.x) == self.k * self.x ** 2


def blowup():
    s = System("blowup")
    s.add(part=KBlowup())
    s.output("x", s.part.x, "1", "state")
    return s


def test_runs_equal_individual_simulate_calls(rig):
    ds = sweep(rig, grid={"orifice.A": AREAS}, t_end=1.0, dt=1e-3, progress=False)
    assert ds["x"].dims == ("run", "time") and ds.sizes["run"] == 3
    assert list(ds["orifice.A"].values) == AREAS and ds["p"].attrs["units"] == "Pa"
    assert list(ds["status"].values) == ["ok"] * 3
    for k, area in enumerate(AREAS):
        ref = simulate(rig, 1.0, 1e-3, params={"orifice.A": area})
        for name in ("x", "v", "p"):
            np.testing.assert_array_equal(ds[name].isel(run=k).values, ref[name].values)


def test_a_model_with_a_ramp_input_sweeps_as_simulate_runs_it():
    """Input lines are handed to the integrator as simulate hands them (one reference time per
    segment), so serial and threads sweeps reproduce simulate exactly, not to the tolerance."""
    from hydroflex.components import Orifice, SignalFlowSource, Tank, Volume
    s = System("ramp")
    s.add(src=SignalFlowSource(), vol=Volume(V=1e-3), ori=Orifice(A=2e-6), tank=Tank())
    s.connect(s.src.port, s.vol.port, s.ori.a)
    s.connect(s.ori.b, s.tank.port)
    s.output("p", s.vol.p, "Pa", "volume pressure")
    model = compile_model(s)
    ramp = {"src.Q_set.u": {"t": [0.0, 1.0, 2.0], "v": [1e-5, 3e-5, 3e-5]}}
    kw = dict(t_end=2.0, dt=1e-3, inputs=ramp)
    areas = [1.5e-6, 2e-6, 3e-6]
    for executor in ("serial", "threads"):
        ds = sweep(model, grid={"ori.A": areas}, executor=executor, workers=2, progress=False,
                   **kw)
        for k, area in enumerate(areas):
            ref = simulate(model, params={"ori.A": area}, **kw)
            np.testing.assert_array_equal(ds["p"].isel(run=k).values, ref["p"].values,
                                          err_msg=executor)


def test_results_do_not_depend_on_executor_or_workers(rig):
    kw = dict(grid={"orifice.A": AREAS, "load.m": [400.0, 600.0]}, t_end=0.5, dt=1e-3,
              progress=False)
    ref = sweep(rig, executor="serial", **kw)
    assert ref.sizes["run"] == 6 and list(ref["load.m"].values[:2]) == [400.0, 600.0]
    for executor, workers in (("threads", 2), ("threads", 3), ("processes", 2), ("dask", 2)):
        ds = sweep(rig, executor=executor, workers=workers, chunk=2, **kw)
        for name in ("x", "v", "p", "orifice.A", "load.m"):
            np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=executor)


@pytest.mark.parametrize("executor", ["serial", "threads"])
def test_a_failed_run_is_recorded_and_the_others_go_on(executor):
    ks = [0.5, 2.0, 0.25, 4.0]        # blow-up at t = 2, 0.5, 4, 0.25 s; t_end = 1 s
    ds = sweep(blowup(), samples={"part.k": ks}, t_end=1.0, dt=0.01, rtol=1e-9, atol=1e-9,
               executor=executor, workers=2, progress=False)
    assert list(ds["status"].values) == ["ok", "failed", "ok", "failed"]
    for k in (1, 3):
        assert "part.x" in ds["error"].values[k] and "failed after t = " in ds["error"].values[k]
        x = ds["x"].isel(run=k).values
        reached = np.isfinite(x)
        t_fail = 1 / ks[k]
        assert 0.9 * t_fail < ds.time.values[reached][-1] < t_fail     # partial data kept
        assert np.isnan(x[-1])
    t = ds.time.values
    for k in (0, 2):
        assert ds["error"].values[k] == ""
        np.testing.assert_allclose(ds["x"].isel(run=k), 1 / (1 - ks[k] * t), rtol=1e-6)


def test_resume_after_interruption_computes_only_the_missing_runs(rig, tmp_path, chunk_counter):
    kw = dict(grid={"orifice.A": np.linspace(5e-6, 2e-5, 8)}, t_end=0.3, dt=1e-3, chunk=2,
              out=tmp_path, progress=False)
    fresh = sweep(rig, **dict(kw, out=None))
    computed = chunk_counter.computed
    computed.clear()                                       # count from here: not the fresh runs
    chunk_counter.interrupt_after(4)
    with pytest.raises(KeyboardInterrupt):
        sweep(rig, **kw)
    assert computed == [0, 1, 2, 3] and len(list((tmp_path / "chunks").glob("*.nc"))) == 2
    chunk_counter.resume()
    ds = sweep(rig, **kw)
    assert computed == list(range(8))                      # 4..7 only on resuming
    for name in ("x", "v", "p", "orifice.A"):
        np.testing.assert_array_equal(ds[name].values, fresh[name].values)
    on_disk = open_sweep(tmp_path)                       # the store is the result
    np.testing.assert_array_equal(on_disk["x"].values, fresh["x"].values)
    assert sorted(f.name for f in tmp_path.iterdir()) == ["chunks", "sweep.json"]
    sweep(rig, **kw)
    assert len(computed) == 8                              # all done: nothing recomputed
    with pytest.raises(ModelError, match="different sweep"):
        sweep(rig, **dict(kw, t_end=0.2))


class LosesRunTwo(cf.ThreadPoolExecutor):
    """An executor whose worker "dies" on the chunk holding run 2."""

    def submit(self, fn, job, rows):
        if any(i == 2 for i, _ in rows):
            fut = cf.Future()
            fut.set_exception(BrokenProcessPool("a worker process terminated abruptly"))
            return fut
        return super().submit(fn, job, rows)


def test_a_lost_worker_fails_its_runs_only_and_a_resume_computes_them(rig, tmp_path):
    kw = dict(grid={"orifice.A": np.linspace(5e-6, 2e-5, 6)}, t_end=0.3, dt=1e-3, chunk=2,
              out=tmp_path, progress=False)
    fresh = sweep(rig, **dict(kw, out=None))
    with LosesRunTwo(2) as pool, pytest.warns(RuntimeWarning, match=r"runs \[2, 3\]"):
        ds = sweep(rig, executor=pool, **kw)
    assert list(ds["status"].values) == ["ok", "ok", "failed", "failed", "ok", "ok"]
    assert "worker failed: BrokenProcessPool" in ds["error"].values[2]
    assert np.isnan(ds["x"].isel(run=2)).all()
    ok = [0, 1, 4, 5]
    np.testing.assert_array_equal(ds["x"].isel(run=ok).values, fresh["x"].isel(run=ok).values)
    assert (ds.attrs["runs_loaded"], ds.attrs["runs_computed"]) == (0, 4)
    again = sweep(rig, **kw)                               # the lost runs were not saved
    assert list(again["status"].values) == ["ok"] * 6
    assert (again.attrs["runs_loaded"], again.attrs["runs_computed"]) == (4, 2)
    np.testing.assert_array_equal(again["x"].values, fresh["x"].values)


def _workers_lose_run_one():
    """Run on each Dask worker: its chunk holding run 1 raises as a dying worker would."""
    real = hx.run_chunk

    def flaky(model, s, rows, threads=1):
        if any(i == 1 for i, _ in rows):
            raise OSError("simulated worker failure")
        return real(model, s, rows, threads)
    hx.run_chunk = flaky


def test_a_failing_dask_worker_fails_its_runs_only(rig):
    from distributed import Client, LocalCluster
    kw = dict(grid={"orifice.A": AREAS}, t_end=0.3, dt=1e-3, chunk=1, progress=False)
    ref = sweep(rig, **kw)
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.run(_workers_lose_run_one)
        with pytest.warns(RuntimeWarning, match=r"runs \[1\] not computed"):
            ds = sweep(rig, executor=client, **kw)
    assert list(ds["status"].values) == ["ok", "failed", "ok"]
    assert "worker failed: OSError: simulated worker failure" in ds["error"].values[1]
    np.testing.assert_array_equal(ds["x"].isel(run=[0, 2]).values, ref["x"].isel(run=[0, 2]).values)


class LosesEverything(cf.ThreadPoolExecutor):
    def submit(self, fn, job, rows):
        fut = cf.Future()
        fut.set_exception(BrokenProcessPool("a process terminated abruptly"))
        return fut


def test_a_sweep_whose_workers_all_fail_says_so_and_how_a_script_avoids_it(rig, tmp_path):
    with LosesEverything(1) as pool, pytest.warns(RuntimeWarning), \
            pytest.raises(RuntimeError, match="every worker failed.*__main__"):
        sweep(rig, grid={"orifice.A": AREAS}, t_end=0.3, executor=pool, progress=False)
    with pytest.raises(ModelError, match="executor must be one of"):
        sweep(rig, grid={"orifice.A": AREAS}, t_end=0.3, executor=4, out=tmp_path / "o")
    assert not (tmp_path / "o").exists()                   # nothing written for a bad call


def _dies_on_run_two(job, rows):
    """Worker side: the process dies (as in a crash of compiled code) on the chunk of run 2."""
    import os
    if any(i == 2 for i, _ in rows):
        os._exit(3)
    return hx.remote_chunk(job, rows)


def test_a_worker_process_that_dies_loses_its_own_chunk_only(rig, tmp_path, monkeypatch):
    kw = dict(grid={"orifice.A": np.linspace(5e-6, 2e-5, 6)}, t_end=0.3, dt=1e-3, chunk=2,
              out=tmp_path, progress=False)
    fresh = sweep(rig, **dict(kw, out=None))
    monkeypatch.setattr(hx, "remote_chunk", _dies_on_run_two)    # what the pool is given
    with pytest.warns(RuntimeWarning, match=r"runs \[2, 3\] not computed.*BrokenProcessPool"):
        ds = sweep(rig, executor="processes", workers=2, **kw)
    assert list(ds["status"].values) == ["ok", "ok", "failed", "failed", "ok", "ok"]
    ok = [0, 1, 4, 5]
    np.testing.assert_array_equal(ds["x"].isel(run=ok).values, fresh["x"].isel(run=ok).values)
    assert (ds.attrs["runs_loaded"], ds.attrs["runs_computed"]) == (0, 4)


def test_a_warm_dask_client_serves_one_sweep_after_another(rig):
    from distributed import Client, LocalCluster
    kw = dict(grid={"orifice.A": AREAS}, t_end=0.3, dt=1e-3, chunk=1, progress=False)
    ref = sweep(rig, **kw)
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        for _ in range(4):               # the same job each time: one scattered copy per sweep
            ds = sweep(rig, executor=client, **kw)
            assert list(ds["status"].values) == ["ok"] * 3
            np.testing.assert_array_equal(ds["x"].values, ref["x"].values)


def test_larger_orifice_area_rises_faster(rig):
    def rise_time(ds):      # to 90 % of the stroke change [s]
        x = ds["x"].values
        return {"t90": float(ds.time[np.argmax(x >= x[0] + 0.9 * (x[-1] - x[0]))])}

    scenario = {"t_end": 3.0, "dt": 1e-3, "metrics": rise_time}
    areas = np.geomspace(4e-6, 4e-5, 5)
    ds = sweep(rig, scenario, grid={"orifice.A": areas}, executor="threads", workers=2,
               progress=False)
    t90 = ds["t90"].values
    assert ds["t90"].dims == ("run",) and np.all(np.diff(t90) < 0), t90
    assert np.all(np.diff(ds["x"].sel(time=0.05).values) > 0)
    # every run settles where the force balance (p_s - p_atm) A_a = m g + c (x - s0) holds,
    # to within the static friction band Fs / c
    x_eq = 0.1 + ((100e5 - 101325) * 2e-3 - 500 * 9.81) / 1e5
    assert np.all(np.abs(ds["x"].isel(time=-1).values - x_eq) < 1500 / 1e5)


def test_bad_arguments_are_named(rig):
    with pytest.raises(ModelError, match="no parameter 'orifice.B'"):
        sweep(rig, grid={"orifice.B": [1.0]}, progress=False)
    with pytest.raises(ModelError, match="run 1: .*orifice.A"):
        sweep(rig, samples=[{"orifice.A": 1e-5}, {"orifice.A": -1e-5}], progress=False)
    with pytest.raises(ModelError, match="exactly one of grid"):
        sweep(rig, grid={"orifice.A": [1e-5]}, samples={"orifice.A": [1e-5]})
    with pytest.raises(ModelError, match="row 1 sets .*every row needs the same paths"):
        sweep(rig, samples=[{"orifice.A": 1e-5}, {"orifice.A": 1e-5, "load.m": 500.0}])
    with pytest.raises(ModelError, match="same number of values"):
        sweep(rig, samples={"orifice.A": [1e-5, 2e-5], "load.m": [500.0]})
    with pytest.raises(ModelError, match="no output, input or variable 'y'"):
        sweep(rig, grid={"orifice.A": [1e-5]}, outputs=["y"])
    with pytest.raises(ModelError, match="executor must be one of"):
        sweep(rig, grid={"orifice.A": [1e-5]}, t_end=0.01, executor="mpi", progress=False)


def test_variable_outputs_and_samples_table(rig):
    ds = sweep(rig, samples={"orifice.A": [1e-5, 2e-5], "supply.p": [80e5, 120e5]},
               outputs=["orifice.q", "x"], t_end=0.2, dt=1e-3, progress=False)
    ref = simulate(rig, 0.2, 1e-3, params={"orifice.A": 2e-5, "supply.p": 120e5})
    np.testing.assert_array_equal(ds["orifice.q"].isel(run=1).values, ref["orifice.q"].values)
    assert ds["orifice.q"].attrs["units"] == "m^3/s"


def test_cli_round_trip(tmp_path):
    code = ("import argparse, sys; from hydroflex.cli import register_sweep as register_cli; "
            "ap = argparse.ArgumentParser(); register_cli(ap.add_subparsers()); "
            "a = ap.parse_args(sys.argv[1:]); a.func(a)")
    out = tmp_path / "s"
    r = subprocess.run([sys.executable, "-c", code, "sweep", "rig", "--grid",
                        "orifice.A=1e-5,2e-5", "--grid", "load.m=400:600:3", "--t-end", "0.2",
                        "--dt", "1e-3", "--executor", "threads", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "6 runs (6 ok, 0 failed)" in r.stdout
    with open_sweep(out) as ds:
        assert ds.sizes == {"run": 6, "time": 201}
        assert list(ds["load.m"].values) == [400.0, 500.0, 600.0] * 2
        assert ds.attrs["model"] == "rig" and ds.attrs["runs"] == 6
    again = subprocess.run(r.args, capture_output=True, text=True, timeout=120)
    assert "6 already in" in again.stdout and "0 computed" in again.stdout, again.stdout
    ap = argparse.ArgumentParser()
    register_cli(ap.add_subparsers())
    args = ap.parse_args(["sweep", "rig", "--grid", "orifice.A=abc", "--out", str(out)])
    with pytest.raises(ModelError, match="orifice.A: 'abc' is not a number list"):
        args.func(args)


def test_bad_values_and_workers_are_named_before_anything_runs(rig, tmp_path):
    with pytest.raises(ModelError, match="values of 'orifice.A' must be numbers"):
        sweep(rig, grid={"orifice.A": ["big"]}, t_end=0.1)
    with pytest.raises(ModelError, match="workers must be a whole number"):
        sweep(rig, grid={"orifice.A": AREAS}, t_end=0.1, executor="threads", workers=0,
              out=tmp_path / "w")
    assert not (tmp_path / "w").exists()
    sweep(rig, grid={"orifice.A": AREAS}, t_end=0.1, out=tmp_path / "s", progress=False)
    with pytest.raises(ModelError, match="runs: 3 there, 2 here"):
        sweep(rig, grid={"orifice.A": AREAS[:2]}, t_end=0.1, out=tmp_path / "s")


def test_an_argument_error_stops_the_sweep_instead_of_failing_every_run(rig):
    with pytest.raises(ModelError, match="solver must be"):
        sweep(rig, grid={"orifice.A": AREAS}, t_end=0.1, dt=1e-3, solver="euler",
              progress=False)
    with pytest.raises(ModelError, match="whole number of dt"):
        sweep(rig, grid={"orifice.A": AREAS}, t_end=0.1, dt=0.03, progress=False)


# ---------------------------------------------------------------------------- closed-loop scenarios
@pytest.fixture(scope="module")
def prop_plant():
    from hydroflex import experiments as E
    return E.plant("loader-prop")


@pytest.mark.slow
def test_closed_loop_scenario_sweep_matches_single_runs_on_every_executor(prop_plant):
    """A thesis scenario under the controller: each run equals a run_scenario call over the
    same horizon, the metrics are vibration_metrics of it, a run whose initialisation fails
    is recorded (the others go on), and processes give the same numbers as serial."""
    import json

    from hydroflex import experiments as E
    from hydroflex.machines.loader import GEOMETRY
    carry = GEOMETRY["boom_angle0"]
    # the tool held at 2.5 rad (143 deg) in run 2: no static equilibrium holds it there (a boom
    # angle outside the lift stroke is refused before the sweep, by name)
    samples = {"prop.k_PL": [0.0, 2.4e-7, 2.4e-7],
               "init.boom_joint.phi_rel": [carry, carry, carry],
               "init.attachment.phi": [GEOMETRY["att_angle0"], GEOMETRY["att_angle0"], 2.5]}
    kw = dict(samples=samples, t_end=5.0, outputs=["azimuth", "tilt_pA", "prop.tilt_spool"],
              progress=False)
    ds = sweep("loader-prop", "lift-tilt", **kw)
    assert list(ds["status"].values) == ["ok", "ok", "failed"]
    assert "initialisation" in ds["error"].values[2] and np.isnan(ds["azimuth"][2]).all()
    assert np.isnan(ds["rms_azimuth"][2]) and ds.attrs["scenario"] == "lift-tilt"
    ref = E.run_scenario("loader-prop", "lift-tilt", True, controller_params={"k_PL": 2.4e-7})
    ref = ref.sel(time=ds.time)                          # the first 5 s of the 10 s run
    for name in ("azimuth", "tilt_pA", "prop.tilt_spool"):
        np.testing.assert_allclose(ds[name][1].values, ref[name].values, rtol=1e-9, atol=1e-12)
    expect = E.vibration_metrics(ref, E.SCENARIOS["lift-tilt"].t_stop)
    for name in ("rms_azimuth", "peak_azimuth", "zeta", "min_pressure"):
        assert float(ds[name][1]) == pytest.approx(expect[name], rel=1e-9), name
    assert json.loads(ds.attrs["swept"]) == ["prop.k_PL", "init.boom_joint.phi_rel",
                                             "init.attachment.phi"]
    # pressure feedback damps the residual oscillation (thesis ch. 8)
    assert float(ds["rms_azimuth"][1]) < 0.8 * float(ds["rms_azimuth"][0])
    other = sweep("loader-prop", "lift-tilt", executor="processes", workers=2, chunk=1, **kw)
    for name in ("azimuth", "tilt_pA", "prop.tilt_spool", "rms_azimuth", "zeta", "status"):
        np.testing.assert_array_equal(other[name].values, ds[name].values, err_msg=name)


def test_closed_loop_sweep_resumes_with_its_metrics(prop_plant, tmp_path, monkeypatch):
    kw = dict(grid={"prop.k_PL": [1.2e-7], "load.m": [100.0, 150.0]}, t_end=5.0,
              outputs=["azimuth"], out=tmp_path, progress=False)
    with pytest.warns(UserWarning, match="shorter than the scenario's 10 s.*depend on t_end"):
        first = sweep("loader-prop", "lift-tilt", **kw)
    assert first["load.m"].values.tolist() == [100.0, 150.0]
    assert np.all(np.isfinite(first["rms_azimuth"].values))

    def no_runs(*args):
        raise AssertionError("a finished run was computed again")
    monkeypatch.setattr(hr, "run_closed_loop", no_runs)
    again = sweep("loader-prop", "lift-tilt", **kw)
    for name in ("azimuth", "rms_azimuth", "zeta", "settling_time"):
        np.testing.assert_array_equal(again[name].values, first[name].values)
    assert again["rms_azimuth"].attrs["units"] == "rad"
    with pytest.raises(ModelError, match="different sweep"):
        sweep("loader-prop", "lift-tilt", **dict(kw, shaping=True))
    with pytest.raises(ModelError, match="damping off sets the feedback gain prop.k_PL"):
        sweep("loader-prop", "lift-tilt", **dict(kw, damping=False))   # would undo "off"


def test_closed_loop_bad_arguments_are_named(prop_plant):
    with pytest.raises(ModelError, match="no parameter 'k_PX'"):
        sweep("loader-prop", "lift-tilt", grid={"prop.k_PX": [1.0]}, progress=False)
    with pytest.raises(ModelError, match="no parameter 'load.mass'"):
        sweep("loader-prop", "lift-tilt", grid={"load.mass": [1.0]}, progress=False)
    with pytest.raises(ModelError, match="init.boom.angle: .*no variable 'boom.angle'"):
        sweep("loader-prop", "lift-tilt", grid={"init.boom.angle": [0.1]}, progress=False)
    with pytest.raises(ModelError, match="run 1: .*load.m"):
        sweep("loader-prop", "lift-tilt", samples={"load.m": [100.0, -5.0]}, progress=False)
    with pytest.raises(ModelError, match="no scenario 'jump'"):
        sweep("loader-prop", "jump", grid={"load.m": [100.0]}, progress=False)
    with pytest.raises(ModelError, match="at least t_stop"):
        sweep("loader-prop", "lift-tilt", grid={"load.m": [100.0]}, t_end=4.0, progress=False)
    with pytest.raises(ModelError, match="none of"):
        sweep("rig", "lift-tilt", grid={"orifice.A": [1e-5]}, progress=False)
    with pytest.raises(ModelError, match="damping= and shaping= go with"):
        sweep("rig", grid={"orifice.A": [1e-5]}, damping=True, progress=False)


def test_closed_loop_cli(prop_plant, tmp_path, capsys):
    ap = argparse.ArgumentParser()
    register_cli(ap.add_subparsers())
    out = tmp_path / "cl"
    args = ap.parse_args(["sweep", "loader-prop", "--scenario", "lift-tilt", "--grid",
                          "controller.k_PL=0,2.4e-7", "--t-end", "5", "--output", "azimuth",
                          "--out", str(out)])
    args.func(args)
    text = capsys.readouterr().out
    assert "2 runs (2 ok, 0 failed)" in text and "lowest rms_azimuth" in text
    assert "controller.k_PL=2.4e-07" in text           # feedback on beats open loop
    with open_sweep(out) as ds:
        assert ds["controller.k_PL"].values.tolist() == [0.0, 2.4e-7]
        assert ds["rms_azimuth"].dims == ("run",) and ds.attrs["machine"] == "loader-prop"
