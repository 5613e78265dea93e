"""Directional valves, LS network, digital flow-control units and the pump-motor against
formulas evaluated here with numpy (not with hydroflex's own expressions)."""
import math

import numpy as np
import pytest

from hydroflex import System, simulate
from hydroflex.components import (P_ATM, Constant, Cylinder, Fixed, LoadSensingPump, Mass,
                                  PressureSource, ReliefValve, SignalPressureSource, Tank, Volume)
from hydroflex.components.valves import (DigitalFlowControlUnit, DigitalValveSystem4, MaxSelect,
                                         OnOffValve, ProportionalValve43, PumpMotor,
                                         binary_states)

CD, RHO, DP_T, P_CAV, W_CAV = 0.7, 850.0, 1e5, 0.2e5, 0.05e5
A_EDGE = {"PA": 2e-5, "BT": 2e-5, "PB": 2e-5, "AT": 3e-5}
# the lift-cylinder friction of thesis Table 4.4 (no longer the Cylinder's default)
FRICTION = dict(Fs=1500.0, Fc=1000.0, kv=1500.0)
A_LEAK, X_LAP = 5e-9, 0.1


def floor_ref(p):
    """The documented cavitation floor, written out piecewise."""
    d = np.asarray(p, float) - P_CAV
    return np.where(d >= W_CAV, d, np.where(d <= -W_CAV, 0.0, (d + W_CAV) ** 2 / (4 * W_CAV))) \
        + P_CAV


def orifice_ref(p_up, p_down, A):
    dp = floor_ref(p_up) - floor_ref(p_down)
    return CD * A * math.sqrt(2 / RHO) * dp / (dp ** 2 + DP_T ** 2) ** 0.25


def openings_ref(x):
    x = min(max(x, -1.0), 1.0)
    return (min(max((x - X_LAP) / (1 - X_LAP), 0.0), 1.0),
            min(max((-x - X_LAP) / (1 - X_LAP), 0.0), 1.0))


def valve_bench(**valve_kw):
    """A 4/3 valve with all four ports held by pressure sources (model inputs)."""
    s = System("bench")
    s.add(valve=ProportionalValve43(**valve_kw), **{f"src{k}": SignalPressureSource()
                                                     for k in "PABT"})
    for k in "PABT":
        s.connect(getattr(s, f"src{k}").port, getattr(s.valve, k))
    return s


def steady(system, **inputs):
    """Static operating point (spool settled) for constant inputs."""
    return simulate(system, t_end=1e-3, dt=1e-3, init="steady", inputs=inputs).isel(time=0)


def bench_point(bench, x, pP, pA, pB, pT):
    return steady(bench, **{"valve.cmd.u": x, "srcP.p_set.u": pP, "srcA.p_set.u": pA,
                            "srcB.p_set.u": pB, "srcT.p_set.u": pT})


# ----------------------------------------------------------------------------- 4/3 valve
PRESSURES = [(150e5, 80e5, 30e5, 2e5), (60e5, 52e5, 8e5, P_ATM), (40e5, 90e5, 5e5, P_ATM)]


@pytest.mark.parametrize("pP, pA, pB, pT", PRESSURES)
def test_metering_edges_match_the_orifice_law(pP, pA, pB, pT):
    """Each edge flow at nine spool positions equals Cd*A(x)*sqrt(2/rho)*reg_root(dp) with
    the documented overlap and leakage (the third set has p_A > p_P: P-A flows backwards)."""
    bench = valve_bench()
    for x in [-1.0, -0.6, -0.3, -0.12, 0.0, 0.05, 0.3, 0.6, 1.0]:
        r = bench_point(bench, x, pP, pA, pB, pT)
        assert float(r["valve.x"]) == pytest.approx(x, abs=1e-9)
        op, on = openings_ref(x)
        expected = {"PA": orifice_ref(pP, pA, A_EDGE["PA"] * op + A_LEAK),
                    "BT": orifice_ref(pB, pT, A_EDGE["BT"] * op + A_LEAK),
                    "PB": orifice_ref(pP, pB, A_EDGE["PB"] * on + A_LEAK),
                    "AT": orifice_ref(pA, pT, A_EDGE["AT"] * on + A_LEAK)}
        for edge, q in expected.items():
            assert float(r[f"valve.q_{edge}"]) == pytest.approx(q, rel=1e-10, abs=1e-16), \
                (x, edge)
        # all pressures above p_cav + w_cav: exactly the plain orifice law of hydraulic.Orifice
        dp = pP - pA
        plain = CD * (A_EDGE["PA"] * op + A_LEAK) * math.sqrt(2 / RHO) * dp \
            / (dp ** 2 + DP_T ** 2) ** 0.25
        assert float(r["valve.q_PA"]) == pytest.approx(plain, rel=1e-12)


