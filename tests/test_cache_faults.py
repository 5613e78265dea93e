"""Nothing trusted blindly, nothing left behind (issue 25, items 1 and 10): real damaged cache
entries, real unusable cache directories and real signals sent to real processes.

Every run here is a separate Python process (a damaged pickle or library could crash the one
that loads it): the CLI (``python -m hydroflex.cli``) on the rig, and a small sampled-data loop
(mass-spring-damper under a PID, test_closed_loop.py's) on the native engine."""
import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hydroflex.native import available

NATIVE, WHY_NOT = available()
needs_native = pytest.mark.skipif(not NATIVE and not os.environ.get("CI"), reason=WHY_NOT)

LOOP = """
import sys
from hydroflex.atomic import Terminated, exit_on_sigterm
exit_on_sigterm()
try:
    from hydroflex import System
    from hydroflex.components import Damper, Fixed, Force, Mass, Spring
    from hydroflex.components.control import PID
    from hydroflex.discrete import Controller, simulate_closed_loop
    s = System("msd")
    s.add(mass=Mass(m=10.0), force=Force(), spring=Spring(c=100.0), damper=Damper(d=20.0),
          ground=Fixed())
    s.connect(s.force.flange, s.mass.flange, s.spring.flange_b, s.damper.flange_b)
    s.connect(s.ground.flange, s.spring.flange_a, s.damper.flange_a)
    s.output("x", s.mass.s, "m", "position")
    c = Controller("pos", Ts=0.02)
    ref, x = c.input("ref", "m", default=0.0), c.input("x", "m")
    c.output("F", c.add("pid", PID(kp=200.0, ki=300.0, kd=20.0, Tf=0.01, lo=-60.0, hi=60.0),
                        ref - x), "N")
    ds = simulate_closed_loop(s, c, t_end=2.0, dt=1e-3, connect={"F": "force.f.u"},
                              measure={"x": "x"},
                              inputs={"ref": {"t": [0.0, 0.2], "v": [0.0, 0.1], "hold": True}},
                              rtol=1e-10, atol=1e-10, engine="native")
    print(ds.attrs["engine"], repr(float(ds["x"].values[-1])))
except KeyboardInterrupt as err:
    sys.exit(143 if isinstance(err, Terminated) else 130)
"""
# the loop's end position: both engines agree to 3e-10 m at rtol = atol = 1e-10 (measured);
# a rebuilt library is the same code, so 1e-8 m leaves a margin of 30
X_TOL = 1e-8


def _env(cache, tmp, **extra):
    return {**os.environ, "HYDROFLEX_CACHE": str(cache), "TMPDIR": str(tmp), **extra}


def _run(cmd, cache, tmp):
    tmp.mkdir(exist_ok=True)
    return subprocess.run(cmd, env=_env(cache, tmp), capture_output=True, text=True, timeout=900)


def simulate_rig(cache, tmp, out):
    return _run([sys.executable, "-m", "hydroflex.cli", "simulate", "rig", "--t-end", "2",
                 "--out", str(out)], cache, tmp)


def run_loop(cache, tmp):
    return _run([sys.executable, "-c", LOOP], cache, tmp)


def loop_x(run):
    assert run.returncode == 0, run.stderr
    engine, x = run.stdout.split()
    assert engine == "native"
    return float(x)


def cache_lines(stderr):
    """The lines of a run's stderr that speak of the cache (warnings, notices)."""
    return [line for line in stderr.splitlines() if "cache" in line.lower()]


def entry_verifies(path):
    want = Path(str(path) + ".sha256").read_text().split()[0]
    return hashlib.sha256(Path(path).read_bytes()).hexdigest() == want


