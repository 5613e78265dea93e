"""Valves, pumps, sensors, hoses and the rotational set against their analytic behaviour."""
import math

import numpy as np
import pytest

from hydroflex import System, simulate
from hydroflex.components import (P_ATM, AngleSensor, CheckValve, FlowSensor, FlowSource, Force,
                                  ForceSensor, Hose, Inertia, LoadSensingPump, Mass, Orifice,
                                  PositionSensor, PressureSensor, PressureSource, Pump,
                                  ReliefValve, SignalPressureSource,
                                  SpeedSensor, Tank, Torque, VariableOrifice, Volume, rotational)

STIFF_OIL = dict(B_o=1e9, B_h=1e12, alpha_air=1e-12)


def test_pump_flow_eq_4_1_leakage_and_motoring():
    """Q = eta_vol*n*V_k after the first-order displacement lag; leakage C*(p_out - p_in);
    a negative displacement reverses the flow (motoring)."""
    s = System("pump")
    s.add(tank=Tank(), pump=Pump(n=25.0, V_max=40e-6, eta_vol=0.9, T=0.02, C_leak=1e-12),
          load=PressureSource(p=100e5))
    s.connect(s.tank.port, s.pump.a)
    s.connect(s.pump.b, s.load.port)
    cmd = ([0, 0.5, 0.5, 1.0], [30e-6, 30e-6, -20e-6, -20e-6])
    ds = simulate(s, t_end=1.0, dt=1e-3, inputs={"pump.V_cmd.u": cmd}, rtol=1e-9, atol=1e-9,
                  start={"pump.V_k": 0.0})
    t = ds.time.values
    Vk = np.where(t <= 0.5, 30e-6 * (1 - np.exp(-t / 0.02)), 0.0)
    V05 = 30e-6 * (1 - math.exp(-0.5 / 0.02))
    Vk = np.where(t > 0.5, -20e-6 + (V05 + 20e-6) * np.exp(-(t - 0.5) / 0.02), Vk)
    # measured 2e-13 m^3/rev on x86-64 (rtol 1e-9), 1e-8 of V_k; x45
    np.testing.assert_allclose(ds["pump.V_k"], Vk, atol=1e-11)
    leak = 1e-12 * (100e5 - P_ATM)
    np.testing.assert_allclose(ds["pump.Q"], 0.9 * 25.0 * Vk - leak, atol=1e-10)
    assert float(ds["pump.Q"][-1]) < 0          # motoring: flow from the load back to tank
    np.testing.assert_allclose(ds["pump.Q_out.u"], ds["pump.Q"])
    np.testing.assert_allclose(ds["pump.b.q"], -ds["pump.Q"])   # delivered out of port b


def test_command_beyond_max_displacement_is_limited():
    s = System("pump")
    s.add(tank=Tank(), pump=Pump(V_max=10e-6, T=1e-3), load=PressureSource(p=50e5))
    s.connect(s.tank.port, s.pump.a)
    s.connect(s.pump.b, s.load.port)
    ds = simulate(s, t_end=0.1, dt=1e-3, inputs={"pump.V_cmd.u": 1.0})
    assert float(ds["pump.V_k"][-1]) == pytest.approx(10e-6, rel=1e-6)


def test_relief_valve_limits_pressure():
    """A flow source into a volume with a relief valve: the pressure settles where the relief
    flow equals the source flow, between cracking pressure and cracking + band."""
    s = System("relief")
    s.add(src=FlowSource(Q=5e-4), vol=Volume(V=1e-3, start={"p": 10e5}),
          rv=ReliefValve(p_crack=150e5, p_band=10e5, A=1e-4), tank=Tank())
    s.connect(s.src.port, s.vol.port, s.rv.a)
    s.connect(s.rv.b, s.tank.port)
    ds = simulate(s, t_end=2.0, dt=1e-3)
    p_end = float(ds["vol.p"][-1])
    assert 150e5 < p_end - P_ATM < 160e5
    assert float(ds["rv.q"][-1]) == pytest.approx(5e-4, rel=1e-4)
    assert float(ds["vol.p"].max()) - P_ATM < 165e5     # no large overshoot


