"""FMUs initialise from the parameters set before and in initialization mode (issue 19 item 6).

Two small models, checked against hand calculations, in FMI 2.0 and 3.0, ME and CS:

* ``held`` (steady start): a closed chamber of a cylinder (with a volume on its port A, port B
  vented) holds a load m. At rest the rod force balances the weight,
  (p_A - p_atm) A_a - (p_B - p_atm) A_b = m g with p_B = p_atm, so p_A = p_atm + m g / A_a, and
  every derivative is zero; the closed chamber leaves the stroke free (the oil volume in it), so
  it keeps its start value, as ``hydroflex.initialize`` keeps "the solution nearest to the start".
* ``placed`` (start values): the start of the stroke x and of the rod force F = 2000 N are given;
  F is not a state, so the chamber pressure that makes it, p_A = p_atm + F / A_a, follows the
  piston area A_a set in the FMU (as ``hydroflex.initialize`` computes it for a native run).

And the DefaultExperiment tolerance (issue 19 item 6): ``crosscheck`` says which tolerance and
solver a failed comparison used and the tolerance at which it passes; exported with that
tolerance, the FMU passes fmpy's run at its own DefaultExperiment.
"""
import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmu_instance import Logged

from hydroflex.compile import compile_model
from hydroflex.components import Cylinder, Fixed, Mass, Tank, Volume
from hydroflex.core import System
from hydroflex.fmi import crosscheck, export_model
from hydroflex.fmi.initialization import initialization_of
from hydroflex.models import load_model

P_ATM, G, A_A, F_START = 1.01325e5, 9.81, 2e-3, 2000.0
VERSIONS = ["2.0", "3.0"]


def held_load(init="steady", load_start=None, cyl_start=None, name="held"):
    s = System(name, description="a closed chamber holds a load")
    s.add(cyl=Cylinder(A_a=A_A, A_b=1e-3, Fs=0, Fc=0, kv=0, stroke=0.5, start=cyl_start or {"x": 0.2, "v": 0.0}),
          load=Mass(m=500.0, g_s=-G, **({"start": load_start} if load_start else {})), vol=Volume(V=1e-4),
          vent=Tank(), ground=Fixed())
    s.connect(s.cyl.a, s.vol.port)
    s.connect(s.cyl.b, s.vent.port)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    s.output("p", s.cyl.p_a, "Pa", "chamber A pressure")
    s.output("x", s.cyl.x, "m", "stroke")
    s.default_experiment.update(t_end=0.2, dt=1e-3, init=init)
    return s


def placed_load():
    return held_load("start", cyl_start={"x": 0.2, "v": 0.0, "F": F_START}, name="placed")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    root = tmp_path_factory.mktemp("init")
    out = {}
    # the start-value model in FMI 3.0 only: its solve is the same C code (hf_core.c) in both
    for name, build, versions in (("held", held_load, VERSIONS), ("placed", placed_load, ["3.0"])):
        cm = compile_model(build())
        for v in versions:
            out[name, v] = export_model(cm, root / f"{name}{v[0]}.fmu", v, "both")
    return out


