"""The GBE flexible beam (thesis ch. 3) against Euler-Bernoulli: first natural frequency of a
cantilever with a tip mass (linearised and from a simulated free vibration, the reference from
the transcendental frequency equation solved by brentq), its convergence with n with and without
the correction, and the static tip deflection P*L^3/(3*EI)."""
import math

import numpy as np
import pytest

import hydroflex as hf
from hydroflex.components import planar as pl
from hydroflex.components.beam import (C_THESIS, COMPILE_OPTIONS, CORRECTION, EI_THESIS, K_THESIS,
                                       GBEBeam, cantilever_frequency)
from hydroflex.linearize import linearize, modes, operating_point

L, M, MT = 1.5, 50.0, 100.0
F_EB = cantilever_frequency(EI_THESIS, M / L, L, MT)


def cantilever(n, g=0.0, tip_g=0.0, phi0=0.0, **kw):
    """A GBEBeam clamped at a Fixed at angle phi0 with a point mass MT at its tip."""
    s = hf.System(f"cantilever{n}")
    c, si = math.cos(phi0), math.sin(phi0)
    s.add(ground=pl.Fixed(phi0=phi0),
          beam=GBEBeam(n=n, L=L, M=M, g=(0.0, -g), phi0=phi0,
                       curvature_correction=True, **kw),
          tip=pl.PointMass(m=MT, g_y=-tip_g, guess={"x": L * c, "y": L * si}))
    s.connect(s.ground.frame, s.beam.frame_a)
    s.connect(s.beam.frame_b, s.tip.frame)
    return s, hf.compile_model(s, **COMPILE_OPTIONS)


def first_mode(model, params):
    x0, z0 = operating_point(model, params, mode="start")
    md = modes(linearize(model, x0, z0, params=params))
    return md.frequency[0], md.damping[0]


def test_thesis_values_and_parameters():
    beam = GBEBeam()
    assert beam._decls["k"].value == pytest.approx(320990 * 180 / math.pi)      # N.m/rad
    assert beam._decls["c"].value == pytest.approx(283.28 * 180 / math.pi)      # N.m.s/rad
    assert K_THESIS * 0.15 == pytest.approx(EI_THESIS)
    beam = GBEBeam(n=20, EI=2e6, xi=0.05, w_ref=100.0)
    assert beam._decls["k"].value == pytest.approx(2e6 / 0.075)
    assert beam._decls["c"].value == pytest.approx(2 * 0.05 * 2e6 / 0.075 / 100.0)
    assert GBEBeam(n=5)._decls["c"].value / GBEBeam(n=5)._decls["k"].value == \
        pytest.approx(C_THESIS / K_THESIS)


def test_first_frequency_converges_with_n_and_faster_with_the_correction():
    err = {}
    for n in (2, 5, 10):
        _, model = cantilever(n)
        for w in (0.0, CORRECTION):
            f, _ = first_mode(model, {"beam.w": w, "beam.c": 0.0})
            err[n, w] = f / F_EB - 1
    plain = [err[n, 0.0] for n in (2, 5, 10)]
    corr = [abs(err[n, CORRECTION]) for n in (2, 5, 10)]
    assert 0 < plain[2] < 2e-3 and plain[0] > plain[1] > plain[2]
    assert plain[1] / plain[2] == pytest.approx(4.0, rel=0.05)           # second order
    assert corr[0] > corr[1] > corr[2] and corr[2] < 1e-4                # third order
    assert corr[1] / corr[2] > 6.5
    assert corr[2] < plain[2] / 20


def zero_crossing_frequency(t, y):
    i = np.where((y[:-1] < 0) & (y[1:] >= 0))[0]
    tc = t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])
    return (len(tc) - 1) / (tc[-1] - tc[0]), tc


