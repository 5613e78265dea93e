"""Linearisation against analytic state-space models and against finite differences of an
independent (scipy) formulation of a DAE."""
import numpy as np
import pytest
from scipy.optimize import brentq

import hydroflex as hf
from hydroflex.components import (P_ATM, Cylinder, Fixed, Force, Mass, Orifice, PressureSource,
                                  SpringDamper, Volume)
from hydroflex.linearize import frequency_response, linearize, modes, operating_point


def _ordered(ss, names):
    """A, B, C restricted/permuted to the given state order."""
    idx = [ss.states.index(n) for n in names]
    return ss.A[np.ix_(idx, idx)], ss.B[idx, :], ss.C[:, idx]


def test_mass_spring_damper_matrices_modes_and_frequency_response():
    m, k, d = 2.0, 800.0, 4.0
    s = hf.System("msd")
    s.add(ground=Fixed(), sd=SpringDamper(c=k, d=d), mass=Mass(m=m), push=Force())
    s.connect(s.ground.flange, s.sd.flange_a)
    s.connect(s.sd.flange_b, s.mass.flange, s.push.flange)
    s.output("s", s.mass.s, "m", "position")
    ss = linearize(s, x0=[0.0, 0.0])
    A, B, C = _ordered(ss, ["sd.s_rel", "mass.v"])         # s_rel = mass.s: ground at 0
    np.testing.assert_allclose(A, [[0, 1], [-k / m, -d / m]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(B, [[0], [1 / m]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(C, [[1, 0]], atol=1e-12)
    assert ss.inputs == ["push.f.u"] and ss.outputs == ["s"] and ss.output_units == ["m"]
    md = modes(ss)
    assert md.frequency[0] == pytest.approx(np.sqrt(k / m) / (2 * np.pi), rel=1e-12)
    assert md.damping[0] == pytest.approx(d / (2 * np.sqrt(k * m)), rel=1e-12)
    assert len(md.frequency) == 1                       # one complex pair, one mode
    assert md.participation[:, 0].sum() == pytest.approx(1.0)
    f = np.array([0.1, 1.0, np.sqrt(k / m) / (2 * np.pi), 50.0])
    fr = frequency_response(ss, "push.f.u", "s", f)
    w = 2j * np.pi * f
    np.testing.assert_allclose(fr.H, 1 / (m * w * w + d * w + k), rtol=1e-10)
    assert fr.phase[2] == pytest.approx(-90.0, abs=1e-8)
    # the operating point by hydroflex's initialisation: a constant push deflects the spring
    x0, _ = operating_point(s, u0={"push.f.u": 40.0})
    assert x0[ss.states.index("sd.s_rel")] == pytest.approx(40.0 / k, rel=1e-9)


def test_hydraulic_chamber_mass_frequency_is_sqrt_B_A2_over_V_m():
    """A mass on a closed oil column: w^2 = B*A^2/(V*m) (stiff oil, no hose, no air)."""
    A, m, B, x = 2e-3, 500.0, 1.6e9, 0.2
    s = hf.System("column")
    s.add(ground=Fixed(), load=Mass(m=m, g_s=-9.81),
          cyl=Cylinder(A_a=A, A_b=0.0, V0_a=1e-4, B_o=B, B_h=1e15, alpha_air=1e-12, Fs=0.0,
                       Fc=0.0, kv=0.0, start={"x": x}, guess={"p_a": 30e5}))
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.load.flange)
    model = hf.compile_model(s)
    x0, z0 = operating_point(model, fix={"cyl.x": x})
    ss = linearize(model, x0, z0)
    p_a = x0[ss.states.index("cyl.p_a")]
    assert p_a - P_ATM == pytest.approx(m * 9.81 / A, rel=1e-9)      # holds the load
    V = A * x + 1e-4
    md = modes(ss)
    osc = md.frequency[md.damping < 0.5]
    assert osc[0] == pytest.approx(np.sqrt(B * A * A / (V * m)) / (2 * np.pi), rel=1e-6)
    i, j = ss.states.index("cyl.p_a"), [ss.states.index(n) for n in ss.states
                                        if n.endswith(".v")][0]
    assert ss.A[i, j] == pytest.approx(-B * A / V, rel=1e-6)            # dp/dt = -B/V*A*v


def test_dae_linearisation_matches_finite_differences_of_an_independent_model():
    """Two orifices in series (an implicit middle-node pressure, kept as z): A and B from the
    implicit function theorem equal central differences of the scipy/brentq right-hand side."""
    s = hf.System("series")
    s.add(src=PressureSource(p=100e5), o1=Orifice(A=1e-6), o2=Orifice(A=2e-6),
          vol=Volume(V=1e-4, B_o=1e9, B_h=1e12, alpha_air=1e-12, start={"p": 10e5}))
    s.connect(s.src.port, s.o1.a)
    s.connect(s.o1.b, s.o2.a)
    s.connect(s.o2.b, s.vol.port)
    model = hf.compile_model(s)
    assert model.z.numel() >= 1
    k = 0.7 * np.sqrt(2 / 850)
    q = lambda A, dp: k * A * dp / (dp * dp + 1e10) ** 0.25

    def rhs(p, A2=2e-6):
        pm = brentq(lambda pm: q(1e-6, 100e5 - pm) - q(A2, pm - p), p, 100e5, xtol=1e-9)
        return 1e9 / 1e-4 * q(A2, pm - p)
    for p0 in (10e5, 60e5):
        ss = linearize(model, x0=[p0], params={"vol.B_h": 1e12})
        h = 1e2
        assert ss.A[0, 0] == pytest.approx((rhs(p0 + h) - rhs(p0 - h)) / (2 * h), rel=1e-5)
        assert ss.A[0, 0] < 0
    # the algebraic variable also enters the outputs (C through dz/dx)
    ss = linearize(model, x0=[10e5], outputs=["o2.q"])
    pm = lambda p: brentq(lambda pm: q(1e-6, 100e5 - pm) - q(2e-6, pm - p), p, 100e5, xtol=1e-9)
    dq = lambda p: q(2e-6, pm(p) - p)
    assert ss.C[0, 0] == pytest.approx((dq(10e5 + 100) - dq(10e5 - 100)) / 200, rel=1e-5)
