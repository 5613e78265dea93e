"""Three small machines composed from the library, each with its hand calculation:

- ``motor_drive()``: fixed pump at 1500 rpm, relief valve, 4/3 valve, hydraulic motor
  turning an inertia against a damper
- ``accumulator_lift()``: a charged gas accumulator discharging through an orifice into a
  cylinder that lifts a mass
- ``two_link_arm()``: a two-link planar arm whose first link a cylinder holds up

``EXAMPLES`` maps a name to its builder; each builder returns a fresh System, and the
functions beside it give what a hand calculation says (tests/test_examples.py compares).
"""
from __future__ import annotations

import math

import numpy as np

from hydroflex.components import (P_ATM, Accumulator, Constant, Cylinder, Fixed, FixedPump,
                                  HydraulicMotor, Inertia, Mass, Orifice, PlanarCylinder,
                                  ProportionalValve43, ReliefValve, Tank, Volume, planar,
                                  rotational)
from hydroflex.core import System

G = 9.81

# ----------------------------------------------------------------------------- motor drive
MOTOR_DRIVE = {"n_pump": 25.0,      # rev/s (1500 rpm)
               "D_pump": 20e-6,     # m^3/rev: 30 l/min
               "D_motor": 10e-6,    # m^3/rev
               "J": 0.01,           # kg.m^2 on the motor shaft
               "d": 0.04,           # N.m.s/rad load damping
               "p_relief": 150e5, "p_band": 10e5}


def motor_drive(cmd=1.0):
    """Pump -> supply hose (relief to tank) -> 4/3 valve P-A -> motor -> B-T -> tank; the motor
    turns an inertia against a viscous load.  ``cmd``: the spool command (parameter cmd.k)."""
    P = MOTOR_DRIVE
    s = System("motor_drive", description="fixed pump, relief valve, 4/3 valve, hydraulic "
                                          "motor turning an inertia against a damper")
    s.add(tank=Tank(), pump=FixedPump(D=P["D_pump"], speed=P["n_pump"]),
          supply=Volume(V=5e-4, guess={"p": 80e5}),
          relief=ReliefValve(p_crack=P["p_relief"], p_band=P["p_band"]),
          valve=ProportionalValve43(), cmd=Constant(k=cmd),
          motor=HydraulicMotor(D=P["D_motor"]), line_a=Volume(V=1e-4), line_b=Volume(V=1e-4),
          shaft=Inertia(J=P["J"], start={"w": 0.0}), load=rotational.Damper(d=P["d"]),
          ground=rotational.Fixed())
    s.connect(s.tank.port, s.pump.a, s.relief.b, s.valve.T)
    s.connect(s.pump.b, s.supply.port, s.relief.a, s.valve.P)
    s.connect(s.valve.A, s.line_a.port, s.motor.a)
    s.connect(s.motor.b, s.line_b.port, s.valve.B)
    s.connect(s.cmd.y, s.valve.cmd)
    s.connect(s.motor.shaft, s.shaft.flange, s.load.flange_b)
    s.connect(s.load.flange_a, s.ground.flange)
    s.output("w", s.shaft.w, "rad/s", "motor shaft speed")
    s.output("p_supply", s.supply.p, "Pa", "pump pressure")
    s.default_experiment.update(t_end=3.0, dt=1e-3)
    return s


def motor_drive_hand(p_supply=None):
    """Valve open, relief closed: the pump flow turns the motor, w = 2 pi n_p D_p / D_m,
    less what leaks through the valve's two closed edges (P-B, A-T; area A_leak each, at
    most Cd*A_leak*sqrt(2*p_supply/rho) apiece): ``w_min``.  The damper takes d*w, made by
    dp_motor = 2 pi d w / D_m.  Valve centred: the pump flow goes over the relief, whose
    pressure lies in its band p_crack..p_crack + p_band above the tank."""
    P = MOTOR_DRIVE
    w = 2 * math.pi * P["n_pump"] * P["D_pump"] / P["D_motor"]
    out = {"w": w, "dp_motor": 2 * math.pi * P["d"] * w / P["D_motor"],
           "p_relief": (P_ATM + P["p_relief"], P_ATM + P["p_relief"] + P["p_band"])}
    if p_supply is not None:
        V = ProportionalValve43            # the valve's defaults, as the example uses them
        leak = 2 * V.Cd.start * V.A_leak.start * math.sqrt(2 * (p_supply - P_ATM) / V.rho.start)
        out["w_min"] = w - 2 * math.pi * leak / P["D_motor"]
    return out


