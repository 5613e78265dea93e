"""Simulation: the rig against independent implementations, DAEs, inputs, results, failures."""
import json
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import hydroflex
from hydroflex import Component, SimulationError, System, Var, compile_model, der, simulate
from hydroflex.bench.references import rig_scipy
from hydroflex.components import Orifice, PressureSource, SignalFlowSource, Volume


def test_rig_agrees_with_independent_scipy_implementation():
    ds = simulate(hydroflex.load_model("rig"), t_end=10.0, dt=1e-3, rtol=1e-8, atol=1e-8)
    t, Y = rig_scipy(t_end=10.0, dt=1e-3, method="BDF", rtol=1e-8)
    for k, name in enumerate(["x", "v", "p"]):
        scale = np.ptp(Y[k])
        # measured 1.2e-7 of the range (x; v and p 1e-7) on x86-64: both integrators at rtol
        # 1e-8 (at rtol 1e-10 both they agree to 7e-9, so this is their global error); x8
        # margin.  The air term from B_o instead of the effective B is 8e-6 (x), 9e-4 (p).
        assert np.max(np.abs(ds[name].values - Y[k])) < 1e-6 * scale, name


def test_rig_idas_and_cvodes_agree():
    rig = hydroflex.load_model("rig")
    a = simulate(rig, t_end=2.0, dt=1e-3, solver="cvodes", rtol=1e-8, atol=1e-8)
    b = simulate(rig, t_end=2.0, dt=1e-3, solver="idas", rtol=1e-8, atol=1e-8)
    for name in ("x", "v", "p"):
        # measured 1.5e-7 of the range (p; x 3e-8) on x86-64, both at rtol 1e-8; x13 margin
        assert np.max(np.abs(a[name].values - b[name].values)) < 2e-6 * np.ptp(a[name].values)


def test_parameters_change_without_rebuilding():
    rig = hydroflex.load_model("rig")
    a = simulate(rig, t_end=0.2, dt=1e-3)
    model = compile_model(rig)
    n_cached = len(model.cache)
    b = simulate(rig, t_end=0.2, dt=1e-3, params={"orifice.A": 2e-5})
    assert compile_model(rig) is model and len(model.cache) == n_cached
    # twice the orifice area fills the chamber faster
    assert float(b["x"][50]) > float(a["x"][50])
    assert json.loads(b.attrs["parameters"])["orifice.A"] == 2e-5


def test_dataset_has_units_and_writes_csv_and_netcdf(tmp_path):
    ds = simulate(hydroflex.load_model("rig"), t_end=0.1, dt=1e-3)
    assert ds["p"].attrs["units"] == "Pa" and ds["cylinder.x"].attrs["units"] == "m"
    assert "nsteps" in json.loads(ds.attrs["solver_stats"])
    df = ds.to_dataframe()
    assert "orifice.q" in df.columns and len(df) == 101
    csv = hydroflex.to_csv(ds, tmp_path / "rig.csv")
    header = csv.read_text().splitlines()[0]
    assert header == "time,x,v,p"
    ds.to_netcdf(tmp_path / "rig.nc")
    back = xr.open_dataset(tmp_path / "rig.nc")
    np.testing.assert_allclose(back["p"], ds["p"])
    assert back["p"].attrs["units"] == "Pa"


def test_outputs_only_results_match_the_full_ones():
    rig = hydroflex.load_model("rig")
    full = simulate(rig, t_end=0.5, dt=1e-3)
    small = simulate(rig, t_end=0.5, dt=1e-3, variables="outputs")
    assert set(small.data_vars) == {"x", "v", "p"}
    for name in small.data_vars:
        np.testing.assert_array_equal(small[name].values, full[name].values)


def _fill_with_input():
    s = System("fill")
    s.add(src=SignalFlowSource(), vol=Volume(V=1e-3, B_o=1e9, B_h=1e12, alpha_air=1e-12,
                                             start={"p": 10e5}))
    s.connect(s.src.port, s.vol.port)
    return s


