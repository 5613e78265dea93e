"""Write the "Chapter 8 claims of issue 17" section of docs/experiments.md: the thesis's
statements on the digital machine that issue 17 addressed, each with the model's number from
a fresh run, the command that shows it, and whether it is reproduced.

    python docs/make_thesis_claims.py        (from the repository root; ~30 closed-loop runs,
                                              about a minute once the loops are built)

The section sits between the two markers below; docs/make_experiments_table.py keeps it.
"""
import json
import pathlib

import numpy as np

from hydroflex import experiments as E
from hydroflex.machines.loader import HYDRAULICS as H

BEGIN = "<!-- thesis claims (docs/make_thesis_claims.py) -->"
END = "<!-- end of thesis claims -->"
M = "loader-digital"
SWEEP = (1.0, 0.6, 0.5, 0.45, 0.35)          # tilt DFCU size factor
MOTION = (2.3, 4.0)                          # lower-tilt-fast after its ramp, to the stop


def m(ds):
    return json.loads(ds.attrs["metrics"])


def pct(on, off):
    return f"{100 * (on - off) / off:+.0f} %"


def opened(ds):
    return np.maximum(ds["digital.lift_logic.open"].values,
                      ds["digital.tilt_logic.open"].values) > 0.5


def lowering(params=None, name="lower-tilt-fast"):
    """Saturation figures of a tilt lowering, damping off and on."""
    out = {}
    for d in (False, True):
        ds = E.run_scenario(M, name, d, params=params)
        t = ds.time.values
        mo = (t >= MOTION[0]) & (t <= MOTION[1])
        eps = ds["digital.eps_cmd"].values
        out[d] = dict(q=float(ds["Q_meas"].values[mo].mean() * 6e4),
                      eps_peak=float(np.abs(eps[mo]).max()),
                      at_limit=E.saturation_fraction(eps, 1.0, where=mo),
                      starved=float(np.mean(ds["p_supply"].values[mo] < H["pm_p_fill"])),
                      late=m(ds)["rms_late"])
    return out


