"""Faults an importer can make with an exported FMU (issue 14 item 11): an instance freed twice or
used after fmi2FreeInstance / fmi3FreeInstance, FMU states freed twice, and crafted serialized
states. The standard leaves the first two undefined; the FMU refuses them with fmiError instead of
crashing the importer (a registry of live instances and states, looked up on entry of every FMI
function), and it refuses a serialized state that cannot be one of its own states, after which the
instance works as before.

The use-after-free calls run in a subprocess: on a build without the registry they end in a
signal (glibc aborts on the double free), which must show as a failed test, not a dead pytest.
"""
import json
import math
import struct
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from fmu_instance import Logged

from hydroflex.fmi.export import export_fmu
from hydroflex.fmi.spec import ExportSpec, VariableInfo as V

VERSIONS = ["2.0", "3.0"]
HEADER = 10          # doubles before the states in a serialized state (hf_core.h: HF_D_HEADER)


def msd_spec():
    """Mass-spring-damper driven by a force input: 2 states, 1 input, 3 parameters (min > 0)."""
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 3)
    m, k, d = ca.vertsplit(p)
    return ExportSpec(
        "msd", t, x, ca.SX(0, 1), u, p, ca.vertcat(x[1], (u - k * x[0] - d * x[1]) / m), ca.SX(0, 1), x[0],
        states=[V("mass.x", "m", "position", 0.01, 0.01), V("mass.v", "m/s", "velocity", 0.0, 0.1)],
        algebraics=[], inputs=[V("force.f", "N", "applied force", 0.0, 100.0, -1e4, 1e4)],
        parameters=[V("mass.m", "kg", "mass", 10.0, 10.0, 1e-3), V("spring.k", "N/m", "stiffness", 1e4, 1e4, 0.0),
                    V("damper.d", "N.s/m", "damping", 50.0, 50.0, 0.0)],
        outputs=[V("sensor.x", "m", "position", nominal=0.01)], stop_time=0.1, step_size=1e-3)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    root = tmp_path_factory.mktemp("faults")
    return {v: export_fmu(msd_spec(), root / f"msd{v[0]}.fmu", v, "both") for v in VERSIONS}


# The script run in the subprocess: every call after a free through fmpy's raw ctypes functions
# (fmpy's freeInstance() would also unload the library), its status recorded; the log must not
# grow after the free (a freed instance has no logger to call).
SCRIPT = r"""
import ctypes, json, sys
sys.path.insert(0, sys.argv[3])
from fmpy.fmi1 import FMICallException
from fmu_instance import Logged

path, version = sys.argv[1], sys.argv[2]
v3 = version == "3.0"
out = {}

def status(name, call, *args):
    try:
        call(*args)
        out[name] = 0
    except FMICallException as e:
        out[name] = int(e.status)

for kind in ("me", "cs"):
    a = Logged(path, version, kind)
    f, c = a.fmu, a.c
    S = "FMUState" if v3 else "FMUstate"
    # an FMU state freed twice, and used after its free
    st = f.getFMUState() if v3 else f.getFMUstate()
    stale = type(st)(st.value)
    status(kind + " free state", getattr(f, f"fmi{version[0]}Free{S}"), c, ctypes.byref(st))
    n_log = len(a.log)
    status(kind + " free state again", getattr(f, f"fmi{version[0]}Free{S}"), c, ctypes.byref(stale))
    status(kind + " set freed state", getattr(f, f"fmi{version[0]}Set{S}"), c, stale)
    out[kind + " state messages"] = a.log[n_log:]
    # the instance is unharmed by that
    if kind == "cs":
        status(kind + " step after state misuse", f.doStep, 0.0, 1e-3)
    a.log.clear()
    vr = (ctypes.c_uint32 * 1)(a.vr["sensor.x"])
    val = (ctypes.c_double * 1)(0.5)
    free = f.fmi3FreeInstance if v3 else f.fmi2FreeInstance
    free(c)
    free(c)                                     # freed twice
    out[kind + " freed twice"] = "returned"
    calls = {"get": (f.fmi3GetFloat64, c, vr, 1, val, 1) if v3 else (f.fmi2GetReal, c, vr, 1, val),
             "set": (f.fmi3SetFloat64, c, vr, 1, val, 1) if v3 else (f.fmi2SetReal, c, vr, 1, val),
             "reset": (f.fmi3Reset if v3 else f.fmi2Reset, c),
             "terminate": (f.fmi3Terminate if v3 else f.fmi2Terminate, c),
             "debug logging": (f.fmi3SetDebugLogging if v3 else f.fmi2SetDebugLogging, c, True, 0, None),
             "get state": (getattr(f, f"fmi{version[0]}Get{S}"), c, ctypes.byref(type(st)()))}
    if kind == "cs":
        calls["doStep"] = (f.fmi3DoStep, c, 0.0, 1e-3, True, None, None, None, None) if v3 else \
                          (f.fmi2DoStep, c, 0.0, 1e-3, True)
    else:
        calls["derivatives"] = (f.fmi3GetContinuousStateDerivatives if v3 else f.fmi2GetDerivatives, c, val, 2)
    for name, (call, *args) in calls.items():
        status(f"{kind} {name} after free", call, *args)
    # a pointer that was never an instance
    status(kind + " foreign pointer", f.fmi3GetFloat64 if v3 else f.fmi2GetReal, ctypes.c_void_p(4096), vr, 1, val,
           *([1] if v3 else []))
    out[kind + " log once freed"] = a.log
print(json.dumps(out))
"""