def leftovers(tmpdir, *folders):
    """Temporary files and directories: everything in the run's private ``tmpdir``, and in
    ``folders`` (output, cache) the names the writers give them (``.*.tmp*``, ``tmp*``,
    ``hydroflex_*``, ``.probe-*``)."""
    found = list(Path(tmpdir).rglob("*"))
    for folder in folders:
        found += [p for p in Path(folder).rglob("*")
                  if p.name.startswith(("tmp", "hydroflex_", ".probe-"))
                  or (p.name.startswith(".") and ".tmp" in p.name)]
    return found


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    """A cache holding the rig's compiled model and (where available) the native loop's
    libraries, and the clean runs' results."""
    root = tmp_path_factory.mktemp("warm")
    cache, tmp = root / "cache", root / "tmp"
    rig = simulate_rig(cache, tmp, root / "rig.csv")
    assert rig.returncode == 0, rig.stderr
    x = loop_x(run_loop(cache, tmp)) if NATIVE else None
    return {"cache": cache, "csv": (root / "rig.csv").read_text(), "x": x}


def _copy(warm, tmp_path):
    cache = tmp_path / "cache"
    shutil.copytree(warm["cache"], cache)
    return cache


def _rig_entry(cache):
    (entry,) = (cache / "models").glob("rig-auto-*.pkl")
    return entry


def _assert_rebuilt_rig(warm, cache, tmp_path, why):
    out = tmp_path / "again.csv"
    run = simulate_rig(cache, tmp_path / "tmp", out)
    assert run.returncode == 0, run.stderr
    lines = cache_lines(run.stderr)
    assert len(lines) == 1 and "damaged" in lines[0] and why in lines[0], run.stderr
    assert out.read_text() == warm["csv"]              # the same result as from a clean cache
    entry = _rig_entry(cache)
    assert entry_verifies(entry)                       # rebuilt with its hash
    assert list(entry.parent.glob(entry.name + ".bad-*"))   # the damaged one set aside
    again = simulate_rig(cache, tmp_path / "tmp", out)  # and trusted from then on
    assert again.returncode == 0 and not cache_lines(again.stderr), again.stderr


@pytest.mark.parametrize("where", [0.5, pytest.param(0.02, marks=pytest.mark.slow),
                                   pytest.param(0.97, marks=pytest.mark.slow)])
def test_a_flipped_byte_in_a_cached_model_is_set_aside_and_rebuilt(warm, tmp_path, where):
    """Before: 4 of 85 random flips segfaulted CasADi's unpickling, another gave 'Wrong number
    or type of arguments for function SX_name', for every later run. Now the hash is checked
    before anything is unpickled."""
    cache = _copy(warm, tmp_path)
    entry = _rig_entry(cache)
    data = bytearray(entry.read_bytes())
    data[int(where * (len(data) - 1))] ^= 0xFF
    entry.write_bytes(bytes(data))
    _assert_rebuilt_rig(warm, cache, tmp_path, "does not match")


def test_a_missing_or_wrong_hash_sets_the_model_entry_aside(warm, tmp_path):
    cache = _copy(warm, tmp_path)
    Path(str(_rig_entry(cache)) + ".sha256").unlink()
    _assert_rebuilt_rig(warm, cache, tmp_path, "missing")
    Path(str(_rig_entry(cache)) + ".sha256").write_text("0" * 64 + "\n")
    _assert_rebuilt_rig(warm, cache, tmp_path, "does not match")


def test_a_verified_model_entry_that_does_not_load_is_set_aside(warm, tmp_path):
    """An entry whose hash matches but whose content is not a compiled model (another
    hydroflex's, or a pickle of something else): set aside and rebuilt, not trusted."""
    cache = _copy(warm, tmp_path)
    entry = _rig_entry(cache)
    junk = b"not a pickle at all"
    entry.write_bytes(junk)
    Path(str(entry) + ".sha256").write_text(hashlib.sha256(junk).hexdigest() + "\n")
    _assert_rebuilt_rig(warm, cache, tmp_path, "does not load")


