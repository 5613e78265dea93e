"""Variance-based (Sobol') sensitivity indices of a per-run metric over a Saltelli design::

    design = saltelli_design({"load.m": (50, 200), "digital.k_vib": (1e-10, 4e-10, "log")},
                             64, seed=1)
    ds = sweep("loader-digital", "lift-tilt", samples=design, executor="processes")
    table = sobol_indices(ds, "rms_azimuth")      # the design comes back from ds.attrs

First-order index S1_i: the share of the metric's variance that x_i explains alone; total index
ST_i: the share that goes away if x_i were known (x_i alone and in every interaction). Under the
ranges' distributions (uniform, log-uniform), the parameters independent.

The estimators are scipy's (:func:`scipy.stats.sobol_indices`, Saltelli et al. 2010, fed the
precomputed runs as f_A, f_B, f_AB); the confidence intervals are BCa bootstrap intervals
over the n base samples (``SobolResult.bootstrap``, :func:`scipy.stats.bootstrap`), with
numpy's global generator seeded for the call (and restored after it; scipy draws from it), so
that the table is reproducible. Indices of a
parameter the metric does not depend on come out exactly 0 in every resample: the interval is
then [0, 0] (BCa is undefined for a degenerate bootstrap distribution).
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ..core import ModelError
from ..options import fraction, whole
from .designs import Design, check_saltelli_size, design_from_attrs


def _metric(ds, metric, runs):
    if isinstance(metric, str):
        if metric not in ds.variables:
            per_run = sorted(str(k) for k, v in ds.data_vars.items()
                             if v.dims == ("run",) and v.dtype.kind == "f")
            raise ModelError(f"sobol_indices: the sweep has no metric {metric!r}; its numeric "
                             f"per-run variables: {per_run}")
        v = ds[metric]
        if v.dims != ("run",):
            raise ModelError(f"sobol_indices: {metric!r} has dims {v.dims}, not one value per "
                             "run; reduce it to a per-run metric first (sweep(metrics=...))")
        y = np.asarray(v.values, float)
    else:
        y = np.asarray(metric, float)
        if y.shape != (runs,):
            raise ModelError(f"sobol_indices: the metric needs one value per run ({runs}), "
                             f"got shape {y.shape}")
    return y


def _check_runs(ds, design: Design, y, name):
    """Every run of the design present, with the design's values, ok and finite."""
    if ds.sizes.get("run") != design.runs:
        raise ModelError(f"sobol_indices: the sweep has {ds.sizes.get('run')} runs, the "
                         f"{design.kind} design {design.runs}")
    for i, p in enumerate(design.paths):
        if p not in ds.coords and p not in ds.variables:
            raise ModelError(f"sobol_indices: the design's parameter {p!r} is not swept here "
                             f"(swept: {[str(c) for c in ds.coords if c not in ('run', 'time')]})")
        if not np.array_equal(np.asarray(ds[p].values, float), design.points[:, i]):
            raise ModelError(f"sobol_indices: the runs' values of {p!r} are not the design's "
                             "points (another seed, size or range?)")
    status = ds["status"].values if "status" in ds.variables else np.full(design.runs, "ok")
    bad = np.flatnonzero((status != "ok") | ~np.isfinite(y))
    if bad.size:
        k = int(bad[0])
        if status[k] == "ok":
            why = f"{name} = {y[k]}"
        else:
            error = " ".join(str(ds["error"].values[k]).split()) if "error" in ds.variables else ""
            why = f"status {str(status[k])!r}" + (f": {error[:200]}" if error else "")
        raise ModelError(f"sobol_indices: {bad.size} of the {design.runs} runs have no finite "
                         f"{name} (first: run {k}, {why}); every run of a Saltelli design is "
                         "needed: rerun the sweep (out= resumes) or narrow the ranges")