def test_inputs_as_linear_tables_and_steps():
    """p(t) = p0 + B/V * integral of Q: exact for a piecewise-linear flow table."""
    s = _fill_with_input()
    assert [v.path for v in compile_model(s).inputs] == ["src.Q_set.u"]
    # ramp 0 -> 1e-5 over 1 s, then a step down to 0 at t = 1 s
    ds = simulate(s, t_end=2.0, dt=0.01, rtol=1e-10, atol=1e-10,
                  inputs={"src.Q_set.u": ([0, 1, 1, 2], [0, 1e-5, 0, 0])})
    t = ds.time.values
    vol = np.where(t <= 1, 0.5e-5 * t ** 2, 0.5e-5)
    # measured 4e-10 on x86-64 at rtol 1e-10 (the integrator's error); x25 margin
    np.testing.assert_allclose(ds["vol.p"], 10e5 + 1e9 / 1e-3 * vol, rtol=1e-8)
    np.testing.assert_allclose(ds["src.Q_set.u"].sel(time=0.5), 0.5e-5)
    # piecewise-constant hold
    ds = simulate(s, t_end=2.0, dt=0.01, inputs={"src.Q_set.u": {"t": [0, 1], "v": [1e-5, 2e-5],
                                                                  "hold": True}})
    # a constant rate is integrated exactly: measured 1.5e-12 (rounding), x700 margin
    assert float(ds["vol.p"][-1]) == pytest.approx(10e5 + 1e12 * 3e-5, rel=1e-9)
    # callables
    ds = simulate(s, t_end=1.0, dt=0.01, inputs={"src.Q_set.u": lambda t: 1e-5})
    assert float(ds["vol.p"][-1]) == pytest.approx(10e5 + 1e12 * 1e-5, rel=1e-9)  # 4e-12
    with pytest.raises(hydroflex.ModelError, match="no input 'src.Q'"):
        simulate(s, 1.0, 0.1, inputs={"src.Q": 1.0})


