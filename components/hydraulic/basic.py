"""Hydraulic components (isothermal, lumped): thesis ch. 4.2: sources, volumes, orifices and
pressure valves, the cylinder, pumps and sensors.

The port, the two-port partial, the oil and its low-pressure bulk modulus (sign convention,
refilling): :mod:`hydroflex.components.hydraulic.interfaces`.
"""
from __future__ import annotations

import casadi as ca

from hydroflex.core import Component, Param, Var, der
from hydroflex.smooth import contact, cubic_step, reg_root, smooth_max

from ..control.interfaces import RealInput, RealOutput
from ..mechanical.interfaces import Flange
from .interfaces import (OIL, P_ATM, HydraulicPort, HydraulicTwoPort, OilParams,  # noqa: F401
                         bulk_modulus, pressure_floor)


# ----------------------------------------------------------------------------- sources
class Tank(Component):
    """Reservoir at constant pressure.  Connectors: port."""

    port = HydraulicPort()
    p = Param(P_ATM, unit="Pa", min=0, doc="tank pressure")

    def equations(self):
        yield self.port.p == self.p


class PressureSource(Tank):
    """Ideal pressure source (constant).  Connectors: port."""

    p = Param(100e5, unit="Pa", min=0, doc="source pressure")


class SignalPressureSource(Component):
    """Ideal pressure source set by a signal.  Connectors: port, p_set (input) [Pa]."""

    port = HydraulicPort()
    p_set = RealInput(doc="source pressure [Pa]")

    def equations(self):
        yield self.port.p == self.p_set.u


class FlowSource(Component):
    """Ideal flow source delivering Q into the circuit.  Connectors: port."""

    port = HydraulicPort()
    Q = Param(1e-4, unit="m^3/s", doc="delivered flow")

    def equations(self):
        yield self.port.q == -self.Q


class SignalFlowSource(Component):
    """Ideal flow source set by a signal.  Connectors: port, Q_set (input) [m^3/s]."""

    port = HydraulicPort()
    Q_set = RealInput(doc="delivered flow [m^3/s]")

    def equations(self):
        yield self.port.q == -self.Q_set.u


# ----------------------------------------------------------------------------- storage
class Volume(OilParams, Component):
    """Oil volume, eq. (4.2): dp/dt = B(V, p)/V * (sum of inflows - dV/dt).

    States: p [Pa].  Connectors: port (connect any number of ports to it).
    """

    port = HydraulicPort()
    V = Param(1e-3, unit="m^3", min=1e-12, doc="volume")
    V_h = Param(0.0, unit="m^3", min=0, doc="hose share of the volume (eq. 4.4)")
    p = Var(P_ATM, unit="Pa", min=0, nominal=1e6, doc="pressure")

    def equations(self):
        B = bulk_modulus(self.V, self.V_h, self.B_o, self.B_h, self.p, self.alpha_air,
                         refill=self.port.q > 0)
        yield der(self.p) == B / self.V * self.port.q
        yield self.port.p == self.p


class PistonVolume(OilParams, Component):
    """Variable oil volume behind a piston of area A moved by a flange (eq. 4.2, 4.3):

    V = V0 + A*s,  dp/dt = B(V, p)/V * (port.q - A*der(s)),  flange.f = -(p - P_ATM)*A
    (the oil pushes what the flange carries toward +s with (p - P_ATM)*A).

    States: p [Pa].  Connectors: port (hydraulic), flange (translational).
    """

    port = HydraulicPort()
    flange = Flange(doc="piston: s = 0 at volume V0")
    A = Param(1e-3, unit="m^2", min=1e-9, doc="piston area")
    V0 = Param(1e-4, unit="m^3", min=1e-12, doc="volume at s = 0")
    V_h = Param(0.0, unit="m^3", min=0, doc="hose share of the volume (eq. 4.4)")
    p = Var(P_ATM, unit="Pa", min=0, nominal=1e6, doc="pressure")
    V = Var(1e-4, unit="m^3", nominal=1e-4, doc="oil volume")

    def equations(self):
        yield self.V == self.V0 + self.A * self.flange.s
        B = bulk_modulus(self.V, self.V_h, self.B_o, self.B_h, self.p, self.alpha_air,
                         refill=der(self.flange.s) <= 0)
        yield der(self.p) == B / self.V * (self.port.q - self.A * der(self.flange.s))
        yield self.port.p == self.p
        yield self.flange.f == -(self.p - P_ATM) * self.A


