"""The sweep store shared, tampered with or full, Dask addresses that are no scheduler, and
sizes checked before the work (issue 25 items 2, 3, 4 and 10's stale chunk files). Each case
is a real fault: a real second process holding the store, chunk files of other sweeps copied
in, a real full tmpfs, real fake servers on 127.0.0.1, and the command line in a subprocess
where a hang is the failure to catch."""
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import hydroflex
import hydroflex.sweep.executors as hx
from hydroflex import ModelError, compile_model
from hydroflex.cli import main
from hydroflex.sweep import latin_hypercube, open_sweep, sweep
from hydroflex.sweep.lock import LOCK_NAME, StoreLock

HERE = Path(__file__).resolve().parent
AREAS = list(np.linspace(1e-5, 6e-5, 6))
KW = dict(grid={"orifice.A": AREAS}, t_end=0.3, dt=1e-3, progress=False)
CLI_GRID = ["--grid", "orifice.A=1e-5:6e-5:6", "--t-end", "0.3", "--dt", "1e-3"]
HANG = 240          # s: a subprocess still running after this hangs (it takes a few seconds)


@pytest.fixture(scope="module")
def rig():
    return compile_model(hydroflex.load_model("rig"))


def one_error_line(stderr, *names):
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("hydroflex: error:"), stderr
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


class Holder:
    """A real second process: the command line's sweep into ``out``, blocked before its
    chunk ``block_at`` (tests/blocking_sweep.py) while it holds the store."""

    def __init__(self, tmp_path, out, args, block_at):
        self.ready = tmp_path / f"ready-{block_at}"
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / "blocking_sweep.py"), str(block_at), str(self.ready),
             "sweep", "rig", *args, "--out", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + HANG
        while not self.ready.exists():
            assert self.proc.poll() is None, self.proc.communicate()
            assert time.monotonic() < deadline, "the holder never reached its blocked chunk"
            time.sleep(0.05)

    def go_on(self):
        self.proc.send_signal(signal.SIGUSR1)
        return self.proc.communicate(timeout=HANG)

    def kill(self):
        self.proc.kill()
        self.proc.communicate(timeout=HANG)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.kill()


# ------------------------------------------------------------------ one sweep per store
def test_a_second_sweep_on_a_held_store_is_refused_naming_the_holder(rig, tmp_path, capsys):
    """Two different sweeps into one --out at once (before: both exit 0, sweep.json of one
    and the chunks of the other): the second is refused in one line naming the directory and
    the holder's pid, and the first ends with a store that is all its own."""
    out = tmp_path / "s"
    with Holder(tmp_path, out, [*CLI_GRID, "--chunk", "2"], block_at=1) as holder:
        assert (out / LOCK_NAME).read_text().split()[0] == str(holder.proc.pid)
        other = ["sweep", "rig", "--grid", "orifice.A=2e-5:7e-5:6", "--t-end", "0.3", "--dt",
                 "1e-3", "--chunk", "1", "--out", out]
        rc, _, err = cli(capsys, *other)
        assert rc == 2
        one_error_line(err, out, "in use by another sweep", f"pid {holder.proc.pid}")
        # the same sweep with another chunk size (before: 12 runs indexed [0 0 1 1 ...])
        with pytest.raises(ModelError, match=rf"{out} is in use.*pid {holder.proc.pid}"):
            sweep(rig, out=out, chunk=3, **KW)
        assert sorted(f.name for f in (out / "chunks").iterdir()) == ["runs-0000000-0000001.nc"]
        stdout, stderr = holder.go_on()
        assert holder.proc.returncode == 0, stderr
    ds = open_sweep(out)
    np.testing.assert_array_equal(ds["run"].values, np.arange(6))
    np.testing.assert_array_equal(ds["orifice.A"].values, AREAS)
    assert not (out / LOCK_NAME).exists()                   # released on exit


def test_the_lock_of_a_killed_sweep_is_taken_over(rig, tmp_path):
    """kill -9 leaves the lock file naming a dead process: the kernel has dropped its flock,
    so the next sweep takes the store over, resumes it and removes the file."""
    out = tmp_path / "s"
    with Holder(tmp_path, out, [*CLI_GRID, "--chunk", "2"], block_at=2) as holder:
        pid = holder.proc.pid
        holder.kill()
    assert (out / LOCK_NAME).read_text().split()[0] == str(pid)
    ds = sweep(rig, out=out, chunk=2, **KW)
    assert (ds.attrs["runs_loaded"], ds.attrs["runs_computed"]) == (4, 2)
    assert not (out / LOCK_NAME).exists()


