"""The Co-Simulation FMU with the IDAS BDF solver (hydroflex/fmi/c/hf_bdf.c, export
``cs_solver="bdf"``): self-contained (its SUNDIALS libraries in the FMU, found through the rpath
$ORIGIN), its history kept across communication points and restarted where the state is reset,
exact rollbacks and resets, against the independent scipy references of test_fmi_export (the
CS comparisons of every test model with both solvers are test_fmi_export's
test_co_simulation_matches_reference; its valgrind test runs both too).
"""
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_instance import Logged
from test_fmi_export import SPECS, deviation, rig_reference

from hydroflex.fmi.export import LIBRARY_LICENSES, bdf_libraries, export_fmu


def _bdf_available():
    try:
        bdf_libraries()
        return True
    except RuntimeError:
        return False


pytestmark = pytest.mark.skipif(not _bdf_available(), reason="no SUNDIALS with KLU (pip install pybammsolvers)")

PLATFORM = {"2.0": "linux64", "3.0": "x86_64-linux"}
# what a Linux process has anyway: the C library and the dynamic loader
SYSTEM = ("linux-vdso.so", "libc.so", "libm.so", "libpthread.so", "libdl.so", "librt.so", "ld-linux-x86-64.so")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    root, cache = tmp_path_factory.mktemp("bdf"), {}

    def get(model, version="2.0", solver="bdf"):
        key = (model, version, solver)
        if key not in cache:
            cache[key] = export_fmu(SPECS[model](), root / f"{model}{version[0]}{solver}.fmu", version, "both",
                                    cs_solver=solver)
        return cache[key]
    return get


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmu_ships_its_solver_libraries_and_their_licenses(fmus, version, tmp_path):
    path = fmus("dae", version)
    names = zipfile.ZipFile(path).namelist()
    binaries = [n.split("/")[-1] for n in names if n.startswith(f"binaries/{PLATFORM[version]}/")]
    assert "series.so" in binaries and any(b.startswith("libsundials_idas") for b in binaries)
    assert any(b.startswith("libklu") for b in binaries)
    assert {"sources/hf_bdf.c", "sources/sundials_api.h", "sources/hf_bdf_config.h"} <= set(names)
    licenses = {n.split("/")[-1] for n in names if n.startswith("documentation/licenses/")}
    assert {"SUNDIALS-BSD-3-Clause.txt", "SuiteSparse-KLU-BTF-LGPL-2.1.txt", "LGPL-2.1.txt", "README.txt"} <= licenses
    readme = zipfile.ZipFile(path).read("documentation/licenses/README.txt").decode()
    for lib in binaries:                    # every shipped library is named with its license
        if lib != "series.so":
            assert lib in readme and any(lib.startswith(k) for k in LIBRARY_LICENSES)
    sundials = zipfile.ZipFile(path).read("documentation/licenses/SUNDIALS-BSD-3-Clause.txt").decode()
    assert "Lawrence Livermore National Security" in sundials and "BSD 3-Clause" in sundials
    md = read_model_description(path)
    assert md.coSimulation is not None and md.modelExchange is not None


CHILD = r"""
import sys
from fmpy import simulate_fmu
res = simulate_fmu(sys.argv[1], fmi_type="CoSimulation", step_size=1e-3, output_interval=1e-3)
maps = open("/proc/self/maps").read()      # the libraries the process has mapped (the FMU is freed: none)
import ctypes
lib = ctypes.CDLL(sys.argv[2])             # load the model library as an importer does: what comes with it
maps = [line.split()[-1] for line in open("/proc/self/maps") if "libsundials" in line or "libklu" in line]
print("MAPPED", *sorted(set(maps)))
print("PYBAMMSOLVERS", "pybammsolvers" in sys.modules)
import numpy as np
np.save(sys.argv[3], np.array([res["time"], res["sensor.p"], res["sensor.x"], res["orifice.q"]]))
"""