def test_free_vibration_matches_linearisation_and_euler_bernoulli():
    n = 10
    s, model = cantilever(n)
    x_j = s.beam.joint_positions()
    P = 2000.0            # initial shape: the static deflection under a tip load P (plain form)
    start = {f"beam.j{i + 1}.theta": P * (L - x) * (L / n) / EI_THESIS for i, x in enumerate(x_j)}
    # light damping (a tenth of the thesis value): without any, the higher modes that the
    # initial shape excites ring on at up to kHz and make the run slow
    light = {"beam.c": C_THESIS / 10}
    ds = hf.simulate(model, t_end=0.4, dt=1e-4, start=start, params=light, rtol=1e-9, atol=1e-9)
    f_sim, _ = zero_crossing_frequency(ds.time.values, ds["tip.y"].values)
    f_lin, zeta = first_mode(model, light)
    assert zeta == pytest.approx(0.1 * C_THESIS / K_THESIS * np.pi * f_lin, rel=0.02)
    assert f_sim == pytest.approx(f_lin * np.sqrt(1 - zeta ** 2), rel=5e-4)   # damped frequency
    assert f_lin == pytest.approx(F_EB, rel=1e-3)
    assert first_mode(model, {"beam.c": 0.0})[0] == pytest.approx(f_lin, rel=1e-9)
    # with the thesis damping: the decay of the tip oscillation gives the first mode's zeta
    ds = hf.simulate(model, t_end=0.4, dt=1e-4, start=start, rtol=1e-9, atol=1e-9)
    y = ds["tip.y"].values
    peaks = [k for k in range(1, y.size - 1) if y[k] < y[k - 1] and y[k] <= y[k + 1]]
    delta = np.log(y[peaks[0]] / y[peaks[-1]]) / (len(peaks) - 1)
    zeta_sim = delta / np.sqrt(4 * np.pi ** 2 + delta ** 2)
    _, zeta_lin = first_mode(model, {})
    assert zeta_lin == pytest.approx(C_THESIS / K_THESIS * np.pi * f_lin, rel=0.02)  # c*w/(2k)
    assert zeta_sim == pytest.approx(zeta_lin, rel=0.03)


@pytest.mark.parametrize("n", [2, 5])
def test_static_tip_deflection_against_PL3_over_3EI(n):
    _, model = cantilever(n, tip_g=9.81)
    ref = MT * 9.81 * L ** 3 / (3 * EI_THESIS)
    tip = [v.path for v in model.variables].index("tip.y")
    out = {}
    for w in (0.0, CORRECTION):
        x0, z0 = operating_point(model, {"beam.w": w})
        y = float(model.function("vars")(0.0, x0, z0, [], model.param_values({"beam.w": w}))[tip])
        out[w] = -y / ref - 1
    assert out[0.0] == pytest.approx(-1 / (4 * n * n), rel=1e-4)      # the midpoint rule, exactly
    assert abs(out[CORRECTION]) == pytest.approx(1 / (16 * n ** 3), rel=0.02)


def test_root_angle_comes_from_the_parent():
    _, flat = cantilever(5)
    s, tilted = cantilever(5, phi0=0.6)
    x0, z0 = operating_point(tilted, mode="start")
    v = dict(zip([fv.path for fv in tilted.variables],
                 np.asarray(tilted.function("vars")(0, x0, z0, [], tilted.param_values())).ravel()))
    assert (v["tip.x"], v["tip.y"]) == pytest.approx((L * math.cos(0.6), L * math.sin(0.6)), abs=1e-9)
    assert first_mode(tilted, {})[0] == pytest.approx(first_mode(flat, {})[0], rel=1e-9)


@pytest.mark.slow
def test_fine_beam_released_under_its_load_settles_on_the_static_deflection():
    """n = 20, tip load released from the straight shape: IDAS's consistent-value search fails
    on that stiff start, the run then starts without it (the start is consistent) instead of
    restarting at every output point, and the tip settles on P*L^3/(3*EI)."""
    _, model = cantilever(20, tip_g=9.81)
    ds = hf.simulate(model, 3.0, 1e-3, init="start")
    assert "every output point" not in ds.attrs.get("solver_fallback", "")
    ref = MT * 9.81 * L ** 3 / (3 * EI_THESIS)
    assert float(-ds["tip.y"][-1]) == pytest.approx(ref, rel=1e-3)
    assert float(-ds["tip.y"].min()) > ref                      # it swung past the static point
