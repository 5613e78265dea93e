"""Cross-check (hydroflex.fmi.crosscheck), the shipped FMUs in fmus/ and the export/crosscheck CLI."""
import argparse
import importlib
import json
from pathlib import Path

import pytest

import hydroflex as hf
from hydroflex.components import Damper, Fixed, Mass, Spring
from hydroflex.components.translational import Force
from hydroflex.core import ModelError
from hydroflex.fmi import SHIPPED_CONTROLLERS, build_shipped, crosscheck, crosscheck_controller, export_model
from hydroflex.fmi.cli import register_cli
from hydroflex.models import MODELS

ROOT = Path(__file__).resolve().parents[1]


LOADERS = [m for m in MODELS if m.startswith("loader")]   # their FMUs take minutes to build


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """Every shipped FMU with fmus/README.md (the loaders' take minutes: the slow part)."""
    out = tmp_path_factory.mktemp("fmus")
    return out, build_shipped(out)


@pytest.fixture(scope="module")
def shipped_small(tmp_path_factory):
    """The shipped FMUs but the loaders', built the same way."""
    out = tmp_path_factory.mktemp("fmus_small")
    return out, build_shipped(out, models=[m for m in MODELS if m not in LOADERS], readme=False)


@pytest.mark.slow
def test_shipped_fmus_rebuild_and_readme_is_current(shipped):
    out, paths = shipped
    assert sorted(p.name for p in paths) == sorted(f"{m}_fmi{v}.fmu" for m in [*MODELS, *SHIPPED_CONTROLLERS]
                                                   for v in (2, 3))
    assert (out / "README.md").read_text() == (ROOT / "fmus" / "README.md").read_text(), \
        "fmus/README.md is stale: run python fmus/build.py"


@pytest.mark.parametrize("model", [pytest.param(m, marks=pytest.mark.slow) if m in LOADERS else m
                                   for m in sorted(MODELS)])
def test_shipped_fmus_cross_check(request, model):
    """ME (fmpy CVode) within 1e-4 and CS at 1 ms within 1e-3 of the output range; validation clean."""
    out, _ = request.getfixturevalue("shipped" if model in LOADERS else "shipped_small")
    s = crosscheck(model, fmus={v: out / f"{model}_fmi{v[0]}.fmu" for v in ("2.0", "3.0")})
    assert s["ok"], json.dumps(s, indent=1)
    for version in ("2.0", "3.0"):
        e = s["results"][version]
        assert e["validation"] == []
        assert e["me"]["max_deviation"] < 1e-4 and e["cs"]["max_deviation"] < 1e-3
        assert set(e["me"]["deviation"]) == {n for n, _, _ in hf.compile_model(hf.load_model(model)).outputs}
    json.dumps(s)   # JSON-able


@pytest.mark.parametrize("name", sorted(SHIPPED_CONTROLLERS))
def test_shipped_controller_fmus_cross_check(shipped_small, name):
    """Under fmpy (ME time events, CS at Ts/2) equal to Controller.simulate within 1e-12 of each
    signal's scale, every output and recorded signal; validation clean."""
    out, _ = shipped_small
    s = crosscheck_controller(name, fmus={v: out / f"{name}_fmi{v[0]}.fmu" for v in ("2.0", "3.0")})
    assert s["ok"], json.dumps(s, indent=1)
    for version in ("2.0", "3.0"):
        e = s["results"][version]
        assert e["validation"] == []
        for kind in ("me", "cs"):
            assert e[kind]["max_deviation"] < 1e-12 and e[kind]["samples"] >= 100
    json.dumps(s)


def forced():
    """Mass-spring-damper pushed by an input force; the force is also an output (feed-through)."""
    s = hf.System("forced")
    s.add(mass=Mass(m=10.0, start={"s": 0.05}), spring=Spring(c=1e4), damper=Damper(d=20.0), ground=Fixed(),
          act=Force())
    s.connect(s.ground.flange, s.spring.flange_a, s.damper.flange_a)
    s.connect(s.spring.flange_b, s.mass.flange, s.act.flange, s.damper.flange_b)
    s.output("x", s.mass.s, "m", "position")
    s.output("v", s.mass.v, "m/s", "velocity")
    s.output("f", s.act.f.u, "N", "applied force")
    return s


STEPS = {"act.f.u": ([0.0, 0.2, 0.5], [0.0, 100.0, -50.0])}


