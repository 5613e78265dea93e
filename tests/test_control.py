"""Discrete control blocks against their analytic responses and scipy's c2d/dlsim."""
import casadi as ca
import numpy as np
import pytest
from scipy import signal

from hydroflex import ModelError
from hydroflex.components.control import (GMA, PID, CommandShaper, Gain, HighPass, Hysteresis,
                                          LoadPressure, LowPass, OffDelay, OnDelay, RateLimiter,
                                          Saturation, StateMachine, Sum, TransferFunction, c2d,
                                          tf2ss)
from hydroflex.discrete import Controller

TS = 0.02


def run(block, u, n=None, params=None, Ts=TS, **inputs):
    """Response of one block fed by input u (an array, a constant or f(t)) over n samples."""
    c = Controller("c", Ts=Ts)
    names = ["u"] + sorted(inputs)
    syms = [c.input(k) for k in names]
    c.output("y", c.add("b", block, *syms))
    n = n or len(u)
    ds = c.simulate(n, inputs={"u": u, **inputs}, params=params)
    return ds["y"].values, ds


def steps(n):
    return np.arange(n)


@pytest.mark.parametrize("num,den", [([1.0], [0.17, 1.0]), ([0.17, 0.0], [0.17, 1.0]),
                                     ([2.0, 1.0], [1.0, 3.0, 100.0]),
                                     ([1.0, 0.5, 4.0], [1.0, 2.0, 30.0, 40.0])])
