"""Gas-charged (bladder or piston) accumulator, polytropic gas: p * V_gas^kappa = constant.

The gas is pre-charged to ``p0`` (absolute) at the accumulator's full gas volume ``V0`` (no
oil in it).  Above the pre-charge, oil of volume V_oil = V0 - V_gas is stored:

    V_gas = V0 * (p0/p)^(1/kappa),   der(V_oil) = port.q   (the oil is incompressible here)

kappa = 1 isothermal (slow charging and discharging, minutes), kappa = 1.4 adiabatic
(nitrogen, quick cycles of a few seconds).  Below the pre-charge the bladder rests on the
poppet: no oil, the port pressure is the oil's own; this model keeps a small oil cushion
``V_dead`` there with the stiffness of the oil so the pressure stays defined (bulk modulus
B_o) and never negative.
"""
from __future__ import annotations

import casadi as ca

from hydroflex.core import Component, Param, Var, der

from .interfaces import OIL, HydraulicPort


class Accumulator(Component):
    """Gas accumulator: pre-charge p0 [Pa abs] at gas volume V0 [m^3], polytropic kappa.

    State V_oil [m^3] (oil stored, der(V_oil) = port.q);
    p = p0 * (V0 / (V0 - V_oil))^kappa above the pre-charge (V_oil > 0, exactly); below it
    the oil cushion V_dead gives p = p0 * exp(B_o/p0 * V_oil/V_dead) (slope B_o/V_dead at
    the pre-charge, positive however far it is drawn); continuous at V_oil = 0 (fmin/fmax,
    no event).

    Variables: V_oil [m^3], V_gas [m^3], p [Pa].  Connectors: port.
    """

    port = HydraulicPort()
    V0 = Param(1e-3, unit="m^3", min=1e-9, doc="gas volume at pre-charge (empty of oil)")
    p0 = Param(50e5, unit="Pa", min=1e3, doc="pre-charge gas pressure (absolute)")
    kappa = Param(1.0, unit="1", min=1.0, max=1.67,
                  doc="polytropic exponent (1 isothermal, 1.4 adiabatic nitrogen)")
    V_dead = Param(1e-6, unit="m^3", min=1e-12, doc="oil cushion below the pre-charge")
    B_o = OIL.param("B_o", doc="oil bulk modulus of that cushion")
    V_oil = Var(0.0, unit="m^3", nominal=1e-4, doc="oil stored")
    V_gas = Var(1e-3, unit="m^3", nominal=1e-4, doc="gas volume")
    p = Var(50e5, unit="Pa", min=0, nominal=1e6, doc="pressure (gas and oil)")

    def equations(self):
        # V_oil < 0: the bladder on the poppet, the oil cushion compressed (a stiff linear
        # spring down to ~0); V_oil > 0: the gas law
        V_store = ca.fmax(self.V_oil, 0)
        gas = self.p0 * (self.V0 / (self.V0 - ca.fmin(V_store, 0.999 * self.V0))) ** self.kappa
        cushion = self.B_o / self.p0 * ca.fmin(self.V_oil, 0) / self.V_dead
        yield der(self.V_oil) == self.port.q
        yield self.V_gas == self.V0 - V_store
        yield self.p == gas * ca.exp(cushion)
        yield self.port.p == self.p
