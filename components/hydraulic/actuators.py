"""Hydraulic actuators acting between planar frames."""
from __future__ import annotations

from hydroflex.core import Component

from ..mechanical.planar import LineForce
from ..mechanical.translational import Rod
from .basic import Cylinder


class PlanarCylinder(Component):
    """A hydraulic Cylinder acting along the line between two planar frames.

    The housing end sits at frame_a and the rod eye at frame_b; the stroke is
    x = |r_b - r_a| - L0 (L0: pin-to-pin length when fully retracted), its rate follows from
    the frame motion, and the force acts along the line.  Keyword arguments other than L0 go
    to the Cylinder (areas, stroke, friction, ...).  Connectors: frame_a, frame_b (planar),
    a, b (hydraulic chambers).  Sub-components: line, closed (the L0 offset), cyl.
    """

    def __init__(self, name=None, *, L0=0.5, start=None, guess=None, **cylinder):
        super().__init__(name)
        self.add(line=LineForce(), closed=Rod(L=L0),
                 cyl=Cylinder(start=start, guess=guess, **cylinder))
        self.connect(self.line.flange_a, self.closed.flange_a)
        self.connect(self.closed.flange_b, self.cyl.flange_a)
        self.connect(self.cyl.flange_b, self.line.flange_b)
        for port in ("frame_a", "frame_b"):
            self.expose(port, getattr(self.line, port))
        for port in ("a", "b"):
            self.expose(port, getattr(self.cyl, port))