def test_check_valve_passes_forward_and_blocks_reverse():
    s = System("check")
    s.add(src=SignalPressureSource(), cv=CheckValve(A=1e-5, p_crack=0.5e5, p_band=1e5),
          sink=PressureSource(p=50e5))
    s.connect(s.src.port, s.cv.a)
    s.connect(s.cv.b, s.sink.port)
    ds = simulate(s, t_end=1.0, dt=1.0, inputs={"src.p_set.u": ([0, 1], [60e5, 40e5])})
    q_fwd, q_rev = ds["cv.q"].values
    orifice_fwd = 0.7 * 1e-5 * math.sqrt(2 / 850) * 10e5 / (1e12 + 1e10) ** 0.25
    # fully open at 10 bar: the opening 1 - 1e-26, the orifice law exactly (measured 1e-16)
    assert q_fwd == pytest.approx(orifice_fwd, rel=1e-9)
    # closed backwards: only the leakage fraction 1e-6 of the same orifice at -10 bar
    assert q_rev == pytest.approx(-1e-6 * orifice_fwd, rel=1e-6)


def test_variable_orifice_and_flow_sensor():
    s = System("vo")
    s.add(src=PressureSource(p=80e5), vo=VariableOrifice(A=2e-5), meter=FlowSensor(),
          tank=Tank(p=20e5))
    s.connect(s.src.port, s.vo.a)
    s.connect(s.vo.b, s.meter.a)
    s.connect(s.meter.b, s.tank.port)
    ds = simulate(s, t_end=2.0, dt=1.0, inputs={"vo.opening.u": ([0, 2], [-0.5, 1.5])})
    full = 0.7 * 2e-5 * math.sqrt(2 / 850) * 60e5 / (36e12 + 1e10) ** 0.25
    np.testing.assert_allclose(ds["meter.q_meas.u"], [0.0, 0.5 * full, full], rtol=1e-12)


def test_load_sensing_pump_tracks_load_pressure_plus_margin():
    s = System("ls")
    s.add(tank=Tank(), pump=LoadSensingPump(margin=20e5, dp_band=4e5, T=0.01),
          vol=Volume(V=5e-4, start={"p": 30e5}), o=Orifice(A=5e-6),
          load=PressureSource(p=80e5), ls=PressureSensor())
    s.connect(s.tank.port, s.pump.a)
    s.connect(s.pump.b, s.vol.port, s.o.a)
    s.connect(s.o.b, s.load.port, s.ls.port)
    s.connect(s.ls.p, s.pump.p_LS)
    ds = simulate(s, t_end=2.0, dt=1e-3)
    p = float(ds["vol.p"][-1])
    assert abs(p - (80e5 + 20e5)) < 2e5               # within dp_band/2 of LS + margin
    assert float(ds["pump.Q"][-1]) == pytest.approx(float(ds["o.q"][-1]), rel=1e-4)


def test_pressure_sensor_draws_no_flow_through_a_hose():
    s = System("hose")
    s.add(src=PressureSource(p=100e5), hose=Hose(V=2e-4, A=5e-6),
          vol=Volume(V=1e-4, start={"p": 10e5}), ps=PressureSensor())
    s.connect(s.src.port, s.hose.a)
    s.connect(s.hose.b, s.vol.port, s.ps.port)
    ds = simulate(s, t_end=1.0, dt=1e-3)
    np.testing.assert_allclose(ds["ps.p.u"], ds["vol.p"])
    assert float(ds["ps.port.q"].max()) == 0.0
    assert float(ds["vol.p"][-1]) == pytest.approx(100e5, rel=1e-3)


