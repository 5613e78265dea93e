"""The compiled closed-loop engine: plant, measurements and controller as C, integrated by
SUNDIALS IDAS without a restart at every sample instant.

:func:`hydroflex.simulate_closed_loop` with ``engine="native"`` (or ``"auto"``, the default,
when this engine is available) hands the whole sampled-data loop to ``closed_loop.c``. CasADi
generates C for the plant's scaled residual and its sparse Jacobian (one library per plant,
shared by every controller) and for the controller step with its measurements (one small
library per loop layout); gcc compiles them once, and the libraries are kept in a cache
directory keyed by a hash of their source, so later runs and other processes load them.

Why it is faster than one CasADi integrator call per sample: IDA's step-size and order
history survive the sample instants (it stops exactly at each t_k and continues with the new
held commands), so a 20 ms sample costs one or two steps instead of a restart from order one
with a fresh Jacobian. The loop releases the GIL, so threads run in parallel.

With ``directions`` in the controller's parameters (``simulate_closed_loop(...,
sensitivities=[...])``) the same call integrates IDAS's forward sensitivities of the whole
loop: CasADi generates the directional derivatives of the plant's residual (one more plant
library) and of the controller step (one more loop library), built on first use.

Needs gcc and SUNDIALS (IDAS, KLU) headers and libraries: on Debian ``apt install
libsundials-dev``. Elsewhere set ``HYDROFLEX_CC``, ``HYDROFLEX_CFLAGS`` (e.g. ``-I<prefix>/include``)
and ``HYDROFLEX_LDFLAGS`` (``-L<prefix>/lib``); ``HYDROFLEX_CACHE`` moves the cache
(default ``$XDG_CACHE_HOME/hydroflex`` or ``~/.cache/hydroflex``). :func:`available` says
whether the engine works here and, if not, why.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import subprocess
import tempfile
import threading
from pathlib import Path

import casadi as ca
import numpy as np

from ..cachedir import cache_dir

__all__ = ["available", "NativeError", "NativeLoop", "cache_dir"]

_HERE = Path(__file__).resolve().parent
_DRIVER = _HERE / "closed_loop.c"
_LIBS = ["-lsundials_idas", "-lsundials_sunlinsolklu", "-lsundials_sunmatrixsparse",
         "-lsundials_nvecserial", "-lm"]
_LOCK = threading.Lock()
_STATE: dict = {}


class NativeError(RuntimeError):
    """The native engine cannot be built or loaded here (the message says why)."""


def _flags():
    cc = os.environ.get("HYDROFLEX_CC", "gcc")
    cflags = shlex.split(os.environ.get("HYDROFLEX_CFLAGS", ""))
    ldflags = shlex.split(os.environ.get("HYDROFLEX_LDFLAGS", ""))
    return cc, cflags, ldflags


def _build(name: str, sources: dict[str, str], link_sundials: bool, opt: str) -> Path:
    """Compile ``sources`` ({file name: text}) into a shared library in the cache, once."""
    cc, cflags, ldflags = _flags()
    cmd_tail = [opt, *cflags, *ldflags, *(_LIBS if link_sundials else ["-lm"])]
    h = hashlib.sha256(repr((cc, cmd_tail)).encode())
    for fname in sorted(sources):
        h.update(fname.encode())
        h.update(sources[fname].encode())
    lib = cache_dir() / "native" / f"{name}-{h.hexdigest()[:20]}.so"
    if lib.exists():
        return lib
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        files = []
        for fname, text in sources.items():
            (Path(tmp) / fname).write_text(text)
            files.append(str(Path(tmp) / fname))
        out = Path(tmp) / "lib.so"
        cmd = [cc, "-shared", "-fPIC", *files, "-o", str(out), *cmd_tail]
        try:
            run = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as err:
            raise NativeError(f"cannot run the C compiler {cc!r}: {err}") from None
        if run.returncode:
            msg = (run.stderr or run.stdout).strip().splitlines()
            raise NativeError(f"compiling {name} failed ({cc} exit {run.returncode}): "
                              + " | ".join(msg[-4:]))
        os.replace(out, lib)             # atomic: another process may build the same library
    return lib


def _driver():
    with _LOCK:
        if "driver" not in _STATE:
            try:
                path = _build("closed_loop", {"closed_loop.c": _DRIVER.read_text()}, True, "-O2")
                lib = ctypes.CDLL(str(path))
                f = lib.hf_closed_loop
                f.restype = ctypes.c_int
                f.argtypes = [ctypes.POINTER(ctypes.c_void_p)] + [ctypes.c_void_p] * 15
                _STATE["driver"] = (lib, f)
            except (NativeError, OSError) as err:
                _STATE["driver"] = NativeError(str(err))
        got = _STATE["driver"]
    if isinstance(got, Exception):
        raise got
    return got


def available() -> tuple[bool, str]:
    """(True, "") when the native engine builds and loads here, else (False, the reason)."""
    try:
        _driver()
        return True, ""
    except NativeError as err:
        return False, str(err)


def _codegen(name: str, functions: list[ca.Function]) -> dict[str, str]:
    """{file name: C source} of ``functions`` generated together."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)          # into tmp, not the working directory
        return {f"{name}.c": (Path(tmp) / f"{name}.c").read_text()}


