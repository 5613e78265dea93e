"""The BDF Co-Simulation FMU's binary is self-contained (issue 30, items 1 and 2): SUNDIALS and
SuiteSparse linked statically into it with hidden symbols (hydroflex/fmi/static_libs.py), so an
importer that already holds another SUNDIALS in its global namespace (Debian's libsundials 6,
loaded RTLD_GLOBAL, as fmusim and other FMI tools link it) runs it exactly as a clean process
does; it exports only the FMI functions and needs nothing but libc and libm.

Before (SUNDIALS 7 shared libraries of the pybammsolvers wheel shipped beside the binary, found
through the rpath $ORIGIN) the two clash tests failed on the rig FMU: under fmpy "At t = 0, the
linear solver setup failed unrecoverably" (FMI 3; FMI 2 aborted with "double free or corruption"
when only libsundials_cvode.so.6 and libsundials_idas.so.5 were loaded), and the C driver with
libsundials_cvode.so.6 preloaded died of a segmentation fault (exit 139), the issue's crash.
"""
import ctypes.util
import os
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from prerequisites import require
from fmpy import read_model_description

from test_fmi_export import SPECS

from hydroflex.fmi import static_libs
from hydroflex.fmi.export import C_DIR, bdf_libraries, export_fmu

ROOT = C_DIR.parents[2]
PLATFORM = {"2.0": "linux64", "3.0": "x86_64-linux"}
# Debian's SUNDIALS (libsundials-dev): the host libraries an importer may already hold
HOST_SUNDIALS = ("sundials_cvode", "sundials_idas", "sundials_nvecserial", "sundials_sunmatrixsparse",
                 "sundials_sunlinsolklu")


def _bdf_available():
    try:
        bdf_libraries()
        return True
    except RuntimeError:
        return False


def _host_sundials() -> list[str]:
    """The .so names of the system's SUNDIALS (e.g. libsundials_idas.so.5), found by ldconfig."""
    return [n for n in (ctypes.util.find_library(name) for name in HOST_SUNDIALS) if n]


def _need(what, present):
    """Skip where a tool is absent outside CI; in CI (CI=true) a missing tool fails."""
    require(present, f"{what} is not available here")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    _need("the static SUNDIALS/KLU build of the BDF solver", _bdf_available())
    root, cache = tmp_path_factory.mktemp("static"), {}

    def get(version):
        if version not in cache:
            path = export_fmu(SPECS["rig"](), root / f"rig{version[0]}.fmu", version, "cs", cs_solver="bdf")
            folder = root / f"rig{version[0]}"
            zipfile.ZipFile(path).extractall(folder)
            cache[version] = (path, folder)
        return cache[version]
    return get


CHILD = r"""
import ctypes, sys
import numpy as np
host = sys.argv[3:]
for name in host:                      # the importer's own SUNDIALS, global, before the FMU
    ctypes.CDLL(name, mode=ctypes.RTLD_GLOBAL)
from fmpy import simulate_fmu
res = simulate_fmu(sys.argv[1], fmi_type="CoSimulation", step_size=1e-3, output_interval=1e-3, stop_time=0.5)
maps = {line.split()[-1] for line in open("/proc/self/maps") if "libsundials" in line}
print("HOST", len(maps))
np.save(sys.argv[2], np.array([res[n] for n in res.dtype.names]))
"""


