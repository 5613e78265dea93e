"""Windows binaries of the FMUs (issue 30 item 3): built with the mingw-w64 cross compiler, run
under wine64 by the Windows build of the project's C driver (fmus/tools/fmu_driver.c), compared
with the Linux binary run by the same driver built natively.

Both binaries come from the same sources and the same arithmetic; only the C runtimes' libm
(glibc against msvcrt's exp, pow, ...) may round differently in the last bit, an error that the
models' stable dynamics do not grow past 1e-8 of an output's range (measured: 4e-14 on the rig's
Co-Simulation, 1e-16 in Model Exchange). So each traced value matches to 1e-8 of its range over
the Linux run.

The BDF Co-Simulation (IDAS with KLU, the static archives built for each platform from the same
sources) is variable-step and variable-order: a last-bit difference in a residual changes its
error estimates and step sizes, and the two runs then differ by up to the integration error it
controls, a few times the relative tolerance (measured on the rig, FMI 2.0: 8.7e-7 of range at
the default 1e-6, 5.7e-8 at 1e-8, 4.0e-10 at 1e-10; the gap opens from 1e-16 over the first
steps). So its case is exported with tolerance 1e-10, where that bound (about 5 x 1e-10) is 20
times below the 1e-8 asked for.

Outside CI a missing cross compiler or wine64 skips with its reason; with CI=true (``.ci/run``
installs gcc-mingw-w64-x86-64 and wine64) it fails.
"""
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from prerequisites import require
from fmpy import read_model_description, supported_platforms
from fmpy.validation import validate_fmu

from hydroflex.core import ModelError
from hydroflex.fmi import export_model, load_controller
from hydroflex.fmi import platforms as plat
from hydroflex.fmi.export import C_DIR, bdf_libraries_for, export_fmu
from hydroflex.models import load_model

ROOT = Path(__file__).resolve().parent.parent
DRIVER = ROOT / "fmus" / "tools" / "fmu_driver.c"
MINGW = "x86_64-w64-mingw32-gcc"
REL = 1e-8          # of each value's range over the Linux run (see the module docstring)
BDF_TOLERANCE = 1e-10   # the BDF case's relative tolerance: its deviation is a few times this


def _wine():
    for name in ("wine64", "wine"):
        if shutil.which(name):
            return shutil.which(name)
    return "/usr/lib/wine/wine64" if os.path.exists("/usr/lib/wine/wine64") else None   # Debian's wine64 package


def _need(tool, what, package):
    return require(tool, f"{what} not found (Debian package {package})")


@pytest.fixture(scope="module")
def tools(tmp_path_factory):
    """(native driver, Windows driver, wine command, environment for wine)."""
    _need(shutil.which(MINGW), "the mingw-w64 cross compiler " + MINGW, "gcc-mingw-w64-x86-64")
    wine = _need(_wine(), "wine64", "wine64")
    root = tmp_path_factory.mktemp("windows")
    native, exe = root / "fmu_driver", root / "fmu_driver.exe"
    subprocess.run(["gcc", "-O1", "-I", str(C_DIR), str(DRIVER), "-o", str(native), "-ldl"], check=True)
    subprocess.run([MINGW, "-O1", "-I", str(C_DIR), str(DRIVER), "-o", str(exe), "-static-libgcc"], check=True)
    env = dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(root / "wineprefix"), WINEDLLOVERRIDES="mscoree,mshtml=")
    return native, exe, wine, env


# (name, how to export it, steps, ME step [s], CS step [s]): the rig (a compiled plant with its
# steady start solved in the FMU) and the digital controller (a sampled part: time events in ME)
CASES = {
    "rig": (lambda path, v: export_model(load_model("rig"), path, v, "both", cs_solver="sdirk4", platform="all"),
            300, 1e-5, 1e-3),
    "digital-controller": (lambda path, v: export_fmu(load_controller("digital-controller"), path, v, "both",
                                                      platform="all"), 200, 5e-3, 5e-3),
    # the BDF solver: SUNDIALS/KLU cross-built as static archives (hydroflex.fmi.export.bdf_libraries_for)
    "rig-bdf": (lambda path, v: export_model(load_model("rig"), path, v, "both", cs_solver="bdf", platform="all",
                                             tolerance=BDF_TOLERANCE), 300, 1e-5, 1e-3),
}


