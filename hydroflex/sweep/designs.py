"""Sampled designs over parameter ranges: Latin hypercube, Sobol' and the Saltelli design of a
variance-based sensitivity analysis (:mod:`hydroflex.sweep.sensitivity`).

    d = latin_hypercube({"load.m": (100, 300), "orifice.A": (5e-6, 2e-5, "log")}, 64, seed=1)
    ds = sweep("rig", samples=d, t_end=2.0)          # one run per point; d's attrs go along

A range is ``(lo, hi)`` (uniform in [lo, hi]) or ``(lo, hi, "log")`` (log-uniform: uniform in
log(value), for a quantity known to a factor, such as an orifice area or a gain; needs lo > 0).
The points come from :mod:`scipy.stats.qmc` (``LatinHypercube``, scrambled ``Sobol``) in the unit
cube, mapped to the ranges; the same ``seed`` gives the same points, so a sweep with ``out=`` of
the same design resumes. A design travels with its sweep: :meth:`Design.attrs` (what the sweep
writes into the Dataset's attrs) and :func:`design_from_attrs` (the design again from them).

A Sobol' sequence keeps its balance properties only for a power-of-2 number of points: a
``sobol`` design of another size takes the first N points of the sequence (the run budget is the
user's) and warns once, naming the nearest powers of 2; the Saltelli design needs a power of 2
(scipy's estimator refuses other sizes) of at least 4 (:data:`SALTELLI_MIN_N`) and raises.
"""
from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..core import ModelError
from ..integrate import check_result_size

DESIGNS = ("lhs", "sobol", "saltelli")
SCALES = ("linear", "log")
DESIGN_ATTR = "design"
"""The Dataset attribute (JSON) a design-driven sweep carries: :meth:`Design.attrs`."""


@dataclass(frozen=True)
class ParameterRange:
    """One uncertain parameter: its dotted path, bounds ``lo < hi`` and scale ("linear": uniform;
    "log": log-uniform)."""

    path: str
    lo: float
    hi: float
    scale: str = "linear"

    def from_unit(self, u):
        """Values for points ``u`` in [0, 1): lo + u (hi - lo), or lo (hi/lo)^u on a log scale
        (clipped to [lo, hi] against the rounding of exp(log(lo)))."""
        u = np.asarray(u, float)
        if self.scale == "log":
            x = np.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
            return np.clip(x, self.lo, self.hi)
        return self.lo + u * (self.hi - self.lo)