# ----------------------------------------------------------------------------- accumulator
ACCUMULATOR_LIFT = {"V0": 0.5e-3, "p0": 40e5, "V_oil0": 0.25e-3,     # charged to 80 bar
                    "A_a": 1e-3, "A_b": 5e-4, "m": 500.0, "x0": 0.1, "kv": 5000.0}


def accumulator_lift():
    """An isothermal accumulator charged to 80 bar discharges through an orifice into the
    piston side of a vertical cylinder (rod side vented) that lifts a mass; the cylinder
    starts at the pressure that holds the mass, so the stroke it gains is the oil the gas
    pushes out as it expands to that pressure."""
    P = ACCUMULATOR_LIFT
    p_hold = P_ATM + P["m"] * G / P["A_a"]
    s = System("accumulator_lift", description="a charged accumulator lifting a load")
    s.add(acc=Accumulator(V0=P["V0"], p0=P["p0"], kappa=1.0, start={"V_oil": P["V_oil0"]}),
          valve=Orifice(A=1e-5),
          cyl=Cylinder(A_a=P["A_a"], A_b=P["A_b"], stroke=1.0, kv=P["kv"],
                       start={"x": P["x0"], "p_a": p_hold, "p_b": P_ATM}),
          load=Mass(m=P["m"], g_s=-G, start={"v": 0.0}), ground=Fixed(), vent=Tank())
    s.connect(s.acc.port, s.valve.a)
    s.connect(s.valve.b, s.cyl.a)
    s.connect(s.cyl.b, s.vent.port)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    s.output("x", s.cyl.x, "m", "stroke")
    s.default_experiment.update(t_end=6.0, dt=1e-2)
    return s


def accumulator_lift_hand():
    """p V_gas = const (isothermal): the gas expands from V0 - V_oil0 at p1 = p0 V0/(V0 -
    V_oil0) to p_hold; the oil it pushes out lifts the piston by dV/A_a (the chamber starts
    and ends at p_hold, so its own oil is not compressed)."""
    P = ACCUMULATOR_LIFT
    V_gas1 = P["V0"] - P["V_oil0"]
    p1 = P["p0"] * P["V0"] / V_gas1
    p_hold = P_ATM + P["m"] * G / P["A_a"]
    V_gas2 = p1 * V_gas1 / p_hold
    return {"p1": p1, "p_hold": p_hold, "x_end": P["x0"] + (V_gas2 - V_gas1) / P["A_a"]}


# ----------------------------------------------------------------------------- two-link arm
ARM = {"L1": 1.2, "m1": 40.0, "L2": 0.8, "m2": 20.0, "m_tip": 100.0,
       "base": (0.3, -0.5),          # m, the cylinder's ground pin
       "eye": 0.6,                   # m along link 1: the cylinder's rod eye
       "A_a": 2e-3, "A_b": 1e-3, "L0": 0.55, "stroke": 0.6,
       "phi1": 0.5,                  # rad, link 1 above the horizontal
       "phi2": -0.3}                 # rad, link 2 relative to link 1 (held by a stiff joint)