def _bdf_for_windows():
    """None if the BDF solver builds for Windows, else why not."""
    try:
        bdf_libraries_for(plat.WINDOWS)
    except RuntimeError as err:
        return str(err)
    return None


def _need_bdf():
    """Skip (fail with CI=true, where .ci/run installs cmake, make and the deb-src entry) where
    the static SUNDIALS/KLU cannot be built with the cross compiler."""
    why = _bdf_for_windows()
    if why:
        _need(None, f"the Windows build of the BDF solver's libraries ({why})", "cmake make")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    root = tmp_path_factory.mktemp("winfmus")
    out = {}
    for name, (export, *_) in CASES.items():
        if name.endswith("-bdf") and _bdf_for_windows():
            continue
        for v in ("2.0", "3.0"):
            path = export(root / f"{name}{v[0]}.fmu", v)
            unzipped = root / f"{name}{v[0]}"
            with zipfile.ZipFile(path) as zf:
                zf.extractall(unzipped)
            out[name, v] = path, unzipped
    return out


def _binary(unzipped, md, folder, suffix):
    ident = (md.coSimulation or md.modelExchange).modelIdentifier
    return unzipped / "binaries" / folder / f"{ident}{suffix}"


def _trace(cmd, env):
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(env, FMU_DRIVER_TRACE="1"), timeout=600)
    assert proc.returncode == 0, (cmd[0], proc.returncode, proc.stderr[-2000:])
    rows = [line.split() for line in proc.stdout.splitlines() if line.strip() and not line.startswith("t =")]
    return np.array(rows, float)


@pytest.mark.slow           # four exports for two platforms and the drivers under wine: about 90 s here
@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("kind", ["me", "cs"])
def test_windows_binary_under_wine_matches_the_linux_binary(tools, request, name, version, kind):
    native, exe, wine, env = tools
    if name.endswith("-bdf"):
        _need_bdf()
    path, unzipped = request.getfixturevalue("fmus")[name, version]
    md = read_model_description(path)
    _, steps, h_me, h_cs = CASES[name]
    nvr = len(md.modelVariables)
    assert sorted(v.valueReference for v in md.modelVariables) == list(range(nvr))
    nx = md.numberOfContinuousStates
    args = [str(version[0]), kind, md.guid, str(nvr), str(nx), repr(h_me if kind == "me" else h_cs), str(steps)]
    so = _binary(unzipped, md, "linux64" if version == "2.0" else "x86_64-linux", ".so")
    dll = _binary(unzipped, md, "win64" if version == "2.0" else "x86_64-windows", ".dll")
    linux = _trace([str(native), str(so), *args], env)
    windows = _trace([wine, str(exe), str(dll), *args], env)
    assert linux.shape == windows.shape == (steps, 1 + nvr)
    assert np.all(np.isfinite(linux))
    moved = linux.max(0) - linux.min(0)
    assert moved[1:].max() > 0            # the run does something (not a constant trace)
    scale = np.where(moved > 0, moved, np.abs(linux).max(0))
    dev = np.abs(windows - linux)
    assert np.all(dev <= REL * scale), {md.modelVariables[k - 1].name if k else "time": dev[:, k].max() / scale[k]
                                        for k in np.flatnonzero((dev > REL * scale).any(0))[:8]}


