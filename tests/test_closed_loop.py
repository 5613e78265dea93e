"""Sampled-data closed loop: against an independent scipy implementation, ZOH timing,
mapaccum vs Python loop, parameters without rebuilding, failures with partial results; each
physics check on both engines (the compiled C loop and the CasADi functions)."""
import json

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hydroflex as hf
from hydroflex import Component, ModelError, SimulationError, System, Var, compile_model, der
from hydroflex.components import (Damper, Fixed, Force, Mass, Orifice, SignalFlowSource, Spring,
                                  Tank, Volume)
from hydroflex.components.control import PID, LowPass
from hydroflex.components.signals import RealInput
from hydroflex.discrete import Controller, sensitivity_name, simulate_closed_loop
from hydroflex.native import available

NATIVE, WHY_NOT = available()
ENGINES = [pytest.param("native", marks=pytest.mark.skipif(not NATIVE, reason=WHY_NOT)), "casadi"]

M, C, D = 10.0, 100.0, 20.0
GAINS = dict(kp=200.0, ki=300.0, kd=20.0, Tf=0.01, lo=-60.0, hi=60.0)
TS, DT = 0.02, 1e-3
REF = {"t": [0.0, 0.2], "v": [0.0, 0.1], "hold": True}        # position reference [m]
T_DIST = 1005 * DT                                          # mid-sample, exactly on the dt grid
DIST = {"t": [0.0, T_DIST], "v": [0.0, -30.0], "hold": True}  # disturbance force [N]


def msd():
    s = System("msd")
    s.add(mass=Mass(m=M), force=Force(), dist=Force(), spring=Spring(c=C), damper=Damper(d=D),
          ground=Fixed())
    s.connect(s.force.flange, s.dist.flange, s.mass.flange, s.spring.flange_b, s.damper.flange_b)
    s.connect(s.ground.flange, s.spring.flange_a, s.damper.flange_a)
    s.output("x", s.mass.s, "m", "position")
    return s


def pid_controller(**gains):
    c = Controller("pos", Ts=TS)
    ref, x = c.input("ref", "m", default=0.0), c.input("x", "m")
    c.output("F", c.add("pid", PID(**(gains or GAINS)), ref - x), "N")
    return c


def run(loop="mapaccum", engine="casadi", **kw):
    args = dict(t_end=2.0, dt=DT, connect={"F": "force.f.u"}, measure={"x": "x"},
                inputs={"ref": REF, "dist.f.u": DIST}, rtol=1e-10, atol=1e-10, loop=loop,
                engine=engine)
    args.update(kw)
    return simulate_closed_loop(kw.pop("plant", msd()), kw.pop("ctrl", pid_controller()),
                                **{k: v for k, v in args.items() if k not in ("plant", "ctrl")})


def scipy_reference(t_end=2.0):
    """The same loop written independently: the plant ODE with solve_ivp between the samples
    (and the disturbance step), the discrete PID (forward-Euler I, filtered D, clamping) in
    Python."""
    g = GAINS
    N = int(round(t_end / TS))
    tk = TS * np.arange(N + 1)
    y = np.zeros(2)
    I, Dd, e_prev = 0.0, 0.0, None
    ts, xs, Fs = [0.0], [0.0], []
    for k in range(N):
        e = (0.1 if tk[k] >= 0.2 else 0.0) - y[0]
        e_prev = e if e_prev is None else e_prev
        Dd = (g["Tf"] * Dd + g["kd"] * (e - e_prev)) / (g["Tf"] + TS)
        u = g["kp"] * e + I + Dd
        F = min(max(u, g["lo"]), g["hi"])
        if not ((u > g["hi"] and e > 0) or (u < g["lo"] and e < 0)):
            I += g["ki"] * TS * e
        e_prev = e
        Fs.append(F)
        cuts = [tk[k], *[b for b in (T_DIST,) if tk[k] < b < tk[k + 1]], tk[k + 1]]
        for a, b in zip(cuts[:-1], cuts[1:]):
            fd = -30.0 if a >= T_DIST else 0.0
            rhs = lambda t, s: [s[1], (F + fd - C * s[0] - D * s[1]) / M]
            grid = np.clip(np.arange(round(a / DT) + 1, round(b / DT) + 1) * DT, a, b)
            sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=grid)
            y = sol.y[:, -1]
            ts += list(sol.t)
            xs += list(sol.y[0])
    return np.array(ts), np.array(xs), np.array(Fs)


