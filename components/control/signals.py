"""Real signal connectors and sources (the control library builds on these)."""
from __future__ import annotations

from hydroflex.core import Component, Connector, Param, Signal, time


class RealInput(Connector):
    """Real signal input ``u``; left unconnected at the top level it becomes a model input."""

    domain = "signal"
    causality = "input"
    u = Signal(0.0, doc="signal value")


class RealOutput(Connector):
    """Real signal output ``u`` (drives every input it is connected to)."""

    domain = "signal"
    causality = "output"
    u = Signal(0.0, doc="signal value")


class Constant(Component):
    """Constant signal.  Parameters: k.  Connectors: y (output)."""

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