def sobol_indices(ds, metric, design: Design | None = None, *, confidence_level=0.95,
                  n_resamples=999, seed=0):
    """First- and total-order Sobol' indices of ``metric`` over a Saltelli-design sweep.

    ``ds``: the sweep's Dataset (``sweep(..., samples=saltelli_design(...))``); ``metric``: the
    name of a per-run variable (e.g. "rms_azimuth") or an array of one value per run;
    ``design``: the design (default: rebuilt from ``ds.attrs``, and checked against the runs'
    values either way). Returns a pandas DataFrame indexed by parameter with columns S1,
    S1_low, S1_high, ST, ST_low, ST_high (``confidence_level`` BCa bootstrap interval, in
    (0, 1); ``n_resamples`` resamples, at least one in each tail; generator seeded with
    ``seed``); ``attrs``: metric, n, runs, mean and variance of the metric, confidence_level.
    A metric constant over the A and B runs is refused (its indices are undefined)."""
    import pandas as pd
    from scipy import stats

    confidence_level = fraction("sobol_indices: confidence_level", confidence_level,
                                "a confidence level")
    n_resamples = whole("sobol_indices: n_resamples", n_resamples)
    tail = n_resamples * (1 - confidence_level) / 2
    if tail < 1:        # the interval's ends are quantiles of the resamples: each tail needs one
        raise ModelError(f"sobol_indices: n_resamples = {n_resamples} leaves no resample in the "
                         f"{(1 - confidence_level) / 2:.3g} tails of a {confidence_level:g} "
                         f"interval; take n_resamples >= {math.ceil(2 / (1 - confidence_level))}")
    seed = whole("sobol_indices: seed", seed, minimum=0)
    if seed >= 2 ** 32:
        raise ModelError(f"sobol_indices: seed = {seed}: must be below 2**32 (numpy's seed)")
    if design is None:
        design = design_from_attrs(ds.attrs)
        if design is None:
            raise ModelError("sobol_indices: the sweep carries no design (attrs['design']); "
                             "sweep samples=saltelli_design(ranges, n, seed), or pass design=")
    if design.kind != "saltelli":
        raise ModelError(f"sobol_indices needs a saltelli design, not {design.kind!r}: "
                         "saltelli_design(ranges, n, seed) gives the A, B, AB runs it needs")
    check_saltelli_size(design.n)
    name = metric if isinstance(metric, str) else "metric"
    y = _metric(ds, metric, design.runs)
    _check_runs(ds, design, y, name)
    n, d = design.n, len(design.ranges)
    f_A, f_B = y[design.block("A")], y[design.block("B")]
    f_AB = np.stack([y[design.block(p)] for p in design.paths])          # (d, n)
    base = np.concatenate([f_A, f_B])
    # the estimators divide by the variance of the A and B runs; at rounding level it is none
    if np.ptp(base) <= 4 * np.finfo(float).eps * np.max(np.abs(base)):
        raise ModelError(f"sobol_indices: {name} is constant over the A and B runs of the "
                         f"design ({base[0]:.6g}): its variance is 0, so the Sobol' indices "
                         "(shares of that variance) are undefined; choose a metric that varies "
                         "over the ranges, or wider ranges")
    # scipy squeezes one parameter's indices to a scalar and then fails to index it: give it
    # that parameter's AB block twice (each index reads only its own block) and keep one
    f_ABs = np.repeat(f_AB, 2, axis=0) if d == 1 else f_AB
    res = stats.sobol_indices(func={"f_A": f_A[None], "f_B": f_B[None], "f_AB": f_ABs[:, None]},
                              n=n)
    state = np.random.get_state()       # SobolResult.bootstrap draws from numpy's global
    try:                                # generator: seed it for a reproducible table
        np.random.seed(seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # degenerate (constant) indices: handled below
            boot = res.bootstrap(confidence_level=confidence_level, n_resamples=n_resamples)
    finally:
        np.random.set_state(state)
    one = lambda a: np.ravel(a)[:d]             # the first of the duplicated blocks, d = 1
    est = np.concatenate([one(res.first_order), one(res.total_order)])
    parts = (boot.first_order, boot.total_order)
    low = np.concatenate([one(b.confidence_interval.low) for b in parts]).astype(float)
    high = np.concatenate([one(b.confidence_interval.high) for b in parts]).astype(float)
    spread = np.concatenate([np.ptp(np.reshape(b.bootstrap_distribution,
                                               (len(f_ABs), -1)), axis=-1)[:d] for b in parts])
    flat = spread == 0
    low[flat], high[flat] = est[flat], est[flat]
    if not np.all(np.isfinite(low) & np.isfinite(high)):
        bad = [design.paths[k % d] for k in np.flatnonzero(~np.isfinite(low + high))]
        raise ModelError(f"sobol_indices: no confidence interval for {bad[0]!r} (the bootstrap "
                         f"of {name} is degenerate); take a larger n")
    table = pd.DataFrame({"S1": est[:d], "S1_low": low[:d], "S1_high": high[:d],
                          "ST": est[d:], "ST_low": low[d:], "ST_high": high[d:]},
                         index=pd.Index(design.paths, name="parameter"))
    table.attrs.update(metric=name, n=n, runs=design.runs, seed=design.seed,
                       mean=float(np.mean([f_A, f_B])), variance=float(np.var([f_A, f_B])),
                       confidence_level=confidence_level, n_resamples=n_resamples)
    return table
