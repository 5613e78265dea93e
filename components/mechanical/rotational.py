"""1-D rotational mechanics (MSL Mechanics.Rotational conventions).

A flange carries the absolute angle ``phi`` [rad] and the torque ``tau`` [N.m] that the outside
exerts on the component through it ("positive into the component").
An inertia obeys J*der(w) = sum of its flange torques.
"""
from __future__ import annotations

from hydroflex.core import Component, Param, Var, der

from ..control.interfaces import RealInput, RealOutput
from ..deprecation import deprecated_names
from .interfaces import RotationalFlange as Flange


class Inertia(Component):
    """Rigid inertia: der(phi) = w, J*der(w) = flange.tau.

    States: phi [rad], w [rad/s].  Connectors: flange.
    """

    flange = Flange()
    J = Param(1.0, unit="kg.m^2", min=0, doc="moment of inertia")
    phi = Var(0.0, unit="rad", doc="angle")
    w = Var(0.0, unit="rad/s", doc="angular velocity")

    def equations(self):
        yield self.flange.phi == self.phi
        yield der(self.phi) == self.w
        yield self.J * der(self.w) == self.flange.tau


class Compliant(Component):
    """Partial: phi_rel = flange_b.phi - flange_a.phi, torque tau from a to b."""

    flange_a = Flange()
    flange_b = Flange()
    phi_rel = Var(0.0, unit="rad", doc="relative angle flange_b - flange_a")
    tau = Var(0.0, unit="N.m", doc="torque in the element", nominal=1e3)

    def equations(self):
        yield self.phi_rel == self.flange_b.phi - self.flange_a.phi
        yield self.flange_b.tau == self.tau
        yield self.flange_a.tau == -self.tau
        yield from self.law()

    def law(self):
        return iter(())


class Spring(Compliant):
    """Torsion spring tau = c*(phi_rel - phi_rel0)."""

    c = Param(1e4, unit="N.m/rad", min=0, doc="torsional stiffness")
    phi_rel0 = Param(0.0, unit="rad", doc="unstretched relative angle")

    def law(self):
        yield self.tau == self.c * (self.phi_rel - self.phi_rel0)


class Damper(Compliant):
    """Torsion damper tau = d*der(phi_rel)."""

    d = Param(10.0, unit="N.m.s/rad", min=0, doc="damping coefficient")

    def law(self):
        yield self.tau == self.d * der(self.phi_rel)


class SpringDamper(Compliant):
    """Torsion spring and damper in parallel."""

    c = Param(1e4, unit="N.m/rad", min=0, doc="torsional stiffness")
    d = Param(10.0, unit="N.m.s/rad", min=0, doc="damping coefficient")
    phi_rel0 = Param(0.0, unit="rad", doc="unstretched relative angle")

    def law(self):
        yield self.tau == self.c * (self.phi_rel - self.phi_rel0) + self.d * der(self.phi_rel)


class Fixed(Component):
    """Ground at angle phi0.  Connectors: flange."""

    flange = Flange()
    phi0 = Param(0.0, unit="rad", doc="fixed angle")

    def equations(self):
        yield self.flange.phi == self.phi0


class Torque(Component):
    """Torque from a signal on the flange.  Connectors: flange, tau (input) [N.m]."""

    flange = Flange()
    tau = RealInput(doc="torque [N.m]")

    def equations(self):
        yield self.flange.tau == -self.tau.u      # it drives the connected part in +phi


class AngleSensor(Component):
    """Absolute angle.  Connectors: flange, phi (output) [rad]."""

    flange = Flange()
    phi = RealOutput()

    def equations(self):
        yield self.flange.tau == 0
        yield self.phi.u == self.flange.phi


class AngularSpeedSensor(Component):
    """Absolute angular velocity.  Connectors: flange, w (output) [rad/s]."""

    flange = Flange()
    w = RealOutput()

    def equations(self):
        yield self.flange.tau == 0
        yield self.w.u == der(self.flange.phi)


class TorqueSensor(Component):
    """Torque transmitted from flange_a to flange_b.  Connectors: flange_a, flange_b, tau (output)."""

    flange_a = Flange()
    flange_b = Flange()
    tau = RealOutput()

    def equations(self):
        yield self.flange_a.phi == self.flange_b.phi
        yield self.flange_a.tau + self.flange_b.tau == 0
        yield self.tau.u == self.flange_a.tau


# the names before the domains had namespaces (hydroflex 0.1), for one release
__getattr__ = deprecated_names(__name__, {
    f"Rot{name}": (f"hydroflex.components.rotational.{name}", lambda name=name: globals()[name])
    for name in ("Flange", "Compliant", "Spring", "Damper", "SpringDamper", "Fixed")})