def start_of(path, version, kind, **values):
    """(p, x, der of the states) right after initialization mode with ``values`` set in it."""
    inst = Logged(str(path), version, kind, start=False)
    inst.start(**values)
    p, x = inst.get("p", "x")
    states = [v for v in inst.md.modelVariables if v.derivative is not None]
    der = np.array(inst.get(*[v.name for v in states]))
    nominal = np.array([float(v.derivative.nominal or 1.0) for v in states])
    log = list(inst.log)
    inst.free()
    return p, x, der / nominal, log


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", ["me", "cs"])
def test_steady_start_is_the_equilibrium_of_the_load_set_in_the_fmu(fmus, version, kind):
    path = fmus["held", version]
    for m in (500.0, 400.0, 800.0):
        p, x, der, log = start_of(path, version, kind, **{"load.m": m})
        p_hand = P_ATM + m * G / A_A
        # the Newton solve stops at 1e-10 of each row's scale: far below this 1e-9 relative check
        assert p == pytest.approx(p_hand, rel=1e-9), (m, p, p_hand)
        assert x == pytest.approx(0.2, abs=1e-12)      # the closed chamber leaves the stroke free
        # der(x) per nominal [1/s]: zero to the solve's tolerance (scaled rows of 1e-10)
        assert np.max(np.abs(der)) < 1e-6, der
        assert log == []


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_fmpy_run_starts_at_rest_for_a_changed_load(fmus, version, kind):
    """fmpy's own run (start values set before initialization mode): the load does not jump."""
    res = simulate_fmu(str(fmus["held", version]), fmi_type=kind, start_values={"load.m": 400.0}, stop_time=0.1,
                       output_interval=1e-3, output=["p", "x"])
    p_hand = P_ATM + 400.0 * G / A_A
    assert np.max(np.abs(res["p"] - p_hand)) / p_hand < 1e-8
    assert np.max(np.abs(res["x"] - 0.2)) < 1e-9


def test_start_values_that_depend_on_a_parameter_follow_it(fmus):
    version = "3.0"
    path = fmus["placed", version]
    for kind in ("me", "cs"):
        for area in (A_A, 2.5e-3, 1.5e-3):
            p, x, _, log = start_of(path, version, kind, **{"cyl.A_a": area})
            assert p == pytest.approx(P_ATM + F_START / area, rel=1e-9) and x == 0.2 and log == []
        # a state's own start value set by the importer is honoured (initial = exact)
        p, x, _, _ = start_of(path, version, kind, **{"cyl.A_a": 2.5e-3, "cyl.x": 0.25})
        assert p == pytest.approx(P_ATM + F_START / 2.5e-3, rel=1e-9) and x == 0.25


@pytest.mark.parametrize("version", VERSIONS)
def test_model_description_declares_what_the_initialization_computes(fmus, version):
    path = fmus["held", version]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    var = {v.name: v for v in md.modelVariables}
    # every state of the steady start is computed: its start value is a guess
    assert {var[n].initial for n in ("cyl.x", "cyl.p_a", "load.v")} == {"approx"}
    init = {u.variable.name: {d.name for d in u.dependencies} for u in md.initialUnknowns}
    assert {"load.m", "load.g_s", "cyl.A_a"} <= init["cyl.p_a"] and "load.m" in init["p"]
    if version == "3.0":
        placed = read_model_description(str(fmus["placed", version]))
        var = {v.name: v for v in placed.modelVariables}
        assert var["cyl.p_a"].initial == "approx" and var["cyl.x"].initial == "exact"
        assert validate_fmu(str(fmus["placed", version])) == []


def test_a_start_of_the_states_own_values_needs_no_solve():
    """The shipped rig gives start values of its states only: nothing to solve in the FMU."""
    assert initialization_of(compile_model(load_model("rig"))) is None


@pytest.mark.parametrize("version", VERSIONS)
def test_an_initialization_that_cannot_be_solved_is_an_error_naming_the_equation(fmus, version):
    """A load the piston cannot hold (gravity pulls the rod out: p_A = p_atm - m g / A_a, a
    negative absolute pressure, below the declared minimum 0): exitInitializationMode returns
    fmiError and names the variable; a load the solve cannot balance at all names the equation."""
    inst = Logged(str(fmus["held", version]), version, "cs", start=False)
    inst.set(**{"load.g_s": +G})          # gravity pulling the rod out: p_A = p_atm - m g / A_a < 0
    f = inst.fmu
    f.enterInitializationMode(startTime=0.0) if inst.v3 else (f.setupExperiment(startTime=0.0),
                                                               f.enterInitializationMode())
    inst.fails(f.exitInitializationMode, expect="the solution has cyl.p_a = -2.35117e+06 outside its bounds [0, ")
    f.reset()                             # and the instance recovers
    inst.start()
    assert inst.get("p")[0] == pytest.approx(P_ATM + 500 * G / A_A, rel=1e-9)
    inst.free()


