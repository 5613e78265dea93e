"""A mutation check of the test suite over the library's core (issue 29).

Each mutation is a plausible bug put into one source file (a sign, an exponent, a swapped
argument, a dropped term, a wrong branch): the script makes it, runs only the test files (or
tests) that cover that part, records whether a test failed (caught, and which test) or all
passed (survived), and puts the file back byte for byte.  ``docs/testing.md`` holds the table
it prints.

    python tools/mutation_check.py                 # all mutations, the table on stdout
    python tools/mutation_check.py --list          # the mutations, numbered
    python tools/mutation_check.py 3 hose          # only number 3 and those naming "hose"
    python tools/mutation_check.py --baseline      # the selected tests pass unmutated first

Keep it cheap: each mutation runs its own narrow selection, one pytest process at a time,
stopping at the first failure (``-x``).  A mutation whose text is not found exactly once is an
error (the source moved on: update the entry), not a survivor.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    """One bug: in ``file`` replace ``old`` (exactly one occurrence) by ``new``; ``tests``
    are the pytest arguments (files, ``file::test`` ids, ``-k`` expressions) that should
    catch it; ``what`` says it in words."""

    file: str
    old: str
    new: str
    tests: tuple[str, ...]
    what: str


H = "components/hydraulic/"
M = "components/mechanical/"
BASIC, IFACE, VALVES, DISP = H + "basic.py", H + "interfaces.py", H + "valves.py", \
    H + "displacement.py"
T_COMP, T_HYD, T_VAL = "tests/test_components.py", "tests/test_hydraulics.py", \
    "tests/test_valves.py"
REFILL = ("tests/test_composing.py", "-k", "refill")
RIG = ("tests/test_simulate.py", "-k", "scipy")
FMU_MD = ("tests/test_fmi_export.py", "-k", "model_description_content or parameter_change "
          "or start_values_and_derivatives")

MUTATIONS = [
    # ------------------------------------------------------------------ orifice
    Mutation(BASIC, "* reg_root(self.dp, self.dp_t)", "* reg_root(-self.dp, self.dp_t)",
             (T_HYD, "-k", "orifice_law"), "orifice: flow sign reversed"),
    Mutation("hydroflex/smooth.py", "return dp / (dp * dp + dp_t * dp_t) ** 0.25",
             "return dp / (dp * dp + dp_t * dp_t) ** 0.5", (T_HYD, "-k", "orifice_law"),
             "regularised root: exponent 1/2 instead of 1/4 (a linear law)"),
    Mutation("hydroflex/smooth.py", "return dp / (dp * dp + dp_t * dp_t) ** 0.25",
             "return dp / (dp * dp + dp_t) ** 0.25", (T_HYD, "-k", "orifice_law"),
             "regularised root: dp_t not squared"),
    Mutation(BASIC, "self.Cd * self.area() * ca.sqrt(2 / self.rho)",
             "self.Cd * self.area() * ca.sqrt(1 / self.rho)", (T_HYD, "-k", "orifice_law"),
             "orifice: sqrt(1/rho) instead of sqrt(2/rho)"),
    # ------------------------------------------------------------------ volume, bulk modulus
    Mutation(IFACE, "(p * p + alpha_air * P_ATM * B)", "(p * p + alpha_air * P_ATM * B_o)", RIG,
             "bulk modulus: air term from the oil modulus B_o, not the effective B (issue 29)"),
    Mutation(IFACE, "B = V * B_o * B_h / (V * B_h + V_h * B_o)",
             "B = V * B_o * B_h / (V * B_o + V_h * B_h)", RIG,
             "bulk modulus eq. 4.4: B_o and B_h swapped in the denominator"),
    Mutation(IFACE, "return B * p * ca.fabs(p) /", "return B * p * p /",
             (T_HYD, "-k", "drained or bulk_modulus_changes"),
             "bulk modulus: p*p instead of p*abs(p) (no sign change below 0 Pa)"),
    Mutation(IFACE, "    return alpha_air * P_ATM\n", "    return 10 * alpha_air * P_ATM\n",
             REFILL, "refill floor 10x too high"),
    Mutation(BASIC, "refill=self.port.q > 0)", "refill=self.port.q < 0)", REFILL,
             "Volume: refill while draining instead of while filling"),
    Mutation(BASIC,
             "volume=Volume(V=V, V_h=V, B_h=B_h)",
             "volume=Volume(V=1e-9, V_h=1e-9, B_h=B_h)",
             (T_COMP, "-k", "hose"), "Hose: volume set to zero (1e-9 m^3; issue 29)"),
    Mutation(BASIC, "volume=Volume(V=V, V_h=V, B_h=B_h)",
             "volume=Volume(V=V / 2, V_h=V / 2, B_h=B_h)", (T_COMP, "-k", "hose"),
             "Hose: half its volume"),
    Mutation(BASIC, "yield self.flange.f == -(self.p - P_ATM) * self.A",
             "yield self.flange.f == -self.p * self.A", (T_COMP, "-k", "piston_volume"),
             "PistonVolume: the atmosphere left out of the force"),
    # ------------------------------------------------------------------ cylinder
    Mutation(BASIC, "refill=v <= 0)       # chamber A not growing",
             "refill=v >= 0)       # chamber A not growing", REFILL,
             "Cylinder: chamber A's refill direction flipped (issue 29)"),
    Mutation(BASIC, "refill=v >= 0)\n", "refill=v <= 0)\n", REFILL,
             "Cylinder: chamber B's refill direction flipped"),
    Mutation(BASIC, "** (self.i_str / 2))", "** self.i_str)", (T_HYD, "-k", "friction"),
             "friction eq. 4.5: Stribeck exponent i instead of i/2 on v^2"),
    Mutation(BASIC, "* ca.tanh(self.k_tanh * v) + self.kv * v",
             "* ca.tanh(self.k_tanh * v) - self.kv * v", (T_HYD, "-k", "friction"),
             "friction: viscous term with the wrong sign"),
    Mutation(BASIC, "(self.Fc + (self.Fs - self.Fc) * stribeck)",
             "(self.Fs + (self.Fc - self.Fs) * stribeck)", (T_HYD, "-k", "friction"),
             "friction: static and Coulomb forces swapped"),
    Mutation(BASIC, "- (self.p_b - P_ATM) * self.A_b", "- self.p_b * self.A_b",
             (T_HYD, "-k", "static_equilibrium"), "Cylinder: atmosphere left out on the rod side"),
    Mutation(BASIC, "(self.b.q + self.A_b * v)", "(self.b.q - self.A_b * v)",
             (T_HYD, "-k", "natural_frequency"), "Cylinder: chamber B's volume change sign"),
    Mutation(BASIC, "smooth_max(self.A_a * x + self.V_h_a + self.V0_a,",
             "smooth_max(self.A_a * x + self.V0_a,", RIG,
             "Cylinder: hose volume of chamber A dropped (eq. 4.3)"),
    Mutation(BASIC, "F_stop = self.k_stop * (low - high)", "F_stop = self.k_stop * (high - low)",
             (T_HYD, "-k", "end_stop"), "Cylinder: end-stop force pulls instead of pushes"),
    Mutation(BASIC, "- self.d_stop * v * in_contact", "- 0 * self.d_stop * v * in_contact",
             (T_HYD, "-k", "end_stop"), "Cylinder: end-stop damping dropped"),
    Mutation(BASIC, "low, high = contact(-x, self.w_stop), contact(x - self.stroke, self.w_stop)",
             "low, high = contact(-x, self.w_stop), contact(x - 2 * self.stroke, self.w_stop)",
             (T_HYD, "-k", "end_stop"), "Cylinder: upper end stop at twice the stroke"),
    # ------------------------------------------------------------------ pressure valves
    Mutation(BASIC, "x = (self.opening_pressure() - self.p_crack) / self.p_band",
             "x = (self.opening_pressure() + self.p_crack) / self.p_band",
             (T_COMP, "-k", "relief or check_valve"), "relief/check valve: cracking pressure sign"),
    Mutation(BASIC, "s = smooth_step(x - 0.5, 0.15)", "s = smooth_step(x + 0.5, 0.15)",
             (T_COMP, "-k", "relief or check_valve"),
             "relief/check valve: opening centred half a band below p_crack"),
    Mutation(BASIC, "    def opening_pressure(self):\n        return self.dp",
             "    def opening_pressure(self):\n        return -self.dp",
             (T_COMP, "-k", "relief or check_valve"), "check valve: opens backwards"),
    # ------------------------------------------------------------------ proportional valve
    Mutation(VALVES, "self.q_BT == self.metering(pB, pT,", "self.q_BT == self.metering(pT, pB,",
             (T_VAL, "-k", "metering_edges or sign_conventions"),
             "4/3 valve: B-T edge's pressures swapped"),
    Mutation(VALVES, "clip((xc - self.x_lap) / span, 0, 1)", "clip((xc + self.x_lap) / span, 0, 1)",
             (T_VAL, "-k", "centred or metering_edges"), "4/3 valve: overlap sign (opens early)"),
    Mutation(VALVES,
             "s_B = clip(-self.x / self.x_ls, 0, 1)",
             "s_B = clip(self.x / self.x_ls, 0, 1)",
             (T_VAL, "-k", "max_select"), "4/3 valve: LS port senses B on the wrong side"),
    Mutation(VALVES, "- 2 * self.zeta * w * self.v", "- self.zeta * w * self.v",
             (T_VAL, "-k", "spool_step"),
             "4/3 valve: spool damping halved (2*zeta*w_n -> zeta*w_n)"),
    Mutation(VALVES, "return p_cav + (dc + w) * (dc + w) / (4 * w) + ca.fmax(d - w, 0)",
             "return p_cav + (dc + w) * (dc + w) / (2 * w) + ca.fmax(d - w, 0)",
             (T_VAL, "-k", "cavitation"), "cavitation floor: blend 2w instead of 4w (not C1)"),
    Mutation(VALVES, "- cavitation_floor(p_b, p_cav, w_cav)", "- p_b",
             (T_VAL, "-k", "cavitation"), "choked flow: downstream pressure not floored"),
    # ------------------------------------------------------------------ digital valves
    Mutation(VALVES, "e / ca.sqrt(e * e + self.DELTA ** 2)", "e / ca.sqrt(e * e + self.DELTA)",
             (T_VAL, "-k", "switching"), "on/off valve: delta not squared (slow switching)"),
    Mutation(VALVES, "areas = [A1 * 2 ** i for i in range(int(n))]",
             "areas = [A1 * (i + 1) for i in range(int(n))]", (T_VAL, "-k", "dfcu"),
             "DFCU: linear instead of binary areas"),
    Mutation(VALVES, "return [(code >> i) & 1 for i in range(n)]",
             "return [(code >> (n - 1 - i)) & 1 for i in range(n)]", (T_VAL, "-k", "dfcu"),
             "DFCU: binary code read most significant bit first"),
    Mutation(VALVES, '("AT", "A", "T"), ("PB", "P", "B")', '("AT", "T", "A"), ("PB", "P", "B")',
             (T_VAL, "-k", "digital_valve_system"), "valve system: A-T unit connected backwards"),
    # ------------------------------------------------------------------ pumps and motors
    Mutation(BASIC, "self.n * self.V_k - self.C_leak * (self.b.p - self.a.p)",
             "self.n * self.V_k + self.C_leak * (self.b.p - self.a.p)",
             (T_COMP, "-k", "pump_flow"), "Pump: leakage adds flow"),
    Mutation(BASIC, "yield self.T * der(self.V_k) == cmd - self.V_k",
             "yield der(self.V_k) == cmd - self.V_k", (T_COMP, "-k", "pump_flow"),
             "Pump: displacement lag without its time constant"),
    Mutation(BASIC, "p_ref = ca.fmin(self.p_LS.u + self.margin, self.p_max)",
             "p_ref = ca.fmin(self.p_LS.u - self.margin, self.p_max)",
             (T_COMP, "-k", "load_sensing"), "LS pump: margin subtracted"),
    Mutation(VALVES, "p_in = ca.if_else(self.eps < 0, self.b.p, self.a.p)",
             "p_in = ca.if_else(self.eps < 0, self.a.p, self.b.p)", (T_VAL, "-k", "pump_motor"),
             "pump-motor: inlet side chosen backwards (filling from the wrong port)"),
    Mutation(VALVES, "ca.fmax(tau_i, 0) / self.eta_hm + ca.fmin(tau_i, 0) * self.eta_hm",
             "ca.fmax(tau_i, 0) * self.eta_hm + ca.fmin(tau_i, 0) / self.eta_hm",
             (T_VAL, "-k", "pump_motor"), "pump-motor: efficiency applied the wrong way"),
    Mutation(DISP, "yield self.tau == self.eta_hm * dp * self.D / TWO_PI",
             "yield self.tau == self.eta_hm * dp * self.D", ("tests/test_displacement.py",),
             "motor: torque without the 1/(2 pi)"),
    Mutation(DISP, "yield self.Q == D * self.w / TWO_PI - self.C_leak * dp",
             "yield self.Q == D * self.w / TWO_PI + self.C_leak * dp",
             ("tests/test_displacement.py",), "shaft pump: leakage adds flow"),
    Mutation(DISP,
             "ca.fmin(ca.fmax(self.eps_cmd.u, -1), 1)",
             "ca.fmin(ca.fmax(self.eps_cmd.u, 0), 1)",
             ("tests/test_displacement.py",), "variable pump: cannot motor (clip at 0)"),
    # ------------------------------------------------------------------ beam (GBE)
    Mutation(M + "beam.py", "yield self.k * j.theta + self.c * j.omega == Mi + self.w * Ri",
             "yield self.k * j.theta - self.c * j.omega == Mi + self.w * Ri",
             ("tests/test_beam.py",), "GBE joint: damping with the wrong sign"),
    Mutation(M + "beam.py", "lengths = [l / 2] + [l] * (n - 1) + [l / 2]",
             "lengths = [l / 4] + [l] * (n - 1) + [3 * l / 4]", ("tests/test_beam.py",),
             "GBE: end segments l/4 and 3l/4 instead of l/2"),
    Mutation(M + "beam.py", "R[0] = 2.5 * M[0] - 1.5 * M[1]", "R[0] = 1.5 * M[0] - 1.5 * M[1]",
             ("tests/test_beam.py",), "GBE: root curvature correction coefficient"),
    Mutation(M + "beam.py", "k = EI / l if k is None else k", "k = EI / L if k is None else k",
             ("tests/test_beam.py",), "GBE: joint stiffness EI/L instead of EI/l"),
    # ------------------------------------------------------------------ tyre
    Mutation(M + "vehicle.py", "yield self.deflection == self.spring.s - self.spring.s0",
             "yield self.deflection == self.spring.s0 - self.spring.s",
             ("tests/test_planar.py", "-k", "tyre"), "tyre: deflection sign"),
    Mutation(M + "vehicle.py", "k=k, c=c, s0=r,", "k=k, c=0.1 * c, s0=r,",
             ("tests/test_planar.py", "-k", "tyre"), "tyre: a tenth of its damping"),
    Mutation(M + "vehicle.py", "hub=planar.PointMass(m=m))", "hub=planar.PointMass(m=0.5 * m))",
             ("tests/test_planar.py", "-k", "tyre"), "tyre: half the wheel mass"),
    # ------------------------------------------------------------------ planar joints
    Mutation(M + "planar.py",
             "return self.k * (self.phi_rel - self.phi_rel0) + self.c * self.w_rel",
             "return self.k * (self.phi_rel - self.phi_rel0) - self.c * self.w_rel",
             ("tests/test_planar.py",), "revolute: damping with the wrong sign"),
    Mutation(M + "planar.py",
             "yield a.tau + b.tau + cross(wx * self.s, wy * self.s, b.fx, b.fy) == 0",
             "yield a.tau + b.tau == 0", ("tests/test_planar.py",),
             "prismatic: the force's moment left out of the torque balance"),
    Mutation(M + "planar.py", "cross(-rx, -ry, a.fx, a.fy) + cross(rx, ry, b.fx, b.fy)",
             "cross(rx, ry, a.fx, a.fy) + cross(rx, ry, b.fx, b.fy)", ("tests/test_planar.py",),
             "bar: frame_a's lever arm with the wrong sign"),
    Mutation(M + "planar.py", "return c * rx - s * ry, s * rx + c * ry",
             "return c * rx + s * ry, s * rx + c * ry", ("tests/test_planar.py",),
             "rotate: sign of the rotation matrix"),
    Mutation(M + "planar.py",
             "yield a.fx == -self.flange_a.f * ex",
             "yield a.fx == self.flange_a.f * ex",
             ("tests/test_planar.py",), "line force: frame_a's x force reversed"),
    # ------------------------------------------------------------------ FMU export
    Mutation("hydroflex/fmi/modeldescription.py",
             'var = {"name": v.name, "valueReference": str(v.vr)}',
             'var = {"name": v.name, "valueReference": str(v.vr + (v.cls == "p"))}',
             FMU_MD,
             "modelDescription: parameters' value references off by one"),
    Mutation("hydroflex/fmi/modeldescription.py", 'typ["start"] = _fmt(v.info.start)',
             'typ["start"] = _fmt(v.info.start if v.cls != "p" else 0.5 * v.info.start)',
             FMU_MD,
             "modelDescription: parameters' start values wrong"),
    Mutation("hydroflex/fmi/modeldescription.py",
             'typ["derivative"] = str(v.state if fmi3 else v.state + 1)',
             'typ["derivative"] = str(v.state + 1)',
             FMU_MD,
             "modelDescription: FMI 3 derivative references 1-based"),
    Mutation("hydroflex/fmi/c/hf_core.c", "memcpy(in->x, m->start + 1, NX * sizeof(double));",
             "memcpy(in->x, m->start + 1 + NX, NX * sizeof(double));",
             ("tests/test_fmi_export.py", "-k", "model_exchange_matches_reference"),
             "C code: states start from the derivatives' start values"),
    Mutation("hydroflex/fmi/c/hf_core.c", "if (vr < first + (unsigned)sizes[k]) {",
             "if (vr <= first + (unsigned)sizes[k]) {",
             ("tests/test_fmi_export.py", "-k", "misuse or parameter_change"),
             "C code: value-reference classes off by one at each boundary"),
]


def run_tests(args, timeout):
    """(returncode, the first failing test id or '', seconds) of one pytest run."""
    env = dict(os.environ, HYDROFLEX_MODEL_CACHE="0")
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-rf", *args]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return -1, "(timeout)", time.perf_counter() - t0
    found = re.search(r"^(?:FAILED|ERROR) (\S+)", r.stdout, re.M)
    return r.returncode, found.group(1) if found else "", time.perf_counter() - t0


def apply(m: Mutation) -> bytes:
    """Make the mutation; return the file's original bytes."""
    path = ROOT / m.file
    original = path.read_bytes()
    text = original.decode()
    if text.count(m.old) != 1:
        raise SystemExit(f"mutation {m.what!r}: {m.old!r} occurs {text.count(m.old)} times "
                         f"in {m.file} (expected once): update the entry")
    path.write_bytes(text.replace(m.old, m.new).encode())
    return original


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("select", nargs="*", help="numbers or words of the mutations to run")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    ap.add_argument("--check", action="store_true",
                    help="check that each mutation's text occurs once, run nothing")
    ap.add_argument("--baseline", action="store_true",
                    help="first run each selected test set unmutated (it must pass)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per pytest run")
    a = ap.parse_args(argv)
    chosen = [(k, m) for k, m in enumerate(MUTATIONS, 1)
              if not a.select or any(s == str(k) or (not s.isdigit() and s.lower() in
                                     (m.what + m.file).lower()) for s in a.select)]
    if a.check:
        for _, m in chosen:
            count = (ROOT / m.file).read_text().count(m.old)
            if count != 1:
                print(f"{m.file}: {m.what}: found {count} times")
        return 0
    if a.list:
        for k, m in chosen:
            print(f"{k:3d}  {m.file}: {m.what}   [{' '.join(m.tests)}]")
        return 0
    if a.baseline:
        for tests in dict.fromkeys(m.tests for _, m in chosen):
            rc, failed, sec = run_tests(tests, a.timeout)
            print(f"baseline {' '.join(tests)}: {'ok' if rc == 0 else f'FAILS ({failed})'} "
                  f"{sec:.0f} s", flush=True)
            if rc != 0:
                return 1
    print("| # | file | mutation | result | caught by |")
    print("|---|---|---|---|---|")
    survived = 0
    for k, m in chosen:
        original = apply(m)
        try:
            rc, failed, sec = run_tests(m.tests, a.timeout)
        finally:
            (ROOT / m.file).write_bytes(original)
        if rc in (4, 5):            # a usage error or no test selected: the entry is wrong
            raise SystemExit(f"mutation {k} ({m.what}): pytest {' '.join(m.tests)} exit {rc}: "
                             f"no such tests")
        caught = rc != 0
        survived += not caught
        by = failed or (f"(pytest exit {rc})" if caught else "")
        what = m.what.replace("|", "/")
        print(f"| {k} | `{m.file}` | {what} | {'caught' if caught else '**survived**'} | "
              f"{by.replace('|', '/')} |", flush=True)
        print(f"  [{sec:.0f} s]", file=sys.stderr, flush=True)
    print(f"\n{len(chosen) - survived} of {len(chosen)} caught, {survived} survived",
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
