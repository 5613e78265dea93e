"""Directional valves, load-sensing network, digital flow-control units, pump-motor.

Thesis ch. 4.2 ("bi-directional flow equations with cavitation choking ... each flow path is
calculated separately"; "LS procedure selects the highest pressure at the actuators") and ch. 7.1
(the IHA-machine: four digital flow-control units per motion, each of 5 parallel on/off valves,
with port pressure sensors; a variable-displacement pump-motor).

Sign convention as everywhere in hydroflex: absolute pressures, a port's flow ``q`` positive
*into* the component; an edge flow ``q_XY`` is positive from port X to port Y.

Metering law used by every flow path here (:func:`choked_orifice_flow`)::

    q = Cd * A * sqrt(2/rho) * reg_root(floor(p_a) - floor(p_b), dp_t)
    floor(p) = p_cav + g(p - p_cav),   g(d) = 0 (d <= -w), (d + w)^2/(4w) (|d| < w), d (d >= w)

Cavitation choking.  A liquid jet cannot be accelerated by lowering the downstream pressure
below the pressure at which the vena contracta fills with released air/vapour: below it the
flow is choked at ``Cd*A*sqrt(2*(p_up - p_cav)/rho)`` (the form of liquid choking in IEC 60534,
dp_max = F_L^2*(p_up - F_F*p_v), with F_L = F_F = 1 and p_v -> p_cav).  With both sides below
p_cav the flow vanishes (gas on both sides; a corner case, not a regime to design for).
We get the choke by flooring *both* port pressures at the air-release pressure ``p_cav``
before forming the pressure drop, so the same expression serves both flow directions ("each
flow path separately") and needs no sign logic.  The floor ``g`` is
a C1 quadratic blend over +-``w_cav``: *exactly* the plain orifice law when both pressures are
above ``p_cav + w_cav`` (so tests and users see the textbook formula in normal operation), and
*exactly* independent of the downstream pressure below ``p_cav - w_cav``.  It is built from
fmin/fmax, which CasADi evaluates without events.  The choke alone does not keep a chamber
positive (an expanding chamber that gets no more oil still loses pressure): the entrained-air
bulk modulus of :func:`hydroflex.components.hydraulic.bulk_modulus` does that; the choke makes
the *flow* right (the thesis' lowering case: gravity cannot pull more oil through the valve).

Defaults are sized for a 4-tonne compact wheel loader (the IHA-machine; the thesis gives no
valve or pump sizes): a pump of ~ 57 l/min (30 cm^3/rev at 2000 rpm) and valve edges passing
40-58 l/min at 10-20 bar; each default says why next to its declaration.
"""
from __future__ import annotations

import math

import casadi as ca

from hydroflex.core import Component, ModelError, Param, Var, der
from hydroflex.smooth import reg_root

from ..control.interfaces import RealInput, RealOutput
from .basic import FlowSensor, PressureSensor
from .interfaces import OIL, HydraulicPort, HydraulicTwoPort

__all__ = ["cavitation_floor", "choked_orifice_flow", "clip", "ProportionalValve43",
           "ShuttleValve", "MaxSelect", "OnOffValve", "DigitalFlowControlUnit",
           "DigitalValveSystem4", "PumpMotor", "binary_states"]


# ----------------------------------------------------------------------------- laws
def clip(x, lo, hi):
    """x limited to [lo, hi] with fmin/fmax (continuous, event-free, kinks at the limits)."""
    return ca.fmin(ca.fmax(x, lo), hi)


def cavitation_floor(p, p_cav, w):
    """Absolute pressure floored at p_cav [Pa], C1 over +-w: exact p above p_cav + w,
    exactly p_cav below p_cav - w, quadratic blend (d + w)^2/(4w) in between (d = p - p_cav)."""
    d = p - p_cav
    dc = clip(d, -w, w)
    return p_cav + (dc + w) * (dc + w) / (4 * w) + ca.fmax(d - w, 0)