@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_c2d_matches_scipy_cont2discrete(num, den, method):
    numd, dend = c2d(num, den, TS, method)
    ref = signal.cont2discrete((num, den), TS, method={"zoh": "zoh", "tustin": "bilinear"}[method])
    np.testing.assert_allclose(dend, ref[1], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(numd, np.ravel(ref[0]), rtol=1e-9, atol=1e-12)


def test_tf2ss_realises_the_transfer_function():
    A, B, C, D = tf2ss([2.0, 1.0], [1.0, 3.0, 100.0])
    n, d = signal.ss2tf(A, B, C, D)
    np.testing.assert_allclose(np.ravel(n)[-2:], [2.0, 1.0])
    np.testing.assert_allclose(d, [1.0, 3.0, 100.0])
    with pytest.raises(ModelError, match="not proper"):
        tf2ss([1.0, 0.0, 0.0], [1.0, 1.0])


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")   # a 1e-17 leading zero
@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_transfer_function_block_equals_dlsim(method):
    num, den = [2.0, 1.0], [1.0, 3.0, 100.0]
    n = 100
    u = np.sin(7.0 * TS * steps(n)) + (steps(n) > 20)
    y, _ = run(TransferFunction(num, den, method), u)
    numd, dend = signal.cont2discrete((num, den), TS,
                                      method={"zoh": "zoh", "tustin": "bilinear"}[method])[:2]
    _, yref = signal.dlsim((np.ravel(numd), dend, TS), u)
    np.testing.assert_allclose(y, yref.ravel(), atol=1e-10)


def test_zoh_step_response_is_exact_at_the_samples():
    """ZOH discretisation: the step response at t = k*Ts equals the continuous one."""
    w, z = 12.0, 0.3
    n = 60
    y, _ = run(TransferFunction([w**2], [1.0, 2 * z * w, w**2], "zoh"), np.ones(n))
    t, yc = signal.step(([w**2], [1.0, 2 * z * w, w**2]), T=TS * steps(n))
    np.testing.assert_allclose(y, yc, atol=1e-10)


def test_high_pass_eq_6_2():
    """tau*s/(tau*s+1), tau = 0.17 s: ZOH step response exp(-k*Ts/tau) exactly; Tustin equals
    scipy's bilinear c2d; started in steady state a constant input (static load) gives 0."""
    n, tau = 60, 0.17
    y, ds = run(HighPass(init=0.0, method="zoh"), np.ones(n))
    np.testing.assert_allclose(y, np.exp(-TS * steps(n) / tau), atol=1e-12)
    assert float(ds.attrs["Ts"]) == TS
    u = np.r_[np.zeros(5), np.ones(n - 5)] + 0.3 * np.sin(steps(n))
    y, _ = run(HighPass(init=0.0), u)
    numd, dend = signal.cont2discrete(([tau, 0.0], [tau, 1.0]), TS, method="bilinear")[:2]
    np.testing.assert_allclose(y, signal.dlsim((np.ravel(numd), dend, TS), u)[1].ravel(), atol=1e-12)
    y, _ = run(HighPass(), np.full(n, 150e5))
    np.testing.assert_allclose(y, 0.0, atol=1e-6)


def test_low_pass_and_gma_eq_6_4():
    n, tau, a = 50, 0.1, 0.04
    y, _ = run(LowPass(tau, method="zoh", init=0.0), np.ones(n))
    np.testing.assert_allclose(y, 1 - np.exp(-TS * steps(n) / tau), atol=1e-12)  # delay: y(0)=0
    y, _ = run(LowPass(tau, method="euler", init=0.0), np.ones(n))
    np.testing.assert_allclose(y, 1 - (tau / (tau + TS)) ** (steps(n) + 1), atol=1e-12)
    y, _ = run(GMA(a, init=0.0), np.ones(n))                 # y(k) = (1-a) y(k-1) + a u(k)
    np.testing.assert_allclose(y, 1 - (1 - a) ** (steps(n) + 1), atol=1e-12)
    y, _ = run(GMA(), np.full(n, 42.0))                       # steady init: no transient
    np.testing.assert_allclose(y, 42.0)


def test_load_pressure_eq_6_1_is_zero_without_force():
    A_a, A_b = 2e-3, 1e-3
    lam = A_b / A_a
    pB = np.array([1e5, 50e5, 100e5])
    pA = pB * A_b / A_a                                       # force balance: p_A A_a = p_B A_b
    y, _ = run(LoadPressure(lam), pA, pB=pB)
    np.testing.assert_allclose(y, 0.0, atol=1e-6)
    y, _ = run(LoadPressure(lam), np.array([100e5]), pB=np.array([20e5]))
    assert y[0] == pytest.approx(2 * (100e5 - lam * 20e5) / (1 + lam))


def test_static_blocks():
    u = np.linspace(-3, 3, 7)
    np.testing.assert_allclose(run(Gain(2.5), u)[0], 2.5 * u)
    np.testing.assert_allclose(run(Saturation(-1, 2), u)[0], np.clip(u, -1, 2))
    np.testing.assert_allclose(run(Sum("+-"), u, v=np.ones(7))[0], u - 1)
    with pytest.raises(ModelError, match="signs"):
        Sum("+*")


def test_rate_limiter():
    n = 40
    u = np.r_[np.zeros(5), np.ones(n - 5)]
    y, _ = run(RateLimiter(rising=2.0, falling=4.0), u)       # 2/s: 0.04 per sample
    k = steps(n)
    np.testing.assert_allclose(y, np.clip(0.04 * (k - 4), 0, 1), atol=1e-12)
    y, _ = run(RateLimiter(rising=2.0, falling=4.0), 1 - u)   # steady start at 1, falls 0.08
    np.testing.assert_allclose(y, np.clip(1 - 0.08 * (k - 4), 0, 1), atol=1e-12)


def test_pid_proportional_integral_and_filtered_derivative():
    n, kp, ki, kd, Tf = 30, 2.0, 5.0, 0.3, 0.05
    k = steps(n)
    y, ds = run(PID(kp=kp, ki=ki), np.ones(n))                # forward-Euler integrator
    np.testing.assert_allclose(y, kp + ki * TS * k, atol=1e-12)
    r = 3.0                                                   # ramp error: D -> kd*r
    y, ds = run(PID(kp=0.0, kd=kd, Tf=Tf), r * TS * k)
    np.testing.assert_allclose(ds["b.D"], kd * r * (1 - (Tf / (Tf + TS)) ** k), atol=1e-12)


def test_pid_anti_windup():
    """Constant error 1 for 1 s, then -1: the clamped integrator stops at the limit and the
    output leaves saturation at once; without anti-windup it stays saturated for ~1 s;
    back-calculation settles at I = hi + 1/kb."""
    e = np.r_[np.ones(50), -np.ones(50)]
    hi = 0.5
    y_clamp, ds = run(PID(kp=0.0, ki=1.0, lo=-10, hi=hi, antiwindup="clamp"), e)
    assert ds["b.I"].values[49] == pytest.approx(hi, abs=1.01 * TS)
    assert y_clamp[52] < hi
    y_none, _ = run(PID(kp=0.0, ki=1.0, lo=-10, hi=hi, antiwindup=None), e)
    assert y_none[50 + 20] == hi                              # I = 1.0 still above hi
    kb = 5.0
    _, ds = run(PID(kp=0.0, ki=1.0, lo=-10, hi=hi, antiwindup="backcalc", kb=kb), np.ones(400))
    assert ds["b.I"].values[-1] == pytest.approx(hi + 1 / kb, rel=1e-6)


def test_command_shaper_fig_6_1():
    """Linear regime: the critically damped step response 1 - (1 + w t) exp(-w t);
    velocity, acceleration and position limits hold; braking never overshoots."""
    w, n = 10.0, 150
    t = TS * steps(n)
    y, ds = run(CommandShaper(w_c=w, init=0.0), np.full(n, 0.5))
    # the output at sample k is x(t_{k+1}) (the shaper integrates over the sample)
    np.testing.assert_allclose(y, 0.5 * (1 - (1 + w * (t + TS)) * np.exp(-w * (t + TS))), atol=5e-4)
    vmax, amax = 0.8, 6.0
    y, ds = run(CommandShaper(w_c=w, v_max=vmax, a_max=amax, init=0.0), np.full(n, 5.0))
    assert np.all(np.abs(ds["b.v"].values) <= vmax + 1e-12)
    assert np.all(np.abs(ds["b.a"].values) <= amax + 1e-12)
    assert y.max() <= 1.0 + 1e-9 and y[-1] == pytest.approx(1.0, abs=1e-3)   # position limit
    assert np.max(np.diff(y)) == pytest.approx(vmax * TS, rel=1e-6)          # ramps at v_max
    y, _ = run(CommandShaper(w_c=w, init=0.0), np.full(n, 0.5), params={"b.w_c": 5.0})
    assert y[20] < 0.5 * (1 - (1 + w * 0.42) * np.exp(-w * 0.42))            # slower, tunable


def test_on_and_off_delays():
    """Off-delay 0.1 s (valves close 0.1 s after the joystick returns) and on-delay 0.3 s,
    counted in samples: exact timing at Ts = 20 ms."""
    u = np.r_[np.zeros(5), np.ones(20), np.zeros(35)]         # true on samples 5..24
    y, _ = run(OffDelay(0.1), u)
    np.testing.assert_array_equal(y, np.r_[np.zeros(5), np.ones(25), np.zeros(30)])
    y, _ = run(OnDelay(0.3), u)
    np.testing.assert_array_equal(y, np.r_[np.zeros(20), np.ones(5), np.zeros(35)])
    y, _ = run(OffDelay(0.3), np.r_[0, 1, 0, 0, 1, np.zeros(25)])  # retriggered hold
    np.testing.assert_array_equal(y, np.r_[0, 1, 1, 1, np.ones(16), np.zeros(10)])


def test_hysteresis():
    u = np.array([0, 0.6, 1.1, 0.6, 0.1, -0.1, 0.5, 1.2])
    y, _ = run(Hysteresis(on=1.0, off=0.0), u)
    np.testing.assert_array_equal(y, [0, 0, 1, 1, 1, 0, 0, 1])


def test_state_machine_valve_logic():
    """closed -> equalise on joystick; -> open once |dp| < 10 bar; -> hold when the joystick
    returns; back to open if it moves again; closed 0.1 s after entering hold."""
    c = Controller("v", Ts=TS)
    j, dp = c.input("j"), c.input("dp", "Pa")
    on = ca.fabs(j) > 0.05
    sm = c.add("valve", StateMachine(
        ["closed", "equalise", "open", "hold"], initial="closed",
        transitions=[("closed", "equalise", on),
                     ("equalise", "open", ca.fabs(dp) < c.param("dp_open", 10e5)),
                     ("equalise", "closed", 1 - on),
                     ("open", "hold", 1 - on),
                     ("hold", "open", on),
                     ("hold", "closed", lambda m: m.after(c.param("t_close", 0.1)))],
        outputs={"open": {"open": 1, "hold": 1}}), j, dp)
    c.output("open", sm["open"])
    jv = np.r_[np.zeros(3), 0.5 * np.ones(10), np.zeros(10), 0.5, np.zeros(16)]
    dpv = np.r_[np.full(6, 30e5), np.full(34, 5e5)]
    ds = c.simulate(40, inputs={"j": jv, "dp": dpv})
    st = ds["valve.state"].values
    np.testing.assert_array_equal(st[:3], 0)
    np.testing.assert_array_equal(st[3:6], 1)                 # equalising until dp < 10 bar
    np.testing.assert_array_equal(st[6:13], 2)
    np.testing.assert_array_equal(st[13:23], [3] * 5 + [0] * 5)   # closed 5 samples = 0.1 s later
    np.testing.assert_array_equal(st[23], 1)                  # dp fine: open at the next sample
    np.testing.assert_array_equal(ds["open"].values[6:18], 1)
    slow = c.simulate(40, inputs={"j": jv, "dp": dpv}, params={"t_close": 0.2})
    np.testing.assert_array_equal(slow["valve.state"].values[13:23], [3] * 10)
    with pytest.raises(ModelError, match="unknown state"):
        StateMachine(["a"], "a", [("a", "b", 1)])


def test_parameters_change_without_rebuilding_and_errors_name_things():
    c = Controller("p", Ts=TS)
    u = c.input("u")
    c.output("y", c.add("lp", LowPass(0.1, init=0.0), u))
    f = c.function()
    a = c.simulate(20, inputs={"u": 1.0})
    b = c.simulate(20, inputs={"u": 1.0}, params={"lp.tau": 0.5})
    assert c.function() is f
    assert b["y"].values[10] < a["y"].values[10]
    with pytest.raises(ModelError, match="no parameter 'lp.taux'"):
        c.simulate(5, params={"lp.taux": 1.0})
    with pytest.raises(ModelError, match="defined twice"):
        c.add("lp", Gain(), u)
    with pytest.raises(ModelError, match="init must be"):
        LowPass(init="zero")
