"""Hydraulic interfaces: the port, the two-port partial, the oil (the medium) and its
low-pressure bulk modulus.  Every hydraulic component builds on these.

Sign convention: a hydraulic port carries the absolute pressure ``p`` [Pa] and the volumetric
flow ``q`` [m^3/s], positive *into* the component.  Pressures are absolute; the atmosphere is
``P_ATM`` and acts on exposed piston-rod areas.

The oil is declared once, :data:`OIL` (OpenHydraulics' medium): its density, bulk modulus and
entrained air with units, bounds and defaults.  A component declares the properties its
equations use from it (``rho = OIL.param("rho")``); each stays a parameter of the component,
addressed and changed by its path (``"orifice.rho"``) like any other.

Low pressure: every oil volume uses the effective bulk modulus of :func:`bulk_modulus`, the
series combination of oil, hose wall (eq. 4.4) and a small fraction of entrained air. The air
term makes the modulus vanish as the absolute pressure approaches zero (and changes sign below
zero), so a drained chamber approaches 0 Pa asymptotically and never goes negative or NaN.

Refilling: below the floor ``p_floor = alpha_air*P_ATM`` (about 100 Pa) the entrained air,
isothermal, would be larger than the chamber: there is no oil left to drain.  A chamber at or
below the floor that is being filled takes the modulus it has at the floor (about p_floor
itself: an air-filled chamber), so it refills: from 0 Pa it takes about twice its gas volume
at the floor (``2*V`` of oil) to come back to pressure.  "Being filled" is, for a Volume, a net
inflow; for a piston chamber, a piston that does not enlarge it (the port flow is left out of
the switch, so a chamber whose pressure a tank holds keeps an explicit flow).  Above the
floor, or while draining, the modulus is the plain one, so normal operation is unchanged and a
draining chamber still never goes negative.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from hydroflex.core import Across, Component, Connector, ModelError, Param, Through, Var

__all__ = ["P_ATM", "HydraulicPort", "HydraulicTwoPort", "Fluid", "FluidProperty", "OIL",
           "OilParams", "bulk_modulus", "pressure_floor"]

P_ATM = 1.01325e5
"""Atmospheric pressure [Pa]."""


class HydraulicPort(Connector):
    """Hydraulic port: absolute pressure p [Pa], volumetric flow q [m^3/s] into the component."""

    domain = "hydraulic"
    p = Across(P_ATM, unit="Pa", doc="absolute pressure", min=0, nominal=1e6)
    q = Through(0.0, unit="m^3/s", doc="volumetric flow into the component", nominal=1e-4)


@dataclass(frozen=True)
class FluidProperty:
    """One property of a fluid: default value [unit], bounds and a description."""

    value: float
    unit: str
    doc: str
    min: float | None = None
    max: float | None = None


class Fluid:
    """A hydraulic fluid: its properties declared once (:class:`FluidProperty` by name).

    ``fluid.param(name)`` is a fresh :class:`~hydroflex.core.Param` declaration of that
    property for a component class (``doc`` may say what the component uses it for)."""

    def __init__(self, name: str, **properties: FluidProperty):
        self.name, self.properties = name, dict(properties)

    def param(self, name: str, doc: str | None = None) -> Param:
        prop = self.properties[name]
        return Param(prop.value, unit=prop.unit, min=prop.min, max=prop.max,
                     doc=doc or prop.doc)

    def __repr__(self):
        props = ", ".join(f"{k}={p.value:g} {p.unit}" for k, p in self.properties.items())
        return f"<Fluid {self.name}: {props}>"


OIL = Fluid("ISO VG 46 mineral oil",
            rho=FluidProperty(850.0, "kg/m^3", "oil density (ISO VG 46 mineral oil)", min=1),
            B_o=FluidProperty(1.5e9, "Pa", "oil bulk modulus", min=1e6),
            alpha_air=FluidProperty(1e-3, "1", "entrained air volume fraction at atmospheric "
                                    "pressure", min=1e-12, max=0.5),
            nu=FluidProperty(46e-6, "m^2/s", "kinematic viscosity (ISO VG 46 at 40 degC)",
                             min=1e-9))
"""The oil of every hydroflex component (thesis ch. 4.2, eq. 4.4)."""


def bulk_modulus(V, V_h, B_o, B_h, p, alpha_air, refill=None):
    """Effective bulk modulus [Pa] of a chamber of total volume V [m^3] at pressure p [Pa].

    Oil and hose in series, eq. (4.4): B = V*B_o*B_h / (V*B_h + V_h*B_o), with V_h the hose
    share of V; then entrained air of volume fraction ``alpha_air`` at P_ATM (isothermal), which
    adds the compliance alpha_air*P_ATM/p^2:  B_eff = B * p|p| / (p^2 + alpha_air*P_ATM*B).

    ``refill``, a condition (CasADi expression): where it holds, p is taken at least
    :func:`pressure_floor` (module docstring: a drained chamber refills).
    """
    B = V * B_o * B_h / (V * B_h + V_h * B_o)
    if refill is not None:
        p = ca.if_else(refill, ca.fmax(p, pressure_floor(alpha_air)), p)
    return B * p * ca.fabs(p) / (p * p + alpha_air * P_ATM * B)


def pressure_floor(alpha_air):
    """alpha_air*P_ATM [Pa]: the pressure at which the entrained air (isothermal) fills the
    whole chamber; below it a chamber being filled refills at the floor's modulus."""
    return alpha_air * P_ATM


class OilParams:
    """Mix-in: the oil's bulk modulus and entrained air (:data:`OIL`) and the hose wall's
    modulus (eq. 4.4), for every component with an oil volume."""

    B_o = OIL.param("B_o")
    B_h = Param(5e8, unit="Pa", min=1e6, doc="hose (wall) bulk modulus")
    alpha_air = OIL.param("alpha_air")


class HydraulicTwoPort(Component):
    """Partial: flow q from port a to port b through the element, dp = a.p - b.p (no storage).

    The partial yields dp = a.p - b.p, a.q = q, a.q + b.q = 0; a subclass writes its law in
    ``flow()`` (one equation for q, e.g. ``yield self.q == k * self.dp``).  A subclass without
    a ``flow()`` equation is an error naming it (not the tank it connects to).
    """

    a = HydraulicPort(doc="inlet (flow a -> b is positive)")
    b = HydraulicPort(doc="outlet")
    q = Var(0.0, unit="m^3/s", doc="flow from a to b", nominal=1e-4)
    dp = Var(0.0, unit="Pa", doc="pressure drop a.p - b.p", nominal=1e6)

    def equations(self):
        yield self.dp == self.a.p - self.b.p
        yield self.a.q == self.q
        yield self.a.q + self.b.q == 0
        law = list(self.flow())
        if not law:
            raise ModelError(f"{type(self).__name__} {self.path or self.name!r}: a "
                             "HydraulicTwoPort needs its law in flow() (yield self.q == ...); "
                             f"{type(self).__name__}.flow() yields no equation")
        yield from law

    def flow(self):
        """Yield the equation for q (the element's law)."""
        return iter(())
