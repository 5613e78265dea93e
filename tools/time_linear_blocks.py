"""CPU time of the three linear_blocks paths side by side in one process (issue 15).

    python tools/time_linear_blocks.py            # GBE n = 10/20/40 and both loaders
    python tools/time_linear_blocks.py --gbe 10 20 30 40 --loaders

GBE cantilever (hydroflex.bench.suite.gbe_cantilever): 2 s simulate at 1 ms output, each
path's model compiled once; the loaders: the lift-tilt scenario under their controllers
(experiments.run_scenario), whole call.  One warm-up per model, then ``--repeat`` rounds that
take the paths in turn (so a change of the machine's load hits them alike); the best CPU time
(time.process_time) of each is printed, with the path "auto" resolved to and the cost exponent
of the GBE rows.  A shortened form of the bench's case_linear_blocks (no FMUs).
"""
import argparse
import json
import time

import numpy as np

import hydroflex as hf
from hydroflex import experiments as E
from hydroflex.bench.suite import gbe_cantilever
from hydroflex.model_cache import compiled_model

MODES = ("eliminate", "solver", "auto")


def best_cpu(calls: dict, repeat: int) -> dict:
    """{key: best CPU seconds} over ``repeat`` rounds, each round calling every entry once."""
    for f in calls.values():
        f()                                                    # warm-up (integrator, C loop)
    best = {k: np.inf for k in calls}
    for _ in range(repeat):
        for k, f in calls.items():
            c0 = time.process_time()
            f()
            best[k] = min(best[k], time.process_time() - c0)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gbe", type=int, nargs="*", default=[10, 20, 40])
    ap.add_argument("--loaders", action="store_true", default=None)
    ap.add_argument("--no-loaders", dest="loaders", action="store_false")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cost = {m: {} for m in MODES}
    for n in args.gbe:
        s = gbe_cantilever(n)
        models, compile_s = {}, {}
        for mode in MODES:
            c0 = time.process_time()
            models[mode] = hf.compile_model(s, linear_blocks=mode)
            compile_s[mode] = time.process_time() - c0
        t = best_cpu({m: (lambda m=m: hf.simulate(models[m], 2.0, 1e-3, variables="outputs"))
                      for m in MODES}, args.repeat)
        for m in MODES:
            cost[m][n] = t[m]
        print(f"GBE n={n:3d}: " + ", ".join(f"{m} {t[m] * 1e3:7.1f} ms" for m in MODES)
              + f"; auto -> {models['auto'].stats['linear_blocks_resolved']}; "
              f"eliminate/solver {t['eliminate'] / t['solver']:.2f}, auto/solver "
              f"{t['auto'] / t['solver']:.2f}; compile CPU "
              + "/".join(f"{compile_s[m]:.1f}" for m in MODES) + " s", flush=True)
    if len(args.gbe) > 1:
        a, b = min(args.gbe), max(args.gbe)
        print(f"cost exponent n = {a}..{b}: " + ", ".join(
            f"{m} {np.log(cost[m][b] / cost[m][a]) / np.log(b / a):.2f}" for m in MODES))
    if args.loaders is not False:
        for machine in E.MACHINES:
            resolved = compiled_model(machine, "auto").stats["linear_blocks_resolved"]
            steps = {}

            def run(m, machine=machine):
                ds = E.run_scenario(machine, "lift-tilt", True, linear_blocks=m)
                steps[m] = json.loads(ds.attrs["solver_stats"])["nsteps"]
            t = best_cpu({m: (lambda m=m: run(m)) for m in MODES}, args.repeat)
            print(f"{machine} lift-tilt 10 s closed loop: " + ", ".join(
                f"{m} {t[m] * 1e3:.0f} ms ({steps[m]} steps)" for m in MODES)
                + f"; auto -> {resolved}; auto/eliminate {t['auto'] / t['eliminate']:.2f}, "
                f"solver/eliminate {t['solver'] / t['eliminate']:.2f}", flush=True)


if __name__ == "__main__":
    main()