def _plant_functions(model):
    """hf_res(t, y, yp, p, u) -> r and hf_jac(t, y, p, u, cj) -> dr/dy + cj*dr/dyp."""
    from ..simulate import _scaled_dae
    dae, _, _ = _scaled_dae(model)
    nx = model.x.numel()
    y = ca.vertcat(dae["x"], dae["z"]) if "z" in dae else dae["x"]
    u = dae.get("u", ca.SX.sym("u", 0))
    yp = ca.SX.sym("yp", y.numel())
    r = ca.vertcat(yp[:nx] - dae["ode"], dae["alg"]) if "z" in dae else yp - dae["ode"]
    cj = ca.SX.sym("cj")
    M = ca.jacobian(r, y) + cj * ca.jacobian(r, yp)
    res = ca.Function("hf_res", [dae["t"], y, yp, dae["p"], u], [r])
    jac = ca.Function("hf_jac", [dae["t"], y, dae["p"], u, cj], [M])
    return res, jac


def _plant_library(model, sensitivities=False):
    """The plant's residual and Jacobian, or (``sensitivities``) its directional derivative
    hf_sres(t, y, yp, p, u, yS, ypS, uS) -> dr/dy yS + dr/dyp ypS + dr/du uS, compiled."""
    key = "native_plant_sens" if sensitivities else "native_plant"
    if key not in model.cache:
        res, jac = _plant_functions(model)
        if sensitivities:
            t, y, yp, p, u = res.sx_in()
            yS, ypS, uS = (ca.SX.sym(n, v.numel()) for n, v in (("yS", y), ("ypS", yp),
                                                                 ("uS", u)))
            rS = ca.jtimes(res(t, y, yp, p, u), ca.vertcat(y, yp, u), ca.vertcat(yS, ypS, uS))
            funs = [ca.Function("hf_sres", [t, y, yp, p, u, yS, ypS, uS], [ca.densify(rS)])]
            name = f"plant_sens_{_safe(model.name)}"
        else:
            funs, name = [res, jac], f"plant_{_safe(model.name)}"
        path = _build(name, _codegen("hf_plant", funs), False, "-O1")
        model.cache[key] = ctypes.CDLL(str(path))
    return model.cache[key]


def _symbol(lib, name):
    """The address of function ``name`` in the loaded library ``lib``."""
    return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value


def _safe(name):
    return "".join(c if c.isalnum() else "_" for c in name)[:40]