def choked_orifice_flow(p_a, p_b, A, Cd, rho, dp_t, p_cav, w_cav):
    """Flow a -> b [m^3/s] of a sharp-edged orifice of area A [m^2] with cavitation choking.

    q = Cd*A*sqrt(2/rho) * reg_root(floor(p_a) - floor(p_b), dp_t), floor of
    :func:`cavitation_floor`; reg_root(dp, dp_t) = dp/(dp^2 + dp_t^2)^(1/4) as in
    :class:`~hydroflex.components.hydraulic.Orifice`.
    """
    dp = cavitation_floor(p_a, p_cav, w_cav) - cavitation_floor(p_b, p_cav, w_cav)
    return Cd * A * ca.sqrt(2 / rho) * reg_root(dp, dp_t)


class _MeteringParams:
    """Mix-in: the parameters of the metering law shared by every flow path of this module."""

    Cd = Param(0.7, unit="1", min=0, doc="discharge coefficient (sharp edge, turbulent)")
    rho = OIL.param("rho")
    dp_t = Param(1e5, unit="Pa", min=1e-3,
                 doc="laminar/turbulent transition pressure of the regularised root")
    # mineral oil releases its dissolved air at ~0.1-0.3 bar abs, far above its vapour
    # pressure (~100 Pa), so the air-release pressure is where the jet chokes
    p_cav = Param(0.2e5, unit="Pa", min=0, doc="air-release (choking) pressure, absolute")
    w_cav = Param(0.05e5, unit="Pa", min=1.0,
                  doc="half-width of the smooth cavitation floor (exact law outside +-w_cav)")

    def metering(self, p_a, p_b, A):
        return choked_orifice_flow(p_a, p_b, A, self.Cd, self.rho, self.dp_t, self.p_cav,
                                   self.w_cav)


