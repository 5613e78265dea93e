"""FMU export (hydroflex.fmi.export): validation, cross-check against independent scipy references,
misuse, FMU state, independence of instances.

The models are ExportSpecs built by hand here (not by the compiler); the references integrate the
same equations written again in numpy with scipy's Radau (rtol 1e-9) or, for the linear model, its
exact zero-order-hold discretisation.
"""
import ctypes
import math
import shutil
import subprocess
import threading
import zipfile

import casadi as ca
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_instance import Logged
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq

from hydroflex.fmi.export import UNITS, bdf_libraries, export_fmu
from hydroflex.fmi.spec import ExportSpec, VariableInfo as V

# ----------------------------------------------------------------------------------- models

RIG = dict(B=1e9, A=2e-3, V0=1.5e-4, m=500.0, ps=100e5, Cd=0.7, A0=1e-5, rho=850.0, dpt=1e5, k=1e5, d=2000.0, g=9.81)
RIG_PARAMS = {"B": ("oil.B", "Pa", "bulk modulus"), "A": ("cylinder.A", "m^2", "piston area"),
              "V0": ("cylinder.V0", "m^3", "dead volume"), "m": ("load.m", "kg", "load mass"),
              "ps": ("supply.p", "Pa", "supply pressure"), "Cd": ("orifice.Cd", "1", "discharge coefficient"),
              "A0": ("orifice.A", "m^2", "orifice area"), "rho": ("oil.rho", "kg/m^3", "oil density"),
              "dpt": ("orifice.dp_t", "Pa", "laminar/turbulent transition pressure"),
              "k": ("spring.k", "N/m", "spring rate"), "d": ("damper.d", "N.s/m", "viscous damping"),
              "g": ("g", "m/s^2", "gravity")}
P0 = 500 * 9.81 / 2e-3  # [Pa] chamber pressure that holds the load at rest


def orifice(dp, Cd, A, rho, dpt):
    """q [m^3/s] = Cd A sqrt(2/rho) dp / (dp^2 + dpt^2)^(1/4), for casadi and numpy alike."""
    return Cd * A * (2 / rho) ** 0.5 * dp / (dp ** 2 + dpt ** 2) ** 0.25


