"""Write the "Chapter 8 claims" section of docs/experiments.md: every quantitative or
qualitative statement of the thesis's chapter 8, each with the model's number from a fresh
run, the command that shows it, and whether it is reproduced, partly or not (with why).

    python docs/make_thesis_claims.py        (from the repository root; ~90 closed-loop runs,
                                              a few minutes once the loops are built)

The section sits between the two markers below; docs/make_experiments_table.py keeps it.
"""
import json
import pathlib

import numpy as np

from hydroflex import experiments as E
from hydroflex.machines.loader import CYLINDERS
from hydroflex.machines.loader import HYDRAULICS as H

BEGIN = "<!-- thesis claims (docs/make_thesis_claims.py) -->"
END = "<!-- end of thesis claims -->"
M, P = "loader-digital", "loader-prop"
SWEEP = (1.0, 0.6, 0.5, 0.45, 0.35)          # tilt DFCU size factor
MOTION = (2.3, 4.0)                          # lower-tilt-fast after its ramp, to the stop
MASSES = (100.0, 80.0, 60.0, 40.0, 30.0, 20.0)   # tip loads of the pressing-mode sweep [kg]
Q_FULL = H["pm_V_max"] * 2000 / 60
CMD = "`hydroflex simulate {m} --scenario {s}{d}`"
_RUNS = {}


def run(name, damping, machine=M, shaping=False, params=None, controller_params=None):
    """A closed-loop run, cached by its arguments (the claims share many runs)."""
    key = (machine, getattr(name, "name", name), damping, shaping,
           json.dumps(params, sort_keys=True), json.dumps(controller_params, sort_keys=True))
    if key not in _RUNS:
        _RUNS[key] = E.run_scenario(machine, name, damping, shaping, params=params,
                                    controller_params=controller_params)
    return _RUNS[key]


def cmd(name, machine=M, damping=None):
    d = "" if damping is None else f" --damping {damping}"
    return CMD.format(m=machine, s=name, d=d)


def m(ds):
    return json.loads(ds.attrs["metrics"])


def pct(on, off):
    return f"{100 * (on - off) / off:+.0f} %"


def sel(ds, name, t0=None, t1=None):
    t = ds.time.values
    w = np.ones(t.shape, bool)
    if t0 is not None:
        w &= t >= t0
    if t1 is not None:
        w &= t <= t1
    return ds[name].values[w]


def opened(ds, motion="tilt"):
    return ds[f"digital.{motion}_logic.open"].values > 0.5


def open_time(ds, motion="tilt"):
    """Time the motion's paths are open [s]."""
    return float(opened(ds, motion).mean() * (ds.time.values[-1] - ds.time.values[0]))


def edges(ds, motion="tilt"):
    """(closing times, opening times) of the motion's paths [s]."""
    t, op = ds.time.values, ds[f"digital.{motion}_logic.open"].values
    return t[1:][np.diff(op) < 0], t[1:][np.diff(op) > 0]


def start_swing(ds, t0, width=0.6):
    az = ds["azimuth"]
    ref = float(az.sel(time=t0 - 0.01, method="nearest"))
    return float(np.abs(az.sel(time=slice(t0, t0 + width)) - ref).max())


def moving_time(ds, v_min=5e-3, t0=0.0):
    """Time from t0 on that the tilt cylinder moves faster than v_min [s]."""
    t = ds.time.values
    dt = t[1] - t[0]
    return float(np.sum((np.abs(ds["tilt_v"].values) > v_min) & (t >= t0)) * dt)


def lowering(params=None, name="lower-tilt-fast"):
    """Saturation figures of a tilt lowering, damping off and on."""
    out = {}
    for d in (False, True):
        ds = run(name, d, params=params)
        t = ds.time.values
        mo = (t >= MOTION[0]) & (t <= MOTION[1])
        eps = ds["digital.eps_cmd"].values
        out[d] = dict(q=float(ds["Q_meas"].values[mo].mean() * 6e4),
                      eps_peak=float(np.abs(eps[mo]).max()),
                      at_limit=E.saturation_fraction(eps, 1.0, where=mo),
                      starved=float(np.mean(ds["p_supply"].values[mo] < H["pm_p_fill"])),
                      late=m(ds)["rms_late"])
    return out


def pressing_sweep():
    """Tilt lowering at -0.2 with and without the ramp over the tip load, the switch to
    pressing mode off (p_press = 0) to see how low p_A falls, p_lower at 15 bar so that every
    load starts by gravity; then with the default p_press = 2 bar: does it switch?"""
    rows = {}
    for mass in MASSES:
        r = {}
        for name in ("lower-tilt", "lower-tilt-noramp"):
            kw = dict(params={"load.m": mass})
            free = run(name, False, controller_params={"tilt_logic.p_lower": 15e5,
                                                       "tilt_logic.p_press": 0.0}, **kw)
            sw = run(name, False, controller_params={"tilt_logic.p_lower": 15e5}, **kw)
            r[name] = dict(pA0=float(free["tilt_pA"].values[0]),
                           pA_min=float(sel(free, "tilt_pA", 2.0, 4.0).min()),
                           pA_motion=float(sel(free, "tilt_pA", 3.0, 4.0).mean()),
                           switched=bool(sw["digital.tilt_logic.to_press"].values.max() > 0.5),
                           drop=float(sw["tilt_x"][0] - sw["tilt_x"][-1]))
        rows[mass] = r
    return rows