@pytest.mark.parametrize("engine", ENGINES)
def test_pid_position_loop_matches_an_independent_scipy_loop(engine):
    ds = run(engine=engine)
    assert ds.attrs["engine"] == engine
    t, x, F = scipy_reference()
    np.testing.assert_allclose(ds.time.values, t, atol=1e-12)
    assert np.max(np.abs(ds["x"].values - x)) < 1e-7 * np.ptp(x)
    m = round(TS / DT)
    np.testing.assert_allclose(ds["pos.F"].values[:-1:m], F, atol=1e-6 * 60)
    assert ds["pos.F"].attrs["units"] == "N" and ds["pos.F"].attrs["sample_time"] == TS
    assert ds.attrs["controller"] == "pos"
    assert {"pos.ref", "pos.x", "pos.pid", "pos.pid.I", "pos.pid.D"} <= set(ds.data_vars)
    assert abs(float(ds["x"].sel(time=1.0)) - 0.1) < 5e-3     # tracks before the disturbance
    assert ds.attrs["solver_restarts_inside_samples"] == 1     # at the mid-sample table step


@pytest.mark.skipif(not NATIVE, reason=WHY_NOT)
def test_gain_sensitivities_match_differences_of_the_independent_scipy_loop(monkeypatch):
    """d x(t) / d kp and d x(t) / d ki of the PID loop (IDAS forward sensitivities through the
    plant, the controller step's derivative at each sample, the mid-sample restart) against
    central differences of scipy_reference."""
    ds = run(engine="native", sensitivities=["pid.kp", "pos.pid.ki"])
    assert ds.attrs["engine"] == "native"
    for q in ("kp", "ki"):
        name = sensitivity_name("x", f"pos.pid.{q}")
        assert ds[name].attrs["with_respect_to"] == f"pos.pid.{q}"
        h = 1e-4 * GAINS[q]
        monkeypatch.setitem(GAINS, q, GAINS[q] + h)
        up = scipy_reference()[1]
        monkeypatch.setitem(GAINS, q, GAINS[q] - 2 * h)
        down = scipy_reference()[1]
        monkeypatch.setitem(GAINS, q, GAINS[q] + h)
        fd = (up - down) / (2 * h)
        assert np.max(np.abs(fd)) > 1e-5                       # x does depend on the gain
        assert np.max(np.abs(ds[name].values - fd)) < 1e-6 * np.max(np.abs(fd))
    plain = run(engine="native")
    assert np.max(np.abs(plain["x"].values - ds["x"].values)) < 1e-9


def test_sensitivities_need_the_native_engine_and_a_named_parameter():
    with pytest.raises(ModelError, match="native engine"):
        run(engine="casadi", sensitivities=["pid.kp"])
    with pytest.raises(ModelError, match="no parameter 'pid.kq'.*pid.kp"):
        run(engine="native" if NATIVE else "auto", sensitivities=["pid.kq"])


@pytest.mark.parametrize("engine", ENGINES)
def test_commands_are_held_between_samples(engine):
    ds = run(t_end=0.6, engine=engine)
    m = round(TS / DT)
    u = ds["force.f.u"].values
    jumps = np.flatnonzero(np.diff(u) != 0) + 1
    assert jumps.size > 5 and np.all(jumps % m == 0)          # changes only at t = k*Ts
    np.testing.assert_array_equal(u, ds["pos.F"].values)      # the plant sees the held command
    # the command at t_k uses the measurement at t_k: before the reference step it is zero
    assert np.all(u[:round(0.2 / DT)] == 0) and u[round(0.2 / DT)] > 0


def test_mapaccum_and_python_loop_agree():
    a, b = run(), run(loop="python")
    assert b.attrs["loop"] == "python" and a.attrs["engine"] == b.attrs["engine"] == "casadi"
    for name in ("x", "mass.v", "pos.F", "pos.pid.I"):
        np.testing.assert_allclose(a[name].values, b[name].values, rtol=1e-12, atol=1e-14)


def test_parameters_change_without_rebuilding():
    plant, ctrl = msd(), pid_controller()
    model = compile_model(plant)
    a = run(plant=plant, ctrl=ctrl, t_end=1.0)
    n_cache, f = len(model.cache), ctrl.function()
    b = run(plant=plant, ctrl=ctrl, t_end=1.0, controller_params={"pid.kp": 50.0},
            params={"mass.m": 20.0})
    assert len(model.cache) == n_cache and ctrl.function() is f
    assert json.loads(b.attrs["controller_parameters"])["pid.kp"] == 50.0
    assert float(b["x"][300]) < float(a["x"][300])            # softer and heavier: slower


class Blowup(Component):
    """der(x) = u*x^2: finite-time blow-up under a constant positive command."""

    u = RealInput()
    x = Var(1.0, doc="state that escapes to infinity")

    def equations(self):
        yield der(self.x) == self.u.u * self.x ** 2


@pytest.mark.parametrize("engine, loop", [
    pytest.param("native", "mapaccum", marks=pytest.mark.skipif(not NATIVE, reason=WHY_NOT)),
    ("casadi", "mapaccum"), ("casadi", "python")])
