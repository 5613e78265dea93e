"""Hydraulic physics against analytic references (not against hydroflex itself)."""
import math

import numpy as np
import pytest

from hydroflex import System, simulate
from hydroflex.components import (P_ATM, Cylinder, Damper, Fixed, FlowSource, Mass, Orifice,
                                  PressureSource, SignalPressureSource, Tank, Volume)

NO_FRICTION = dict(Fs=0.0, Fc=0.0, kv=0.0)


def test_orifice_law_at_several_pressure_drops():
    s = System("orifice_test")
    s.add(src=SignalPressureSource(), orifice=Orifice(A=1e-5, Cd=0.7, rho=850, dp_t=1e5),
          sink=Tank(p=60e5))
    s.connect(s.src.port, s.orifice.a)
    s.connect(s.orifice.b, s.sink.port)
    dps = np.array([-50e5, -5e5, -1e5, -1e4, 0.0, 1e3, 1e5, 3e5, 20e5, 90e5])
    t = np.arange(dps.size, dtype=float)
    ds = simulate(s, t_end=t[-1], dt=1.0, inputs={"src.p_set.u": (t, 60e5 + dps)})
    q = ds["orifice.q"].values
    expected = 0.7 * 1e-5 * math.sqrt(2 / 850) * dps / (dps ** 2 + 1e10) ** 0.25
    np.testing.assert_allclose(q, expected, rtol=1e-12, atol=1e-15)
    # far above the transition pressure it is the turbulent square-root law
    big = np.abs(dps) >= 20e5
    turbulent = np.sign(dps) * 0.7 * 1e-5 * np.sqrt(2 * np.abs(dps) / 850)
    np.testing.assert_allclose(q[big], turbulent[big], rtol=2e-3)
    # flow positive from a to b, and it enters the component at a (sign convention)
    np.testing.assert_allclose(ds["orifice.a.q"].values, q)
    np.testing.assert_allclose(ds["orifice.b.q"].values, -q)


def _closed_cylinder_mass(m=1000.0, A_a=2e-3, A_b=1e-3, two_chambers=False, alpha=1e-9):
    s = System("hydraulic_spring")
    cyl = Cylinder(A_a=A_a, A_b=A_b, V0_a=2e-4, V0_b=2e-4, stroke=0.4, alpha_air=alpha,
                   **NO_FRICTION)
    s.add(cyl=cyl, load=Mass(m=m, g_s=-9.81), ground=Fixed())
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    if not two_chambers:
        s.add(vent=Tank())
        s.connect(s.cyl.b, s.vent.port)
    return s


def _frequency(t, y):
    """Mean frequency [Hz] from upward zero crossings of y - mean(y)."""
    y = y - y.mean()
    idx = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    return (len(tc) - 1) / (tc[-1] - tc[0])


@pytest.mark.parametrize("two_chambers", [False, True])
def test_hydraulic_natural_frequency(two_chambers):
    m, A_a, A_b, B, x0 = 1000.0, 2e-3, 1e-3, 1.5e9, 0.2
    s = _closed_cylinder_mass(m, A_a, A_b, two_chambers)
    # static equilibrium at x0 (pressures that hold the load), then a small velocity kick
    p_b = 20e5 if two_chambers else P_ATM
    p_a = P_ATM + (m * 9.81 + (p_b - P_ATM) * A_b) / A_a
    ds = simulate(s, t_end=1.0, dt=1e-4, rtol=1e-9, atol=1e-9,
                  start={"cyl.x": x0, "load.v": 0.01, "cyl.p_a": p_a, "cyl.p_b": p_b})
    V_a = A_a * x0 + 2e-4
    V_b = A_b * (0.4 - x0) + 2e-4
    k = B * A_a ** 2 / V_a + (B * A_b ** 2 / V_b if two_chambers else 0.0)
    f_expected = math.sqrt(k / m) / (2 * math.pi)
    f_sim = _frequency(ds.time.values, ds["cyl.v"].values)
    # measured 1.3e-9 (one chamber) and 8.8e-9 (two) on x86-64: the small swing's nonlinearity
    # and the zero crossings' interpolation; x100 margin
    assert f_sim == pytest.approx(f_expected, rel=1e-6)


@pytest.mark.parametrize("v0", [-0.2, -0.03, -0.005, 0.0, 0.001, 0.015, 0.05, 0.3])
def test_friction_curve_eq_4_5(v0):
    """F_f of the cylinder equals eq. (4.5) with the Table 4.4 tilt values at chosen speeds."""
    Fs, Fc, vs, kv, k_tanh, i = 1500.0, 1000.0, 0.030, 1500.0, 4000.0, 2.0
    s = _closed_cylinder_mass()
    s.cyl.set(Fs=Fs, Fc=Fc, vs=vs, kv=kv, k_tanh=k_tanh, i_str=i)
    ds = simulate(s, t_end=1e-3, dt=1e-3, start={"cyl.x": 0.2, "load.v": v0})
    expected = (Fc + (Fs - Fc) * math.exp(-(abs(v0) / vs) ** i)) * math.tanh(k_tanh * v0) + kv * v0
    assert float(ds["cyl.F_f"][0]) == pytest.approx(expected, rel=1e-12, abs=1e-9)