def test_sign_conventions_and_conservation():
    """Positive spool, p_P > p_A: oil enters at P and leaves at A (A.q < 0), returns at B and
    leaves at T; the four port flows sum to zero; negative spool swaps A and B."""
    bench = valve_bench()
    r = bench_point(bench, 0.7, 150e5, 80e5, 30e5, P_ATM)
    q = {k: float(r[f"valve.{k}.q"]) for k in "PABT"}
    assert q["P"] > 0 and q["A"] < 0 and q["B"] > 0 and q["T"] < 0
    assert sum(q.values()) == pytest.approx(0.0, abs=1e-18)
    r = bench_point(bench, -0.7, 150e5, 80e5, 30e5, P_ATM)
    q = {k: float(r[f"valve.{k}.q"]) for k in "PABT"}
    assert q["P"] > 0 and q["B"] < 0 and q["A"] > 0 and q["T"] < 0
    assert sum(q.values()) == pytest.approx(0.0, abs=1e-18)


def test_design_flow_of_a_fully_open_edge():
    """The default P-A edge passes 40-60 l/min at 10-20 bar (the 4-tonne-loader sizing)."""
    bench = valve_bench()
    for dp, lo, hi in [(10e5, 38, 44), (15e5, 47, 53), (20e5, 55, 61)]:
        r = bench_point(bench, 1.0, 50e5 + dp, 50e5, 10e5, P_ATM)
        assert lo < float(r["valve.q_PA"]) * 6e4 < hi


def test_centred_valve_only_leaks():
    bench = valve_bench()
    r = bench_point(bench, 0.0, 200e5, 120e5, 30e5, P_ATM)
    assert float(r["valve.q_AT"]) == pytest.approx(orifice_ref(120e5, P_ATM, A_LEAK), rel=1e-10)
    assert float(r["valve.q_PA"]) == pytest.approx(orifice_ref(200e5, 120e5, A_LEAK), rel=1e-10)
    full = orifice_ref(120e5, P_ATM, A_EDGE["AT"])
    for edge in ("PA", "BT", "PB", "AT"):
        assert 0 < float(r[f"valve.q_{edge}"]) < 1e-3 * full
    # leakage of the A chamber: ~0.05 l/min, the order a spool valve has
    assert 0.01 < (float(r["valve.q_AT"]) + float(r["valve.q_PA"])) * 6e4 < 0.1


def test_spool_step_response_is_second_order():
    """x(t) of a 0 -> 0.5 command step against the analytic underdamped step response; a
    command beyond 1 is clipped to 1."""
    f_n, zeta = 40.0, 0.7
    bench = valve_bench(f_n=f_n, zeta=zeta)
    ds = simulate(bench, t_end=0.1, dt=1e-4, rtol=1e-9, atol=1e-9,
                  inputs={"valve.cmd.u": 0.5, "srcP.p_set.u": 100e5, "srcA.p_set.u": 50e5,
                          "srcB.p_set.u": 20e5, "srcT.p_set.u": P_ATM})
    t = ds.time.values
    w = 2 * math.pi * f_n
    wd = w * math.sqrt(1 - zeta ** 2)
    x = 0.5 * (1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                            * np.sin(wd * t)))
    np.testing.assert_allclose(ds["valve.x"].values, x, atol=2e-7)
    overshoot = ds["valve.x"].values.max() / 0.5 - 1
    assert overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)),
                                      rel=1e-3)
    ds = simulate(bench, t_end=0.2, dt=1e-3, inputs={"valve.cmd.u": 3.0})
    assert float(ds["valve.x"][-1]) == pytest.approx(1.0, abs=1e-6)
    assert float(ds["valve.x_spool.u"].max()) <= 1.0


# ----------------------------------------------------------------------------- cavitation
@pytest.mark.parametrize("spool, edge, up, down", [(1.0, "PA", "P", "A"), (1.0, "BT", "B", "T"),
                                                    (-1.0, "PB", "P", "B"),
                                                    (-1.0, "AT", "A", "T")])
