"""The main job: the thesis's headline experiment on both built-in loaders.

``hydroflex demo --out DIR``: lift-tilt (0.2 on the tilt joystick for 2 s), open loop vs load-
pressure feedback, on loader-prop (eq. 6.3) and loader-digital (eq. 6.5), each starting at
static equilibrium.  Writes per machine the overlay figure ``<machine>_lift-tilt.png`` and the
datasets ``<machine>_lift-tilt_<off|on>.nc``, the metrics table ``summary.md``, and prints it.
"""
from __future__ import annotations

import time
from pathlib import Path

from .atomic import atomic_write, check_output
from .results import to_netcdf

SIGNALS = [("azimuth", 1e3, "mrad", "boom bending (azimuth)"),
           ("tilt_v", 1e3, "mm/s", "tilt cylinder velocity"),
           ("tilt_pB", 1e-5, "bar", "tilt rod-side pressure"),
           ("tyre_front", 1e3, "mm", "front tyre deflection")]


def overlay_figure(runs, title):
    """Open loop vs damped (``runs[False]``, ``runs[True]``), one panel per signal of SIGNALS;
    the title wrapped to the figure's width."""
    import textwrap
    from matplotlib.figure import Figure
    fig = Figure(figsize=(8, 9))
    axes = fig.subplots(len(SIGNALS), 1, sharex=True)
    for ax, (name, f, unit, label) in zip(axes, SIGNALS):
        for damping, style in ((False, dict(color="0.45", lw=1.0, label="open loop")),
                               (True, dict(color="C3", lw=1.2, label="pressure feedback"))):
            ds = runs[damping]
            ax.plot(ds.time, ds[name] * f, **style)
        ax.set_ylabel(f"{label}\n[{unit}]", fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    # about 100 characters of 10 pt text fit the 8 inch width; wrap at 90 for the margins
    fig.suptitle(textwrap.fill(title, 90), fontsize=10)
    fig.tight_layout()
    return fig


def plot_overlay(runs, path, title):
    """:func:`overlay_figure` saved as PNG at ``path`` (through a temporary file)."""
    fig = overlay_figure(runs, title)
    with atomic_write(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path


def engine_line(ds) -> str:
    """Which engine ran a closed-loop Dataset, and where its SUNDIALS came from."""
    from .native import sundials_source
    if ds.attrs.get("engine") == "native":
        return f"engine: native (C, SUNDIALS IDAS with KLU from {sundials_source()})"
    return (f"engine: casadi ({ds.attrs.get('engine_note', 'the CasADi engine was asked for')}"
            "; several times slower than the native engine, docs/bench.md)")


def run_demo(out: Path, scenario: str = "lift-tilt"):
    from . import experiments as E
    from .progress import bar
    out = check_output(out, "out", directory=True)
    rows, files, sizes, engines = [], [], [], set()
    progress = bar(2 * len(E.MACHINES), f"demo {scenario}")
    for machine in E.MACHINES:
        t0 = time.perf_counter()
        model = E.plant(machine)
        sizes.append(f"{machine}: {len(model.states)} states, {len(model.algebraics)} algebraic "
                     f"variables, compiled in {time.perf_counter() - t0:.1f} s")
        found = {}
        rows += E.metrics_table([machine], [scenario], runs=found, progress=progress)
        runs = {damping: found[machine, scenario, damping] for damping in (False, True)}
        engines.update(engine_line(ds) for ds in runs.values())
        for damping, ds in runs.items():
            nc = out / f"{machine}_{scenario}_{'on' if damping else 'off'}.nc"
            to_netcdf(ds, nc)
            files.append(nc.name)
        png = plot_overlay(runs, out / f"{machine}_{scenario}.png",
                           f"{machine}, {scenario}: {E.SCENARIOS[scenario].description}")
        files.append(png.name)
    lines = [f"# hydroflex demo: {scenario}, open loop vs pressure feedback", "",
             E.SCENARIOS[scenario].description + "; both machines start at static equilibrium.",
             "", *[f"- {s}" for s in sizes], *[f"- {e}" for e in sorted(engines)], "",
             E.format_table(rows), "",
             "Metrics after the command stops (hydroflex.experiments); RTF: simulated time / "
             "wall time of the closed-loop run.", "", "files: " + ", ".join(files)]
    progress.close()
    text = "\n".join(lines)
    with atomic_write(out / "summary.md") as tmp:
        tmp.write_text(text + "\n")
    print(text)
    return rows