def rig_spec():
    """(a) stiff rig: supply -> orifice -> chamber p -> piston x, v with spring and damper."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("p", len(RIG))
    B, A, V0, m, ps, Cd, A0, rho, dpt, k, d, g = ca.vertsplit(p)
    pc, pos, vel = ca.vertsplit(x)
    q = orifice(ps - pc, Cd, A0, rho, dpt)
    ode = ca.vertcat(B / (V0 + A * pos) * (q - A * vel), vel, (pc * A - m * g - k * (pos - 0.1) - d * vel) / m)
    params = [V(name, unit, doc, start=RIG[key], nominal=RIG[key], min=0.0)
              for key, (name, unit, doc) in RIG_PARAMS.items()]
    return ExportSpec(
        "rig", t, x, ca.SX(0, 1), ca.SX(0, 1), p, ode, ca.SX(0, 1), ca.vertcat(pc, pos, q),
        states=[V("cylinder.p", "Pa", "chamber pressure", P0, 1e7, 0.0), V("load.x", "m", "piston position", 0.1, 0.1),
                V("load.v", "m/s", "piston velocity", 0.0, 0.1)],
        algebraics=[], inputs=[], parameters=params,
        outputs=[V("sensor.p", "Pa", "measured chamber pressure", nominal=1e7),
                 V("sensor.x", "m", "measured piston position", nominal=0.1),
                 V("orifice.q", "m^3/s", "flow through the orifice", nominal=1e-3)],
        description="pressure-fed cylinder lifting a mass", stop_time=1.0, step_size=1e-3, tolerance=1e-6)


DAE = dict(ps=100e5, A1=1e-5, A2=0.5e-5, B=1e9, V=1e-3, kl=2e-11)


def dae_orifice(dp, A):
    return orifice(dp, 0.7, A, 850.0, 1e5)


def dae_spec():
    """(b) DAE: two orifices in series fill a leaking chamber; the node pressure between them is z."""
    t, x, z, p = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("z"), ca.SX.sym("p", len(DAE))
    ps, A1, A2, B, Vol, kl = ca.vertsplit(p)
    q2 = dae_orifice(z - x, A2)
    units = {"ps": "Pa", "A1": "m^2", "A2": "m^2", "B": "Pa", "V": "m^3", "kl": "m^3/s.Pa"}
    return ExportSpec(
        "series", t, x, z, ca.SX(0, 1), p, B / Vol * (q2 - kl * x), dae_orifice(ps - z, A1) - q2, ca.vertcat(z, q2),
        states=[V("chamber.p", "Pa", "chamber pressure", 1e6, 1e7, 0.0)],
        algebraics=[V("node.p", "Pa", "pressure between the orifices", 5e6, 1e7)], inputs=[],
        parameters=[V(f"par.{k}", units[k], k, v, v, 0.0) for k, v in DAE.items()],
        outputs=[V("sensor.p_node", "Pa", "node pressure", nominal=1e7), V("sensor.q", "m^3/s", "chamber inflow")],
        stop_time=0.05, step_size=1e-3, tolerance=1e-6)


MSD = dict(m=10.0, k=1e4, d=50.0)


def msd_spec():
    """(c) mass-spring-damper driven by a force input u."""
    t, x, u, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("p", 3)
    m, k, d = ca.vertsplit(p)
    return ExportSpec(
        "msd", t, x, ca.SX(0, 1), u, p, ca.vertcat(x[1], (u - k * x[0] - d * x[1]) / m), ca.SX(0, 1),
        ca.vertcat(x[0], u * x[1]),
        states=[V("mass.x", "m", "position", 0.0, 0.01), V("mass.v", "m/s", "velocity", 0.0, 0.1)],
        algebraics=[], inputs=[V("force.f", "N", "applied force", 0.0, 100.0, -1e4, 1e4)],
        parameters=[V("mass.m", "kg", "mass", 10.0, 10.0, 1e-3), V("spring.k", "N/m", "stiffness", 1e4, 1e4, 0.0),
                    V("damper.d", "N.s/m", "damping", 50.0, 50.0, 0.0)],
        outputs=[V("sensor.x", "m", "position", nominal=0.01), V("force.power", "W", "power of the force")],
        stop_time=0.5, step_size=1e-3, tolerance=1e-6)


SPECS = {"rig": rig_spec, "dae": dae_spec, "msd": msd_spec}

# ----------------------------------------------------------------------------------- references


def rig_reference(t, **changes):
    P = dict(RIG, **changes)

    def rhs(_, y):
        pc, pos, vel = y
        q = orifice(P["ps"] - pc, P["Cd"], P["A0"], P["rho"], P["dpt"])
        return [P["B"] / (P["V0"] + P["A"] * pos) * (q - P["A"] * vel), vel,
                (pc * P["A"] - P["m"] * P["g"] - P["k"] * (pos - 0.1) - P["d"] * vel) / P["m"]]

    sol = solve_ivp(rhs, (t[0], t[-1]), [P0, 0.1, 0.0], "Radau", t_eval=t, rtol=1e-9, atol=[1e-3, 1e-10, 1e-9])
    pc, pos, _ = sol.y
    return {"sensor.p": pc, "sensor.x": pos, "orifice.q": orifice(P["ps"] - pc, P["Cd"], P["A0"], P["rho"], P["dpt"])}


def dae_reference(t):
    P = DAE
    node = lambda pc: brentq(lambda z: dae_orifice(P["ps"] - z, P["A1"]) - dae_orifice(z - pc, P["A2"]),
                             pc, P["ps"], xtol=1e-6, rtol=1e-15)
    rhs = lambda _, y: [P["B"] / P["V"] * (dae_orifice(node(y[0]) - y[0], P["A2"]) - P["kl"] * y[0])]
    pc = solve_ivp(rhs, (t[0], t[-1]), [1e6], "Radau", t_eval=t, rtol=1e-9, atol=1e-3).y[0]
    z = np.array([node(v) for v in pc])
    return {"sensor.p_node": z, "sensor.q": dae_orifice(z - pc, P["A2"])}


def force(t):
    return 100 * np.sin(2 * np.pi * 4 * t)


def msd_reference(t, u_held, u_seen):
    """Exact response to the input u_held[k] held over [t_k, t_k+1) (zero-order hold, discretised
    with expm); the power output is u_seen * v."""
    m, k, d = MSD.values()
    A, Bu = np.array([[0, 1], [-k / m, -d / m]]), np.array([0, 1 / m])
    M = expm(np.block([[A, Bu[:, None]], [np.zeros((1, 3))]]) * (t[1] - t[0]))
    xs = [np.zeros(2)]
    for uk in u_held[:-1]:
        xs.append(M[:2, :2] @ xs[-1] + M[:2, 2] * uk)
    x = np.array(xs).T
    return {"sensor.x": x[0], "force.power": u_seen * x[1]}


def deviation(result, reference):
    """Largest deviation of each output, relative to the output's range in the reference."""
    return {n: float(np.max(np.abs(result[n] - ref)) / np.ptp(ref)) for n, ref in reference.items()}


