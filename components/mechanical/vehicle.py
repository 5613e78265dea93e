"""Vehicle parts: tyres (thesis ch. 4.1.1, Table 4.1)."""
from __future__ import annotations

from hydroflex.core import Component, Var

from . import planar


class Tyre(Component):
    """Tyre as a spring-damper along the frame_a y axis with the wheel mass at the hub.

    Thesis Table 4.1: k = 1.5e6 N/m, c = 3e4 N s/m, wheel mass 100 kg per wheel (an axle of a
    planar model carries two: pass the sums).  The hub (frame_b) sits at s = r_free - deflection
    above the contact frame (frame_a); ``deflection`` = s - r_free is negative when compressed,
    as the thesis plots it.  Parameters (dotted): spring.k, spring.c, spring.s0 (= r_free),
    hub.m.  Connectors: frame_a (contact/road side), frame_b (hub).
    """

    deflection = Var(0.0, unit="m", doc="tyre deflection (negative when compressed)",
                     nominal=0.01)

    def __init__(self, name=None, *, k=1.5e6, c=3e4, m=100.0, r=0.546, guess_deflection=0.0):
        super().__init__(name)
        self.add(spring=planar.Prismatic(ex=0.0, ey=1.0, k=k, c=c, s0=r,
                                          guess={"s": r + guess_deflection}),
                 hub=planar.PointMass(m=m))
        self.connect(self.spring.frame_b, self.hub.frame)
        self.expose("frame_a", self.spring.frame_a)
        self.expose("frame_b", self.spring.frame_b)

    def equations(self):
        yield self.deflection == self.spring.s - self.spring.s0
