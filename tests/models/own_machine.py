"""A machine of a user's own, not a shipped one: a jib on a pivot held up by a cylinder whose
piston side is sealed through an orifice into a hose, a mass at the tip, a horizontal pull at
the tip ramped to 200 N from 0.2 s to 0.5 s (so its default experiment moves) and a vertical
tip force as the input.  ``build()`` returns it; ``tip_push`` is a scenario for it
(tests/test_own_model.py runs both through every command that takes a model)."""
from __future__ import annotations

import math

from hydroflex.components import Constant, Orifice, Ramp, PlanarCylinder, Tank, Volume, planar
from hydroflex.core import System
from hydroflex.experiments import Scenario

G = 9.81
JIB = {"L": 1.5, "m": 60.0, "m_tip": 150.0, "phi": 0.5,   # m, kg, kg, rad above horizontal
       "base": (0.4, -0.4), "eye": 0.7,                   # m: ground pin, eye along the jib
       "A_a": 1.2e-3, "A_b": 6e-4, "L0": 0.45, "stroke": 0.6, "V_hose": 2e-4}


def build(m_tip=JIB["m_tip"]):
    """The jib System (``m_tip`` [kg] the tip mass)."""
    P = JIB
    c, s_ = math.cos(P["phi"]), math.sin(P["phi"])
    eye = (P["eye"] * c, P["eye"] * s_)
    x_cyl = math.hypot(eye[0] - P["base"][0], eye[1] - P["base"][1]) - P["L0"]
    s = System("own_jib", description="a jib held up by a cylinder sealed into a hose")
    s.add(ground=planar.Fixed(), base=planar.Fixed(x0=P["base"][0], y0=P["base"][1]),
          pivot=planar.Revolute(guess={"phi_rel": P["phi"]}),
          jib=planar.Bar(m=P["m"], L=P["L"], guess={"phi": P["phi"]}),
          tip=planar.PointMass(m=m_tip), tip_load=planar.ExternalLoad(),
          to_eye=planar.FixedTranslation(rx=P["eye"], ry=0.0),
          cyl=PlanarCylinder(L0=P["L0"], A_a=P["A_a"], A_b=P["A_b"], stroke=P["stroke"],
                             kv=2e4, guess={"x": x_cyl}),
          throttle=Orifice(A=2e-6), hose=Volume(V=P["V_hose"]), vent=Tank(),
          no_mass=Constant(k=0.0), pull=Ramp(height=-200.0, t_start=0.2, duration=0.3))
    s.connect(s.no_mass.y, s.tip_load.m_add)
    s.connect(s.pull.y, s.tip_load.f_x)
    s.connect(s.ground.frame, s.pivot.frame_a)
    s.connect(s.pivot.frame_b, s.jib.frame_a, s.to_eye.frame_a)
    s.connect(s.jib.frame_b, s.tip.frame, s.tip_load.frame)
    s.connect(s.base.frame, s.cyl.frame_a)
    s.connect(s.to_eye.frame_b, s.cyl.frame_b)
    s.connect(s.cyl.a, s.throttle.a)
    s.connect(s.throttle.b, s.hose.port)
    s.connect(s.cyl.b, s.vent.port)
    s.output("phi", s.pivot.phi_rel, "rad", "jib angle")
    s.output("p_a", s.cyl.cyl.p_a, "Pa", "cylinder piston-side pressure")
    s.output("p_hose", s.hose.p, "Pa", "hose pressure")
    # tolerance: the FMUs' DefaultExperiment tolerance; at 1e-6 fmpy's CVode sits at the
    # cross-check's 1e-4 target on p_hose (1.0e-4), at 1e-7 it passes with 2e-5 (crosscheck's
    # own hint), as the shipped loaders carry theirs
    s.default_experiment.update(t_end=1.0, dt=1e-2, tolerance=1e-7,
                                init={"mode": "steady", "fix": {"pivot.phi_rel": P["phi"]}})
    return s


def push(t_on=0.2, width=0.1, force=-500.0, edge=0.01, t_end=100.0):
    """A tip-force table [s], [N]: ``force`` for ``width`` s from ``t_on``, linear edges."""
    return ([0.0, t_on, t_on + edge, t_on + width - edge, t_on + width, t_end],
            [0.0, 0.0, force, force, 0.0, 0.0])


def swing(ds, t_stop):
    """Metrics of a tip push: the jib's largest deviation from its start angle after t_stop
    [rad] and the hose pressure's range [Pa]."""
    phi = ds["phi"].values
    after = ds["time"].values >= t_stop
    return {"peak_swing": float(abs(phi[after] - phi[0]).max()),
            "p_hose_range": float(ds["p_hose"].values.max() - ds["p_hose"].values.min())}


tip_push = Scenario("tip-push", "500 N down at the jib tip for 0.1 s from 0.2 s", t_end=1.5,
                    t_stop=0.3, plant_inputs={"tip_load.f_y.u": push()},
                    params={"throttle.A": 3e-6}, metrics=swing, dt=1e-2)