def input_table(stop, dt):
    t = np.arange(0, stop + dt / 2, dt)
    return np.array(list(zip(t, force(t))), dtype=[("time", float), ("force.f", float)])


# ----------------------------------------------------------------------------------- fixtures


def _bdf_available():
    try:
        bdf_libraries()           # cached per process
        return True
    except RuntimeError:
        return False


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    """fmu(model, version, kind, cs_solver) -> path of the exported FMU (built once per module;
    cs_solver None: the export's default, the IDAS BDF where SUNDIALS is found)."""
    root, cache = tmp_path_factory.mktemp("fmus"), {}

    def get(model, version="2.0", kind="both", cs_solver=None):
        cs_solver = cs_solver or ("bdf" if _bdf_available() else "sdirk4")      # the default, one FMU
        key = (model, version, kind, cs_solver)
        if key not in cache:
            cache[key] = export_fmu(SPECS[model](), root / f"{model}{version[0]}{kind}{cs_solver}.fmu", version, kind,
                                    cs_solver=cs_solver)
        return cache[key]

    return get


# ----------------------------------------------------------------------------------- validation


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model, kind", [("rig", "me"), ("rig", "cs"), ("rig", "both"), ("dae", "both"),
                                         ("msd", "both")])
def test_validate_fmu(fmu, model, version, kind):
    path = fmu(model, version, kind)
    assert validate_fmu(str(path)) == []
    names = zipfile.ZipFile(path).namelist()
    platform = "linux64" if version == "2.0" else "x86_64-linux"
    assert f"binaries/{platform}/{model if model != 'dae' else 'series'}.so" in names
    assert {"sources/model.c", "sources/hf_core.c"} | {f"sources/{f}" for f, _, _ in UNITS} <= set(names)
    assert ("sources/buildDescription.xml" in names) == (version == "3.0")
    md = read_model_description(path)
    assert (md.modelExchange is not None) == (kind in ("me", "both"))
    assert (md.coSimulation is not None) == (kind in ("cs", "both"))


def test_binary_depends_on_libc_and_libm_only(fmu, tmp_path):
    """The FMU with the embedded SDIRK4 (the BDF one, SUNDIALS linked in: test_fmi_static.py)."""
    zipfile.ZipFile(fmu("rig", "3.0", cs_solver="sdirk4")).extractall(tmp_path)
    so = tmp_path / "binaries" / "x86_64-linux" / "rig.so"
    needed = subprocess.run(["objdump", "-p", str(so)], capture_output=True, text=True).stdout
    libs = sorted(line.split()[1] for line in needed.splitlines() if "NEEDED" in line)
    assert libs == ["libc.so.6", "libm.so.6"]
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True).stdout
    exported = {line.split()[-1] for line in symbols.splitlines()}
    assert "fmi3DoStep" in exported and all(s.startswith("fmi3") for s in exported)  # CasADi code is internal