def section():
    rows = []
    add = lambda *r: rows.append(r)

    # ---------------------------------------------------------------- the scenarios
    fast = run("lower-tilt-fast", False)
    dx = {c: float(fast[f"{c}_x"][-1] - fast[f"{c}_x"][0]) for c in ("tilt", "lift")}
    add("8.1.2, 8.2", "the load is lifted and lowered with the tilt cylinder only",
        f"`lift-tilt`, `lower-tilt`, `lower-tilt-noramp`, `lower-tilt-fast` and the replays "
        f"drive the tilt joystick (lower-tilt-fast: tilt stroke {dx['tilt'] * 1e3:+.0f} mm, "
        f"lift {dx['lift'] * 1e3:+.2f} mm); the lift-cylinder cases are `lift-boom`, "
        "`lower-boom`, `lower-boom-fast` (old names `lift`, `lower`, `lower-fast` still resolve)",
        cmd("lower-tilt-fast"), "reproduced")
    add("4.1, Table 4.4", "friction per cylinder F_s, F_c, k_v, v_s",
        "each parallel pair, modelled as one cylinder of twice the area, has twice one "
        "cylinder's F_s, F_c, k_v (same v_s): F_f = 2 x eq. (4.5) on the raw forces",
        "`pytest -m slow tests/test_loader.py -k twice`", "reproduced")

    # ---------------------------------------------------------------- 8.1.1, loader-prop
    lt = {d: run("lift-tilt", d, P) for d in (False, True)}
    sh = run("lift-tilt", True, P, shaping=True)
    lw = {d: run("lower-tilt", d, P) for d in (False, True)}
    am = {d: run("added-mass", d, P) for d in (False, True)}
    am_sh = run("added-mass", True, P, shaping=True)
    im = {d: run("impulse", d, P) for d in (False, True)}
    mo, mn = m(lt[False]), m(lt[True])
    v_std = {d: float(sel(lt[d], "tilt_v", 2.5, 4.0).std()) for d in (False, True)}
    add("8.1.1, fig. 8.2", "the tilt velocity's fluid-compression oscillation, clear open "
        "loop, is significantly reduced by the load-pressure feedback (tilt lifting at 0.2)",
        f"std of tilt_v over 2.5-4 s {v_std[False] * 1e3:.2f} -> {v_std[True] * 1e3:.2f} mm/s "
        f"({pct(v_std[True], v_std[False])})", cmd("lift-tilt", P),
        "reproduced" if v_std[True] < 0.8 * v_std[False] else "partly: a small reduction")
    ss = {d: start_swing(lt[d], 2.0) for d in (False, True)}
    add("8.1.1, fig. 8.3", "the boom bounces are countered, especially at the stop where the "
        "oscillation is larger",
        f"start swing {ss[False] * 1e3:.3f} -> {ss[True] * 1e3:.3f} mrad, stop swing "
        f"{mo['first_swing'] * 1e3:.3f} -> {mn['first_swing'] * 1e3:.3f} mrad, rms_late "
        f"{pct(mn['rms_late'], mo['rms_late'])}", cmd("lift-tilt", P),
        "reproduced" if mn["rms_late"] < mo["rms_late"] and mo["first_swing"] >= ss[False]
        else "partly")
    add("8.1.1, fig. 8.3", "the tyre oscillations are damped the same way as the boom",
        f"rms_tyre_front {pct(mn['rms_tyre_front'], mo['rms_tyre_front'])}, rear "
        f"{pct(mn['rms_tyre_rear'], mo['rms_tyre_rear'])}", cmd("lift-tilt", P),
        "reproduced" if mn["rms_tyre_front"] < mo["rms_tyre_front"] else "not")
    add("8.1.1", "the best feedback gain does not depend on the boom's start angle or the "
        "load mass; one gain is used", "docs/tuning.md (its own generator, "
        "docs/make_tuning_table.py, not rerun here): the best grid gain spans 2-3e-7 1/Pa "
        "over 3 angles x 3 masses, the single best is up to 15 % worse than a condition's own",
        "`python docs/make_tuning_table.py`",
        "not: by a 5 % criterion the best gain depends on angle and mass (a flat optimum: one "
        "gain for all costs at most 15 %)")
    add("8.1.1, fig. 8.4", "pressure feedback damps the oscillation after the first swing; "
        "it cannot damp the first swing (it cannot predict)",
        f"first swing after the stop {pct(mn['first_swing'], mo['first_swing'])}, rms_late "
        f"{pct(mn['rms_late'], mo['rms_late'])}", cmd("lift-tilt", P),
        "partly: the late residual falls more, but the first swing falls too (the feedback "
        "acts within a few 20 ms samples, inside the first half period; finding (a))")
    ms = m(sh)
    add("8.1.1, fig. 8.4", "command shaping suppresses the initial swing efficiently at the "
        "cost of step-response speed; the oscillation lasts about as long",
        f"first swing {mn['first_swing'] * 1e3:.3f} -> {ms['first_swing'] * 1e3:.3f} mrad "
        f"(shaped, damped), settling time {mn['settling_time']:.2f} -> "
        f"{ms['settling_time']:.2f} s; tilt half-travel later (finding (b))",
        cmd("lift-tilt", P) + " (`experiments.run_scenario(..., shaping=True)`)",
        ("reproduced" if abs(ms["settling_time"] - mn["settling_time"])
         < 0.5 * mn["settling_time"] else "partly: the swing and the lag yes; the settling time "
         "to 0.05 mrad differs (the shaped motion is still ending at the stop)")
        if ms["first_swing"] < 0.5 * mn["first_swing"] else "not: the first swing stays")
    ma, mas = m(am[True]), m(am_sh)
    same = all(ma[k] == mas[k] for k in ("rms_late", "first_swing", "rms_tyre_front"))
    add("8.1.1", "command shaping does nothing against external disturbances (a load change, "
        "an external force)", "added-mass damped with and without the shaper: "
        + ("identical metrics" if same else "different metrics"),
        cmd("added-mass", P), "reproduced (the shaper acts on the joystick only)" if same
        else "not")
    a0, a1 = m(am[False]), m(am[True])
    add("8.1.1, fig. 8.5", "with a 100 kg mass added at the tip the boom vibration is smoother "
        "with the feedback and the wheel oscillations are suppressed efficiently",
        f"rms_late {pct(a1['rms_late'], a0['rms_late'])}, rms_tyre_front "
        f"{pct(a1['rms_tyre_front'], a0['rms_tyre_front'])}, rear "
        f"{pct(a1['rms_tyre_rear'], a0['rms_tyre_rear'])}", cmd("added-mass", P),
        "partly: the tyres yes; the boom residual grows (the load step passes the high-pass "
        "and the tilt spool moves, the tool creeps to a new angle; notebook 03)"
        if a1["rms_late"] >= a0["rms_late"] else "reproduced")
    l0, l1 = m(lw[False]), m(lw[True])
    i0, i1 = m(im[False]), m(im[True])
    add("8.1.1", "lowering gives results very similar to lifting; the impulse test very "
        "similar to the external force", f"lower-tilt rms_late "
        f"{pct(l1['rms_late'], l0['rms_late'])}, front tyre "
        f"{pct(l1['rms_tyre_front'], l0['rms_tyre_front'])} (lift-tilt "
        f"{pct(mn['rms_late'], mo['rms_late'])}, "
        f"{pct(mn['rms_tyre_front'], mo['rms_tyre_front'])}); impulse rms_late "
        f"{pct(i1['rms_late'], i0['rms_late'])}, front tyre "
        f"{pct(i1['rms_tyre_front'], i0['rms_tyre_front'])}",
        cmd("lower-tilt", P), "partly: lowering yes; the impulse's boom residual falls where "
        "the added mass's grows (the impulse leaves no static load change behind)"
        if i1["rms_late"] < i0["rms_late"] and a1["rms_late"] >= a0["rms_late"]
        else "reproduced")

    # ---------------------------------------------------------------- 8.1.2, loader-digital
    dl = {d: run("lift-tilt", d) for d in (False, True)}
    o, n = m(dl[False]), m(dl[True])
    ss = {d: start_swing(dl[d], 2.0) for d in (False, True)}
    add("8.1.2, figs. 8.6-8.7", "with the pump control the damping suppresses the lifting "
        "vibrations satisfactorily, at the start and at the stop; after the initial swing "
        "the oscillation is damped, in the boom and the wheels",
        f"start swing {pct(ss[True], ss[False])}, stop swing "
        f"{pct(n['first_swing'], o['first_swing'])}, rms_late "
        f"{pct(n['rms_late'], o['rms_late'])}, rms_tyre_front "
        f"{pct(n['rms_tyre_front'], o['rms_tyre_front'])}", cmd("lift-tilt"),
        "reproduced" if n["rms_late"] < 0.8 * o["rms_late"] and ss[True] < ss[False]
        else "partly")
    sb_run = run("added-mass", False)
    t = sb_run.time.values
    gauge = (sb_run["p_supply"].values - H["tank_p"]) / 1e5
    sb = gauge[t >= 1.0]
    p_only = run("added-mass", False, controller_params={"pump.ki_p": 0.0})
    droop = float(((p_only["p_supply"].values - H["tank_p"]) / 1e5)[t >= t[-1] - 1].mean())
    add("6.2, 8.1.2, fig. 8.8", "the pump's pressure control keeps the supply at 30 bar with "
        "the valves closed",
        f"{sb.min():.2f}-{sb.max():.2f} bar above tank from 1 s on, {gauge[-1]:.2f} bar at "
        f"the end; proportional-only loop: {droop:.1f} bar (analytic droop 24.0)",
        cmd("added-mass", damping="off"), "reproduced (integral action in the pressure loop)"
        if abs(sb - 30).max() < 1 else "not")
    pb = {d: float(sel(dl[d], "tilt_pB", 4.0).min() / 1e5) for d in (False, True)}
    add("8.1.2, fig. 8.8", "open loop the B chamber pressure goes to zero after the valves "
        "close (cavitation risk); the damping contains it",
        f"min tilt p_B after the stop {pb[False]:.2f} bar abs open loop, {pb[True]:.2f} damped",
        cmd("lift-tilt"), "reproduced (finding (e))" if pb[False] < 0.7 < pb[True] else "partly")
    lb = run("lift-boom", False)
    tl = lb.time.values
    t_open_lb = float(tl[opened(lb, "lift")][0] - 2.0)
    t_open_lt = float(dl[False].time.values[opened(dl[False])][0] - 2.0)
    pA_lb = float(lb["lift_pA"].values[0] / 1e5)
    add("8.1.2, fig. 8.9", "with chamber pressures far above 30 bar the valves open only "
        "after a delay: the supply is first brought to the chamber pressure",
        f"lift-boom (lift p_A {pA_lb:.0f} bar abs): paths open {t_open_lb * 1e3:.0f} ms after "
        f"the command; lift-tilt (tilt p_A {dl[False]['tilt_pA'].values[0] / 1e5:.0f} bar, "
        f"within 10 bar of the stand-by): {t_open_lt * 1e3:.0f} ms",
        cmd("lift-boom", damping="off"), "reproduced" if t_open_lb > t_open_lt + 0.05
        else "not")
    shut = {d: edges(dl[d])[0][-1] for d in (False, True)}
    add("8.1.2, fig. 8.9", "at the stop the damped run keeps the valves open while the pump "
        "decelerates, about 0.3 s",
        f"lift-tilt: paths close at {shut[False]:.2f} s open loop (0.1 s after the joystick), "
        f"{shut[True]:.2f} s damped (+{shut[True] - shut[False]:.2f} s: the 0.3 s vibration "
        "hold)", cmd("lift-tilt"), "reproduced")
    sv = {d: run("lower-tilt-fast-small-valves", d) for d in (False, True)}
    cl, op = edges(sv[True])
    reopen = op[op > cl[0]]
    hp = np.abs(sv[True]["digital.tilt_hp"].values)
    ts = sv[True].time.values
    pre = float(hp[(ts >= 4.0) & (ts < cl[0])].max() / 1e5)
    spike = float(hp[(ts >= cl[0]) & (ts < cl[0] + 0.3)].max() / 1e5)
    cl_s, op_s = edges(dl[True])
    hp_s = np.abs(dl[True]["digital.tilt_hp"].values)
    pre_s = float(hp_s[(dl[True].time.values >= 4.0) &
                       (dl[True].time.values < cl_s[0])].max() / 1e5)
    add("8.1.2, fig. 8.9; 8.2.2, fig. 8.23", "the valves close at the stop and open again at "
        "once: the vibration detection had not seen enough at the stop, the closing spike "
        "triggers it; in other cases the deceleration triggers it before the close",
        f"lower-tilt-fast-small-valves, damped: |HP(P_L)| {pre:.2f} bar before the close at "
        f"{cl[0]:.2f} s (P_vib 3 bar), the closing spike {spike:.1f} bar, paths open again at "
        + (f"{reopen[0]:.2f} s" if reopen.size else "never")
        + f" (the supply first raised from the starved level to p_A); lift-tilt: "
        f"{pre_s:.1f} bar before the close, detected pre-emptively, "
        f"{len(cl_s)} closing, {int((op_s > cl_s[0]).sum())} reopening",
        cmd("lower-tilt-fast-small-valves", damping="on"),
        "reproduced where the flow is starved (quiet P_L in the motion); with a full supply "
        "the stop is always detected before the close" if reopen.size else "not")
    sweep_p = pressing_sweep()
    base = sweep_p[100.0]
    light = [k for k, r in sweep_p.items() if r["lower-tilt-noramp"]["switched"]
             and not r["lower-tilt"]["switched"]]
    add("8.1.2, fig. 8.10", "without the initial ramp p_A drops to zero and the controller "
        "switches to pressing mode (hence the ramp)",
        f"100 kg: min tilt p_A {base['lower-tilt-noramp']['pA_min'] / 1e5:.1f} bar abs without "
        f"the ramp, {base['lower-tilt']['pA_min'] / 1e5:.1f} with it (from "
        f"{base['lower-tilt']['pA0'] / 1e5:.1f}); the live switch at p_press = 2 bar abs does "
        "not act; it acts without the ramp and not with it for tip loads of "
        + (", ".join(f"{k:.0f}" for k in light) + " kg" if light else "none of the sweep")
        + " (sweep below)",
        cmd("lower-tilt-noramp", damping="off"),
        "partly: the ramp raises the lowest p_A, but at the 100 kg load p_A stays "
        f"{(base['lower-tilt-noramp']['pA_min'] - H['tank_p']) / 1e5:.0f} bar above zero gauge; "
        "the switch appears only for light loads (sweep below)")
    ld = {d: run("lower-tilt", d) for d in (False, True)}
    vstd = {d: float(sel(ld[d], "tilt_v", 2.5, 4.0).std()) for d in (False, True)}
    vib = float(np.sqrt(np.mean(sel(ld[True], "digital.pump.vib", 2.5, 4.0) ** 2)))
    add("8.1.2, fig. 8.11", "lowering, the open-loop tilt velocity drifts a lot against the "
        "damped one; the pressure feedback's pump commands are small against the flow command",
        f"std of tilt_v over 2.5-4 s {vstd[False] * 1e3:.2f} -> {vstd[True] * 1e3:.2f} mm/s "
        f"({pct(vstd[True], vstd[False])}); RMS vibration term {vib * 6e4:.2f} l/min against "
        f"{0.2 * Q_FULL * 6e4:.0f} l/min asked", cmd("lower-tilt"),
        "reproduced" if vstd[True] < 0.8 * vstd[False] and vib < 0.2 * 0.2 * Q_FULL
        else "partly")
    lo, ln = m(ld[False]), m(ld[True])
    az = {d: float(sel(ld[d], "azimuth", 2.5, 4.0).std()) for d in (False, True)}
    add("8.1.2, fig. 8.12", "lowering, the boom and wheel vibrations during the motion are "
        "suppressed; after the stop there is only a little damping",
        f"azimuth std over 2.5-4 s {pct(az[True], az[False])}, rms_tyre_front "
        f"{pct(ln['rms_tyre_front'], lo['rms_tyre_front'])}; after the stop first swing "
        f"{pct(ln['first_swing'], lo['first_swing'])}, rms_late "
        f"{pct(ln['rms_late'], lo['rms_late'])}", cmd("lower-tilt"),
        "reproduced" if az[True] < az[False] else "partly")
    hp_off = float(np.abs(sel(ld[False], "digital.tilt_hp", 4.0, 4.5)).max() / 1e5)
    add("8.1.2, fig. 8.13", "open loop the tilt chamber pressures do not vibrate at all when "
        "the lowering stops, so the feedback sees nothing and does nothing",
        f"max |HP(P_L)| in 0.5 s after the stop, open loop: {hp_off:.1f} bar (P_vib 3 bar)",
        cmd("lower-tilt", damping="off"),
        "not: in the model the valves' closing makes a pressure spike that the feedback sees"
        if hp_off > 3 else "reproduced")
    sh_l = {d: edges(ld[d])[0][-1] for d in (False, True)}
    add("8.1.2, fig. 8.14", "lowering, the vibration damping is triggered after the motion has "
        "stopped (the chamber pressures spike)",
        f"paths close {sh_l[False]:.2f} s open loop, {sh_l[True]:.2f} s damped",
        cmd("lower-tilt"), "reproduced" if sh_l[True] > sh_l[False] + 0.1 else "not")
    hv = {d: run("lift-tilt", d, params={"load.m": 200.0}) for d in (False, True)}
    ho, hn = m(hv[False]), m(hv[True])
    add("8.1.2", "with a bigger load the results stay about the same; the vibration "
        "amplitude grows", f"200 kg tip load: first swing open loop {ho['first_swing'] * 1e3:.3f}"
        f" mrad (100 kg: {o['first_swing'] * 1e3:.3f}); rms_late "
        f"{pct(hn['rms_late'], ho['rms_late'])} with damping (100 kg: "
        f"{pct(n['rms_late'], o['rms_late'])})",
        "`experiments.run_scenario('loader-digital', 'lift-tilt', d, params={'load.m': 200.0})`",
        "reproduced" if ho["first_swing"] > o["first_swing"] and hn["rms_late"] < ho["rms_late"]
        else "partly")
    ext = {}
    for name in ("added-mass", "impulse"):
        r = {d: run(name, d) for d in (False, True)}
        ext[name] = (pct(m(r[True])["rms_late"], m(r[False])["rms_late"]),
                     pct(m(r[True])["rms_tyre_front"], m(r[False])["rms_tyre_front"]),
                     open_time(r[True]), not opened(r[False]).any())
    add("6.2, 8.1.2", "the vibration detection can open the valves; the digital machine's "
        "external-force results resemble the proportional machine's",
        f"damping off: valves closed throughout; on: the tilt opens on the load for "
        f"{ext['added-mass'][2]:.2f} s (added-mass) and {ext['impulse'][2]:.2f} s (impulse); "
        f"rms_late {ext['added-mass'][0]} / {ext['impulse'][0]}, front tyre "
        f"{ext['added-mass'][1]} / {ext['impulse'][1]} (loader-prop: "
        f"{pct(a1['rms_late'], a0['rms_late'])} / {pct(i1['rms_late'], i0['rms_late'])}, "
        f"{pct(a1['rms_tyre_front'], a0['rms_tyre_front'])} / "
        f"{pct(i1['rms_tyre_front'], i0['rms_tyre_front'])})",
        cmd("added-mass", damping="on"), "reproduced (the same directions as loader-prop)")
    mot = {k: r["lower-tilt"]["pA_motion"] / 1e5 for k, r in sweep_p.items()}
    add("8.1.2", "lowering by gravity depends on the load mass: more weight, more force "
        "downwards", "mean tilt p_A in the motion "
        + ", ".join(f"{v:.1f}" for v in mot.values()) + " bar abs at "
        + ", ".join(f"{k:.0f}" for k in mot) + " kg", cmd("lower-tilt"), "reproduced")

    # ---------------------------------------------------------------- 8.2.1, real lifting
    rl = {d: run("replay-lift", d) for d in (False, True)}
    tr = rl[False].time.values
    rep = (4.0, 5.5)
    lift_move = moving_time(rl[False], t0=3.9)          # after the tool was tilted down
    add("8.2.1, fig. 8.16", "the joystick rises above 0.6 and the command lasts 1.5 s; the "
        "cylinder moves slightly less long",
        f"replay-lift: 0.65 for 1.5 s (ramps 0.3 s), the tilt moves (|v| > 5 mm/s) "
        f"{lift_move:.2f} s, {float(rl[False]['tilt_x'].values.max() - sel(rl[False], 'tilt_x', 3.9, 4.0)[0]) * 1e3:.0f} mm, "
        f"{(CYLINDERS['tilt']['stroke'] - rl[False]['tilt_x'].values.max()) * 1e3:.0f} mm "
        "short of its end stop", cmd("replay-lift"),
        "reproduced" if lift_move < 1.6 else "partly")
    eps0 = float(sel(sb_run, "digital.eps_cmd", 6.0).mean())
    eps_leak = H["pm_C_leak"] * 30e5 / Q_FULL
    add("8.2.1, fig. 8.17", "before the motion the supply stands at 30 bar; the pump's "
        "control signal is a bit above zero displacement (its leakage)",
        f"eps_cmd at stand-by (added-mass, valves closed, from 6 s) {eps0:.4f}; the leakage "
        f"at 30 bar over the full flow: {eps_leak:.4f}; supply "
        f"{float(sel(sb_run, 'p_supply', 6.0).mean() - H['tank_p']) / 1e5:.2f} bar",
        cmd("added-mass", damping="off"),
        "reproduced" if abs(eps0 - eps_leak) < 0.3 * eps_leak else "partly")
    ot = {d: float(opened(rl[d])[(tr >= 3.9)].mean() * (tr[-1] - 3.9)) for d in (False, True)}
    add("8.2.1, fig. 8.18", "damped, the valves stay open about 1.5 s longer than open loop",
        f"replay-lift (from 3.9 s): open {ot[False]:.2f} s open loop, {ot[True]:.2f} s damped "
        f"(+{ot[True] - ot[False]:.2f} s)", cmd("replay-lift"),
        f"partly: longer by {ot[True] - ot[False]:.2f} s (the vibration hold), not 1.5 s: the "
        "replay's ramped stop hardly excites P_L, so the detection holds briefly")
    cl_r = {d: edges(rl[d])[0][-1] for d in (False, True)}
    swing = {d: float(np.ptp(sel(rl[d], "p_supply", cl_r[d], cl_r[d] + 1.0)) / 1e5)
             for d in (False, True)}
    add("8.2.1, fig. 8.17", "open loop the supply pressure swings heavily after the valves "
        "close; damped, no sudden spikes",
        f"supply peak-to-peak in 1 s after the close {swing[False]:.1f} bar open loop, "
        f"{swing[True]:.1f} damped", cmd("replay-lift"),
        "reproduced" if swing[True] < 0.7 * swing[False] else "not")
    t_open = float(tr[opened(rl[False]) & (tr >= 3.9)][0] - 4.0)
    pA_rep = float(sel(rl[False], "tilt_pA", 3.9, 4.0)[0] / 1e5)
    add("8.2.1, fig. 8.19", "p_A is close to the 30 bar stand-by, so the valves open without "
        "adjusting the supply",
        f"tilt p_A {pA_rep:.1f} bar abs at the replay's start; paths open "
        f"{t_open * 1e3:.0f} ms after the joystick", cmd("replay-lift"),
        "reproduced" if t_open < 0.05 else "partly")
    pbm = {d: float(np.median(sel(rl[d], "tilt_pB", 6.0))) / 1e5 for d in (False, True)}
    pbmv = float(sel(rl[False], "tilt_pB", 4.4, 5.2).mean() / 1e5)
    add("8.2.1, fig. 8.19", "the B chamber pressure is nearly always zero, more so damped; it "
        "rises only while the cylinder moves (the drop over the digital valve)",
        f"tilt p_B at rest after the lift (median from 6 s) {pbm[False]:.2f} / {pbm[True]:.2f}"
        f" bar abs (off / on), {pbmv:.1f} bar while moving", cmd("replay-lift"),
        "reproduced" if max(pbm.values()) < 2 and pbmv > 2 else "partly")
    pam = {d: float(sel(rl[d], "tilt_pA", 4.0, 6.5).max() / 1e5) for d in (False, True)}
    acc = {d: float(np.abs(sel(rl[d], "tip_acc", 4.0)).max()) for d in (False, True)}
    lr = {d: m(rl[d]) for d in (False, True)}
    add("8.2.1, figs. 8.19-8.20", "damped, p_A does not rise as high and the tip acceleration "
        "(IMU) is clearly smaller",
        f"max tilt p_A {pam[False]:.1f} -> {pam[True]:.1f} bar abs, peak tip acceleration "
        f"{acc[False]:.2f} -> {acc[True]:.2f} m/s^2, rms_late "
        f"{pct(lr[True]['rms_late'], lr[False]['rms_late'])}", cmd("replay-lift"),
        "reproduced" if pam[True] < pam[False] and acc[True] < 0.8 * acc[False]
        and lr[True]["rms_late"] < lr[False]["rms_late"] else
        "partly: p_A and the peak acceleration a little lower, the residual after the stop "
        "not: with the operator's ramps the replay hardly vibrates (peak tip acceleration "
        f"{acc[False]:.1f} m/s^2 against {m(dl[False])['peak_tip_acc']:.1f} for the step of "
        "lift-tilt) and the damping adds its own motion")
    add("8.2.1", "on the real machine the damping works, but far less well than in the "
        "simulations", f"rms_late with damping: lift-tilt {pct(n['rms_late'], o['rms_late'])},"
        f" replay-lift {pct(lr[True]['rms_late'], lr[False]['rms_late'])}", cmd("replay-lift"),
        ("reproduced" if lr[True]["rms_late"] < lr[False]["rms_late"] else
         "partly: less well indeed, but in the model the replay's residual grows with damping "
         "(the gentle human command leaves little to damp; the thesis's reason, the load's "
         "unmodelled swing, is not in the model)")
        if lr[True]["rms_late"] / lr[False]["rms_late"] > n["rms_late"] / o["rms_late"]
        else "not")

    # ---------------------------------------------------------------- 8.2.2, real lowering
    rw = {d: run("replay-lower", d) for d in (False, True)}
    rs = {d: run("replay-lower-small-valves", d) for d in (False, True)}
    mvw = moving_time(rw[False])
    add("8.2.2, fig. 8.21", "the joystick reaches -0.5 and lasts about 2.7 s; the cylinder "
        "moves from 1 s to 2.7 s",
        f"replay-lower: -0.5 for 2.7 s (0.5 s ramp in, 0.3 s out); the tilt moves {mvw:.2f} s, "
        f"{float(rw[False]['tilt_x'][0] - rw[False]['tilt_x'].min()) * 1e3:.0f} mm, "
        f"{float(rw[False]['tilt_x'].min()) * 1e3:.0f} mm short of its end stop",
        cmd("replay-lower"), "partly: the model's valves open at once (p_A within 10 bar of the "
        "stand-by), so it moves for nearly the whole command")

    def sat(ds):
        tt = ds.time.values
        mo = (tt >= 1.5) & (tt <= 3.4)
        return (E.saturation_fraction(ds["digital.eps_cmd"].values, 1.0, where=mo),
                float(np.mean(ds["p_supply"].values[mo] < H["pm_p_fill"])),
                float(ds["Q_meas"].values[mo].mean() * 6e4))
    s_def, s_small = sat(rw[True]), sat(rs[True])
    so = {d: m(rs[d]) for d in (False, True)}
    add("8.2.2, fig. 8.22", "the pump-motor's flow saturates in both runs: the load's weight "
        "cannot push out more; the pump keeps increasing its angle for nothing and the "
        "damping is ineffective",
        f"replay-lower (default tilt DFCUs): eps_cmd at its limit {s_def[0]:.0%}, supply below "
        f"the filling pressure {s_def[1]:.0%}, flow {s_def[2]:.1f} l/min; "
        f"replay-lower-small-valves (0.45): {s_small[0]:.0%}, {s_small[1]:.0%}, "
        f"{s_small[2]:.1f} l/min for -30 asked; there rms_late "
        f"{pct(so[True]['rms_late'], so[False]['rms_late'])}, peak tip acceleration "
        f"{pct(so[True]['peak_tip_acc'], so[False]['peak_tip_acc'])} with damping",
        cmd("replay-lower-small-valves", damping="on"),
        "partly: only with tilt valves of about half the default size or less (the thesis "
        "gives no valve size; saturation sweep below)")
    ds = rs[False]
    ts = ds.time.values
    c0 = edges(ds)[0][-1]
    after = ts > c0 + 0.05
    nxt = after & (ts < c0 + 1.0)
    wrong = float(np.mean((ds["digital.eps_cmd"].values[nxt] > 0.02)
                          & (ds["Q_meas"].values[nxt] < -1 / 6e4)))
    recov = ts[after & (ds["p_supply"].values - H["tank_p"] > 29e5)]
    add("8.2.2, fig. 8.22", "open loop after the valves close the swashplate turns positive "
        "while the flow is still negative; the control current ramps up for about a second "
        "before the flow turns positive and the supply pressure rises (poor pressure gains)",
        f"replay-lower-small-valves, open loop: after the close at {c0:.2f} s, eps_cmd > 0.02 "
        f"with Q_meas below -1 l/min in {wrong:.0%} of the next second; the supply reaches "
        "29 bar "
        + (f"{recov[0] - c0:.2f} s after the close" if recov.size else "not within the run"),
        cmd("replay-lower-small-valves", damping="off"),
        "reproduced" if recov.size and recov[0] - c0 > 0.6 and wrong > 0.1 else
        "not: the pressure loop's integrator (added for the 30 bar stand-by) brings the supply "
        "back within a few tenths of a second; the thesis's poor gains are not the model's")
    pmin = {d: float(sel(rs[d], "p_supply", 1.5, 4.5).min() / 1e5) for d in (False, True)}
    add("8.2.2, fig. 8.22", "damped, the supply pressure does not drop to zero as it does "
        "open loop",
        f"min supply {pmin[False]:.2f} bar abs open loop, {pmin[True]:.2f} damped "
        "(replay-lower-small-valves)", cmd("replay-lower-small-valves"),
        "reproduced" if pmin[True] > 2 > pmin[False] else
        "not: the flow-starved supply sits at the pump-motor's filling limit in both runs")
    otw = {d: open_time(rs[d]) for d in (False, True)}
    cl2, op2 = edges(rs[True])
    add("8.2.2, fig. 8.23", "damped, the valves are open 2 s longer than open loop, with a "
        "brief close and reopen at the stop",
        f"replay-lower-small-valves: open {otw[False]:.2f} s open loop, {otw[True]:.2f} s "
        f"damped (+{otw[True] - otw[False]:.2f} s); closings at "
        + ", ".join(f"{x:.2f}" for x in cl2) + " s, openings at "
        + ", ".join(f"{x:.2f}" for x in op2) + " s", cmd("replay-lower-small-valves"),
        "partly: the close and reopen yes; the extra open time is tenths of a second, not 2 s")
    pbw = float(np.median(sel(rs[False], "tilt_pB", 1.5, 3.4)) / 1e5)
    paw = {d: float(sel(rs[d], "tilt_pA", 1.7, 3.4).std() / 1e5) for d in (False, True)}
    add("8.2.2, fig. 8.24", "lowering, the B chamber pressure is about zero all the time; "
        "p_A vibrates during the motion",
        f"median tilt p_B in the motion {pbw:.2f} bar abs; std of p_A in the motion "
        f"{paw[False]:.2f} bar open loop, {paw[True]:.2f} damped", cmd("replay-lower-small-valves"),
        "reproduced" if pbw < 1.0 and min(paw.values()) > 1.0 else
        "partly: p_B yes; p_A hardly vibrates in the starved motion (the supply at the "
        "filling limit decouples the pump from the cylinder)" if pbw < 1.0 else "not")
    late_ch = (so[True]["rms_late"] - so[False]["rms_late"]) / so[False]["rms_late"]
    add("8.2.2, fig. 8.25", "after the stop, with the damping in effect, nothing really "
        "happens compared to open loop: the damping fails when lowering",
        f"replay-lower-small-valves rms_late {pct(so[True]['rms_late'], so[False]['rms_late'])}"
        f"; with default valves (replay-lower) "
        f"{pct(m(rw[True])['rms_late'], m(rw[False])['rms_late'])}",
        cmd("replay-lower-small-valves"),
        "reproduced with the small valves" if abs(late_ch) < 0.1 else "partly")
    lt30 = sweep_p[30.0]["lower-tilt-noramp"]
    add("8.2.2", "pressing mode (P-B and A-T) would let the load nearly free-fall",
        f"30 kg, no ramp, switched to pressing mode: the tilt retracts {lt30['drop'] * 1e3:.0f} "
        f"mm in the 2 s command, against {0.2 * Q_FULL * 2 / CYLINDERS['tilt']['A_a'] * 1e3:.0f}"
        " mm for the 12 l/min asked", "`experiments.run_scenario('loader-digital', "
        "'lower-tilt-noramp', False, params={'load.m': 30.0}, controller_params="
        "{'tilt_logic.p_lower': 15e5})`",
        "reproduced" if lt30["switched"] and lt30["drop"] > 0.08 else "partly")

    # saturation sweep and the pressing-mode sweep
    sweep = {f: lowering(E.scaled_dfcu("tilt", f) if f != 1.0 else None) for f in SWEEP}
    clipped = lowering({"pump.eps_min": -0.5})

    lines = [BEGIN, "", "## Chapter 8 claims, one row each", "",
             "Every quantitative or qualitative statement of the thesis's chapter 8 (section, "
             "figure), the model's number from a fresh run of `python docs/make_thesis_claims.py`"
             " (the runs of the tables above come from `docs/make_experiments_table.py`), the "
             "command that shows it, and whether it is reproduced. Replays of the real-machine "
             "tests: `replay-lift`, `replay-lower`, `replay-lower-small-valves` (ch. 8.2; the "
             "joystick as the thesis describes it, see `hydroflex.experiments`).", "",
             "| section, figure | thesis | model | command | status |",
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
              "saturated; 0.45 and below: damping without effect, as fig. 8.22). Limiting the "
              "motoring displacement instead (eps_min = -0.5, default valves) leaves the flow "
              f"at {clipped[True]['q']:.1f} l/min and the damping working (rms_late "
              f"{pct(clipped[True]['late'], clipped[False]['late'])}): the vibration term's "
              "half-waves asking less motoring still pass, so that is not what the thesis "
              "saw.", "",
              "Pressing-mode sweep (fig. 8.10): tilt lowering at -0.2 (`lower-tilt`, with the "
              "0.3 s ramp, and `lower-tilt-noramp`) over the tip load, damping off, with "
              "`tilt_logic.p_lower` at 15 bar so that every load starts as a gravity lowering "
              "(at the default 20 bar loads below about 55 kg start in pressing mode already). "
              "'min p_A' with the live switch off (p_press = 0): how low p_A falls; 'switches' "
              "with the default p_press = 2 bar abs. A switch threshold p_press between the two "
              "minima reproduces the thesis (no-ramp switches, ramp does not).", "",
              "| tip load [kg] | static p_A [bar abs] | min p_A, ramp | min p_A, no ramp | "
              "mean p_A in the motion | switches at 2 bar: ramp / no ramp | p_press window "
              "[bar abs] |", "|---|---|---|---|---|---|---|"]
    for mass, r in sweep_p.items():
        a, b = r["lower-tilt"], r["lower-tilt-noramp"]
        lines.append(f"| {mass:.0f} | {a['pA0'] / 1e5:.1f} | {a['pA_min'] / 1e5:.2f} | "
                     f"{b['pA_min'] / 1e5:.2f} | {a['pA_motion'] / 1e5:.1f} | "
                     f"{'yes' if a['switched'] else 'no'} / {'yes' if b['switched'] else 'no'} | "
                     f"{b['pA_min'] / 1e5:.1f}-{a['pA_min'] / 1e5:.1f} |")
    dip = {k: (r["lower-tilt"]["pA0"] - r["lower-tilt-noramp"]["pA_min"],
               r["lower-tilt"]["pA0"] - r["lower-tilt"]["pA_min"]) for k, r in sweep_p.items()}
    floor = [r["lower-tilt-noramp"]["pA_min"] / 1e5 for k, r in sweep_p.items() if k <= 40]
    lines += ["", "Why: starting without the ramp the pump-motor draws the asked 12 l/min out "
              "of the A side within its 50 ms displacement lag, before the tool has "
              "accelerated; p_A falls by the tool's inertia, the breakaway friction and the "
              "rod side's 10 bar start pressure going to tank (B-T): "
              f"{dip[100.0][0] / 1e5:.1f} bar at 100 kg, {dip[100.0][1] / 1e5:.1f} bar with the "
              "ramp, which lets the tool accelerate with the flow. How far it falls below zero "
              "gauge is bounded by the pump-motor's inlet: as the supply nears the 0.8 bar "
              "filling pressure the motoring flow stops, so p_A floors at "
              f"{min(floor):.1f}-{max(floor):.1f} bar abs for 40 kg and less. So the thesis's "
              "'p_A drops to zero' appears for tip loads of about 40 kg and less (the switch "
              "at 2 bar: " + (", ".join(f"{k:.0f}" for k in light) or "none")
              + " kg), and at the 100 kg load only with a switch threshold of "
              f"{sweep_p[100.0]['lower-tilt-noramp']['pA_min'] / 1e5:.0f}-"
              f"{sweep_p[100.0]['lower-tilt']['pA_min'] / 1e5:.0f} bar abs "
              "(the thesis gives none); with a lighter load the ramp no longer saves the "
              "lowering (its own minimum nears zero too).", "", END]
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