# ----------------------------------------------------------------------------- 4/3 valve
class ProportionalValve43(_MeteringParams, Component):
    """Proportional closed-centre 4/3 directional valve with load-sensing port (thesis ch. 4.2).

    Spool (normalised position x, -1..1; + connects P-A and B-T, - connects P-B and A-T):

        x'' = w_n^2 * (clip(cmd, -1, 1) - x) - 2*zeta*w_n*x',   w_n = 2*pi*f_n

    The command is clipped to -1..1; the state may overshoot it by the second-order overshoot
    (4.6 % at zeta = 0.7) but the metering uses clip(x, -1, 1): the spool at its end stop.
    Openings with a positive overlap x_lap (no flow for |x| < x_lap):

        o+ = clip((x - x_lap)/(1 - x_lap), 0, 1),   o- = clip((-x - x_lap)/(1 - x_lap), 0, 1)
        A_PA = A_PA_max*o+ + A_leak,  A_BT = A_BT_max*o+ + A_leak,
        A_PB = A_PB_max*o- + A_leak,  A_AT = A_AT_max*o- + A_leak

    Each edge: :func:`choked_orifice_flow` (bi-directional, cavitation choking), so
    P.q = q_PA + q_PB, A.q = q_AT - q_PA, B.q = q_BT - q_PB, T.q = -q_AT - q_BT.

    Load-sensing port: p_LS = p_T + s_A*(p_A - p_T) + s_B*(p_B - p_T) with
    s_A = clip(x/x_ls, 0, 1), s_B = clip(-x/x_ls, 0, 1): the LS passage opens before the metering
    edge (x_ls < x_lap), so the pump already sees the load pressure when P-A starts to open, and
    the LS line is drained to tank when the spool is centred -- as in a real closed-centre LS
    section.  Feed it to :class:`MaxSelect` and then ``LoadSensingPump.p_LS``.

    States: x [-] spool position, v [1/s] spool velocity.
    Connectors: P, T, A, B (hydraulic); cmd (input, -1..1); p_LS (output, Pa);
    x_spool (output, -1..1).
    """

    P = HydraulicPort(doc="supply (pump) port")
    T = HydraulicPort(doc="tank (return) port")
    A = HydraulicPort(doc="work port A (piston side)")
    B = HydraulicPort(doc="work port B (rod side)")
    cmd = RealInput(doc="spool command -1..1")
    p_LS = RealOutput(doc="load-sensing pressure of this section [Pa]")
    x_spool = RealOutput(doc="spool position -1..1")

    # pilot-operated mobile spools reach 10-30 Hz, servo-proportional valves 40-100 Hz;
    # 40 Hz keeps the valve well above the boom's 2-5 Hz modes (it must not mask the damping
    # controller) without adding stiffness the hydraulics do not already have
    f_n = Param(40.0, unit="Hz", min=0.1, doc="spool natural frequency")
    zeta = Param(0.7, unit="1", min=0, doc="spool damping ratio")   # a well-tuned spool loop
    # 20 mm^2 with Cd 0.7 passes 41/50/58 l/min at 10/15/20 bar: a 4-tonne loader's lift or
    # tilt flow from a ~60 l/min pump
    A_PA_max = Param(2e-5, unit="m^2", min=0, doc="P-A edge area, fully open")
    # extending, the rod side returns ~half the P-A flow (area ratio ~0.5): equal size leaves
    # a small back pressure
    A_BT_max = Param(2e-5, unit="m^2", min=0, doc="B-T edge area, fully open")
    A_PB_max = Param(2e-5, unit="m^2", min=0, doc="P-B edge area, fully open")   # as P-A
    # retracting, the piston side returns ~twice the P-B flow: 1.5x the meter-in area
    A_AT_max = Param(3e-5, unit="m^2", min=0, doc="A-T edge area, fully open")
    # 0.005 mm^2 leaks ~30 cm^3/min at 100 bar, the order of a spool's clearance leakage
    A_leak = Param(5e-9, unit="m^2", min=0, doc="leakage area of each edge")
    # closed-centre mobile spools have 10-20 % positive overlap
    x_lap = Param(0.1, unit="1", min=0, max=0.9, doc="overlap (deadband), fraction of stroke")
    # the LS passage is connected before the metering edge opens (x_ls < x_lap)
    x_ls = Param(0.05, unit="1", min=1e-3, max=1,
                 doc="spool position where the LS passage is fully connected")

    x = Var(0.0, unit="1", doc="spool position (normalised, -1..1)", nominal=1.0)
    v = Var(0.0, unit="1/s", doc="spool velocity (normalised)", nominal=100.0)
    q_PA = Var(0.0, unit="m^3/s", doc="flow P -> A", nominal=1e-4)
    q_BT = Var(0.0, unit="m^3/s", doc="flow B -> T", nominal=1e-4)
    q_PB = Var(0.0, unit="m^3/s", doc="flow P -> B", nominal=1e-4)
    q_AT = Var(0.0, unit="m^3/s", doc="flow A -> T", nominal=1e-4)

    def openings(self, x):
        """(o+, o-): metering-edge opening fractions at spool position x (clipped to -1..1)."""
        xc = clip(x, -1, 1)
        span = 1 - self.x_lap
        return clip((xc - self.x_lap) / span, 0, 1), clip((-xc - self.x_lap) / span, 0, 1)

    def equations(self):
        w = 2 * math.pi * self.f_n
        o_pos, o_neg = self.openings(self.x)
        pP, pT, pA, pB = self.P.p, self.T.p, self.A.p, self.B.p
        yield der(self.x) == self.v
        yield der(self.v) == w * w * (clip(self.cmd.u, -1, 1) - self.x) \
            - 2 * self.zeta * w * self.v
        yield self.q_PA == self.metering(pP, pA, self.A_PA_max * o_pos + self.A_leak)
        yield self.q_BT == self.metering(pB, pT, self.A_BT_max * o_pos + self.A_leak)
        yield self.q_PB == self.metering(pP, pB, self.A_PB_max * o_neg + self.A_leak)
        yield self.q_AT == self.metering(pA, pT, self.A_AT_max * o_neg + self.A_leak)
        yield self.P.q == self.q_PA + self.q_PB
        yield self.A.q == self.q_AT - self.q_PA
        yield self.B.q == self.q_BT - self.q_PB
        yield self.T.q == -self.q_AT - self.q_BT
        s_A = clip(self.x / self.x_ls, 0, 1)
        s_B = clip(-self.x / self.x_ls, 0, 1)
        yield self.p_LS.u == pT + s_A * (pA - pT) + s_B * (pB - pT)
        yield self.x_spool.u == clip(self.x, -1, 1)


