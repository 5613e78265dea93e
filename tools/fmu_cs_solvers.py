"""``python tools/fmu_cs_solvers.py OUT_DIR``: the FMU's two Co-Simulation solvers side by side
(issue 15). The loader-digital FMU (FMI 2.0), 10 s under fmpy, CS at a 20 ms communication step
with the IDAS BDF and with the SDIRK4, and ME: :func:`hydroflex.fmi.crosscheck` (deviation from
the native run, fmpy's wall time; it hands fmpy the model description it parsed once), then the
same fmpy runs again, interleaved, best of 3, wall and CPU time, without and with fmpy's own
parse of modelDescription.xml. The FMUs go to OUT_DIR/bdf and OUT_DIR/sdirk4."""
import json
import sys
import time

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu

from hydroflex.fmi import crosscheck
from hydroflex.model_cache import compiled_model

T_END, STEP = 10.0, 0.02


def input_table(inputs):
    """fmpy's table of crosscheck's piecewise-constant inputs (a repeated time at each step)."""
    times = sorted({0.0, T_END, *[x for d in inputs.values() for x in d["t"] if 0 < x < T_END]})
    rows = []
    def at(tk, side):
        return [d["v"][max(np.searchsorted(d["t"], tk, side=side) - 1, 0)] for d in inputs.values()]
    for k, tk in enumerate(times):
        held, before = at(tk, "right"), at(tk, "left")
        if 0 < k < len(times) - 1 and held != before:
            rows.append((tk, *before))
        rows.append((tk, *held))
    return np.array(rows, dtype=[("time", float)] + [(n, float) for n in inputs])


def main(out_dir):
    cm = compiled_model("loader-digital", "eliminate")
    rows, inputs = {}, None
    for solver in ("bdf", "sdirk4"):
        kinds = ("me", "cs") if solver == "bdf" else ("cs",)
        s = crosscheck(cm, fmi_versions=("2.0",), kinds=kinds, cs_step=STEP, dt=STEP, t_end=T_END,
                       out_dir=f"{out_dir}/{solver}", cs_solver=solver)
        inputs = s["inputs"]
        if solver == "bdf":
            print("native:", json.dumps(s["native"]))
        for kind in kinds:
            r = s["results"]["2.0"][kind]
            rows[f"cs-{solver}" if kind == "cs" else "me"] = dict(
                crosscheck_wall=r["wall_time"], max_dev=r["max_deviation"], worst=r["worst_output"],
                solver=r["solver"])
    table = input_table(inputs)
    fmus = {s: f"{out_dir}/{s}/{cm.name}_fmi2.fmu" for s in ("bdf", "sdirk4")}
    dirs = {s: extract(path, unzipdir=f"{out_dir}/{s}/x") for s, path in fmus.items()}
    descriptions = {s: read_model_description(path) for s, path in fmus.items()}
    runs = {"cs-bdf": ("bdf", "CoSimulation"), "cs-sdirk4": ("sdirk4", "CoSimulation"),
            "me": ("bdf", "ModelExchange")}
    for _ in range(3):
        for key, (s, kind) in runs.items():
            for tag, kw in (("", {"model_description": descriptions[s]}), ("_parse", {})):
                c0, w0 = time.process_time(), time.perf_counter()
                simulate_fmu(dirs[s], fmi_type=kind, stop_time=T_END, output_interval=STEP,
                             input=table, **kw)
                cpu, wall = time.process_time() - c0, time.perf_counter() - w0
                rows[key]["cpu" + tag] = min(cpu, rows[key].get("cpu" + tag, np.inf))
                rows[key]["wall" + tag] = min(wall, rows[key].get("wall" + tag, np.inf))
    print("| run | crosscheck wall [s] | wall [s] | CPU [s] | RTF wall | RTF CPU | "
          "with fmpy's XML parse: wall / CPU [s] | max dev / range (worst) |")
    print("|---|---|---|---|---|---|---|---|")
    for key, r in rows.items():
        print(f"| {key} | {r['crosscheck_wall']:.3f} | {r['wall']:.3f} | {r['cpu']:.3f} | "
              f"{T_END / r['wall']:.1f} | {T_END / r['cpu']:.1f} | {r['wall_parse']:.3f} / "
              f"{r['cpu_parse']:.3f} | {r['max_dev']:.2e} ({r['worst']}) |")
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "fmu_cs_solvers")