def test_model_description_content(fmu):
    md = read_model_description(fmu("rig", "2.0"))
    var = {v.name: v for v in md.modelVariables}
    assert float(var["cylinder.p"].nominal) == 1e7 and float(var["cylinder.p"].start) == P0
    assert var["cylinder.p"].unit == "Pa"
    assert var["der(load.v)"].derivative is var["load.v"] and var["der(load.v)"].unit == "m/s^2"
    assert var["supply.p"].causality == "parameter" and var["supply.p"].variability == "tunable"
    assert var["supply.p"].description == "supply pressure"
    pa = next(u for u in md.unitDefinitions if u.name == "Pa").baseUnit
    assert (pa.kg, pa.m, pa.s) == (1, -1, -2)
    damping = next(u for u in md.unitDefinitions if u.name == "N.s/m").baseUnit
    assert (damping.kg, damping.m, damping.s) == (1, 0, -1)
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.derivatives + md.outputs}
    assert deps["der(load.x)"] == ["load.v"]
    assert deps["der(cylinder.p)"] == ["cylinder.p", "load.v", "load.x"]
    assert deps["orifice.q"] == ["cylinder.p"]
    init = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert init["orifice.q"] == {"cylinder.p", "orifice.Cd", "orifice.A", "oil.rho", "orifice.dp_t", "supply.p"}
    assert float(md.defaultExperiment.tolerance) == 1e-6 and float(md.defaultExperiment.stopTime) == 1.0
    # z eliminated through the implicit function; the input appears in the power output
    dae = read_model_description(fmu("dae", "3.0"))
    dep = {u.variable.name: [d.name for d in u.dependencies] for u in dae.derivatives + dae.outputs}
    assert dep == {"der(chamber.p)": ["chamber.p"], "sensor.p_node": ["chamber.p"], "sensor.q": ["chamber.p"]}
    msd = read_model_description(fmu("msd", "2.0"))
    dep = {u.variable.name: sorted(d.name for d in u.dependencies) for u in msd.outputs}
    assert dep == {"sensor.x": ["mass.x"], "force.power": ["force.f", "mass.v"]}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_start_values_and_derivatives_are_the_spec_s_in_the_description_and_the_binary(fmu, version):
    """Every parameter's and state's start in modelDescription.xml is the spec's (RIG, P0, 0.1,
    0), the binary holds the same values after initialisation (parameters exact, states
    exact starts: nothing moves them), and each der(...) refers to its own state."""
    path = fmu("rig", version)
    md = read_model_description(path)
    var = {v.name: v for v in md.modelVariables}
    expect = {name: RIG[key] for key, (name, _, _) in RIG_PARAMS.items()}
    expect.update({"cylinder.p": P0, "load.x": 0.1, "load.v": 0.0})
    for name, value in expect.items():
        assert float(var[name].start) == value, name
    ders = [v for v in md.modelVariables if v.name.startswith("der(")]
    assert len(ders) == 3 and all(v.derivative.name == v.name[4:-1] for v in ders), \
        [(v.name, v.derivative.name) for v in ders]
    inst = Logged(path, version, "me")
    assert list(inst.get(*expect)) == list(expect.values())
    inst.free()


def test_bad_spec_names_the_variable(tmp_path):
    spec = rig_spec()
    spec.states[1].name = "load x"
    with pytest.raises(ValueError, match="'load x'"):
        export_fmu(spec, tmp_path / "bad.fmu")
    spec = rig_spec()
    spec.parameters[0].unit = "psi"
    with pytest.raises(ValueError, match="oil.B.*psi"):
        export_fmu(spec, tmp_path / "bad.fmu")
    spec = rig_spec()
    spec.states[0].start = -1.0
    with pytest.raises(ValueError, match="cylinder.p.*outside"):
        export_fmu(spec, tmp_path / "bad.fmu")


# ----------------------------------------------------------------------------------- cross-check


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model", ["rig", "dae", "msd"])
def test_model_exchange_matches_reference(fmu, model, version):
    # fmpy's CVode does not stop at the samples of an input table, so the ME check of the input
    # model uses a constant force set as start value (the time-varying input is checked in CS)
    kw = {"start_values": {"force.f": 50.0}} if model == "msd" else {}
    res = simulate_fmu(str(fmu(model, version)), fmi_type="ModelExchange", output_interval=1e-3, **kw)
    t = res["time"]
    ref = msd_reference(t, 50.0 + 0 * t, 50.0) if model == "msd" else {"rig": rig_reference,
                                                                        "dae": dae_reference}[model](t)
    dev = deviation(res, ref)
    assert max(dev.values()) < 1e-4, dev


@pytest.mark.parametrize("solver", ["bdf", "sdirk4"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model, h, tol", [("rig", 1e-3, 1e-3), ("rig", 20e-3, 1e-3), ("rig", 0.1e-3, 1e-3),
                                           ("dae", 1e-3, 1e-3), ("msd", 1e-3, 1e-3)])
def test_co_simulation_matches_reference(fmu, model, version, h, tol, solver):
    spec = SPECS[model]()
    kw = {"input": input_table(spec.stop_time, h)} if model == "msd" else {}
    if solver == "bdf" and not _bdf_available():
        pytest.skip("no static SUNDIALS/KLU build (cmake, Debian sources)")
    res = simulate_fmu(str(fmu(model, version, cs_solver=solver)), fmi_type="CoSimulation", step_size=h,
                       output_interval=h, **kw)
    if model == "msd":  # fmpy records the outputs before it sets the input of the new point
        t = res["time"]
        ref = msd_reference(t, force(t), force(np.concatenate([t[:1], t[:-1]])))
    else:
        ref = {"rig": rig_reference, "dae": dae_reference}[model](res["time"])
    dev = deviation(res, ref)
    assert max(dev.values()) < tol, dev


