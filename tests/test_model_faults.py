"""Issue 25 items 5, 6 and 9: singular and odd models, exact CSV, inputs and parameters."""
import contextlib
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import hydroflex
from hydroflex import Component, ModelError, System, Var, compile_model, der, simulate
from hydroflex.initialize import InitializationError


def test_csv_round_trips_every_float_bit_for_bit(tmp_path):
    """t0 = 1e6 with dt = 1e-4: %.10g wrote 11 distinct time stamps for 101 rows; every float
    column must read back (numpy) to the very same doubles."""
    ds = simulate(hydroflex.load_model("rig"), t0=1e6, t_end=1e6 + 0.01, dt=1e-4)
    path = hydroflex.to_csv(ds, tmp_path / "rig.csv")
    back = pd.read_csv(path)
    t = back["time"].to_numpy()
    assert len(t) == 101 and np.unique(t).size == 101
    for name in ["time", "x", "v", "p"]:
        want = ds[name].values.astype(float)
        np.testing.assert_array_equal(back[name].to_numpy().view(np.int64), want.view(np.int64))
    # numpy's own reader too (an independent parser)
    raw = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(raw[:, 0].view(np.int64), ds["time"].values.view(np.int64))


# ----------------------------------------------------------------------------- item 5


def _pair(second, first=None):
    """x' = -x with two algebraic equations in y, z (``first``: y + z == 1)."""
    class Pair(Component):
        x = Var(1.0)
        y = Var(0.0)
        z = Var(0.0)

        def equations(self):
            yield der(self.x) == -self.x
            yield first(self) if first else self.y + self.z == 1
            yield second(self)
    s = System("pair")
    s.add(c=Pair())
    return s


@pytest.mark.parametrize("alias", [True, False])
def test_dependent_algebraic_equations_are_named_at_initialisation(alias):
    """y + z = 1 with 2y + 2z = 2 simulated to y = -inf, z = inf with no error; now the
    initialisation refuses it and names the dependent equation(s)."""
    s = _pair(lambda c: 2 * c.y + 2 * c.z == 2)
    with pytest.raises(InitializationError, match="singular at the initial point") as err:
        simulate(compile_model(s, alias=alias), t_end=0.01, dt=1e-3)
    text = str(err.value)
    assert "c (Pair)" in text and "2" in text and "c.z" in text
    if not alias:           # both equations stay in the algebraic part: both are named
        assert text.count("c (Pair):") == 2


def test_regular_but_badly_scaled_algebraic_part_is_not_refused():
    """1e9*y + z = 1, y - 1e-9*z = 0 (coefficients twelve decades apart, determinant -2):
    y = 0.5e-9, z = 0.5 analytically; the rank check must let it through."""
    s = _pair(lambda c: c.y - 1e-9 * c.z == 0, lambda c: 1e9 * c.y + c.z == 1)
    ds = simulate(compile_model(s, alias=False), t_end=0.01, dt=1e-3)
    np.testing.assert_allclose(ds["c.z"].values, 0.5, rtol=1e-12)
    np.testing.assert_allclose(ds["c.y"].values, 0.5e-9, rtol=1e-12)


def test_a_constant_equation_compiles():
    """A component whose only equation is y == 3.0 failed with CasADi's 'jacobian' not
    defined for DM."""
    class Three(Component):
        y = Var(0.0)

        def equations(self):
            yield self.y == 3.0
    s = System("three")
    s.add(c=Three())
    ds = simulate(s, t_end=0.01, dt=1e-3)
    assert ds.sizes["time"] == 11 and np.all(ds["c.y"].values == 3.0)


@pytest.mark.parametrize("name", ["time", "run", "status", "error", "warning"])
def test_reserved_output_names_are_refused_at_declaration(name):
    s = System("named")
    s.add(c=Component())
    with pytest.raises(ModelError, match=f"named: output '{name}' would clash"):
        s.output(name, 1.0)