def test_cavitation_choking_sweep(spool, edge, up, down):
    """Sweep the downstream absolute pressure of one edge from 3 bar to 0: the flow rises as
    the plain orifice law while downstream > p_cav + w, and is exactly constant (choked at
    Cd*A*sqrt(2*(p_up - p_cav)/rho)) below p_cav - w; monotone and finite in between."""
    bench = valve_bench()
    p_up = 20e5
    base = {"P": 100e5, "A": 50e5, "B": 50e5, "T": P_ATM}
    base[up] = p_up
    flows = []
    sweep = np.array([3e5, 2e5, 1e5, 0.5e5, 0.3e5, 0.25e5, 0.2e5, 0.15e5, 0.1e5, 0.05e5, 0.0])
    for p in sweep:
        pr = dict(base, **{down: p})
        r = bench_point(bench, spool, pr["P"], pr["A"], pr["B"], pr["T"])
        flows.append(float(r[f"valve.q_{edge}"]))
    flows = np.array(flows)
    A = A_EDGE[edge] + A_LEAK
    assert np.all(np.isfinite(flows))
    assert np.all(np.diff(flows) >= -1e-15)             # never less flow for lower pressure
    above = sweep >= P_CAV + W_CAV
    dp = p_up - sweep[above]
    np.testing.assert_allclose(flows[above], CD * A * np.sqrt(2 / RHO) * dp
                               / (dp ** 2 + DP_T ** 2) ** 0.25, rtol=1e-12)
    choked = sweep <= P_CAV - W_CAV
    dpc = p_up - P_CAV
    q_choke = CD * A * math.sqrt(2 / RHO) * dpc / (dpc ** 2 + DP_T ** 2) ** 0.25
    np.testing.assert_allclose(flows[choked], q_choke, rtol=1e-12)
    assert np.ptp(flows[choked]) == 0.0                 # independent of the downstream pressure
    # without the choke the flow would keep rising: at 0 Pa it would be 0.5 % higher
    assert q_choke < 0.996 * CD * A * math.sqrt(2 * p_up / RHO)


def lowering_rig(m=2000.0, x0=0.6, p_supply=P_ATM):
    """A vertical cylinder (rod up) holding m, lowered by gravity through P-B and A-T with the
    pump off (P at p_supply): the rod side must be refilled through P-B."""
    s = System("lower")
    A_a, A_b = 2e-3, 1e-3
    p_a = P_ATM + m * 9.81 / A_a
    s.add(valve=ProportionalValve43(), supply=PressureSource(p=p_supply), tank=Tank(),
          cyl=Cylinder(A_a=A_a, A_b=A_b, **FRICTION, stroke=1.0, start={"x": x0, "p_a": p_a, "p_b": P_ATM}),
          load=Mass(m=m, g_s=-9.81, start={"v": 0.0}), ground=Fixed())
    s.connect(s.supply.port, s.valve.P)
    s.connect(s.tank.port, s.valve.T)
    s.connect(s.valve.A, s.cyl.a)
    s.connect(s.valve.B, s.cyl.b)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    return s


def test_lowering_by_gravity_chokes_the_refill_and_stays_positive():
    """Thesis ch. 8: lowering, gravity cannot pull more oil through the valve than the choked
    flow; the rod-side chamber drops toward zero absolute pressure but never below, no NaN,
    and while it is below p_cav the refill flow equals the choked value."""
    s = lowering_rig()
    ds = simulate(s, t_end=0.4, dt=1e-3, rtol=1e-9, atol=1e-9, inputs={"valve.cmd.u": -1.0})
    p_b = ds["cyl.p_b"].values
    q_pb = ds["valve.q_PB"].values
    assert np.all(np.isfinite(p_b)) and np.all(np.isfinite(ds["cyl.x"].values))
    assert p_b.min() > 0
    # the spool has settled to 1e-15 after 0.2 s (exp(-zeta*w_n*t))
    cav = (p_b < P_CAV - W_CAV) & (ds.time.values > 0.2)
    assert cav.sum() > 150                               # it did cavitate, for most of the run
    dpc = P_ATM - P_CAV
    q_choke = CD * (A_EDGE["PB"] + A_LEAK) * math.sqrt(2 / RHO) * dpc \
        / (dpc ** 2 + DP_T ** 2) ** 0.25
    np.testing.assert_allclose(q_pb[cav], q_choke, rtol=1e-9)
    # the load did go down, and the rod side received only the choked flows: P-B and the
    # closed B-T edge's leakage, which runs backwards from the tank
    assert float(ds["cyl.x"][-1]) < 0.6 - 0.1
    q_leak = q_choke * A_LEAK / (A_EDGE["PB"] + A_LEAK)
    np.testing.assert_allclose(ds["cyl.b.q"].values[cav], q_choke + q_leak, rtol=1e-9)
    assert float(ds["cyl.b.q"].max()) <= (q_choke + q_leak) * (1 + 1e-9)


