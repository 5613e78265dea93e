"""Load-holding, pressure-control and flow-control valves (issue 32, part B).

The counterparts a mobile-hydraulics engineer knows from Hopsan, Simscape Fluids and
OpenHydraulics: counterbalance (over-centre) valve, pilot-operated check valve, 2-way and
3-way pressure-reducing valves, sequence valve, two-stage (pilot-operated) relief valve,
pressure-compensated 2-way flow-control valve and the load-sensing section's
pre-compensator.  The directional 4/3 valve with a selectable centre is in
:mod:`.directional`.

Sign convention as everywhere in hydroflex: absolute pressures [Pa], a port's flow ``q``
positive *into* the component.  Every flow path is the orifice law of
:class:`~hydroflex.components.hydraulic.Orifice`::

    q = Cd * A_open * sqrt(2/rho) * dp / (dp^2 + dp_t^2)^(1/4),

and every pressure-set opening the C1 cubic step of
:class:`~hydroflex.components.hydraulic.PressureValve`::

    s(p) = 3u^2 - 2u^3,  u = clip((p - p_set)/p_band, 0, 1),   A_open = A*(leak + (1 - leak)*s)

so a valve that *opens* with pressure starts opening at its setting ``p_set`` (cracking) and
is fully open at ``p_set + p_band``; a valve that *closes* with pressure (reducing valve,
compensator) uses 1 - s: it starts closing at ``p_set`` and is closed (leakage) at
``p_set + p_band``.  Pilot ports draw no flow (an ideal pilot line).
"""
from __future__ import annotations

import casadi as ca

from hydroflex.core import Component, Param, Var, der
from hydroflex.smooth import cubic_step, reg_root

from ..control.interfaces import RealInput
from .interfaces import OIL, P_ATM, HydraulicPort, HydraulicTwoPort
from .valves import ProportionalValve43

__all__ = ["orifice_flow", "CounterbalanceValve", "PilotCheckValve", "ReducingValve",
           "ReducingRelievingValve", "SequenceValve", "TwoStageReliefValve",
           "FlowControlValve", "PressureCompensator", "LSSection"]


def orifice_flow(dp, A, Cd, rho, dp_t):
    """Orifice law [m^3/s] at pressure drop dp [Pa] through area A [m^2] (Orifice's law)."""
    return Cd * A * ca.sqrt(2 / rho) * reg_root(dp, dp_t)


class _ValveParams:
    """Mix-in: the orifice-law and step parameters every valve of this module shares."""

    Cd = Param(0.7, unit="1", min=0, doc="discharge coefficient")
    rho = OIL.param("rho")
    dp_t = Param(1e5, unit="Pa", min=1e-3, doc="laminar/turbulent transition pressure")
    leak = Param(1e-6, unit="1", min=0, max=1, doc="opening fraction when closed (leakage)")

    def open_area(self, A, s):
        """Area [m^2] at opening fraction s (0..1): A*(leak + (1 - leak)*s)."""
        return A * (self.leak + (1 - self.leak) * s)

    def law(self, dp, A):
        return orifice_flow(dp, A, self.Cd, self.rho, self.dp_t)