def test_wrong_argument_types_are_named():
    with pytest.raises(TypeError, match=r"compile_model\(system\): expected a System, not str "
                                        r"'rig'.*load_model"):
        compile_model("rig")
    with pytest.raises(TypeError, match="params: key 5 \\(int\\) is not a parameter path"):
        simulate(hydroflex.load_model("rig"), t_end=0.01, dt=1e-3, params={5: 1.0})


# ----------------------------------------------------------------------------- item 9
def _cli(*args, env=None):
    """A real second process: ``hydroflex ARGS`` -> (exit code, stdout, stderr)."""
    run = subprocess.run([sys.executable, "-m", "hydroflex.cli", *args], capture_output=True,
                         text=True, env={**os.environ, **(env or {})}, timeout=600)
    return run.returncode, run.stdout, run.stderr


@pytest.mark.parametrize("value", [np.inf, -np.inf, np.nan])
def test_non_finite_parameters_are_refused_by_name(value):
    with pytest.raises(ModelError, match="parameter load.m"):
        simulate(hydroflex.load_model("rig"), t_end=0.01, dt=1e-3, params={"load.m": value})
    with pytest.raises(ModelError, match="load.m"):
        hydroflex.load_model("rig").load.set(m=value)


def test_cli_refuses_inf_like_minus_inf(tmp_path):
    code, _, err = _cli("--quiet", "simulate", "rig", "--t-end", "0.01", "--set", "load.m=inf",
                        "--out", str(tmp_path / "r.csv"))
    assert code == 2 and err.strip() == ("hydroflex: error: parameter load.m = inf is not "
                                         "finite; give a finite number")
    assert not (tmp_path / "r.csv").exists()


def test_input_table_that_starts_after_the_run_is_refused_by_name():
    from hydroflex.components import SignalFlowSource, Volume
    s = System("fill")
    s.add(src=SignalFlowSource(), vol=Volume(V=1e-3, start={"p": 10e5}))
    s.connect(s.src.port, s.vol.port)
    with pytest.raises(ModelError, match=r"input src.Q_set.u: its table starts at t = 0.5 s, "
                                         r"after the run's start 0 s"):
        simulate(s, t_end=1.0, dt=0.01, inputs={"src.Q_set.u": ([0.5, 1.0], [1e-5, 1e-5])})
    # covering the start is accepted (and a later start t0 is judged against t0)
    simulate(s, t_end=1.0, dt=0.01, inputs={"src.Q_set.u": ([0.0, 1.0], [1e-5, 1e-5])})
    simulate(s, t0=0.5, t_end=1.0, dt=0.01, inputs={"src.Q_set.u": ([0.5, 1.0], [1e-5, 1e-5])})


def test_solver_lines_go_into_the_error_not_onto_the_terminal(tmp_path):
    """spring.c = 1e300: CVODES fails at t = 0 and SUNDIALS prints "At t = 0 repeated
    recoverable right-hand side function errors." on fd 2; with --quiet stderr must hold the
    one error line only, and that line carries SUNDIALS's words."""
    code, _, err = _cli("--quiet", "simulate", "rig", "--t-end", "0.05", "--set",
                        "spring.c=1e300", "--out", str(tmp_path / "r.csv"))
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hydroflex: error: rig: the CVODES solver "
                                                   "failed")
    assert "It printed: At t = 0 repeated recoverable right-hand side function errors" in err


def test_failing_sweep_runs_keep_the_solver_lines_in_their_recorded_error(tmp_path):
    from hydroflex.sweep import open_sweep
    out = tmp_path / "sw"
    code, stdout, err = _cli("--quiet", "sweep", "rig", "--grid", "spring.c=1e300,1e5",
                             "--t-end", "0.05", "--executor", "serial", "--out", str(out))
    assert code == 0 and "1 ok, 1 failed" in stdout
    assert "Function rig_cvodes" not in err and "right-hand side" not in err
    ds = open_sweep(out)
    assert list(ds["status"].values) == ["failed", "ok"]
    assert "It printed: At t = 0 repeated recoverable" in str(ds["error"].values[0])