# ----------------------------------------------------------------------------- LS network
def test_max_select_and_ls_outputs():
    """Three sections' LS pressures -> MaxSelect -> the highest, whichever it is; a valve's
    LS output reads A (spool +), B (spool -) or tank (centred)."""
    s = System("ls")
    s.add(v1=ProportionalValve43(), v2=ProportionalValve43(), extra=Constant(k=45e5),
          ls=MaxSelect(n=3), srcP=PressureSource(p=150e5), tank=Tank(p=2e5),
          a1=PressureSource(p=80e5), b1=PressureSource(p=30e5),
          a2=PressureSource(p=20e5), b2=PressureSource(p=60e5))
    for v, a, b in [(s.v1, s.a1, s.b1), (s.v2, s.a2, s.b2)]:
        s.connect(v.A, a.port)
        s.connect(v.B, b.port)
    s.connect(s.srcP.port, s.v1.P, s.v2.P)
    s.connect(s.tank.port, s.v1.T, s.v2.T)
    s.connect(s.v1.p_LS, s.ls.u0)
    s.connect(s.v2.p_LS, s.ls.u1)
    s.connect(s.extra.y, s.ls.u2)
    cases = [((0.5, 0.0), 80e5, 2e5), ((-0.5, 0.0), 30e5, 2e5), ((0.0, 0.0), 2e5, 2e5),
             ((0.0, -0.8), 2e5, 60e5), ((0.8, -0.8), 80e5, 60e5), ((-0.8, 0.8), 30e5, 20e5)]
    for (c1, c2), ls1, ls2 in cases:
        r = steady(s, **{"v1.cmd.u": c1, "v2.cmd.u": c2})
        assert float(r["v1.p_LS.u"]) == pytest.approx(ls1, rel=1e-12)
        assert float(r["v2.p_LS.u"]) == pytest.approx(ls2, rel=1e-12)
        assert float(r["ls.s2.y.u"]) == pytest.approx(max(ls1, ls2, 45e5), rel=1e-12)


def ls_lift_rig(m=1000.0, x0=0.1):
    """LS pump (30 cm^3/rev) -> supply volume -> 4/3 valve -> cylinder lifting m; the LS
    network takes the valve's LS port and a second (idle) section at 30 bar."""
    s = System("ls_lift")
    A_a, A_b = 2e-3, 1e-3
    p_a = P_ATM + m * 9.81 / A_a
    # pump leakage 2.5e-12 m^3/(s.Pa) (3 l/min at 200 bar) and a 210 bar relief valve: with a
    # closed-centre valve they are what lets the supply line come down after the spool closes
    s.add(tank=Tank(), pump=LoadSensingPump(V_max=30e-6, margin=20e5, dp_band=2e5, T=0.02,
                                            C_leak=2.5e-12),
          relief=ReliefValve(p_crack=210e5, p_band=10e5),
          supply=Volume(V=5e-4, start={"p": 50e5}), valve=ProportionalValve43(),
          ls=MaxSelect(n=2), other=Constant(k=30e5),
          cyl=Cylinder(A_a=A_a, A_b=A_b, **FRICTION, stroke=0.6, start={"x": x0, "p_a": p_a, "p_b": P_ATM}),
          load=Mass(m=m, g_s=-9.81, start={"v": 0.0}), ground=Fixed())
    s.connect(s.tank.port, s.pump.a, s.valve.T, s.relief.b)
    s.connect(s.pump.b, s.supply.port, s.valve.P, s.relief.a)
    s.connect(s.valve.A, s.cyl.a)
    s.connect(s.valve.B, s.cyl.b)
    s.connect(s.valve.p_LS, s.ls.u0)
    s.connect(s.other.y, s.ls.u1)
    s.connect(s.ls.y, s.pump.p_LS)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    return s


