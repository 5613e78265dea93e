#!/usr/bin/env python3
"""A bitwise snapshot of what the compiler makes of every shipped model, to compare two trees.

    python3 tools/compile_snapshot.py OUT.npz                 # write a snapshot
    python3 tools/compile_snapshot.py OUT.npz --compare A.npz # write, then compare with A

To snapshot another tree (the code before a change), export it (``git archive``) into a
directory, link its ``components`` as ``hydroflex/components`` there, and run this script
with that directory first on ``PYTHONPATH`` from outside the worktree.

For each shipped model (``hydroflex models``) in each ``linear_blocks`` mode, and for the
reference stages (:func:`hydroflex.compile.compile_reference`, mode "eliminate"), it records
the compiled model's names (states, algebraics, inputs, parameters, variables, outputs, their
units and start values), the implicit equations in order, the compilation log, the pivots,
the generated functions' outputs (ode, alg, vars, out) and the Jacobian of [ode; alg] with
respect to [x; z] at three fixed random points near the start values, and a short
``simulate`` (0.05 s).  Numbers are compared by the bytes of their float64 arrays: equal
means bit for bit equal.  Each model is compiled from a fresh ``load_model`` in one process
(symbol numbering depends on the order, so the order is fixed); the disk model cache is off.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import warnings

import numpy as np

os.environ["HYDROFLEX_MODEL_CACHE"] = "0"

import casadi as ca  # noqa: E402

import hydroflex  # noqa: E402
from hydroflex import compile as hc  # noqa: E402
from hydroflex.models import MODELS, load_model  # noqa: E402

MODES = ("auto", "eliminate", "solver")
POINTS = 3
T_SIM, DT_SIM = 0.05, 0.01


def _points(model, rng):
    """POINTS argument tuples (t, x, z, u, p) near the start values (1 % of each scale)."""
    def near(fvs):
        v = np.array([fv.start for fv in fvs], float)
        s = np.array([fv.scale for fv in fvs], float)
        return v + 0.01 * s * rng.standard_normal(v.size)
    return [(float(rng.uniform(0, 1)), near(model.states), near(model.algebraics),
             near(model.inputs), model.param_values()) for _ in range(POINTS)]


def snapshot_model(model, label: str, simulate: bool) -> tuple[dict, dict]:
    """(meta, arrays) of one compiled model."""
    fv = lambda vs: [(v.path, v.unit, v.start.hex()) for v in vs]
    meta = {"states": fv(model.states), "algebraics": fv(model.algebraics),
            "inputs": fv(model.inputs), "params": fv(model.params),
            "variables": [v.path for v in model.variables], "outputs": model.outputs,
            "residual_eqs": [(e.origin, e.text, e.level) for e in model.residual_eqs],
            "log": model.log, "pivot_names": [list(map(str, p)) for p in model.pivot_names],
            "steady_hints": [list(map(str, h)) for h in model.steady_hints],
            "stats": {k: repr(v) for k, v in model.stats.items() if k not in ("seconds",)},
            "x": str(model.x), "z": str(model.z), "u": str(model.u), "p": str(model.p)}
    arrays = {}
    rng = np.random.default_rng(20261224)
    xz = ca.vertcat(model.x, model.z)
    jac = ca.Function("jac_xz", [model.t, model.x, model.z, model.u, model.p],
                      [ca.densify(ca.jacobian(ca.vertcat(model.ode, model.alg), xz))])
    fns = {n: model.function(n) for n in ("ode", "alg", "vars", "out")}
    fns["jac"] = jac
    for k, args in enumerate(_points(model, rng)):
        for n, f in fns.items():
            arrays[f"{label}/{n}/{k}"] = np.asarray(f(*args), float)
    if model.pivot_exprs.numel():
        piv = ca.Function("pivot_ratios", [model.t, model.x, model.z, model.u, model.p],
                          [ca.densify(model.pivot_exprs)])
        arrays[f"{label}/pivots/0"] = np.asarray(piv(*_points(model, rng)[0]), float)
    if simulate:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = hydroflex.simulate(model, T_SIM, DT_SIM)
        for name in sorted(res.data_vars):
            arrays[f"{label}/sim/{name}"] = np.asarray(res[name].values, float)
    return meta, arrays


def snapshot() -> tuple[dict, dict]:
    meta, arrays = {}, {}
    for name in MODELS:
        for mode in MODES:
            label = f"{name}:{mode}"
            m, a = snapshot_model(hc.compile_model(load_model(name), linear_blocks=mode), label,
                                  simulate=True)
            meta[label], arrays = m, {**arrays, **a}
            print(f"{label}: {len(a)} arrays", file=sys.stderr, flush=True)
        label = f"{name}:reference"
        m, a = snapshot_model(hc.compile_reference(load_model(name), linear_blocks="eliminate"),
                              label, simulate=False)
        meta[label], arrays = m, {**arrays, **a}
        print(f"{label}: {len(a)} arrays", file=sys.stderr, flush=True)
    return meta, arrays


def digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()


def compare(new: str, old: str) -> int:
    """Print every difference; the number of differences."""
    A, B = np.load(old, allow_pickle=False), np.load(new, allow_pickle=False)
    ma, mb = json.loads(str(A["__meta__"])), json.loads(str(B["__meta__"]))
    bad = 0
    for label in sorted(set(ma) | set(mb)):
        for key in sorted(set(ma.get(label, {})) | set(mb.get(label, {}))):
            if ma.get(label, {}).get(key) != mb.get(label, {}).get(key):
                print(f"DIFF {label} {key}")
                bad += 1
    keys = sorted((set(A.files) | set(B.files)) - {"__meta__"})
    for k in keys:
        if k not in A.files or k not in B.files:
            print(f"MISSING {k} in {'old' if k not in A.files else 'new'}")
            bad += 1
        elif A[k].shape != B[k].shape or digest(A[k]) != digest(B[k]):
            print(f"DIFF {k}")
            bad += 1
    print(f"{len(keys)} arrays and {sum(len(v) for v in ma.values())} records compared: "
          f"{bad} differences")
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--compare", metavar="OLD")
    args = ap.parse_args(argv)
    meta, arrays = snapshot()
    tmp = args.out + ".part.npz"
    np.savez(tmp, __meta__=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    os.replace(tmp, args.out)
    print(f"wrote {args.out}: {len(arrays)} arrays", file=sys.stderr)
    return 1 if args.compare and compare(args.out, args.compare) else 0


if __name__ == "__main__":
    sys.exit(main())