def two_link_arm():
    """Link 1 (pivot at the origin) carries link 2 on a joint held by a stiff spring at
    phi2; a point mass at link 2's tip; a cylinder from a ground pin to a point of link 1
    holds the arm with its sealed piston chamber (the rod side vented)."""
    P = ARM
    s = System("two_link_arm", description="a two-link planar arm held by a cylinder")
    c1, c2 = math.cos(P["phi1"]), math.sin(P["phi1"])
    a2 = P["phi1"] + P["phi2"]
    eye = np.array([P["eye"] * c1, P["eye"] * c2])
    x_cyl = float(np.hypot(*(eye - np.array(P["base"])))) - P["L0"]
    s.add(ground=planar.Fixed(), base=planar.Fixed(x0=P["base"][0], y0=P["base"][1]),
          joint1=planar.Revolute(guess={"phi_rel": P["phi1"]}),
          link1=planar.Bar(m=P["m1"], L=P["L1"], guess={"phi": P["phi1"]}),
          joint2=planar.Revolute(k=1e7, c=1e4, phi_rel0=P["phi2"], guess={"phi_rel": P["phi2"]}),
          link2=planar.Bar(m=P["m2"], L=P["L2"], guess={"phi": a2}),
          tip=planar.PointMass(m=P["m_tip"]),
          to_eye=planar.FixedTranslation(rx=P["eye"], ry=0.0),
          cyl=PlanarCylinder(L0=P["L0"], A_a=P["A_a"], A_b=P["A_b"], stroke=P["stroke"],
                             kv=2e4, guess={"x": x_cyl}),
          vent=Tank())
    s.connect(s.ground.frame, s.joint1.frame_a)
    s.connect(s.joint1.frame_b, s.link1.frame_a, s.to_eye.frame_a)
    s.connect(s.link1.frame_b, s.joint2.frame_a)
    s.connect(s.joint2.frame_b, s.link2.frame_a)
    s.connect(s.link2.frame_b, s.tip.frame)
    s.connect(s.base.frame, s.cyl.frame_a)
    s.connect(s.to_eye.frame_b, s.cyl.frame_b)
    s.connect(s.cyl.b, s.vent.port)
    s.output("phi1", s.joint1.phi_rel, "rad", "link 1 angle")
    s.output("p_a", s.cyl.cyl.p_a, "Pa", "cylinder piston-side pressure")
    s.default_experiment.update(t_end=1.0, dt=1e-2,
                                init={"mode": "steady", "fix": {"joint1.phi_rel": P["phi1"]}})
    return s


def two_link_arm_hand(k2=1e7):
    """Moments about the pivot: gravity of link 1 at L1/2, of link 2 at its centre and of
    the tip mass, against the cylinder force F along the line base -> eye:
    F * |r_eye x u| = sum m g x_i,  p_a = P_ATM + F/A_a (rod side at P_ATM).  The elbow
    spring k2 gives under link 2's and the tip's weight by tau/k2 (a few 1e-5 rad)."""
    P = ARM
    a1, a2 = P["phi1"], P["phi1"] + P["phi2"]
    for _ in range(3):                  # the elbow's deflection (a contraction: converged)
        tau2 = G * (P["m2"] * P["L2"] / 2 + P["m_tip"] * P["L2"]) * math.cos(a2)
        a2 = P["phi1"] + P["phi2"] - tau2 / k2
    x1 = P["L1"] / 2 * math.cos(a1)
    elbow = P["L1"] * math.cos(a1)
    x2 = elbow + P["L2"] / 2 * math.cos(a2)
    x_tip = elbow + P["L2"] * math.cos(a2)
    M = G * (P["m1"] * x1 + P["m2"] * x2 + P["m_tip"] * x_tip)
    eye = np.array([P["eye"] * math.cos(a1), P["eye"] * math.sin(a1)])
    u = (eye - np.array(P["base"])) / np.linalg.norm(eye - np.array(P["base"]))
    arm = eye[0] * u[1] - eye[1] * u[0]
    F = M / arm
    return {"F": F, "p_a": P_ATM + F / P["A_a"]}


EXAMPLES = {"motor-drive": motor_drive, "accumulator-lift": accumulator_lift,
            "two-link-arm": two_link_arm}