class Orifice(HydraulicTwoPort):
    """Sharp-edged orifice, turbulent law with a smooth laminar transition.

    q = Cd * A * sqrt(2/rho) * dp / (dp^2 + dp_t^2)^(1/4)

    Connectors: a, b (hydraulic).
    """

    A = Param(1e-5, unit="m^2", min=0, doc="orifice area")
    Cd = Param(0.7, unit="1", min=0, doc="discharge coefficient")
    rho = OIL.param("rho")
    dp_t = Param(1e5, unit="Pa", min=1e-3, doc="laminar/turbulent transition pressure")

    def area(self):
        return self.A

    def flow(self):
        yield self.q == self.Cd * self.area() * ca.sqrt(2 / self.rho) * reg_root(self.dp, self.dp_t)


class VariableOrifice(Orifice):
    """Orifice whose area is a signal: A * clip(opening, 0, 1).

    Connectors: a, b (hydraulic), opening (input, 0..1).  Parameters as Orifice (A: full opening).
    """

    opening = RealInput(doc="opening 0..1")

    def area(self):
        return self.A * ca.fmin(ca.fmax(self.opening.u, 0), 1)


class PressureValve(Orifice):
    """Partial: an orifice that opens as a pressure passes p_crack, fully open at
    p_crack + p_band (cracking is where opening starts, as in Simscape and Hopsan).

    x = (p_open - p_crack) / p_band,  s = 3u^2 - 2u^3 with u = clip(x, 0, 1)  (C1)
    A_open = A * (leak + (1 - leak) * s)
    q = Cd * A_open * sqrt(2/rho) * dp / (dp^2 + dp_t^2)^(1/4)   (the orifice law)

    p_open is the pressure that opens it (:meth:`opening_pressure`, here dp = a.p - b.p).
    So s = 0 at p_crack (only the leakage area leak*A), 1/2 at p_crack + p_band/2, 1 from
    p_crack + p_band on (p_crack: where opening starts; p_band: the rise to full opening;
    leak: the area fraction when closed; A: the area fully open).  Connectors: a, b.
    """

    p_crack = Param(200e5, unit="Pa", min=0, doc="cracking pressure difference (opening starts)")
    p_band = Param(10e5, unit="Pa", min=1, doc="pressure rise from cracked to fully open")
    leak = Param(1e-6, unit="1", min=0, max=1, doc="opening fraction when closed (leakage)")

    def opening_pressure(self):
        return self.dp

    def area(self):
        s = cubic_step((self.opening_pressure() - self.p_crack) / self.p_band)
        return self.A * (self.leak + (1 - self.leak) * s)


class CheckValve(PressureValve):
    """Check valve a -> b: the PressureValve law on dp = a.p - b.p, opening starts at
    p_crack (default 0.5 bar), full at p_crack + p_band; backwards (dp < p_crack) only the
    leakage area leak*A.  Parameters as PressureValve.  Connectors: a (inlet), b (outlet).
    """

    p_crack = Param(0.5e5, unit="Pa", min=0, doc="cracking pressure (opening starts)")
    p_band = Param(1e5, unit="Pa", min=1, doc="pressure rise to full opening")


