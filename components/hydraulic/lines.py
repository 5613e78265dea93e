"""Hydraulic lines: a pipe or hose in N lumped segments with wall friction, compressibility
and fluid inertance (the transmission-line model of Hopsan's and OpenHydraulics' lines, in
its lumped form).

:class:`~hydroflex.components.hydraulic.basic.Hose` (thesis ch. 4.2) is the one-segment,
no-inertance simplification: a volume and an orifice-type loss, enough where the line's own
resonance lies far above the dynamics of interest.  :class:`Line` is for the lines whose
length matters: its first resonance (the quarter- or half-wave frequency) and its
length-proportional friction.
"""
from __future__ import annotations

import math

import casadi as ca

from hydroflex.core import Component, ModelError, Param, der
from hydroflex.smooth import cubic_step

from .basic import Volume
from .interfaces import OIL, P_ATM, HydraulicTwoPort

__all__ = ["LineSegment", "Line", "friction_drop"]


def friction_drop(q, l, d, rho, nu, re_lam=2000.0, re_turb=4000.0):
    """Wall-friction pressure drop [Pa] of a flow q [m^3/s] through a round pipe of length
    l [m] and inner diameter d [m] (density rho [kg/m^3], kinematic viscosity nu [m^2/s]):

    v = q/A, A = pi*d^2/4, Re = |v|*d/nu
    laminar (Hagen-Poiseuille):  dp_lam = 128*rho*nu*l*q / (pi*d^4)      (= 64/Re * l/d * rho*v|v|/2)
    turbulent (Blasius):         dp_turb = 0.3164*Re^-0.25 * l/d * rho*v|v|/2
    dp = (1 - s)*dp_lam + s*dp_turb,  s = cubic_step((Re - re_lam)/(re_turb - re_lam))

    so laminar below re_lam, Blasius above re_turb (valid to Re ~ 1e5), a C1 blend between.
    """
    A = math.pi * d * d / 4
    v = q / A
    re = ca.fabs(v) * d / nu
    dp_lam = 128 * rho * nu * l * q / (math.pi * d ** 4)
    # Blasius as 0.3164 (nu/d)^0.25 l/d rho/2 * v |v|^0.75, |v| taken as sqrt(v^2 + v_1^2)
    # with v_1 = nu/d (Re = 1) so its slope stays finite at v = 0: relative error below
    # 0.375/Re^2 (< 3e-8 where Blasius counts, Re > re_turb)
    v1 = nu / d
    dp_turb = 0.3164 * v1 ** 0.25 * l / d * rho / 2 * v * (v * v + v1 * v1) ** 0.375
    s = cubic_step((re - re_lam) / (re_turb - re_lam))
    return (1 - s) * dp_lam + s * dp_turb


class LineSegment(HydraulicTwoPort):
    """One segment of a line: the fluid column's inertia and its wall friction,

    rho*l/A * der(q) = (a.p - b.p) - friction_drop(q)        (A = pi*d^2/4)

    (:func:`friction_drop`: Hagen-Poiseuille laminar, Blasius turbulent).  States: q
    [m^3/s].  Connectors: a, b (hydraulic).
    """

    l = Param(1.0, unit="m", min=1e-6, doc="segment length")
    d = Param(0.02, unit="m", min=1e-5, doc="inner diameter")
    rho = OIL.param("rho")
    nu = OIL.param("nu")
    Re_lam = Param(2000.0, unit="1", min=1, doc="Reynolds number where the laminar law ends")
    Re_turb = Param(4000.0, unit="1", min=2, doc="Reynolds number where Blasius takes over")
    q = HydraulicTwoPort.q.replace(state_priority=1)

    def flow(self):
        A = math.pi * self.d * self.d / 4
        yield self.rho * self.l / A * der(self.q) == self.dp - friction_drop(
            self.q, self.l, self.d, self.rho, self.nu, self.Re_lam, self.Re_turb)


class Line(Component):
    """Pipe or hose of length L and inner diameter d in N lumped segments (volumes +
    inertance/friction branches, the staggered "pi" arrangement):

    a = vol0 -[seg1]- vol1 -[seg2]- ... -[segN]- volN = b

    each segment a :class:`LineSegment` of length L/N (inertance rho*(L/N)/A, wall friction
    over L/N), each volume a :class:`Volume` (dp/dt = B/V * sum q, the oil's B with entrained
    air, and the wall's B_h when ``B_h`` is given: a hose) of A*L/N inside and half that at
    the two ends, so the line holds A*L.  Both ports are volume nodes: connect a pressure
    source, a pump, a valve, a cylinder or another volume at either end, or leave one closed.

    Waves: c = sqrt(B/rho).  The continuous line's first resonance is the quarter wave
    f = c/(4L) when one end is held at a pressure and the other closed, the half wave
    f = c/(2L) with both ends held (or both closed).  The N-segment chain's are exactly
    f_N = (2cN/(2*pi*L)) * sin(pi/(4N)) and (2cN/(2*pi*L)) * sin(pi/(2N)): low by at most
    (pi/(4N))^2/6 and (pi/(2N))^2/6 relative (sin x >= x - x^3/6; N = 10: 0.10 % and
    0.41 %).  Steady flow: the pressure drop of :func:`friction_drop` over L.

    Arguments: L [m] length; d [m] inner diameter; N [-] number of segments (N >= 1);
    B_h [Pa] the hose wall's bulk modulus (None: a rigid pipe); p_start [Pa] the volumes'
    start guess.  The oil's rho, nu, B_o, alpha_air are each segment's and volume's
    parameters (:data:`~hydroflex.components.OIL`).  The constructor's values are given to
    every segment and volume; a swept value addresses one segment (``"line.seg3.d"``).
    Connectors: a, b (hydraulic).
    """

    def __init__(self, name=None, *, L=5.0, d=0.02, N=10, B_h=None, p_start=P_ATM, **kw):
        """p_start [Pa]: the volumes' start guess (the initialisation decides)."""
        super().__init__(name, **kw)
        label = f"Line {name or ''}".rstrip()
        if not isinstance(N, int) or isinstance(N, bool) or N < 1:
            raise ModelError(f"{label}: N (the number of segments) must be an integer >= 1, "
                             f"got {N!r}")
        for key, val in (("L", L), ("d", d)):
            if not isinstance(val, int | float) or not val > 0 or not math.isfinite(val):
                raise ModelError(f"{label}: {key} = {val!r} must be a positive number [m]")
        V = math.pi * d * d / 4 * L / N

        def volume(k):
            share = V / 2 if k in (0, N) else V
            hose = {} if B_h is None else {"V_h": share, "B_h": B_h}
            vol = self.add(f"vol{k}", Volume(V=share, **hose))
            vol.set_start(fixed=False, p=p_start)
            return vol.port

        prev = volume(0)
        self.expose("a", prev)
        for k in range(1, N + 1):
            seg = self.add(f"seg{k}", LineSegment(l=L / N, d=d))
            self.connect(prev, seg.a)
            prev = volume(k)
            self.connect(seg.b, prev)
        self.expose("b", prev)

    @staticmethod
    def quarter_wave(L, B, rho) -> float:
        """c/(4L) [Hz], c = sqrt(B/rho) (B [Pa], rho [kg/m^3]): the first resonance of a
        line of length L [m] held at a pressure at one end and closed at the other (twice
        that, c/(2L), with both ends alike)."""
        return math.sqrt(B / rho) / (4 * L)
