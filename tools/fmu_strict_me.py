"""Run a loader ME FMU through fmpy's CVode as Reference-FMUs' fmusim drives CVODE (issue 30, 5).

fmusim's Model Exchange loop (fmusim/fmusim_fmi3_me.c, FMICVode.c of modelica/Reference-FMUs) stops
at an input event, enters Event Mode and applies the input, but resets CVODE only when the FMU
reports changed state values or nominals, sets no maximum step and no CVODE stop time. fmpy's own
loop resets CVODE after every event and caps the step at 1/50 of the run. The modes here:

* ``fmpy``: fmpy as it is;
* ``fmusim``: no reset after events, no maximum step (what fmusim does);
* ``noreset``: no reset after events, fmpy's maximum step;
* ``stoptime``: as ``fmusim``, but CVODE told not to step past each communication point
  (CVodeSetStopTime): the importer-side fix.

Usage: python tools/fmu_strict_me.py FMU MODE [TOLERANCE]  (FMU: an ME FMU of loader-prop with
the tilt step on ``tilt_valve.cmd.u`` 0 -> 0.2 at 2 s, off at 4 s, run to 5 s). Prints the
outcome and, for a failure, the states whose weighted local error estimates fail CVODE's error
test; ``--compare REFERENCE.npy`` gives the largest deviation from a reference run in range units.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from ctypes import c_double, c_void_p

import numpy as np

OUTPUTS = ["tilt_x", "tilt_pA", "tip_acc"]


def patch(mode: str, names: list[str]) -> None:
    """Change fmpy's CVodeSolver into the importer of ``mode``."""
    import fmpy.sundials as sun
    from fmpy.sundials.libraries import sundials_cvode
    from fmpy.sundials.nvector_serial import NV_DATA_S, N_VNew_Serial

    cls = sun.CVodeSolver
    init, step = cls.__init__, cls.step
    if mode in ("fmusim", "noreset", "stoptime"):
        cls.reset = lambda self, t: None
    stop = sundials_cvode.CVodeSetStopTime
    stop.argtypes = [c_void_p, c_double]

    def new_init(self, *a, **k):
        if mode in ("fmusim", "stoptime"):
            k["maxStep"] = 1e10
        init(self, *a, **k)

    def new_step(self, t, t_next):
        if mode == "stoptime":
            stop(self.cvode_mem, t_next)
        try:
            return step(self, t, t_next)
        except Exception:
            ele, ewt = N_VNew_Serial(self.nx, self.sunctx), N_VNew_Serial(self.nx, self.sunctx)
            for f in (sundials_cvode.CVodeGetEstLocalErrors, sundials_cvode.CVodeGetErrWeights):
                f.argtypes = [c_void_p, c_void_p]
            sundials_cvode.CVodeGetEstLocalErrors(self.cvode_mem, ele)
            sundials_cvode.CVodeGetErrWeights(self.cvode_mem, ewt)
            e = np.ctypeslib.as_array(NV_DATA_S(ele), (self.nx,)).copy()
            w = np.ctypeslib.as_array(NV_DATA_S(ewt), (self.nx,)).copy()
            for k in np.argsort(-np.abs(e * w))[:3]:
                print(f"  state {names[k]}: local error estimate {e[k]:.3g}, "
                      f"weighted {e[k] * w[k]:.3g} (> 1 fails)")
            sys.stdout.flush()
            raise
    cls.__init__, cls.step = new_init, new_step


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fmu")
    ap.add_argument("mode", choices=["fmpy", "fmusim", "noreset", "stoptime"])
    ap.add_argument("tolerance", type=float, nargs="?", default=1e-8)
    ap.add_argument("--save", metavar="FILE.npy")
    ap.add_argument("--compare", metavar="REFERENCE.npy")
    args = ap.parse_args(argv)
    from fmpy import read_model_description, simulate_fmu
    md = read_model_description(args.fmu)
    patch(args.mode, [d.variable.derivative.name for d in md.derivatives])
    t = [0.0, 2.0, 2.0, 4.0, 4.0, 5.0]
    u = [0.0, 0.0, 0.2, 0.2, 0.0, 0.0]
    table = np.array(list(zip(t, u)), dtype=[("time", float), ("tilt_valve.cmd.u", float)])
    warnings.simplefilter("ignore")
    try:
        res = simulate_fmu(args.fmu, fmi_type="ModelExchange", stop_time=5.0, output_interval=1e-3,
                           relative_tolerance=args.tolerance, input=table, output=OUTPUTS)
    except Exception as err:
        text = " ".join(str(err).split())[-160:]
        print(f"{args.mode} at tolerance {args.tolerance:g}: FAILED: {text}")
        return 1
    print(f"{args.mode} at tolerance {args.tolerance:g}: ran to {res['time'][-1]:g} s")
    if args.save:
        np.save(args.save, res)
    if args.compare:
        ref = np.load(args.compare)
        for name in OUTPUTS:
            span = float(ref[name].max() - ref[name].min())
            mine = np.interp(ref["time"], res["time"], res[name])    # the runs' output times differ
            dev = np.abs(mine - ref[name]).max() / span
            print(f"  {name}: largest deviation {dev:.3g} of its range")
    return 0


if __name__ == "__main__":
    sys.exit(main())
