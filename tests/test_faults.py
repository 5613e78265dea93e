"""Fault injection (issue 14): full disks, stale and corrupt sweep chunks, NaN inputs, bad
paths and sizes, bad options, a piston leaving its stroke, sweeps whose runs all fail, too
many workers. Each test drives the command line (``hydroflex.cli.main``, in this process so
faults can be injected) or the API the way a user would and checks that nothing is lost and
nothing is silent: one line naming what is wrong, a non-zero exit, the earlier file intact.

(The FMU double free / use-after-free cases of the issue are tested with the FMU C code.)"""
import errno
import os
import shutil
import subprocess
import sys
import warnings
import zipfile

import matplotlib.figure
import numpy as np
import pandas as pd
import pytest
import xarray as xr

import hydroflex
import hydroflex.sweep.executors as hs
from hydroflex import BoundsWarning, ModelError, System, compile_model, simulate
from hydroflex.cli import main
from hydroflex.components import SignalFlowSource, Volume
from hydroflex.sweep import open_sweep, sweep

SHORT = ["--t-end", "1", "--dt", "0.01"]
EARLIER = b"an earlier result\n" * 20


@pytest.fixture(scope="module")
def rig():
    return compile_model(hydroflex.load_model("rig"))


def cli(capsys, *argv):
    """(exit status, stdout, stderr lines) of ``hydroflex ARGV``."""
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, [line for line in err.splitlines() if line.strip()]


def one_error_line(err, *names):
    """The CLI's answer to bad input: exactly one error line, naming every one of ``names``."""
    errors = [line for line in err if line.startswith("hydroflex: error:")]
    assert len(errors) == 1 and len(err) == 1, err
    for name in names:
        assert str(name) in errors[0], (name, errors[0])
    return errors[0]


def not_allowed(*_, **__):
    raise AssertionError("the work started before its output path was checked")


# ----------------------------------------------------------------------------- 1. full disk
def _full_disk_after_a_few_bytes(path, *_, **__):
    """A writer on a full disk: it has begun the file, then the device is full."""
    with open(path, "wb") as f:
        f.write(b"partial")
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


@pytest.mark.parametrize("suffix, writer", [(".csv", (pd.DataFrame, "to_csv")),
                                            (".nc", (xr.Dataset, "to_netcdf"))])
def test_a_full_disk_keeps_the_earlier_result(tmp_path, capsys, monkeypatch, suffix, writer):
    path = tmp_path / f"keep{suffix}"
    path.write_bytes(EARLIER)
    monkeypatch.setattr(*writer, lambda self, p, *a, **k: _full_disk_after_a_few_bytes(p))
    rc, _, err = cli(capsys, "simulate", "rig", *SHORT, "--out", path)
    assert rc != 0
    assert "No space left on device" in one_error_line(err, path)
    assert path.read_bytes() == EARLIER
    assert sorted(os.listdir(tmp_path)) == [path.name]         # no temporary file left


def test_atomic_write_replaces_only_a_complete_file(tmp_path):
    from hydroflex.atomic import WriteError, atomic_write
    path = tmp_path / "summary.md"
    path.write_bytes(EARLIER)
    with pytest.raises(WriteError, match="summary.md: No space left on device; the earlier"):
        with atomic_write(path) as tmp:
            tmp.write_text("half a table")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert path.read_bytes() == EARLIER and os.listdir(tmp_path) == ["summary.md"]
    with atomic_write(path) as tmp:
        assert tmp.parent == path.parent and tmp.suffix == ".md"   # same file system, format
        tmp.write_text("| a | b |\n")
    assert path.read_text() == "| a | b |\n" and os.listdir(tmp_path) == ["summary.md"]