# ----------------------------------------------------------------------------- load holding
class CounterbalanceValve(_ValveParams, HydraulicTwoPort):
    """Counterbalance (over-centre) valve with its check: a = load port (cylinder), b = valve
    port (to the directional valve), pilot = pilot port (the opposite cylinder line).

    Main poppet a -> b (spring chamber vented to b, the usual non-vented valve)::

        p_open = (a.p - b.p) + ratio*max(pilot.p - b.p, 0)
        s_main = cubic_step((p_open - p_set)/p_band)
        q_main = Cd*A*(leak + (1 - leak)*s_main)*sqrt(2/rho)*reg_root(a.p - b.p, dp_t)

    so the valve holds the load until p_load + ratio*p_pilot (both over the valve port)
    reaches the setting p_set (cracking: opening starts), fully open at p_set + p_band (the
    pilot piston only pushes: a pilot below b.p adds nothing).
    Set p_set ~1.3x the highest load-holding pressure; with the pilot the load is lowered at
    a pilot pressure of (p_set - p_load)/ratio.
    Check b -> a (free flow to lift the load), the CheckValve law::

        q_check = Cd*A_check*(leak + (1 - leak)*cubic_step((b.p - a.p - p_check)/p_check_band))
                  *sqrt(2/rho)*reg_root(b.p - a.p, dp_t)

    q = q_main - q_check (a -> b positive); pilot.q = 0.
    Connectors: a (load), b (valve side), pilot (hydraulic, no flow).
    """

    pilot = HydraulicPort(doc="pilot port (no flow)")
    # 20 mm^2: ~40 l/min at 10 bar, the lift flow of a 4-tonne loader
    A = Param(2e-5, unit="m^2", min=0, doc="main poppet area fully open")
    p_set = Param(200e5, unit="Pa", min=0, doc="setting: opening pressure at zero pilot")
    p_band = Param(20e5, unit="Pa", min=1, doc="opening-pressure rise from cracked to full")
    # pilot ratios of mobile counterbalance valves: 3:1 (stable loads) to 10:1
    ratio = Param(4.0, unit="1", min=0, doc="pilot ratio (pilot area / seat area)")
    A_check = Param(2e-5, unit="m^2", min=0, doc="check area fully open")
    p_check = Param(0.5e5, unit="Pa", min=0, doc="check cracking pressure (b over a)")
    p_check_band = Param(1e5, unit="Pa", min=1, doc="check pressure rise to full opening")
    q_main = Var(0.0, unit="m^3/s", doc="main poppet flow a -> b", nominal=1e-4)
    q_check = Var(0.0, unit="m^3/s", doc="check flow b -> a", nominal=1e-4)

    def opening_pressure(self):
        """Pressure [Pa] that opens the main poppet: (a.p - b.p) + ratio*max(pilot.p - b.p, 0)."""
        return self.dp + self.ratio * ca.fmax(self.pilot.p - self.b.p, 0)

    def flow(self):
        s = cubic_step((self.opening_pressure() - self.p_set) / self.p_band)
        s_c = cubic_step((-self.dp - self.p_check) / self.p_check_band)
        yield self.q_main == self.law(self.dp, self.open_area(self.A, s))
        yield self.q_check == self.law(-self.dp, self.open_area(self.A_check, s_c))
        yield self.q == self.q_main - self.q_check
        yield self.pilot.q == 0


class PilotCheckValve(_ValveParams, HydraulicTwoPort):
    """Pilot-operated check valve: free flow a -> b, b -> a only when piloted open.

    One poppet, opened by the pressure over it and by the pilot piston (Simscape's form)::

        p_open = (a.p - b.p) + ratio*max(pilot.p - a.p, 0)
        q = Cd*A*(leak + (1 - leak)*cubic_step((p_open - p_crack)/p_band))
            *sqrt(2/rho)*reg_root(a.p - b.p, dp_t)

    The pilot piston only pushes (max(., 0)).  Unpiloted (pilot.p <= a.p) it is a check valve cracking at p_crack.  To release a load at
    b (b.p > a.p) the pilot must reach a.p + (b.p - a.p + p_crack)/ratio: the pilot ratio is
    pilot-piston area over seat area.  Connectors: a (valve side), b (load), pilot (no flow).
    """

    pilot = HydraulicPort(doc="pilot port (no flow)")
    A = Param(2e-5, unit="m^2", min=0, doc="poppet area fully open")
    p_crack = Param(0.5e5, unit="Pa", min=0, doc="cracking pressure (opening starts)")
    p_band = Param(2e5, unit="Pa", min=1, doc="opening-pressure rise to full opening")
    ratio = Param(3.0, unit="1", min=0, doc="pilot ratio (pilot piston area / seat area)")

    def opening_pressure(self):
        """Pressure [Pa] that opens the poppet: (a.p - b.p) + ratio*max(pilot.p - a.p, 0)."""
        return self.dp + self.ratio * ca.fmax(self.pilot.p - self.a.p, 0)

    def flow(self):
        s = cubic_step((self.opening_pressure() - self.p_crack) / self.p_band)
        yield self.q == self.law(self.dp, self.open_area(self.A, s))
        yield self.pilot.q == 0