class ReliefValve(PressureValve):
    """Pressure relief valve from a (pressure side) to b (tank): the PressureValve law on
    dp = a.p - b.p, closed (leakage leak*A) below p_crack, opening starts at p_crack, fully
    open (area A) at p_crack + p_band.  Parameters as PressureValve.  Connectors: a, b.
    """

    A = Param(1e-4, unit="m^2", min=0, doc="area when fully open")


class Hose(Component):
    """Hose: a constant volume followed by an orifice-type loss (thesis ch. 4.2).

    Parameters: V [m^3], A [m^2] loss area, B_h [Pa] hose bulk modulus.  Connectors: a, b.
    Where the hose's length matters (its wave resonance, friction along it, the oil's
    inertance) use :class:`hydroflex.components.Line`, of which this is the one-segment,
    inertia-free simplification.
    """

    def __init__(self, name=None, *, V=2e-4, A=1e-4, B_h=5e8, **kw):
        super().__init__(name, **kw)
        self.add(volume=Volume(V=V, V_h=V, B_h=B_h), loss=Orifice(A=A, Cd=0.8))
        self.connect(self.volume.port, self.loss.a)
        self.expose("a", self.volume.port)
        self.expose("b", self.loss.b)


# ----------------------------------------------------------------------------- actuators
class Cylinder(OilParams, Component):
    """Double-acting cylinder with chambers of eq. (4.3)/(4.4), friction of eq. (4.5), end stops.

    V_A = A_a*x + V_h_a + V0_a,  V_B = A_b*(stroke - x) + V_h_b + V0_b  (at least V_min)
    dp_A/dt = B(V_A, p_A)/V_A * (a.q - A_a*v),  dp_B/dt = B(V_B, p_B)/V_B * (b.q + A_b*v)
    F = (p_A - P_ATM)*A_a - (p_B - P_ATM)*A_b - F_f(v) + F_stop     (force on the rod)
    F_f = (Fc + (Fs - Fc)*exp(-(|v|/vs)^i)) * tanh(k_tanh*v) + kv*v   (4.5)

    Friction is 0 unless given (Fs, Fc, kv); the loader's Table 4.4 values live in its
    parameter set (hydroflex.machines.loader.CYLINDERS).
    States: p_a, p_b [Pa]; the stroke x [m] and its rate v [m/s] (or the load's, after index
    reduction).  Connectors: a, b (hydraulic chambers), flange_a (housing), flange_b (rod).
    """

    a = HydraulicPort(doc="piston-side chamber A")
    b = HydraulicPort(doc="rod-side chamber B")
    flange_a = Flange(doc="cylinder housing")
    flange_b = Flange(doc="piston rod")

    A_a = Param(2e-3, unit="m^2", min=1e-8, doc="piston area (chamber A)")
    A_b = Param(1e-3, unit="m^2", min=0, doc="annulus area (chamber B)")
    stroke = Param(0.5, unit="m", min=1e-3, doc="stroke")
    V0_a = Param(1e-4, unit="m^3", min=0, doc="dead volume of chamber A")
    V0_b = Param(1e-4, unit="m^3", min=0, doc="dead volume of chamber B")
    V_h_a = Param(0.0, unit="m^3", min=0, doc="hose volume at port A (eq. 4.3)")
    V_h_b = Param(0.0, unit="m^3", min=0, doc="hose volume at port B (eq. 4.3)")
    V_min = Param(1e-6, unit="m^3", min=1e-12, doc="minimum chamber volume")
    Fs = Param(0.0, unit="N", min=0, doc="static (breakaway) friction force")
    Fc = Param(0.0, unit="N", min=0, doc="Coulomb friction force")
    vs = Param(0.015, unit="m/s", min=1e-6, doc="Stribeck velocity")
    kv = Param(0.0, unit="N.s/m", min=0, doc="viscous friction coefficient")
    k_tanh = Param(4000.0, unit="s/m", min=1, doc="tanh sharpness of the friction sign")
    i_str = Param(2.0, unit="1", min=0.5, doc="Stribeck exponent i")
    k_stop = Param(1e8, unit="N/m", min=0, doc="end-stop stiffness")
    d_stop = Param(1e5, unit="N.s/m", min=0, doc="end-stop damping")
    w_stop = Param(1e-3, unit="m", min=1e-9, doc="end-stop contact transition depth")

    x = Var(0.0, unit="m", min=0, max="stroke", doc="stroke position (0 = fully retracted)",
            nominal=0.1)
    v = Var(0.0, unit="m/s", doc="stroke velocity", nominal=0.1)
    p_a = Var(P_ATM, unit="Pa", min=0, nominal=1e6, doc="chamber A pressure")
    p_b = Var(P_ATM, unit="Pa", min=0, nominal=1e6, doc="chamber B pressure")
    F = Var(0.0, unit="N", nominal=1e3, doc="force on the rod (extending positive)")
    F_f = Var(0.0, unit="N", nominal=1e3, doc="friction force (eq. 4.5)")

    def steady_hints(self):
        """Under a static load: the stroke where the user put it decides the chamber
        pressures, the ones whose force F/A holds the load there."""
        return {"x": ("p_a", "p_b")}

    def friction(self, v):
        """Eq. (4.5) [N] at stroke velocity v [m/s]."""
        stribeck = ca.exp(-(v * v / (self.vs * self.vs)) ** (self.i_str / 2))
        return (self.Fc + (self.Fs - self.Fc) * stribeck) * ca.tanh(self.k_tanh * v) + self.kv * v

    def equations(self):
        x, v = self.x, self.v
        V_a = smooth_max(self.A_a * x + self.V_h_a + self.V0_a, self.V_min, 0.1 * self.V_min)
        V_b = smooth_max(self.A_b * (self.stroke - x) + self.V_h_b + self.V0_b, self.V_min,
                         0.1 * self.V_min)
        B_a = bulk_modulus(V_a, self.V_h_a, self.B_o, self.B_h, self.p_a, self.alpha_air,
                           refill=v <= 0)       # chamber A not growing
        B_b = bulk_modulus(V_b, self.V_h_b, self.B_o, self.B_h, self.p_b, self.alpha_air,
                           refill=v >= 0)
        low, high = contact(-x, self.w_stop), contact(x - self.stroke, self.w_stop)
        in_contact = low / (low + self.w_stop) + high / (high + self.w_stop)
        F_stop = self.k_stop * (low - high) - self.d_stop * v * in_contact
        yield x == self.flange_b.s - self.flange_a.s
        yield der(x) == v
        yield der(self.p_a) == B_a / V_a * (self.a.q - self.A_a * v)
        yield der(self.p_b) == B_b / V_b * (self.b.q + self.A_b * v)
        yield self.a.p == self.p_a
        yield self.b.p == self.p_b
        yield self.F_f == self.friction(v)
        yield self.F == (self.p_a - P_ATM) * self.A_a - (self.p_b - P_ATM) * self.A_b \
            - self.F_f + F_stop
        yield self.flange_b.f == -self.F
        yield self.flange_a.f == self.F


