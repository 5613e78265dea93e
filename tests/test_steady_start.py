"""Steady starts that find the physics (issue 27): a cyclic state (a shaft angle) is left out
of the steady conditions, so a machine in steady motion starts at constant speed; a guess is
one more starting point, never the reason a solvable start fails."""
import math

import pytest
from scipy.optimize import brentq

from hydroflex import System, compile_model, simulate
from hydroflex.components import (P_ATM, CheckValve, Constant, HydraulicMotor, Inertia,
                                  Orifice, PressureSource, ReliefValve, Tank, VariablePump,
                                  Volume, rotational)
from hydroflex.core import ModelError
from hydroflex.initialize import InitializationError, cyclic_states

HST = {"n": 25.0, "D_max": 45e-6, "eps": 0.6, "D_m": 40e-6, "C_leak": 2e-12, "J": 0.5,
       "d": 0.05, "p_charge": 20e5, "p_relief": 350e5, "rho": 850.0}


def hst():
    """Closed-circuit hydrostatic transmission: a variable pump at 1500 rpm (eps = 0.6) feeds
    line A -> motor -> line B -> back to the pump; a relief A -> B; a charge pump (20 bar)
    through a check valve into B, which a flushing orifice B -> tank drains (so the check valve
carries a flow and decides p_B); the motor turns an inertia against a damper."""
    P = HST
    s = System("hst")
    s.add(pump=VariablePump(D_max=P["D_max"], speed=P["n"], start={"eps": P["eps"]}),
          cmd=Constant(k=P["eps"]), line_a=Volume(V=1e-3, guess={"p": 50e5}),
          line_b=Volume(V=1e-3, guess={"p": 20e5}),
          relief=ReliefValve(p_crack=P["p_relief"], p_band=10e5, A=1e-5),
          charge=PressureSource(p=P_ATM + P["p_charge"]), check=CheckValve(A=1e-5),
          flush=Orifice(A=1e-7), tank=Tank(),
          motor=HydraulicMotor(D=P["D_m"], C_leak=P["C_leak"]),
          shaft=Inertia(J=P["J"]), load=rotational.Damper(d=P["d"]),
          ground=rotational.Fixed())
    s.connect(s.cmd.y, s.pump.eps_cmd)
    s.connect(s.pump.b, s.line_a.port, s.motor.a, s.relief.a)
    s.connect(s.motor.b, s.line_b.port, s.pump.a, s.relief.b, s.check.b, s.flush.a)
    s.connect(s.flush.b, s.tank.port)
    s.connect(s.charge.port, s.check.a)
    s.connect(s.motor.shaft, s.shaft.flange, s.load.flange_b)
    s.connect(s.load.flange_a, s.ground.flange)
    return s


def hst_hand(d=HST["d"]):
    """Motor speed at steady motion (damper ``d`` [N.m.s]): pump flow = motor flow + leakage
    + relief leakage,
    Q_p = eps*D_max*n = D_m*w/(2 pi) + C_leak*dp + q_relief(dp), with the damper's torque
    d*w = dp*D_m/(2 pi), so dp = 2 pi d w / D_m; the relief (closed) passes its leakage
    area leak*A by the orifice law.  Solved for w by bisection."""
    P = HST
    leak_area = ReliefValve.leak.start * 1e-5
    dp_t = ReliefValve.dp_t.start
    Qp = P["eps"] * P["D_max"] * P["n"]

    def balance(w):
        dp = 2 * math.pi * d * w / P["D_m"]
        q_rel = 0.7 * leak_area * math.sqrt(2 / P["rho"]) * dp / (dp * dp + dp_t ** 2) ** 0.25
        return P["D_m"] * w / (2 * math.pi) + P["C_leak"] * dp + q_rel - Qp

    return brentq(balance, 1.0, 1e3, xtol=1e-14, rtol=1e-15)


def test_shaft_angle_is_cyclic():
    assert cyclic_states(compile_model(hst())) == ("shaft.phi",)


@pytest.mark.parametrize("how", [{}, {"cyclic": ["shaft.phi"]}, {"free": ["shaft.phi"]}],
                         ids=["auto", "cyclic-named", "free"])
def test_transmission_steady_speed_at_its_hand_value(how):
    ds = simulate(hst(), t_end=0.5, dt=0.05, init="steady", **how)
    w = ds["shaft.w"].values
    # from init="steady" alone: the start is at the hand speed (the solve's tolerance 1e-8
    # scaled, the hand bisection 1e-14: 1e-6 relative is a wide bound) and stays there
    assert w[0] == pytest.approx(hst_hand(), rel=1e-6)
    assert w[-1] == pytest.approx(hst_hand(), rel=1e-6)
    # the low side sits below the charge pressure by the check valve's drop, in its band
    crack, band = CheckValve.p_crack.start, CheckValve.p_band.start
    p_b = float(ds["line_b.p"][0])
    assert P_ATM + HST["p_charge"] - crack - band < p_b < P_ATM + HST["p_charge"] - crack
    assert float(ds["shaft.phi"][0]) == 0.0                 # the cyclic state kept its start


def test_cyclic_off_fails_naming_the_cause_and_the_option():
    with pytest.raises(InitializationError) as err:
        simulate(hst(), t_end=0.1, dt=0.05, init="steady", cyclic=False)
    msg = str(err.value)
    assert "cyclic state" in msg and "cyclic=['shaft.phi']" in msg


def test_cyclic_names_a_state():
    with pytest.raises(ModelError, match=r"cyclic=\['shaft.nope'\]: 'shaft.nope' is not a state"):
        simulate(hst(), t_end=0.1, dt=0.05, init="steady", cyclic=["shaft.nope"])


def ride_control(guess=None):
    """loader-prop with ride control: a gas accumulator (1 l, pre-charge 39.5 bar abs)
    through an orifice on the lift cylinder's piston side."""
    from hydroflex.components import Accumulator
    from hydroflex.models import load_model
    m = load_model("loader-prop")
    m.add(ride_acc=Accumulator(V0=1e-3, p0=39.5e5, guess=guess or {}),
          ride_orifice=Orifice(A=2e-5))
    m.connect(m.lift.cyl.a, m.ride_orifice.a)
    m.connect(m.ride_orifice.b, m.ride_acc.port)
    return m


@pytest.mark.filterwarnings("ignore::hydroflex.inputs.InputWarning")
def test_ride_control_start_with_a_correct_guess_equals_the_start_without():
    keys = ["lift.cyl.p_a", "ride_acc.p", "ride_acc.V_oil", "boom_joint.phi_rel"]
    plain = simulate(ride_control(), t_end=0.01, dt=0.01, variables="all").isel(time=0)
    # the accumulator's gas law at the pressure that holds the boom (no flow at rest, so the
    # accumulator sits at the chamber's pressure): V_oil = V0 * (1 - p0/p), isothermal
    p = float(plain["lift.cyl.p_a"])
    v_hand = 1e-3 * (1 - 39.5e5 / p)
    assert float(plain["ride_acc.V_oil"]) == pytest.approx(v_hand, rel=1e-6)
    guessed = simulate(ride_control({"V_oil": 2.2e-4}), t_end=0.01, dt=0.01,
                       variables="all").isel(time=0)
    # the same equilibrium: each unknown consistent to 1e-8 of its scale (the solver's
    # tolerance), so 1e-6 relative is a bound with a wide margin
    for k in keys:
        assert float(guessed[k]) == pytest.approx(float(plain[k]), rel=1e-6, abs=1e-9), k