def test_a_full_disk_keeps_the_earlier_figure(tmp_path, monkeypatch):
    from hydroflex.demo import SIGNALS, plot_overlay
    t = np.linspace(0, 1, 11)
    run = xr.Dataset({name: ("time", np.sin(t)) for name, *_ in SIGNALS}, coords={"time": t})
    path = tmp_path / "lift-tilt.png"
    plot_overlay({False: run, True: run}, path, "test")
    assert path.read_bytes()[:4] == b"\x89PNG"
    earlier = path.read_bytes()
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda self, p, *a, **k: _full_disk_after_a_few_bytes(p))
    with pytest.raises(OSError, match="cannot write .*lift-tilt.png: No space left"):
        plot_overlay({False: run, True: run}, path, "test")
    assert path.read_bytes() == earlier and os.listdir(tmp_path) == [path.name]


def test_a_full_disk_keeps_the_earlier_sweep_result(rig, tmp_path, monkeypatch):
    """The store's chunk files are its one copy: a chunk that cannot be written leaves the
    finished ones (and sweep.json) as they were, and no temporary file."""
    kw = dict(grid={"orifice.A": [1e-5, 2e-5, 3e-5]}, t_end=0.1, dt=0.01, out=tmp_path,
              chunk=1, progress=False)
    sweep(rig, **kw)
    os.remove(tmp_path / "chunks" / "runs-0000002-0000002.nc")      # one chunk to compute
    chunks = tmp_path / "chunks"
    earlier = {f: f.read_bytes() for f in (tmp_path / "sweep.json", *chunks.iterdir())}
    monkeypatch.setattr(xr.Dataset, "to_netcdf",
                        lambda self, p, *a, **k: _full_disk_after_a_few_bytes(p))
    with pytest.raises(OSError, match="cannot write .*runs-0000002-0000002.nc: No space left"):
        sweep(rig, **kw)
    assert {f: f.read_bytes() for f in earlier} == earlier
    assert sorted(os.listdir(chunks)) == ["runs-0000000-0000000.nc", "runs-0000001-0000001.nc"]