def test_static_equilibrium_holds_the_load():
    """A closed chamber holding a mass: 'steady' init gives p = m*g/A (gauge) and nothing moves;
    started off equilibrium with damping, the run settles to the same pressure."""
    m, A = 800.0, 2e-3
    s = _closed_cylinder_mass(m=m, A_a=A)
    s.add(damper=Damper(d=5e4))
    s.connect(s.ground.flange, s.damper.flange_a)
    s.connect(s.load.flange, s.damper.flange_b)
    ds = simulate(s, t_end=2.0, dt=1e-3, init="steady", fix={"cyl.x": 0.15})
    assert float(ds["cyl.p_a"][0]) - P_ATM == pytest.approx(m * 9.81 / A, rel=1e-9)
    assert np.ptp(ds["cyl.x"].values) < 1e-9
    ds = simulate(s, t_end=3.0, dt=1e-3, start={"cyl.x": 0.15, "cyl.p_a": 30e5})
    assert float(ds["cyl.p_a"][-1]) - P_ATM == pytest.approx(m * 9.81 / A, rel=1e-4)


def test_closed_volume_network_conserves_oil():
    """Three volumes exchanging oil through orifices: sum of V*(p/B - alpha*P_ATM/p) is the
    stored-oil invariant of the bulk-modulus model with entrained air (closed form of
    integral V/B_eff dp) and must stay constant."""
    s = System("network")
    V, B, alpha = [1e-4, 3e-4, 2e-4], 1.5e9, 2e-3
    for k, (v, p0) in enumerate(zip(V, [200e5, 20e5, 2e5])):
        s.add(f"v{k}", Volume(V=v, B_o=B, B_h=1e12, alpha_air=alpha, start={"p": p0}))
    s.add(o01=Orifice(A=2e-6), o12=Orifice(A=1e-6), o20=Orifice(A=5e-7))
    s.connect(s.v0.port, s.o01.a)
    s.connect(s.o01.b, s.v1.port, s.o12.a)
    s.connect(s.o12.b, s.v2.port, s.o20.a)
    s.connect(s.o20.b, s.v0.port)
    ds = simulate(s, t_end=2.0, dt=1e-3, rtol=1e-10, atol=1e-10)
    Bv = [vv * B * 1e12 / (vv * 1e12 + 0.0) for vv in V]       # eq. 4.4 with V_h = 0 -> B_o
    inv = sum(v * (ds[f"v{k}.p"] / Bv[k] - alpha * P_ATM / ds[f"v{k}.p"])
              for k, v in enumerate(V)).values
    assert np.ptp(inv) / np.abs(inv).max() < 1e-8
    p = np.array([ds[f"v{k}.p"].values for k in range(3)])
    assert np.ptp(p[:, -1]) < 0.05 * np.ptp(p[:, 0])     # and it does equalise


def test_drained_chamber_stays_positive():
    """Pulling oil out of a closed volume at a constant rate: the absolute pressure approaches
    zero but never goes negative or NaN (entrained-air model)."""
    s = System("drain")
    s.add(vol=Volume(V=1e-4, start={"p": 50e5}), pump=FlowSource(Q=-2e-4))
    s.connect(s.vol.port, s.pump.port)
    ds = simulate(s, t_end=5.0, dt=1e-3, solver="cvodes")
    p = ds["vol.p"].values
    assert np.all(np.isfinite(p))
    assert p.min() > 0
    assert p[-1] < 0.2e5               # it did drain
    assert np.all(np.diff(p) <= 1e-6)  # monotonically


def test_flow_into_volume_raises_pressure():
    """Sign convention: positive flow into a port increases the pressure (eq. 4.2)."""
    s = System("fill")
    s.add(vol=Volume(V=1e-3, B_o=1e9, B_h=1e12, alpha_air=1e-12, start={"p": 50e5}),
          src=FlowSource(Q=1e-5))
    s.connect(s.vol.port, s.src.port)
    ds = simulate(s, t_end=1.0, dt=0.01)
    assert float(ds["vol.port.q"][0]) == pytest.approx(1e-5)
    assert float(ds["vol.p"][-1]) - 50e5 == pytest.approx(1e9 * 1e-5 / 1e-3, rel=1e-6)