@pytest.fixture
def full_tmpfs(tmp_path):
    """A real full file system: a 256 KiB tmpfs filled to the last block (root only)."""
    where = tmp_path / "full"
    where.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    run = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(where)],
                         capture_output=True, text=True)
    if run.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {run.stderr.strip()}")
    try:
        fd = os.open(where / "fill", os.O_WRONLY | os.O_CREAT)
        with contextlib.suppress(OSError):      # until ENOSPC
            while True:
                os.write(fd, b"\0" * 4096)
        os.close(fd)
        yield where
    finally:
        subprocess.run(["umount", str(where)], check=True)


def test_native_build_on_a_full_tmpdir_gives_gccs_reason(full_tmpfs):
    """gcc's own output on a full TMPDIR -> compiler_reason: the fatal error with the path
    it could not write, never the source excerpt or an empty reason."""
    from hydroflex.native import compiler_reason
    src = full_tmpfs.parent / "x.c"
    src.write_text("double f(double x) { return x * x; }\n" * 1 + "".join(
        f"double g{k}(double x) {{ return x + {k}; }}\n" for k in range(3000)))
    run = subprocess.run(["gcc", "-shared", "-fPIC", str(src), "-o", str(src.with_suffix(".so"))],
                         capture_output=True, text=True, env={**os.environ,
                                                              "TMPDIR": str(full_tmpfs)})
    assert run.returncode != 0
    reason = compiler_reason(run.stderr)
    assert "No space left on device" in reason and str(full_tmpfs) in reason
    assert not reason.startswith("|") and "| }" not in reason


def test_export_with_a_full_tmpdir_builds_where_it_can_and_leaves_nothing(full_tmpfs, tmp_path):
    """TMPDIR on a full disk: Python's tempfile takes the next usable temporary directory for
    the build, and gcc writes its own temporary files into that private build directory
    (hydroflex.fmi.export), so the export succeeds; the full disk gets nothing. (Where the
    FMU itself cannot be written, the error names its path: test_faults.)"""
    code, _, err = _cli("--quiet", "export", "rig", "--out", str(tmp_path / "rig.fmu"),
                        env={"TMPDIR": str(full_tmpfs)})
    assert code == 0, err
    assert (tmp_path / "rig.fmu").is_file()
    assert not [p for p in full_tmpfs.iterdir() if p.name.startswith(("hydroflex_", "cc"))]


def test_capture_takes_c_level_and_python_writes_and_restores_fd_2():
    """In a second process: writes to fd 2 from C (libc's dprintf) and from Python inside
    ``captured()`` land in its text, nested captures see their own part, and after it fd 2
    is the terminal's again (the parent reads the child's real stderr)."""
    child = """
import ctypes, sys
from hydroflex.solver_output import captured, relevant
libc = ctypes.CDLL(None)
with captured() as outer:
    libc.dprintf(2, b"[IDAS ERROR] from C\\n")
    print("from python", file=sys.stderr)
    with captured() as inner:
        libc.dprintf(2, b"inner line\\n")
        libc.dprintf(2, b"inner line\\n")
libc.dprintf(2, b"after the capture\\n")
print(repr(outer.text))
print(repr(relevant(inner.text)))
"""
    run = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    outer, inner = run.stdout.splitlines()
    assert outer == repr("[IDAS ERROR] from C\nfrom python\ninner line\ninner line\n")
    assert inner == repr(["inner line (x2)"])
    assert run.stderr == "after the capture\n"


def test_solver_lines_of_a_run_that_gets_through_become_one_warning():
    """load.m = 1e-300: CVODES stalls ("t + h = t") but restarting at every output point gets
    through; SUNDIALS's lines then travel as a SolverOutputWarning (a sweep records it in its
    warning variable) instead of being printed or lost."""
    from hydroflex.integrate import SolverOutputWarning
    with pytest.warns(SolverOutputWarning, match=r"t \+ h = t on the next step.*\(x\d+\)"):
        ds = simulate(hydroflex.load_model("rig"), t_end=0.05, dt=1e-3,
                      params={"load.m": 1e-300})
    assert ds.sizes["time"] == 51