# ----------------------------------------------------------------------------- pressure control
class ReducingValve(_ValveParams, HydraulicTwoPort):
    """2-way pressure-reducing valve, a = inlet, b = reduced outlet; normally open, the spring
    chamber drained to p_drain (tank, absolute)::

        s = 1 - cubic_step((b.p - p_drain - p_set)/p_band)
        q = Cd*A*(leak + (1 - leak)*s)*sqrt(2/rho)*reg_root(a.p - b.p, dp_t)

    The setting p_set [Pa, over the drain] is where closing starts; closed (leakage) at
    p_set + p_band, so a regulated outlet lies between p_set and p_set + p_band
    over p_drain.  A 2-way valve cannot lower an outlet pushed above that: see
    :class:`ReducingRelievingValve`.  Connectors: a, b.
    """

    A = Param(1e-5, unit="m^2", min=0, doc="area fully open")
    p_set = Param(30e5, unit="Pa", min=0, doc="setting (outlet over drain where closing starts)")
    p_band = Param(2e5, unit="Pa", min=1, doc="pressure rise from closing start to closed")
    p_drain = Param(P_ATM, unit="Pa", min=0, doc="spring-chamber (drain) pressure, absolute")

    def reducing_opening(self):
        return 1 - cubic_step((self.b.p - self.p_drain - self.p_set) / self.p_band)

    def flow(self):
        yield self.q == self.law(self.dp, self.open_area(self.A, self.reducing_opening()))


class ReducingRelievingValve(ReducingValve):
    """3-way pressure-reducing/relieving valve: a = inlet (P), b = reduced outlet (A),
    t = tank (T, also the spring chamber's drain)::

        s_PA = 1 - cubic_step((b.p - t.p - p_set)/p_band)
        s_AT = cubic_step((b.p - t.p - p_set - p_band - p_lap)/p_band)
        q (a -> b) = law(a.p - b.p, A*(leak + (1 - leak)*s_PA))
        q_relief (b -> t) = law(b.p - t.p, A_relief*(leak + (1 - leak)*s_AT))
        b.q = -q + q_relief,  t.q = -q_relief

    The relieving edge starts to open p_lap above the point where P-A has closed, so an outlet
    pushed above p_set + p_band + p_lap (over t) is let down to tank.  Connectors: a, b, t.
    """

    t = HydraulicPort(doc="tank port (relief and drain)")
    A_relief = Param(1e-5, unit="m^2", min=0, doc="relieving edge area fully open")
    p_lap = Param(0.0, unit="Pa", min=0, doc="dead band between P-A closed and A-T opening")
    q_relief = Var(0.0, unit="m^3/s", doc="relieving flow b -> t", nominal=1e-4)

    def equations(self):
        pb_g = self.b.p - self.t.p
        s_pa = 1 - cubic_step((pb_g - self.p_set) / self.p_band)
        s_at = cubic_step((pb_g - self.p_set - self.p_band - self.p_lap) / self.p_band)
        yield self.dp == self.a.p - self.b.p
        yield self.a.q == self.q
        yield self.q == self.law(self.dp, self.open_area(self.A, s_pa))
        yield self.q_relief == self.law(pb_g, self.open_area(self.A_relief, s_at))
        yield self.b.q == -self.q + self.q_relief
        yield self.t.q == -self.q_relief


