"""Planar multibody mechanics (Modelica PlanarMechanics conventions).

A frame carries its position ``x, y`` [m] and angle ``phi`` [rad] (across) and the force
``fx, fy`` [N] and torque ``tau`` [N.m] that the outside exerts on the component through it
(through, positive into the component), all resolved in the world frame. Gravity acts on each
body as ``m*g`` with ``g = (g_x, g_y)``, default (0, -9.81) m/s^2.
"""
from __future__ import annotations

import casadi as ca

from hydroflex.core import Component, Param, Var, der

from ..control.interfaces import RealInput, RealOutput
from .interfaces import Flange, Frame


def rotate(phi, rx, ry):
    """(rx, ry) given in a frame at angle phi, resolved in the world frame."""
    c, s = ca.cos(phi), ca.sin(phi)
    return c * rx - s * ry, s * rx + c * ry


def cross(rx, ry, fx, fy):
    """z-component of r x f."""
    return rx * fy - ry * fx


class Fixed(Component):
    """Ground frame at (x0, y0, phi0)."""

    frame = Frame()
    x0 = Param(0.0, unit="m", doc="x position")
    y0 = Param(0.0, unit="m", doc="y position")
    phi0 = Param(0.0, unit="rad", doc="angle")

    def equations(self):
        yield self.frame.x == self.x0
        yield self.frame.y == self.y0
        yield self.frame.phi == self.phi0


class _Rigid(Component):
    """Partial: mass, inertia, gravity and the planar state of a rigid body's centre of mass."""

    m = Param(1.0, unit="kg", min=0, doc="mass")
    I = Param(0.1, unit="kg.m^2", min=0, doc="moment of inertia about the centre of mass")
    g_x = Param(0.0, unit="m/s^2", doc="gravity x")
    g_y = Param(-9.81, unit="m/s^2", doc="gravity y")
    x = Var(0.0, unit="m", doc="x of the centre of mass", nominal=1.0)
    y = Var(0.0, unit="m", doc="y of the centre of mass", nominal=1.0)
    phi = Var(0.0, unit="rad", doc="angle")
    vx = Var(0.0, unit="m/s", doc="velocity x", nominal=0.1)
    vy = Var(0.0, unit="m/s", doc="velocity y", nominal=0.1)
    w = Var(0.0, unit="rad/s", doc="angular velocity", nominal=0.1)

    def dynamics(self, fx, fy, tau):
        """Newton-Euler about the centre of mass for the resultant force and torque."""
        yield der(self.x) == self.vx
        yield der(self.y) == self.vy
        yield der(self.phi) == self.w
        yield self.m * der(self.vx) == fx + self.m * self.g_x
        yield self.m * der(self.vy) == fy + self.m * self.g_y
        yield self.I * der(self.w) == tau


class Body(_Rigid):
    """Rigid body with its frame at the centre of mass.

    m*der(v) = f + m*g,  I*der(w) = tau.
    States: x, y [m], phi [rad], vx, vy [m/s], w [rad/s].  Connectors: frame (at the CoM).
    """

    frame = Frame()

    def equations(self):
        f = self.frame
        yield f.x == self.x
        yield f.y == self.y
        yield f.phi == self.phi
        yield from self.dynamics(f.fx, f.fy, f.tau)


class Bar(_Rigid):
    """Rigid bar of length L with its centre of mass in the middle and frames at both ends
    (frame_a at -L/2, frame_b at +L/2 along the bar's own x axis).  I, if not given, is the
    slender-rod value m*L^2/12.

    """

    frame_a = Frame()
    frame_b = Frame()
    L = Param(1.0, unit="m", min=0, doc="length between frame_a and frame_b")

    def __init__(self, name=None, **kw):
        super().__init__(name, **kw)
        if "I" not in kw:
            self.I = self._decls["m"].value * self._decls["L"].value ** 2 / 12

    def equations(self):
        a, b = self.frame_a, self.frame_b
        rx, ry = rotate(self.phi, self.L / 2, 0)
        for fr, sgn in ((a, -1), (b, 1)):
            yield fr.x == self.x + sgn * rx
            yield fr.y == self.y + sgn * ry
            yield fr.phi == self.phi
        tau = a.tau + b.tau + cross(-rx, -ry, a.fx, a.fy) + cross(rx, ry, b.fx, b.fy)
        yield from self.dynamics(a.fx + b.fx, a.fy + b.fy, tau)