@needs_native
def test_damaged_native_libraries_are_set_aside_and_rebuilt(warm, tmp_path):
    """Before: a truncated closed_loop-*.so gave 'Bus error' and an empty plant_*.so 'file too
    short' on every run. Here: the driver truncated, the plant empty, the loop library without
    its hash, all at once; then a library whose hash matches but that dlopen refuses."""
    cache = _copy(warm, tmp_path)
    native = cache / "native"
    drivers = [p for p in native.glob("closed_loop-*.so")
               if p.with_suffix(".selftest-ok").exists()]
    (driver,) = drivers
    (plant,) = native.glob("plant_msd-*.so")
    (loop,) = native.glob("loop_msd_pos-*.so")
    with open(driver, "r+b") as f:
        f.truncate(driver.stat().st_size // 2)
    plant.write_bytes(b"")
    Path(str(loop) + ".sha256").unlink()
    run = run_loop(cache, tmp_path / "tmp")
    assert abs(loop_x(run) - warm["x"]) < X_TOL
    lines = cache_lines(run.stderr)
    for lib, why in ((driver, "does not match"), (plant, "does not match"), (loop, "missing")):
        assert any(lib.name in line and why in line for line in lines), run.stderr
        assert entry_verifies(lib), lib.name
    # a library with a matching hash that is not a shared object: dlopen fails, rebuilt
    junk = b"\x7fELF but not really"
    plant.write_bytes(junk)
    Path(str(plant) + ".sha256").write_text(hashlib.sha256(junk).hexdigest() + "\n")
    run = run_loop(cache, tmp_path / "tmp")
    assert abs(loop_x(run) - warm["x"]) < X_TOL
    assert any(plant.name in line and "does not load" in line
               for line in cache_lines(run.stderr)), run.stderr
    assert entry_verifies(plant)
    assert not leftovers(tmp_path / "tmp")


@contextlib.contextmanager
def tmpfs(path, options):
    """A tmpfs mounted at ``path`` with ``options`` (skip where this process may not mount)."""
    path.mkdir()
    try:
        got = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                             capture_output=True, text=True)
    except OSError as err:
        got = subprocess.CompletedProcess([], 1, "", str(err))
    if got.returncode:
        pytest.skip(f"cannot mount a tmpfs ({options}) here: {got.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], capture_output=True)


KINDS = ["a regular file", pytest.param("read-only", marks=pytest.mark.slow),
         pytest.param("full", marks=pytest.mark.slow)]


@contextlib.contextmanager
def unusable_cache(kind, tmp_path):
    if kind == "a regular file":
        cache = tmp_path / "cache-file"
        cache.write_text("not a directory\n")
        yield cache
        assert cache.read_text() == "not a directory\n"
    elif kind == "read-only":
        if os.geteuid() == 0:                     # root ignores permission bits
            with tmpfs(tmp_path / "ro", "ro,size=1m") as cache:
                yield cache
        else:
            cache = tmp_path / "ro"
            cache.mkdir(mode=0o555)
            yield cache
    else:                                         # a full file system
        with tmpfs(tmp_path / "full", "size=64k") as cache:
            with contextlib.suppress(OSError), open(cache / "filler", "wb", buffering=0) as f:
                while True:
                    f.write(b"\0" * 4096)
            yield cache



@pytest.mark.parametrize("kind", KINDS)
def test_an_unusable_cache_means_compiling_in_memory(warm, tmp_path, kind):
    """Before: the rig ran (with a warning), but see the native case below."""
    with unusable_cache(kind, tmp_path) as cache:
        out = tmp_path / "rig.csv"
        run = simulate_rig(cache, tmp_path / "tmp", out)
        assert run.returncode == 0, run.stderr
        assert len(cache_lines(run.stderr)) <= 1, run.stderr
        assert out.read_text() == warm["csv"]
    assert not leftovers(tmp_path / "tmp")


@needs_native
@pytest.mark.parametrize("kind", KINDS)
def test_an_unusable_cache_means_building_the_native_engine_privately(warm, tmp_path, kind):
    """Before: closed-loop runs and scenario sweeps failed with '[Errno 20] Not a directory:
    .../native' (or Read-only file system, No space left on device). Now the libraries are
    built in a private temporary directory, loaded from there and removed."""
    with unusable_cache(kind, tmp_path) as cache:
        run = run_loop(cache, tmp_path / "tmp")
        assert abs(loop_x(run) - warm["x"]) < X_TOL
        assert len(cache_lines(run.stderr)) <= 1, run.stderr
    assert not leftovers(tmp_path / "tmp")


def _signal_when(cmd, env, pattern_root, pattern, sig):
    """Start ``cmd``, wait for a file matching ``pattern`` under ``pattern_root`` (the temporary
    file being made), send ``sig``; return the process's exit code and stderr."""
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    seen = []
    while proc.poll() is None and not seen:
        seen = list(Path(pattern_root).glob(pattern))
        time.sleep(0.002)
    if not seen:
        proc.communicate()
        pytest.fail(f"the run ended (exit {proc.returncode}) before {pattern} appeared")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=900)
    return proc.returncode, err


