"""A 4/3 directional valve with a selectable centre and first- or second-order spool
(issue 32, part B), beside :class:`~hydroflex.components.ProportionalValve43`, whose metering
edges, overlap and cavitation-choked orifice law it reuses."""
from __future__ import annotations

import math

import casadi as ca

from hydroflex.core import ModelError, Param, Var, der

from .valves import ProportionalValve43, clip

__all__ = ["DirectionalValve43", "CENTRES"]

CENTRES = {"closed": (), "open": ("PT", "AT", "BT"), "tandem": ("PT",), "float": ("AT", "BT")}
"""The centre passages of each centre (edges open with the spool in the middle)."""


class DirectionalValve43(ProportionalValve43):
    """4/3 directional valve with a selectable centre and spool dynamics.

    Spool, ``order=2`` (as ProportionalValve43): x'' = w_n^2*(clip(cmd, -1, 1) - x) -
    2*zeta*w_n*x'; ``order=1``: x' = w_n*(clip(cmd, -1, 1) - x), w_n = 2*pi*f_n (a lag of time
    constant 1/w_n).  Side positions: the metering edges of ProportionalValve43 (overlap x_lap,
    A_PA_max*o+ + A_leak, ...).  Centre passages, open in the middle and closed as the spool
    crosses the overlap::

        o_c = clip(1 - abs(x)/x_lap, 0, 1),  A_centre = A_c_max*o_c

    centre="closed": none (ProportionalValve43); "open": P-T, A-T, B-T (all four ports
    joined); "tandem": P-T (pump unloaded, A and B blocked); "float": A-T, B-T (P blocked, the
    actuator floats).  Each passage: the cavitation-choked orifice law, q_PT positive P -> T,
    q_AcT A -> T, q_BcT B -> T.  Connectors, LS port and outputs as ProportionalValve43.
    Constructor: centre (one of :data:`CENTRES`), order (1 or 2), any parameter.
    """

    A_c_max = Param(2e-5, unit="m^2", min=0, doc="area of each centre passage, spool centred")
    q_PcT = Var(0.0, unit="m^3/s", doc="centre flow P -> T (0 unless open/tandem)", nominal=1e-4)
    q_AcT = Var(0.0, unit="m^3/s", doc="centre flow A -> T (0 unless open/float)", nominal=1e-4)
    q_BcT = Var(0.0, unit="m^3/s", doc="centre flow B -> T (0 unless open/float)", nominal=1e-4)

    def __init__(self, name=None, *, centre="closed", order=2, **kw):
        if centre not in CENTRES:
            raise ModelError(f"DirectionalValve43 {name or ''!r}: centre {centre!r} is not one "
                             f"of {sorted(CENTRES)}")
        if order not in (1, 2):
            raise ModelError(f"DirectionalValve43 {name or ''!r}: order must be 1 or 2 (spool "
                             f"dynamics), got {order!r}")
        super().__init__(name, **kw)
        self.__dict__["centre"] = centre
        self.__dict__["order"] = order

    def centre_opening(self, x):
        """Opening fraction (0..1) of the centre passages at spool position x."""
        return clip(1 - ca.fabs(x) / self.x_lap, 0, 1)

    def equations(self):
        w = 2 * math.pi * self.f_n
        cmd = clip(self.cmd.u, -1, 1)
        o_pos, o_neg = self.openings(self.x)
        pP, pT, pA, pB = self.P.p, self.T.p, self.A.p, self.B.p
        yield der(self.x) == self.v
        if self.order == 2:
            yield der(self.v) == w * w * (cmd - self.x) - 2 * self.zeta * w * self.v
        else:
            yield self.v == w * (cmd - self.x)
        yield self.q_PA == self.metering(pP, pA, self.A_PA_max * o_pos + self.A_leak)
        yield self.q_BT == self.metering(pB, pT, self.A_BT_max * o_pos + self.A_leak)
        yield self.q_PB == self.metering(pP, pB, self.A_PB_max * o_neg + self.A_leak)
        yield self.q_AT == self.metering(pA, pT, self.A_AT_max * o_neg + self.A_leak)
        A_c = self.A_c_max * self.centre_opening(self.x)
        edges = CENTRES[self.centre]
        yield self.q_PcT == (self.metering(pP, pT, A_c) if "PT" in edges else 0)
        yield self.q_AcT == (self.metering(pA, pT, A_c) if "AT" in edges else 0)
        yield self.q_BcT == (self.metering(pB, pT, A_c) if "BT" in edges else 0)
        q_pt, q_at, q_bt = self.q_PcT, self.q_AcT, self.q_BcT
        yield self.P.q == self.q_PA + self.q_PB + q_pt
        yield self.A.q == self.q_AT - self.q_PA + q_at
        yield self.B.q == self.q_BT - self.q_PB + q_bt
        yield self.T.q == -self.q_AT - self.q_BT - q_pt - q_at - q_bt
        s_A = clip(self.x / self.x_ls, 0, 1)
        s_B = clip(-self.x / self.x_ls, 0, 1)
        yield self.p_LS.u == pT + s_A * (pA - pT) + s_B * (pB - pT)
        yield self.x_spool.u == clip(self.x, -1, 1)