def test_ls_circuit_lifts_lowers_and_holds():
    """Spool +0.5 lifts at the load-independent speed the LS margin sets over the P-A edge,
    v = Cd*A_PA*o(0.5)*sqrt(2*margin/rho)/A_a; centred it holds (drift < 0.5 mm in 1 s);
    spool -0.5 lowers.  The pump follows the highest LS pressure plus the margin."""
    s = ls_lift_rig()
    t = [0.0, 1.0, 1.0, 2.0, 2.0, 2.5]
    u = [0.5, 0.5, 0.0, 0.0, -0.5, -0.5]
    ds = simulate(s, t_end=2.5, dt=1e-3, inputs={"valve.cmd.u": {"t": t, "v": u, "hold": True}})
    time = ds.time.values
    x, v = ds["cyl.x"].values, ds["cyl.v"].values
    assert np.all(np.isfinite(x))
    lifting = (time > 0.5) & (time < 1.0)
    op, _ = openings_ref(0.5)
    v_ls = CD * A_EDGE["PA"] * op * math.sqrt(2 * 20e5 / RHO) / 2e-3
    assert np.mean(v[lifting]) == pytest.approx(v_ls, rel=0.05)
    assert x[np.searchsorted(time, 1.0)] > 0.1 + 0.5 * v_ls
    holding = (time > 1.3) & (time < 2.0)
    # the drift is the edges' leakage (A_leak = 5e-9 m^2: ~0.2 mm/s at 50 bar load pressure)
    assert np.ptp(x[holding]) < 5e-4
    assert abs(np.mean(v[holding])) < 5e-4
    # while holding the pump stands by at the idle section's 30 bar + margin
    p_hold = ds["supply.p"].values[holding]
    assert np.all(np.abs(p_hold - 50e5) < 1.5e5)
    # while lifting it runs at the lift pressure + margin
    p_lift = ds["supply.p"].values[lifting] - ds["cyl.p_a"].values[lifting]
    assert np.all(np.abs(p_lift - 20e5) < 1.5e5)
    lowering = time > 2.2
    assert np.all(v[lowering] < -0.05)
    assert np.all(ds["cyl.p_b"].values > 0) and np.all(ds["cyl.p_a"].values > 0)


# ----------------------------------------------------------------------------- DFCU
def dfcu_bench(**kw):
    s = System("dfcu")
    s.add(src=SignalPressureSource(), dfcu=DigitalFlowControlUnit(A_leak=0.0, **kw),
          sink=SignalPressureSource())
    s.connect(s.src.port, s.dfcu.a)
    s.connect(s.dfcu.b, s.sink.port)
    return s


def test_dfcu_binary_coding_gives_32_levels():
    """With A_i = A1*2^i, code k opens area k*A1: 32 equally spaced flows, each the sum of the
    open valves' orifice flows; the unit's flow output is that sum."""
    A1 = 6.5e-7
    s = dfcu_bench(n=5, A1=A1)
    flows = []
    for code in range(32):
        states = binary_states(code, 5)
        inputs = {f"dfcu.v{i}.cmd.u": b for i, b in enumerate(states)}
        r = steady(s, **inputs, **{"src.p_set.u": 100e5, "sink.p_set.u": 85e5})
        each = [float(r[f"dfcu.v{i}.q"]) for i in range(5)]
        for i, b in enumerate(states):
            assert each[i] == pytest.approx(orifice_ref(100e5, 85e5, A1 * 2 ** i) * b,
                                            rel=1e-12, abs=1e-18)
        assert float(r["dfcu.meter.q_meas.u"]) == pytest.approx(sum(each), rel=1e-12,
                                                                abs=1e-18)
        flows.append(sum(each))
    flows = np.array(flows)
    np.testing.assert_allclose(flows, np.arange(32) * orifice_ref(100e5, 85e5, A1), rtol=1e-12)
    # all open: 31*A1 = 20 mm^2 passes ~ 50 l/min at 15 bar, like a proportional edge
    assert 47 < flows[-1] * 6e4 < 53


