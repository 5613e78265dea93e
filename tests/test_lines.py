"""Hydraulic lines (hydroflex.components.Line): the first resonance by linearisation against
the quarter-wave frequency c/(4L) within the stated lumping bound, and the steady pressure
drop against Hagen-Poiseuille (laminar) and Blasius (turbulent).
"""
import math

import numpy as np
import pytest

from hydroflex import simulate
from hydroflex.components import FlowSource, Line, PressureSource
from hydroflex.core import ModelError, System
from hydroflex.linearize import linearize, modes

RHO, B_O = 850.0, 1.5e9


def held_line(N, L=10.0, d=0.02, nu=1e-8, both=False):
    """A line held at 100 bar at a (and at b too with ``both``), else closed at b; nearly
    inviscid (nu = 1e-8 m^2/s) and without entrained air (alpha_air = 1e-12), so the wave
    speed is sqrt(B_o/rho)."""
    m = System("line")
    m.add(src=PressureSource(p=100e5), line=Line(L=L, d=d, N=N, p_start=100e5))
    m.connect(m.src.port, m.line.a)
    if both:
        m.add(src_b=PressureSource(p=100e5))
        m.connect(m.src_b.port, m.line.b)
    params = {f"line.seg{k}.nu": nu for k in range(1, N + 1)}
    params.update({f"line.vol{k}.alpha_air": 1e-12 for k in range(N + 1)})
    return m, params


def first_mode(m, params):
    md = modes(linearize(m, params=params))
    return md.frequency[np.argmin(np.where(md.frequency > 1.0, md.frequency, np.inf))]


@pytest.mark.parametrize("N", [5, 10, 20])
def test_first_resonance_is_the_quarter_wave(N):
    """Held at a, closed at b: the lowest mode of the linearised line within the stated
    bound of c/(4L), 1 - f1/f_wave in [0, (pi/(4N))^2/6]; and equal to the exact frequency
    of the N-segment chain, (2cN/(2 pi L)) sin(pi/(4N)), to 1e-6 (the entrained air at
    1e-12 and the friction at nu = 1e-8 shift it by less than 1e-8)."""
    L = 10.0
    f1 = first_mode(*held_line(N, L))
    c = math.sqrt(B_O / RHO)
    f_wave = c / (4 * L)
    assert f_wave == pytest.approx(Line.quarter_wave(L, B_O, RHO))
    bound = (math.pi / (4 * N)) ** 2 / 6
    assert 0 <= 1 - f1 / f_wave <= bound, (f1, f_wave, bound)
    chain = 2 * c * N / (2 * math.pi * L) * math.sin(math.pi / (4 * N))
    assert f1 == pytest.approx(chain, rel=1e-6)


@pytest.mark.parametrize("N", [4, 10])
def test_first_resonance_is_the_half_wave_with_both_ends_held(N):
    """Held at both ends: c/(2L) within (pi/(2N))^2/6, and the chain's exact
    (2cN/(2 pi L)) sin(pi/(2N)) to 1e-6."""
    L = 6.0
    f1 = first_mode(*held_line(N, L, both=True))
    c = math.sqrt(B_O / RHO)
    f_wave = c / (2 * L)
    assert 0 <= 1 - f1 / f_wave <= (math.pi / (2 * N)) ** 2 / 6
    assert f1 == pytest.approx(2 * c * N / (2 * math.pi * L) * math.sin(math.pi / (2 * N)),
                               rel=1e-6)


def flowing_line(Q, L=4.0, d=0.012, N=4):
    """100 bar at a, a flow Q drawn out at b."""
    m = System("flow")
    m.add(src=PressureSource(p=100e5), line=Line(L=L, d=d, N=N, p_start=99e5),
          sink=FlowSource(Q=-Q))
    m.connect(m.src.port, m.line.a)
    m.connect(m.line.b, m.sink.port)
    return m


@pytest.mark.parametrize("Re, d", [(500.0, 0.012), (2e4, 0.05)])
def test_steady_pressure_drop(Re, d):
    """Steady drop over the line at Re = 500: Hagen-Poiseuille 128 mu L Q/(pi d^4); at
    Re = 2e4: Blasius 0.3164 Re^-0.25 (L/d) rho v^2/2 (hand formulas, oil nu = 46 mm^2/s;
    d = 12 mm at 1.9 m/s, 50 mm at 18 m/s: drops of a few bar).
    The steady start solves the line's equations to the solver's 1e-10 relative."""
    L, nu = 4.0, 46e-6
    A = math.pi * d * d / 4
    v = Re * nu / d
    Q = v * A
    res = simulate(flowing_line(Q, L, d), t_end=0.01, dt=1e-3, init="steady")
    dp = 100e5 - res["line.vol4.p"].values[0]
    if Re < 2000:
        expect = 128 * RHO * nu * L * Q / (math.pi * d ** 4)
    else:
        expect = 0.3164 * Re ** -0.25 * L / d * RHO * v * v / 2
    assert dp == pytest.approx(expect, rel=1e-6)
    # steady: it stays there
    assert np.ptp(res["line.vol4.p"].values) < 1e-6 * dp


def test_line_bad_input_names_the_line():
    with pytest.raises(ModelError, match="Line suction: N .* integer >= 1"):
        Line("suction", N=0)
    with pytest.raises(ModelError, match="Line suction: d = -0.01 must be a positive number"):
        Line("suction", d=-0.01)
