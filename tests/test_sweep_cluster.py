"""Sweeps on a Dask cluster started the way a cluster is started: a scheduler and two workers,
each its own `dask scheduler` / `dask worker tcp://...` process on 127.0.0.1
(hydroflex.sweep.cluster.ProcessCluster: free ports, --nthreads 1, a scratch directory, every
process ended on teardown). Results equal the serial sweep bit for bit; a worker killed in the
middle of a sweep loses its own runs only, and a resume computes exactly those."""
import argparse
import os
import signal
import sys
import threading
import time
import warnings

import cloudpickle
import numpy as np
import pytest

import hydroflex
import hydroflex.sweep.executors as hx
from hydroflex import ModelError, compile_model
from hydroflex.cli import register_sweep
from hydroflex.sweep import open_sweep, sweep
from hydroflex.sweep.cluster import ProcessCluster

AREAS = list(np.linspace(5e-6, 2e-5, 8))
# the worker processes cannot import this test module: its worker-side functions go by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope="module")
def cluster():
    # a task whose worker dies is not run again elsewhere (Dask's default retries it up to 3
    # times): the runs it holds are lost, as they are once every retry has failed
    with ProcessCluster(2, scheduler_env={
            "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}) as c:
        yield c


@pytest.fixture(scope="module")
def rig():
    return compile_model(hydroflex.load_model("rig"))


def _worker_models():
    """Worker side: {job key: id of the compiled model this worker keeps}."""
    return {k: id(m) for k, m in hx._WORKER_MODELS.items()}


@pytest.mark.slow
def test_plant_and_closed_loop_sweeps_on_a_cluster_equal_serial(cluster, rig, tmp_path):
    # the rig through the command line's --scheduler (the executor follows from it)
    ap = argparse.ArgumentParser()
    register_sweep(ap.add_subparsers())
    grid = ",".join(f"{a:.9g}" for a in AREAS)
    kw = dict(grid={"orifice.A": [float(f"{a:.9g}") for a in AREAS]}, t_end=0.5, dt=1e-3,
              progress=False)
    ref = sweep(rig, **kw)
    args = ap.parse_args(["sweep", "rig", "--grid", f"orifice.A={grid}", "--t-end", "0.5",
                          "--dt", "1e-3", "--scheduler", cluster.address, "--chunk", "2",
                          "--out", str(tmp_path / "rig")])
    args.func(args)
    with open_sweep(tmp_path / "rig") as ds:
        assert list(ds["status"].values) == ["ok"] * len(AREAS)
        np.testing.assert_array_equal(ds["x"].values, ref["x"].values)
    with cluster.client() as client:
        kept = client.run(_worker_models)
        assert sum(len(v) for v in kept.values()) >= 1
        again = sweep(rig, executor="dask", scheduler=cluster.address, chunk=1, **kw)
        np.testing.assert_array_equal(again["x"].values, ref["x"].values)
        after = client.run(_worker_models)
    for worker, models in kept.items():         # a warm worker kept its model: not rebuilt
        assert {k: after[worker][k] for k in models} == models

    # a loader under its controller: each worker builds the closed loop on its first run
    cl = dict(samples={"prop.k_PL": [0.0, 1.2e-7, 2.4e-7], "load.m": [100.0, 150.0, 100.0]},
              t_end=3.0, outputs=["azimuth", "tilt_pA", "prop.tilt_spool"], progress=False)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "scenario 'added-mass': t_end", UserWarning)
        serial = sweep("loader-prop", "added-mass", **cl)
        remote = sweep("loader-prop", "added-mass", executor="dask",
                       scheduler=cluster.address, **cl)
    assert list(remote["status"].values) == ["ok"] * 3
    for name in ("azimuth", "tilt_pA", "prop.tilt_spool", "rms_azimuth", "zeta",
                 "min_pressure"):
        np.testing.assert_array_equal(remote[name].values, serial[name].values, err_msg=name)


def _hold_every_chunk(marker):
    """Worker side: each chunk this worker is given waits here, so that it is busy running a
    run when it is killed (the runs it started are written to ``marker``)."""
    import pathlib
    import time

    import hydroflex.sweep.executors as hx

    def held(model, s, rows, threads=1):
        pathlib.Path(marker).write_text(" ".join(str(i) for i, _ in rows))
        time.sleep(600)
    hx.run_chunk = held


@pytest.mark.slow
def test_a_killed_worker_loses_its_own_runs_and_a_resume_computes_them(cluster, rig,
                                                                       tmp_path):
    kw = dict(grid={"orifice.A": AREAS}, t_end=0.5, dt=1e-3, chunk=1, progress=False)
    fresh = sweep(rig, **kw)
    cluster.wait_for_workers(2)
    pids = cluster.worker_pids()
    victim = sorted(pids)[0]
    marker = tmp_path / "held"
    with cluster.client() as client:
        client.run(_hold_every_chunk, str(marker), workers=[victim])

    def kill_when_busy():
        end = time.monotonic() + 180
        while not marker.exists() and time.monotonic() < end:
            time.sleep(0.05)
        os.kill(pids[victim], signal.SIGKILL)       # the worker process, not its nanny
    killer = threading.Thread(target=kill_when_busy, daemon=True)
    killer.start()
    out = tmp_path / "out"
    with pytest.warns(RuntimeWarning, match="not computed.*KilledWorker"):
        ds = sweep(rig, executor="dask", scheduler=cluster.address, out=out, **kw)
    killer.join(10)
    assert marker.exists(), "the worker never started a run"
    held = [int(i) for i in marker.read_text().split()]
    status = ds["status"].values
    lost = [i for i, st in enumerate(status) if st != "ok"]
    assert set(held) <= set(lost) and len(lost) < len(AREAS)
    for i in lost:
        assert "worker failed: KilledWorker" in ds["error"].values[i]
        assert np.isnan(ds["x"].values[i]).all()
    ok = [i for i in range(len(AREAS)) if i not in lost]
    np.testing.assert_array_equal(ds["x"].values[ok], fresh["x"].values[ok])
    assert (ds.attrs["runs_loaded"], ds.attrs["runs_computed"]) == (0, len(ok))

    cluster.wait_for_workers(2)                     # the nanny has restarted its worker
    again = sweep(rig, executor="dask", scheduler=cluster.address, out=out, **kw)
    assert list(again["status"].values) == ["ok"] * len(AREAS)
    assert (again.attrs["runs_loaded"], again.attrs["runs_computed"]) == (len(ok), len(lost))
    np.testing.assert_array_equal(again["x"].values, fresh["x"].values)


def test_an_unreachable_scheduler_is_named():
    import socket
    with socket.socket() as s:              # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ModelError, match=rf"cannot reach the Dask scheduler at "
                                         rf"'tcp://127.0.0.1:{port}'.*dask worker"):
        hx.connect(f"tcp://127.0.0.1:{port}", timeout=2)
    with pytest.raises(ModelError, match="scheduler must be a Dask scheduler address"):
        sweep("rig", grid={"orifice.A": [1e-5]}, executor="dask", scheduler=8786,
              progress=False)