class SequenceValve(_ValveParams, HydraulicTwoPort):
    """Sequence valve, a = primary (inlet), b = secondary: internally piloted from a, the
    spring chamber drained externally to p_drain, so the secondary's pressure does not shift
    the setting (what sets it apart from a relief valve)::

        s = cubic_step((a.p - p_drain - p_set)/p_band)
        q = Cd*A*(leak + (1 - leak)*s)*sqrt(2/rho)*reg_root(a.p - b.p, dp_t)

    p_set [Pa, over the drain]: where opening starts (cracking); full at p_set + p_band.
    Connectors: a, b.
    """

    A = Param(2e-5, unit="m^2", min=0, doc="area fully open")
    p_set = Param(50e5, unit="Pa", min=0, doc="setting (primary over drain where opening starts)")
    p_band = Param(5e5, unit="Pa", min=1, doc="pressure rise from cracked to fully open")
    p_drain = Param(P_ATM, unit="Pa", min=0, doc="spring-chamber (drain) pressure, absolute")

    def flow(self):
        s = cubic_step((self.a.p - self.p_drain - self.p_set) / self.p_band)
        yield self.q == self.law(self.dp, self.open_area(self.A, s))


class TwoStageReliefValve(_ValveParams, HydraulicTwoPort):
    """Two-stage (pilot-operated) relief valve a -> b with a main-spool state.

    The pilot stage (a small direct relief of area A_pilot) opens with a.p - b.p over its
    setting p_set; the pilot flow's pressure drop over the main spool's orifice lifts the
    main spool, which follows the pilot's opening with the time constant tau::

        s_p = cubic_step((a.p - b.p - p_set)/p_band)                   (pilot opening)
        tau * x' = s_p - x                                              (main spool, 0..1)
        q = law(a.p - b.p, A*(leak + (1 - leak)*clip(x, 0, 1)))
            + law(a.p - b.p, A_pilot*(leak + (1 - leak)*s_p))

    p_set: setting (opening starts); p_band: the override to full opening (a pilot stage's
    is small: the flat characteristic of a two-stage valve).  A pressure step above p_set
    therefore overshoots for ~tau before the main spool has opened: the valve's dynamics.
    States: x [-] main-spool opening.  Connectors: a (pressure side), b (tank).
    """

    A = Param(1e-4, unit="m^2", min=0, doc="main-stage area fully open")
    A_pilot = Param(1e-6, unit="m^2", min=0, doc="pilot-stage area fully open")
    p_set = Param(200e5, unit="Pa", min=0, doc="setting (opening starts)")
    p_band = Param(5e5, unit="Pa", min=1, doc="pressure rise from cracked to fully open")
    # main spools of 10-30 l/min pilot reliefs open in 5-20 ms
    tau = Param(0.01, unit="s", min=1e-5, doc="main-spool time constant")
    x = Var(0.0, unit="1", doc="main-spool opening 0..1", nominal=1.0)

    def flow(self):
        s_p = cubic_step((self.dp - self.p_set) / self.p_band)
        yield self.tau * der(self.x) == s_p - self.x
        x = ca.fmin(ca.fmax(self.x, 0), 1)
        yield self.q == self.law(self.dp, self.open_area(self.A, x)) \
            + self.law(self.dp, self.open_area(self.A_pilot, s_p))