def _child(folder, out, host):
    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "LD_PRELOAD")}
    return subprocess.run([sys.executable, "-c", CHILD, str(folder), str(out), *host], capture_output=True,
                          text=True, env=env, timeout=600)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_bdf_fmu_beside_the_hosts_sundials_runs_bit_for_bit_as_alone(fmus, version, tmp_path):
    """fmpy in a fresh process that has loaded Debian's SUNDIALS 6 RTLD_GLOBAL first (the
    issue's fmusim segfault in SUNLinSolGetType) gives exactly the clean process's result."""
    host = _host_sundials()
    _need("Debian's SUNDIALS (apt-get install libsundials-dev)", len(host) == len(HOST_SUNDIALS))
    _, folder = fmus(version)
    clean, mixed = _child(folder, tmp_path / "clean.npy", []), _child(folder, tmp_path / "mixed.npy", host)
    assert clean.returncode == 0, clean.stderr[-2000:]
    assert mixed.returncode == 0, f"exit {mixed.returncode} with the host's SUNDIALS loaded: {mixed.stderr[-2000:]}"
    assert "HOST 0" in clean.stdout and "HOST 0" not in mixed.stdout   # the host's libraries were there
    a, b = np.load(tmp_path / "clean.npy"), np.load(tmp_path / "mixed.npy")
    assert a.shape[1] == 501 and np.ptp(a[1:], axis=1).max() > 0      # a real run, something moved
    assert np.array_equal(a, b)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_c_driver_beside_the_hosts_sundials_gives_the_clean_result(fmus, version, tmp_path):
    """The project's C driver (fmus/tools/fmu_driver.c: CS steps, an FMU state snapshot
    restored, a directional derivative, two instances) with Debian's SUNDIALS preloaded into
    the process's global namespace prints exactly what it prints without."""
    host = _host_sundials()
    _need("Debian's SUNDIALS (apt-get install libsundials-dev)", len(host) == len(HOST_SUNDIALS))
    _need("gcc", shutil.which("gcc"))
    path, folder = fmus(version)
    driver = tmp_path / "fmu_driver"
    subprocess.run(["gcc", "-I", str(C_DIR), str(ROOT / "fmus" / "tools" / "fmu_driver.c"), "-o", str(driver),
                    "-ldl"], check=True)
    md = read_model_description(path)
    token = md.guid if version == "2.0" else md.instantiationToken
    so = folder / "binaries" / PLATFORM[version] / "rig.so"
    cmd = [str(driver), str(so), version[0], "cs", token, str(len(md.modelVariables)),
           str(md.numberOfContinuousStates), "1e-3", "300"]
    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "LD_PRELOAD")}
    clean = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    mixed = subprocess.run(cmd, capture_output=True, text=True, env=dict(env, LD_PRELOAD=" ".join(host)),
                           timeout=600)
    assert clean.returncode == 0, clean.stderr[-2000:]
    assert mixed.returncode == 0, f"exit {mixed.returncode} with the host's SUNDIALS preloaded: {mixed.stderr[-2000:]}"
    assert clean.stdout.startswith("t = ") and mixed.stdout == clean.stdout


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_binary_exports_fmi_functions_only_and_needs_libc_and_libm_only(fmus, version):
    """nm -D: the defined dynamic symbols are the FMI functions (fmi2*/fmi3*) alone, none of
    SUNDIALS, KLU or the model; ldd: libc, libm, the loader and the vDSO, nothing else (no
    libgomp, no libsundials, no libpthread/libdl); the FMU ships no other binary."""
    _need("nm and ldd (binutils, libc-bin)", shutil.which("nm") and shutil.which("ldd"))
    path, folder = fmus(version)
    binaries = [n for n in zipfile.ZipFile(path).namelist() if n.startswith("binaries/")]
    assert binaries == [f"binaries/{PLATFORM[version]}/rig.so"]
    so = folder / "binaries" / PLATFORM[version] / "rig.so"
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if line.strip()}
    prefix = f"fmi{version[0]}"
    assert f"{prefix}DoStep" in exported and all(s.startswith(prefix) for s in exported), sorted(exported)[:20]
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(so)], capture_output=True, text=True,
                               check=True).stdout
    assert not any(w in undefined for w in ("SUN", "IDA", "klu_", "N_V", "omp_", "GOMP")), undefined
    ldd = subprocess.run(["ldd", str(so)], capture_output=True, text=True, check=True).stdout
    names = {line.split()[0] for line in ldd.splitlines() if line.strip()}
    allowed = ("linux-vdso.so", "libc.so", "libm.so", "ld-linux-x86-64.so", "/lib64/ld-linux-x86-64.so")
    assert names and all(os.path.basename(n).startswith(allowed) for n in names), ldd


def test_cached_archives_are_checked_before_use(fmus, tmp_path, monkeypatch):
    """A copy of the built cache is used as it is (no make, no cmake needed); one byte changed
    in an archive fails its SHA-256 check and sends the call to rebuild (here refused: no make)."""
    libs = bdf_libraries().libs
    sources = libs.root.parent / "sources"
    cache = tmp_path / "cache"
    shutil.copytree(libs.root, cache / "static-libs" / libs.root.name)
    monkeypatch.setenv("HYDROFLEX_CACHE", str(cache))
    real_which = static_libs.shutil.which
    monkeypatch.setattr(static_libs.shutil, "which", lambda n: None if n in ("make", "cmake") else real_which(n))
    got = static_libs.build_static_libs(libs.cc, index_bits=libs.index_bits, sources=sources)
    assert got.root == cache / "static-libs" / libs.root.name and got.archives[0].is_file()
    klu = got.root / "lib" / "libklu.a"
    data = bytearray(klu.read_bytes())
    data[len(data) // 2] ^= 0xFF
    klu.write_bytes(bytes(data))
    with pytest.raises(static_libs.StaticBuildError, match=r"^static SUNDIALS/KLU build: make 'make' not found"):
        static_libs.build_static_libs(libs.cc, index_bits=libs.index_bits, sources=sources)
    assert not got.root.exists()            # the damaged folder is gone, not used


def test_missing_sources_and_tools_give_one_line_errors(tmp_path, monkeypatch):
    """No sources and no apt-get, or no C compiler: StaticBuildError, one line naming the cause."""
    monkeypatch.setenv("HYDROFLEX_CACHE", str(tmp_path))
    real_which = static_libs.shutil.which
    monkeypatch.setattr(static_libs.shutil, "which", lambda n: None if n == "apt-get" else real_which(n))
    _need("gcc", real_which("gcc"))
    with pytest.raises(static_libs.StaticBuildError, match="no sources in .* and no apt-get") as err:
        static_libs.build_static_libs("gcc", sources=tmp_path / "none")
    assert "\n" not in str(err.value)
    with pytest.raises(static_libs.StaticBuildError, match="cc 'no-such-gcc' not found"):
        static_libs.build_static_libs("no-such-gcc")
    with pytest.raises(ValueError, match="index_bits must be 32 or 64"):
        static_libs.build_static_libs("gcc", index_bits=16)