def test_the_lock_is_one_holder_at_a_time_in_one_process_too(tmp_path):
    with StoreLock(tmp_path) as first:
        with pytest.raises(ModelError, match=rf"{tmp_path} is in use.*pid {os.getpid()}"):
            StoreLock(tmp_path)
        assert first.path.exists()
    assert not (tmp_path / LOCK_NAME).exists()
    with StoreLock(tmp_path):           # free again
        pass


# ------------------------------------------------------------------ every chunk checked
@pytest.fixture
def stores(rig, tmp_path):
    """Stores of the same six runs by chunks of 3 and of 2, and of other sweeps."""
    made = {}
    for name, kw in {"three": dict(chunk=3), "two": dict(chunk=2),
                     "metrics": dict(chunk=3, keep="metrics"),
                     "other": dict(chunk=3, grid={"load.m": list(np.linspace(100, 600, 6))})
                     }.items():
        made[name] = tmp_path / name
        sweep(rig, out=made[name], **{**KW, **kw})
    return made


def _refused_by_both(rig, out, culprit, why, **kw):
    name = re.escape(culprit.name)
    with pytest.raises(ModelError, match=rf"{name} is not a chunk of the sweep in .*{why}"):
        open_sweep(out)
    with pytest.raises(ModelError, match=rf"{name} is not a chunk of this sweep.*{why}"):
        sweep(rig, out=out, **{**KW, "chunk": 3, **kw})


def test_overlapping_chunks_are_refused(rig, stores):
    three = stores["three"] / "chunks"
    bad = three / "runs-0000002-0000003.nc"
    shutil.copy(stores["two"] / "chunks" / bad.name, bad)
    _refused_by_both(rig, stores["three"], bad, r"its run 2 is also in runs-0000000-0000002.nc")


def test_a_copied_chunk_is_refused(rig, stores):
    three = stores["three"] / "chunks"
    for name in ("runs-0000000-0000002 (copy).nc", "runs-0000003-0000005.nc"):
        if name.endswith("5.nc"):
            os.remove(three / name)
        shutil.copy(three / "runs-0000000-0000002.nc", three / name)
        _refused_by_both(rig, stores["three"], three / name, r"it holds runs 0 to 2")
        os.remove(three / name)


@pytest.mark.parametrize("donor, kw", [("metrics", {}), ("other", {})])
def test_another_sweeps_chunk_is_refused(rig, stores, donor, kw):
    """Another sweep's metrics-only chunk (before: read as NaN trajectories) and a chunk over
    another parameter (before: KeyError 'orifice.A')."""
    bad = stores["three"] / "chunks" / "runs-0000003-0000005.nc"
    shutil.copy(stores[donor] / "chunks" / bad.name, bad)
    _refused_by_both(rig, stores["three"], bad, "another model, settings or parameter table",
                     **kw)


@pytest.mark.parametrize("text", ["[]", "null", '{"a": 1}', '"sweep"', "7"])
def test_a_sweep_json_that_is_not_the_stores_is_refused_by_name(rig, stores, capsys, text):
    out = stores["three"]
    (out / "sweep.json").write_text(text)
    with pytest.raises(ModelError, match=rf"{out / 'sweep.json'} is not the sweep.json of a"):
        open_sweep(out)
    rc, _, err = cli(capsys, "sweep", "rig", *CLI_GRID, "--chunk", "3", "--out", out)
    assert rc == 2
    one_error_line(err, out / "sweep.json", "not the sweep.json")
    assert (out / "sweep.json").read_text() == text                 # nothing lost
    assert len(list((out / "chunks").glob("runs-*.nc"))) == 2


def test_a_resume_removes_the_temporary_chunks_of_a_killed_sweep(rig, stores):
    out = stores["three"]
    os.remove(out / "chunks" / "runs-0000003-0000005.nc")
    stale = [out / "chunks" / ".runs-0000003-0000005.nc.0badc0de.tmp.nc",
             out / ".sweep.json.0badc0de.tmp.json"]
    for f in stale:
        f.write_bytes(b"CDF\x01 half written")
    keep = out / "chunks" / "notes.txt"             # not the store's: left alone
    keep.write_text("mine")
    ds = sweep(rig, out=out, chunk=3, **KW)
    assert ds.attrs["runs_computed"] == 3 and not any(f.exists() for f in stale)
    assert keep.read_text() == "mine"