# ----------------------------------------------------------------------------- flow control
class FlowControlValve(_ValveParams, HydraulicTwoPort):
    """Pressure-compensated 2-way flow-control valve a -> b: a compensator spool (normally
    open) in series before a metering orifice of area A_m, holding the metering dp at dp_c::

        q = law(a.p - p_m, A_c*(leak + (1 - leak)*(1 - cubic_step((dp_m - dp_c)/p_band))))
          = law(dp_m, A_m),  dp_m = p_m - b.p   (p_m: the pressure between the two)

    Above the minimum drop (about dp_c plus the open compensator's own drop) the flow is
    held at Cd*A_m*sqrt(2*dp_m/rho) with dp_m between dp_c and dp_c + p_band, whatever the
    inlet pressure: q_set ~ Cd*A_m*sqrt(2*dp_c/rho).  Below it, two orifices in series.
    Flow b -> a passes both (uncompensated).  Connectors: a, b.
    """

    A_m = Param(1e-5, unit="m^2", min=0, doc="metering orifice area")
    A_c = Param(4e-5, unit="m^2", min=0, doc="compensator area fully open")
    dp_c = Param(10e5, unit="Pa", min=0, doc="compensator setting (metering dp held)")
    p_band = Param(1e5, unit="Pa", min=1, doc="metering dp rise from closing start to closed")
    # the unknown is the metering drop, not p_m: its start (the setting's default) is a
    # guess near the regulating point whatever the circuit's pressure level
    dp_m = Var(10e5, unit="Pa", doc="metering-orifice drop p_m - b.p", nominal=1e6)

    def flow(self):
        s = 1 - cubic_step((self.dp_m - self.dp_c) / self.p_band)
        yield self.q == self.law(self.dp - self.dp_m, self.open_area(self.A_c, s))
        yield self.q == self.law(self.dp_m, self.A_m)


class PressureCompensator(_ValveParams, HydraulicTwoPort):
    """Load-sensing pre-compensator (individual pressure compensator before a section's
    metering edge), a = from the pump, b = to the directional valve's P port; p_LS = the
    section's load pressure (the valve's LS output)::

        s = 1 - cubic_step((b.p - p_LS - dp_c)/p_band)
        q = Cd*A*(leak + (1 - leak)*s)*sqrt(2/rho)*reg_root(a.p - b.p, dp_t)

    It holds the drop over the metering edge (b.p - p_LS) at dp_c..dp_c + p_band, so the
    section's flow is set by its spool alone -- while the pump supplies p_LS + dp_c.  When
    the pump saturates, its pressure falls toward the highest load: that section's
    compensator opens fully and its metering dp (and flow) falls first, the lighter sections
    keep theirs (pre-compensated LS; flow sharing needs post-compensators).  The pump's LS
    margin must exceed dp_c.  Connectors: a, b (hydraulic), p_LS (input, Pa).
    """

    p_LS = RealInput(doc="load pressure of the section [Pa]")
    A = Param(4e-5, unit="m^2", min=0, doc="compensator area fully open")
    # mobile LS sections' compensators: 6-10 bar below a 15-25 bar pump margin
    dp_c = Param(10e5, unit="Pa", min=0, doc="setting: metering-edge dp held")
    p_band = Param(1e5, unit="Pa", min=1, doc="dp rise from closing start to closed")

    def flow(self):
        s = 1 - cubic_step((self.b.p - self.p_LS.u - self.dp_c) / self.p_band)
        yield self.q == self.law(self.dp, self.open_area(self.A, s))


class LSSection(Component):
    """Pre-compensated load-sensing directional section: a :class:`PressureCompensator`
    (child ``comp``) feeding a :class:`~hydroflex.components.ProportionalValve43` (child
    ``spool``), the spool's LS output closing the compensator's loop.  The section's flow
    P -> A is Cd*A_PA*o(x)*sqrt(2*dp_m/rho) with dp_m ~ dp_c while the pump keeps ahead.

    Constructor: comp (dict of compensator parameters), any ProportionalValve43 parameter.
    Connectors: P, T, A, B (hydraulic), cmd (input -1..1), p_LS (output, Pa: to the pump's
    MaxSelect).
    """

    def __init__(self, name=None, *, comp=None, **valve):
        super().__init__(name)
        self.add(comp=PressureCompensator(**(comp or {})), spool=ProportionalValve43(**valve))
        self.connect(self.comp.b, self.spool.P)
        self.connect(self.spool.p_LS, self.comp.p_LS)
        self.expose("P", self.comp.a)
        for port in ("T", "A", "B", "cmd", "p_LS"):
            self.expose(port, getattr(self.spool, port))