def test_dfcu_given_areas_and_reverse_flow():
    """Areas as a list; flow reverses with the pressure difference; choking on either side."""
    areas = [1e-6, 2.5e-6, 4e-6]
    s = dfcu_bench(areas=areas)
    on = {"dfcu.v0.cmd.u": 1, "dfcu.v1.cmd.u": 0, "dfcu.v2.cmd.u": 1}
    r = steady(s, **on, **{"src.p_set.u": 30e5, "sink.p_set.u": 80e5})
    assert float(r["dfcu.meter.q"]) == pytest.approx(orifice_ref(30e5, 80e5, 5e-6), rel=1e-12)
    assert float(r["dfcu.meter.q"]) < 0
    r = steady(s, **on, **{"src.p_set.u": 0.05e5, "sink.p_set.u": 80e5})
    assert float(r["dfcu.meter.q"]) == pytest.approx(-orifice_ref(80e5, 0.05e5, 5e-6), rel=1e-12)
    # ... which is the choked flow: independent of the low side below p_cav - w_cav
    dpc = 80e5 - P_CAV
    assert float(r["dfcu.meter.q"]) == pytest.approx(
        -CD * 5e-6 * math.sqrt(2 / RHO) * dpc / (dpc ** 2 + DP_T ** 2) ** 0.25, rel=1e-12)


def _switch_time(e0, e, T_sw, d=0.05):
    """Time for the opening error to go from e0 to e (0 < e <= e0) under T_sw*y' = e/sqrt(e^2 +
    d^2): the closed form of the separated integral of sqrt(e^2 + d^2)/e."""
    F = lambda z: math.sqrt(z * z + d * d) - d * math.log((d + math.sqrt(z * z + d * d)) / z)
    return T_sw * (F(e0) - F(e))


def test_on_off_valve_switching_ramp():
    """Opening and closing against the closed-form solution of the switching law: a ramp of
    slope ~1/T_sw, 95 % at 0.97*T_sw, 99 % at 1.06*T_sw; closing the mirror image; the flow
    follows the area; y never leaves 0..1."""
    T_sw = 0.01
    s = System("sw")
    s.add(src=PressureSource(p=50e5), valve=OnOffValve(A=1e-6, T_sw=T_sw, A_leak=0.0), tank=Tank())
    s.connect(s.src.port, s.valve.a)
    s.connect(s.valve.b, s.tank.port)
    cmd = {"t": [0.0, 0.05, 0.1], "v": [1.0, 0.0, 0.0], "hold": True}
    ds = simulate(s, t_end=0.1, dt=1e-5, rtol=1e-10, atol=1e-10, inputs={"valve.cmd.u": cmd})
    t, y = ds.time.values, ds["valve.y"].values
    for level in (0.1, 0.5, 0.9, 0.95, 0.99):
        t_ref = _switch_time(1.0, 1.0 - level, T_sw)
        t_sim = np.interp(level, y[t < 0.05], t[t < 0.05])
        assert t_sim == pytest.approx(t_ref, rel=1e-3, abs=2e-7), level
        t_sim = np.interp(-(1 - level), -y[t >= 0.05], t[t >= 0.05]) - 0.05   # closing
        assert t_sim == pytest.approx(t_ref, rel=1e-3, abs=2e-7), level
    # the docstring's figures from the simulated opening itself, not from the helper
    opening = y[t < 0.05]
    for level, t_doc in ((0.95, 0.972 * T_sw), (0.99, 1.063 * T_sw)):
        assert np.interp(level, opening, t[t < 0.05]) == pytest.approx(t_doc, rel=1e-3), level
    # and the helper's closed form against a quadrature of dt = T_sw*sqrt(e^2 + d^2)/e de
    from scipy.integrate import quad
    integral = quad(lambda e: T_sw * math.sqrt(e * e + 0.05 ** 2) / e, 0.01, 1.0,
                    epsabs=1e-14)[0]
    assert _switch_time(1.0, 0.01, T_sw) == pytest.approx(integral, rel=1e-10)
    assert y.min() >= -1e-9 and y.max() <= 1 + 1e-9
    np.testing.assert_allclose(ds["valve.q"].values,
                               orifice_ref(50e5, P_ATM, 1e-6 * np.maximum(y, 0)), rtol=1e-9,
                               atol=1e-15)