def _mount_tmpfs(where, size):
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("a small tmpfs needs root")
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")


def test_a_real_full_disk_while_writing_a_chunk_says_so(tmp_path):
    """On a 160 kB tmpfs, chunks of 2 runs of 2 s at 1 ms (~97 kB each, measured): the first
    fits, the second cannot. Before: "Permission denied" (netCDF's HDF error, then its retry
    reopening the file); now the cause and the path, the finished chunk kept, no temporary
    file and no lock left."""
    small = tmp_path / "small"
    _mount_tmpfs(small, "160k")
    try:
        out = small / "s"
        r = subprocess.run([sys.executable, "-m", "hydroflex.cli", "sweep", "rig", "--grid",
                            "orifice.A=1e-5:6e-5:6", "--t-end", "2", "--dt", "1e-3", "--chunk",
                            "2", "--out", str(out)], capture_output=True, text=True, timeout=HANG)
        assert r.returncode == 1
        one_error_line(r.stderr, out / "chunks" / "runs-0000002-0000003.nc",
                       "No space left on device")
        assert sorted(os.listdir(out / "chunks")) == ["runs-0000000-0000001.nc"]
        assert sorted(os.listdir(out)) == ["chunks", "sweep.json"]
        assert open_sweep(out).sizes["run"] == 2
    finally:
        subprocess.run(["umount", str(small)], check=True)


# ------------------------------------------------------------------ Dask addresses
class FakeServer:
    """A socket on 127.0.0.1 that accepts and then stays silent, answers like an HTTP server
    (after a request; a Dask client sends none first, so it too is silent), or sends a
    banner at once, in a thread; closed on exit."""

    def __init__(self, kind):
        self.kind, self.conns = kind, []
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.thread = threading.Thread(target=self.serve, daemon=True)
        self.thread.start()

    def serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.kind == "banner":
                conn.sendall(b"SSH-2.0-OpenSSH_9.2p1 Debian-2\r\n")
            elif self.kind == "http":
                threading.Thread(target=self.http, args=(conn,), daemon=True).start()

    @staticmethod
    def http(conn):
        try:
            if conn.recv(65536):
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
        except OSError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.sock.close()
        for c in self.conns:
            c.close()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("kind, says", [("silent", "no Dask handshake"),
                                        ("http", "no Dask handshake"),
                                        ("banner", "is not a Dask scheduler")])
def test_a_server_that_is_no_scheduler_is_refused(kind, says):
    with FakeServer(kind) as server:
        with pytest.raises(ModelError, match=rf"{says}.*{server.address}|"
                                             rf"{server.address}.*{says}"):
            hx.connect(server.address, timeout=2)


@pytest.mark.parametrize("address", ["garbage", "http://127.0.0.1:8786", "tcp://127.0.0.1",
                                     "tcp://:8786", "tcp://127.0.0.1:99999"])
def test_an_address_that_is_none_is_refused_at_once(address):
    with pytest.raises(ModelError, match=rf"scheduler '{address}' is not a Dask scheduler "
                                         r"address: give tcp://HOST:PORT"):
        hx.connect(address, timeout=2)


@pytest.mark.parametrize("kind", [pytest.param(k, marks=pytest.mark.slow) for k in
                                  ("garbage", "http-scheme", "refused")]
                         + ["silent", "http", "banner"])
def test_the_cli_fails_in_one_line_and_exits(tmp_path, kind):
    """The command line in a subprocess with Dask's connect timeout at 3 s; before, every one
    of these printed its error (or nothing) and then never exited: a hang is what the
    subprocess timeout catches."""
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="3s")
    server = FakeServer(kind) if kind in ("silent", "http", "banner") else None
    address = {"garbage": "garbage", "http-scheme": "http://127.0.0.1:8786",
               "refused": f"tcp://127.0.0.1:{_free_port()}"}.get(kind) or server.address
    try:
        r = subprocess.run([sys.executable, "-m", "hydroflex.cli", "sweep", "rig", "--grid",
                            "orifice.A=1e-5,2e-5", "--t-end", "0.2", "--scheduler", address,
                            "--out", str(tmp_path / "s")], capture_output=True, text=True,
                           timeout=HANG, env=env)
    finally:
        if server is not None:
            server.__exit__()
    assert r.returncode == 2
    one_error_line(r.stderr, repr(address) if kind != "garbage" else "'garbage'")
    assert not (tmp_path / "s" / "chunks").exists()     # refused before the store is made