@pytest.mark.slow          # two exports of the rig and nine fmpy runs: about 20 s here
def test_crosscheck_names_the_tolerance_of_a_failed_run_and_the_one_that_passes():
    rig = load_model("rig")
    rig.default_experiment.update(tolerance=1e-2)          # too loose for the 1e-4 target of ME
    loose = crosscheck(compile_model(rig), fmi_versions=("3.0",), kinds=("me", "cs"), t_end=0.5, dt=1e-3)
    me = loose["results"]["3.0"]["me"]
    assert not loose["ok"] and not me["ok"] and me["tolerance"] == 1e-2 and "CVode" in me["solver"]
    assert me["max_deviation"] > me["target"]
    passes = me["passes_at_tolerance"]
    assert passes is not None and passes < 1e-2
    # the retries tighten by 10 until one passes: every looser one failed
    assert all(d > me["target"] for r, d in me["retries"].items() if float(r) > passes)
    assert me["retries"][f"{passes:.0e}"] <= me["target"]
    hint = next(h for h in loose["hints"] if "ModelExchange" in h)
    assert "rtol = 0.01" in hint and f"tolerance={passes:g}" in hint
    cs = loose["results"]["3.0"]["cs"]
    assert cs["tolerance"] == 1e-2 and ("SDIRK4" in cs["solver"] or "IDAS BDF" in cs["solver"])
    assert "communication step 0.001 s" in cs["solver"]
    # exported with the tolerance the hint gives, fmpy's run at the FMU's DefaultExperiment passes
    rig = load_model("rig")
    rig.default_experiment.update(tolerance=passes)
    fixed = crosscheck(compile_model(rig), fmi_versions=("3.0",), kinds=("me",), t_end=0.5, dt=1e-3)
    assert fixed["ok"] and "hints" not in fixed, fixed.get("hints")
    assert fixed["results"]["3.0"]["me"]["tolerance"] == passes


@pytest.mark.parametrize("version", VERSIONS)
def test_steady_start_of_a_machine_in_steady_motion(tmp_path, version):
    """A closed-circuit transmission (tests/test_steady_start.py) with ``init="steady"``: its
    motor shaft angle is a cyclic state, so the FMU's steady start leaves it out, as the native
    one does (before, its initialization demanded der(shaft.phi) = 0 and failed), and holds it at
    its start value; the speed is the hand value, also for a damper set in the FMU."""
    from test_steady_start import hst, hst_hand
    s = hst()
    s.output("w", s.shaft.w, "rad/s", "motor speed")
    s.output("phi", s.shaft.phi, "rad", "motor shaft angle")
    s.default_experiment.update(t_end=0.2, dt=1e-2, init="steady")
    path = export_model(compile_model(s), tmp_path / f"hst{version[0]}.fmu", version, "me")
    md = read_model_description(str(path))
    assert {v.name: v for v in md.modelVariables}["shaft.phi"].initial == "exact"
    for d in (0.05, 0.08):
        res = simulate_fmu(str(path), fmi_type="ModelExchange", start_values={"load.d": d},
                           stop_time=0.2, output_interval=1e-2, output=["w", "phi"])
        # the FMU's solve stops at 1e-11 of each row's scale, the hand bisection at 1e-14:
        # 1e-6 relative is a wide bound; steady motion keeps that speed over the run
        assert res["w"][0] == pytest.approx(hst_hand(d), rel=1e-6)
        assert np.max(np.abs(res["w"] - hst_hand(d))) <= 1e-6 * hst_hand(d)
        # the cyclic state kept its start 0 (held by its row to the solve's 1e-11 of its scale)
        assert abs(res["phi"][0]) <= 1e-11
        # the angle turns at that speed (fmpy's CVode at the FMU's tolerance 1e-6 relative)
        assert res["phi"][-1] == pytest.approx(0.2 * hst_hand(d), rel=1e-5)