class DisplacementParams:
    """Mix-in: what every displacement unit run at a set shaft speed declares (eq. 4.1)."""

    n = Param(2000 / 60, unit="rev/s", min=0, doc="shaft speed in revolutions per second")
    V_max = Param(45e-6, unit="m^3/rev", min=0, doc="maximum displacement per revolution")
    eta_vol = Param(1.0, unit="1", min=0, max=1, doc="volumetric efficiency")
    T = Param(0.05, unit="s", min=1e-4, doc="displacement response time constant")
    C_leak = Param(0.0, unit="m^3/s.Pa", min=0, doc="leakage coefficient outlet -> inlet")


class Pump(DisplacementParams, Component):
    """Variable-displacement pump-motor, eq. (4.1): Q = eta_vol * n * V_k, minus leakage.

    The displacement follows its command with a first-order lag T: T dV_k/dt = V_cmd - V_k.
    Negative displacement reverses the flow (the unit motors).  Leakage C_leak*(b.p - a.p)
    flows back from outlet to inlet.

    eta_vol = 1: leakage only through C_leak.  States: V_k [m^3/rev].  Connectors: a
    (suction), b (delivery), V_cmd (input, m^3/rev: connect it, or give it in ``inputs=``).  A pump
    driven by a shaft: :class:`hydroflex.components.FixedPump`, ``VariablePump``.
    """

    a = HydraulicPort(doc="suction (inlet)")
    b = HydraulicPort(doc="delivery (outlet)")
    V_cmd = RealInput(doc="displacement command [m^3/rev]")
    Q_out = RealOutput(doc="delivered flow [m^3/s]")
    V_k = Var(0.0, unit="m^3/rev", doc="displacement per revolution", nominal=1e-5)
    Q = Var(0.0, unit="m^3/s", doc="delivered flow (after leakage)", nominal=1e-4)

    def equations(self):
        cmd = ca.fmin(ca.fmax(self.V_cmd.u, -self.V_max), self.V_max)
        yield self.T * der(self.V_k) == cmd - self.V_k
        yield self.Q == self.eta_vol * self.n * self.V_k - self.C_leak * (self.b.p - self.a.p)
        yield self.a.q == self.Q
        yield self.b.q == -self.Q
        yield self.Q_out.u == self.Q


