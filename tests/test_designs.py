"""Sampled designs (Latin hypercube, Sobol', Saltelli) and Sobol' sensitivity indices of a sweep.

References: stratification of the designs counted bin by bin; scipy's own Sobol' sampler and
estimator on the same seed; the Ishigami function's analytic indices; a linear model's
S_i = a_i^2 var(x_i) / sum_j a_j^2 var(x_j) run through a sweep. Tolerances are the 99 %
bootstrap confidence intervals of the estimates."""
import argparse
import math

import numpy as np
import pytest
import xarray as xr
from scipy import stats

import hydroflex
from hydroflex import Component, ModelError, Param, System, Var, compile_model, der
from hydroflex.cli import register_sweep as register_cli
from hydroflex.sweep import (latin_hypercube, make_design, saltelli_design, sobol_design,
                             open_sweep, sobol_indices, sweep)
from hydroflex.sweep.designs import design_from_attrs

RANGES = {"orifice.A": (5e-6, 2e-5, "log"), "load.m": (400.0, 600.0)}


def bins(x, lo, hi, scale, n):
    """Which of n equal bins of [lo, hi] (in log(x) on a log scale) each x falls in."""
    if scale == "log":
        x, lo, hi = np.log(x), math.log(lo), math.log(hi)
    return np.floor((np.asarray(x) - lo) / (hi - lo) * n).astype(int)


