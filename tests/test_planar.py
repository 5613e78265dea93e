"""Planar multibody: closed kinematic loops against independent minimal-coordinate solutions."""
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hydroflex as hf
from hydroflex.components import planar as pl

G = 9.81


def _fourbar_kinematics(th, a, b, c, d, m=np):
    """Closed-form four-bar: crank angle -> CoM positions and angles of crank, coupler, rocker
    (``m`` = numpy or casadi, so the same formula is differentiated exactly)."""
    Bx, By = a * m.cos(th), a * m.sin(th)
    dx, dy = d - Bx, -By
    L = m.sqrt(dx * dx + dy * dy)
    A = (b * b - c * c + L * L) / (2 * L)
    h = m.sqrt(b * b - A * A)
    Cx, Cy = Bx + A * dx / L - h * dy / L, By + A * dy / L + h * dx / L
    atan2 = np.arctan2 if m is np else ca.atan2
    return [[Bx / 2, By / 2, th], [(Bx + Cx) / 2, (By + Cy) / 2, atan2(Cy - By, Cx - Bx)],
            [(d + Cx) / 2, Cy / 2, atan2(Cy, Cx - d)]]


def _minimal_coordinate_solution(kin, masses, inertias, generalized_damping, th0, t_eval):
    """Lagrange's equation in the one coordinate q of a closed-form kinematic map kin(q):
    M(q) q'' + C(q) q'^2 + V'(q) + D(q) q' = 0 with M = sum m |J|^2 + I J_phi^2,
    C = sum m J.J' + I J_phi J_phi' (J = d pos/dq, exact by CasADi AD), V = sum m g y."""
    q = ca.SX.sym("q")
    P = ca.vertcat(*[ca.vertcat(*row) for row in kin(q)])
    J = ca.jacobian(P, q)
    Jp = ca.jacobian(J, q)
    w = ca.vertcat(*[ca.vertcat(mm, mm, I) for mm, I in zip(masses, inertias)])
    M = ca.sum1(w * J * J)
    C = ca.sum1(w * J * Jp)
    Vp = sum(mm * G * J[3 * i + 1] for i, mm in enumerate(masses))
    qd = ca.SX.sym("qd")
    acc = ca.Function("acc", [q, qd], [-(C * qd ** 2 + Vp + generalized_damping(J) * qd) / M])
    rhs = lambda t, y: [y[1], float(acc(y[0], y[1]))]
    sol = solve_ivp(rhs, (t_eval[0], t_eval[-1]), [th0, 0.0], t_eval=t_eval, method="DOP853",
                    rtol=1e-11, atol=1e-11)
    return sol.y[0]


def _connect_chain(s, *pairs):
    for a, b in pairs:
        s.connect(a, b)


def test_four_bar_linkage_closes_and_matches_minimal_coordinates():
    a, b, c, d, th0 = 0.3, 1.0, 0.8, 0.9, 1.0
    masses, damping = (2.0, 3.0, 2.5), 0.05
    P = np.array(_fourbar_kinematics(th0, a, b, c, d))
    s = hf.System("fourbar")
    s.add(g2=pl.Fixed(), g4=pl.Fixed(x0=d), j2=pl.Revolute(c=damping), j3=pl.Revolute(),
          j4=pl.Revolute(), j5=pl.Revolute(),
          crank=pl.Bar(m=masses[0], L=a, start={"phi": th0}),
          coupler=pl.Bar(m=masses[1], L=b, guess=dict(zip("xy", P[1][:2]), phi=P[1][2])),
          rocker=pl.Bar(m=masses[2], L=c, guess=dict(zip("xy", P[2][:2]), phi=P[2][2])))
    s.crank.set_start(fixed=False, x=P[0][0], y=P[0][1])
    _connect_chain(s, (s.g2.frame, s.j2.frame_a), (s.j2.frame_b, s.crank.frame_a),
                   (s.crank.frame_b, s.j3.frame_a), (s.j3.frame_b, s.coupler.frame_a),
                   (s.coupler.frame_b, s.j4.frame_a), (s.j4.frame_b, s.rocker.frame_b),
                   (s.rocker.frame_a, s.j5.frame_b), (s.j5.frame_a, s.g4.frame))
    model = hf.compile_model(s)
    assert len(model.states) == 2                 # one degree of freedom
    ds = hf.simulate(s, t_end=10.0, dt=1e-2, rtol=1e-10, atol=1e-10)
    # loop closure from the bodies' own coordinates (not from the joints' shared frames)
    end = lambda body, sgn, L: (ds[f"{body}.x"] + sgn * L / 2 * np.cos(ds[f"{body}.phi"]),
                                ds[f"{body}.y"] + sgn * L / 2 * np.sin(ds[f"{body}.phi"]))
    cx, cy = end("coupler", 1, b)
    rx, ry = end("rocker", 1, c)
    assert float(np.max(np.hypot(cx - rx, cy - ry))) < 1e-8
    gx, gy = end("rocker", -1, c)
    assert float(np.max(np.hypot(gx - d, gy))) < 1e-8
    inertias = [m * L ** 2 / 12 for m, L in zip(masses, (a, b, c))]
    ref = _minimal_coordinate_solution(lambda q: _fourbar_kinematics(q, a, b, c, d, ca), masses,
                                       inertias, lambda J: damping, th0, ds.time.values)
    assert np.max(np.abs(ds["crank.phi"].values - ref)) < 1e-5
    assert np.ptp(ref) > 1.0                      # it really moved