class PointMass(Component):
    """Point mass at a frame (no rotational inertia: the frame takes no torque).

    States: x, y, vx, vy.
    """

    frame = Frame()
    m = Param(1.0, unit="kg", min=0, doc="mass")
    g_x = Param(0.0, unit="m/s^2", doc="gravity x")
    g_y = Param(-9.81, unit="m/s^2", doc="gravity y")
    x = Var(0.0, unit="m", doc="x position", nominal=1.0)
    y = Var(0.0, unit="m", doc="y position", nominal=1.0)
    vx = Var(0.0, unit="m/s", doc="velocity x", nominal=0.1)
    vy = Var(0.0, unit="m/s", doc="velocity y", nominal=0.1)

    def equations(self):
        f = self.frame
        yield f.x == self.x
        yield f.y == self.y
        yield f.tau == 0
        yield der(self.x) == self.vx
        yield der(self.y) == self.vy
        yield self.m * der(self.vx) == f.fx + self.m * self.g_x
        yield self.m * der(self.vy) == f.fy + self.m * self.g_y


class ExternalLoad(Component):
    """A load applied at a frame from outside: an added point mass m_add (kg, a signal, so a
    load can be picked up mid-run) and an external force (f_x, f_y) [N] in the world frame.

    The frame receives f = m_add*(a - g) - F_ext (the added mass moves with the frame); with
    all inputs zero it does nothing.  Inputs: m_add [kg], f_x, f_y [N].  Variables: vx, vy
    [m/s] the frame's velocity.
    """

    frame = Frame()
    m_add = RealInput(doc="added mass [kg]")
    f_x = RealInput(doc="external force x [N]")
    f_y = RealInput(doc="external force y [N]")
    g_x = Param(0.0, unit="m/s^2", doc="gravity x")
    g_y = Param(-9.81, unit="m/s^2", doc="gravity y")
    vx = Var(0.0, unit="m/s", doc="velocity x", nominal=0.1)
    vy = Var(0.0, unit="m/s", doc="velocity y", nominal=0.1)

    def equations(self):
        f = self.frame
        yield self.vx == der(f.x)
        yield self.vy == der(f.y)
        yield f.fx == self.m_add.u * (der(self.vx) - self.g_x) - self.f_x.u
        yield f.fy == self.m_add.u * (der(self.vy) - self.g_y) - self.f_y.u
        yield f.tau == 0


class FixedTranslation(Component):
    """Massless rigid offset: frame_b = frame_a + R(phi_a)*(rx, ry), same angle."""

    frame_a = Frame()
    frame_b = Frame()
    rx = Param(1.0, unit="m", doc="offset along frame_a's x axis")
    ry = Param(0.0, unit="m", doc="offset along frame_a's y axis")

    def equations(self):
        a, b = self.frame_a, self.frame_b
        wx, wy = rotate(a.phi, self.rx, self.ry)
        yield b.x == a.x + wx
        yield b.y == a.y + wy
        yield b.phi == a.phi
        yield a.fx + b.fx == 0
        yield a.fy + b.fy == 0
        yield a.tau + b.tau + cross(wx, wy, b.fx, b.fy) == 0


class Revolute(Component):
    """Revolute joint, optionally with a rotational spring-damper.

    phi_rel = frame_b.phi - frame_a.phi;  frame_b.tau = k*(phi_rel - phi_rel0) + c*der(phi_rel)
    Connectors: frame_a, frame_b.
    """

    frame_a = Frame()
    frame_b = Frame()
    k = Param(0.0, unit="N.m/rad", min=0, doc="rotational stiffness")
    c = Param(0.0, unit="N.m.s/rad", min=0, doc="rotational damping")
    phi_rel0 = Param(0.0, unit="rad", doc="unstretched relative angle")
    # joint coordinates make the best states (as Modelica's StateSelect.prefer)
    phi_rel = Var(0.0, unit="rad", doc="relative angle frame_b - frame_a", state_priority=1)
    w_rel = Var(0.0, unit="rad/s", doc="relative angular velocity", nominal=0.1,
                state_priority=1)
    a_rel = Var(0.0, unit="rad/s^2", doc="relative angular acceleration", nominal=1.0)

    def joint_torque(self):
        """Torque [N.m] the joint's spring-damper takes at frame_b (exerts -that on body b)."""
        return self.k * (self.phi_rel - self.phi_rel0) + self.c * self.w_rel

    def equations(self):
        a, b = self.frame_a, self.frame_b
        yield b.x == a.x
        yield b.y == a.y
        yield self.phi_rel == b.phi - a.phi
        yield self.w_rel == der(self.phi_rel)
        yield self.a_rel == der(self.w_rel)
        yield a.fx + b.fx == 0
        yield a.fy + b.fy == 0
        yield b.tau == self.joint_torque()
        yield a.tau + b.tau == 0