def test_failing_closed_loop_reports_time_and_keeps_the_partial_result(engine, loop):
    s = System("blow")
    s.add(b=Blowup())
    c = Controller("c", Ts=TS)
    c.output("u", ca.if_else(c.time >= 0.5, 1.0, 0.0))       # x(t) = 1/(1.5 - t) after 0.5 s
    with pytest.raises(SimulationError) as info:
        simulate_closed_loop(s, c, t_end=3.0, dt=DT, connect={"u": "b.u.u"}, measure={},
                             loop=loop, engine=engine)
    err = info.value
    assert 1.4 < err.t_reached < 1.5 and "t = 1.4" in str(err)
    part = err.partial
    assert part.time.values[-1] == pytest.approx(err.t_reached)
    t = part.time.values
    np.testing.assert_allclose(part["b.x"].values[t < 1.4], 1 / (1.5 - np.maximum(t[t < 1.4], 0.5)),
                               rtol=1e-3)
    assert part["c.u"].values[-1] == 1.0 and part.attrs["failed"] == 1
    assert "b.x" in str(err)


@pytest.mark.parametrize("engine", ENGINES)
def test_hydraulic_pressure_control_settles_on_the_orifice_law(engine):
    """A PI flow command holds a 1 l volume at 50 bar against an orifice to tank; in steady
    state the source flow is the orifice flow Cd*A*sqrt(2*dp/rho)."""
    s = System("vol")
    s.add(src=SignalFlowSource(), vol=Volume(V=1e-3), ori=Orifice(A=2e-6), tank=Tank())
    s.connect(s.src.port, s.vol.port, s.ori.a)
    s.connect(s.ori.b, s.tank.port)
    c = Controller("pc", Ts=TS)
    p = c.add("gma", LowPass(0.02, init=0.0), c.input("p", "Pa"))
    e = (c.param("p_set", 50e5, "Pa") - p) / 1e5                # error in bar
    c.output("Q", c.add("pi", PID(kp=2e-6, ki=2e-5, lo=0.0, hi=1e-3), e), "m^3/s")
    ds = simulate_closed_loop(s, c, t_end=4.0, connect={"Q": "src.Q_set.u"},
                              measure={"p": "vol.p"}, engine=engine)
    model = compile_model(s)
    rho, Cd = (model.params[model.param_index(k)].start for k in ("ori.rho", "ori.Cd"))
    dp = float(ds["vol.p"][-1]) - float(ds["tank.port.p"][-1])
    assert float(ds["vol.p"][-1]) == pytest.approx(50e5, rel=1e-3)
    assert float(ds["src.Q_set.u"][-1]) == pytest.approx(Cd * 2e-6 * np.sqrt(2 * dp / rho), rel=2e-3)
    assert ds["pc.gma"].attrs["units"] == "1" and ds.time.values[1] == pytest.approx(1e-3)


class Implicit(Component):
    """der(x) = y - x with y^3 + y = u: an algebraic variable left for IDAS."""

    u = RealInput()
    x = Var(0.0)
    y = Var(0.0)

    def equations(self):
        yield der(self.x) == self.y - self.x
        yield self.y ** 3 + self.y == self.u.u


@pytest.mark.parametrize("engine", ENGINES)
def test_dae_plant_with_idas(engine):
    s = System("imp")
    s.add(i=Implicit())
    model = compile_model(s)
    c = Controller("c", Ts=TS)
    c.output("u", 2.0 + 0 * c.input("x"))                     # a constant command
    ds = simulate_closed_loop(s, c, t_end=1.0, connect={"u": "i.u.u"}, measure={"x": "i.x"},
                              rtol=1e-9, atol=1e-9, engine=engine)
    ref = hf.simulate(s, t_end=1.0, dt=1e-3, inputs={"i.u.u": 2.0}, rtol=1e-9, atol=1e-9)
    if model.is_ode:
        pytest.skip("the compiler solved the cubic explicitly")
    np.testing.assert_allclose(ds["i.x"].values[1:], ref["i.x"].values[1:], atol=1e-7)


def test_bad_wiring_is_named():
    with pytest.raises(ModelError, match="no input 'force.f'"):
        run(connect={"F": "force.f"})
    with pytest.raises(ModelError, match="no output or variable 'mass.xx'"):
        run(measure={"x": "mass.xx"})
    with pytest.raises(ModelError, match="no output 'G'"):
        run(connect={"G": "force.f.u"})
    with pytest.raises(ModelError, match="neither a plant input"):
        run(inputs={"joystick": 1.0})
    with pytest.raises(ModelError, match="whole number of Ts"):
        run(t_end=1.01)
    c = Controller("pos", Ts=TS)
    c.output("F", c.input("x", "m") + c.input("need"))
    with pytest.raises(ModelError, match=r"\['need'\] are neither measured"):
        run(ctrl=c, inputs={})