@pytest.mark.parametrize("kind, n", [("lhs", 37), ("sobol", 64)])
def test_design_points_lie_in_the_ranges_and_stratify(kind, n):
    d = make_design(kind, {**RANGES, "supply.p": (80e5, 120e5)}, n, seed=4)
    x = d.points
    assert x.shape == (n, 3) and d.paths == ["orifice.A", "load.m", "supply.p"]
    for i, r in enumerate(d.ranges):
        assert np.all((x[:, i] >= r.lo) & (x[:, i] < r.hi)), r.path
        # a Latin hypercube puts one point in each of the n bins of every parameter; so does a
        # scrambled Sobol' sequence of 2^m points (a (t, m, s)-net: each 1-D projection is one)
        assert sorted(bins(x[:, i], r.lo, r.hi, r.scale, n)) == list(range(n)), r.path
    # the log range is stratified in log(A), not in A: half the points below the geometric mean
    assert np.sum(x[:, 0] < math.sqrt(5e-6 * 2e-5)) in (n // 2, n - n // 2)


def test_the_seed_reproduces_the_design_and_its_attrs_rebuild_it():
    for kind in ("lhs", "sobol", "saltelli"):
        a, b = make_design(kind, RANGES, 16, 7), make_design(kind, RANGES, 16, 7)
        np.testing.assert_array_equal(a.points, b.points)
        assert not np.array_equal(a.points, make_design(kind, RANGES, 16, 8).points)
        again = design_from_attrs(a.attrs())
        assert again.kind == kind and again.seed == 7
        np.testing.assert_array_equal(again.points, a.points)
    drawn = latin_hypercube(RANGES, 8)                  # seed=None: one is drawn and kept
    np.testing.assert_array_equal(design_from_attrs(drawn.attrs()).points, drawn.points)


def test_sobol_of_another_size_warns_and_saltelli_refuses():
    with pytest.warns(UserWarning, match="100 points is not balanced.*64 or 128"):
        d = sobol_design(RANGES, 100, seed=1)
    assert d.runs == 100
    with pytest.raises(ModelError, match="power-of-2 base size.*not 48: take 32 or 64"):
        saltelli_design(RANGES, 48, seed=1)


def test_bad_ranges_are_named():
    with pytest.raises(ModelError, match="range of 'load.m': needs finite lo < hi, got lo = 600"):
        latin_hypercube({"load.m": (600.0, 400.0)}, 4)
    with pytest.raises(ModelError, match="range of 'load.m': needs finite lo < hi"):
        latin_hypercube({"load.m": (5.0, 5.0)}, 4)
    with pytest.raises(ModelError, match="range of 'orifice.A': a log range needs lo > 0"):
        latin_hypercube({"orifice.A": (0.0, 1e-5, "log")}, 4)
    with pytest.raises(ModelError, match="range of 'orifice.A': scale must be one of"):
        latin_hypercube({"orifice.A": (1e-6, 1e-5, "ln")}, 4)
    with pytest.raises(ModelError, match="whole number of samples"):
        latin_hypercube(RANGES, 0)
    with pytest.raises(ModelError, match="design must be one of"):
        make_design("halton", RANGES, 4)


def test_saltelli_blocks_are_scipys_A_B_AB():
    """The design's A, B and AB_i are the matrices scipy.stats.sobol_indices samples itself
    (same generator), so both give the same indices of a function."""
    d = saltelli_design({"x1": (-math.pi, math.pi), "x2": (-math.pi, math.pi),
                         "x3": (-math.pi, math.pi)}, 64, seed=11)
    A, B = d.points[d.block("A")], d.points[d.block("B")]
    for i, p in enumerate(d.paths):
        ABi = d.points[d.block(p)]
        np.testing.assert_array_equal(np.delete(ABi, i, 1), np.delete(A, i, 1))
        np.testing.assert_array_equal(ABi[:, i], B[:, i])
    ref = stats.sobol_indices(func=lambda x: ishigami(x.T), n=64,
                              dists=[stats.uniform(loc=-math.pi, scale=2 * math.pi)] * 3,
                              rng=np.random.default_rng(11))
    got = sobol_indices(design_dataset(d, ishigami(d.points)), "y", n_resamples=99)
    np.testing.assert_allclose(got["S1"], ref.first_order, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got["ST"], ref.total_order, rtol=1e-9, atol=1e-12)


def ishigami(x, a=7.0, b=0.1):
    x = np.asarray(x)
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def design_dataset(d, y):
    """A sweep result's shape: the parameters as coordinates along run, the metric, the
    design in attrs (what sweep(samples=design) writes)."""
    coords = {p: ("run", d.points[:, i]) for i, p in enumerate(d.paths)}
    return xr.Dataset({"y": ("run", y), "status": ("run", np.full(d.runs, "ok"))},
                      coords=coords, attrs=d.attrs())


def test_ishigami_indices_match_the_analytic_ones_within_their_confidence_intervals():
    a, b = 7.0, 0.1
    V1 = 0.5 * (1 + b * math.pi ** 4 / 5) ** 2
    V2 = a ** 2 / 8
    V13 = 8 * b ** 2 * math.pi ** 8 / 225
    V = V1 + V2 + V13
    S1 = [V1 / V, V2 / V, 0.0]
    ST = [(V1 + V13) / V, V2 / V, V13 / V]
    d = saltelli_design({f"x{i}": (-math.pi, math.pi) for i in (1, 2, 3)}, 1024, seed=3)
    t = sobol_indices(design_dataset(d, ishigami(d.points)), "y", confidence_level=0.99)
    for k, p in enumerate(d.paths):
        row = t.loc[p]
        assert row.S1_low <= S1[k] <= row.S1_high, (p, row.to_dict(), S1[k])
        assert row.ST_low <= ST[k] <= row.ST_high, (p, row.to_dict(), ST[k])
        assert row.S1_high - row.S1_low < 0.3 and row.ST_high - row.ST_low < 0.3    # informative
    assert abs(t.attrs["variance"] - V) < 0.1 * V                # var(y) of 2n samples


class Linear(Component):
    """y = a1 x1 + a2 x2 (x3 is a parameter y does not depend on); a decaying state z."""
    x1 = Param(1.0)
    x2 = Param(1.0)
    x3 = Param(1.0)
    y = Var(0.0)
    z = Var(1.0)

    def equations(self):
        yield self.y == 3.0 * self.x1 + 1.0 * self.x2
        yield der(self.z) == -self.z


def test_a_linear_model_swept_gives_its_analytic_indices():
    s = System("linear")
    s.add(part=Linear())
    s.output("y", s.part.y, "1", "output")
    model = compile_model(s)
    ranges = {"part.x1": (0.0, 1.0), "part.x2": (1.0, 10.0, "log"), "part.x3": (0.0, 2.0)}
    d = saltelli_design(ranges, 64, seed=5)
    ds = sweep(model, samples=d, t_end=0.01, dt=0.01, progress=False,
               metrics=lambda r: {"y_end": float(r["y"][-1])})
    assert design_from_attrs(ds.attrs).kind == "saltelli"
    var1 = 1.0 / 12                                           # uniform on [0, 1]
    m1 = 9.0 / math.log(10.0)                                 # log-uniform on [1, 10]
    var2 = (100.0 - 1.0) / (2 * math.log(10.0)) - m1 ** 2
    S = [9.0 * var1 / (9.0 * var1 + var2), var2 / (9.0 * var1 + var2), 0.0]
    t = sobol_indices(ds, "y_end", confidence_level=0.99)
    for k, p in enumerate(d.paths):
        row = t.loc[p]
        for name in ("S1", "ST"):               # additive: first order = total order = S_i
            assert row[f"{name}_low"] <= S[k] <= row[f"{name}_high"], (p, name, row.to_dict())
    # x3 changes nothing: f_AB_3 equals f_A run for run, so both indices are exactly 0
    assert t.loc["part.x3"].tolist() == [0.0] * 6


def test_a_rig_parameter_the_metric_does_not_depend_on_has_no_total_index():
    """Real plant: the end position of the rig's piston after 0.3 s over the orifice area, the
    load and the chamber's minimum volume V_min (a smooth floor on the volume, never near it:
    it enters the equations, changing x by about 1e-10 relative)."""
    rig = compile_model(hydroflex.load_model("rig"))
    d = saltelli_design({"orifice.A": (5e-6, 2e-5, "log"), "load.m": (400.0, 600.0),
                         "cylinder.V_min": (5e-7, 2e-6)}, 32, seed=2)
    ds = sweep(rig, samples=d, t_end=0.3, dt=1e-3, progress=False,
               metrics=lambda r: {"x_end": float(r["x"][-1])})
    t = sobol_indices(ds, "x_end")
    v = t.loc["cylinder.V_min"]
    assert v.ST_low <= v.ST <= v.ST_high and abs(v.ST) < 1e-6 and v.ST_high < 1e-6
    assert t.loc["orifice.A"].ST_low > 0.5                  # the area decides the speed


def _no_attrs(ds):
    ds.attrs = {}
    return ds


def test_sensitivity_bad_input_is_named():
    d = saltelli_design({"part.k": (0.1, 0.5)}, 4, seed=1)
    ds = design_dataset(d, d.points[:, 0] ** 2)
    with pytest.raises(ModelError, match="no metric 'rms'; its numeric per-run variables: "
                                         r"\['y'\]"):
        sobol_indices(ds, "rms")
    with pytest.raises(ModelError, match="carries no design"):
        sobol_indices(_no_attrs(ds.copy()), "y")
    with pytest.raises(ModelError, match="needs a saltelli design, not 'lhs'"):
        sobol_indices(ds, "y", latin_hypercube({"part.k": (0.1, 0.5)}, 24, 1))
    other = saltelli_design({"part.k": (0.1, 0.5)}, 4, seed=2)
    with pytest.raises(ModelError, match="values of 'part.k' are not the design's points"):
        sobol_indices(ds, "y", other)
    with pytest.raises(ModelError, match="parameter 'part.c' is not swept here"):
        sobol_indices(ds, "y", saltelli_design({"part.c": (0.1, 0.5)}, 4, seed=1))
    failed = ds.copy(deep=True)
    failed["status"] = ("run", np.where(np.arange(d.runs) == 5, "failed", "ok"))
    failed["error"] = ("run", np.where(np.arange(d.runs) == 5, "IDAS: error test failed", ""))
    with pytest.raises(ModelError, match=r"1 of the 12 runs have no finite y \(first: run 5, "
                                         "status 'failed': IDAS: error test failed"):
        sobol_indices(failed, "y")
    nan = ds.copy(deep=True)
    nan["y"].values[7] = np.nan
    with pytest.raises(ModelError, match=r"first: run 7, y = nan"):
        sobol_indices(nan, "y")
    with pytest.raises(ModelError, match="no parameter 'orifice.AA'"):
        sweep("rig", samples=saltelli_design({"orifice.AA": (1e-6, 1e-5)}, 4, 1), t_end=0.1)


def test_a_design_sweep_resumes_from_its_seed(tmp_path):
    rig = compile_model(hydroflex.load_model("rig"))
    kw = dict(t_end=0.1, dt=1e-3, out=tmp_path, progress=False)
    first = sweep(rig, samples=latin_hypercube(RANGES, 6, seed=9), **kw)
    assert first.attrs["runs_computed"] == 6
    np.testing.assert_array_equal(first["load.m"].values,
                                  latin_hypercube(RANGES, 6, seed=9).points[:, 1])
    again = sweep(rig, samples=latin_hypercube(RANGES, 6, seed=9), **kw)
    assert again.attrs["runs_loaded"] == 6 and again.attrs["runs_computed"] == 0
    np.testing.assert_array_equal(again["x"].values, first["x"].values)
    with open_sweep(tmp_path) as ds:
        assert design_from_attrs(ds.attrs).seed == 9
    with pytest.raises(ModelError, match="different sweep"):
        sweep(rig, samples=latin_hypercube(RANGES, 6, seed=10), **kw)


def test_cli_design_round_trip_and_sensitivity_of_its_file(tmp_path, capsys):
    ap = argparse.ArgumentParser()
    register_cli(ap.add_subparsers())
    out = tmp_path / "s"
    argv = ["sweep", "rig", "--range", "orifice.A=5e-6:2e-5:log", "--range", "load.m=400:600",
            "--samples", "4", "--design", "saltelli", "--t-end", "0.2", "--dt", "1e-3",
            "--out", str(out)]
    args = ap.parse_args(argv)
    args.func(args)
    assert "16 runs (16 ok, 0 failed)" in capsys.readouterr().out       # 4 (2 + 2)
    design = saltelli_design(RANGES, 4, seed=0)                   # --seed defaults to 0
    with open_sweep(out) as ds:
        np.testing.assert_array_equal(ds["orifice.A"].values, design.points[:, 0])
        np.testing.assert_array_equal(ds["load.m"].values, design.points[:, 1])
        x_end = ds["x"].isel(time=-1).values
        t = sobol_indices(ds, x_end)                         # the design from the file's attrs
    assert list(t.index) == ["orifice.A", "load.m"]
    args = ap.parse_args(argv)                                    # the same command resumes
    args.func(args)
    text = capsys.readouterr().out
    assert "16 already in" in text and "0 computed" in text, text
    args = ap.parse_args(argv + ["--seed", "1"])                  # other points: refused
    with pytest.raises(ModelError, match="different sweep"):
        args.func(args)

    ap = argparse.ArgumentParser()
    register_cli(ap.add_subparsers())
    for argv, message in [
            (["--range", "load.m=600:400", "--samples", "4"], "range of 'load.m': needs finite"),
            (["--range", "load.m=400"], "expects PATH=lo:hi or PATH=lo:hi:log"),
            (["--range", "load.m=400:600:ln", "--samples", "4"], "scale after lo:hi"),
            (["--range", "load.m=400:600"], "--range needs --samples N"),
            (["--grid", "load.m=400,500", "--samples", "4"], "go with --range"),
            (["--grid", "load.m=400,500", "--range", "orifice.A=1e-6:1e-5"], "one of them"),
            ([], "one of them")]:
        args = ap.parse_args(["sweep", "rig", *argv, "--out", str(tmp_path / "bad")])
        with pytest.raises(ModelError, match=message):
            args.func(args)
