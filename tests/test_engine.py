"""The diesel engine (hydroflex.components.Engine): droop, torque curve, driving a pump.

Hand values: the droop law w = w_set - tau/k_droop at the pump's torque (p - p_tank)*D/(2 pi),
the relief bounding p within [p_crack, p_crack + p_band]; the full-load curve: deceleration
(tau_peak - tau_load)/J, steady speed P_max/tau_load on the constant-power part.
"""
import math

import numpy as np

from hydroflex import simulate
from hydroflex.components import (P_ATM, Constant, Engine, FixedPump, ReliefValve, Tank, Volume)
from hydroflex.components.rotational import Torque
from hydroflex.core import System

W_SET = 2 * math.pi * 2000 / 60      # [rad/s] n_set = 2000 rpm


def pump_rig(k_droop=2.0):
    """Engine -> FixedPump (tank -> volume) -> relief valve -> tank."""
    m = System("engine_rig")
    m.add(engine=Engine(n_set=2000 / 60, k_droop=k_droop, J=0.5), pump=FixedPump(D=30e-6),
          tank=Tank(), line=Volume(V=1e-3), relief=ReliefValve(p_crack=150e5, p_band=1e5, A=1e-4))
    m.connect(m.engine.flange, m.pump.shaft)
    m.connect(m.tank.port, m.pump.a, m.relief.b)
    m.connect(m.pump.b, m.line.port, m.relief.a)
    return m


def test_engine_sags_by_the_droop_law_against_a_relief():
    """Pump at the relief setting: the engine speed is w_set - (p - P_ATM)*D/(2 pi k_droop),
    between the bounds the relief's band gives (hand values), and the pump delivers D*w/(2 pi)
    through the relief (mass balance in steady state)."""
    k, D = 2.0, 30e-6
    res = simulate(pump_rig(k), t_end=2.0, dt=1e-3, init="steady",
                   start={"line.p": 150e5, "engine.w": 180.0})
    w, p = res["engine.w"].values[-1], res["line.p"].values[-1]
    assert 150e5 <= p - P_ATM <= 151e5 + 1.0
    lo = W_SET - (150e5 + 1e5) * D / (2 * math.pi * k)
    hi = W_SET - 150e5 * D / (2 * math.pi * k)
    assert lo - 1e-6 <= w <= hi + 1e-6, (lo, w, hi)
    assert abs(w - (W_SET - (p - P_ATM) * D / (2 * math.pi * k))) < 1e-6 * W_SET
    assert abs(res["relief.q"].values[-1] - D * w / (2 * math.pi)) < 1e-9
    assert np.ptp(res["engine.w"].values) < 1e-6 * W_SET      # it started in steady state


def load_rig(tau_load, **engine):
    m = System("engine_load")
    m.add(engine=Engine(n_set=2000 / 60, **engine), load=Torque(), tl=Constant(k=-tau_load))
    m.connect(m.engine.flange, m.load.flange)
    m.connect(m.tl.y, m.load.tau)
    return m


def test_engine_torque_limit_and_power_curve():
    """Load 500 N.m above tau_peak 400 N.m (P_max large): the engine decelerates at
    (400 - 500)/J = -50 rad/s^2.  Load 300 N.m with P_max = 30 kW: it settles where the
    constant-power curve meets the load, w = P_max/tau_load = 100 rad/s (the approach's
    time constant J/(P_max/w^2) = 0.67 s: 20 s leave exp(-25) of the gap)."""
    res = simulate(load_rig(500.0, k_droop=1e4, tau_peak=400.0, P_max=1e7, J=2.0), t_end=1.0,
                   dt=1e-3, init="start", start={"engine.w": W_SET}, rtol=1e-8, atol=1e-8)
    t, w = res["time"].values, res["engine.w"].values
    late = t > 0.1
    slope = np.polyfit(t[late], w[late], 1)[0]
    assert abs(slope - (-50.0)) < 1e-4
    assert abs(res["engine.tau_e"].values[-1] - 400.0) < 1e-6
    res = simulate(load_rig(300.0, k_droop=1e4, tau_peak=400.0, P_max=30e3, J=2.0), t_end=20.0,
                   dt=0.05, init="start", start={"engine.w": W_SET}, rtol=1e-8, atol=1e-8)
    assert abs(res["engine.w"].values[-1] - 30e3 / 300.0) < 1e-4
