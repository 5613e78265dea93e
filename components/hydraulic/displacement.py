"""Displacement machines with a shaft: hydraulic motor, fixed- and variable-displacement pumps.

Units say what they mean: the displacement ``D`` is per revolution [m^3/rev]; a speed given as
a parameter is ``n`` in revolutions per second [rev/s] (2000 rpm = 33.3 rev/s); the shaft
speed ``w`` is in [rad/s].  So the ideal flow is ``D * w/(2*pi)`` and the ideal torque
``dp * D/(2*pi)`` (dp in Pa, D in m^3/rev: N.m per revolution's radian).

Signs (hydroflex's): port flows positive *into* the component; a rotational flange's torque
is the torque the outside exerts on the component.  A pump takes oil in at ``a`` (suction)
and delivers it at ``b``; a motor takes oil in at ``a`` (high pressure) and returns it at
``b``, turning its shaft toward +phi when a.p > b.p.

A pump is driven either through its ``shaft`` flange (connect an engine, an inertia, a speed
source) or, with ``speed=n`` [rev/s] given to the constructor, at that constant speed (then
the shaft turns at that speed by itself, an ideal drive that supplies whatever torque it
takes: output ``tau`` [N.m]).
"""
from __future__ import annotations

import math

import casadi as ca

from hydroflex.core import Component, Param, Var, der, time

from ..control.interfaces import RealInput
from ..mechanical.interfaces import RotationalFlange
from .interfaces import HydraulicPort

TWO_PI = 2 * math.pi


class HydraulicMotor(Component):
    """Fixed-displacement hydraulic motor with a shaft.

    w = der(shaft.phi);  Q = D*w/(2*pi) + C_leak*(a.p - b.p)     (flow a -> b)
    tau = eta_hm * (a.p - b.p) * D/(2*pi)   (on the shaft, driving it toward +phi)

    Variables: w [rad/s],
    n [rev/s], Q [m^3/s], tau [N.m].  Connectors: a (inlet), b (outlet), shaft (rotational).
    """

    a = HydraulicPort(doc="inlet (high pressure when motoring)")
    b = HydraulicPort(doc="outlet")
    shaft = RotationalFlange(doc="output shaft")
    D = Param(50e-6, unit="m^3/rev", min=0, doc="displacement per revolution")
    eta_hm = Param(1.0, unit="1", min=0.1, max=1, doc="hydro-mechanical efficiency")
    C_leak = Param(0.0, unit="m^3/s.Pa", min=0, doc="internal leakage coefficient a -> b")
    w = Var(0.0, unit="rad/s", doc="shaft speed")
    n = Var(0.0, unit="rev/s", doc="shaft speed in revolutions per second")
    Q = Var(0.0, unit="m^3/s", nominal=1e-4, doc="flow through the motor a -> b")
    tau = Var(0.0, unit="N.m", nominal=1e2, doc="torque the oil exerts on the shaft")

    def equations(self):
        dp = self.a.p - self.b.p
        yield self.w == der(self.shaft.phi)
        yield self.n == self.w / TWO_PI
        yield self.Q == self.D * self.n + self.C_leak * dp
        yield self.a.q == self.Q
        yield self.a.q + self.b.q == 0
        yield self.tau == self.eta_hm * dp * self.D / TWO_PI
        yield self.shaft.tau == -self.tau          # a massless rotor: the load takes tau


class DisplacementPump(Component):
    """Partial: a displacement pump driven by its shaft (or at ``speed=n`` rev/s) whose
    displacement per revolution is :meth:`displacement` (``FixedPump``: the parameter D;
    ``VariablePump``: D_max * eps).

    Q = D*w/(2*pi) - C_leak*(b.p - a.p)    (delivered from a into b)
    tau = (b.p - a.p) * D/(2*pi) / eta_hm    (the torque the drive supplies)

    Variables: w [rad/s], Q [m^3/s], tau [N.m].  Connectors: a (suction),
    b (delivery), shaft (rotational).
    """

    a = HydraulicPort(doc="suction")
    b = HydraulicPort(doc="delivery")
    shaft = RotationalFlange(doc="drive shaft")
    n = Param(2000 / 60, unit="rev/s", min=0, doc="shaft speed when driven at speed= (rev/s)")
    eta_hm = Param(1.0, unit="1", min=0.1, max=1, doc="hydro-mechanical efficiency")
    C_leak = Param(0.0, unit="m^3/s.Pa", min=0, doc="internal leakage coefficient b -> a")
    w = Var(0.0, unit="rad/s", doc="shaft speed")
    Q = Var(0.0, unit="m^3/s", nominal=1e-4, doc="delivered flow (after leakage)")
    tau = Var(0.0, unit="N.m", nominal=1e2, doc="torque the drive supplies")

    def __init__(self, name=None, *, speed=None, **kw):
        super().__init__(name, **kw)
        self.__dict__["_at_speed"] = speed is not None
        if speed is not None:
            self.set(n=speed)

    def displacement(self):
        """The displacement per revolution [m^3/rev] now."""
        raise NotImplementedError(f"{type(self).__name__} does not define displacement()")

    def equations(self):
        dp = self.b.p - self.a.p
        D = self.displacement()
        if self._at_speed:                          # an ideal drive at n rev/s
            yield self.shaft.phi == TWO_PI * self.n * time
            yield self.w == TWO_PI * self.n
        else:
            yield self.w == der(self.shaft.phi)
            yield self.shaft.tau == self.tau
        yield self.Q == D * self.w / TWO_PI - self.C_leak * dp
        yield self.a.q == self.Q
        yield self.b.q == -self.Q
        yield self.tau == dp * D / TWO_PI / self.eta_hm


class FixedPump(DisplacementPump):
    """Fixed-displacement pump driven by its shaft (or at ``speed=n`` rev/s).

    Q = D*w/(2*pi) - C_leak*(b.p - a.p)    (delivered from a into b)
    tau = (b.p - a.p) * D/(2*pi) / eta_hm    (the torque the drive supplies)

    Variables: w [rad/s], Q [m^3/s], tau [N.m].  Connectors: a (suction),
    b (delivery), shaft (rotational).
    """

    D = Param(30e-6, unit="m^3/rev", min=0, doc="displacement per revolution")

    def displacement(self):
        """The displacement per revolution [m^3/rev]: the parameter D."""
        return self.D


class VariablePump(DisplacementPump):
    """Variable-displacement pump: D = D_max * eps, the fraction eps following its command
    ``eps_cmd`` (clipped to -1..1; negative: the unit motors) with a first-order lag T.
    It has no parameter D (its displacement is D_max * eps): ``VariablePump(D=...)`` is an
    error naming D_max.

    States: eps [-].  Connectors: a, b, shaft, eps_cmd (input, -1..1).
    """

    eps_cmd = RealInput(doc="displacement command, fraction of D_max (-1..1)")
    D_max = Param(45e-6, unit="m^3/rev", min=0, doc="maximum displacement per revolution")
    T = Param(0.05, unit="s", min=1e-4, doc="displacement response time constant")
    eps = Var(0.0, unit="1", doc="displacement fraction -1..1")

    def displacement(self):
        return self.D_max * self.eps

    def equations(self):
        yield self.T * der(self.eps) == ca.fmin(ca.fmax(self.eps_cmd.u, -1), 1) - self.eps
        yield from super().equations()