def test_slider_crank_closes_and_matches_minimal_coordinates():
    a, b, th0 = 0.2, 0.7, 2.0
    masses = (1.5, 2.0, 4.0)                      # crank, rod, slider

    def kin(th, m=np):
        Bx, By = a * m.cos(th), a * m.sin(th)
        xs = Bx + m.sqrt(b * b - By * By)
        atan2 = np.arctan2 if m is np else ca.atan2
        return [[Bx / 2, By / 2, th], [(Bx + xs) / 2, By / 2, atan2(-By, xs - Bx)],
                [xs, 0.0 * th, 0.0 * th]]
    P = np.array(kin(th0))
    s = hf.System("slider_crank")
    s.add(ground=pl.Fixed(), j1=pl.Revolute(), crank=pl.Bar(m=masses[0], L=a, start={"phi": th0}),
          j2=pl.Revolute(), rod=pl.Bar(m=masses[1], L=b, guess=dict(zip("xy", P[1][:2]), phi=P[1][2])),
          j3=pl.Revolute(), slider=pl.Body(m=masses[2], I=0.01, guess={"x": P[2][0]}),
          rail=pl.Prismatic(ex=1.0, ey=0.0, c=2.0, guess={"s": P[2][0]}))
    s.crank.set_start(fixed=False, x=P[0][0], y=P[0][1])
    _connect_chain(s, (s.ground.frame, s.j1.frame_a), (s.j1.frame_b, s.crank.frame_a),
                   (s.crank.frame_b, s.j2.frame_a), (s.j2.frame_b, s.rod.frame_a),
                   (s.rod.frame_b, s.j3.frame_a), (s.j3.frame_b, s.slider.frame),
                   (s.ground.frame, s.rail.frame_a), (s.rail.frame_b, s.slider.frame))
    ds = hf.simulate(s, t_end=10.0, dt=1e-2, rtol=1e-10, atol=1e-10)
    rod_end_x = ds["rod.x"] + b / 2 * np.cos(ds["rod.phi"])
    rod_end_y = ds["rod.y"] + b / 2 * np.sin(ds["rod.phi"])
    assert float(np.max(np.hypot(rod_end_x - ds["slider.x"], rod_end_y - ds["slider.y"]))) < 1e-8
    assert float(np.max(np.abs(ds["slider.y"]))) < 1e-8
    # the rail's damper (c = 2) acts on the slider's x: generalized damping c * (dx_s/dq)^2
    inertias = [masses[0] * a * a / 12, masses[1] * b * b / 12, 0.01]
    ref = _minimal_coordinate_solution(lambda q: kin(q, ca), masses, inertias,
                                       lambda J: 2.0 * J[6] ** 2, th0, ds.time.values)
    assert np.max(np.abs(ds["crank.phi"].values - ref)) < 1e-5
    assert np.ptp(ref) > 1.0