class LoadSensingPump(DisplacementParams, Component):
    """Load-sensing pump: displacement regulated to keep p_out = p_LS + margin (max p_max).

    A proportional compensator sets the displacement fraction: eps_cmd = 0.5 + (p_LS + margin -
    b.p)/dp_band (limited to 0..1, and cut back above p_max), followed by a first-order lag T.
    So the supply pressure settles within +-dp_band/2 of p_LS + margin.

    States: eps [-].  Connectors: a (suction), b (delivery), p_LS (input, Pa).
    """

    a = HydraulicPort(doc="suction")
    b = HydraulicPort(doc="delivery")
    p_LS = RealInput(doc="load-sensing pressure [Pa]")
    T = DisplacementParams.T.replace(start=0.03)
    margin = Param(20e5, unit="Pa", min=0, doc="load-sensing margin")
    dp_band = Param(5e5, unit="Pa", min=1, doc="compensator proportional band")
    p_max = Param(200e5, unit="Pa", min=0, doc="pressure cut-off")
    eps = Var(0.0, unit="1", doc="displacement fraction 0..1")
    Q = Var(0.0, unit="m^3/s", doc="delivered flow", nominal=1e-4)

    def equations(self):
        p_ref = ca.fmin(self.p_LS.u + self.margin, self.p_max)
        cmd = ca.fmin(ca.fmax(0.5 + (p_ref - self.b.p) / self.dp_band, 0), 1)
        yield self.T * der(self.eps) == cmd - self.eps
        yield self.Q == self.eta_vol * self.n * self.V_max * self.eps \
            - self.C_leak * (self.b.p - self.a.p)
        yield self.a.q == self.Q
        yield self.b.q == -self.Q


# ----------------------------------------------------------------------------- sensors
class PressureSensor(Component):
    """Ideal pressure sensor (draws no flow).  Connectors: port, p (output) [Pa]."""

    port = HydraulicPort()
    p = RealOutput(doc="measured pressure [Pa]")

    def equations(self):
        yield self.port.q == 0
        yield self.p.u == self.port.p


class FlowSensor(HydraulicTwoPort):
    """Ideal flow meter in line a -> b (no pressure drop).  Connectors: a, b, q_meas (output)."""

    q_meas = RealOutput(doc="measured flow a -> b [m^3/s]")

    def flow(self):
        yield self.dp == 0
        yield self.q_meas.u == self.q
