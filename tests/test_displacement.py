"""Hydraulic motor, pumps with a shaft and the gas accumulator against hand calculations."""
import math

import numpy as np
import pytest

from hydroflex import System, simulate
from hydroflex.components import (P_ATM, Accumulator, FixedPump, FlowSource, HydraulicMotor,
                                  Inertia, PressureSource, Tank, VariablePump, Volume,
                                  rotational)

TOL = dict(rtol=1e-9, atol=1e-9)


def test_motor_speed_is_flow_over_displacement_and_torque_dp_D_over_2pi():
    """Flow Q into a motor of D [m^3/rev] turns it at n = Q/D [rev/s]; the damper d on the
    shaft then takes tau = d*w, which the motor makes from dp = 2*pi*tau/D (steady state,
    the oil in a hose between pump and motor)."""
    Q, D, d = 1e-4, 20e-6, 0.5
    s = System("motor_flow")
    s.add(src=FlowSource(Q=Q), hose=Volume(V=1e-4, guess={"p": 40e5}),
          motor=HydraulicMotor(D=D), tank=Tank(), load=Inertia(J=0.1),
          damper=rotational.Damper(d=d),
          ground=rotational.Fixed())
    s.connect(s.src.port, s.hose.port, s.motor.a)
    s.connect(s.motor.b, s.tank.port)
    s.connect(s.motor.shaft, s.load.flange, s.damper.flange_b)
    s.connect(s.damper.flange_a, s.ground.flange)
    ds = simulate(s, t_end=0.1, dt=1e-2, init="steady", free=["load.phi"], **TOL)
    w = 2 * math.pi * Q / D
    np.testing.assert_allclose(ds["motor.n"], Q / D, rtol=1e-7)
    np.testing.assert_allclose(ds["load.w"], w, rtol=1e-7)
    np.testing.assert_allclose(ds["motor.a.p"] - P_ATM, 2 * math.pi * d * w / D, rtol=1e-7)


def test_motor_from_a_pressure_source_spins_up_with_time_constant_J_over_d():
    """dp*D/(2 pi) = J dw/dt + d w: w = w_ss (1 - exp(-t d/J)), w_ss = dp D/(2 pi d)."""
    dp, D, J, d = 50e5, 10e-6, 0.02, 0.1
    s = System("motor_dp")
    s.add(src=PressureSource(p=P_ATM + dp), motor=HydraulicMotor(D=D), tank=Tank(),
          load=Inertia(J=J, start={"w": 0.0, "phi": 0.0}), damper=rotational.Damper(d=d),
          ground=rotational.Fixed())
    s.connect(s.src.port, s.motor.a)
    s.connect(s.motor.b, s.tank.port)
    s.connect(s.motor.shaft, s.load.flange, s.damper.flange_b)
    s.connect(s.damper.flange_a, s.ground.flange)
    ds = simulate(s, t_end=1.0, dt=1e-2, **TOL)
    t = ds.time.values
    w_ss = dp * D / (2 * math.pi * d)
    np.testing.assert_allclose(ds["load.w"], w_ss * (1 - np.exp(-t * d / J)), atol=1e-6 * w_ss)
    np.testing.assert_allclose(ds["motor.tau"], dp * D / (2 * math.pi), rtol=1e-9)
    np.testing.assert_allclose(ds["motor.Q"], D * ds["load.w"] / (2 * math.pi), rtol=1e-9)