@pytest.mark.parametrize("version, kind", [("2.0", "CoSimulation"), ("3.0", "ModelExchange")])
def test_parameter_change_moves_equilibrium(fmu, version, kind):
    """At rest p = ps and p A = m g + k (x - 0.1): a higher supply pressure lifts the load further."""
    for ps in (100e5, 150e5):
        res = simulate_fmu(str(fmu("rig", version)), fmi_type=kind, stop_time=4.0, step_size=20e-3,
                           output_interval=20e-3, start_values={"supply.p": ps})
        x_rest = 0.1 + (ps * RIG["A"] - RIG["m"] * RIG["g"]) / RIG["k"]
        assert res["sensor.x"][-1] == pytest.approx(x_rest, abs=1e-5)
        assert res["sensor.p"][-1] == pytest.approx(ps, rel=1e-5)


def test_tolerance_from_instantiate_is_used(fmu):
    path = str(fmu("rig", "2.0", "cs"))
    ref = rig_reference(np.linspace(0, 1, 1001))
    dev = {tol: max(deviation(simulate_fmu(path, step_size=1e-3, output_interval=1e-3, relative_tolerance=tol),
                              ref).values()) for tol in (1e-3, 1e-8)}
    assert dev[1e-8] < 1e-6 < dev[1e-3] < 1e-2, dev


# ----------------------------------------------------------------------------------- robustness


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_misuse_returns_error_and_names_the_problem(fmu, version):
    path = fmu("rig", version)
    with pytest.raises(Exception, match="nstantiate"):
        Logged(path, version, "cs", guid="{00000000-0000-0000-0000-000000000000}")
    a = Logged(path, version, "cs", start=False)
    f, v3, c = a.fmu, a.v3, a.c
    get = f.fmi3GetFloat64 if v3 else f.fmi2GetReal
    do_step = (lambda *args: f.fmi3DoStep(c, *args, True, None, None, None, None)) if v3 else \
        (lambda *args: f.fmi2DoStep(c, *args, True))
    a.fails(do_step, 0.0, 1e-3, expect="not allowed in state Instantiated")
    a.fails(a.set, **{"orifice.A": -1e-6}, expect="orifice.A (value reference")
    a.fails(a.set, **{"supply.p": math.nan}, expect="supply.p")
    a.start(**{"supply.p": 90e5})
    vr = (ctypes.c_uint32 * 1)(999)
    out = (ctypes.c_double * 1)()
    a.fails(get, c, vr, 1, out, *([1] if v3 else []), expect="invalid value reference 999")
    vr[0] = a.vr["sensor.p"]
    a.fails(get, c, vr, 1, None, *([1] if v3 else []), expect="is NULL")
    a.fails(a.set, **{"cylinder.p": 1e6}, expect="cylinder.p (value reference 1) is a state and cannot be set")
    a.fails(a.set, **{"sensor.p": 1e6}, expect="is an output")
    a.fails(f.doStep, 0.5, 1e-3, expect="is not the FMU time")
    a.fails(f.doStep, 0.0, -1e-3, expect="must be positive")
    a.fails(a.fmu.deserializeFMUState if v3 else a.fmu.deSerializeFMUstate, b"garbage", expect="not a serialized")
    if v3:
        a.fails(f.fmi3EnterContinuousTimeMode, c, expect="not allowed in state StepMode")
        a.fails(f.fmi3GetFloat64, c, vr, 1, out, 2, expect="nValues")
    else:
        a.fails(f.fmi2EnterInitializationMode, c, expect="not allowed in state StepComplete")
    with pytest.raises(FMICallException):
        get(None, vr, 1, out, *([1] if v3 else []))  # NULL instance: error, nothing to log to
    # the instance is unharmed: it continues exactly like a fresh one
    b = Logged(path, version, "cs", start=False)
    b.start(**{"supply.p": 90e5})
    names = ("sensor.p", "sensor.x")
    assert np.array_equal(a.run(0.0, 50, 1e-3, names), b.run(0.0, 50, 1e-3, names))
    assert b.log == []
    a.free()
    b.free()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmu_state_round_trip_is_exact(fmu, version):
    names, h = ("sensor.p", "sensor.x", "orifice.q"), 1e-3
    a = Logged(fmu("rig", version), version, "cs")
    a.run(0.0, 30, h, names)
    state = a.fmu.getFMUState()
    blob = a.fmu.serializeFMUState(state)
    first = a.run(0.03, 40, h, names)
    a.fmu.setFMUState(state)
    assert np.array_equal(a.run(0.03, 40, h, names), first)
    restored = a.fmu.deserializeFMUState(blob)
    a.fmu.setFMUState(restored)
    assert np.array_equal(a.run(0.03, 40, h, names), first)
    b = Logged(fmu("rig", version), version, "cs")  # another instance continues from the serialized state
    other = b.fmu.deserializeFMUState(blob)
    b.fmu.setFMUState(other)
    assert np.array_equal(b.run(0.03, 40, h, names), first)
    for inst, s in ((a, state), (a, restored), (b, other)):
        inst.fmu.freeFMUState(s)
    assert a.log == [] and b.log == []
    a.free()
    b.free()


