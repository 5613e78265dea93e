"""Measure the shipped FMUs and write fmus/MEASUREMENTS.md (timings are machine dependent).

    python fmus/tools/measure.py [--skip-valgrind] [--out fmus/MEASUREMENTS.md]

1. ``hydroflex crosscheck`` of every shipped model and controller (FMI 2.0/3.0 x ME/CS): max
   deviation, validate_fmu problems, export time, fmpy and native wall time per simulated second;
2. valgrind memcheck (--leak-check=full) of fmus/tools/fmu_driver.c (no Python) on the loader and
   controller FMUs, FMI 2.0 and 3.0, ME and CS;
3. the lift-tilt closed loop (loader-prop, damping on, 10 s): native simulate_closed_loop, the
   exported controller FMU inside it (FMUController), and plant + controller FMUs co-simulated.
"""
from __future__ import annotations

import argparse
import json
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def crosschecks(fmu_dir: Path):
    """The summaries, and the FMUs they exported (kept in fmu_dir) by shipped name and version."""
    from hydroflex.fmi import SHIPPED_CONTROLLERS, crosscheck, crosscheck_controller
    from hydroflex.models import MODELS
    out, paths = [], {}
    for name in [*MODELS, *SHIPPED_CONTROLLERS]:
        print("crosscheck", name, flush=True)
        s = (crosscheck if name in MODELS else crosscheck_controller)(name, out_dir=fmu_dir)
        out.append(s)
        paths[name] = {v[0]: fmu_dir / e["fmu"] for v, e in s["results"].items()}
    return out, paths