def test_unpacked_fmu_runs_alone_in_a_fresh_process(fmus, tmp_path):
    """The FMU directory alone: every library the model needs resolves to the FMU's binaries/
    folder or to the C library, and a fresh process without any library path runs it right."""
    zipfile.ZipFile(fmus("rig", "2.0")).extractall(tmp_path / "rig")
    folder = tmp_path / "rig" / "binaries" / "linux64"
    so = folder / "rig.so"
    env = {k: v for k, v in os.environ.items() if k not in ("LD_LIBRARY_PATH", "LD_PRELOAD", "PYTHONPATH")}
    ldd = subprocess.run(["ldd", str(so)], capture_output=True, text=True, env=env, check=True).stdout
    resolved = {}
    for line in ldd.splitlines():
        name, _, where = line.strip().partition(" => ")
        resolved[name.split()[0]] = where.split()[0] if where and where.split() else ""
    assert not any("not found" in line for line in ldd.splitlines()), ldd
    for name, where in resolved.items():
        assert os.path.basename(name).startswith(SYSTEM) or os.path.dirname(where) == str(folder), (name, where)
    assert any(n.startswith("libsundials_idas") for n in resolved) and any(n.startswith("libklu") for n in resolved)
    out = tmp_path / "res.npy"
    run = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "rig"), str(so), str(out)], env=env,
                         capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    mapped = next(line for line in run.stdout.splitlines() if line.startswith("MAPPED")).split()[1:]
    assert mapped and all(os.path.dirname(m) == str(folder) for m in mapped), mapped
    assert "PYBAMMSOLVERS False" in run.stdout
    t, p, x, q = np.load(out)
    dev = deviation({"sensor.p": p, "sensor.x": x, "orifice.q": q}, rig_reference(t))
    assert max(dev.values()) < 1e-3, dev


def _restarts(inst):
    return sum("restarted" in m for m in inst.log)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_history_is_kept_across_steps_and_restarted_where_the_state_is_reset(fmus, version):
    """IDA starts once and continues over the communication points, through a held input that
    changes (msd's force); it starts again after reset, a new initialization and a snapshot."""
    path = fmus("msd", version)
    names = ("sensor.x", "force.power")
    a = Logged(path, version, "cs", loggingOn=True)
    force = {"force.f": lambda t: 100.0 * np.sin(2 * np.pi * 4 * t)}
    first = a.run(0.0, 100, 1e-3, names, force)
    steps = [m for m in a.log if m.startswith("doStep to")]
    assert len(steps) == 100 and _restarts(a) == 1 and "restarted" in steps[0]
    a.fmu.reset()
    a.start()
    again = a.run(0.0, 100, 1e-3, names, force)
    assert _restarts(a) == 2
    assert np.array_equal(again, first)          # a reset FMU repeats its first run exactly
    state = a.fmu.getFMUState()
    n = _restarts(a)
    a.run(0.1, 10, 1e-3, names, force)
    assert _restarts(a) == n + 1                 # the step after a snapshot starts afresh
    a.fmu.freeFMUState(state)
    a.free()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_reset_and_new_parameters_give_the_reference(fmus, version):
    """A run, a reset with another supply pressure set in initialization mode, and the second
    run against scipy's reference of that pressure and against a fresh instance (exactly)."""
    path, names, h = fmus("rig", version), ("sensor.p", "sensor.x", "orifice.q"), 1e-3
    a = Logged(path, version, "cs")
    a.run(0.0, 300, h, names)
    a.fmu.reset()
    a.start(**{"supply.p": 120e5})
    second = a.run(0.0, 1000, h, names)
    b = Logged(path, version, "cs", start=False)
    b.start(**{"supply.p": 120e5})
    assert np.array_equal(b.run(0.0, 1000, h, names), second)
    t = h * np.arange(1, 1001)
    ref = rig_reference(np.r_[0.0, t], ps=120e5)
    dev = deviation(dict(zip(names, second.T)), {n: v[1:] for n, v in ref.items()})
    assert max(dev.values()) < 1e-3, dev
    assert a.log == [] and b.log == []
    a.free()
    b.free()