def test_instances_are_independent_in_one_process_and_in_threads(fmu):
    path, names, h = fmu("rig", "2.0"), ("sensor.p", "sensor.x"), 1e-3
    pressures = [80e5, 100e5, 120e5, 150e5]

    def solo(ps):
        inst = Logged(path, "2.0", "cs", start=False)
        inst.start(**{"supply.p": ps})
        out = inst.run(0.0, 200, h, names)
        inst.free()
        return out

    reference = {ps: solo(ps) for ps in pressures}
    assert not np.allclose(reference[80e5], reference[150e5])
    # interleaved in one thread
    insts = [Logged(path, "2.0", "cs", start=False) for _ in pressures]
    for inst, ps in zip(insts, pressures):
        inst.start(**{"supply.p": ps})
    out = {ps: [] for ps in pressures}
    for k in range(200):
        for inst, ps in zip(insts, pressures):
            out[ps].append(inst.run(k * h, 1, h, names)[0])
    for inst, ps in zip(insts, pressures):
        assert np.array_equal(np.array(out[ps]), reference[ps])
        inst.free()
    # in parallel threads (ctypes releases the GIL during the FMU calls)
    results = {}
    threads = [threading.Thread(target=lambda ps=ps: results.__setitem__(ps, solo(ps))) for ps in pressures * 2]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for ps in pressures:
        assert np.array_equal(results[ps], reference[ps])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model", ["rig", "dae"])
def test_directional_derivatives_match_finite_differences(fmu, model, version):
    inst = Logged(fmu(model, version), version, "me")
    md = inst.md
    states = [v for v in md.modelVariables if v.derivative is not None]
    unknowns = [inst.vr[d.name] for d in states] + [o.variable.valueReference for o in md.outputs]
    knowns = [d.derivative for d in states] + [v for v in md.modelVariables if v.causality == "parameter"][:2]
    f = inst.fmu
    f.enterContinuousTimeMode()
    x0 = np.array(inst.get(*[k.name for k in knowns]))
    nx = len(states)

    def evaluate(values):
        """unknowns at the knowns = values (states through setContinuousStates, parameters in Event Mode)"""
        f.enterEventMode()
        inst.set(**{k.name: v for k, v in zip(knowns[nx:], values[nx:])})
        f.enterContinuousTimeMode()
        f.setContinuousStates((ctypes.c_double * nx)(*values[:nx]), nx)
        return np.array(f.getFloat64(unknowns) if inst.v3 else f.getReal(unknowns))

    for j, known in enumerate(knowns):
        seed = np.eye(len(knowns))[j].tolist()
        vrs = [k.valueReference for k in knowns]
        evaluate(x0)
        dd = f.getDirectionalDerivative(unknowns, vrs, seed, *([len(unknowns)] if inst.v3 else []))
        eps = 1e-6 * max(abs(x0[j]), float(known.nominal or 1.0))
        fd = (evaluate(x0 + eps * np.eye(len(knowns))[j]) - evaluate(x0 - eps * np.eye(len(knowns))[j])) / (2 * eps)
        np.testing.assert_allclose(dd, fd, rtol=1e-5, atol=1e-7 * np.max(np.abs(fd)), err_msg=known.name)
    inst.free()


