"""Flexible beam by the lumped-parameter method: generalized beam elements (thesis ch. 3).

A beam of length L and mass M is cut into n generalized beam elements (GBEs) of length
l = L/n and mass m = M/n.  Each GBE is two rigid halves (l/2, m/2) joined by a revolute joint
on the neutral axis with the rotational spring of eq. (3.13) and a damper:

    k = E*Izz/l   [N.m/rad]                                                   (3.13)

The GBEs are welded end to end, so the outer half of element i and the inner half of element
i+1 are one rigid body of length l and mass m (the same centre of mass and the same inertia,
2*(m/2)*((l/2)^2/12 + (l/4)^2) = m*l^2/12).  The beam is therefore n+1 planar Bars, a root half,
n-1 whole segments and a tip half, and n joints at x_i = (i - 1/2)*l from the root.

Joint law.  Joint i carries the bending moment M_i [N.m] with

    k*theta_i + c*omega_i = M_i + w*R_i(M)

where theta_i is the joint angle, omega_i its rate, and R the root correction below (w = 0: the
plain GBE of the thesis).  The damping acts through the same law (stiffness-proportional), so a
mode's damping ratio is xi_j = c*w_j/(2*k).

Curvature correction (``curvature_correction=True``, w = 1/24).  A joint angle is the curvature
integrated over its element, theta_i = l*kappa(x_i) to O(l^3), and the deflection at X is
w(X) = int_0^X kappa(x)*(X - x) dx.  The chain evaluates that integral by the midpoint rule,
sum_i theta_i*(X - x_i), whose error is, by Euler-Maclaurin, an END term only:

    w(X) - sum_i l*kappa_i*(X - x_i) = (l^2/24)*(kappa(0) - X*kappa'(0) - kappa(X)) + O(l^4)

(it is why the tip deflection under a tip load P comes out as P*L^3/(3*EI)*(1 - 1/(4*n^2))).
At a free tip kappa(L) = 0, so everything is at the clamped root: a root rotation
-(l^2/24)*kappa'(0), given to joint 1, and a root translation (l^2/24)*kappa(0), made of a hinge
pair l apart (joint 1 +, joint 2 -).  With l*kappa(0) ~ M_0/k, M_0 = 1.5*M_1 - 0.5*M_2 (the root
moment extrapolated) and l^2*kappa'(0) ~ (M_2 - M_1)/k:

    R_1 = M_0 - (M_2 - M_1) = 2.5*M_1 - 1.5*M_2,      R_2 = -M_0 = 0.5*M_2 - 1.5*M_1

(a symmetric compliance, so the springs stay conservative).  The errors of frequency and static
deflection then fall as n^-3 instead of n^-2 (``docs/beam.md``).  The interior form the thesis
suggests, M_i = (EI/l)*(theta_i - (theta_{i-1} - 2*theta_i + theta_{i+1})/24), corrects the
curvature-to-angle step, which is not where the error is: measured, it removes 1-2 % of the
error and was not kept.  It assumes a clamped root (frame_a) and a tip without bending moment.

Parameters (on the beam, shared by all joints, tunable at simulate time):

    k [N.m/rad] joint stiffness, c [N.m.s/rad] joint damping, w [-] correction weight.

Geometry, masses and gravity are fixed when the beam is built (they set the Bars' parameters).
Connectors: frame_a (root, clamp it to a parent body or a Fixed), frame_b (tip).

Thesis values (n = 10, the default when neither k nor EI is given): k = 320 990 N.m/deg =
1.839136e7 N.m/rad and c = 283.28 N.m/(deg/s) = 1.62307e4 N.m.s/rad, i.e. EI = k*l =
2.758704e6 N.m^2 and c/k = 8.8252e-4 s.  For another n the same EI and c/k are used.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from hydroflex.core import Component, Param, Var, der

from .planar import Bar, Frame

DEG = math.pi / 180
K_THESIS = 320990.0 / DEG            # N.m/rad, n = 10, L = 1.5 m
C_THESIS = 283.28 / DEG              # N.m.s/rad
EI_THESIS = K_THESIS * 1.5 / 10      # N.m^2
CORRECTION = 1.0 / 24.0
COMPILE_OPTIONS: dict = {}
"""Compiler options for models with a GBEBeam: none any more.  The chain's accelerations and
constraint forces form one linear block of about 10*n unknowns, which ``compile_model``
solves by a sparse LU in the generated code (the cantilever alone becomes an ODE); pass
``linear_blocks="solver"`` to leave it to IDAS, which scales better for a long chain alone
(``hydroflex bench --case linear_blocks``)."""


class BendingJoint(Component):
    """GBE joint on the neutral axis: a revolute joint whose bending moment M is set by the beam.

    theta = frame_b.phi - frame_a.phi [rad], omega = der(theta) [rad/s];  frame_b.tau = M [N.m]
    (the joint exerts -M on the outer body: a positive M resists a positive theta).
    """

    frame_a = Frame()
    frame_b = Frame()
    theta = Var(0.0, unit="rad", doc="joint (bending) angle", nominal=1e-2, state_priority=1)
    omega = Var(0.0, unit="rad/s", doc="joint angular rate", nominal=1.0, state_priority=1)
    M = Var(0.0, unit="N.m", doc="bending moment at the joint", nominal=1e3)

    def equations(self):
        a, b = self.frame_a, self.frame_b
        yield b.x == a.x
        yield b.y == a.y
        yield self.theta == b.phi - a.phi
        yield self.omega == der(self.theta)
        yield a.fx + b.fx == 0
        yield a.fy + b.fy == 0
        yield b.tau == self.M
        yield a.tau + b.tau == 0


class Segment(Bar):
    """A rigid beam segment: a planar Bar whose angular velocity is preferred as a state, so
    that the beam's states are its joint angles and segment rates (explicit kinematics)."""

    w = Var(0.0, unit="rad/s", doc="angular velocity", nominal=1.0, state_priority=1)