def test_a_full_disk_keeps_the_earlier_fmu(tmp_path, monkeypatch):
    from hydroflex.fmi import export_model
    path = tmp_path / "rig.fmu"
    path.write_bytes(EARLIER)

    def full(self, *a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(zipfile.ZipFile, "write", full)      # the binary, after the sources
    with pytest.raises(OSError, match="cannot write .*rig.fmu: No space left"):
        export_model(hydroflex.load_model("rig"), path, "2.0", "me")
    assert path.read_bytes() == EARLIER and os.listdir(tmp_path) == ["rig.fmu"]


def _mount_tmpfs(where, options):
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("a small tmpfs needs root (the ENOSPC tests above inject the fault)")
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")


def test_a_real_full_disk_keeps_the_earlier_result(tmp_path):
    """The same on a 100 kB tmpfs, in a subprocess: a 10 s run at 1 ms is ~400 kB of CSV."""
    small = tmp_path / "small"
    _mount_tmpfs(small, "size=100k")
    try:
        (small / "keep.csv").write_bytes(EARLIER)
        r = subprocess.run([sys.executable, "-m", "hydroflex.cli", "simulate", "rig",
                            "--t-end", "10", "--dt", "1e-3", "--out", str(small / "keep.csv")],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 1 and "Traceback" not in r.stderr
        one_error_line(r.stderr.splitlines(), small / "keep.csv", "No space left")
        assert (small / "keep.csv").read_bytes() == EARLIER
        assert os.listdir(small) == ["keep.csv"]
    finally:
        subprocess.run(["umount", str(small)], check=True)


# ----------------------------------------------------------------------------- 2, 3. sweep chunks
def test_stale_chunks_of_another_sweep_are_not_taken_as_its_own(rig, tmp_path):
    """chunks/ survived without sweep.json: another grid on another parameter, the same
    number of runs, must not be answered from them."""
    kw = dict(t_end=0.5, dt=0.01, out=tmp_path, progress=False)
    sweep(rig, grid={"orifice.A": [5e-6, 2e-5]}, **kw)
    os.remove(tmp_path / "sweep.json")
    with pytest.raises(ModelError, match=r"runs-0000000-0000001.nc is not a chunk of this sweep"):
        sweep(rig, grid={"load.m": [400.0, 600.0]}, **kw)
    assert not (tmp_path / "sweep.json").exists()       # the directory is not claimed
    # the same sweep finds its own chunks without sweep.json
    again = sweep(rig, grid={"orifice.A": [5e-6, 2e-5]}, **kw)
    assert again.attrs["runs_loaded"] == 2 and (tmp_path / "sweep.json").exists()


def test_chunks_of_other_settings_or_values_are_refused(rig, tmp_path):
    kw = dict(grid={"orifice.A": [5e-6, 2e-5]}, t_end=0.5, dt=0.01, progress=False)
    sweep(rig, out=tmp_path / "a", **kw)
    sweep(rig, out=tmp_path / "b", **dict(kw, grid={"orifice.A": [5e-6, 3e-5]}))
    shutil.copy(tmp_path / "b" / "chunks" / "runs-0000000-0000001.nc",
                tmp_path / "a" / "chunks" / "runs-0000000-0000001.nc")
    with pytest.raises(ModelError, match="not a chunk of this sweep"):
        sweep(rig, out=tmp_path / "a", **kw)
    # a chunk without a fingerprint (an earlier version's) is checked by its contents
    with xr.open_dataset(tmp_path / "b" / "chunks" / "runs-0000000-0000001.nc") as ds:
        old = ds.load()
    del old.attrs["sweep_fingerprint"]
    for var in old.variables.values():
        var.encoding = {}
    old.to_netcdf(tmp_path / "a" / "chunks" / "runs-0000000-0000001.nc")
    with pytest.raises(ModelError, match=r"its run 1 has orifice.A = 3e-05, this sweep's 2e-05"):
        sweep(rig, out=tmp_path / "a", **kw)


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_a_damaged_chunk_is_set_aside_and_its_runs_computed_again(rig, tmp_path, damage):
    kw = dict(grid={"orifice.A": [5e-6, 1e-5, 2e-5]}, t_end=0.5, dt=0.01, chunk=1,
              progress=False)
    fresh = sweep(rig, **kw)
    sweep(rig, out=tmp_path, **kw)
    bad = tmp_path / "chunks" / "runs-0000001-0000001.nc"
    data = bad.read_bytes()
    bad.write_bytes(data[:len(data) // 2] if damage == "truncated" else b"\x00garbage" * 50)
    with pytest.warns(RuntimeWarning, match=r"runs-0000001-0000001.nc is unreadable.*set aside"):
        ds = sweep(rig, out=tmp_path, **kw)
    assert ds.attrs["runs_loaded"] == 2 and ds.attrs["runs_computed"] == 1
    assert (tmp_path / "chunks" / "runs-0000001-0000001.nc.corrupt").exists()
    for name in ("x", "v", "p"):
        np.testing.assert_array_equal(ds[name].values, fresh[name].values)


def test_a_damaged_chunk_does_not_stop_the_cli_resume(tmp_path, capsys):
    out = tmp_path / "s"
    args = ["sweep", "rig", "--grid", "orifice.A=1e-5,2e-5", *SHORT, "--out", out]
    assert cli(capsys, *args)[0] == 0
    (out / "chunks" / "runs-0000000-0000001.nc").write_bytes(b"CDF\x01" + b"\x00" * 40)
    with pytest.warns(RuntimeWarning, match="runs-0000000-0000001.nc is unreadable"):
        rc, stdout, _ = cli(capsys, *args)
    assert rc == 0 and "2 runs (2 ok, 0 failed)" in stdout


# ----------------------------------------------------------------------------- 4. NaN inputs
def _fill():
    s = System("fill")
    s.add(src=SignalFlowSource(), vol=Volume(V=1e-3, start={"p": 10e5}))
    s.connect(s.src.port, s.vol.port)
    return compile_model(s)


@pytest.mark.parametrize("spec, where", [
    (([0.0, 0.5, 1.0], [1e-6, np.nan, 1e-6]), r"row 1 of its table has the value nan"),
    (([0.0, np.nan, 1.0], [1e-6, 2e-6, 1e-6]), r"row 1 of its table has the time nan"),
    ({"t": [0.0, 1.0], "v": [1e-6, np.inf], "hold": True}, r"row 1 of its table has the value inf"),
    (np.nan, r"nan is not a finite number"),
    (lambda t: np.nan if t > 0.5 else 1e-6, r"its function gave nan at t = 0.51 s")])
def test_non_finite_inputs_are_refused_naming_the_input_and_row(spec, where):
    model = _fill()
    with pytest.raises(ModelError, match=r"input src.Q_set.u: " + where):
        simulate(model, 1.0, 0.01, inputs={"src.Q_set.u": spec})
    with pytest.raises(ModelError, match=r"input src.Q_set.u: " + where):
        sweep(model, grid={"vol.V": [1e-3]}, t_end=1.0, dt=0.01, progress=False,
              outputs=["vol.p"], inputs={"src.Q_set.u": spec})


@pytest.mark.parametrize("cell, line", [("nan", 3), ("", 3), ("inf", 3), ("1e5x", 3)])
def test_cli_input_table_cells_must_be_finite_numbers(tmp_path, capsys, cell, line):
    table = tmp_path / "in.csv"
    table.write_text(f"time,src.Q_set.u\n0,1e-6\n0.5,{cell}\n1,1e-6\n")
    rc, _, err = cli(capsys, "simulate", "rig", *SHORT, "--input", table,
                     "--out", tmp_path / "o.csv")
    assert rc == 2
    one_error_line(err, table, "'src.Q_set.u'", f"line {line} of the file")
    table.write_text(f"time,src.Q_set.u\n0,1e-6\n{cell},1e-6\n1,1e-6\n")
    one_error_line(cli(capsys, "simulate", "rig", *SHORT, "--input", table, "--out",
                       tmp_path / "o.csv")[2], "column 'time'", f"line {line} of the file")


# ----------------------------------------------------------------------------- 5. duplicate paths
@pytest.mark.parametrize("args", [
    ["sweep", "rig", "--grid", "orifice.A=1e-5,2e-5", "--grid", "orifice.A=3e-5"],
    ["sweep", "rig", "--grid", "orifice.A=1e-5,2e-5", "--set", "orifice.A=3e-5"],
    ["sweep", "rig", "--grid", "load.m=400,500", "--set", "orifice.A=1e-5", "--set",
     "orifice.A=2e-5"],
    ["simulate", "rig", "--set", "orifice.A=1e-5", "--set", "orifice.A=2e-5"]])
def test_a_parameter_given_twice_is_an_error_naming_it(tmp_path, capsys, monkeypatch, args):
    monkeypatch.setattr(hs, "run_chunk", not_allowed)
    rc, _, err = cli(capsys, *args, *SHORT, "--out", tmp_path / ("s" if "sweep" in args
                                                                 else "o.csv"))
    assert rc == 2
    one_error_line(err, "orifice.A")


def test_the_api_refuses_a_parameter_both_swept_and_fixed(rig):
    with pytest.raises(ModelError, match="orifice.A is both swept"):
        sweep(rig, grid={"orifice.A": [1e-5, 2e-5]}, params={"orifice.A": 3e-5}, t_end=0.1)


# ----------------------------------------------------------------------------- 6. stroke bounds
def _cylinder_warnings(caught):
    return [str(w.message) for w in caught
            if issubclass(w.category, BoundsWarning) and "cylinder.x" in str(w.message)]


def test_a_piston_driven_past_its_stroke_warns_naming_the_range_and_time(rig):
    """supply.p = 1e12 Pa drives the piston to x = 3 m on a 0.5 m cylinder (through its
    end stop); load.g_s = -1e9 pulls it to x = -3000 m. A Modelica tool asserts."""
    for params, beyond in (({"supply.p": 1e12}, lambda x: x > 0.5),
                           ({"load.g_s": -1e9}, lambda x: x < 0.0)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ds = simulate(rig, 1.0, 0.01, params=params)
        (msg,) = _cylinder_warnings(caught)
        assert msg.startswith(r"rig: cylinder.x left [0, 0.5] m at t = ")
        assert "max = cylinder.stroke" in msg
        x = ds["cylinder.x"].values
        k = int(np.argmax(beyond(x)))             # the first output point outside
        assert f"at t = {ds.time.values[k]:.6g} s (value {x[k]:.6g} m" in msg


def test_the_stroke_bound_is_the_run_s_stroke(rig):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ds = simulate(rig, 1.0, 0.01)
        assert 0.0 < ds["cylinder.x"].min() and ds["cylinder.x"].max() < 0.5
        assert not _cylinder_warnings(caught)
        # a shorter cylinder: the piston rests on its end stop, a little past 0.2 m
        short = simulate(rig, 1.0, 0.01, params={"cylinder.stroke": 0.2})
    assert float(short["cylinder.x"].max()) > 0.2
    (msg,) = _cylinder_warnings(caught)
    assert "left [0, 0.2] m" in msg


def test_the_cli_prints_the_bounds_warning_as_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "hydroflex.cli", "simulate", "rig", *SHORT,
                        "--set", "supply.p=1e12", "--out", str(tmp_path / "o.csv")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines() == [line for line in r.stderr.splitlines() if line.startswith(
        "hydroflex: BoundsWarning: rig: cylinder.x left [0, 0.5] m at t = ")] != []


# ----------------------------------------------------------------------------- 7. all runs fail
def test_a_sweep_in_which_every_run_fails_exits_non_zero(tmp_path, capsys):
    rc, stdout, err = cli(capsys, "sweep", "rig", "--grid", "spring.c=1e300", *SHORT,
                          "--out", tmp_path / "s")
    assert rc == 1 and "1 runs (0 ok, 1 failed)" in stdout
    errors = [line for line in err if line.startswith("hydroflex: error:")]
    assert len(errors) == 1 and "every one of the 1 runs failed" in errors[0]
    assert str(tmp_path / "s") in errors[0]
    with open_sweep(tmp_path / "s") as ds:                       # the record is kept
        assert list(ds["status"].values) == ["failed"]


# ----------------------------------------------------------------------------- 8. output paths
def test_output_paths_are_checked_before_the_simulation(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys.modules["hydroflex.simulate"], "simulate", not_allowed)
    monkeypatch.setattr(hs, "run_chunk", not_allowed)
    (tmp_path / "a_dir.csv").mkdir()
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "a_dir.fmu").mkdir()
    (tmp_path / "a_dir.png").mkdir()
    cases = [
        (["simulate", "rig", *SHORT, "--out", "/proc/hydroflex-nope/o.csv"],
         ["/proc/hydroflex-nope"]),
        (["simulate", "rig", *SHORT, "--out", tmp_path / "a_dir.csv"], ["is a directory"]),
        (["simulate", "rig", *SHORT, "--out", tmp_path / "a_file" / "o.csv"],
         [tmp_path / "a_file"]),
        (["simulate", "rig", *SHORT, "--out", tmp_path / "o.txt"], [".csv or .nc"]),
        (["sweep", "rig", "--grid", "orifice.A=1e-5", *SHORT, "--out", tmp_path / "a_file"],
         ["is an existing file, not a directory"]),
        (["export", "rig", "--out", tmp_path / "a_dir.fmu"], ["is a directory"]),
        (["draw", "rig", "--out", tmp_path / "a_dir.png"], ["is a directory"]),
        (["demo", "--out", tmp_path / "a_file"], ["is an existing file"])]
    for args, names in cases:
        rc, _, err = cli(capsys, *args)
        assert rc == 2, (args, err)
        one_error_line(err, *names)


def test_an_unwritable_directory_is_found_before_the_simulation(tmp_path, capsys,
                                                                 monkeypatch):
    monkeypatch.setattr(sys.modules["hydroflex.simulate"], "simulate", not_allowed)
    locked = tmp_path / "locked"
    if os.geteuid() == 0:                     # root writes anywhere: a read-only file system
        _mount_tmpfs(locked, "size=100k,ro")
    else:
        locked.mkdir()
        locked.chmod(0o500)
    try:
        rc, _, err = cli(capsys, "simulate", "rig", *SHORT, "--out", locked / "o.csv")
        assert rc == 2
        one_error_line(err, locked / "o.csv", "cannot write in")
    finally:
        if os.geteuid() == 0:
            subprocess.run(["umount", str(locked)], check=True)
        else:
            locked.chmod(0o700)


def test_the_api_checks_output_paths_before_the_work(rig, tmp_path, monkeypatch):
    from hydroflex.fmi import export_model
    from hydroflex.fmi import bridge
    monkeypatch.setattr(hs, "run_chunk", not_allowed)
    monkeypatch.setattr(bridge, "spec_from_model", not_allowed)
    (tmp_path / "f").write_text("x")
    (tmp_path / "d.fmu").mkdir()
    with pytest.raises(ModelError, match="is an existing file, not a directory"):
        sweep(rig, grid={"orifice.A": [1e-5]}, t_end=0.1, out=tmp_path / "f")
    with pytest.raises(ModelError, match="d.fmu: is a directory"):
        export_model(rig, tmp_path / "d.fmu")


# ----------------------------------------------------------------------------- 9. sizes up front
@pytest.mark.parametrize("args, names", [
    (["simulate", "rig", "--t-end", "inf"], ["--t-end", "inf", "finite"]),
    (["simulate", "rig", "--t-end", "1", "--dt", "nan"], ["--dt", "nan", "finite"]),
    (["simulate", "rig", "--t-end", "1e9"], ["1e+12 output points", "TiB of memory"]),
    (["sweep", "rig", "--grid", "orifice.A=1e-5", "--t-end", "1e9"], ["TiB of memory"]),
    (["sweep", "rig", "--grid", "orifice.A=1e-5", "--t-end", "inf"], ["--t-end", "inf"]),
    (["draw", "loader-prop", "--time", "1e9"], ["TiB of memory"]),
    (["draw", "loader-prop", "--time", "inf"], ["--time", "inf"])])
def test_a_run_that_cannot_fit_is_refused_up_front(tmp_path, capsys, args, names):
    out = tmp_path / ("x.png" if args[0] == "draw" else "s" if args[0] == "sweep" else "o.csv")
    rc, _, err = cli(capsys, *args, "--out", out)
    assert rc == 2
    one_error_line(err, *names)


def test_the_size_check_uses_the_memory_there_is(tmp_path, capsys, monkeypatch):
    """--t-end 1e5 --dt 1e-3: 1e8 points; with 2 GiB available it cannot fit, with plenty it
    would be run (stopped here before integrating)."""
    sim = sys.modules["hydroflex.simulate"]
    integrate = sys.modules["hydroflex.integrate"]
    monkeypatch.setattr(integrate, "available_memory", lambda: 2 * 2 ** 30)
    rc, _, err = cli(capsys, "simulate", "rig", "--t-end", "1e5", "--dt", "1e-3",
                     "--out", tmp_path / "o.nc")
    assert rc == 2
    line = one_error_line(err, "1e+08 output points", "GiB of memory", "2 GiB available")
    # at the least the result itself: every variable at every point, 8 bytes a value
    model = compile_model(hydroflex.load_model("rig"))
    need = float(line.split("about ")[1].split(" GiB")[0]) * 2 ** 30
    assert need >= 8 * (1e8 + 1) * len(model.variables)
    monkeypatch.setattr(integrate, "available_memory", lambda: 2 ** 50)
    monkeypatch.setattr(sim, "initial_point", not_allowed)
    with pytest.raises(AssertionError, match="the work started"):
        main(["simulate", "rig", "--t-end", "1e5", "--dt", "1e-3", "--out", str(tmp_path / "o.nc")])


def test_a_memory_limit_refuses_the_run_instead_of_aborting(tmp_path):
    """Under ``ulimit -v`` 2 GB the 1e8-point run is refused at once (exit 2, one line) rather
    than ending in bad_alloc (exit 134) after half a minute."""
    import resource
    limit = 2 * 10 ** 9
    r = subprocess.run(
        [sys.executable, "-m", "hydroflex.cli", "simulate", "rig", "--t-end", "1e5", "--dt",
         "1e-3", "--out", str(tmp_path / "o.nc")], capture_output=True, text=True, timeout=120,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit)))
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr.splitlines(), "GiB of memory", "available")
    assert not (tmp_path / "o.nc").exists()


# ----------------------------------------------------------------------------- 10. bad options
def test_params_must_be_a_mapping(rig):
    for call in (lambda: simulate(rig, 1.0, 0.01, params=[("orifice.A", 2e-5)]),
                 lambda: sweep(rig, grid={"load.m": [500.0]}, t_end=0.1,
                               params=[("orifice.A", 2e-5)])):
        with pytest.raises(TypeError, match=r"params must be a mapping \{path: value\}, not "
                                            r"list"):
            call()


@pytest.mark.parametrize("args, names", [
    (["--rtol", "-1"], ["--rtol", "-1", "relative tolerance", "between 0 and 1"]),
    (["--rtol", "nan"], ["--rtol", "nan"]),
    (["--rtol", "2"], ["--rtol", "2"]),
    (["--atol", "nan"], ["--atol", "nan", "finite number > 0"]),
    (["--atol", "0"], ["--atol", "0", "> 0"]),
    (["--dt", "-1e-3"], ["--dt", "-0.001", "> 0"]),
    (["--dt=-1e-3"], ["--dt", "-0.001"]),
    (["--t-end", "-1"], ["--t-end", "-1", "> 0"])])
def test_bad_solver_options_are_named(tmp_path, capsys, args, names):
    base = {"--t-end": "1", "--dt": "0.01"}
    given = {a.split("=")[0] for a in args if a.startswith("--")}
    rest = [x for k, v in base.items() if k not in given for x in (k, v)]
    rc, _, err = cli(capsys, "simulate", "rig", *rest, *args, "--out", tmp_path / "o.csv")
    assert rc == 2
    one_error_line(err, *names)


def test_the_api_validates_tolerances_for_python_users(rig):
    for kw, name in ((dict(rtol=float("nan")), "rtol = nan"), (dict(atol=-1.0), "atol = -1")):
        with pytest.raises(ModelError, match=name):
            simulate(rig, 1.0, 0.01, **kw)
        with pytest.raises(ModelError, match=name):
            sweep(rig, grid={"load.m": [500.0]}, t_end=0.1, **kw)


# ----------------------------------------------------------------------------- 12. workers
def test_process_workers_are_capped_at_the_runs(rig, monkeypatch):
    started = []

    class Counting(hs.cf.ProcessPoolExecutor):
        def __init__(self, max_workers=None, **kw):
            started.append(max_workers)
            super().__init__(max_workers, **kw)

    monkeypatch.setattr(hs.cf, "ProcessPoolExecutor", Counting)
    monkeypatch.setattr(hs.os, "cpu_count", lambda: 1)
    with pytest.warns(RuntimeWarning, match=r"2 workers \(processes\) on 1 CPUs"):
        ds = sweep(rig, grid={"orifice.A": [1e-5, 2e-5]}, t_end=0.1, dt=0.01,
                   executor="processes", workers=100000, progress=False)
    assert started == [2] and list(ds["status"].values) == ["ok", "ok"]


@pytest.mark.slow
def test_a_small_dask_sweep_starts_one_worker_per_run_and_exits_quietly(tmp_path, capfd,
                                                                        monkeypatch):
    import distributed
    started = []
    real = distributed.LocalCluster

    def counting(*a, n_workers=None, **kw):
        started.append(n_workers)
        return real(*a, n_workers=n_workers, **kw)

    monkeypatch.setattr(distributed, "LocalCluster", counting)
    rc = main(["sweep", "rig", "--grid", "orifice.A=1e-5,2e-5", *SHORT, "--executor", "dask",
               "--workers", "30", "--out", str(tmp_path / "s")])
    out, err = capfd.readouterr()
    assert rc == 0 and started == [2], err
    assert "2 runs (2 ok, 0 failed)" in out
    assert "Traceback" not in err and "CommClosedError" not in err, err