OBJDUMP = "x86_64-w64-mingw32-objdump"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rig", "rig-bdf"])
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_dll_exports_only_the_fmi_functions_and_needs_no_mingw_runtime(fmus, version, name):
    """The DLL imports only KERNEL32 and the C runtime every Windows has (no libgcc_s, no
    libwinpthread) and exports nothing but the fmi2* / fmi3* functions of the standard; with the
    BDF solver too, whose static SUNDIALS/KLU archives export nothing (no dllexport in them, no
    --export-all-symbols, -Wl,--exclude-libs,ALL)."""
    _need(shutil.which(OBJDUMP), OBJDUMP, "binutils-mingw-w64-x86-64")
    if name.endswith("-bdf"):
        _need_bdf()
    path, unzipped = fmus[name, version]
    if name.endswith("-bdf"):          # IDAS is inside the DLL (its error messages name its functions)
        assert "sources/hf_bdf.c" in zipfile.ZipFile(path).namelist()
        assert b"IDASolve" in _binary(unzipped, read_model_description(path),
                                      "win64" if version == "2.0" else "x86_64-windows", ".dll").read_bytes()
    md = read_model_description(path)
    dll = _binary(unzipped, md, "win64" if version == "2.0" else "x86_64-windows", ".dll")
    dump = subprocess.run([OBJDUMP, "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    imports = {line.split(":", 1)[1].strip().lower() for line in dump.splitlines() if "DLL Name:" in line}
    assert imports and imports <= {"kernel32.dll", "msvcrt.dll"}, imports
    table = dump[dump.index("[Ordinal/Name Pointer] Table"):] if "[Ordinal/Name Pointer] Table" in dump else \
        dump[dump.index("[Name Pointer/Ordinal] Table"):]
    names = [line.split("]")[-1].strip() for line in table.splitlines()[1:] if line.strip().startswith("[")]
    prefix = "fmi2" if version == "2.0" else "fmi3"
    assert names and all(n.startswith(prefix) for n in names), [n for n in names if not n.startswith(prefix)]
    for needed in (f"{prefix}Instantiate" if version == "2.0" else "fmi3InstantiateModelExchange",
                   f"{prefix}DoStep", f"{prefix}GetDirectionalDerivative"):
        assert needed in names
    # the FMU with both platforms validates clean and fmpy sees both
    assert validate_fmu(str(path)) == []
    assert {"linux64", "win64"} <= set(supported_platforms(str(path)))   # fmpy's names for FMI 3.0 too


def _exports(dll):
    dump = subprocess.run([OBJDUMP, "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    start = dump.find("[Ordinal/Name Pointer] Table")
    table = dump[start if start >= 0 else dump.index("[Name Pointer/Ordinal] Table"):]
    return {line.split("]")[-1].strip() for line in table.splitlines()[1:] if line.strip().startswith("[")}


@pytest.mark.slow
def test_the_windows_relinking_commands_of_the_licenses_readme_build_the_dll(tools, fmus, tmp_path):
    """LGPL-2.1 relinking for the Windows binary: steps 2 and 3 of its section in
    documentation/licenses/README.txt, run with the cross compiler against the Windows archives,
    give a DLL with the same exports and imports as the shipped one, which runs under wine."""
    _need(shutil.which(OBJDUMP), OBJDUMP, "binutils-mingw-w64-x86-64")
    _need_bdf()
    path, unzipped = fmus["rig-bdf", "2.0"]
    readme = (unzipped / "documentation" / "licenses" / "README.txt").read_text()
    section = readme[readme.index("Windows x86-64"):]
    steps = section[section.index("2. Compile"):section.index("4. Put")].replace("\\\n", " ")
    commands = [line.strip() for line in steps.splitlines() if line.strip().startswith("$CC")]
    assert len(commands) >= 8 and "rig.dll" in commands[-1]
    shutil.copytree(unzipped / "sources", tmp_path / "sources")
    libs = bdf_libraries_for(plat.WINDOWS).libs
    env = dict(os.environ, CC=MINGW, PREFIX=str(libs.root))
    for cmd in commands:
        subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=env, check=True)
    shipped = unzipped / "binaries" / "win64" / "rig.dll"
    assert _exports(tmp_path / "rig.dll") == _exports(shipped)
    _, exe, wine, wenv = tools
    md = read_model_description(path)
    args = ["2", "cs", md.guid, str(len(md.modelVariables)), str(md.numberOfContinuousStates), "0.001", "50"]
    relinked = _trace([wine, str(exe), str(tmp_path / "rig.dll"), *args], wenv)
    assert np.allclose(relinked, _trace([wine, str(exe), str(shipped), *args], wenv), rtol=1e-12, atol=0)


@pytest.mark.slow
def test_the_windows_self_test_runs_under_wine_or_says_it_did_not(monkeypatch, capsys):
    """The cross-built SUNDIALS/KLU's self-test: a failing run (here a runner that exits 1) is a
    one-line error naming the platform; without wine64 the archives are used, linked but not run,
    and a notice says so."""
    import hydroflex.fmi.export as export
    _need(shutil.which(MINGW), "the mingw-w64 cross compiler " + MINGW, "gcc-mingw-w64-x86-64")
    _need_bdf()
    monkeypatch.setattr(export, "_BDF", {})
    monkeypatch.setattr(export, "runner", lambda target: plat.Runner(("false",), None))
    with pytest.raises(RuntimeError, match=r"^platform windows: the static SUNDIALS 6\.4\.1.* fails its self-test") as err:
        bdf_libraries_for(plat.WINDOWS)
    assert "\n" not in str(err.value)
    monkeypatch.setattr(export, "_BDF", {})
    monkeypatch.setattr(export, "runner", lambda target: None)
    capsys.readouterr()
    assert Path(bdf_libraries_for(plat.WINDOWS).libs.cc).name == MINGW
    assert "self-test not run (no wine64 here)" in capsys.readouterr().err


# ----------------------------------------------------------------------------------- options (no compiler run)

def test_a_windows_binary_without_its_compiler_is_a_one_line_error_naming_it(monkeypatch):
    monkeypatch.setattr(plat, "WINDOWS", plat.Platform("windows", "no-such-mingw-gcc", "win64", "x86_64-windows",
                                                        ".dll", (), (), "gcc-mingw-w64-x86-64"))
    for choice in ("windows", "all"):
        with pytest.raises(RuntimeError, match=r"platform windows: the C compiler 'no-such-mingw-gcc' is not found "
                                               r"\(Debian package gcc-mingw-w64-x86-64\)"):
            plat.platforms(choice)
    assert [t.name for t in plat.platforms("auto")] == ["linux"]       # auto: what is found
    with pytest.raises(ValueError, match="platform .* must be one of auto, linux, windows, all, not 'macos'"):
        plat.platforms("macos")


def test_the_cli_names_the_missing_compiler(monkeypatch, tmp_path, capsys):
    from hydroflex.cli import main
    monkeypatch.setattr(plat, "WINDOWS", plat.Platform("windows", "no-such-mingw-gcc", "win64", "x86_64-windows",
                                                        ".dll", (), (), "gcc-mingw-w64-x86-64"))
    assert main(["export", "prop-controller", "--platform", "windows", "--out", str(tmp_path / "c.fmu")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no-such-mingw-gcc" in err and "gcc-mingw-w64-x86-64" in err, err
    assert not (tmp_path / "c.fmu").exists()


def test_the_bdf_solver_without_its_windows_build_is_refused_naming_the_platform(monkeypatch, tmp_path):
    """Where the static SUNDIALS/KLU cannot be built for Windows (here: no cmake), asking for the
    BDF solver with a Windows binary is a one-line error naming the platform and the cause,
    before any build, and writes nothing."""
    import hydroflex.fmi.export as export
    from hydroflex.fmi.static_libs import StaticBuildError

    # a compiler that is found (gcc stands in for mingw); the archives' build fails
    monkeypatch.setattr(plat, "WINDOWS", plat.Platform("windows", "gcc", "win64", "x86_64-windows", ".dll", (), (),
                                                        "gcc-mingw-w64-x86-64"))

    def no_cmake(cc, **kw):
        raise StaticBuildError("build_static_libs: cmake is not found (Debian package cmake, or pip install cmake)")
    monkeypatch.setattr(export, "build_static_libs", no_cmake)
    monkeypatch.setattr(export, "_BDF", {})                  # nothing found earlier in this process
    from hydroflex.compile import compile_model
    cm = compile_model(load_model("rig"))
    with pytest.raises(RuntimeError, match=r"^cs_solver='bdf': platform windows: build_static_libs: cmake is not "
                                           r"found") as err:
        export_model(cm, tmp_path / "r.fmu", "3.0", "cs", cs_solver="bdf", platform="windows")
    assert "\n" not in str(err.value)
    assert not (tmp_path / "r.fmu").exists()
    with pytest.raises((ModelError, ValueError)):
        export_model(cm, tmp_path / "r.fmu", "3.0", "cs", platform="macos")