# ----------------------------------------------------------------------------- LS network
class ShuttleValve(Component):
    """Ideal LS shuttle valve: y = max(u1, u2) (CasADi fmax: exact and event-free).

    Connectors: u1, u2 (inputs, Pa), y (output, Pa).
    """

    u1 = RealInput(doc="pressure signal 1 [Pa]")
    u2 = RealInput(doc="pressure signal 2 [Pa]")
    y = RealOutput(doc="the higher of the two [Pa]")

    def equations(self):
        yield self.y.u == ca.fmax(self.u1.u, self.u2.u)


class MaxSelect(Component):
    """Load-sensing shuttle network: y = max(u0, ..., u_{n-1}), a chain of n-1 ShuttleValves.

    Exact max (fmax), not a smooth max: a smooth max of width eps reads up to eps/2 high when two
    sections carry the same load (all three on a loader at rest) and shifts the pump's margin;
    fmax gives the pump exactly the highest load pressure, is continuous, and CasADi evaluates
    it without events -- only its derivative jumps when the highest section changes, which the
    solver passes as it does the pump's own limits.

    Parameters: n (constructor) number of sections (>= 2).
    Connectors: u0 .. u{n-1} (inputs, Pa), y (output, Pa).  The inputs are ports of the inner
    shuttles (u0 -> s1.u1, u_k -> s_k.u2), so unconnected ones appear as ``name.s_k.u2.u``.
    """

    def __init__(self, name=None, *, n=2, **kw):
        if int(n) != n or n < 2:
            raise ModelError(f"MaxSelect {name or ''!r}: n must be an integer >= 2, got {n!r}")
        super().__init__(name, **kw)
        n = int(n)
        for k in range(1, n):
            self.add(f"s{k}", ShuttleValve())
        self.expose("u0", self.s1.u1)
        self.expose("u1", self.s1.u2)
        for k in range(2, n):
            self.connect(getattr(self, f"s{k - 1}").y, getattr(self, f"s{k}").u1)
            self.expose(f"u{k}", getattr(self, f"s{k}").u2)
        self.expose("y", getattr(self, f"s{n - 1}").y)
        self.__dict__["n"] = n


# ----------------------------------------------------------------------------- digital valves
class OnOffValve(_MeteringParams, HydraulicTwoPort):
    """On/off (2/2 seat) valve with a finite switching time, one valve of a DFCU (thesis ch. 7.1).

    The opening y (0..1) moves toward the clipped command c = clip(cmd, 0, 1) at about the
    rate 1/T_sw (a ramp), finishing smoothly over the last delta = 5 %:

        T_sw * y' = e / sqrt(e^2 + delta^2),   e = c - y

    (an algebraic sigmoid: rate 1/T_sw far from the target, a lag of time constant
    delta*T_sw near it).  A full switch 0 -> 1 reaches 95 % at 0.97*T_sw and 99 % at
    1.06*T_sw; the implicit solution is F(e) = F(e_0) - t/T_sw with
    F(e) = sqrt(e^2 + delta^2) - delta*ln((delta + sqrt(e^2 + delta^2))/e).
    Not a hard rate limit (clip) on purpose: that has zero slope away from the target, and the
    steady-state initialisation (a Gauss-Newton) could not move an open valve's y off 0.
    Flow: q = choked_orifice_flow(a.p, b.p, A*max(y, 0) + A_leak) (module docstring).

    States: y [-] opening.  Connectors: a, b (hydraulic), cmd (input, 0 = closed, 1 = open).
    """

    cmd = RealInput(doc="valve state command (0 closed, 1 open)")
    A = Param(6.5e-7, unit="m^2", min=0, doc="flow area when open")
    # fast 2/2 seat valves of digital hydraulics switch in 5-20 ms
    T_sw = Param(0.01, unit="s", min=1e-5, doc="switching time")
    # seat valves are leak-tight in practice: 1e-12 m^2 passes 0.01 ml/s at 200 bar.  Not 0:
    # a closed valve whose flow does not depend on its pressures at all made IDAS's sparse
    # LU (CSparse) meet exact zero pivots on the digital loader
    A_leak = Param(1e-12, unit="m^2", min=0, doc="area when closed")
    y = Var(0.0, unit="1", doc="opening 0..1", nominal=1.0)

    DELTA = 0.05
    """Width of the smooth finish of a switch (fraction of the full opening)."""

    def flow(self):
        c = clip(self.cmd.u, 0, 1)
        e = c - self.y
        yield self.T_sw * der(self.y) == e / ca.sqrt(e * e + self.DELTA ** 2)
        yield self.q == self.metering(self.a.p, self.b.p,
                                      self.A * ca.fmax(self.y, 0) + self.A_leak)


