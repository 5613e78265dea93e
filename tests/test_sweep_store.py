"""The sweep's store (issue 18): results stream to one compressed file per chunk, the caller
holds one chunk at a time, one copy on disk, what is kept (outputs, all, metrics, every K-th
point), the lazy result equals the in-memory one, resume from the store."""
import gc
import weakref

import numpy as np
import pytest

import hydroflex
import hydroflex.sweep.api as sa
from hydroflex import ModelError, compile_model
from hydroflex.sweep import open_sweep, sweep

GRID = {"orifice.A": np.linspace(5e-6, 2e-5, 6)}
KW = dict(grid=GRID, t_end=0.3, dt=1e-3, chunk=2, progress=False)


@pytest.fixture(scope="module")
def rig():
    return compile_model(hydroflex.load_model("rig"))


@pytest.fixture(scope="module")
def full(rig):
    return sweep(rig, **KW)


def test_the_caller_never_holds_more_than_one_chunk(rig, tmp_path, monkeypatch):
    """Every chunk Dataset the caller builds is gone (written, dropped) before the next one
    is built, and what it keeps of a stored chunk until the end is its scalars and a lazy
    reference to its file: no trajectory stays in memory, however many runs."""
    import dask.array as da
    alive, most, made = [], [0], []
    real_chunk, real_results = sa.chunk_dataset, sa.Results

    def tracked(*args):
        gc.collect()
        most[0] = max(most[0], sum(r() is not None for r in alive))
        ds = real_chunk(*args)
        alive.append(weakref.ref(ds))
        return ds

    def results(*args):
        made.append(real_results(*args))
        return made[-1]
    monkeypatch.setattr(sa, "chunk_dataset", tracked)
    monkeypatch.setattr(sa, "Results", results)
    grid = {"orifice.A": np.linspace(5e-6, 2e-5, 12)}
    sweep(rig, **dict(KW, grid=grid), out=tmp_path)
    assert len(alive) == 6 and most[0] == 0         # none left alive when the next is built
    held = [values for chunk in made[0].parts for dims, values, _ in chunk.data.values()
            if len(dims) == 2]
    assert len(held) == 6 * 3 and all(isinstance(v, da.Array) for v in held)
    # without a store the chunks are the result: their trajectories stay (the control case)
    sweep(rig, **dict(KW, grid=grid))
    held = [values for chunk in made[1].parts for dims, values, _ in chunk.data.values()
            if len(dims) == 2]
    assert len(held) == 6 * 3 and all(isinstance(v, np.ndarray) for v in held)


def test_one_compressed_copy_on_disk(rig, full, tmp_path):
    ds = sweep(rig, out=tmp_path, **KW)
    files = sorted((tmp_path / "chunks").iterdir())
    assert sorted(f.name for f in tmp_path.iterdir()) == ["chunks", "sweep.json"]
    assert [f.name for f in files] == [f"runs-{k:07d}-{k + 1:07d}.nc" for k in (0, 2, 4)]
    import netCDF4
    runs = []
    for f in files:
        with netCDF4.Dataset(f) as nc:
            runs += list(nc["run"][:])
            filters = nc["x"].filters()
            assert filters["blosc"] or filters["zlib"]            # compressed, losslessly
    assert runs == list(range(6))                                 # each run in one file
    for name in ("x", "v", "p"):                                  # bit for bit
        np.testing.assert_array_equal(ds[name].values, full[name].values)
    # compressed: longer runs (a file's own overhead, ~30 kB of HDF5 metadata, aside)
    sweep(rig, out=tmp_path / "long", **dict(KW, t_end=3.0, chunk=6))
    (f,) = (tmp_path / "long" / "chunks").iterdir()
    assert f.stat().st_size < 0.8 * 6 * 3 * 3001 * 8


def test_the_lazy_result_equals_the_eager_one(rig, full, tmp_path):
    import dask.array as da
    lazy = sweep(rig, out=tmp_path, **KW)
    assert isinstance(lazy["x"].data, da.Array) and not isinstance(full["x"].data, da.Array)
    assert lazy["x"].dims == ("run", "time") and lazy["x"].attrs == full["x"].attrs
    assert set(lazy.variables) == set(full.variables)
    for name in full.variables:
        np.testing.assert_array_equal(lazy[name].values, full[name].values, err_msg=name)
    again = open_sweep(tmp_path)
    np.testing.assert_array_equal(again["p"].values, full["p"].values)


def test_keep_metrics_is_the_full_sweep_summarised(rig, full, tmp_path):
    ds = sweep(rig, keep="metrics", out=tmp_path, **KW)
    assert "time" not in ds.dims and list(ds["status"].values) == ["ok"] * 6
    for name in ("x", "v", "p"):
        assert name not in ds
        y = full[name].values
        np.testing.assert_array_equal(ds[f"{name}_final"].values, y[:, -1])
        np.testing.assert_array_equal(ds[f"{name}_min"].values, y.min(axis=1))
        np.testing.assert_array_equal(ds[f"{name}_max"].values, y.max(axis=1))
    assert ds["p_max"].attrs["units"] == "Pa"
    np.testing.assert_array_equal(ds["orifice.A"].values, GRID["orifice.A"])