def test_fmi3_variable_dependencies_match_model_structure(fmu):
    inst = Logged(fmu("rig", "3.0"), "3.0", "me")
    n = ctypes.c_size_t()
    for unknown in inst.md.derivatives + inst.md.outputs:
        vr = unknown.variable.valueReference
        inst.fmu.fmi3GetNumberOfVariableDependencies(inst.c, vr, ctypes.byref(n))
        size_t, uint = ctypes.c_size_t * n.value, ctypes.c_uint32 * n.value
        independents, kinds = uint(), (ctypes.c_int * n.value)()
        inst.fmu.fmi3GetVariableDependencies(inst.c, vr, size_t(), independents, size_t(), kinds, n.value)
        assert sorted(independents) == sorted(d.valueReference for d in unknown.dependencies)
        assert set(kinds) <= {5}  # fmi3Dependent
    inst.fails(inst.fmu.fmi3GetNumberOfVariableDependencies, inst.c, inst.vr["load.x"], ctypes.byref(n),
               expect="not an output or a state derivative")
    inst.free()


# ----------------------------------------------------------------------------------- external tools


def _c_compiler():
    return shutil.which("gcc") and shutil.which("cmake")


@pytest.mark.skipif(not _c_compiler(), reason="needs gcc and cmake")
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_rebuild_from_sources(fmu, version, tmp_path):
    """The sources/ of the FMU build a working binary with fmpy's generic CMake project."""
    from fmpy.build import build_platform_binary

    zipfile.ZipFile(fmu("rig", version, cs_solver="sdirk4")).extractall(tmp_path)  # libc and libm only
    shutil.rmtree(tmp_path / "binaries")
    build_platform_binary(tmp_path)
    res = simulate_fmu(str(tmp_path), fmi_type="CoSimulation", step_size=1e-3)
    assert max(deviation(res, rig_reference(res["time"])).values()) < 1e-3