def binary_states(code, n=5):
    """Valve states (list of 0/1, valve 0 first) of the integer ``code``: valve i open iff
    bit i is set -- with binary areas A_i = A_1*2^i the DFCU's area is code*A_1."""
    code = int(code)
    if not 0 <= code < 2 ** n:
        raise ValueError(f"code {code} out of range 0..{2 ** n - 1} for {n} valves")
    return [(code >> i) & 1 for i in range(n)]


class DigitalFlowControlUnit(Component):
    """Digital flow-control unit (DFCU): n parallel :class:`OnOffValve` between a and b.

    Valve i (child ``v{i}``) has area ``areas[i]``, or binary-coded A_i = A1*2^i when no list
    is given (n = 5 as on the IHA-machine: 2^5 = 32 equally spaced area levels 0..31*A1).
    q_total = sum_i q_i, q_i = choked_orifice_flow(a.p, b.p, A_i*max(y_i, 0) + A_leak) (the
    :class:`OnOffValve` law), measured by an in-line flow sensor (output ``flow``).

    Constructor: n (5), A1 [m^2] (6.5e-7: 31*A1 = 20 mm^2, the same 41-58 l/min at 10-20 bar
    as a proportional edge), areas (list, overrides n and A1), T_sw [s] (0.01), A_leak [m^2]
    (1e-12, see OnOffValve), and any metering parameter (Cd, rho, dp_t, p_cav, w_cav) applied to every valve.
    States: v{i}.y.  Connectors: a, b (hydraulic); u0 .. u{n-1} (inputs: valve states 0/1,
    i.e. the ports ``v{i}.cmd``, model inputs ``name.v{i}.cmd.u``); flow (output, m^3/s a -> b,
    the variable ``name.meter.q_meas.u``).
    Parameters per valve by path: ``name.v3.A``, ``name.v3.T_sw``.
    """

    def __init__(self, name=None, *, n=5, A1=6.5e-7, areas=None, T_sw=0.01, A_leak=1e-12, **kw):
        metering = {k: kw.pop(k) for k in ("Cd", "rho", "dp_t", "p_cav", "w_cav") if k in kw}
        super().__init__(name, **kw)
        if areas is None:
            if int(n) != n or n < 1:
                raise ModelError(f"DigitalFlowControlUnit {name or ''!r}: n must be a positive "
                                 f"integer, got {n!r}")
            areas = [A1 * 2 ** i for i in range(int(n))]
        areas = [float(a) for a in areas]
        if not areas:
            raise ModelError(f"DigitalFlowControlUnit {name or ''!r}: empty list of areas")
        self.add(meter=FlowSensor())
        valves = [self.add(f"v{i}", OnOffValve(A=A, T_sw=T_sw, A_leak=A_leak, **metering))
                  for i, A in enumerate(areas)]
        self.connect(self.meter.b, *[v.a for v in valves])
        if len(valves) > 1:
            self.connect(*[v.b for v in valves])
        for i, v in enumerate(valves):
            self.expose(f"u{i}", v.cmd)
        self.expose("a", self.meter.a)
        self.expose("b", self.v0.b)
        self.expose("flow", self.meter.q_meas)
        self.__dict__["n"] = len(areas)
        self.__dict__["areas"] = areas