class NativeLoop:
    """One plant + controller layout compiled for :func:`closed_loop.c` (built from a
    ``discrete._Loop``)."""

    def __init__(self, L):
        from ..simulate import _scaled_dae
        _, self.run_c = _driver()
        md = L.model
        self.L = L
        nx, nz, nd, ny = L.sizes()
        nu, nt, nc = md.u.numel(), len(L.tab_rows), len(L.table_ctrl)
        _, Nx, Nz = _scaled_dae(md)
        self.scale = np.r_[Nx, Nz].astype(float)
        self.plant = _plant_library(md)
        # the loop's functions: controller with its measurements, and the DAE input vector
        tk, off = ca.SX.sym("tk"), ca.SX.sym("off")
        y = ca.SX.sym("y", nx + nz)
        xd, yh = ca.SX.sym("xd", nd), ca.SX.sym("yh", ny)
        u0c, slc = ca.SX.sym("u0c", nt), ca.SX.sym("slc", nt)
        ctab = ca.SX.sym("ctab", nc)
        p_ext, pc = ca.SX.sym("p", md.p.numel() + 1), ca.SX.sym("pc", len(L.ctrl.params))
        x, z = y[:nx] * ca.DM(Nx), y[nx:] * ca.DM(Nz) if nz else ca.SX(0, 1)
        u_meas = ca.vertcat(*[yh[L.driven[r]] if r in L.driven else u0c[L.tab_rows.index(r)]
                              for r in range(nu)]) if nu else ca.SX(0, 1)
        meas = L.g(tk, x, z, u_meas, p_ext[:md.p.numel()])
        names = [i["name"] for i in L.ctrl.inputs]
        cin = [None] * len(names)
        for k, n in enumerate(L.meas_names):
            cin[names.index(n)] = meas[k]
        for k, n in enumerate(L.table_ctrl):
            cin[names.index(n)] = ctab[k]
        xd_next, ycmd, s = L.step(xd, ca.vertcat(*cin) if cin else ca.SX(0, 1), pc, tk)
        ctrl = ca.Function("hf_ctrl", [tk, y, xd, yh, u0c, ctab, p_ext, pc],
                           [xd_next, ycmd, s])
        if nu:
            u0 = [yh[L.driven[r]] if r in L.driven else
                  u0c[L.tab_rows.index(r)] - slc[L.tab_rows.index(r)] * off for r in range(nu)]
            sl = [ca.SX(0) if r in L.driven else slc[L.tab_rows.index(r)] for r in range(nu)]
            uv = ca.densify(ca.vertcat(*u0, *sl, tk))
        else:
            uv = ca.SX(0, 1)
        uvec = ca.Function("hf_uvec", [yh, u0c, slc, tk, off], [uv])
        self.ctrl_fun, self.uvec_fun = ctrl, uvec
        self.ns = s.numel()
        path = _build(f"loop_{_safe(md.name)}_{_safe(L.ctrl.name)}",
                      _codegen("hf_loop", [ctrl, uvec]), False, "-O1")
        self.loop = ctypes.CDLL(str(path))
        self.funs = (ctypes.c_void_p * 9)(
            *(_symbol(self.plant, n) for n in ("hf_res", "hf_res_work", "hf_jac", "hf_jac_work",
                                               "hf_jac_sparsity_out")),
            *(_symbol(self.loop, n) for n in ("hf_ctrl", "hf_ctrl_work", "hf_uvec",
                                              "hf_uvec_work")))
        self.sizes_fixed = (nx, nz, nd, ny, nu, nt, nc, L.m)
        self._sens = None

    def sensitivity_functions(self):
        """The controller step's directional derivative, as a CasADi function
        hf_csens(tk, y, xd, yh, ucol0, ctab, p, pc, yS, xdS, yhS, pcS) -> (xdS_next, y_cmdS)
        (scaled y), and the 15 function pointers of the driver with sensitivities (the
        libraries are built on the first call)."""
        if self._sens is None:
            f = self.ctrl_fun
            a = f.sx_in()
            tk, y, xd, yh, u0c, ctab, p_ext, pc = a
            dirs = [ca.SX.sym(n, v.numel()) for n, v in
                    (("yS", y), ("xdS", xd), ("yhS", yh), ("pcS", pc))]
            xd_next, ycmd, _ = f(*a)
            wrt, seed = ca.vertcat(y, xd, yh, pc), ca.vertcat(*dirs)
            csens = ca.Function("hf_csens", [*a, *dirs],
                                [ca.densify(ca.jtimes(xd_next, wrt, seed)),
                                 ca.densify(ca.jtimes(ycmd, wrt, seed))])
            b = self.uvec_fun.sx_in()
            yhS = ca.SX.sym("yhS", b[0].numel())
            usens = ca.Function("hf_usens", [*b, yhS],
                                [ca.densify(ca.jtimes(self.uvec_fun(*b), b[0], yhS))])
            md = self.L.model
            plant_s = _plant_library(md, sensitivities=True)
            path = _build(f"loop_sens_{_safe(md.name)}_{_safe(self.L.ctrl.name)}",
                          _codegen("hf_loop_sens", [csens, usens]), False, "-O1")
            lib = ctypes.CDLL(str(path))
            funs = (ctypes.c_void_p * 15)(*list(self.funs),
                                          _symbol(plant_s, "hf_sres"),
                                          _symbol(plant_s, "hf_sres_work"),
                                          _symbol(lib, "hf_csens"), _symbol(lib, "hf_csens_work"),
                                          _symbol(lib, "hf_usens"), _symbol(lib, "hf_usens_work"))
            self._sens = (csens, funs, (plant_s, lib))
        return self._sens[0], self._sens[1]

    def run(self, acc0, D, flags, p, pc, rtol, atol, dt, reinit_each_sample, max_steps=200000,
            directions=None):
        """Run N = D.shape[1] samples. Returns ACC, TRAJ, S and status: samples done, IDA flag,
        time reached, steps, residuals, Jacobians, error-test and Newton failures; with
        ``directions`` (npc, Ns) in the controller's parameters also ACCS (nacc, N, Ns) and
        TRAJS ((nx+nz)*m, N, Ns), the forward sensitivities of ACC and TRAJ along them."""
        nx, nz, nd, ny, nu, nt, nc, m = self.sizes_fixed
        N = D.shape[1]
        npc = len(self.L.ctrl.params)
        dirs = np.zeros((npc, 0)) if directions is None else \
            np.asfortranarray(np.asarray(directions, float).reshape(npc, -1))
        Ns = dirs.shape[1]
        funs = self.sensitivity_functions()[1] if Ns else self.funs
        sizes = np.array([nx, nz, nd, ny, nu, nt, nc, m, N, int(bool(reinit_each_sample)),
                          self.ns, Ns, npc], dtype=np.int64)
        f64 = lambda a: np.asfortranarray(np.asarray(a, dtype=float))
        acc0, D = f64(acc0), f64(D)
        flags = np.ascontiguousarray(np.asarray(flags, dtype=np.int32).ravel())
        if flags.size != N * m:
            raise ValueError("flags: one per output interval (0 same line, 1 new line, 2 jump)")
        p_ext, pc = f64(np.r_[p, 0.0]), f64(pc)
        tol = f64([rtol, atol, dt, max_steps])
        ACC = np.zeros((acc0.size, N), order="F")
        TRAJ = np.zeros(((nx + nz) * m, N), order="F")
        S = np.zeros((self.ns, N), order="F")
        status = np.zeros(8)
        if Ns:
            ACCS = np.zeros((acc0.size, N, Ns), order="F")
            TRAJS = np.zeros(((nx + nz) * m, N, Ns), order="F")
        else:                               # not touched by the driver
            ACCS = TRAJS = dirs = np.zeros((1, 1, 1), order="F")
        ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)
        self.run_c(funs, ptr(sizes), ptr(acc0), ptr(D), ptr(flags), ptr(self.scale),
                   ptr(p_ext), ptr(pc), ptr(tol), ptr(ACC), ptr(TRAJ), ptr(S), ptr(status),
                   ptr(dirs), ptr(ACCS), ptr(TRAJS))
        if Ns:
            return ACC, TRAJ, S, status, ACCS, TRAJS
        return ACC, TRAJ, S, status