class GBEBeam(Component):
    """Flexible beam of n generalized beam elements (thesis ch. 3); see the module docstring.

    ``GBEBeam(n=10, L=1.5, M=50.0, k=None, c=None, EI=None, xi=None, w_ref=None,
    curvature_correction=False, g=(0, -9.81), x0=0, y0=0, phi0=0, theta0=0)``

    L [m], M [kg]; stiffness from ``k`` [N.m/rad] or ``EI`` [N.m^2] (k = EI/l); damping from
    ``c`` [N.m.s/rad] or the damping ratio ``xi`` [-] of the mode at ``w_ref`` [rad/s] (default:
    the first bending mode of the bare cantilever, 3.516*sqrt(EI/(mu*L^4))), c = 2*xi*k/w_ref.
    ``x0, y0, phi0`` [m, m, rad]: where frame_a is expected at the start (guesses, so the chain
    assembles; the real root pose comes from the parent); ``theta0`` [rad]: the initial joint
    angles (a number or n numbers), guesses as well; hold them with
    ``beam.j3.set_start(theta=...)``.  Bars ``seg0`` (root half) .. ``segn`` (tip half),
    joints ``j1`` .. ``jn``.
    """

    k = Param(K_THESIS, unit="N.m/rad", min=0, doc="joint rotational stiffness E*Izz/l (3.13)")
    c = Param(C_THESIS, unit="N.m.s/rad", min=0, doc="joint rotational damping")
    w = Param(0.0, unit="1", doc="curvature (root end) correction weight: 1/24 on, 0 off")

    def __init__(self, name=None, *, n=10, L=1.5, M=50.0, k=None, c=None, EI=None, xi=None,
                 w_ref=None, curvature_correction=False, g=(0.0, -9.81), x0=0.0, y0=0.0,
                 phi0=0.0, theta0=0.0, **kw):
        n = int(n)
        if n < 1:
            raise ValueError(f"GBEBeam: n must be at least 1, got {n}")
        l, m = L / n, M / n
        if EI is None:
            EI = k * l if k is not None else EI_THESIS
        k = EI / l if k is None else k
        if c is None:
            if xi is not None:
                w_ref = w_ref or 1.8751 ** 2 * math.sqrt(EI / (M / L * L ** 4))
                c = 2 * xi * k / w_ref
            else:
                c = k * C_THESIS / K_THESIS
        super().__init__(name, k=k, c=c, w=CORRECTION if curvature_correction else 0.0, **kw)
        self.__dict__.update(n=n, L=L, M_total=M, EI=EI)
        theta = np.broadcast_to(np.asarray(theta0, float), (n,))
        lengths = [l / 2] + [l] * (n - 1) + [l / 2]
        # initial shape: the chain laid out from (x0, y0) at phi0, bent by theta0
        px, py, phi = x0, y0, phi0
        for i, li in enumerate(lengths):
            phi = phi + (theta[i - 1] if i else 0.0)
            cx, cy = px + li / 2 * math.cos(phi), py + li / 2 * math.sin(phi)
            self.add(f"seg{i}", Segment(L=li, m=m * li / l, g_x=g[0], g_y=g[1],
                                    guess={"x": cx, "y": cy, "phi": phi}))
            px, py = px + li * math.cos(phi), py + li * math.sin(phi)
        for i in range(1, n + 1):
            j = self.add(f"j{i}", BendingJoint(guess={"theta": theta[i - 1]}))
            self.connect(self._children[f"seg{i - 1}"].frame_b, j.frame_a)
            self.connect(j.frame_b, self._children[f"seg{i}"].frame_a)
        self.expose("frame_a", self.seg0.frame_a)
        self.expose("frame_b", self._children[f"seg{n}"].frame_b)

    def joints(self):
        """The n BendingJoints, root to tip."""
        return [self._children[f"j{i}"] for i in range(1, self.n + 1)]

    def equations(self):
        M = [j.M for j in self.joints()]
        R = [0.0] * self.n
        if self.n >= 2:     # root end correction (module docstring)
            R[0] = 2.5 * M[0] - 1.5 * M[1]
            R[1] = 0.5 * M[1] - 1.5 * M[0]
        for j, Mi, Ri in zip(self.joints(), M, R):
            yield self.k * j.theta + self.c * j.omega == Mi + self.w * Ri

    def joint_positions(self):
        """x_i [m] of the joints from the root along the undeformed beam."""
        return (np.arange(self.n) + 0.5) * self.L / self.n


# ----------------------------------------------------------------------------- references
def cantilever_frequency(EI, mu, L, tip_mass=0.0, mode=1):
    """Euler-Bernoulli natural frequency [Hz] of a cantilever with a tip point mass.

    Root beta*L of 1 + cos(bL)*cosh(bL) + r*bL*(cos(bL)*sinh(bL) - sin(bL)*cosh(bL)) = 0,
    r = tip_mass/(mu*L); omega = beta^2*sqrt(EI/mu).  EI [N.m^2], mu [kg/m], L [m], tip_mass [kg].
    """
    r = tip_mass / (mu * L)
    f = lambda b: (1 + math.cos(b) * math.cosh(b)
                   + r * b * (math.cos(b) * math.sinh(b) - math.sin(b) * math.cosh(b)))
    grid = np.linspace(1e-3, 3.2 * mode + 2, 2000)
    vals = [f(b) for b in grid]
    roots = [brentq(f, grid[i], grid[i + 1]) for i in range(len(grid) - 1)
             if vals[i] * vals[i + 1] < 0]
    beta = roots[mode - 1] / L
    return beta * beta * math.sqrt(EI / mu) / (2 * math.pi)