@pytest.mark.parametrize("version", VERSIONS)
def test_double_free_and_use_after_free_are_refused_without_crash(fmus, version, tmp_path):
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(fmus[version]), version, str(Path(__file__).parent)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"the importer died (return code {proc.returncode}):\n{proc.stderr[-2000:]}"
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    for kind in ("me", "cs"):
        assert out[f"{kind} free state"] == 0
        assert out[f"{kind} free state again"] == 3 and out[f"{kind} set freed state"] == 3
        assert len(out[f"{kind} state messages"]) == 2
        assert all("not a live FMU state" in m for m in out[f"{kind} state messages"])
        assert out[f"{kind} freed twice"] == "returned"
        after = {k: v for k, v in out.items() if k.startswith(kind) and k.endswith("after free")}
        assert len(after) == 7 and set(after.values()) == {3}, after
        assert out[f"{kind} foreign pointer"] == 3
        assert out[f"{kind} log once freed"] == []
    assert out["cs step after state misuse"] == 0


def _corrupt(blob, index, value):
    """blob with the double at position ``index`` of the dynamic part replaced by value."""
    off = 16 + 8 * index
    return blob[:off] + struct.pack("<d", value) + blob[off + 8:]


@pytest.mark.parametrize("version", VERSIONS)
def test_crafted_serialized_states_are_refused_and_the_instance_stays_usable(fmus, version):
    path, names, h = fmus[version], ("sensor.x",), 1e-3
    a = Logged(path, version, "cs", start=False)
    a.start(**{"force.f": 100.0})
    a.run(0.0, 20, h, names)
    deserialize = a.fmu.deserializeFMUState if a.v3 else a.fmu.deSerializeFMUstate
    blob = a.fmu.serializeFMUState(a.fmu.getFMUState()) if a.v3 else a.fmu.serializeFMUstate(a.fmu.getFMUstate())
    nx, nz, nu = 2, 0, 1
    p0 = HEADER + nx + nz + nu                     # first parameter (mass.m, min 1e-3)
    crafted = {
        "mode nan": (_corrupt(blob, 0, math.nan), "mode nan"),
        "mode of two states": (_corrupt(blob, 0, 3.0), "mode 3"),
        "mode beyond the state machine": (_corrupt(blob, 0, 2.0 ** 20), "mode 1.04858e+06"),
        "time nan": (_corrupt(blob, 1, math.nan), "time nan"),
        "tolerance 0": (_corrupt(blob, 2, 0.0), "tolerance 0"),
        "step size -1": (_corrupt(blob, 3, -1.0), "step size -1"),
        "samples 0.5": (_corrupt(blob, 7, 0.5), "samples taken 0.5"),
        "state inf": (_corrupt(blob, HEADER, math.inf), "value 0 of the state is inf"),
        "parameter below its minimum": (_corrupt(blob, p0, -1.0), "mass.m = -1 is outside its bounds"),
        "truncated": (blob[:-8], f"{len(blob) - 8} bytes are not a serialized state"),
        "extended": (blob + bytes(8), f"{len(blob) + 8} bytes are not a serialized state"),
        "wrong magic": (b"XXXXXXXX" + blob[8:], "wrong magic word"),
        "another FMU's": (blob[:8] + bytes([blob[8] ^ 1]) + blob[9:], "made by another FMU"),
        "empty": (b"", "0 bytes"),
    }
    for what, (bad, expect) in crafted.items():
        a.fails(deserialize, bad, expect=expect)
    # the instance is usable: it continues, resets and simulates exactly like a fresh instance
    a.run(0.02, 5, h, names)
    a.fmu.reset()
    a.start(**{"force.f": 100.0})
    b = Logged(path, version, "cs", start=False)
    b.start(**{"force.f": 100.0})
    assert np.array_equal(a.run(0.0, 50, h, names), b.run(0.0, 50, h, names))
    # and the genuine state still restores
    state = deserialize(blob)
    a.fmu.setFMUState(state) if a.v3 else a.fmu.setFMUstate(state)
    first = a.run(0.02, 10, h, names)
    a.fmu.setFMUState(state) if a.v3 else a.fmu.setFMUstate(state)
    assert np.array_equal(a.run(0.02, 10, h, names), first)
    assert len(a.log) == len(crafted) and b.log == []
    a.free()
    b.free()