EXIT = {signal.SIGTERM: 143, signal.SIGINT: 130}
SIGNALS = [signal.SIGTERM, pytest.param(signal.SIGINT, marks=pytest.mark.slow)]


@needs_native
@pytest.mark.parametrize("sig", SIGNALS, ids=["SIGTERM", "SIGINT"])
def test_a_signal_mid_native_build_leaves_no_temporary_files(tmp_path, sig):
    """Before: SIGTERM left tmp*/hf_plant.c in the native cache (and gcc's cc*.s in TMPDIR)."""
    cache, tmp = tmp_path / "cache", tmp_path / "tmp"
    tmp.mkdir()
    rc, err = _signal_when([sys.executable, "-c", LOOP], _env(cache, tmp), tmp,
                           "hydroflex_native_*/*.c", sig)
    assert rc == EXIT[sig], err
    assert not leftovers(tmp, cache), err


@pytest.mark.parametrize("sig", SIGNALS, ids=["SIGTERM", "SIGINT"])
def test_a_signal_mid_export_leaves_no_temporary_files(tmp_path, sig):
    """Before: SIGTERM left a hydroflex_fmu_* build directory (4 MB for a loader) in TMPDIR."""
    cache, tmp, out = tmp_path / "cache", tmp_path / "tmp", tmp_path / "out"
    tmp.mkdir()
    rc, err = _signal_when([sys.executable, "-m", "hydroflex.cli", "export", "rig", "--fmi", "2",
                            "--kind", "cs", "--out", str(out / "rig.fmu")], _env(cache, tmp), tmp,
                           "hydroflex_fmu_*/sources/*.c", sig)
    assert rc == EXIT[sig], err
    assert not leftovers(tmp, out), err
    assert not (out / "rig.fmu").exists()


@pytest.mark.slow
@needs_native
@pytest.mark.parametrize("sig", SIGNALS, ids=["SIGTERM", "SIGINT"])
def test_a_signal_mid_demo_leaves_no_temporary_files(tmp_path, sig):
    """Before: SIGTERM while the demo wrote a figure left its .*.tmp.png in the output
    directory. The signal is sent while the first figure is being written."""
    cache, tmp, out = tmp_path / "cache", tmp_path / "tmp", tmp_path / "out"
    tmp.mkdir()
    rc, err = _signal_when([sys.executable, "-m", "hydroflex.cli", "demo", "--out", str(out)],
                           _env(cache, tmp), out, ".*.tmp.png", sig)
    assert rc == EXIT[sig], err
    assert not leftovers(tmp, out), err
    assert not list(out.glob("*.png"))            # the figure was never completed


def test_every_flipped_byte_is_caught_by_the_hash_before_unpickling(warm, tmp_path):
    """Many flips, one process each would be slow: here in-process, the check alone. Every
    single flipped byte changes the sha256 (a collision is out of reach), so no flip is
    unpickled: read_verified returns None and sets the entry aside each time."""
    import warnings

    from hydroflex.cachedir import CacheWarning, read_verified
    entry = _rig_entry(warm["cache"])
    pristine = entry.read_bytes()
    digest = Path(str(entry) + ".sha256").read_text()
    work = tmp_path / entry.name
    for k in np.linspace(0, len(pristine) - 1, 64).astype(int):
        data = bytearray(pristine)
        data[k] ^= 0x01
        work.write_bytes(bytes(data))
        Path(str(work) + ".sha256").write_text(digest)
        with pytest.warns(CacheWarning, match="does not match"):
            assert read_verified(work) is None
        assert not work.exists()
    work.write_bytes(pristine)
    Path(str(work) + ".sha256").write_text(digest)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_verified(work) == pristine