# ------------------------------------------------------------------ sizes before the work
def _limited(args, limit=3 * 10 ** 9):
    """The command line in a subprocess under ``ulimit -v`` (3 GB): were a size no longer
    checked, the test fails there (MemoryError, or killed) instead of taking the machine's
    memory."""
    import resource
    return subprocess.run([sys.executable, "-m", "hydroflex.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=HANG, preexec_fn=lambda:
                          resource.setrlimit(resource.RLIMIT_AS, (limit, limit)))


def test_sizes_are_refused_before_anything_is_allocated(tmp_path, capsys):
    """--samples 1e11 (before: MemoryError for 745 GiB), three 3000-value grid axes (before:
    itertools.product ran out of memory) and cosimulate(t_end=1e9) (before: 21.8 TiB):
    one line naming the option and the size. Independent lower bounds of what they would
    need: 8 bytes a sampled value, 8 a grid table value."""
    out = tmp_path / "s"
    r = _limited(["sweep", "rig", "--range", "orifice.A=1e-5:2e-5", "--samples",
                  "100000000000", "--out", out])
    assert r.returncode == 2
    line = one_error_line(r.stderr, "--samples", "n = 100000000000", "TiB of memory")
    assert float(line.split("about ")[1].split(" TiB")[0]) * 2 ** 40 >= 8 * 1e11
    r = _limited(["sweep", "rig", "--grid", "orifice.A=1e-5:2e-5:3000", "--grid",
                  "load.m=100:200:3000", "--grid", "orifice.Cd=0.6:0.7:3000", "--out", out])
    assert r.returncode == 2
    line = one_error_line(r.stderr, "--grid", "2.7e+10 runs", "TiB of memory")
    assert float(line.split("about ")[1].split(" TiB")[0]) * 2 ** 40 >= 8 * 3 * 2.7e10
    from hydroflex.fmi import cosimulate
    with pytest.raises(ModelError, match=r"cosimulate: 1e\+12 communication points .*t_end - "
                                         r"t_start = 1e\+09 s at step = 0.001 s.*TiB"):
        cosimulate({"a": tmp_path / "not-opened.fmu"}, t_end=1e9, step=1e-3)   # not opened
    rc, _, err = cli(capsys, "sweep", "rig", "--grid", "orifice.A=1e-5:2e-5:100000000000",
                     "--out", out)
    assert rc == 2
    one_error_line(err, "--grid orifice.A=1e-5:2e-5:100000000000", "of memory")


def test_the_design_size_check_uses_the_memory_there_is(monkeypatch):
    """A 10^6-point design over 2 parameters needs at least 16 MB for its points alone: with
    10 MiB available it is refused, with plenty it is drawn."""
    integrate = sys.modules["hydroflex.integrate"]
    ranges = {"orifice.A": (1e-5, 2e-5), "load.m": (100, 200)}
    monkeypatch.setattr(integrate, "available_memory", lambda: 10 * 2 ** 20)
    with pytest.raises(ModelError, match=r"lhs design of n = 1000000 samples .*10 MiB "
                                         "available: take fewer samples"):
        latin_hypercube(ranges, 10 ** 6, seed=1)
    monkeypatch.setattr(integrate, "available_memory", lambda: 2 ** 50)
    assert latin_hypercube(ranges, 10 ** 6, seed=1).runs == 10 ** 6


def test_the_store_is_released_when_the_sweep_is_interrupted(rig, tmp_path, chunk_counter):
    """Ctrl-C in the middle of a sweep: the lock goes with it, and the resume may take the
    store at once in the same process."""
    chunk_counter.interrupt_after(2)
    with pytest.raises(KeyboardInterrupt):
        sweep(rig, out=tmp_path, chunk=2, **KW)
    assert not (tmp_path / LOCK_NAME).exists()
    chunk_counter.resume()
    ds = sweep(rig, out=tmp_path, chunk=2, **KW)
    assert (ds.attrs["runs_loaded"], ds.attrs["runs_computed"]) == (2, 4)
    assert not (tmp_path / LOCK_NAME).exists()
