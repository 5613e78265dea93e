"""The main job: simulate the built-in default model, write its plot, CSV and a summary."""
from __future__ import annotations

import time
from pathlib import Path

from .compile import compile_model
from .models import load_model
from .results import to_csv
from .simulate import simulate


def plot_outputs(ds, path, title):
    """One panel per declared output over time, saved as PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .results import output_names
    names = output_names(ds)
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(8, 2.2 * len(names)))
    for ax, name in zip(axes if len(names) > 1 else [axes], names):
        ax.plot(ds.time, ds[name])
        ax.set_ylabel(f"{name} [{ds[name].attrs.get('units', '')}]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    import textwrap
    fig.suptitle(textwrap.fill(title, 90), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_demo(out: Path, model_name: str = "rig"):
    out.mkdir(parents=True, exist_ok=True)
    system = load_model(model_name)
    t0 = time.perf_counter()
    model = compile_model(system)
    t_compile = time.perf_counter() - t0
    ds = simulate(system, 10.0, 1e-3)
    ds_a = simulate(system, 10.0, 1e-3, params={"orifice.A": 2e-5})
    csv = to_csv(ds, out / f"{model_name}.csv")
    ds.to_netcdf(out / f"{model_name}.nc")
    png = plot_outputs(ds, out / f"{model_name}.png", f"{model_name}: {system.description}")
    lines = [f"# hydroflex demo: {model_name}", "",
             f"{len(model.states)} states, {len(model.algebraics)} algebraic variables after "
             f"compilation (compiled in {t_compile:.3f} s); 10 s simulated in "
             f"{ds.attrs['wall_time'] * 1e3:.1f} ms with {ds.attrs['solver'].upper()}", "",
             "| output | t = 0 | t = 10 s (orifice.A = 1e-5) | t = 10 s (orifice.A = 2e-5) |",
             "|---|---|---|---|"]
    for name in ("x", "v", "p"):
        u = ds[name].attrs["units"]
        lines.append(f"| {name} [{u}] | {float(ds[name][0]):.6g} | {float(ds[name][-1]):.6g} | "
                     f"{float(ds_a[name][-1]):.6g} |")
    lines += ["", f"files: {csv.name}, {model_name}.nc, {png.name}"]
    text = "\n".join(lines)
    (out / "summary.md").write_text(text + "\n")
    print(text)
    return ds