def test_pendulum_on_revolute_spring_frequency_and_line_force():
    """A bar hanging on a revolute spring-damper: small-oscillation frequency
    sqrt((k + m g L/2) / (I + m L^2/4)); and a LineForce with a spring reproduces a
    translational spring acting between two frames."""
    from hydroflex.components import Spring
    m, L, k = 2.0, 0.5, 40.0
    s = hf.System("pendulum")
    s.add(g=pl.Fixed(phi0=-np.pi / 2), j=pl.Revolute(k=k),
          bar=pl.Bar(m=m, L=L, guess={"x": 0.0, "y": -L / 2, "phi": -np.pi / 2}))
    s.j.set_start(phi_rel=0.05)
    s.connect(s.g.frame, s.j.frame_a)
    s.connect(s.j.frame_b, s.bar.frame_a)
    ds = hf.simulate(s, t_end=5.0, dt=1e-3, rtol=1e-10, atol=1e-10)
    y = ds["j.phi_rel"].values
    idx = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    f = (len(idx) - 1) / (ds.time.values[idx[-1]] - ds.time.values[idx[0]])
    w = np.sqrt((k + m * G * L / 2) / (m * L * L / 12 + m * L * L / 4))
    assert f == pytest.approx(w / (2 * np.pi), rel=2e-3)
    # line force: a point mass hanging 1 m below a fixed point on a spring along the line
    s = hf.System("line")
    s.add(top=pl.Fixed(y0=1.0), lf=pl.LineForce(), spring=Spring(c=1e4, s_rel0=1.0),
          mass=pl.PointMass(m=5.0, guess={"y": -0.2}), guide=pl.Prismatic(ex=0.0, ey=1.0),
          ground=pl.Fixed())
    s.connect(s.top.frame, s.lf.frame_a)
    s.connect(s.lf.frame_b, s.mass.frame, s.guide.frame_b)
    s.connect(s.ground.frame, s.guide.frame_a)
    s.connect(s.lf.flange_a, s.spring.flange_a)
    s.connect(s.lf.flange_b, s.spring.flange_b)
    ds = hf.simulate(s, t_end=0.1, dt=1e-3, init="steady")
    assert float(ds["mass.y"][0]) == pytest.approx(1.0 - 1.0 - 5.0 * G / 1e4, abs=1e-10)
    assert float(ds["spring.f"][0]) == pytest.approx(5.0 * G, rel=1e-9)   # tension
    # the line passes the weight to the support above it (and nothing to the guide)
    assert float(ds["top.frame.fy"][0]) == pytest.approx(-5.0 * G, rel=1e-9)
    assert abs(float(ds["ground.frame.fy"][0])) < 1e-9


def test_tyre_is_a_spring_damper_under_its_wheel_mass():
    """A Tyre standing on the ground with nothing on its hub: a vertical mass-spring-damper,
    m y'' = -k (s - r) - c s' - m g.  Static deflection -m g/k (negative: compressed, as the
    thesis plots it); from 5 mm above it the free response is the damped oscillator
    d(t) = d_s + 5 mm exp(-zeta w t) (cos w_d t + zeta w/w_d sin w_d t)."""
    from hydroflex.components import Tyre
    k, c, m, r = 1.5e6, 2e3, 100.0, 0.5
    s = hf.System("wheel")
    s.add(ground=pl.Fixed(), tyre=Tyre(k=k, c=c, m=m, r=r, guess_deflection=-m * G / k))
    s.connect(s.ground.frame, s.tyre.frame_a)
    d_s = -m * G / k
    eq = hf.simulate(s, t_end=0.01, dt=1e-3, init="steady")
    assert float(eq["tyre.deflection"][0]) == pytest.approx(d_s, rel=1e-9)
    ds = hf.simulate(s, t_end=0.2, dt=1e-4, rtol=1e-10, atol=1e-10,
                     start={"tyre.spring.s": r + d_s + 5e-3, "tyre.spring.v": 0.0})
    w = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = w * math.sqrt(1 - zeta ** 2)
    t = ds.time.values
    ref = d_s + 5e-3 * np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta * w / wd * np.sin(wd * t))
    # measured 1.3e-10 m on x86-64 (rtol 1e-10); 1e-8 m bound (x75), 2e-6 of the amplitude
    np.testing.assert_allclose(ds["tyre.deflection"], ref, rtol=0, atol=1e-8)


