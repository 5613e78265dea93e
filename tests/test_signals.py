"""Continuous signal sources and blocks inside a System (hydroflex.components.control.signals,
.continuous): each against a hand calculation or an independent integration (scipy quad /
solve_ivp), and one small System of them exported as an FMU and run through fmpy.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from hydroflex import simulate
from hydroflex.components import (Constant, DeadZone, FirstOrder, LimPID, Limiter, Pulse, Ramp,
                                  Sine, SlewRateLimiter, Step, TimeTable)
from hydroflex.core import ModelError, System

# The integrators' error: rtol = atol = 1e-8 on unit-size signals below; the tolerances
# say 1e-5 (a margin of 1000 on the requested tolerance, well above the noise floor).
TOL = dict(rtol=1e-8, atol=1e-8)


def smoothstep(x):
    """3u^2 - 2u^3 with u = clip(x, 0, 1): the C1 rise the stepped sources document."""
    u = np.clip(x, 0, 1)
    return u * u * (3 - 2 * u)


def source_system(src, name="src"):
    m = System(name)
    m.add(src=src)
    m.output("y", m.src.y.u)
    return m


def test_sources_follow_their_laws():
    """Sine, Step, Pulse, Ramp outputs against their written-out formulas at the grid."""
    cases = [
        (Sine(amplitude=2.0, f=3.0, phase=0.4, offset=1.0, t_start=0.1),
         lambda t: 1.0 + 2.0 * np.sin(2 * np.pi * 3.0 * np.maximum(t - 0.1, 0) + 0.4)),
        (Step(offset=0.5, height=2.0, t_start=0.3, t_rise=0.05),
         lambda t: 0.5 + 2.0 * smoothstep((t - 0.3) / 0.05)),
        (Ramp(offset=1.0, height=-2.0, t_start=0.2, duration=0.4),
         lambda t: 1.0 - 2.0 * np.clip((t - 0.2) / 0.4, 0, 1)),
    ]
    for src, law in cases:
        res = simulate(source_system(src), t_end=1.0, dt=0.01)
        t = res["time"].values
        np.testing.assert_allclose(res["y"].values, law(t), atol=1e-9, err_msg=type(src).__name__)


def test_pulse_levels_and_edges():
    """Pulse of period 0.2 s, width 0.05 s from 0.1 s: amplitude inside each pulse (after its
    rise), offset between; edges at t_start + k*period and + width (hand values)."""
    res = simulate(source_system(Pulse(amplitude=3.0, period=0.2, width=0.05, offset=-1.0,
                                       t_start=0.1, t_rise=1e-3)), t_end=1.0, dt=0.0025)
    t, y = res["time"].values, res["y"].values
    phase = np.mod(t - 0.1, 0.2)
    on = (t >= 0.1) & (phase >= 0.0015) & (phase <= 0.0495)
    off = (t < 0.1 - 1e-12) | ((phase >= 0.0515) & (phase <= 0.1985))
    assert on.sum() > 50 and off.sum() > 100
    np.testing.assert_allclose(y[on], 2.0, atol=1e-9)
    np.testing.assert_allclose(y[off], -1.0, atol=1e-9)


def test_time_table_linear_and_hold():
    """TimeTable linear: numpy.interp (independent) with ends held; hold: the last value at
    or before t (away from the t_rise after each jump)."""
    tt, yy = [0.1, 0.3, 0.35, 0.8], [1.0, -2.0, 4.0, 0.5]
    lin = simulate(source_system(TimeTable(times=tt, values=yy)), t_end=1.0, dt=0.005)
    t = lin["time"].values
    np.testing.assert_allclose(lin["y"].values, np.interp(t, tt, yy), atol=1e-9)
    hold = simulate(source_system(TimeTable(times=tt, values=yy, interpolation="hold",
                                            t_rise=1e-3)), t_end=1.0, dt=0.005)
    idx = np.searchsorted(tt, t + 1e-12, side="right") - 1
    expect = np.array(yy)[np.maximum(idx, 0)]
    settled = np.all(np.abs(t[:, None] - np.array(tt)[None, 1:] - 5e-4) > 6e-4, axis=1)
    np.testing.assert_allclose(hold["y"].values[settled], expect[settled], atol=1e-9)
    # the table's values are parameters: changed at simulate time without a rebuild
    changed = simulate(source_system(TimeTable(times=tt, values=yy)), t_end=1.0, dt=0.005,
                       params={"src.y_3": 7.0})
    np.testing.assert_allclose(changed["y"].values, np.interp(t, tt, yy[:3] + [7.0]), atol=1e-9)


def test_time_table_bad_input_names_the_table():
    with pytest.raises(ModelError, match="TimeTable speed: times must increase strictly"):
        TimeTable("speed", times=[0, 1, 1], values=[0, 1, 2])
    with pytest.raises(ModelError, match="same number of points"):
        TimeTable("speed", times=[0, 1], values=[0, 1, 2])
    with pytest.raises(ModelError, match="closer than t_rise = 0.01 s"):
        TimeTable("speed", times=[0, 1, 1.005], values=[0, 1, 2], interpolation="hold",
                  t_rise=0.01)
    with pytest.raises(ModelError, match="interpolation 'cubic'"):
        TimeTable("speed", times=[0, 1], values=[0, 1], interpolation="cubic")


def lag_of(src, T=0.05, k=2.0):
    m = System("lag")
    m.add(src=src, lag=FirstOrder(T=T, k=k))
    m.connect(m.src.y, m.lag.u)
    m.output("y", m.lag.y.u)
    return m


def test_first_order_across_a_step_is_accurate():
    """FirstOrder (T = 50 ms, k = 2) driven by a Step rising over 1 ms at 0.2 s: after the
    rise: y(t) = k * int u'(s) (1 - exp(-(t - s)/T)) ds, the convolution with the smoothed
    step computed by scipy quad (independent of the solver); the solver's restart-free run
    across the step agrees to 1e-5, and the ideal-step response is within the stated
    bound h*k*t_rise/(2T) of it."""
    T, k, h, t0, tr = 0.05, 2.0, 1.5, 0.2, 1e-3
    res = simulate(lag_of(Step(height=h, t_start=t0, t_rise=tr), T, k), t_end=0.6, dt=1e-3, **TOL)
    t, y = res["time"].values, res["y"].values
    # u'(s) = h * 6 u (1 - u)/tr on the rise; y(t) = k * int u'(s) (1 - exp(-(t-s)/T)) ds
    du = lambda s: h * 6 * ((s - t0) / tr) * (1 - (s - t0) / tr) / tr

    def exact(tk):
        if tk <= t0:
            return 0.0
        hi = min(tk, t0 + tr)
        return k * quad(lambda s: du(s) * (1 - math.exp(-(tk - s) / T)), t0, hi,
                        epsabs=1e-13)[0]
    ref = np.array([exact(x) for x in t])
    np.testing.assert_allclose(y, ref, atol=1e-5)
    ideal = np.where(t > t0, k * h * (1 - np.exp(-(t - t0) / T)), 0)
    after = t > t0 + tr
    assert np.max(np.abs(y[after] - ideal[after])) <= k * h * tr / (2 * T)


def test_limiter_and_dead_zone_on_a_sine():
    """Limiter and DeadZone fed by a sine: clip(u) and u - clip(u) at every point."""
    m = System("nl")
    m.add(src=Sine(amplitude=2.0, f=2.0), lim=Limiter(y_min=-0.5, y_max=1.2),
          dz=DeadZone(u_min=-0.3, u_max=0.7))
    m.connect(m.src.y, m.lim.u, m.dz.u)
    m.output("lim", m.lim.y.u)
    m.output("dz", m.dz.y.u)
    res = simulate(m, t_end=1.0, dt=1e-3)
    u = 2.0 * np.sin(2 * np.pi * 2.0 * res["time"].values)
    np.testing.assert_allclose(res["lim"].values, np.clip(u, -0.5, 1.2), atol=1e-9)
    np.testing.assert_allclose(res["dz"].values, u - np.clip(u, -0.3, 0.7), atol=1e-9)


def test_slew_rate_limiter_rises_at_its_rate():
    """A step of 1 at 0.1 s into a SlewRateLimiter (rising 4/s, falling -2/s): y = 4*(t - 0.1)
    until it is within rising*T of the input, then back down at -2/s after a step to -1 at
    0.6 s (hand values; tolerance: rate*t_rise, the time the input's edge takes, plus the
    integrator's 1e-6); settled at 1 by 0.5 s (within the tracking band rising*T)."""
    m = System("slew")
    m.add(src=TimeTable(times=[0.0, 0.1, 0.6], values=[0.0, 1.0, -1.0], interpolation="hold",
                        t_rise=1e-4), slew=SlewRateLimiter(rising=4.0, falling=-2.0, T=1e-3))
    m.connect(m.src.y, m.slew.u)
    m.output("y", m.slew.y.u)
    res = simulate(m, t_end=1.5, dt=1e-3, init="start", **TOL)
    t, y = res["time"].values, res["y"].values
    up = (t > 0.11) & (t < 0.34)
    np.testing.assert_allclose(y[up], 4.0 * (t[up] - 0.1), atol=4.0 * 1e-4 + 1e-6)
    down = (t > 0.62) & (t < 1.5)
    np.testing.assert_allclose(y[down], 1.0 - 2.0 * (t[down] - 0.6), atol=2.0 * 1e-4 + 1e-6)
    assert abs(y[np.searchsorted(t, 0.5)] - 1.0) < 4.0 * 1e-3


def test_pid_anti_windup_holds_the_integral():
    """LimPID with a constant error e = 1 and the output limited at 0.5: y = 0.5, and the
    back-calculation holds x_i at (y_max + k*Tt*e/Ti)/k - e (hand value from
    der(x_i) = 0); without it x_i would grow to e*t/Ti = 10 by 5 s."""
    k, Ti, Tt, ymax = 2.0, 0.5, 0.2, 0.5
    m = System("pid")
    m.add(sp=Constant(k=1.0), meas=Constant(k=0.0),
          pid=LimPID(k=k, Ti=Ti, Td=0.0, Tt=Tt, y_min=-ymax, y_max=ymax))
    m.connect(m.sp.y, m.pid.u_s)
    m.connect(m.meas.y, m.pid.u_m)
    m.output("y", m.pid.y.u)
    res = simulate(m, t_end=5.0, dt=1e-2, init="start", **TOL)
    assert abs(res["y"].values[-1] - ymax) < 1e-9
    assert abs(res["pid.x_i"].values[-1] - ((ymax + k * Tt / Ti) / k - 1.0)) < 1e-5


def test_pid_derivative_filter_on_a_ramp():
    """PD part of LimPID on a setpoint ramp of slope r: after the filter's transient
    (exp(-t/(Td/N))) the derivative term is exactly Td*r, so y - k*e(t) -> k*Td*r
    (the integral is switched off by Ti = 1e12 s: its share e^2/(2 Ti) < 1e-12)."""
    k, Td, N, r = 3.0, 0.1, 10.0, 2.0
    m = System("pd")
    m.add(sp=Ramp(height=r, duration=1.0), meas=Constant(k=0.0),
          pid=LimPID(k=k, Ti=1e12, Td=Td, N=N))
    m.connect(m.sp.y, m.pid.u_s)
    m.connect(m.meas.y, m.pid.u_m)
    m.output("y", m.pid.y.u)
    res = simulate(m, t_end=0.9, dt=1e-3, init="start", **TOL)
    t, y = res["time"].values, res["y"].values
    late = t > 0.3                      # 30 filter time constants: exp(-30) ~ 1e-13
    np.testing.assert_allclose(y[late] - k * r * t[late], k * Td * r, atol=1e-5)


def test_pid_closed_loop_against_scipy():
    """LimPID (PI with limits) around a FirstOrder plant, a setpoint step: the same equations
    integrated again by scipy's Radau (rtol 1e-10) agree to 1e-5."""
    k, Ti, Tt, lo, hi, Tp, kp = 1.5, 0.3, 0.1, -1.0, 0.8, 0.2, 1.2
    m = System("loop")
    m.add(sp=Step(height=1.0, t_start=0.0, t_rise=1e-9), pid=LimPID(k=k, Ti=Ti, Tt=Tt, y_min=lo,
          y_max=hi), plant=FirstOrder(T=Tp, k=kp))
    m.connect(m.sp.y, m.pid.u_s)
    m.connect(m.pid.y, m.plant.u)
    m.connect(m.plant.y, m.pid.u_m)
    m.output("y", m.plant.y.u)
    res = simulate(m, t_end=3.0, dt=1e-2, init="start", **TOL)

    def rhs(t, s):
        xi, yp = s
        e = 1.0 - yp
        v = k * (e + xi)
        u = min(max(v, lo), hi)
        return [e / Ti + (u - v) / (k * Tt), (kp * u - yp) / Tp]
    ref = solve_ivp(rhs, (0, 3.0), [0.0, 0.0], method="Radau", rtol=1e-10, atol=1e-12,
                    t_eval=res["time"].values)
    np.testing.assert_allclose(res["y"].values, ref.y[1], atol=1e-5)
    assert res["pid.v"].values.max() > hi       # the limit was active: anti-windup exercised


def test_signal_system_as_fmu_through_fmpy(tmp_path):
    """Sine -> FirstOrder -> Limiter, plus a Pulse, exported as an FMI 2.0 FMU and run by
    fmpy (Model Exchange with its CVode, Co-Simulation with the FMU's own solver): the lag's
    output against the analytic response kA/(1+(wT)^2) (sin wt - wT cos wt + wT e^(-t/T)),
    the limited and the pulse outputs against their laws.  Tolerance 1e-4: relative
    tolerance 1e-6 asked of both solvers on signals of size 1; measured 0.9e-5 (ME) and
    1.5e-5 (CS), so a margin of about 7 over the measured error."""
    from fmpy import simulate_fmu

    from hydroflex.fmi import export_model
    A, f, T, k = 1.0, 2.0, 0.05, 1.5
    m = System("sigs")
    m.add(src=Sine(amplitude=A, f=f), lag=FirstOrder(T=T, k=k), lim=Limiter(y_min=-1.0, y_max=1.0),
          pulse=Pulse(amplitude=1.0, period=0.25, width=0.1, t_rise=1e-3))
    m.connect(m.src.y, m.lag.u)
    m.connect(m.lag.y, m.lim.u)
    m.output("lag", m.lag.y.u)
    m.output("lim", m.lim.y.u)
    m.output("pulse", m.pulse.y.u)
    m.default_experiment = {"t_end": 1.0, "dt": 1e-3}
    path = export_model(m, tmp_path / "sigs.fmu", "2.0", "both")
    w = 2 * np.pi * f

    def lag(t):
        return k * A / (1 + (w * T) ** 2) * (np.sin(w * t) - w * T * np.cos(w * t)
                                              + w * T * np.exp(-t / T))
    for kind in ("ModelExchange", "CoSimulation"):
        res = simulate_fmu(str(path), fmi_type=kind, stop_time=1.0, output_interval=1e-3,
                           step_size=1e-3, relative_tolerance=1e-6,
                           output=["lag", "lim", "pulse"])
        t = res["time"]
        np.testing.assert_allclose(res["lag"], lag(t), atol=1e-4, err_msg=kind)
        np.testing.assert_allclose(res["lim"], np.clip(lag(t), -1, 1), atol=1e-4, err_msg=kind)
        phase = np.mod(t, 0.25)
        inside = (phase > 0.002) & (phase < 0.099)
        between = (phase > 0.102) & (phase < 0.249)
        np.testing.assert_allclose(res["pulse"][inside], 1.0, atol=1e-9, err_msg=kind)
        np.testing.assert_allclose(res["pulse"][between], 0.0, atol=1e-9, err_msg=kind)
