"""A speed source with droop and a torque limit: the simple diesel engine that drives pumps.

Connect its ``flange`` to a pump's ``shaft`` (:class:`~hydroflex.components.FixedPump`,
``VariablePump``, ``HydraulicMotor``: the displacement machines of
:mod:`hydroflex.components.hydraulic.displacement` built *without* ``speed=``).  The
thesis's ``Pump``, ``LoadSensingPump`` and ``PumpMotor`` run at their speed parameter ``n``
and have no shaft (the shipped loaders use them so; they are left as they are): to let an
engine's speed sag reach the flow, use ``FixedPump`` or ``VariablePump``.
"""
from __future__ import annotations

import math

import casadi as ca

from hydroflex.core import Component, Param, Var, der

from ..control.interfaces import RealOutput
from .interfaces import RotationalFlange

__all__ = ["Engine"]


class Engine(Component):
    """Diesel engine as a proportional (droop) speed governor with a torque curve limit:

    w_set = 2*pi*n_set                                         [rad/s]
    tau_max(w) = min(tau_peak, P_max / max(w, 1 rad/s))         [N.m] full-load curve
    tau_e = min(max(k_droop * (w_set - w), 0), tau_max(w))      [N.m] engine torque
    J * der(w) = tau_e + flange.tau,   w = der(flange.phi)

    (flange.tau is the torque the load exerts on the engine: a pump connected to the
    flange takes -flange.tau.)  In steady state below the limit the speed sags with the
    load by the droop law w = w_set - tau_load/k_droop; a governor droop of delta (the
    fractional speed drop from no load to the full load tau_peak) is
    k_droop = tau_peak / (delta * w_set).  Above tau_max the engine pulls down
    (J*der(w) = tau_max - tau_load).  No negative torque (no engine braking).

    States: phi [rad], w [rad/s].  Connectors: flange (rotational), tau (output) [N.m].
    """

    flange = RotationalFlange(doc="crankshaft")
    tau = RealOutput()
    n_set = Param(2000 / 60, unit="rev/s", min=0, doc="governor speed setting (no-load speed)")
    k_droop = Param(10.0, unit="N.m.s/rad", min=1e-9, doc="governor gain: torque per speed drop")
    tau_peak = Param(400.0, unit="N.m", min=0, doc="largest torque of the full-load curve")
    P_max = Param(60e3, unit="W", min=0, doc="rated power (the curve's constant-power part)")
    J = Param(1.0, unit="kg.m^2", min=1e-9, doc="engine and flywheel inertia")
    phi = Var(0.0, unit="rad", doc="crankshaft angle")
    w = Var(2000 / 60 * 2 * math.pi, unit="rad/s", nominal=100, doc="crankshaft speed")
    tau_e = Var(0.0, unit="N.m", nominal=100, doc="engine torque")

    def equations(self):
        w_set = 2 * math.pi * self.n_set
        tau_max = ca.fmin(self.tau_peak, self.P_max / ca.fmax(self.w, 1.0))
        yield self.flange.phi == self.phi
        yield der(self.phi) == self.w
        yield self.tau_e == ca.fmin(ca.fmax(self.k_droop * (w_set - self.w), 0), tau_max)
        yield self.J * der(self.w) == self.tau_e + self.flange.tau
        yield self.tau.u == self.tau_e