@pytest.mark.parametrize("kind", ["fixed", "variable"])
def test_pump_at_speed_delivers_D_n_and_draws_dp_D_over_2pi(kind):
    n, D, p_out, T = 25.0, 30e-6, 100e5, 0.02
    pump = FixedPump(D=D, speed=n) if kind == "fixed" else \
        VariablePump(D_max=D, T=T, speed=n, start={"eps": 0.0})
    s = System("pump")
    s.add(tank=Tank(), pump=pump, load=PressureSource(p=p_out))
    s.connect(s.tank.port, s.pump.a)
    s.connect(s.pump.b, s.load.port)
    inputs = {"pump.eps_cmd.u": 0.5} if kind == "variable" else None
    ds = simulate(s, t_end=0.2, dt=1e-2, inputs=inputs, **TOL)
    t = ds.time.values
    frac = 1.0 if kind == "fixed" else 0.5 * (1 - np.exp(-t / T))
    np.testing.assert_allclose(ds["pump.Q"], D * n * frac, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(ds["pump.w"], 2 * math.pi * n)
    np.testing.assert_allclose(ds["pump.tau"], (p_out - P_ATM) * D * frac / (2 * math.pi),
                               rtol=1e-7, atol=1e-9)


def test_pump_at_speed_leaks_back_and_a_variable_pump_motors_at_negative_command():
    """Q = D*n*eps - C_leak*(b.p - a.p): the leakage flows back from the delivery side
    (100 bar: 1e-11*99 bar = 9.9e-5 m^3/s of the 7.5e-4 delivered); a VariablePump
    commanded to -0.5 motors, Q = -0.5*D*n after its lag (the load drives it backwards)."""
    n, D, C, p_out, T = 25.0, 30e-6, 1e-11, 100e5, 0.02
    dp = p_out - P_ATM
    for pump, cmd, frac in ((FixedPump(D=D, speed=n, C_leak=C), None, 1.0),
                            (VariablePump(D_max=D, T=T, speed=n, C_leak=C, start={"eps": 0.0}),
                             -0.5, -0.5)):
        s = System("pump")
        s.add(tank=Tank(), pump=pump, load=PressureSource(p=p_out))
        s.connect(s.tank.port, s.pump.a)
        s.connect(s.pump.b, s.load.port)
        ds = simulate(s, t_end=0.4, dt=1e-2, inputs=cmd and {"pump.eps_cmd.u": cmd}, **TOL)
        # settled: e^-20 of the lag left at 0.4 s
        assert float(ds["pump.Q"][-1]) == pytest.approx(D * n * frac - C * dp, rel=1e-7)
        assert float(ds["pump.b.q"][-1]) == -float(ds["pump.Q"][-1])


def test_shaft_driven_pump_hydrostatic_transformer():
    """A motor (D_m, dp_m) drives a pump (D_p, dp_p) on one shaft with a damper d:
    steady w = (dp_m D_m - dp_p D_p) / (2 pi d); the pump delivers D_p w / (2 pi)."""
    dp_m, D_m, dp_p, D_p, d = 100e5, 20e-6, 50e5, 30e-6, 0.2
    s = System("transformer")
    s.add(hi=PressureSource(p=P_ATM + dp_m), motor=HydraulicMotor(D=D_m), tank=Tank(),
          pump=FixedPump(D=D_p), out=PressureSource(p=P_ATM + dp_p),
          shaft=Inertia(J=1e-3, start={"w": 0.0}), damper=rotational.Damper(d=d),
          ground=rotational.Fixed())
    s.connect(s.hi.port, s.motor.a)
    s.connect(s.motor.b, s.tank.port, s.pump.a)
    s.connect(s.pump.b, s.out.port)
    s.connect(s.motor.shaft, s.pump.shaft, s.shaft.flange, s.damper.flange_b)
    s.connect(s.damper.flange_a, s.ground.flange)
    ds = simulate(s, t_end=0.2, dt=1e-2, **TOL)          # J/d = 5 ms: settled
    w = (dp_m * D_m - dp_p * D_p) / (2 * math.pi * d)
    assert float(ds["shaft.w"][-1]) == pytest.approx(w, rel=1e-7)
    assert float(ds["pump.Q"][-1]) == pytest.approx(D_p * w / (2 * math.pi), rel=1e-7)
    assert float(ds["pump.tau"][-1]) == pytest.approx(dp_p * D_p / (2 * math.pi), rel=1e-9)


@pytest.mark.parametrize("kappa", [1.0, 1.4])
def test_accumulator_charging_follows_p_V_kappa_constant(kappa):
    """A constant flow Q into an accumulator pre-charged to p0 at V0:
    p(t) = p0 * (V0 / (V0 - Q t))^kappa, and p * V_gas^kappa stays p0 * V0^kappa."""
    V0, p0, Q = 2e-3, 40e5, 2e-4
    s = System("acc")
    s.add(src=FlowSource(Q=Q), acc=Accumulator(V0=V0, p0=p0, kappa=kappa,
                                               start={"V_oil": 0.0}))
    s.connect(s.src.port, s.acc.port)
    ds = simulate(s, t_end=5.0, dt=0.05, **TOL)
    t = ds.time.values
    np.testing.assert_allclose(ds["acc.p"], p0 * (V0 / (V0 - Q * t)) ** kappa, rtol=1e-9)
    np.testing.assert_allclose(ds["acc.p"] * ds["acc.V_gas"] ** kappa, p0 * V0 ** kappa,
                               rtol=1e-9)
    assert float(ds["acc.p"][-1]) == pytest.approx(p0 * 2 ** kappa, rel=1e-9)   # half full