class DigitalValveSystem4(Component):
    """The four DFCUs of one motion, P-A, A-T, P-B, B-T, with port pressure sensors (ch. 7.1).

    Children ``PA``, ``AT``, ``PB``, ``BT`` (each a :class:`DigitalFlowControlUnit`, flow from
    the first letter's port to the second's), sensors ``sP``, ``sA``, ``sB``, ``sT``.
    Lifting opens PA and BT; lowering with the pump-motor too (gravity drives); pressing mode
    PB and AT (thesis ch. 6).

    Law: each edge's flow q_XY = sum_i choked_orifice_flow(p_X, p_Y, A_i*max(y_i, 0) +
    A_leak) over its DFCU's valves (:class:`OnOffValve`, openings y_i following the 0/1
    commands within T_sw), so P.q = q_PA + q_PB, A.q = q_AT - q_PA, B.q = q_BT - q_PB,
    T.q = -q_AT - q_BT (into the component); the sensors read p_P, p_A, p_B, p_T.

    Constructor: n, A1, areas, T_sw, A_leak as DigitalFlowControlUnit (same for all four), or
    ``units={"AT": dict(A1=...), ...}`` to size one unit differently.
    Connectors: P, T, A, B (hydraulic); p_P, p_A, p_B, p_T (outputs, Pa); the valve states are
    the inputs ``name.PA.v{i}.cmd.u`` etc. (ports PA.u0 ...).
    """

    EDGES = (("PA", "P", "A"), ("AT", "A", "T"), ("PB", "P", "B"), ("BT", "B", "T"))

    def __init__(self, name=None, *, n=5, A1=6.5e-7, areas=None, T_sw=0.01, A_leak=1e-12,
                 units=None, **kw):
        super().__init__(name, **kw)
        units = dict(units or {})
        unknown = set(units) - {e for e, _, _ in self.EDGES}
        if unknown:
            raise ModelError(f"DigitalValveSystem4 {name or ''!r}: unknown unit(s) "
                             f"{sorted(unknown)}; they are PA, AT, PB, BT")
        for edge, _, _ in self.EDGES:
            opts = dict(n=n, A1=A1, areas=areas, T_sw=T_sw, A_leak=A_leak)
            opts.update(units.get(edge, {}))
            self.add(edge, DigitalFlowControlUnit(**opts))
        for port in "PABT":
            self.add(f"s{port}", PressureSensor())
        nodes = {k: [getattr(self, f"s{k}").port] for k in "PABT"}
        for edge, up, down in self.EDGES:
            nodes[up].append(getattr(self, edge).a)
            nodes[down].append(getattr(self, edge).b)
        for k, ports in nodes.items():
            self.connect(*ports)
            self.expose(k, ports[0])
            self.expose(f"p_{k}", getattr(self, f"s{k}").p)