def test_bead_on_a_spinning_rod_conserves_angular_momentum_and_stays_on_the_axis():
    """A free rod (inertia I about its pivot, a Body on a Revolute to the ground) carries a bead
    (point mass m) on a frictionless Prismatic along the axis (0.6, 0.8) of the rod's frame,
    no gravity.  The bead flies outward; no external torque and no friction, so the angular
    momentum about the pivot L = I w + m (x vy - y vx) and the kinetic energy stay constant,
    and the bead stays on the rotated axis, (x, y) = s R(phi) (0.6, 0.8)."""
    I, m, ex, ey = 0.05, 0.2, 0.6, 0.8
    s = hf.System("bead")
    s.add(ground=pl.Fixed(), pivot=pl.Revolute(start={"phi_rel": 0.3, "w_rel": 2.0}),
          rod=pl.Body(m=1.0, I=I, g_y=0.0), slide=pl.Prismatic(ex=ex, ey=ey,
                                                               start={"s": 0.1, "v": 0.0}),
          bead=pl.PointMass(m=m, g_y=0.0))
    _connect_chain(s, (s.ground.frame, s.pivot.frame_a), (s.pivot.frame_b, s.rod.frame),
                   (s.rod.frame, s.slide.frame_a), (s.slide.frame_b, s.bead.frame))
    ds = hf.simulate(s, t_end=1.0, dt=1e-3, rtol=1e-10, atol=1e-10)
    phi, w, r = ds["rod.phi"].values, ds["rod.w"].values, ds["slide.s"].values
    x, y, vx, vy = (ds[f"bead.{n}"].values for n in ("x", "y", "vx", "vy"))
    assert r[-1] > 3 * r[0] and np.ptp(phi) > 0.5       # it flew out and the rod turned
    np.testing.assert_allclose(x, r * (np.cos(phi) * ex - np.sin(phi) * ey), atol=1e-9)
    np.testing.assert_allclose(y, r * (np.sin(phi) * ex + np.cos(phi) * ey), atol=1e-9)
    L = I * w + m * (x * vy - y * vx)
    E = 0.5 * I * w ** 2 + 0.5 * m * (vx ** 2 + vy ** 2)
    # measured 5e-9 and 1e-8 relative (rtol 1e-10); x20 and x10
    np.testing.assert_allclose(L, L[0], rtol=1e-7)
    np.testing.assert_allclose(E, E[0], rtol=1e-7)


def test_line_force_spring_between_two_free_masses_oscillates_at_the_reduced_mass_frequency():
    """Two bodies (1 and 2 kg, no gravity) joined by a translational spring acting along
    the line between them (LineForce): from rest, 0.2 m stretched along (0.6, 0.8), the
    distance is 1 + 0.2 cos(w t) with w = sqrt(c/mu), mu = m1 m2/(m1 + m2), and the momentum
    stays 0 in x and y (equal and opposite forces on the two frames)."""
    from hydroflex.components import Spring
    m1, m2, c = 1.0, 2.0, 100.0
    s = hf.System("pair")
    rest = {"vx": 0.0, "vy": 0.0, "phi": 0.0, "w": 0.0}
    s.add(p1=pl.Body(m=m1, g_y=0.0, start={"x": 0.0, "y": 0.0, **rest}),
          p2=pl.Body(m=m2, g_y=0.0, start={"x": 0.72, "y": 0.96, **rest}),
          line=pl.LineForce(), spring=Spring(c=c, s_rel0=1.0))
    _connect_chain(s, (s.p1.frame, s.line.frame_a), (s.p2.frame, s.line.frame_b),
                   (s.line.flange_a, s.spring.flange_a), (s.line.flange_b, s.spring.flange_b))
    ds = hf.simulate(s, t_end=2.0, dt=1e-3, rtol=1e-10, atol=1e-10)
    t = ds.time.values
    w = math.sqrt(c * (m1 + m2) / (m1 * m2))
    # measured 1.9e-8 m (rtol 1e-10); x16
    np.testing.assert_allclose(ds["line.length"], 1 + 0.2 * np.cos(w * t), atol=3e-7)
    for axis in ("x", "y"):
        p = m1 * ds[f"p1.v{axis}"].values + m2 * ds[f"p2.v{axis}"].values
        assert np.max(np.abs(p)) < 1e-9 * m2 * 0.2 * w, axis     # measured 1e-15: rounding