class Prismatic(Component):
    """Prismatic joint along the unit axis (ex, ey) of frame_a, optionally spring-damped.

    frame_b = frame_a + R(phi_a)*(ex, ey)*s;  force along the axis at frame_b:
    k*(s - s0) + c*der(s).
    """

    frame_a = Frame()
    frame_b = Frame()
    ex = Param(1.0, unit="1", doc="axis x in frame_a")
    ey = Param(0.0, unit="1", doc="axis y in frame_a")
    k = Param(0.0, unit="N/m", min=0, doc="stiffness")
    c = Param(0.0, unit="N.s/m", min=0, doc="damping")
    s0 = Param(0.0, unit="m", doc="unstretched position")
    s = Var(0.0, unit="m", doc="position along the axis", nominal=0.1, state_priority=1)
    v = Var(0.0, unit="m/s", doc="velocity along the axis", nominal=0.1, state_priority=1)
    a = Var(0.0, unit="m/s^2", doc="acceleration along the axis", nominal=1.0)
    f = Var(0.0, unit="N", doc="axial force in the joint (tension positive)", nominal=1e3)

    def equations(self):
        a, b = self.frame_a, self.frame_b
        wx, wy = rotate(a.phi, self.ex, self.ey)
        yield b.x == a.x + wx * self.s
        yield b.y == a.y + wy * self.s
        yield b.phi == a.phi
        yield self.v == der(self.s)
        yield self.a == der(self.v)
        yield a.fx + b.fx == 0
        yield a.fy + b.fy == 0
        yield a.tau + b.tau + cross(wx * self.s, wy * self.s, b.fx, b.fy) == 0
        yield self.f == self.k * (self.s - self.s0) + self.c * self.v
        yield b.fx * wx + b.fy * wy == self.f


class LineForce(Component):
    """A massless line between two frames with a 1-D flange pair, so that a translational
    element (a hydraulic Cylinder, a spring) acts along it.

    flange_b.s - flange_a.s = |r_b - r_a| (flange_a.s = 0); the force a flange receives is
    passed on to its frame's body along the unit vector e from a to b (the massless line is
    in balance: (f_a + f_b) e + frame_a.f + frame_b.f = 0); no torques.  Connectors: frame_a, frame_b,
    flange_a, flange_b (translational).
    """

    frame_a = Frame()
    frame_b = Frame()
    flange_a = Flange(doc="1-D end at frame_a")
    flange_b = Flange(doc="1-D end at frame_b")
    length = Var(1.0, unit="m", doc="distance between the frames", nominal=1.0)

    def equations(self):
        a, b = self.frame_a, self.frame_b
        dx, dy = b.x - a.x, b.y - a.y
        yield self.length == ca.sqrt(dx * dx + dy * dy)
        ex, ey = dx / self.length, dy / self.length
        yield self.flange_a.s == 0
        yield self.flange_b.s == self.length
        yield b.fx == -self.flange_b.f * ex
        yield b.fy == -self.flange_b.f * ey
        yield a.fx == -self.flange_a.f * ex
        yield a.fy == -self.flange_a.f * ey
        yield a.tau == 0
        yield b.tau == 0


# ----------------------------------------------------------------------------- sensors
class _Sensor(Component):
    """Partial: a sensor takes no force or torque at its frames."""

    def idle(self, *frames):
        for fr in frames:
            yield fr.fx == 0
            yield fr.fy == 0
            yield fr.tau == 0


class RelativeAngleSensor(_Sensor):
    """phi_rel = frame_b.phi - frame_a.phi [rad] as an output."""

    frame_a = Frame()
    frame_b = Frame()
    phi_rel = RealOutput(doc="relative angle [rad]")

    def equations(self):
        yield from self.idle(self.frame_a, self.frame_b)
        yield self.phi_rel.u == self.frame_b.phi - self.frame_a.phi


class PositionSensor(_Sensor):
    """Absolute x, y [m] and phi [rad] of a frame."""

    frame = Frame()
    x = RealOutput()
    y = RealOutput()
    phi = RealOutput()

    def equations(self):
        yield from self.idle(self.frame)
        yield self.x.u == self.frame.x
        yield self.y.u == self.frame.y
        yield self.phi.u == self.frame.phi


class VelocitySensor(_Sensor):
    """Absolute velocity vx, vy [m/s] and w [rad/s] of a frame."""

    frame = Frame()
    vx = RealOutput()
    vy = RealOutput()
    w = RealOutput()

    def equations(self):
        yield from self.idle(self.frame)
        yield self.vx.u == der(self.frame.x)
        yield self.vy.u == der(self.frame.y)
        yield self.w.u == der(self.frame.phi)


class AccelerationSensor(_Sensor):
    """Absolute acceleration ax, ay [m/s^2] of a frame (an IMU without gravity)."""

    frame = Frame()
    ax = RealOutput()
    ay = RealOutput()
    vx = Var(0.0, unit="m/s", doc="velocity x", nominal=0.1)
    vy = Var(0.0, unit="m/s", doc="velocity y", nominal=0.1)

    def equations(self):
        yield from self.idle(self.frame)
        yield self.vx == der(self.frame.x)
        yield self.vy == der(self.frame.y)
        yield self.ax.u == der(self.vx)
        yield self.ay.u == der(self.vy)
