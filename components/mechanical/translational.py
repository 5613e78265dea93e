"""1-D translational mechanics (MSL Mechanics.Translational conventions).

A flange carries the absolute position ``s`` [m] and the force ``f`` [N] that the outside
exerts on the component through it, positive in +s ("positive into the component").
A mass obeys m*der(v) = sum of its flange forces + m*g_s.
"""
from __future__ import annotations

from hydroflex.core import Component, Param, Var, der

from ..control.interfaces import RealInput, RealOutput
from .interfaces import Flange


class Mass(Component):
    """Rigid mass: der(s) = v, m*der(v) = flange.f + m*g_s.

    States: s [m], v [m/s].  Connectors: flange (connect any number of parts to it).
    """

    flange = Flange()
    m = Param(1.0, unit="kg", min=0, doc="mass")
    g_s = Param(0.0, unit="m/s^2", doc="gravity acceleration along +s")
    s = Var(0.0, unit="m", doc="position", nominal=0.1)
    v = Var(0.0, unit="m/s", doc="velocity", nominal=0.1)

    def equations(self):
        yield self.flange.s == self.s
        yield der(self.s) == self.v
        yield self.m * der(self.v) == self.flange.f + self.m * self.g_s


class Compliant(Component):
    """Partial: two flanges, s_rel = flange_b.s - flange_a.s, force f from a to b."""

    flange_a = Flange()
    flange_b = Flange()
    s_rel = Var(0.0, unit="m", doc="relative position flange_b - flange_a", nominal=0.1)
    f = Var(0.0, unit="N", doc="force in the element (tension positive)", nominal=1e3)

    def equations(self):
        yield self.s_rel == self.flange_b.s - self.flange_a.s
        yield self.flange_b.f == self.f
        yield self.flange_a.f == -self.f
        yield from self.law()

    def law(self):
        return iter(())


class Spring(Compliant):
    """Linear spring f = c*(s_rel - s_rel0)."""

    c = Param(1e5, unit="N/m", min=0, doc="stiffness")
    s_rel0 = Param(0.0, unit="m", doc="unstretched length")

    def law(self):
        yield self.f == self.c * (self.s_rel - self.s_rel0)


class Damper(Compliant):
    """Linear damper f = d*der(s_rel)."""

    d = Param(1e3, unit="N.s/m", min=0, doc="damping coefficient")

    def law(self):
        yield self.f == self.d * der(self.s_rel)


class SpringDamper(Compliant):
    """Spring and damper in parallel."""

    c = Param(1e5, unit="N/m", min=0, doc="stiffness")
    d = Param(1e3, unit="N.s/m", min=0, doc="damping coefficient")
    s_rel0 = Param(0.0, unit="m", doc="unstretched length")

    def law(self):
        yield self.f == self.c * (self.s_rel - self.s_rel0) + self.d * der(self.s_rel)


class Rod(Compliant):
    """Massless rigid rod of length L: flange_b.s = flange_a.s + L."""

    L = Param(0.0, unit="m", doc="length")

    def law(self):
        yield self.s_rel == self.L


class Fixed(Component):
    """Ground at position s0.  Connectors: flange."""

    flange = Flange()
    s0 = Param(0.0, unit="m", doc="fixed position")

    def equations(self):
        yield self.flange.s == self.s0


class Force(Component):
    """Force from a signal, applied to whatever the flange connects to, in +s.  Connectors:
    flange, f (input) [N]."""

    flange = Flange()
    f = RealInput(doc="force [N]")

    def equations(self):
        yield self.flange.f == -self.f.u          # it pushes the connected part in +s


class PositionSensor(Component):
    """Absolute position of a flange.  Connectors: flange, s (output) [m]."""

    flange = Flange()
    s = RealOutput()

    def equations(self):
        yield self.flange.f == 0
        yield self.s.u == self.flange.s


class SpeedSensor(Component):
    """Absolute velocity of a flange.  Connectors: flange, v (output) [m/s]."""

    flange = Flange()
    v = RealOutput()

    def equations(self):
        yield self.flange.f == 0
        yield self.v.u == der(self.flange.s)


class ForceSensor(Component):
    """Force transmitted from flange_a to flange_b.  Connectors: flange_a, flange_b, f (output)."""

    flange_a = Flange()
    flange_b = Flange()
    f = RealOutput()

    def equations(self):
        yield self.flange_a.s == self.flange_b.s
        yield self.flange_a.f + self.flange_b.f == 0
        yield self.f.u == self.flange_a.f
