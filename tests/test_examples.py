"""The three example machines of issue 19 (hydroflex.machines.examples) against their hand
calculations."""
import math

import warnings

import numpy as np
import pytest

import hydroflex as hf

from hydroflex import simulate
from hydroflex.components import P_ATM, pressure_floor
from hydroflex.machines import examples as ex


def test_motor_drive_speed_torque_and_relief():
    s = ex.motor_drive()
    ds = simulate(s)                                     # 3 s: J/d = 0.25 s, settled
    p_supply = float(ds["p_supply"][-1])
    hand = ex.motor_drive_hand(p_supply)
    w = float(ds["w"][-1])
    assert hand["w_min"] <= w <= hand["w"]               # pump flow less the valve's leakage
    assert hand["w"] - w < 0.01 * hand["w"]
    # torque dp*D/(2 pi) = d*w + J*dw/dt (the shaft still gains ~0.3 rad/s^2 as the supply
    # pressure settles; dw/dt from the last output step, error ~ dt*d2w/dt2, tiny)
    P = ex.MOTOR_DRIVE
    dp = float(ds["motor.a.p"][-1] - ds["motor.b.p"][-1])
    t = ds.time.values
    dw = float(ds["w"][-1] - ds["w"][-2]) / (t[-1] - t[-2])
    assert dp * P["D_motor"] / (2 * math.pi) == pytest.approx(P["d"] * w + P["J"] * dw, rel=1e-5)
    assert p_supply < hand["p_relief"][0]                # relief closed
    closed = simulate(s, params={"cmd.k": 0.0})          # centred: all over the relief
    lo, hi = hand["p_relief"]
    assert lo < float(closed["p_supply"][-1]) < hi
    assert abs(float(closed["w"][-1])) < 1e-6 * hand["w"]


def test_accumulator_lift_stroke_from_p_V_constant():
    s = ex.accumulator_lift()
    ds = simulate(s)
    hand = ex.accumulator_lift_hand()
    assert float(ds["acc.p"][0]) == pytest.approx(hand["p1"], rel=1e-12)
    assert float(ds["acc.p"][-1]) == pytest.approx(hand["p_hold"], rel=1e-4)
    # the hand calculation takes the oil as incompressible; the chamber's oil is compressed
    # during the lift by at most (p_max - p_hold)/B_eff of its volume, which bounds the error
    P = ex.ACCUMULATOR_LIFT
    V_a = P["A_a"] * float(ds["x"].max()) + 1e-4
    bound = V_a * float(ds["cyl.p_a"].max() - hand["p_hold"]) / 1.4e9 / P["A_a"]
    x = float(ds["x"][-1])
    assert abs(x - hand["x_end"]) <= bound
    assert abs(x - hand["x_end"]) < 1e-3 * (hand["x_end"] - P["x0"])


def test_two_link_arm_static_pressure():
    s = ex.two_link_arm()                                # steady start at phi1 = 0.5 rad
    ds = simulate(s)
    hand = ex.two_link_arm_hand()
    assert float(ds["phi1"][0]) == pytest.approx(ex.ARM["phi1"], abs=1e-12)
    assert float(ds["p_a"][0]) == pytest.approx(hand["p_a"], rel=1e-7)
    # it is an equilibrium: the arm stays where it started
    assert np.ptp(ds["phi1"].values) < 1e-6
    assert float(ds["p_a"][0]) > P_ATM


def test_two_link_arm_steady_start_without_a_pressure_guess_holds_the_load():
    # init="steady" with no fix and no pressure guess (issue 19 item 3): the plain solve lands
    # on the end stop with the chamber at atmosphere (the guesses chose it: the warning test in
    # test_composing.py); the cylinder's hint holds its stroke at the guess (the geometry of
    # phi1 = 0.5 rad) first, which gives the pressure that holds the arm, F/A of the moment
    # balance, and the released solve stays there
    s = ex.two_link_arm()
    with warnings.catch_warnings():
        warnings.simplefilter("error", hf.InitializationWarning)
        ds = simulate(s, init="steady", fix={})
    hand = ex.two_link_arm_hand()
    # the stroke guess is the geometry of phi1 to rounding: phi1 back to 1e-12
    assert float(ds["phi1"][0]) == pytest.approx(ex.ARM["phi1"], abs=1e-9)
    assert float(ds["p_a"][0]) == pytest.approx(hand["p_a"], rel=1e-7)
    assert float(ds["p_a"][0]) > 10 * pressure_floor(1e-3)
    assert np.ptp(ds["phi1"].values) < 1e-6             # an equilibrium: it stays