# ----------------------------------------------------------------------------- pump-motor
class PumpMotor(Component):
    """Variable-displacement pump-motor with electrical displacement control and leakage.

    Why not :class:`~hydroflex.components.hydraulic.Pump`: the digital machine is commanded in
    displacement fraction (its controller maps the 1260 mA zero-displacement current outside),
    its unit motors at negative displacement when the load is lowered, and the thesis (ch. 9)
    found that its pump model's missing leakage hid the drift of the real boom with valves open
    and the swashplate at zero; this class has leakage on by default and torque/power outputs.

        T * eps' = clip(eps_cmd, eps_min, eps_max) - eps        (swashplate + compensator lag)
        Q = eta_vol * n * V_max * eps * fill(p_in) - C_leak * (b.p - a.p)   (eq. 4.1, leakage)
        fill(p_in) = s^2 (3 - 2 s), s = clip((p_in - p_cav)/(p_fill - p_cav), 0, 1)

    The inlet is a (tank) when pumping, b (supply) when motoring.  fill is the share of the
    displacement that the inlet fills: 1 above ``p_fill`` (the unit's minimum inlet pressure,
    0.8 bar absolute on axial-piston datasheets), falling smoothly to 0 at ``p_cav`` (0.2 bar
    absolute: the oil's dissolved air comes out and the cylinders fill with vapour and air).
    In motoring that is the cavitation limit: the pump-motor cannot take more oil out of the
    supply than the load pushes in, so when gravity cannot supply the commanded flow the
    supply pressure settles near p_fill, the flow saturates and a flow loop drives eps to its
    limit for nothing (thesis ch. 8.2.2).  ``eps_min``, ``eps_max``: the displacement limits
    (an over-centre unit may swing less far into motoring than into pumping)::

        tau_i = (b.p - a.p) * V_max * eps / (2*pi),  tau = tau_i/eta_hm if tau_i > 0 (pumping)
              else tau_i*eta_hm (motoring: the shaft receives less than the ideal torque)

    States: eps [-] displacement fraction.  Connectors: a (tank side), b (supply side),
    eps_cmd (input, -1..1), Q_out (output, m^3/s delivered into b), tau (output, N.m shaft
    torque drawn from the engine, negative when motoring), P_hyd (output, W = (b.p - a.p)*Q).
    """

    a = HydraulicPort(doc="tank (suction) side")
    b = HydraulicPort(doc="supply (delivery) side")
    eps_cmd = RealInput(doc="displacement command -1..1 (negative: motoring)")
    Q_out = RealOutput(doc="flow delivered into b [m^3/s]")
    tau = RealOutput(doc="shaft torque drawn from the engine [N.m]")
    P_hyd = RealOutput(doc="hydraulic power (b.p - a.p)*Q [W]")
    n = Param(2000 / 60, unit="rev/s", min=0, doc="shaft speed (diesel at 2000 rpm)")
    # 30 cm^3 at 2000 rpm = 60 l/min: the work pump of a 4-tonne loader
    V_max = Param(30e-6, unit="m^3/rev", min=0, doc="maximum displacement per revolution")
    # 1: C_leak alone is the volumetric loss (it does not vanish at zero displacement)
    eta_vol = Param(1.0, unit="1", min=0, max=1, doc="volumetric efficiency factor")
    eta_hm = Param(0.9, unit="1", min=0.1, max=1, doc="hydro-mechanical efficiency")
    T = Param(0.05, unit="s", min=1e-4, doc="displacement response time constant")
    # 3 l/min at 200 bar (95 % volumetric efficiency at full displacement); ~0.45 l/min at
    # the 30 bar standby, which the real pump had to make up (thesis fig. 8.17).  Unit
    # "m^3/s.Pa" is m^3/(s.Pa) in the unit grammar of hydroflex.units (no parentheses)
    C_leak = Param(2.5e-12, unit="m^3/s.Pa", min=0, doc="internal leakage coefficient b -> a")
    eps_min = Param(-1.0, unit="1", min=-1, max=0, doc="displacement limit in motoring")
    eps_max = Param(1.0, unit="1", min=0, max=1, doc="displacement limit in pumping")
    p_fill = Param(0.8e5, unit="Pa", min=0, doc="inlet pressure for full filling (absolute)")
    p_cav = Param(0.2e5, unit="Pa", min=0, doc="inlet pressure at which filling stops (absolute)")
    eps = Var(0.0, unit="1", doc="displacement fraction -1..1", nominal=1.0)
    Q = Var(0.0, unit="m^3/s", doc="delivered flow (after leakage)", nominal=1e-4)

    def equations(self):
        dp = self.b.p - self.a.p
        yield self.T * der(self.eps) == clip(self.eps_cmd.u, self.eps_min, self.eps_max) - self.eps
        p_in = ca.if_else(self.eps < 0, self.b.p, self.a.p)             # motoring: from b
        x = clip((p_in - self.p_cav) / (self.p_fill - self.p_cav), 0, 1)
        fill = x * x * (3 - 2 * x)
        yield self.Q == self.eta_vol * self.n * self.V_max * self.eps * fill - self.C_leak * dp
        yield self.a.q == self.Q
        yield self.b.q == -self.Q
        tau_i = dp * self.V_max * self.eps / (2 * math.pi)
        yield self.tau.u == ca.fmax(tau_i, 0) / self.eta_hm + ca.fmin(tau_i, 0) * self.eta_hm
        yield self.Q_out.u == self.Q
        yield self.P_hyd.u == dp * self.Q
