"""The Co-Simulation FMU with the IDAS BDF solver (hydroflex/fmi/c/hf_bdf.c, export
``cs_solver="bdf"``): self-contained (SUNDIALS and KLU linked statically into its one binary;
the clash with a host's SUNDIALS and the exported symbols: test_fmi_static.py), its history kept across communication points and restarted where the state is reset,
exact rollbacks and resets, against the independent scipy references of test_fmi_export (the
CS comparisons of every test model with both solvers are test_fmi_export's
test_co_simulation_matches_reference; its valgrind test runs both too).
"""
import os
import subprocess
import sys
import tarfile
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

from fmu_instance import Logged
from test_fmi_export import SPECS, deviation, rig_reference

from hydroflex.fmi.export import LIBRARY_LICENSES, bdf_libraries, export_fmu
from hydroflex.fmi.static_libs import LGPL_SOURCES


def _bdf_available():
    try:
        bdf_libraries()
        return True
    except RuntimeError:
        return False


pytestmark = pytest.mark.skipif(not _bdf_available(), reason="no static SUNDIALS/KLU build (cmake, Debian sources)")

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
def test_fmu_carries_its_solver_libraries_their_licenses_and_lgpl_sources(fmus, version, tmp_path):
    """One binary (SUNDIALS/KLU inside it), each linked library named in documentation/licenses/
    README.txt with its upstream license file there, and what LGPL-2.1 asks for KLU and BTF: their
    source (a real tarball of KLU's and BTF's C files) and the relinking commands, which are then
    run here against the same archives and give a binary that exports the FMI functions only."""
    path = fmus("dae", version)
    zf = zipfile.ZipFile(path)
    names = zf.namelist()
    assert [n for n in names if n.startswith("binaries/")] == [f"binaries/{PLATFORM[version]}/series.so"]
    assert {"sources/hf_bdf.c", "sources/sundials_api.h", "sources/hf_bdf_config.h", "sources/hf_exports.map",
            f"sources/thirdparty/{LGPL_SOURCES}"} <= set(names)
    licenses = {n.split("/")[-1] for n in names if n.startswith("documentation/licenses/")}
    readme = zf.read("documentation/licenses/README.txt").decode()
    for prefix, (_, spdx, files) in LIBRARY_LICENSES.items():
        assert prefix in readme and spdx in readme and set(files) <= licenses
    assert not any("gomp" in n.lower() or "GPL-3" in n for n in names)
    sundials = zf.read("documentation/licenses/SUNDIALS-LICENSE.txt").decode()
    assert "Lawrence Livermore National Security" in sundials and "BSD 3-Clause" in sundials
    assert "GNU LESSER GENERAL PUBLIC LICENSE" in zf.read("documentation/licenses/LGPL-2.1.txt").decode()
    assert "No licensing restrictions" in zf.read("documentation/licenses/SuiteSparse_config-notice.txt").decode()
    zf.extractall(tmp_path)
    with tarfile.open(tmp_path / "sources" / "thirdparty" / LGPL_SOURCES) as tf:
        members = tf.getnames()
    assert any(m.endswith("KLU/Source/klu_factor.c") for m in members)
    assert any(m.endswith("BTF/Source/btf_order.c") for m in members)
    # the relinking commands of README.txt, steps 2 and 3, against the archives of the export
    libs = bdf_libraries().libs
    steps = readme[readme.index("2. Compile"):readme.index("4. Put")].replace("\\\n", " ")
    commands = [line.strip() for line in steps.splitlines() if line.strip().startswith("$CC")]
    assert len(commands) >= 6
    env = dict(os.environ, CC="gcc", PREFIX=str(libs.root))
    for cmd in commands:
        subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=env, check=True)
    relinked = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / "series.so")], capture_output=True,
                              text=True, check=True).stdout
    assert {line.split()[-1] for line in relinked.splitlines()} == \
        {line.split()[-1] for line in subprocess.run(["nm", "-D", "--defined-only",
                                                       str(tmp_path / "binaries" / PLATFORM[version] / "series.so")],
                                                      capture_output=True, text=True, check=True).stdout.splitlines()}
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
    """The FMU directory alone: the model library needs the C library only (SUNDIALS and KLU are
    inside it: no libsundials or libklu is mapped into the process), and a fresh process without
    any library path runs it right."""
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
        assert os.path.basename(name).startswith(SYSTEM), (name, where)
    out = tmp_path / "res.npy"
    run = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "rig"), str(so), str(out)], env=env,
                         capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    mapped = next(line for line in run.stdout.splitlines() if line.startswith("MAPPED")).split()[1:]
    assert mapped == [], mapped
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