def crosscheck_table(summaries) -> str:
    lines = ["| model | FMI | kind | max deviation (worst output) | target | validate_fmu | export [s] | "
             "fmpy wall/sim | native wall/sim |", "|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        native = s["native"]["rtf"] if "native" in s else None
        for version, e in s["results"].items():
            for kind in ("me", "cs"):
                r = e[kind]
                nat = native if native is not None else r["native_wall_time"] / s["t_end"]
                lines.append(f"| {s['model']} | {version} | {kind} | {r['max_deviation']:.2e} ({r['worst_output']}) | "
                             f"{r['target']:g} | {len(e['validation'])} problems | {e['export_time']:.1f} | "
                             f"{r['rtf']:.3g} | {nat:.3g} |")
    return "\n".join(lines)


CASES = [("loader-prop", "me", 1e-7, 40), ("loader-prop", "cs", 1e-3, 40), ("loader-digital", "me", 1e-7, 40),
         ("loader-digital", "cs", 1e-3, 40), ("prop-controller", "me", 0.005, 40),
         ("prop-controller", "cs", 0.005, 40), ("digital-controller", "me", 0.005, 40),
         ("digital-controller", "cs", 0.005, 40)]


def valgrind(paths):
    from fmpy import read_model_description
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        built = {}
        for name, kind, h, steps in CASES:
            for v in ("2", "3"):
                path = paths[name][v]
                d = tmp / f"{name}_{v}"
                if not d.exists():
                    zipfile.ZipFile(path).extractall(d)
                md = read_model_description(str(path))
                if v not in built:
                    built[v] = tmp / f"driver{v}"
                    from hydroflex.fmi.export import C_DIR    # the FMI 2.0 and 3.0 headers
                    subprocess.run(["gcc", "-O1", "-g", "-I", str(C_DIR), str(HERE / "fmu_driver.c"), "-o",
                                    str(built[v]), "-ldl"], check=True)
                so = next((d / "binaries").rglob("*.so"))
                cmd = ["valgrind", "--leak-check=full", "--errors-for-leak-kinds=all", "--error-exitcode=9",
                       str(built[v]), str(so), v, kind, md.guid, str(len(md.modelVariables)),
                       str(md.numberOfContinuousStates), repr(h), str(steps)]
                print(" ".join(cmd[:6]), "...", flush=True)
                t0 = time.perf_counter()
                p = subprocess.run(cmd, capture_output=True, text=True)
                err = p.stderr
                grab = lambda pat: (re.search(pat, err).group(1) if re.search(pat, err) else "?")
                rows.append(dict(fmu=path.name, kind=kind, steps=steps, h=h, rc=p.returncode,
                                 errors=grab(r"ERROR SUMMARY: (\d+) errors"),
                                 heap=grab(r"total heap usage: ([^\n]+)"),
                                 freed="All heap blocks were freed" in err,
                                 wall=time.perf_counter() - t0, out=p.stdout.strip()))
    return rows


def valgrind_table(rows) -> str:
    lines = ["| FMU | kind | calls | exit | errors | all heap blocks freed | heap usage |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['fmu']} | {r['kind']} | {r['steps']} steps of {r['h']:g} s, x2 instances | {r['rc']} | "
                     f"{r['errors']} | {'yes' if r['freed'] else 'NO'} | {r['heap']} |")
    return "\n".join(lines)


def closed_loop(paths):
    from hydroflex.discrete import simulate_closed_loop
    from hydroflex.experiments import plant, scenario
    from hydroflex.fmi import FMUController, cosimulate
    from hydroflex.machines.controllers import PROP_CONNECT, PROP_MEASURE
    from hydroflex.fmi import load_controller
    sc = scenario("lift-tilt")
    # the controller the FMU was exported from, with the same settings as the FMU runs (run_scenario
    # may choose other gains or tolerances)
    kw = dict(connect=PROP_CONNECT, measure=PROP_MEASURE, inputs=dict(sc.joystick), variables="outputs")
    native_ctrl = load_controller("prop-controller")
    simulate_closed_loop(plant("loader-prop"), native_ctrl, 1.0, 1e-3, **kw)     # compile and cache first
    import inspect
    t0 = time.perf_counter()
    native = simulate_closed_loop(plant("loader-prop"), native_ctrl, sc.t_end, 1e-3, **kw)
    rows = [(f"native simulate_closed_loop (engine {native.attrs.get('engine', 'casadi')})",
             time.perf_counter() - t0)]
    same = native                        # the CasADi engine: where a Python callback (the FMU) can go
    if "engine" in inspect.signature(simulate_closed_loop).parameters:
        simulate_closed_loop(plant("loader-prop"), native_ctrl, 1.0, 1e-3, engine="casadi", **kw)
        t0 = time.perf_counter()
        same = simulate_closed_loop(plant("loader-prop"), native_ctrl, sc.t_end, 1e-3, engine="casadi", **kw)
        rows.append(("native simulate_closed_loop (engine casadi, mapaccum)", time.perf_counter() - t0))
    ctrl = FMUController(paths["prop-controller"]["2"])
    simulate_closed_loop(plant("loader-prop"), ctrl, 1.0, 1e-3, **kw)
    t0 = time.perf_counter()
    imported = simulate_closed_loop(plant("loader-prop"), ctrl, sc.t_end, 1e-3, **kw)
    rows.append(("native plant + controller FMU (FMUController)", time.perf_counter() - t0))
    links = [("Ctl.lift_spool", "Plant.lift_valve.cmd.u"), ("Ctl.tilt_spool", "Plant.tilt_valve.cmd.u"),
             ("Plant.tilt_pA", "Ctl.tilt_pA"), ("Plant.tilt_pB", "Ctl.tilt_pB")]
    t0 = time.perf_counter()
    cos = cosimulate({"Ctl": paths["prop-controller"]["2"], "Plant": paths["loader-prop"]["2"]}, links,
                     t_end=sc.t_end, step=0.02, inputs={"Ctl.j_tilt": sc.joystick["j_tilt"]}, order=["Ctl", "Plant"])
    rows.append(("plant FMU + controller FMU, cosimulate, h = Ts", time.perf_counter() - t0))
    import numpy as np
    ref = native.interp(time=cos.time.values)
    dev_cos = max(float(np.max(np.abs(cos[f"Plant.{n}"].values - ref[n].values)) / np.ptp(native[n].values))
                  for n in ("azimuth", "tilt_pA", "tilt_pB", "tip_acc"))
    dev_imp = max(float(np.max(np.abs(imported[n].values - same[n].values)) / np.ptp(same[n].values))
                  for n in ("azimuth", "tilt_pA", "tilt_pB", "tip_acc"))
    return rows, sc.t_end, {"cosimulate": dev_cos, "FMUController": dev_imp}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(HERE.parent / "MEASUREMENTS.md"))
    ap.add_argument("--skip-valgrind", action="store_true")
    ap.add_argument("--json", help="also write every number to this JSON file")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        summaries, paths = crosschecks(Path(tmp))
        vg = [] if args.skip_valgrind or not shutil.which("valgrind") else valgrind(paths)
        loop, t_end, loop_dev = closed_loop(paths)
    head = f"""# Measurements of the shipped FMUs

Written by `python fmus/tools/measure.py` on {platform.machine()} Linux, Python {platform.python_version()}
({time.strftime('%Y-%m-%d')}). Timings are indicative: the machine was shared (2 cores, other jobs running).

## Cross-check (`hydroflex crosscheck NAME --json FILE`)

Plants: max deviation of any output from the native solver at rtol 1e-8, relative to the output's range
(ME: fmpy's CVode at the FMU's tolerance; CS: the FMU's solver, IDAS BDF or SDIRK4, at 1 ms communication steps).
Controllers: max deviation of any output or recorded signal from `Controller.simulate` relative to
max(1, max |signal|) (ME: time events; CS at Ts/2). `validate_fmu`: problems reported by
`fmpy.validation.validate_fmu`. Export: `export_model` / `export_fmu` wall time including gcc. wall/sim:
wall time per simulated second (the inverse of the real-time factor; < 1 is faster than real time).

{crosscheck_table(summaries)}

## valgrind (memcheck, `--leak-check=full --errors-for-leak-kinds=all`)

`fmus/tools/fmu_driver.c` (C, no Python) loads the FMU binary with dlopen and runs it: ME with explicit
Euler (time events in Event Mode), CS with doStep; an FMU state snapshot restored, a directional
derivative, an invalid value reference (must return fmi2Error/fmi3Error), two instances in a row.

{valgrind_table(vg) if vg else "(not run)"}

## The lift-tilt closed loop, loader-prop, damping on ({t_end:g} s)

| run | wall [s] | wall/sim |
|---|---|---|
""" + "\n".join(f"| {n} | {w:.2f} | {w / t_end:.3g} |" for n, w in loop) + f"""

Deviation from the native closed loop (max over azimuth, tilt_pA, tilt_pB, tip_acc, relative to the range):
FMUController against the CasADi engine (the same plant solver) {loop_dev['FMUController']:.2e};
cosimulate (the plant FMU's CS solver at 1e-7) against the default engine {loop_dev['cosimulate']:.2e}.

## Commands

    hydroflex crosscheck loader-prop --json loader-prop.json      # one row group of the first table
    hydroflex crosscheck prop-controller                          # a controller against Controller.simulate
    python fmus/tools/measure.py --json all.json                  # everything on this page (~12 min)
    gcc -I hydroflex/fmi/c fmus/tools/fmu_driver.c -o fmu_driver -ldl
    valgrind --leak-check=full --errors-for-leak-kinds=all fmu_driver BINARY.so 3 cs TOKEN NVR NX 0.001 40
"""
    Path(args.out).write_text(head)
    if args.json:
        Path(args.json).write_text(json.dumps({"crosscheck": summaries, "valgrind": vg,
                                               "closed_loop": loop, "loop_deviation": loop_dev},
                                              indent=1, default=str) + "\n")
    print(head)


if __name__ == "__main__":
    sys.exit(main())