def test_keep_metrics_with_the_users_metrics(rig, tmp_path):
    def rise(run):
        x = run["x"].values
        return {"rise": float(x[-1] - x[0])}
    with_traj = sweep(rig, metrics=rise, **KW)
    only = sweep(rig, metrics=rise, keep="metrics", out=tmp_path, **KW)
    assert "x" not in only and "x_final" not in only
    np.testing.assert_array_equal(only["rise"].values, with_traj["rise"].values)


def test_keep_every_is_the_full_sweep_sliced(rig, full, tmp_path):
    ds = sweep(rig, keep_every=7, out=tmp_path, **KW)
    ref = full.isel(time=slice(None, None, 7))
    np.testing.assert_array_equal(ds["time"].values, ref["time"].values)
    for name in ("x", "v", "p"):
        np.testing.assert_array_equal(ds[name].values, ref[name].values)


def test_keep_all_keeps_every_variable(rig, full):
    ds = sweep(rig, keep="all", **dict(KW, grid={"orifice.A": GRID["orifice.A"][:2]}))
    assert {fv.path for fv in rig.variables} <= set(ds.data_vars)
    for name in ("x", "v", "p"):
        np.testing.assert_array_equal(ds[name].values, full[name].values[:2])
    with pytest.raises(ModelError, match="keep='all'.*drop outputs="):
        sweep(rig, keep="all", outputs=["x"], **KW)
    with pytest.raises(ModelError, match="keep must be one of"):
        sweep(rig, keep="some", **KW)
    with pytest.raises(ModelError, match="keep_every .*whole number"):
        sweep(rig, keep_every=0, **KW)


def test_resume_reads_the_store(rig, full, tmp_path, chunk_counter):
    computed = chunk_counter.computed
    kw = dict(KW, keep_every=5, out=tmp_path)
    chunk_counter.interrupt_after(2)
    with pytest.raises(KeyboardInterrupt):
        sweep(rig, **kw)
    chunk_counter.resume()
    ds = sweep(rig, **kw)
    assert computed == list(range(6)) and ds.attrs["runs_loaded"] == 2
    np.testing.assert_array_equal(ds["x"].values, full["x"].values[:, ::5])
    with pytest.raises(ModelError, match="different sweep"):       # kept otherwise
        sweep(rig, **dict(kw, keep_every=1))


def test_cli_keep_metrics(tmp_path, capsys):
    from hydroflex.cli import main
    out = tmp_path / "m"
    rc = main(["sweep", "rig", "--grid", "orifice.A=1e-5,2e-5", "--t-end", "0.2", "--dt",
               "1e-3", "--keep", "metrics", "--out", str(out)])
    assert rc == 0 and "2 runs (2 ok, 0 failed)" in capsys.readouterr().out
    ds = open_sweep(out)
    assert "time" not in ds.dims and np.isfinite(ds["x_final"].values).all()
    assert main(["sweep", "rig", "--grid", "orifice.A=1e-5", "--keep-every", "0", "--out",
                 str(tmp_path / "k")]) == 2


@pytest.mark.slow
def test_a_sweep_killed_with_sigkill_resumes_from_its_store_bit_for_bit(rig, tmp_path):
    """kill -9 of the command line mid-sweep: the chunk files already renamed into place are
    complete, a resume computes the rest (and removes what the killed process was writing),
    and the result equals an uninterrupted sweep. The command line runs in a real second
    process (tests/blocking_sweep.py) that blocks before its third chunk until it is killed,
    so exactly two chunks are on disk whatever the machine's speed."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path
    out, ready = tmp_path / "k", tmp_path / "ready"
    argv = [sys.executable, str(Path(__file__).with_name("blocking_sweep.py")), "2", str(ready),
            "sweep", "rig", "--grid", "orifice.A=5e-6:2e-5:96", "--t-end", "1", "--dt", "1e-3",
            "--out", str(out)]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 600          # a hang, not a speed limit
        while not ready.exists():
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "the sweep never reached its third chunk"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    chunks = sorted(f.name for f in (out / "chunks").glob("runs-*.nc"))
    assert chunks == ["runs-0000000-0000015.nc", "runs-0000016-0000031.nc"]   # 16 a chunk
    half = out / "chunks" / ".runs-0000032-0000047.nc.0badc0de.tmp.nc"        # as if killed
    half.write_bytes(b"CDF\x01 half written")                                 # mid-write
    ds = sweep(rig, grid={"orifice.A": np.linspace(5e-6, 2e-5, 96)}, t_end=1.0, dt=1e-3,
               out=out, progress=False)
    assert ds.attrs["runs_loaded"] == 32 and ds.attrs["runs_computed"] == 64
    assert not half.exists()
    fresh = sweep(rig, grid={"orifice.A": np.linspace(5e-6, 2e-5, 96)}, t_end=1.0, dt=1e-3,
                  progress=False)
    for name in ("x", "v", "p", "status"):
        np.testing.assert_array_equal(ds[name].values, fresh[name].values)