def section():
    # stand-by
    ds = E.run_scenario(M, "added-mass", False)
    t = ds.time.values
    gauge = (ds["p_supply"].values - H["tank_p"]) / 1e5
    sb = gauge[t >= 1.0]
    p_only = E.run_scenario(M, "added-mass", False, controller_params={"pump.ki_p": 0.0})
    droop = float(((p_only["p_supply"].values - H["tank_p"]) / 1e5)[t >= t[-1] - 1].mean())
    # tilt scenarios: which cylinder moves; the no-ramp lowering
    fast = E.run_scenario(M, "lower-tilt-fast", False)
    dx = {c: float(fast[f"{c}_x"][-1] - fast[f"{c}_x"][0]) for c in ("tilt", "lift")}
    noramp = {}
    for name in ("lower-tilt", "lower-tilt-noramp"):
        r = E.run_scenario(M, name, False)
        tt = r.time.values
        mo = (tt >= 2.0) & (tt <= 4.1)
        noramp[name] = (float(r["tilt_pA"].values[mo].min() / 1e5),
                        float(np.mean(r["digital.tilt_logic.to_A"].values[mo] < 0.5)))
    # saturation: default and the sweep
    sweep = {f: lowering(E.scaled_dfcu("tilt", f) if f != 1.0 else None) for f in SWEEP}
    clipped = lowering({"pump.eps_min": -0.5})
    sat = sweep[0.45]
    base = sweep[1.0]
    # vibration detection from rest
    ext = {}
    for name in ("added-mass", "impulse"):
        r = {d: E.run_scenario(M, name, d) for d in (False, True)}
        on = opened(r[True])
        tt = r[True].time.values
        ext[name] = dict(t_open=float(on.mean() * tt[-1]), first=float(tt[on][0]),
                         late=pct(m(r[True])["rms_late"], m(r[False])["rms_late"]),
                         tyre=pct(m(r[True])["rms_tyre_front"], m(r[False])["rms_tyre_front"]),
                         closed_off=not opened(r[False]).any())
    am, im = ext["added-mass"], ext["impulse"]
    rows = [
        ("8.1.2, 8.2", "the load is lifted and lowered with the tilt cylinder only",
         f"`lift-tilt`, `lower-tilt`, `lower-tilt-noramp`, `lower-tilt-fast` drive the tilt "
         f"joystick (lower-tilt-fast: tilt stroke {dx['tilt'] * 1e3:+.0f} mm, lift "
         f"{dx['lift'] * 1e3:+.2f} mm); the lift-cylinder cases are `lift-boom`, `lower-boom`, "
         f"`lower-boom-fast` (old names `lift`, `lower`, `lower-fast` still resolve)",
         "`hydroflex simulate loader-digital --scenario lower-tilt-fast`", "reproduced"),
        ("8.1.2, fig. 8.10", "without the ramp p_A drops to zero and the controller switches "
         "to pressing mode",
         f"min tilt p_A in the motion {noramp['lower-tilt-noramp'][0]:.1f} bar abs without the "
         f"ramp, {noramp['lower-tilt'][0]:.1f} with it; pressing-mode share "
         f"{100 * noramp['lower-tilt-noramp'][1]:.0f} %",
         "`hydroflex simulate loader-digital --scenario lower-tilt-noramp --damping off`",
         "partly: p_A falls further without the ramp, not to zero; no switch (the mode is "
         "chosen at engagement, when p_A still holds the load)"),
        ("6.2, 8.1.2, fig. 8.17", "stand-by pressure 30 bar with the valves closed",
         f"{sb.min():.2f}-{sb.max():.2f} bar above tank from 1 s on, {gauge[-1]:.2f} bar at "
         f"the end; proportional-only loop: {droop:.1f} bar (analytic droop 24.0)",
         "`hydroflex simulate loader-digital --scenario added-mass --damping off`",
         "reproduced (integral action in the pressure loop)"),
        ("4.1, Table 4.4", "friction per cylinder F_s, F_c, k_v, v_s",
         "each parallel pair, modelled as one cylinder of twice the area, has twice one "
         "cylinder's F_s, F_c, k_v (same v_s): F_f = 2 x eq. (4.5) on the raw forces",
         "`pytest -m slow tests/test_loader.py -k twice`", "reproduced"),
        ("8.2.2, fig. 8.22", "lowering at -0.5 the pump-motor flow saturates (gravity cannot "
         "push out more) and the damping loses its effect",
         f"default tilt DFCUs (20 mm^2 a path): eps_cmd peak {base[True]['eps_peak']:.2f}, at "
         f"its limit {100 * base[True]['at_limit']:.0f} %, flow-limited "
         f"{100 * base[True]['starved']:.0f} %, rms_late "
         f"{pct(base[True]['late'], base[False]['late'])} with damping; tilt DFCUs at 0.45 "
         f"(`lower-tilt-fast-small-valves`): eps_cmd at -1 {100 * sat[True]['at_limit']:.0f} % "
         f"of the motion, supply below the filling pressure {100 * sat[True]['starved']:.0f} %, "
         f"mean flow {sat[True]['q']:.1f} l/min for -30 asked, rms_late "
         f"{pct(sat[True]['late'], sat[False]['late'])} with damping",
         "`hydroflex simulate loader-digital --scenario lower-tilt-fast-small-valves "
         "--damping on`",
         "partly: only with tilt valves of half the default size or less (sweep below)"),
        ("6.2, 8.1.2", "the vibration detection can open the valves; the digital machine's "
         "external-force results resemble the proportional machine's",
         f"damping off: valves closed throughout; on: the tilt opens {am['first'] - 2:.2f} s "
         f"after the load for {am['t_open']:.2f} s (added-mass) and {im['t_open']:.2f} s "
         f"(impulse); rms_late {am['late']} / {im['late']}, front-tyre RMS {am['tyre']} / "
         f"{im['tyre']} (added-mass / impulse)",
         "`hydroflex simulate loader-digital --scenario added-mass --damping on`",
         "reproduced for the opening and the tyres; the added-mass boom residual is not "
         "smoother (as on loader-prop)"),
    ]
    lines = [BEGIN, "", "## Chapter 8 claims addressed by issue 17 (digital machine)", "",
             "Fresh runs of `python docs/make_thesis_claims.py`; the tables above come from "
             "`docs/make_experiments_table.py` and were not regenerated for these changes "
             "(pair friction doubled, stand-by integrator, vibration engagement from rest).",
             "", "| section, figure | thesis | model | command | status |",
             "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    lines += ["", "Saturation sweep: `lower-tilt-fast` (-0.5 on the tilt, 30 l/min asked of "
              "the pump-motor) with every tilt DFCU valve scaled by a factor (the thesis gives "
              "no valve size; `experiments.scaled_dfcu`); motion "
              f"{MOTION[0]}-{MOTION[1]} s, 'flow-limited' = supply below the pump-motor's "
              "filling pressure (0.8 bar abs).", "",
              "| DFCU factor | area a path [mm^2] | mean flow [l/min] | eps_cmd at limit "
              "(off / on) | flow-limited (on) | rms_late off [mrad] | on | change |",
              "|---|---|---|---|---|---|---|---|"]
    for f, r in sweep.items():
        lines.append(f"| {f:g} | {f * 31 * H['dfcu_A1'] * 1e6:.1f} | {r[True]['q']:.1f} | "
                     f"{100 * r[False]['at_limit']:.0f} % / {100 * r[True]['at_limit']:.0f} % | "
                     f"{100 * r[True]['starved']:.0f} % | {r[False]['late'] * 1e3:.4f} | "
                     f"{r[True]['late'] * 1e3:.4f} | {pct(r[True]['late'], r[False]['late'])} |")
    lines += ["", "Why: lowering, the load's pressure (p_A about 17 bar in the motion) must push "
              "the asked flow through the P-A path with the supply no lower than the "
              "pump-motor's inlet filling pressure. With 20 mm^2 it passes 30 l/min on about "
              "6 bar, so gravity keeps up and the damping term has room; from about half that "
              "area the path cannot pass 30 l/min on the ~16 bar available, the supply sits at "
              "the filling limit, the flow loop winds eps_cmd to -1 for nothing, and the "
              "vibration term, a few l/min either way, is lost in the saturation (0.5: partly "
              "saturated, the damped run oscillates more after the stop; 0.45 and below: "
              "damping without effect, as fig. 8.22). Limiting the motoring displacement "
              f"instead (eps_min = -0.5, default valves) leaves the flow at "
              f"{clipped[True]['q']:.1f} l/min and the damping working (rms_late "
              f"{pct(clipped[True]['late'], clipped[False]['late'])}): the vibration term's "
              "half-waves asking less motoring still pass, so that is not what the thesis "
              "saw.", "", END]
    return "\n".join(lines)


def insert(text, block):
    """``text`` with the marked block replaced by ``block`` (appended if absent)."""
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        return head + block + rest.split(END, 1)[1]
    return text.rstrip("\n") + "\n\n" + block + "\n"


if __name__ == "__main__":
    path = pathlib.Path(__file__).with_name("experiments.md")
    block = section()
    tmp = path.with_suffix(".md.tmp")
    tmp.write_text(insert(path.read_text(), block))
    tmp.replace(path)
    print(block)
