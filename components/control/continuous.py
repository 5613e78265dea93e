"""Continuous-time control blocks a System contains: PID with anti-windup, first-order lag,
slew-rate limiter, limiter (saturation), dead zone.

These are components with RealInput/RealOutput connectors whose equations join the plant's
DAE (integrated by the plant's solver, exported in its FMU).  Their names follow the Modelica
Standard Library (LimPID, FirstOrder, SlewRateLimiter, Limiter, DeadZone) so that they are
not mistaken for the *discrete-time* blocks of :mod:`.blocks` (PID, LowPass, RateLimiter,
Saturation), which run at a sample time inside a :class:`hydroflex.discrete.Controller`.
"""
from __future__ import annotations

import casadi as ca

from hydroflex.core import Component, Param, Var, der

from .interfaces import RealInput, RealOutput

__all__ = ["LimPID", "FirstOrder", "SlewRateLimiter", "Limiter", "DeadZone"]


class FirstOrder(Component):
    """First-order lag: T * der(y) = k*u - y.

    States: y (the output).  Connectors: u (input), y (output).
    """

    u = RealInput()
    y = RealOutput()
    k = Param(1.0, doc="static gain")
    T = Param(0.1, unit="s", min=1e-9, doc="time constant")
    x = Var(0.0, doc="output (state)")

    def equations(self):
        yield self.T * der(self.x) == self.k * self.u.u - self.x
        yield self.y.u == self.x


class Limiter(Component):
    """Saturation: y = min(max(u, y_min), y_max) (Modelica.Blocks.Nonlinear.Limiter).

    Connectors: u (input), y (output).
    """

    u = RealInput()
    y = RealOutput()
    y_min = Param(-1.0, doc="lower limit")
    y_max = Param(1.0, doc="upper limit")

    def equations(self):
        yield self.y.u == ca.fmin(ca.fmax(self.u.u, self.y_min), self.y_max)


class DeadZone(Component):
    """Dead zone: y = u - min(max(u, u_min), u_max): 0 inside [u_min, u_max], the excess
    outside (Modelica.Blocks.Nonlinear.DeadZone).  Connectors: u (input), y (output).
    """

    u = RealInput()
    y = RealOutput()
    u_min = Param(-0.1, doc="lower end of the dead band")
    u_max = Param(0.1, doc="upper end of the dead band")

    def equations(self):
        yield self.y.u == self.u.u - ca.fmin(ca.fmax(self.u.u, self.u_min), self.u_max)


class SlewRateLimiter(Component):
    """Slew-rate limiter (Modelica.Blocks.Nonlinear.SlewRateLimiter):

    der(y) = min(max((u - y)/T, falling), rising)

    y follows u with the time constant T where u changes slowly, and at most at the rate
    ``rising`` up [1/s] and ``falling`` down (a negative number).  States: y.
    Connectors: u (input), y (output).
    """

    u = RealInput()
    y = RealOutput()
    rising = Param(1.0, unit="1/s", min=0, doc="largest rate of rise")
    falling = Param(-1.0, unit="1/s", max=0, doc="largest rate of fall (negative)")
    T = Param(1e-3, unit="s", min=1e-9, doc="tracking time constant inside the limits")
    x = Var(0.0, doc="output (state)")

    def equations(self):
        rate = ca.fmin(ca.fmax((self.u.u - self.x) / self.T, self.falling), self.rising)
        yield der(self.x) == rate
        yield self.y.u == self.x


class LimPID(Component):
    """Continuous PID with a filtered derivative, output limits and back-calculation
    anti-windup (the law of Modelica.Blocks.Continuous.LimPID, Astrom & Hagglund ch. 3):

    e = u_s - u_m                                   control error
    Tf = max(Td/N, 1e-4 s);  Tf*der(x_d) = e - x_d;  D = (Td/Tf)*(e - x_d)
    v = k * (e + x_i + D)                           unlimited output
    y = min(max(v, y_min), y_max)
    der(x_i) = e/Ti + (y - v)/(k*Tt)                integral with back-calculation

    D is Td*de/dt seen through a first-order filter of time constant Tf (Td/N, not below
    0.1 ms so that Td = 0 leaves a well-posed filter and D = 0).  In saturation
    the back-calculation holds x_i where v - y = k*Tt*e/Ti instead of letting it grow
    (Tt [s]: the tracking time constant, about sqrt(Ti*Td) or Ti/2).  Without an integral,
    give a large Ti.  States: x_i, x_d.  Connectors: u_s (setpoint), u_m (measurement),
    y (output).
    """

    u_s = RealInput(doc="setpoint")
    u_m = RealInput(doc="measurement")
    y = RealOutput()
    k = Param(1.0, min=1e-12, doc="proportional gain")
    Ti = Param(1.0, unit="s", min=1e-9, doc="integral time")
    Td = Param(0.0, unit="s", min=0, doc="derivative time (0: no derivative)")
    N = Param(10.0, min=1e-3, doc="derivative filter: the filter time constant is Td/N")
    Tt = Param(0.5, unit="s", min=1e-9, doc="anti-windup tracking time constant")
    y_min = Param(-1e300, doc="lower output limit")
    y_max = Param(1e300, doc="upper output limit")
    x_i = Var(0.0, doc="integral state (in units of the error)")
    x_d = Var(0.0, doc="derivative filter state (in units of the error)")
    v = Var(0.0, doc="unlimited output")

    def equations(self):
        e = self.u_s.u - self.u_m.u
        tf = ca.fmax(self.Td / self.N, 1e-4)
        yield tf * der(self.x_d) == e - self.x_d
        D = self.Td / tf * (e - self.x_d)
        yield self.v == self.k * (e + self.x_i + D)
        y = ca.fmin(ca.fmax(self.v, self.y_min), self.y_max)
        yield der(self.x_i) == e / self.Ti + (y - self.v) / (self.k * self.Tt)
        yield self.y.u == y