def test_crosscheck_with_step_inputs_and_parameters(tmp_path):
    s = crosscheck(forced(), t_end=1.0, dt=1e-3, inputs=STEPS, params={"mass.m": 12.0}, out_dir=tmp_path)
    assert s["ok"], json.dumps(s, indent=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["forced_fmi2.fmu", "forced_fmi3.fmu"]
    for version in ("2.0", "3.0"):
        assert s["results"][version]["cs"]["excluded_points"] == 2      # the two step instants
        assert s["results"][version]["me"]["excluded_points"] == 0
        assert s["results"][version]["me"]["deviation"]["f"] < 1e-12    # fmpy saw the same steps
    # a parameter the FMU does not expose cannot be given to both sides: a clear error
    baked = export_model(forced(), tmp_path / "baked.fmu", "2.0", "both", parameters=[])
    with pytest.raises(ModelError, match="baked.fmu: 'mass.m' is not a tunable parameter"):
        crosscheck(forced(), fmi_versions=["2.0"], t_end=1.0, inputs=STEPS, params={"mass.m": 12.0},
                   fmus={"2.0": baked})


def test_crosscheck_detects_a_wrong_fmu(tmp_path):
    wrong = hf.load_model("rig")
    wrong.orifice.A = 1.2e-5
    path = export_model(wrong, tmp_path / "wrong.fmu", "3.0", "both")
    s = crosscheck("rig", fmi_versions=["3.0"], fmus={"3.0": path})
    assert not s["ok"]
    assert s["results"]["3.0"]["me"]["max_deviation"] > 1e-2 and s["results"]["3.0"]["cs"]["max_deviation"] > 1e-2


def test_crosscheck_rejects_what_it_cannot_compare():
    with pytest.raises(ModelError, match="multiples of 0.001"):
        crosscheck(forced(), t_end=1.0, inputs={"act.f.u": ([0.0, 0.2005], [0.0, 1.0])})
    with pytest.raises(ModelError, match="no input 'act.f'"):
        crosscheck(forced(), t_end=1.0, inputs={"act.f": 1.0})
    with pytest.raises(ModelError, match="no parameter 'mass.mm'"):
        crosscheck(forced(), t_end=1.0, params={"mass.mm": 1.0})
    with pytest.raises(ModelError, match="FMI version"):
        crosscheck(forced(), fmi_versions=["1.0"])
    with pytest.raises(ModelError, match="no model 'nope'"):
        crosscheck("nope")


# ------------------------------------------------------------------------------- CLI


def run_cli(*argv):
    ap = argparse.ArgumentParser(prog="hydroflex")
    register_cli(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(argv)
    return args.func(args)


def test_cli_export(tmp_path, capsys):
    out = tmp_path / "rig3.fmu"
    run_cli("export", "rig", "--fmi", "3", "--kind", "cs", "--out", str(out), "--output", "x", "p")
    assert "wrote" in capsys.readouterr().out
    from fmpy import read_model_description
    md = read_model_description(str(out))
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
    assert [u.variable.name for u in md.outputs] == ["x", "p"]
    import zipfile
    sdirk = tmp_path / "rig3s.fmu"
    run_cli("export", "rig", "--fmi", "3", "--kind", "cs", "--out", str(sdirk), "--cs-solver", "sdirk4")
    assert "sources/hf_bdf.c" not in zipfile.ZipFile(sdirk).namelist()
    from hydroflex.fmi.export import bdf_libraries
    try:
        bdf_libraries()
        assert "sources/hf_bdf.c" in zipfile.ZipFile(out).namelist()      # the default where SUNDIALS is
    except RuntimeError:
        assert "sources/hf_bdf.c" not in zipfile.ZipFile(out).namelist()
    with pytest.raises(ModelError, match="no output or variable 'nope'"):
        run_cli("export", "rig", "--out", str(tmp_path / "a.fmu"), "--output", "nope")
    with pytest.raises(ModelError, match="must end in .fmu"):
        run_cli("export", "rig", "--out", str(tmp_path / "a.zip"))
    with pytest.raises(ModelError, match="no model 'loader'.*prop-controller"):
        run_cli("export", "loader", "--out", str(tmp_path / "a.fmu"))
    ctl = tmp_path / "prop3.fmu"
    run_cli("export", "prop-controller", "--fmi", "3", "--kind", "me", "--out", str(ctl))
    md = read_model_description(str(ctl))
    assert md.fmiVersion == "3.0" and md.modelExchange is not None and md.coSimulation is None
    assert [u.variable.name for u in md.outputs] == ["lift_spool", "tilt_spool"]
    with pytest.raises(ModelError, match="--output and --parameter are for plant models"):
        run_cli("export", "digital-controller", "--out", str(tmp_path / "d.fmu"), "--parameter", "k_vib")


def test_cli_crosscheck_json_and_exit_code(tmp_path, capsys, monkeypatch):
    report = tmp_path / "x.json"
    run_cli("crosscheck", "rig", "--fmi", "2", "--kind", "cs", "--t-end", "2", "--json", str(report))
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(report.read_text())
    assert printed["ok"] and list(printed["results"]) == ["2.0"] and "me" not in printed["results"]["2.0"]
    run_cli("crosscheck", "rig", "--fmi", "2", "--kind", "cs", "--t-end", "2", "--cs-solver", "sdirk4")
    sdirk = json.loads(capsys.readouterr().out)["results"]["2.0"]["cs"]
    assert sdirk["ok"] and "SDIRK4" in sdirk["solver"]
    monkeypatch.setitem(importlib.import_module("hydroflex.fmi.crosscheck").TARGETS, "cs", 1e-12)     # an unreachable target: exit status 1
    with pytest.raises(SystemExit) as info:
        run_cli("crosscheck", "rig", "--fmi", "2", "--kind", "cs", "--t-end", "2")
    assert info.value.code == 1
    assert not json.loads(capsys.readouterr().out)["ok"]
    run_cli("crosscheck", "prop-controller", "--fmi", "3", "--t-end", "1")
    printed = json.loads(capsys.readouterr().out)
    assert printed["ok"] and printed["cs_step"] == 0.01 and list(printed["results"]) == ["3.0"]