IMPORTER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {}
int main(int argc, char** argv) {
    void* lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) return 2;
    fmi2InstantiateTYPE* inst = dlsym(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE* setup = dlsym(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE* enter = dlsym(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE* leave = dlsym(lib, "fmi2ExitInitializationMode");
    fmi2DoStepTYPE* step = dlsym(lib, "fmi2DoStep");
    fmi2GetRealTYPE* get = dlsym(lib, "fmi2GetReal");
    fmi2SetRealTYPE* set = dlsym(lib, "fmi2SetReal");
    fmi2GetFMUstateTYPE* gets = dlsym(lib, "fmi2GetFMUstate");
    fmi2SetFMUstateTYPE* sets = dlsym(lib, "fmi2SetFMUstate");
    fmi2FreeFMUstateTYPE* frees = dlsym(lib, "fmi2FreeFMUstate");
    fmi2FreeInstanceTYPE* freei = dlsym(lib, "fmi2FreeInstance");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    double y[3], bad = -1;
    fmi2ValueReference vr[3], par = atoi(argv[3]), nope = 999;
    for (int i = 0; i < 3; i++) vr[i] = atoi(argv[4]) + i;
    for (int k = 0; k < 2; k++) {
        fmi2Component c = inst("a", fmi2CoSimulation, argv[2], "", &cb, 0, 0);
        setup(c, 0, 0, 0, 0, 0); enter(c);
        if (set(c, &par, 1, &bad) != fmi2Error) return 3;
        leave(c);
        fmi2FMUstate s = NULL;
        for (int i = 0; i < 100; i++) {
            if (step(c, i * 1e-3, 1e-3, 1)) return 4;
            if (i == 50) gets(c, &s);
        }
        sets(c, s); frees(c, &s);
        if (get(c, &nope, 1, y) != fmi2Error || get(c, vr, 3, y)) return 5;
        freei(c);
    }
    printf("%g %g %g\n", y[0], y[1], y[2]);
    dlclose(lib);
    return 0;
}
"""


@pytest.mark.skipif(not shutil.which("valgrind") or not shutil.which("gcc"), reason="needs valgrind and gcc")
@pytest.mark.parametrize("solver", ["bdf", "sdirk4"])
def test_plain_c_importer_under_valgrind(fmu, tmp_path, solver):
    """A C importer without Python: runs, and valgrind finds no error and no leak, without any
    suppression (with the BDF solver: in the FMU's code and in the SUNDIALS and KLU inside it)."""
    if solver == "bdf" and not _bdf_available():
        pytest.skip("no static SUNDIALS/KLU build (cmake, Debian sources)")
    path = fmu("rig", "2.0", "cs", cs_solver=solver)
    zipfile.ZipFile(path).extractall(tmp_path)
    md = read_model_description(path)
    vr = {v.name: str(v.valueReference) for v in md.modelVariables}
    (tmp_path / "importer.c").write_text(IMPORTER)
    subprocess.run(["gcc", "-I", str(tmp_path / "sources"), str(tmp_path / "importer.c"), "-o",
                    str(tmp_path / "importer"), "-ldl"], check=True)
    so = tmp_path / "binaries" / "linux64" / "rig.so"
    proc = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full", "--errors-for-leak-kinds=all",
                           "--keep-debuginfo=yes", str(tmp_path / "importer"),
                           str(so), md.guid, vr["orifice.A"], vr["sensor.p"]],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "All heap blocks were freed" in proc.stderr and "ERROR SUMMARY: 0 errors" in proc.stderr
    assert float(proc.stdout.split()[1]) > 0.1  # the piston moved


def test_embedded_lu_solves_badly_scaled_systems_that_need_row_swaps(tmp_path):
    """The C solver's dense LU (hf_core.c) against numpy: a random system whose columns differ by
    1e6 in scale (forces next to accelerations, as in the loaders) and that needs pivoting; the
    solve on the factors' nonzero pattern (lu_pattern, lu_solve_sparse) gives the dense solve's
    result bit for bit (it skips exact zeros only, in the same order)."""
    from hydroflex.fmi.export import C_DIR
    src = (C_DIR / "hf_core.c").read_text()
    code = src[src.index("static int lu_factor"):src.index("static int all_finite")]
    (tmp_path / "lu.c").write_text("#include <math.h>\n#include <stddef.h>\n" + code.replace("static ", ""))
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", "-o", str(tmp_path / "lu.so"),
                    str(tmp_path / "lu.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(tmp_path / "lu.so"))
    rng = np.random.default_rng(3)
    n = 60
    A = rng.standard_normal((n, n)) * (rng.random((n, n)) < 0.2) + np.diag(1e-3 * np.ones(n))
    cs = 10.0 ** rng.integers(-3, 4, n)           # column scales
    A = A / cs[None, :]
    b = rng.standard_normal(n)
    dbl = ctypes.c_double
    M = (dbl * (n * n))(*A.ravel(order="F"))
    piv, rs = (ctypes.c_int * n)(), (dbl * n)()
    assert lib.lu_factor(n, M, piv, rs, (dbl * n)(*cs)) == 0
    y = (dbl * n)(*b)
    lib.lu_solve(n, M, piv, rs, (dbl * n)(*cs), y)
    exact = np.linalg.solve(A, b)
    assert np.max(np.abs(np.array(y) - exact) / cs) < 1e-9 * np.max(np.abs(exact) / cs)
    assert list(piv) != list(range(n))             # rows were swapped
    pattern = (ctypes.c_int * (2 * n * n + 2 * n + 2))()
    lib.lu_pattern(n, M, pattern, ctypes.byref(pattern, (2 * n + 2) * ctypes.sizeof(ctypes.c_int)))
    assert pattern[n] + pattern[2 * n + 1] < 0.9 * n * n   # the factors are sparse: zeros to skip
    z = (dbl * n)(*b)
    lib.lu_solve_sparse(n, M, piv, rs, (dbl * n)(*cs), pattern,
                        ctypes.byref(pattern, (2 * n + 2) * ctypes.sizeof(ctypes.c_int)), z)
    assert np.array_equal(np.array(z), np.array(y))


def test_without_sundials_the_default_is_sdirk4_and_bdf_is_refused(tmp_path, monkeypatch):
    """Where no SUNDIALS passes its self-test, an export falls back to the embedded SDIRK4 (a
    notice, libc and libm only) and asking for cs_solver="bdf" is an error naming the cause."""
    import hydroflex.fmi.export as export

    def missing():
        raise RuntimeError("the pybammsolvers wheel (SUNDIALS with KLU) is not installed")
    monkeypatch.setattr(export, "bdf_libraries", missing)
    path = export_fmu(SPECS["rig"](), tmp_path / "rig.fmu", "2.0", "cs")
    names = zipfile.ZipFile(path).namelist()
    assert "sources/hf_bdf.c" not in names and not any("libsundials" in n for n in names)
    with pytest.raises(RuntimeError, match="cs_solver='bdf' needs SUNDIALS IDAS with KLU: the pybammsolvers"):
        export_fmu(SPECS["rig"](), tmp_path / "bdf.fmu", "2.0", "cs", cs_solver="bdf")
    with pytest.raises(ValueError, match="cs_solver must be 'bdf' or 'sdirk4'"):
        export_fmu(SPECS["rig"](), tmp_path / "x.fmu", "2.0", "cs", cs_solver="radau")
    assert not (tmp_path / "bdf.fmu").exists() and not (tmp_path / "x.fmu").exists()
