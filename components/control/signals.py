"""Continuous signal sources and a gain (the connectors: :mod:`hydroflex.components.control.interfaces`)."""
from __future__ import annotations

from hydroflex.core import Component, Param, time

from .interfaces import RealInput, RealOutput


class Constant(Component):
    """Constant signal.  Connectors: y (output)."""

    y = RealOutput()
    k = Param(1.0, doc="output value")

    def equations(self):
        yield self.y.u == self.k


class Gain(Component):
    """y = k*u.  Connectors: u (input), y (output)."""

    u = RealInput()
    y = RealOutput()
    k = Param(1.0, doc="gain")

    def equations(self):
        yield self.y.u == self.k * self.u.u


class Ramp(Component):
    """Ramp from offset to offset + height between t_start and t_start + duration."""

    y = RealOutput()
    offset = Param(0.0, doc="value before the ramp")
    height = Param(1.0, doc="change over the ramp")
    t_start = Param(0.0, unit="s", doc="ramp start time")
    duration = Param(1.0, unit="s", min=1e-9, doc="ramp duration")

    def equations(self):
        import casadi as ca
        s = ca.fmin(ca.fmax((time - self.t_start) / self.duration, 0), 1)
        yield self.y.u == self.offset + self.height * s