def test_digital_valve_system_lifts_with_pump_motor():
    """Pump-motor + supply volume + relief-free DFCU system: PA and BT open lifts the load,
    the port sensors read the chamber pressures, all closed holds exactly (seat valves)."""
    m, A_a, A_b = 1000.0, 2e-3, 1e-3
    p_a = P_ATM + m * 9.81 / A_a
    s = System("digi")
    s.add(tank=Tank(), pump=PumpMotor(), supply=Volume(V=5e-4, start={"p": 60e5}),
          dvs=DigitalValveSystem4(A_leak=0.0),   # ideal seats: exact flows
          cyl=Cylinder(A_a=A_a, A_b=A_b, **FRICTION, stroke=0.6, start={"x": 0.1, "p_a": p_a,
                                                             "p_b": P_ATM}),
          load=Mass(m=m, g_s=-9.81, start={"v": 0.0}), ground=Fixed())
    s.connect(s.tank.port, s.pump.a, s.dvs.T)
    s.connect(s.pump.b, s.supply.port, s.dvs.P)
    s.connect(s.dvs.A, s.cyl.a)
    s.connect(s.dvs.B, s.cyl.b)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    hold = {"t": [0.0, 0.5, 0.5, 1.0], "v": [1, 1, 0, 0], "hold": True}
    inputs = {"pump.eps_cmd.u": {"t": [0.0, 0.5, 0.5, 1.0], "v": [0.4, 0.4, 0.0, 0.0],
                                 "hold": True}}
    for unit in ("PA", "BT"):
        for i in range(5):
            inputs[f"dvs.{unit}.v{i}.cmd.u"] = hold
    ds = simulate(s, t_end=1.0, dt=1e-3, inputs=inputs)
    time, x = ds.time.values, ds["cyl.x"].values
    np.testing.assert_allclose(ds["dvs.sA.p.u"], ds["cyl.p_a"], rtol=1e-12)
    np.testing.assert_allclose(ds["dvs.sB.p.u"], ds["cyl.p_b"], rtol=1e-12)
    np.testing.assert_allclose(ds["dvs.sP.p.u"], ds["supply.p"], rtol=1e-12)
    assert x[np.searchsorted(time, 0.5)] > 0.1 + 0.03          # it lifted
    late = time > 0.55
    # closed seat valves pass exactly nothing: the chambers are sealed and the load rides on
    # the oil spring (18 Hz, a ~1 mm swing) while friction settles it
    for unit in ("PA", "AT", "PB", "BT"):
        assert np.max(np.abs(ds[f"dvs.{unit}.meter.q"].values[late])) < 1e-12
    assert np.ptp(x[late]) < 3e-3
    assert np.all(ds["cyl.p_b"].values > 0)


def test_digital_valve_system_connects_each_unit_from_its_first_port_to_its_second():
    """The four ports held by pressure sources (P 150, A 80, B 30, T 2 bar): each unit opened
    alone (code 31: 31*A1) passes the orifice flow from its first letter's port to its
    second's (the unit's flow output positive), and the system's port flows say where it
    went: out of the first port's source, into the second's."""
    A1 = 6.5e-7
    s = System("dvs")
    s.add(dvs=DigitalValveSystem4(A1=A1, A_leak=0.0),
          **{f"src{k}": SignalPressureSource() for k in "PABT"})
    for k in "PABT":
        s.connect(getattr(s, f"src{k}").port, getattr(s.dvs, k))
    p = {"P": 150e5, "A": 80e5, "B": 30e5, "T": 2e5}
    for unit, up, down in (("PA", "P", "A"), ("AT", "A", "T"), ("PB", "P", "B"),
                           ("BT", "B", "T")):
        inputs = {f"src{k}.p_set.u": v for k, v in p.items()}
        for other in ("PA", "AT", "PB", "BT"):
            for i in range(5):
                inputs[f"dvs.{other}.v{i}.cmd.u"] = float(other == unit)
        r = steady(s, **inputs)
        q = orifice_ref(p[up], p[down], 31 * A1)
        assert q > 0
        assert float(r[f"dvs.{unit}.meter.q_meas.u"]) == pytest.approx(q, rel=1e-9), unit
        # the source at the first port delivers q (its port flow, into it, is -q), the second
        # takes it
        assert float(r[f"src{up}.port.q"]) == pytest.approx(-q, rel=1e-9), unit
        assert float(r[f"src{down}.port.q"]) == pytest.approx(q, rel=1e-9), unit


