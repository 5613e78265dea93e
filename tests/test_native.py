"""The compiled closed-loop engine (hydroflex.native) against the CasADi engine on the loader,
its input-line bookkeeping, and its error reporting. (The small closed loops of
test_closed_loop.py run on both engines against independent references.)"""
import json

import numpy as np
import pytest

from hydroflex import ModelError, experiments
from hydroflex.discrete import simulate_closed_loop
from hydroflex.loop import line_flags
from hydroflex.native import available

NATIVE, WHY_NOT = available()
pytestmark = pytest.mark.skipif(not NATIVE, reason=WHY_NOT)


def _run(machine, name, engine, t_end):
    sc = experiments.scenario(name)
    ctrl, connect, measure = experiments.controller(machine, damping=True)
    return simulate_closed_loop(experiments.plant(machine), ctrl, t_end, 1e-3, connect=connect,
                                measure=measure, inputs={**sc.joystick, **sc.plant_inputs},
                                variables="outputs", engine=engine)


@pytest.mark.parametrize("machine, name, t_end", [("loader-prop", "lift-tilt", 4.0),
                                                  ("loader-digital", "lift-tilt", 4.0),
                                                  ("loader-prop", "added-mass", 3.0)])
def test_native_engine_agrees_with_one_solver_call_per_sample(machine, name, t_end):
    """Two different integrations of the same sampled-data loop (IDA with its history kept
    across samples vs a fresh IDAS run per sample) at rtol = atol = 1e-6: every output within
    2 % of its range, the vibration within 1 % of its peak. added-mass ramps a table input
    inside samples (new input lines without a restart). (The 2 %: with the valves closed the
    supply pressure drifts in a closed volume, where the two solvers' local errors of
    ~1e-6 x 25 bar per step add up: 0.08 bar apart after 3 s, 1.2 % of its 7 bar range.)"""
    a, b = _run(machine, name, "native", t_end), _run(machine, name, "casadi", t_end)
    assert a.attrs["engine"] == "native" and b.attrs["engine"] == "casadi"
    for o in json.loads(b.attrs["outputs"]):
        span = np.ptp(b[o].values)
        if span > 0:
            assert np.max(np.abs(a[o].values - b[o].values)) < 2e-2 * span, o
    az = b["azimuth"].values - b["azimuth"].values[0]
    dev = np.max(np.abs(a["azimuth"].values - b["azimuth"].values))
    assert dev < 1e-2 * np.max(np.abs(az))
    stats = json.loads(a.attrs["solver_stats"])
    assert stats["nsteps"] > 0 and stats["samples"] == round(t_end / 0.02)


def test_line_flags_mark_breakpoints_not_rounding():
    dt = 1e-3
    t = dt * np.arange(101)
    ramp = np.interp(t, [0.0, 0.02, 0.05], [0.0, 100.0, 100.0])      # rounding in every slope
    u0, slope = ramp[None, :-1], (np.diff(ramp) / dt)[None, :]
    flags = line_flags(u0, slope, dt)
    assert list(np.flatnonzero(flags)) == [20]                      # the ramp ends at 20 ms
    still = np.zeros((1, 100))
    assert not line_flags(still, still, dt).any()
    small = np.where(np.arange(100) < 50, 1e4, 1e-3)[None, :]       # a much gentler line
    u = np.concatenate([[0.0], np.cumsum(small[0, :-1] * dt)])[None, :]
    assert list(np.flatnonzero(line_flags(u, small, dt))) == [50]


def test_native_engine_refuses_casadi_options():
    sc = experiments.scenario("lift-tilt")
    ctrl, connect, measure = experiments.controller("loader-prop", damping=False)
    with pytest.raises(ModelError, match="engine='casadi'"):
        simulate_closed_loop(experiments.plant("loader-prop"), ctrl, 0.2, 1e-3, connect=connect,
                             measure=measure, inputs=sc.joystick, engine="native",
                             options={"max_order": 2})
    with pytest.raises(ModelError, match="engine must be"):
        simulate_closed_loop(experiments.plant("loader-prop"), ctrl, 0.2, 1e-3, connect=connect,
                             measure=measure, inputs=sc.joystick, engine="fast")


def test_column_function_matches_casadi_on_every_column():
    """The compiled column evaluator (a run's outputs in C) against CasADi's own evaluation
    of the same function, column by column: inputs given per column, as one column for all
    (the parameters), as a row slice of a Fortran-ordered array (the engine's trajectory) and
    C-ordered; a NaN stays in its column. Agreement to 1e-13 relative (the same operations in
    another order of evaluation by the C compiler at most)."""
    import casadi as ca
    from hydroflex.native import ColumnFunction
    x, p, t = ca.SX.sym("x", 3), ca.SX.sym("p", 2), ca.SX.sym("t")
    expr = ca.vertcat(ca.sin(x[0]) * p[0] + x[1] ** 2 / (1 + x[2] ** 2),
                      ca.tanh(p[1] * t) - ca.sqrt(ca.fabs(x[2])), ca.fmax(x[0], p[1]) * t)
    f = ca.Function("f", [t, x, p], [expr])
    cf = ColumnFunction(f)
    rng = np.random.default_rng(1)
    n = 37
    big = np.asfortranarray(rng.standard_normal((5, n)))
    X = big[1:4]                                          # rows of a Fortran-ordered array
    X[0, 5] = np.nan
    T = np.linspace(0.0, 2.0, n)[None, :]
    P = np.array([[1.5], [-0.7]])
    got, = cf(T, X, P)
    want = np.asarray(f.map(n)(T, X, np.repeat(P, n, axis=1)))
    finite = np.isfinite(want)
    assert np.array_equal(finite, np.isfinite(got))
    assert not finite[:, 5].all() and finite[:, 6].all()
    assert np.allclose(got[finite], want[finite], rtol=1e-13, atol=1e-300)
    got_c, = cf(T, np.ascontiguousarray(X), P)
    assert np.array_equal(got_c[finite], got[finite])
    with pytest.raises(ValueError, match="expected"):
        cf(T, X[:2], P)