def test_hose_fills_with_the_analytic_time_constant():
    """The hose as a compliant volume fed through its own loss orifice (source at b, a closed
    by a pressure sensor): V/B dp/dt = -loss.q, B = B_o*B_h/(B_o + B_h) (eq. 4.4, V_h = V).

    With dp_t >> dp the regularised root is laminar, q = k*(p - p_s), k = Cd*A*sqrt(2/rho)/
    sqrt(dp_t), to a relative (dp/dp_t)^2/4 <= 2.5e-7 here; the air term is negligible at
    alpha_air = 1e-12 (1e-12*P_ATM*B/p^2 ~ 4e-14).  So p = p_s - (p_s - p0)*exp(-t/tau) with
    tau = V/(B*k) = 0.137 s.  A hose of half (or no) volume fills in half (or no) time."""
    V, A, B_h, B_o, Cd, rho, dp_t = 2e-4, 1e-6, 5e8, 1.5e9, 0.8, 850.0, 1e8
    p0, p_s = 10e5, 11e5
    s = System("hose")
    s.add(src=PressureSource(p=p_s), hose=Hose(V=V, A=A, B_h=B_h), ps=PressureSensor())
    s.connect(s.src.port, s.hose.b)
    s.connect(s.hose.a, s.ps.port)
    ds = simulate(s, t_end=0.5, dt=1e-3, rtol=1e-10, atol=1e-10, start={"hose.volume.p": p0},
                  params={"hose.loss.dp_t": dp_t, "hose.volume.alpha_air": 1e-12})
    B = B_o * B_h / (B_o + B_h)
    tau = V / (B * Cd * A * math.sqrt(2 / rho) / math.sqrt(dp_t))
    t = ds.time.values
    assert t[-1] > 3 * tau                      # the whole rise, not its first instant
    decay = np.exp(-t / tau)
    # measured 5e-8 of the step (the laminar approximation; rtol 1e-10); bound 2.5e-7, x4
    np.testing.assert_allclose(ds["ps.p.u"], p_s - (p_s - p0) * decay, rtol=0,
                               atol=1e-6 * (p_s - p0))
    q_max = V / B * (p_s - p0) / tau            # into the hose through b: loss.q (a -> b) < 0
    np.testing.assert_allclose(ds["hose.loss.q"], -q_max * decay, rtol=0, atol=1e-6 * q_max)


def test_mechanical_sensors_and_force():
    """A constant force on a free mass: s = F/(2m) t^2; sensors read it without loading it."""
    s = System("push")
    s.add(m=Mass(m=2.0), f=Force(), pos=PositionSensor(), vel=SpeedSensor())
    s.connect(s.f.flange, s.m.flange, s.pos.flange, s.vel.flange)
    ds = simulate(s, t_end=1.0, dt=0.01, inputs={"f.f.u": 4.0}, rtol=1e-10, atol=1e-10)
    t = ds.time.values
    np.testing.assert_allclose(ds["pos.s.u"], t ** 2, atol=1e-8)
    np.testing.assert_allclose(ds["vel.v.u"], 2 * t, atol=1e-8)


def test_force_sensor_in_line():
    from hydroflex.components import Fixed, Spring
    s = System("fs")
    s.add(ground=Fixed(), spring=Spring(c=1e3), fsens=ForceSensor(), m=Mass(m=1.0, g_s=-9.81))
    s.connect(s.ground.flange, s.spring.flange_a)
    s.connect(s.spring.flange_b, s.fsens.flange_a)
    s.connect(s.fsens.flange_b, s.m.flange)
    ds = simulate(s, t_end=0.1, dt=0.01, init="steady")
    # the spring below the mass holds its weight (gravity toward -s): compressed by m*g/c, it
    # pushes the sensor's flange_a, which passes +m*g toward +s on to the mass (the force
    # transmitted a -> b, positive in +s).  A sign error in the sensor reads -m*g.
    assert float(ds["fsens.f.u"][0]) == pytest.approx(9.81, rel=1e-9)
    assert float(ds["spring.f"][0]) == pytest.approx(-9.81, rel=1e-9)
    assert float(ds["m.s"][0]) == pytest.approx(-9.81 / 1e3, rel=1e-9)