# ----------------------------------------------------------------------------- pump-motor
def test_pump_motor_flow_leakage_torque():
    """Q = n*V_max*eps - C_leak*dp after the first-order lag; at zero displacement only the
    leakage flows (backwards); torque dp*V/(2 pi) over eta_hm pumping, times eta_hm motoring."""
    n, Vmax, C, eta, T = 30.0, 30e-6, 2.5e-12, 0.9, 0.02
    s = System("pm")
    s.add(tank=Tank(), pm=PumpMotor(n=n, V_max=Vmax, C_leak=C, eta_hm=eta, T=T),
          load=PressureSource(p=150e5))
    s.connect(s.tank.port, s.pm.a)
    s.connect(s.pm.b, s.load.port)
    cmd = {"t": [0.0, 0.3, 0.3, 0.6, 0.6, 1.0], "v": [0.8, 0.8, 0.0, 0.0, -2.0, -2.0],
           "hold": True}
    ds = simulate(s, t_end=1.0, dt=1e-3, rtol=1e-9, atol=1e-9, inputs={"pm.eps_cmd.u": cmd})
    t = ds.time.values
    e1 = 0.8 * (1 - np.exp(-t / T))
    e03 = 0.8 * (1 - math.exp(-0.3 / T))
    e2 = e03 * np.exp(-(t - 0.3) / T)
    e06 = e03 * math.exp(-0.3 / T)
    e3 = -1 + (e06 + 1) * np.exp(-(t - 0.6) / T)               # command clipped to -1
    eps = np.where(t <= 0.3, e1, np.where(t <= 0.6, e2, e3))
    np.testing.assert_allclose(ds["pm.eps"].values, eps, atol=3e-7)    # measured 1.5e-8, x20
    dp = 150e5 - P_ATM
    np.testing.assert_allclose(ds["pm.Q"].values, n * Vmax * eps - C * dp, atol=1e-9)
    # the displacement's residue e^-15 after 0.3 s (6e-6 of the leakage) is the difference
    assert float(ds["pm.Q"].sel(time=0.6)) == pytest.approx(-C * dp, rel=2e-5)
    tau_i = dp * Vmax * eps / (2 * math.pi)
    np.testing.assert_allclose(ds["pm.tau.u"].values,
                               np.where(tau_i > 0, tau_i / eta, tau_i * eta), atol=3e-5)  # 1.2e-6
    assert float(ds["pm.tau.u"][-1]) < 0 and float(ds["pm.Q"][-1]) < 0       # motoring
    np.testing.assert_allclose(ds["pm.P_hyd.u"], dp * ds["pm.Q"], rtol=1e-12)


def test_pump_motor_motoring_cannot_draw_more_than_its_inlet_passes():
    """Motoring at full command from a supply fed through an orifice from a 15 bar load: the
    orifice passes at most Cd*A*sqrt(2*dp/rho) ~ 12 l/min, the unit asks for 36 (60*0.6).  The
    supply pressure falls into the filling range (p_cav, p_fill), never below p_cav, and the
    pump-motor's flow equals what the orifice passes at that pressure (the independent orifice
    law, steady state: conservation in the supply volume) instead of its displacement flow.
    With eps_min = -0.6 the displacement stops at -0.6."""
    from hydroflex.components import Orifice
    n, Vmax, A, p_load = 2000 / 60, 30e-6, 5e-6, 15e5
    s = System("pm_inlet")
    s.add(tank=Tank(), pm=PumpMotor(n=n, V_max=Vmax, eps_min=-0.6),
          supply=Volume(V=1e-3, start={"p": p_load}), feed=Orifice(A=A),
          load=PressureSource(p=p_load))
    s.connect(s.load.port, s.feed.a)
    s.connect(s.feed.b, s.supply.port, s.pm.b)
    s.connect(s.pm.a, s.tank.port)
    ds = simulate(s, t_end=1.5, dt=1e-3, inputs={"pm.eps_cmd.u": -1.0})
    late = ds.time.values > 1.0
    p_s, Q = ds["supply.p"].values, ds["pm.Q"].values
    assert np.all(p_s > 0.2e5) and np.all((p_s[late] > 0.2e5) & (p_s[late] < 0.8e5))
    assert ds["pm.eps"].values[-1] == pytest.approx(-0.6, abs=1e-3)
    dp = p_load - p_s[late]
    q_orifice = 0.7 * A * np.sqrt(2 / 850.0) * dp / (dp ** 2 + 1e10) ** 0.25
    np.testing.assert_allclose(-Q[late], q_orifice, rtol=1e-3)
    assert -Q[late].max() < 0.6 * 0.6 * n * Vmax                 # well below 0.6 of 60 l/min
