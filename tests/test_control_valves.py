"""Load-holding, pressure-control, flow-control and directional valves of issue 32 (part B)
against their documented laws written out here in numpy (scipy's brentq where a circuit's
operating point has to be solved), analytic first-order responses, and the LS flow-sharing
claim of a pre-compensated system."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from hydroflex import ModelError, System, simulate
from hydroflex.components import (P_ATM, Constant, CounterbalanceValve, DirectionalValve43,
                                  FlowControlValve, FlowSource, LoadSensingPump, LSSection,
                                  MaxSelect, Orifice, PilotCheckValve, PressureCompensator,
                                  PressureSource, ReducingRelievingValve, ReducingValve,
                                  ReliefValve, SequenceValve, SignalPressureSource, Tank,
                                  TwoStageReliefValve, Volume)

CD, RHO, DP_T, LEAK = 0.7, 850.0, 1e5, 1e-6
# the pressures solved by init="steady" are converged to the Newton tolerance of a few 1e-9
# relative; the laws are evaluated in float64: 1e-7 relative leaves a 10x margin
REL = 1e-7


def cubic(x):
    u = np.clip(x, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def law(dp, A):
    """The orifice law of hydraulic.Orifice, written out."""
    return CD * A * math.sqrt(2 / RHO) * dp / (dp * dp + DP_T * DP_T) ** 0.25


def area(A, s):
    return A * (LEAK + (1 - LEAK) * s)


def bench(valve, ports):
    """The valve with each named port held by a pressure source (inputs ``src_X.p_set.u``);
    a tank-fed volume gives the model the state that a steady start needs."""
    s = System("bench")
    s.add(v=valve, tank=Tank(), fill=Orifice(), dummy=Volume(V=1e-4))
    s.connect(s.tank.port, s.fill.a)
    s.connect(s.fill.b, s.dummy.port)
    for k in ports:
        s.add(f"src_{k}", SignalPressureSource())
        s.connect(getattr(s, f"src_{k}").port, getattr(s.v, k))
    return s


def point(system, **pressures):
    inputs = {f"src_{k}.p_set.u": p for k, p in pressures.items()}
    return simulate(system, t_end=1e-3, dt=1e-3, init="steady", inputs=inputs).isel(time=0)


# ----------------------------------------------------------------------------- load holding
def cbv_ref(pa, pb, px, p_set=200e5, band=20e5, ratio=4.0, A=2e-5, A_check=2e-5):
    s = cubic(((pa - pb) + ratio * max(px - pb, 0.0) - p_set) / band)
    s_c = cubic(((pb - pa) - 0.5e5) / 1e5)
    return law(pa - pb, area(A, s)) - law(pb - pa, area(A_check, s_c))


def test_counterbalance_valve_opens_at_load_plus_ratio_times_pilot():
    """Load 150 bar over a 10 bar valve port: held (leakage only) with no pilot; opening starts
    at p_load + ratio*p_pilot = p_setting (pilot 25 bar over the port: 140 + 4*15 = 200),
    half open 10 bar later, full at 30 bar pilot; the law at each point."""
    b = bench(CounterbalanceValve(), "a b pilot".split())
    q_full = law(140e5, 2e-5)
    for px, s_expected in [(10e5, 0.0), (25e5, 0.0), (27.5e5, 0.5), (30e5, 1.0), (60e5, 1.0)]:
        r = point(b, a=150e5, b=10e5, pilot=px)
        q = float(r["v.q"])
        assert q == pytest.approx(cbv_ref(150e5, 10e5, px), rel=REL)
        assert float(r["v.q_main"]) == pytest.approx(law(140e5, area(2e-5, s_expected)), rel=REL)
        # the closed check leaks backwards (b -> a negative) by its leakage area
        assert float(r["v.q_check"]) == pytest.approx(law(-140e5, area(2e-5, 0.0)), rel=REL)
        if s_expected == 0.0:
            assert q < 1e-5 * q_full               # holds the load: leakage only
    # the pilot below the valve port adds nothing (the pilot piston only pushes)
    r = point(b, a=150e5, b=10e5, pilot=P_ATM)
    assert float(r["v.q_main"]) == pytest.approx(law(140e5, area(2e-5, 0.0)), rel=REL)


def test_counterbalance_valve_lifts_freely_through_its_check():
    """b over a: the main poppet stays closed and the check passes b -> a by the CheckValve law
    (cracking 0.5 bar, full at 1.5 bar)."""
    b = bench(CounterbalanceValve(), "a b pilot".split())
    for dp, s_c in [(1.0e5, 0.5), (20e5, 1.0)]:
        r = point(b, a=100e5, b=100e5 + dp, pilot=P_ATM)
        assert float(r["v.q"]) == pytest.approx(cbv_ref(100e5, 100e5 + dp, P_ATM), rel=REL)
        assert -float(r["v.q_check"]) == pytest.approx(-law(dp, area(2e-5, s_c)), rel=REL)
        assert float(r["v.q"]) < 0                  # into the load


def test_pilot_operated_check_valve():
    """Free flow a -> b; a load at b held until ratio*(p_pilot - p_a) exceeds
    (p_b - p_a) + p_crack, released fully p_band later."""
    b = bench(PilotCheckValve(), "a b pilot".split())
    r = point(b, a=50e5, b=40e5, pilot=P_ATM)       # forward, unpiloted: open
    assert float(r["v.q"]) == pytest.approx(law(10e5, 2e-5), rel=REL)
    # load 100 bar at b, 10 bar at a: threshold pilot = 10 + (90 + 0.5)/3 bar
    threshold = 10e5 + (90e5 + 0.5e5) / 3
    for px, s in [(P_ATM, 0.0), (threshold, 0.0), (threshold + 1e5 / 3, 0.5),
                  (threshold + 2e5 / 3, 1.0)]:
        r = point(b, a=10e5, b=100e5, pilot=px)
        assert float(r["v.q"]) == pytest.approx(law(-90e5, area(2e-5, s)), rel=REL)
        assert float(r["v.q"]) < 0                  # the load comes down b -> a


# ----------------------------------------------------------------------------- pressure control
def reducing_rig(p_supply):
    """Supply -> 2-way reducing valve -> volume -> orifice (1e-5 m^2) -> tank."""
    s = System("reduce")
    s.add(src=PressureSource(p=p_supply), rv=ReducingValve(), out=Volume(V=1e-4,
          guess={"p": 31e5}), load=Orifice(A=1e-5), tank=Tank())
    s.connect(s.src.port, s.rv.a)
    s.connect(s.rv.b, s.out.port, s.load.a)
    s.connect(s.load.b, s.tank.port)
    return s


# from 80 bar up (a supply at 60 bar cannot push the 30 bar load flow through the open
# valve: it does not regulate there, and brentq agrees)
@pytest.mark.parametrize("p_supply", [80e5, 120e5, 250e5])
def test_reducing_valve_holds_its_outlet_within_the_band(p_supply):
    """The outlet settles where the valve's flow equals the load orifice's (solved here with
    brentq) and between p_set and p_set + p_band over the drain, whatever the supply."""
    r = simulate(reducing_rig(p_supply), t_end=1e-3, dt=1e-3, init="steady").isel(time=0)

    def balance(p):
        s = 1 - cubic((p - P_ATM - 30e5) / 2e5)
        return law(p_supply - p, area(1e-5, s)) - law(p - P_ATM, 1e-5)

    p_ref = brentq(balance, P_ATM + 1.0, p_supply, xtol=1e-3, rtol=1e-14)
    p_out = float(r["out.p"])
    assert p_out == pytest.approx(p_ref, rel=REL)
    assert P_ATM + 30e5 <= p_out <= P_ATM + 32e5


def test_reducing_relieving_valve_lets_an_overpressed_outlet_down():
    """Outlet (over tank) below the setting: P-A open, A-T shut; above p_set + p_band: P-A
    closed and A-T relieving, by the documented laws."""
    b = bench(ReducingRelievingValve(), "a b t".split())
    for pbt in [20e5, 31e5, 33e5, 40e5]:
        r = point(b, a=100e5, b=2e5 + pbt, t=2e5)
        s_pa = 1 - cubic((pbt - 30e5) / 2e5)
        s_at = cubic((pbt - 32e5) / 2e5)
        assert float(r["v.q"]) == pytest.approx(law(98e5 - pbt, area(1e-5, s_pa)), rel=REL)
        assert float(r["v.q_relief"]) == pytest.approx(law(pbt, area(1e-5, s_at)), rel=REL)
    r = point(b, a=100e5, b=42e5, t=2e5)
    assert float(r["v.q_relief"]) > 100 * float(r["v.q"]) > 0


def test_sequence_valve_setting_does_not_move_with_the_secondary():
    """Half open at p_set + p_band/2 over the drain whether the secondary is at 10 or 45 bar,
    where a relief valve of the same setting (on a - b) would be shut."""
    b = bench(SequenceValve(), "ab")
    pa = P_ATM + 52.5e5
    for pb in [10e5, 45e5]:
        r = point(b, a=pa, b=pb)
        assert float(r["v.q"]) == pytest.approx(law(pa - pb, area(2e-5, 0.5)), rel=REL)
    relief = bench(ReliefValve(p_crack=50e5, p_band=5e5, A=2e-5), "ab")
    r = point(relief, a=pa, b=45e5)
    assert float(r["v.q"]) < 1e-5 * law(pa - 45e5, 2e-5)


def test_two_stage_relief_main_spool_follows_its_time_constant():
    """A held pressure p_set + p_band/2 over tank: the pilot is half open at once, the main
    spool follows x = 0.5*(1 - exp(-t/tau)) and the flow is the law at that opening.  The
    solver tolerances (rtol = atol = 1e-6 on x) bound the error; 1e-4 leaves 100x."""
    s = bench(TwoStageReliefValve(), "ab")
    dp = 202.5e5
    ds = simulate(s, t_end=0.05, dt=1e-3, init="start",
                  inputs={"src_a.p_set.u": P_ATM + dp, "src_b.p_set.u": P_ATM})
    t = ds.time.values
    x_ref = 0.5 * (1 - np.exp(-t / 0.01))
    np.testing.assert_allclose(ds["v.x"].values, x_ref, atol=1e-4)
    q_ref = law(dp, area(1e-4, x_ref)) + law(dp, area(1e-6, 0.5))
    np.testing.assert_allclose(ds["v.q"].values, q_ref, rtol=1e-3)


def relief_rig(tau):
    s = System("pump_relief")
    s.add(pump=FlowSource(Q=1e-3), line=Volume(V=1e-3, start={"p": 150e5}),
          relief=TwoStageReliefValve(tau=tau), tank=Tank())
    s.connect(s.pump.port, s.line.port, s.relief.a)
    s.connect(s.relief.b, s.tank.port)
    return s


def test_two_stage_relief_overshoots_by_its_lag_then_settles_where_flow_balances():
    """60 l/min into a litre of oil: the pressure overshoots the final value while the main
    spool opens (more with tau = 20 ms than with 1 ms) and settles where the valve passes the
    pump flow (solved here with brentq)."""
    def q_valve(p):
        dp = p - P_ATM
        s = cubic((dp - 200e5) / 5e5)
        return law(dp, area(1e-4, s)) + law(dp, area(1e-6, s))

    p_final = brentq(lambda p: q_valve(p) - 1e-3, P_ATM + 200e5, P_ATM + 206e5, rtol=1e-14)
    peaks = []
    for tau in (1e-3, 20e-3):
        ds = simulate(relief_rig(tau), t_end=0.6, dt=1e-3)
        p = ds["line.p"].values
        # the last 0.1 s: settled within the solver's tolerance (rtol 1e-6 ~ 20 Pa) x 100
        assert np.all(np.abs(p[-100:] - p_final) < 2e3)
        peaks.append(p.max() - p_final)
    assert peaks[1] > 5e5                          # a visible overshoot with the slow spool
    assert peaks[1] > 3 * peaks[0]


# ----------------------------------------------------------------------------- flow control
def fcv_ref(dp, A_m=1e-5, A_c=4e-5, dp_c=10e5, band=1e5):
    def balance(dp_m):
        return law(dp - dp_m, area(A_c, 1 - cubic((dp_m - dp_c) / band))) - law(dp_m, A_m)
    return law(brentq(balance, 0.0, dp, xtol=1e-6, rtol=1e-14), A_m)


def test_compensated_flow_control_valve_holds_its_flow_above_the_minimum_drop():
    """The series law solved with brentq at each drop; above ~13 bar the flow stays between
    Cd*A_m*sqrt(2*dp_c/rho) and Cd*A_m*sqrt(2*(dp_c + p_band)/rho) up to 200 bar."""
    b = bench(FlowControlValve(), "ab")
    q_lo, q_hi = law(10e5, 1e-5), law(11e5, 1e-5)
    flows = []
    for dp in [2e5, 8e5, 13e5, 30e5, 100e5, 200e5]:
        r = point(b, a=10e5 + dp, b=10e5)
        q = float(r["v.q"])
        assert q == pytest.approx(fcv_ref(dp), rel=1e-6)
        flows.append(q)
        if dp >= 13e5:
            assert q_lo <= q <= q_hi
    assert flows[0] < 0.5 * q_lo                   # below the minimum drop: two orifices


def compensator_rig(p_supply, p_load):
    """Supply -> pre-compensator -> metering orifice (1.1e-5 m^2) -> load, the compensator
    sensing the load pressure (a Constant signal: what the spool's LS port reads)."""
    s = System("comp")
    s.add(src=PressureSource(p=p_supply), comp=PressureCompensator(),
          mid=Volume(V=1e-5, start={"p": p_load}), meter=Orifice(A=1.1e-5),
          load=PressureSource(p=p_load), sense=Constant(k=p_load))
    s.connect(s.src.port, s.comp.a)
    s.connect(s.comp.b, s.mid.port, s.meter.a)
    s.connect(s.meter.b, s.load.port)
    s.connect(s.sense.y, s.comp.p_LS)
    return s


@pytest.mark.parametrize("p_supply, p_load", [(150e5, 50e5), (150e5, 120e5), (250e5, 20e5)])
def test_pressure_compensator_holds_the_metering_drop(p_supply, p_load):
    """Started at the load pressure, the node between compensator and metering edge settles
    (within 50 ms: its time constant is well under 1 ms) where both laws pass the same flow
    (brentq), the metering drop in the 10..11 bar band whatever the load.  Tolerance: the
    solver's rtol 1e-6 times 10."""
    r = simulate(compensator_rig(p_supply, p_load), t_end=0.05, dt=1e-3,
                 init="start").isel(time=-1)

    def balance(p):
        s = 1 - cubic((p - p_load - 10e5) / 1e5)
        return law(p_supply - p, area(4e-5, s)) - law(p - p_load, 1.1e-5)

    p_ref = brentq(balance, p_load, p_supply, xtol=1e-3, rtol=1e-14)
    assert float(r["mid.p"]) == pytest.approx(p_ref, rel=1e-5)
    assert 10e5 <= p_ref - p_load <= 11e5


def ls_rig(p1=50e5, p2=120e5):
    """An LS pump (30 cm^3/rev, margin 20 bar) feeding two pre-compensated LS sections whose
    A ports work against loads held at p1 and p2 (pressure sources)."""
    s = System("ls2")
    s.add(tank=Tank(), pump=LoadSensingPump(V_max=30e-6, margin=20e5, dp_band=2e5, T=0.02),
          relief=ReliefValve(p_crack=250e5, p_band=10e5),
          supply=Volume(V=5e-4, guess={"p": 140e5}), sec1=LSSection(), sec2=LSSection(),
          ls=MaxSelect(n=2), load1=PressureSource(p=p1), load2=PressureSource(p=p2))
    s.connect(s.tank.port, s.pump.a, s.relief.b, s.sec1.T, s.sec2.T, s.sec1.B, s.sec2.B)
    s.connect(s.pump.b, s.supply.port, s.relief.a, s.sec1.P, s.sec2.P)
    s.connect(s.sec1.A, s.load1.port)
    s.connect(s.sec2.A, s.load2.port)
    s.connect(s.sec1.p_LS, s.ls.u0)
    s.connect(s.sec2.p_LS, s.ls.u1)
    s.connect(s.ls.y, s.pump.p_LS)
    return s


def test_two_ls_sections_share_a_pump_and_the_higher_load_starves_first():
    """Spools at 0.6 (metering area 20 mm^2 * 5/9): with the pump ahead (60 l/min) each
    section passes Cd*A*sqrt(2*dp_m/rho) with dp_m within the compensator's 10..11 bar band,
    whatever its load; at half speed (30 l/min, less than the two set flows) the pump is at
    full displacement, the light section keeps its set flow and the 120 bar section gets what
    is left: a pre-compensated system starves its highest load first."""
    A_m = 2e-5 * (0.6 - 0.1) / 0.9 + 5e-9
    q_lo, q_hi = law(10e5, A_m), law(11e5, A_m)
    guesses = {"sec1.comp.dp": 80e5, "sec2.comp.dp": 10e5, "sec1.spool.x": 0.6,
               "sec2.spool.x": 0.6}
    cmd = {"sec1.spool.cmd.u": 0.6, "sec2.spool.cmd.u": 0.6}
    s = ls_rig()
    full = simulate(s, t_end=1e-3, dt=1e-3, init="steady", start=guesses,
                    inputs=cmd).isel(time=0)
    for sec in ("sec1", "sec2"):
        assert q_lo <= float(full[f"{sec}.spool.q_PA"]) <= q_hi
    assert float(full["pump.eps"]) < 0.95
    q_pump = 0.5 * 30e-6 * 2000 / 60
    sat = simulate(s, t_end=1e-3, dt=1e-3, init="steady", start=guesses, inputs=cmd,
                   params={"pump.n": 1000 / 60}).isel(time=0)
    q1, q2 = float(sat["sec1.spool.q_PA"]), float(sat["sec2.spool.q_PA"])
    assert float(sat["pump.eps"]) == pytest.approx(1.0, abs=1e-6)
    # oil conserved at the supply node; the P-B edges' leakage (5e-9 m^2: ~0.6 ml/s each at
    # 120-140 bar) and the shut relief take the rest: under 0.5 % of the pump
    q_out = float(sat["sec1.comp.q"]) + float(sat["sec2.comp.q"]) + float(sat["relief.q"])
    assert q_out == pytest.approx(float(sat["pump.Q"]), rel=1e-9)
    assert float(sat["pump.Q"]) == pytest.approx(q_pump, rel=1e-9)
    assert q1 + q2 == pytest.approx(q_pump, rel=5e-3)
    assert q_lo <= q1 <= q_hi                             # the light load keeps its flow
    assert q2 < 0.5 * q_lo                                # the heavy one starves
    # the starved section's compensator is wide open: its metering dp is what is left
    p_s = float(sat["supply.p"])
    assert p_s < 120e5 + 10e5


# ----------------------------------------------------------------------------- directional
def test_directional_valve_centres():
    """Spool centred: each centre's passages pass the orifice law with A_c_max (the rest
    shut to leakage); at 0.05 (half the overlap) half the area; at 0.6 no centre flow and the
    metering edges of ProportionalValve43."""
    p = dict(P=150e5, A=80e5, B=30e5, T=2e5)
    A_c, A_leak = 2e-5, 5e-9
    open_edges = {"closed": (), "open": ("PcT", "AcT", "BcT"), "tandem": ("PcT",),
                  "float": ("AcT", "BcT")}
    dp = {"PcT": p["P"] - p["T"], "AcT": p["A"] - p["T"], "BcT": p["B"] - p["T"]}
    for centre, edges in open_edges.items():
        b = bench(DirectionalValve43(centre=centre), "PABT")
        for x, o_c in [(0.0, 1.0), (0.05, 0.5), (0.6, 0.0)]:
            r = simulate(b, t_end=1e-3, dt=1e-3, init="steady",
                         inputs={"v.cmd.u": x, **{f"src_{k}.p_set.u": v for k, v in p.items()}}
                         ).isel(time=0)
            for e in ("PcT", "AcT", "BcT"):
                expected = law(dp[e], A_c * o_c) if e in edges else 0.0
                assert float(r[f"v.q_{e}"]) == pytest.approx(expected, rel=REL, abs=1e-15), \
                    (centre, x, e)
            o = max((x - 0.1) / 0.9, 0.0)
            assert float(r["v.q_PA"]) == pytest.approx(law(70e5, 2e-5 * o + A_leak), rel=REL)
            # oil is conserved: what enters P and A leaves through B and T
            total = sum(float(r[f"src_{k}.port.q"]) for k in "PABT")
            assert total == pytest.approx(0.0, abs=1e-12)


def test_directional_valve_first_order_spool():
    """order=1: x = 1 - exp(-2*pi*f_n*t) after a step command; the solver's 1e-6 tolerance
    times 100 bounds the error."""
    b = bench(DirectionalValve43(order=1, f_n=20.0), "PABT")
    ds = simulate(b, t_end=0.05, dt=1e-3, init="start",
                  inputs={"v.cmd.u": 1.0, "src_P.p_set.u": 100e5, "src_A.p_set.u": 50e5,
                          "src_B.p_set.u": 10e5, "src_T.p_set.u": 2e5})
    t = ds.time.values
    np.testing.assert_allclose(ds["v.x"].values, 1 - np.exp(-2 * math.pi * 20.0 * t), atol=1e-4)


def test_directional_valve_rejects_an_unknown_centre_or_order():
    with pytest.raises(ModelError, match=r"DirectionalValve43 'v'.*centre 'regen'.*closed"):
        DirectionalValve43("v", centre="regen")
    with pytest.raises(ModelError, match=r"DirectionalValve43 'v'.*order must be 1 or 2"):
        DirectionalValve43("v", order=3)