def test_rotational_inertia_on_torsion_spring():
    """J on a torsion spring with light damping: frequency sqrt(c/J); a constant torque
    settles at tau/c."""
    s = System("rot")
    s.add(fix=rotational.Fixed(), spring=rotational.Spring(c=400.0),
          damper=rotational.Damper(d=0.4),
          j=Inertia(J=0.25, start={"phi": 0.0}), tau=Torque(), angle=AngleSensor())
    s.connect(s.fix.flange, s.spring.flange_a, s.damper.flange_a)
    s.connect(s.spring.flange_b, s.damper.flange_b, s.j.flange, s.tau.flange, s.angle.flange)
    ds = simulate(s, t_end=20.0, dt=1e-3, inputs={"tau.tau.u": 8.0}, rtol=1e-9, atol=1e-9)
    y = ds["angle.phi.u"].values
    assert y[-1] == pytest.approx(8.0 / 400.0, rel=1e-6)     # e^-16 of the swing left: 5e-8
    early = y[:2000] - 8.0 / 400.0
    idx = np.where((early[:-1] < 0) & (early[1:] >= 0))[0]
    f = (len(idx) - 1) / (ds.time.values[idx[-1]] - ds.time.values[idx[0]])
    zeta = 0.4 / (2 * math.sqrt(400.0 * 0.25))
    assert f == pytest.approx(math.sqrt(400 / 0.25) * math.sqrt(1 - zeta ** 2) / (2 * math.pi),
                              rel=2e-3)


def test_piston_volume_is_a_hydraulic_spring():
    """A mass on an oil column of variable volume: frequency sqrt(B A^2 / (V m)), and it holds
    the weight at p - P_ATM = m g / A."""
    from hydroflex.components import PistonVolume
    m, A, V0 = 200.0, 1e-3, 2e-4
    s = System("column")
    s.add(col=PistonVolume(A=A, V0=V0, B_o=1.2e9, B_h=1e12, alpha_air=1e-12),
          m=Mass(m=m, g_s=-9.81))
    s.connect(s.col.flange, s.m.flange)
    eq = simulate(s, t_end=0.1, dt=1e-3, init="steady", fix={"m.s": 0.0})
    assert float(eq["col.p"][0]) - P_ATM == pytest.approx(m * 9.81 / A, rel=1e-9)
    p_eq = float(eq["col.p"][0])
    ds = simulate(s, t_end=1.0, dt=1e-4, rtol=1e-10, atol=1e-10,
                  start={"m.s": 0.0, "m.v": 0.01, "col.p": p_eq})
    y = ds["m.v"].values
    idx = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    f = (len(idx) - 1) / (ds.time.values[idx[-1]] - ds.time.values[idx[0]])
    assert f == pytest.approx(math.sqrt(1.2e9 * A * A / (V0 * m)) / (2 * math.pi), rel=2e-3)