def test_implicit_algebraic_loop_runs_on_idas():
    """Two orifices in series: the middle node pressure solves a nonlinear equation, so the
    model stays a DAE. Compared with scipy, solving that equation by brentq in the rhs."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq
    s = System("series")
    s.add(src=PressureSource(p=100e5), o1=Orifice(A=1e-6), o2=Orifice(A=2e-6),
          vol=Volume(V=1e-4, B_o=1e9, B_h=1e12, alpha_air=1e-12, start={"p": 10e5}))
    s.connect(s.src.port, s.o1.a)
    s.connect(s.o1.b, s.o2.a)
    s.connect(s.o2.b, s.vol.port)
    model = compile_model(s)
    assert not model.is_ode and model.z.numel() >= 1
    with pytest.raises(hydroflex.ModelError, match="CVODES needs an ODE"):
        simulate(s, 1.0, 0.01, solver="cvodes")
    ds = simulate(s, t_end=1.0, dt=0.01, rtol=1e-9, atol=1e-9)
    k = 0.7 * np.sqrt(2 / 850)
    q = lambda A, dp: k * A * dp / (dp * dp + 1e10) ** 0.25

    def rhs(t, y):
        pm = brentq(lambda pm: q(1e-6, 100e5 - pm) - q(2e-6, pm - y[0]), y[0], 100e5, xtol=1e-6)
        return [1e9 / 1e-4 * q(2e-6, pm - y[0])]
    ref = solve_ivp(rhs, (0, 1), [10e5], t_eval=ds.time.values, rtol=1e-10, atol=1e-3)
    # measured 5e-9 on x86-64 (IDAS at rtol 1e-9, scipy at 1e-10); x20 margin
    np.testing.assert_allclose(ds["vol.p"], ref.y[0], rtol=1e-7)


class Blowup(Component):
    """dx/dt = x^2, x(0) = 1: x = 1/(1 - t) leaves every bound at t = 1."""
    x = Var(1.0, max=1e6)

    def equations(self):
        yield der(self.x) == self.x ** 2


def test_failing_run_reports_time_and_keeps_partial_result():
    s = System("blowup")
    s.add(part=Blowup())
    with pytest.raises(SimulationError) as err:
        simulate(s, t_end=2.0, dt=0.01, rtol=1e-9, atol=1e-9)
    e = err.value
    assert 0.9 <= e.t_reached < 1.0
    assert "part.x" in str(e) and "t = 0.9" in str(e)
    part = e.partial
    assert float(part.time[-1]) == pytest.approx(e.t_reached)
    early = part.sel(time=slice(0, 0.95))         # before the error amplification 1/(1-t)^2
    np.testing.assert_allclose(early["part.x"], 1 / (1 - early.time.values), rtol=1e-5)


def test_main_api_and_model_list():
    assert "rig" in hydroflex.list_models()
    with pytest.raises(hydroflex.ModelError, match="no model 'rigg'"):
        hydroflex.load_model("rigg")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "hydroflex.cli", *args], capture_output=True,
                          text=True)


def test_cli_simulate_and_bad_set(tmp_path):
    r = _cli("models")
    assert r.returncode == 0 and "rig" in r.stdout
    out = tmp_path / "r.csv"
    r = _cli("simulate", "rig", "--t-end", "0.5", "--dt", "0.01", "--set", "orifice.A=2e-5",
             "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_text().startswith("time,x,v,p")
    for bad, word in [("orifice.A=-1", "orifice.A"), ("orifice.Q=1", "orifice.Q"),
                      ("cylinder.V0_a=-1e-4", "cylinder.V0_a"), ("orifice.A=abc", "orifice.A")]:
        r = _cli("simulate", "rig", "--set", bad, "--out", str(out))
        assert r.returncode != 0
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0], r.stderr


def test_simulate_accepts_a_shipped_model_name():
    by_name = simulate("rig", t_end=0.1, dt=1e-3)
    direct = simulate(hydroflex.load_model("rig"), t_end=0.1, dt=1e-3)
    np.testing.assert_array_equal(by_name["x"].values, direct["x"].values)


def test_cli_ctrl_c_prints_one_line_and_exits_130(monkeypatch, capsys, tmp_path):
    from hydroflex import cli

    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "cmd_simulate", interrupted)
    monkeypatch.setattr(cli, "cmd_sweep", interrupted)
    with pytest.raises(SystemExit) as exit_:
        sys.exit(cli.main(["simulate", "rig", "--out", str(tmp_path / "r.csv")]))
    assert exit_.value.code == 130
    assert capsys.readouterr().err == "hydroflex: interrupted\n"
    out = tmp_path / "sw"
    assert cli.main(["sweep", "rig", "--grid", "orifice.A=1e-5,2e-5", "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted" in err[0] and str(out) in err[0] \
        and "resume" in err[0]


def test_variables_read_later_equal_the_eager_values_and_survive_copies():
    """The Dataset defers the variables that are neither outputs nor bounded until they are read
    (hydroflex.results.result_dataset): each equals the eager evaluation of every variable
    (result_values) exactly, also after a pickle, a deep copy and a time slice."""
    import copy
    import pickle

    from hydroflex.results import result_values
    model = compile_model(hydroflex.load_model("rig"))
    ds = simulate(model, 0.5, 1e-3)
    grid = ds.time.values
    X = np.array([ds[fv.path].values for fv in model.states])
    empty = np.zeros((0, grid.size))
    V, Y = result_values(model, grid, X, empty, empty, model.param_values(None))
    copies = [pickle.loads(pickle.dumps(ds)), copy.deepcopy(ds)]
    for k, fv in enumerate(model.variables):
        for d in [ds] + copies:
            assert np.array_equal(d[fv.path].values, V[k]), fv.path
        assert np.array_equal(ds.isel(time=slice(10, 20))[fv.path].values, V[k][10:20])
    for k, (name, _, _) in enumerate(model.outputs):
        assert np.array_equal(ds[name].values, Y[k])