def parse_ranges(ranges) -> tuple[ParameterRange, ...]:
    """``{path: (lo, hi) | (lo, hi, "log")}`` (or ParameterRange objects) -> checked ranges;
    a bad range raises ModelError naming its path."""
    if isinstance(ranges, (list, tuple)) and all(isinstance(r, ParameterRange) for r in ranges):
        ranges = {r.path: (r.lo, r.hi, r.scale) for r in ranges}
    if not isinstance(ranges, dict) or not ranges:
        raise ModelError("ranges must be a non-empty {path: (lo, hi)} or {path: (lo, hi, 'log')}"
                         f" mapping, got {ranges!r}")
    out = []
    for path, spec in ranges.items():
        if isinstance(spec, ParameterRange):
            spec = (spec.lo, spec.hi, spec.scale)
        if not isinstance(path, str) or not path.strip():
            raise ModelError(f"ranges: a parameter path must be a non-empty string, got {path!r}")
        if not isinstance(spec, (list, tuple)) or len(spec) not in (2, 3):
            raise ModelError(f"range of {path!r}: expected (lo, hi) or (lo, hi, 'log'), "
                             f"got {spec!r}")
        scale = spec[2] if len(spec) == 3 else "linear"
        if scale not in SCALES:
            raise ModelError(f"range of {path!r}: scale must be one of {SCALES}, got {scale!r}")
        try:
            lo, hi = float(spec[0]), float(spec[1])
        except (TypeError, ValueError):
            raise ModelError(f"range of {path!r}: bounds must be numbers, got {spec!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
            raise ModelError(f"range of {path!r}: needs finite lo < hi, got lo = {lo:g}, "
                             f"hi = {hi:g}")
        if scale == "log" and lo <= 0:
            raise ModelError(f"range of {path!r}: a log range needs lo > 0, got lo = {lo:g}")
        out.append(ParameterRange(path, lo, hi, scale))
    return tuple(out)


TABLE_ROW_BYTES = 320
"""Bytes a run of a sweep holds in Python beside its values: its row dict (184), the grid's
tuple (48), the (index, row) pair (56) and two list slots (16), by sys.getsizeof on CPython
3.11, rounded up: :func:`table_bytes`."""


def table_bytes(n_runs, d) -> int:
    """An estimate of the memory a parameter table of ``n_runs`` runs over ``d`` parameters
    takes while a sweep builds it [bytes]: the values in the unit cube, mapped and as a table
    (3 x 8 bytes a value), each value as a NumPy scalar in the grid's tuple and a Python float
    in the row (32 + 24 + 8 bytes) and the rest of the run (TABLE_ROW_BYTES)."""
    return int(n_runs) * (TABLE_ROW_BYTES + (3 * 8 + 64) * int(d))


def _check_count(n, kind, d=1, per=1):
    """``n`` as a whole number >= 1; a design of ``n * per`` runs over ``d`` parameters that
    could not fit in memory is refused before a point is drawn."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ModelError(f"a {kind} design needs a whole number of samples >= 1, not {n!r}")
    runs = int(n) * per
    check_result_size(f"a {kind} design of n = {int(n)} samples (--samples) over {d} "
                      f"parameter{'s' if d != 1 else ''}, {runs:.4g} runs,", table_bytes(runs, d),
                      "take fewer samples")
    return int(n)


def _check_seed(seed):
    """A whole number >= 0; None draws one (kept with the design, so its sweep is
    reproducible from the Dataset's attrs all the same)."""
    if seed is None:
        return int(np.random.SeedSequence().generate_state(1)[0])
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ModelError(f"seed must be a whole number >= 0 (None: draw one), not {seed!r}")
    return int(seed)


def is_power_of_two(n) -> bool:
    return n >= 1 and n & (n - 1) == 0


SALTELLI_MIN_N = 4
"""The smallest base size of a Saltelli design: scipy's Sobol' indices need a power of 2; their
bootstrap needs at least two observations, and its BCa interval recomputes the indices on
every leave-one-out (jackknife) sample of n - 1 observations, so n - 1 >= 2: the power of 2
from 3 on is 4 (at n = 2 scipy's bootstrap fails or gives indices far outside [0, 1])."""


def check_saltelli_size(n):
    """ModelError unless the base size ``n`` suits :func:`scipy.stats.sobol_indices` and its
    bootstrap (a power of 2, >= SALTELLI_MIN_N), naming the nearest sizes that do."""
    if n < SALTELLI_MIN_N:
        raise ModelError(f"a Saltelli design needs a base size n >= {SALTELLI_MIN_N} (the BCa "
                         f"bootstrap of the Sobol' indices needs n - 1 >= 2 samples, scipy a "
                         f"power of 2), not {n}: take {SALTELLI_MIN_N} or more")
    if not is_power_of_two(n):
        lo = 2 ** int(math.floor(math.log2(n)))
        raise ModelError(f"a Saltelli design needs a power-of-2 base size (scipy's Sobol' "
                         f"indices require it), not {n}: take {lo} or {2 * lo}")


@dataclass(frozen=True, eq=False)
class Design:
    """A sampled design: ``kind`` ("lhs", "sobol", "saltelli"), its ranges, the base sample
    size ``n``, the ``seed``, and the points: ``unit`` (runs x parameters, in [0, 1)) and
    ``points`` (the same mapped to the ranges: the parameter values of the runs).

    A Saltelli design of base size n over d parameters has n (d + 2) runs, in blocks of n:
    A, B, then AB_1 ... AB_d (A with column i taken from B), as
    :func:`scipy.stats.sobol_indices` builds them."""

    kind: str
    ranges: tuple
    n: int
    seed: int
    unit: np.ndarray = field(repr=False)

    @property
    def paths(self) -> list[str]:
        return [r.path for r in self.ranges]

    @property
    def points(self) -> np.ndarray:
        return np.column_stack([r.from_unit(self.unit[:, i]) for i, r in enumerate(self.ranges)])

    @property
    def runs(self) -> int:
        return len(self.unit)

    def samples(self) -> dict:
        """``{path: values}``, one value per run: what ``sweep(samples=...)`` takes."""
        return dict(zip(self.paths, self.points.T))

    def attrs(self) -> dict:
        """The design as the Dataset attribute ``design`` (JSON): enough to rebuild it."""
        return {DESIGN_ATTR: json.dumps({
            "kind": self.kind, "n": self.n, "seed": self.seed, "runs": self.runs,
            "ranges": [[r.path, r.lo, r.hi, r.scale] for r in self.ranges]})}

    def block(self, name):
        """Run indices of a Saltelli block: "A", "B" or a parameter path (its AB block)."""
        if self.kind != "saltelli":
            raise ModelError(f"a {self.kind} design has no Saltelli blocks; use "
                             "saltelli_design(ranges, n, seed) for sensitivity indices")
        k = {"A": 0, "B": 1}.get(name)
        if k is None:
            if name not in self.paths:
                raise ModelError(f"{name!r} is not a parameter of the design {self.paths}")
            k = 2 + self.paths.index(name)
        return np.arange(k * self.n, (k + 1) * self.n)


def _quiet_sobol(d, seed, n):
    """n points of a scrambled Sobol' sequence in d dimensions (bits=64, as scipy's
    sensitivity sampler), without scipy's balance warning (the callers give their own)."""
    from scipy.stats import qmc
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*balance properties of Sobol.*")
        return qmc.Sobol(d=d, seed=np.random.default_rng(seed), bits=64).random(n)


def latin_hypercube(ranges, n, seed=None) -> Design:
    """n points of a Latin hypercube (``scipy.stats.qmc.LatinHypercube``): each of the n equal
    bins of every parameter's range (in its scale) holds exactly one point."""
    from scipy.stats import qmc
    ranges = parse_ranges(ranges)
    n, seed = _check_count(n, "lhs", len(ranges)), _check_seed(seed)
    unit = qmc.LatinHypercube(d=len(ranges), seed=np.random.default_rng(seed)).random(n)
    return Design("lhs", ranges, n, seed, unit)


def sobol_design(ranges, n, seed=None) -> Design:
    """The first n points of a scrambled Sobol' sequence (``scipy.stats.qmc.Sobol``); for n
    not a power of 2 a warning names the nearest powers (the sequence is balanced only there)."""
    ranges = parse_ranges(ranges)
    n, seed = _check_count(n, "sobol", len(ranges)), _check_seed(seed)
    if not is_power_of_two(n):
        lo = 2 ** int(math.floor(math.log2(n)))
        warnings.warn(f"a Sobol' design of {n} points is not balanced (its low discrepancy holds "
                      f"for powers of 2: {lo} or {2 * lo}); the first {n} points are used",
                      UserWarning, stacklevel=2)
    return Design("sobol", ranges, n, seed, _quiet_sobol(len(ranges), seed, n))


def saltelli_design(ranges, n, seed=None) -> Design:
    """The Saltelli (2010) design of :func:`scipy.stats.sobol_indices` for first- and
    total-order indices: base size n (a power of 2, >= 4), n (d + 2) runs in blocks A, B,
    AB_1..AB_d.
    A and B are the two halves of one scrambled Sobol' sequence in 2d dimensions, as scipy
    samples them."""
    ranges = parse_ranges(ranges)
    d = len(ranges)
    n, seed = _check_count(n, "saltelli", d, d + 2), _check_seed(seed)
    check_saltelli_size(n)
    d = len(ranges)
    AB = _quiet_sobol(2 * d, seed, n)
    A, B = AB[:, :d], AB[:, d:]
    blocks = [A, B]
    for i in range(d):
        ABi = A.copy()
        ABi[:, i] = B[:, i]
        blocks.append(ABi)
    return Design("saltelli", ranges, n, seed, np.vstack(blocks))


BUILDERS = {"lhs": latin_hypercube, "sobol": sobol_design, "saltelli": saltelli_design}


def make_design(kind, ranges, n, seed=None) -> Design:
    """A design by name: "lhs", "sobol" or "saltelli" (:data:`DESIGNS`)."""
    if kind not in BUILDERS:
        raise ModelError(f"design must be one of {DESIGNS}, not {kind!r}")
    return BUILDERS[kind](ranges, n, seed)


def design_from_attrs(attrs) -> Design | None:
    """The design a sweep's Dataset attrs describe (None: the sweep had no design)."""
    text = attrs.get(DESIGN_ATTR)
    if text is None:
        return None
    spec = json.loads(text)
    ranges = {p: (lo, hi, scale) for p, lo, hi, scale in spec["ranges"]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)      # warned when it was made
        return make_design(spec["kind"], ranges, spec["n"], spec["seed"])


def parse_range_options(items, option="--range") -> dict:
    """``PATH=lo:hi`` or ``PATH=lo:hi:log`` options -> {path: (lo, hi[, "log"])} (checked by
    :func:`parse_ranges`); bad input raises ModelError naming the option and path."""
    out = {}
    for item in items or []:
        path, sep, text = item.partition("=")
        path = path.strip()
        parts = text.split(":")
        if not sep or not path or len(parts) not in (2, 3):
            raise ModelError(f"{option} expects PATH=lo:hi or PATH=lo:hi:log, got {item!r}")
        if path in out:
            raise ModelError(f"{option} {path} is given twice; give it once")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise ModelError(f"{option} {path}: {text!r} is not lo:hi (numbers)") from None
        if len(parts) == 3 and parts[2] not in SCALES:
            raise ModelError(f"{option} {path}: the scale after lo:hi must be one of {SCALES}, "
                             f"got {parts[2]!r}")
        out[path] = (lo, hi) if len(parts) == 2 else (lo, hi, parts[2])
    parse_ranges(out)
    return out
