#!/usr/bin/env python3
"""Where a whole call's time goes, beside the model's own cost (issue 15): CPU time, the
smallest of ``--repeat`` warm calls (a shared machine inflates wall time; compare ratios taken
in one run).

    python3 tools/overhead.py loop      # loader-digital, loader-prop lift-tilt under control
    python3 tools/overhead.py rig       # rig simulate() against the hand-written CVODES call

``loop``: the whole run_scenario call split into the native integration (NativeLoop.run), the
outputs evaluated in C on the output grid (ColumnFunction) and the rest (Python: inputs, the
initial point, the Dataset, the metrics). ``rig``: simulate() (outputs only: x, v, p at every
point, and every variable) against ``references.rig_casadi_run``, the hand-written call giving
the same outputs at the same points as numpy, and against the same call through a DM; for the
simulate() rows also the CPU time of the whole call beyond its own integrator call (the Python
around it: checks, initial point, Dataset), the part a shared machine's load disturbs least."""
import argparse
import time

import numpy as np


def _timed(cls, name, into, tag):
    f = getattr(cls, name)

    def wrapper(*args, **kw):
        t0 = time.process_time()
        try:
            return f(*args, **kw)
        finally:
            into[tag] = into.get(tag, 0.0) + time.process_time() - t0
    setattr(cls, name, wrapper)


def loop(repeat, machines=("loader-digital", "loader-prop")):
    from hydroflex import experiments as E
    from hydroflex import native
    spent = {}
    _timed(native.NativeLoop, "run", spent, "run")
    _timed(native.ColumnFunction, "__call__", spent, "outputs")
    for machine in machines:
        E.run_scenario(machine, "lift-tilt", True)           # build and warm up
        rows = []
        for _ in range(repeat):
            spent.clear()
            t0 = time.process_time()
            E.run_scenario(machine, "lift-tilt", True)
            total = time.process_time() - t0
            rows.append((total, spent["run"], spent["outputs"],
                         total - spent["run"] - spent["outputs"]))
        best = [1e3 * min(r[i] for r in rows) for i in range(4)]
        print(f"{machine}: whole call {best[0]:.1f} ms (RTF {1e4 / best[0]:.0f}); native run "
              f"{best[1]:.1f} ms, outputs in C {best[2]:.1f} ms, the rest (Python) "
              f"{best[3]:.1f} ms")


def rig(repeat):
    import hydroflex
    from hydroflex.bench import references as ref
    system = hydroflex.load_model("rig")
    model = hydroflex.compile_model(system)
    F, scale = ref.rig_casadi_integrator(rtol=1e-6, atol=1e-6)
    x0 = np.array(ref.RIG_START) / scale
    tol = dict(rtol=1e-6, atol=1e-6)
    cases = {
        "hand-written (rig_casadi_run)": lambda: ref.rig_casadi_run(F, scale),
        "hand-written through a DM": lambda: F(x0=x0)["xf"].full() * scale[:, None],
        "simulate(outputs)": lambda: hydroflex.simulate(model, 10.0, 1e-3, variables="outputs",
                                                        **tol),
        "simulate() all variables": lambda: hydroflex.simulate(model, 10.0, 1e-3, **tol),
        "simulate(System)": lambda: hydroflex.simulate(system, 10.0, 1e-3, **tol)}
    from hydroflex import integrate
    spent = {}
    _timed(integrate, "call_dense", spent, "integrator")    # simulate's own integrator call
    times = {k: [] for k in cases}
    beyond = {k: [] for k in cases}
    for f in cases.values():
        f()
    for _ in range(repeat):                  # interleaved: the machine's load hits all alike
        for k, f in cases.items():
            spent.clear()
            t0 = time.process_time()
            f()
            times[k].append(time.process_time() - t0)
            beyond[k].append(times[k][-1] - spent.get("integrator", 0.0))
    hand = min(times["hand-written (rig_casadi_run)"])
    med = float(np.median(times["hand-written (rig_casadi_run)"]))
    for k, v in times.items():
        extra = (f"; beyond its integrator call {1e3 * min(beyond[k]):.2f} ms (median "
                 f"{1e3 * float(np.median(beyond[k])):.2f})" if k.startswith("simulate") else "")
        print(f"{k:32s} {1e3 * min(v):6.2f} ms   {min(v) / hand:.2f}x the hand-written call "
              f"(medians {float(np.median(v)) / med:.2f}x){extra}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["loop", "rig"])
    ap.add_argument("--repeat", type=int, default=None)
    a = ap.parse_args()
    loop(a.repeat or 8) if a.what == "loop" else rig(a.repeat or 40)