def test_rotational_sensors_and_inertia_torque():
    """J*dw/dt = tau: the speed sensor reads tau/J*t, the torque sensor the torque it passes."""
    from hydroflex.components import AngularSpeedSensor, TorqueSensor
    s = System("spin")
    s.add(tau=Torque(), ts=TorqueSensor(), j=Inertia(J=0.5), w=AngularSpeedSensor())
    s.connect(s.tau.flange, s.ts.flange_a)
    s.connect(s.ts.flange_b, s.j.flange, s.w.flange)
    ds = simulate(s, t_end=1.0, dt=0.01, inputs={"tau.tau.u": 2.0}, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(ds["w.w.u"], 4.0 * ds.time.values, atol=1e-8)
    # the source drives +2 N m through the sensor into the inertia (which speeds up toward
    # +w): the sensor reads +2, the torque flange_a passes on to flange_b
    np.testing.assert_allclose(ds["ts.tau.u"], 2.0, rtol=1e-12)


def test_relief_opening_is_zero_at_crack_half_mid_band_full_at_end():
    """Cracking is where opening starts (Simscape, Hopsan): a relief between a pressure
    source (dp over the valve set by the input) and a tank passes only its leakage at
    p_crack, half its full flow at p_crack + p_band/2 and its full flow from p_crack +
    p_band on.  Hand law: s = 3u^2 - 2u^3, u = (dp - p_crack)/p_band clipped to [0, 1];
    q = Cd*A*(leak + (1 - leak)*s)*sqrt(2/rho)*dp/(dp^2 + dp_t^2)^(1/4)."""
    crack, band, A, leak = 150e5, 10e5, 1e-4, 1e-6
    s = System("relief_law")
    s.add(src=SignalPressureSource(), rv=ReliefValve(p_crack=crack, p_band=band, A=A,
                                                     leak=leak), tank=Tank())
    s.connect(s.src.port, s.rv.a)
    s.connect(s.rv.b, s.tank.port)
    dps = [crack - 5e5, crack, crack + 0.25 * band, crack + 0.5 * band, crack + band,
           crack + 2 * band]
    ds = simulate(s, t_end=float(len(dps) - 1), dt=1.0,
                  inputs={"src.p_set.u": (list(range(len(dps))), [P_ATM + d for d in dps])})

    def hand(dp):
        u = min(max((dp - crack) / band, 0.0), 1.0)
        opening = leak + (1 - leak) * (3 * u * u - 2 * u ** 3)
        return 0.7 * A * opening * math.sqrt(2 / 850) * dp / (dp * dp + 1e10) ** 0.25

    # the law is evaluated exactly at each sample: agreement to rounding (1e-9 margin)
    np.testing.assert_allclose(ds["rv.q"].values, [hand(d) for d in dps], rtol=1e-9)
    # the openings themselves, against the full flow scaled by sqrt(dp) (dp_t^2/dp^2 < 1e-5
    # of the regularised root is the bound of that approximation)
    full, q = hand(crack + band), ds["rv.q"].values
    assert q[1] == pytest.approx(leak * full * (crack / (crack + band)) ** 0.5, rel=1e-5)
    assert q[3] / full == pytest.approx(0.5 * ((crack + 0.5 * band) / (crack + band)) ** 0.5,
                                        rel=1e-5)
    assert q[5] / full == pytest.approx(((crack + 2 * band) / (crack + band)) ** 0.5, rel=1e-5)


def test_variable_pump_has_no_idle_displacement_parameter():
    """VariablePump's displacement is D_max*eps: it declares no D that would do nothing."""
    from hydroflex.components import VariablePump
    from hydroflex.core import ModelError
    with pytest.raises(ModelError, match="no parameter 'D'.*D_max"):
        VariablePump(D=1e-3)
    with pytest.raises(ModelError, match="no parameter 'D'"):
        VariablePump().D = 1e-3


def test_loaders_keep_their_valve_openings_within_three_percent():
    """The loaders' pressure valves (hydroflex.machines.loader.same_opening) open as before
    the cracking convention changed: the old law 0.5*(1 + tanh((x - 0.5)/0.15)) of
    x = (dp - p_crack)/p_band against the cubic step with the converted parameters, on a
    fine grid of dp, differ by at most 3 % of the full opening (the fit's stated bound)."""
    from hydroflex.machines.loader import same_opening
    for crack, band in [(0.3e5, 1e5), (200e5, 10e5), (250e5, 10e5)]:
        new = same_opening(crack, band)
        dp = np.linspace(crack - band, crack + 2 * band, 20001)
        old = 0.5 * (1 + np.tanh(((dp - crack) / band - 0.5) / 0.15))
        u = np.clip((dp - new["p_crack"]) / new["p_band"], 0, 1)
        assert np.max(np.abs(u * u * (3 - 2 * u) - old)) < 0.030