def test_supply_through_orifice_reaches_supply_pressure():
    s = System("fill_through_orifice")
    s.add(src=PressureSource(p=80e5), o=Orifice(A=1e-6), vol=Volume(V=1e-4, start={"p": 10e5}))
    s.connect(s.src.port, s.o.a)
    s.connect(s.o.b, s.vol.port)
    ds = simulate(s, t_end=3.0, dt=1e-3)
    assert float(ds["vol.p"][-1]) == pytest.approx(80e5, rel=1e-4)


def _piston_on_tanks(m, g_s, x0, v0=0.0, **cyl):
    """A frictionless cylinder with both chambers on tanks (no pressure force: p = P_ATM on
    both sides) carrying a mass m pulled along +s by m*g_s: only the end stops act."""
    s = System("stops")
    s.add(cyl=Cylinder(A_a=2e-3, A_b=1e-3, stroke=0.5, **NO_FRICTION, **cyl,
                       start={"x": x0, "p_a": P_ATM, "p_b": P_ATM}),
          load=Mass(m=m, g_s=g_s, start={"s": x0, "v": v0}), ground=Fixed(),
          ta=Tank(), tb=Tank())
    s.connect(s.cyl.a, s.ta.port)
    s.connect(s.cyl.b, s.tb.port)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    return s


@pytest.mark.filterwarnings("ignore::hydroflex.BoundsWarning")      # x past the stroke: meant
def test_end_stops_hold_a_load_at_the_contact_law_depth_at_either_end():
    """The end stop's static force is k_stop*contact(pen, w): pen^2/(pen + w) = F/k_stop,
    pen = (c + sqrt(c^2 + 4*c*w))/2 with c = F/k_stop (hydroflex.smooth.contact).  981 N
    on the default stops (1e8 N/m, w = 1 mm): 99 um past the end, either end."""
    m, k, w = 100.0, 1e8, 1e-3
    c = m * 9.81 / k
    pen = (c + math.sqrt(c * c + 4 * c * w)) / 2
    for g_s, x0, x_ref in ((9.81, 0.5, 0.5 + pen), (-9.81, 0.0, -pen)):
        ds = simulate(_piston_on_tanks(m, g_s, x0), t_end=4.0, dt=1e-2, rtol=1e-10,
                      atol=1e-10)
        # settled: the stop's damping d_stop*high/(high + w) ~ 1e3 N s/m at 450 rad/s, zeta
        # ~ 0.01, leaves e^-18 of the start's 1e-4 m transient at 4 s
        assert float(ds["cyl.x"][-1]) == pytest.approx(x_ref, abs=1e-9), g_s
        assert float(ds["cyl.F"][-1]) == pytest.approx(-m * g_s, rel=1e-6)


@pytest.mark.filterwarnings("ignore::hydroflex.BoundsWarning")
def test_end_stop_rebounds_elastically_without_damping_and_slower_with_it():
    """A mass at 0.1 m/s runs into the upper stop and comes back: with d_stop = 0 the contact
    is conservative (rebound speed = impact speed: measured 7e-9 at rtol 1e-10; a 6e-7
    bound, x85), with the default damping slower (measured 0.94 of the impact speed)."""
    v0 = 0.1
    s = _piston_on_tanks(100.0, 0.0, 0.45, v0)
    elastic = simulate(s, t_end=1.5, dt=1e-3, rtol=1e-10, atol=1e-10, params={"cyl.d_stop": 0})
    damped = simulate(s, t_end=1.5, dt=1e-3, rtol=1e-10, atol=1e-10)
    for ds in (elastic, damped):
        assert float(ds["cyl.x"].max()) > 0.5 and float(ds["cyl.x"].max()) < 0.5 + 1e-3
        assert float(ds["cyl.x"][-1]) < 0.45           # it came back
    assert float(elastic["cyl.v"][-1]) == pytest.approx(-v0, rel=6e-7)
    assert -0.97 * v0 < float(damped["cyl.v"][-1]) < 0


def test_bulk_modulus_changes_sign_below_zero_absolute():
    """B_eff = B*p|p|/(p^2 + alpha*P_ATM*B) (eq. 4.4's oil and hose in series, then isothermal
    air): positive above 0 Pa and the mirror image below, so a chamber an integrator step
    pushed below 0 Pa while draining (dp/dt = B_eff/V*q, q < 0) is pushed back up, never on
    down (components/hydraulic/interfaces.py, Low pressure)."""
    from hydroflex.components import bulk_modulus
    B_o, B_h, alpha, V, V_h = 1.5e9, 5e8, 1e-3, 1e-4, 2e-5
    B = 1 / (1 / B_o + V_h / (V * B_h))                  # oil and hose compliances add
    for p in (10.0, 1e3, 1e5, 1e7):
        up = float(bulk_modulus(V, V_h, B_o, B_h, p, alpha))
        down = float(bulk_modulus(V, V_h, B_o, B_h, -p, alpha))
        assert up == pytest.approx(1 / (1 / B + alpha * P_ATM / p ** 2), rel=1e-12)
        assert up > 0 and down == -up
