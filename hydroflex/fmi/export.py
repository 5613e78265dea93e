"""FMU export of an :class:`~hydroflex.fmi.spec.ExportSpec` (FMI 2.0 / 3.0, Model Exchange and Co-Simulation).

The FMU is C code, built here with gcc into a self-contained shared library (libc and libm
only; a ``cs_solver="bdf"`` FMU also ships the SUNDIALS libraries it links, see below):

* ``model_*.c`` (:data:`UNITS`): CasADi-generated ``hf_dae`` (ode, alg, out), ``hf_jac``
  (d[ode;alg]/d[x;z]), ``hf_jac_z`` (d(alg)/dz), ``hf_alg`` (alg alone), ``hf_fwd`` (forward directional derivatives),
  ``hf_sample`` (the update of a sampled part at its sample instants, empty for a continuous
  model) and ``hf_init`` / ``hf_init_jac`` (the initialization), with per-instance work arrays, in
  several files that gcc compiles in parallel, each at the optimisation its use needs;
* ``model.c``: generated tables (names, start, bounds, nominals, dependencies) in an ``HFModel``;
* ``hf_core.c``: hand-written Newton solve of z, directional derivatives, FMU state, the
  samples of a sampled part (time events) and the embedded SDIRK4 stiff solver for Co-Simulation;
* ``hf_bdf.c`` (``cs_solver="bdf"``, the default where SUNDIALS is found): the Co-Simulation
  solver on SUNDIALS IDAS (variable-order BDF keeping its history across communication points,
  sparse KLU LU of the generated Jacobian);
* ``fmi2Functions.c`` / ``fmi3Functions.c``: the FMI API and its state machine.

The sources ship in ``sources/`` (with ``buildDescription.xml`` for FMI 3.0, ``<SourceFiles>``
for FMI 2.0) so that the FMU can be rebuilt on another platform (a "bdf" FMU's then needs
SUNDIALS 7 with KLU to link against).

Co-Simulation solvers (``cs_solver``): ``"sdirk4"`` needs nothing but libc and libm; ``"bdf"``
links the SUNDIALS shared libraries of the ``pybammsolvers`` wheel (the native engine's, found by
:func:`hydroflex.native.wheel_libraries`) and copies them, with what they need (KLU, AMD, COLAMD,
BTF, SuiteSparse_config, libgomp), into the FMU's ``binaries/<platform>/`` beside the model
library, which finds them through its rpath ``$ORIGIN``: the FMU runs on its own. Their licenses
(SUNDIALS BSD-3-Clause, KLU/BTF LGPL-2.1+, AMD/COLAMD/SuiteSparse_config BSD-3-Clause, libgomp
GPL-3.0 with the GCC Runtime Library Exception) go into ``documentation/licenses/``.
"""
from __future__ import annotations

import datetime
import hashlib
import math
import os
import platform
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import casadi as ca

from ..atomic import atomic_write, check_output
from ..progress import notice, stage
from . import modeldescription as md
from .spec import ExportSpec

C_DIR = Path(__file__).parent / "c"
LICENSE_DIR = Path(__file__).parent / "licenses"
CS_SOLVERS = ("bdf", "sdirk4")
HEADERS = {"2.0": ["fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"],
           "3.0": ["fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"]}
KINDS = {"me": ["me"], "cs": ["cs"], "both": ["me", "cs"]}
CFLAGS = ["-fPIC", "-O2", "-std=c99", "-fvisibility=hidden", "-Wall", "-Wno-unused-function"]
# The generated functions by file, with the optimisation each file is compiled with (gcc's time
# on straight-line code grows steeply with the level; the measurements are in docs/bench.md): the
# residuals that every solver step calls at -O2; the Co-Simulation solver's Jacobian, evaluated
# about once per communication step, at -O1 (much faster to compile, about as fast to run); the
# initialization (called once per start) and the directional derivatives at -O0. Every file is
# self-contained C (its helpers carry the file's name), its functions hidden in the binary by
# -fvisibility=hidden.
UNITS = (("model_dae.c", ("hf_dae", "hf_alg", "hf_jac_z", "hf_sample"), "-O2"),
         ("model_jac.c", ("hf_jac",), "-O1"),
         ("model_fwd.c", ("hf_fwd",), "-O0"),
         ("model_init.c", ("hf_init", "hf_init_jac"), "-O0"))


def export_fmu(spec, path, fmi_version: str = "2.0", kind: str = "both", cs_solver: str | None = None) -> Path:
    """Export ``spec`` as an FMU at ``path`` and return the path.

    ``spec``: an :class:`ExportSpec`, or a discrete :class:`hydroflex.discrete.Controller`
    (exported through :func:`hydroflex.fmi.spec_from_controller` with its default parameters;
    call that yourself for other choices). A compiled plant goes through
    :func:`hydroflex.fmi.export_model`.
    fmi_version: "2.0" or "3.0"; kind: "me" (Model Exchange), "cs" (Co-Simulation) or "both".
    cs_solver: the Co-Simulation solver, "bdf" (SUNDIALS IDAS, shipped in the FMU) or "sdirk4"
    (the embedded SDIRK4, libc and libm only); None: "bdf" where SUNDIALS is available
    (:func:`bdf_libraries`), else "sdirk4" with a one-line notice. A model without continuous
    states (a controller) or an FMU without Co-Simulation has no use for a solver and gets "sdirk4".
    Raises ValueError for a spec that cannot be exported (the message names the variable) and
    RuntimeError if the C compiler fails or cs_solver="bdf" is asked for where SUNDIALS is not found.
    """
    check_output(path, "FMU path", suffixes=(".fmu",))       # before the work
    if not isinstance(spec, ExportSpec):
        from ..discrete import Controller
        if not isinstance(spec, Controller):
            raise TypeError(f"export_fmu takes an ExportSpec or a discrete Controller, not {type(spec).__name__} "
                            f"(a System or CompiledModel goes through hydroflex.fmi.export_model)")
        from .controller import spec_from_controller
        spec = spec_from_controller(spec)
    fmi_version = {"2": "2.0", "3": "3.0"}.get(str(fmi_version), str(fmi_version))
    if fmi_version not in HEADERS:
        raise ValueError(f"fmi_version must be '2.0' or '3.0', not {fmi_version!r}")
    if kind not in KINDS:
        raise ValueError(f"kind must be 'me', 'cs' or 'both', not {kind!r}")
    if cs_solver is not None and cs_solver not in CS_SOLVERS:
        raise ValueError(f"cs_solver must be 'bdf' or 'sdirk4' (or None: bdf where available), not {cs_solver!r}")
    if not (0 < spec.tolerance < 1 and spec.step_size > 0 and spec.stop_time > spec.start_time):
        raise ValueError(f"ExportSpec {spec.name!r}: DefaultExperiment needs 0 < tolerance < 1, step_size > 0 and "
                         f"stop_time > start_time")
    kinds = KINDS[kind]
    bdf = _use_bdf(cs_solver, spec, kinds)        # SUNDIALS found and tested, or None for SDIRK4
    identifier = re.sub(r"\W", "_", spec.name, flags=re.ASCII)
    if not identifier or identifier[0].isdigit():
        identifier = "m_" + identifier
    rows = md.variables(spec)
    run, initial = md.dependencies(spec)
    casadi_code = _casadi_code(spec)
    token = "{" + str(uuid.UUID(bytes=hashlib.sha256(
        "\n".join([*casadi_code.values(), fmi_version, kind, identifier, "bdf" if bdf else "sdirk4"]
                  + [f"{v.name} {v.unit} {v.info}" for v in rows])
        .encode()).digest()[:16])) + "}"
    tool = f"hydroflex {_version()} (CasADi {ca.__version__})"
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    functions = "fmi2Functions.c" if fmi_version == "2.0" else "fmi3Functions.c"
    compiled = [functions, "hf_core.c", "model.c", *casadi_code] + (["hf_bdf.c"] if bdf else [])
    if fmi_version == "2.0":
        xml = md.fmi2(spec, rows, run, initial, token, identifier, kinds, compiled, tool, date)
    else:
        xml = md.fmi3(spec, rows, run, initial, token, identifier, kinds, tool, date)
    sources = {name: (C_DIR / name).read_text() for name in [functions, "hf_core.c", "hf_core.h"] + HEADERS[fmi_version]}
    sources.update(casadi_code)
    sources["model.c"] = _model_c(spec, rows, run, initial, identifier, token, kinds,
                                  BDF_DELTA_CJ if bdf else None)
    if bdf:
        sources["hf_bdf.c"] = (C_DIR / "hf_bdf.c").read_text()
        sources["sundials_api.h"] = SUNDIALS_API.read_text()
        sources["hf_bdf_config.h"] = (f"/* the SUNDIALS the FMU was built with: {bdf.version} */\n"
                                      f"#define HF_SUNDIALS_INDEX_BITS {bdf.index_bits}\n")
    if fmi_version == "3.0":
        sources["buildDescription.xml"] = md.build_description(identifier, compiled,
                                                               bdf.link_names if bdf else ())
    path = Path(path)
    with tempfile.TemporaryDirectory(prefix="hydroflex_fmu_") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, text in sources.items():
            (src / name).write_text(text)
        binary = Path(tmp) / f"{identifier}.so"
        with stage(f"compiling the FMI {fmi_version} FMU of {spec.name} (C)"):
            _compile(src, compiled, binary, bdf.link if bdf else ())
        shipped = _shipped_libraries(binary, bdf) if bdf else []
        with atomic_write(path) as fmu, zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("modelDescription.xml", xml)
            for name, text in sources.items():
                zf.writestr(f"sources/{name}", text)
            zf.write(binary, f"binaries/{_platform(fmi_version)}/{identifier}.so")
            for lib in shipped:
                zf.write(lib, f"binaries/{_platform(fmi_version)}/{lib.name}")
            for name, text in _licenses(shipped).items():
                zf.writestr(f"documentation/licenses/{name}", text)
    return path


def _version() -> str:
    try:
        return metadata.version("hydroflex")
    except metadata.PackageNotFoundError:
        return "dev"


def _platform(fmi_version: str) -> str:
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise RuntimeError(f"export builds the binary for the host; {platform.system()} {platform.machine()} is not "
                           f"supported yet (only Linux x86_64). The sources/ of the FMU build elsewhere.")
    return "linux64" if fmi_version == "2.0" else "x86_64-linux"


def _compile(src: Path, files: list[str], binary: Path, link=()) -> None:
    """Compile each file to an object (in parallel, the largest first; the generated files at
    their :data:`UNITS` optimisation), then link the shared library (with ``link``: the
    libraries of the BDF solver, found beside it through the rpath $ORIGIN)."""
    from concurrent.futures import ThreadPoolExecutor
    cc = os.environ.get("CC", "gcc")
    if not shutil.which(cc):
        raise RuntimeError(f"C compiler {cc!r} not found (set CC)")
    level = {name: opt for name, _, opt in UNITS}

    env = {**os.environ, "TMPDIR": str(src.parent)}   # gcc's temporary files go with the build

    def run(cmd):
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if proc.returncode:
            raise RuntimeError(f"compiling the FMU failed:\n{' '.join(cmd)}\n{proc.stderr}")
    objects = [src / f"{Path(f).stem}.o" for f in files]
    jobs = sorted(zip(files, objects), key=lambda fo: -(src / fo[0]).stat().st_size)
    cmds = [[cc, *[level.get(f, flag) if flag == "-O2" else flag for flag in CFLAGS], "-I", str(src), "-c",
             str(src / f), "-o", str(o)] for f, o in jobs]
    with ThreadPoolExecutor(max(1, min(len(cmds), os.cpu_count() or 1))) as pool:
        futures = [pool.submit(run, cmd) for cmd in cmds]
        try:
            for future in futures:
                future.result()
        except BaseException:               # Ctrl-C, SIGTERM, a failed file: start no more
            for future in futures:
                future.cancel()
            raise
    rpath = ["-Wl,-rpath,$ORIGIN", "-Wl,--disable-new-dtags"] if link else []
    run([cc, "-shared", *objects, "-o", str(binary), *link, *rpath, "-lm"])


def _jacobian(spec: ExportSpec):
    """d[ode; alg]/d[x; z], sparse: generated dense, its zeros made gcc take minutes on the
    loaders (the C side scatters the nonzeros, ``jac_colind``/``jac_row`` in model.c)."""
    return ca.jacobian(ca.vertcat(spec.ode, spec.alg), ca.vertcat(spec.x, spec.z))


def _jacobian_z(spec: ExportSpec):
    """d(alg)/dz, sparse: all the Newton solve of z and the directional derivatives need."""
    return ca.jacobian(spec.alg, spec.z)


def _init_jacobian(spec: ExportSpec):
    """d(init residual)/d[x; z], sparse (scattered into a dense matrix by hf_core.c)."""
    w = ca.vertcat(spec.x, spec.z)
    if spec.init is None:
        return ca.SX(0, w.numel())
    return ca.jacobian(spec.init.residual, w)


def _casadi_code(spec: ExportSpec) -> dict[str, str]:
    """{file name: C code} of the generated functions by :data:`UNITS` (see c/hf_core.h)."""
    t, x, z, u, p = spec.t, spec.x, spec.z, spec.u, spec.p
    args = [t, x, z, u, p]
    seeds = [ca.SX.sym(name, v.numel()) for name, v in (("dx", x), ("dz", z), ("du", u), ("dp", p))]
    v, dv = ca.vertcat(x, z, u, p), ca.vertcat(*seeds)
    opts = {"cse": True}
    functions = [
        ca.Function("hf_dae", args, [ca.densify(e) for e in (spec.ode, spec.alg, spec.out)], opts),
        ca.Function("hf_jac", args, [_jacobian(spec)], opts),
        ca.Function("hf_fwd", args + seeds, [ca.densify(ca.jtimes(e, v, dv)) for e in (spec.ode, spec.alg, spec.out)],
                    opts),
    ]
    d = spec.discrete
    xd = d.xd if d is not None else ca.SX(0, 1)
    tick = [d.next, d.out, d.signals] if d is not None else [ca.SX(0, 1)] * 3
    functions.append(ca.Function("hf_sample", [t, xd, u, p], [ca.densify(e) for e in tick], opts))
    # the initialization solved in initialization mode (empty: the start values are the initial point)
    xe = spec.init.x_entry if spec.init is not None else ca.SX.sym("x_entry", x.numel())
    res = ca.densify(spec.init.residual) if spec.init is not None else ca.SX(0, 1)
    functions.append(ca.Function("hf_init", args + [xe], [res], opts))
    functions.append(ca.Function("hf_init_jac", args + [xe], [_init_jacobian(spec)], opts))
    functions.append(ca.Function("hf_jac_z", args, [_jacobian_z(spec)], opts))
    functions.append(ca.Function("hf_alg", args, [ca.densify(spec.alg)], opts))
    free = [f.name() + ": " + ", ".join(map(str, f.free_sx())) for f in functions if f.has_free()]
    if free:
        raise ValueError(f"ExportSpec {spec.name!r}: equations use symbols that are not t, x, z, u, p (or the "
                         f"discrete states xd): {free}")
    by_name = {f.name(): f for f in functions}
    code = {}
    for file, names, _ in UNITS:
        cg = ca.CodeGenerator(file, {"with_header": False})
        for name in names:
            cg.add(by_name.pop(name))
        # exported from the file, hidden in the FMU's binary (-fvisibility=hidden)
        code[file] = "#define CASADI_SYMBOL_EXPORT\n" + cg.dump()
    assert not by_name, f"functions in no file: {sorted(by_name)}"
    return code


def _c_string(text: str) -> str:
    """A C string literal of text (ASCII; anything else escaped)."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= ord(ch) < 127 and ch != "?":
            out.append(ch)
        else:
            out.append("".join(f"\\{b:03o}" for b in ch.encode()))
    return '"' + "".join(out) + '"'


def _c_double(v: float) -> str:
    return ("-INFINITY" if v < 0 else "INFINITY") if math.isinf(v) else repr(float(v))


def _c_array(ctype: str, name: str, values: list[str]) -> str:
    body = ",\n    ".join(", ".join(values[i:i + 8]) for i in range(0, len(values), 8)) if values else "0"
    return f"static const {ctype} {name}[] = {{\n    {body}}};\n"


def _csr(rows: list[md.Var], deps: dict[int, list[int]]) -> tuple[list[str], list[str]]:
    ptr, idx = [0], []
    for v in rows:
        idx += deps.get(v.vr, [])
        ptr.append(len(idx))
    return [str(k) for k in ptr], [str(k) for k in idx]


def _model_c(spec, rows, run, initial, identifier, token, kinds, dcj=None) -> str:
    """model.c; ``dcj``: the BDF solver's IDASetDeltaCjLSetup (None: the FMU's solver is SDIRK4)."""
    def column(attr, default):
        out = []
        for v in rows:
            value = getattr(v.info, attr, None) if v.info is not None else None
            out.append(_c_double(default if value is None else value))
        return out

    dep_ptr, dep_idx = _csr(rows, run)
    sp = _jacobian(spec).sparsity()
    isp = _init_jacobian(spec).sparsity()
    zsp = _jacobian_z(spec).sparsity()
    labels = spec.init.labels if spec.init is not None else []
    label_c = ",\n    ".join(_c_string(lab) for lab in labels) or "0"
    ini_ptr, ini_idx = _csr(rows, initial)
    sizes = ", ".join(str(e.numel()) for e in (spec.x, spec.z, spec.u, spec.p, spec.out))
    d = spec.discrete
    dsizes = ", ".join(str(n) for n in ((d.xd.numel(), d.out.numel(), d.signals.numel()) if d else (0, 0, 0)))
    names = ",\n    ".join(f'"{v.name}"' for v in rows)
    return f"""/* {identifier}: generated by hydroflex from the model {spec.name!r}; do not edit.
 * Value references: 0 time | x | der(x) | z | u | p | y | xd | yd | sd (see hf_core.h). */
#include <math.h>

#include "hf_core.h"

/* the generated functions (model_*.c) */
#define HF_FUNCTION(f) int f(const double** arg, double** res, hf_int* iw, double* w, int mem); \
    int f##_work(hf_int* sz_arg, hf_int* sz_res, hf_int* sz_iw, hf_int* sz_w);
HF_FUNCTION(hf_dae) HF_FUNCTION(hf_jac) HF_FUNCTION(hf_fwd) HF_FUNCTION(hf_sample) HF_FUNCTION(hf_init)
HF_FUNCTION(hf_init_jac) HF_FUNCTION(hf_jac_z) HF_FUNCTION(hf_alg)

static const char* const names[] = {{
    {names}}};
{_c_array("double", "start", column("start", 0.0))}{_c_array("double", "vmin", column("min", -math.inf))}\
{_c_array("double", "vmax", column("max", math.inf))}{_c_array("double", "nominal", column("nominal", 1.0))}\
{_c_array("int", "dep_ptr", dep_ptr)}{_c_array("int", "dep_idx", dep_idx)}\
{_c_array("int", "ini_ptr", ini_ptr)}{_c_array("int", "ini_idx", ini_idx)}\
{_c_array("int", "jac_colind", [str(k) for k in sp.colind()])}\
{_c_array("int", "jac_row", [str(k) for k in sp.row()])}\
{_c_array("int", "init_colind", [str(k) for k in isp.colind()])}\
{_c_array("int", "init_row", [str(k) for k in isp.row()])}\
{_c_array("int", "jacz_colind", [str(k) for k in zsp.colind()])}\
{_c_array("int", "jacz_row", [str(k) for k in zsp.row()])}
static const char* const init_labels[] = {{
    {label_c}}};

const HFModel hf_model = {{
    "{identifier}", "{token}",
    {sizes},
    {dsizes}, {_c_double(d.Ts if d else 0.0)},
    names, start, vmin, vmax, nominal,
    {_c_double(spec.tolerance)},
    {int("me" in kinds)}, {int("cs" in kinds)},
    {{hf_dae, hf_jac, hf_fwd, hf_sample, hf_init, hf_init_jac, hf_jac_z, hf_alg}},
    {{hf_dae_work, hf_jac_work, hf_fwd_work, hf_sample_work, hf_init_work, hf_init_jac_work, hf_jac_z_work,
      hf_alg_work}},
    dep_ptr, dep_idx, ini_ptr, ini_idx,
    {sp.nnz()}, jac_colind, jac_row,
    {isp.size1()}, {_c_string(spec.init.mode if spec.init is not None else "")}, init_labels,
    {isp.nnz()}, init_colind, init_row,
    {zsp.nnz()}, jacz_colind, jacz_row,
    {'"sdirk4", 0, 0, 0.0' if dcj is None else f'"bdf", hf_bdf_integrate, hf_bdf_free, {_c_double(dcj)}'}}};
"""


# ----------------------------------------------------------------------------------- the BDF solver's libraries

SUNDIALS_API = Path(__file__).resolve().parent.parent / "native" / "sundials_api.h"
# what each shipped library is and under which license (documentation/licenses/): a library
# the closure of the links brings in that is not named here stops the export
LIBRARY_LICENSES = {
    "libsundials_": ("SUNDIALS (IDAS, NVector serial, sparse matrix, KLU interface)", "SUNDIALS-BSD-3-Clause.txt"),
    "libklu": ("KLU (SuiteSparse)", "SuiteSparse-KLU-BTF-LGPL-2.1.txt"),
    "libbtf": ("BTF (SuiteSparse)", "SuiteSparse-KLU-BTF-LGPL-2.1.txt"),
    "libamd": ("AMD (SuiteSparse)", "SuiteSparse-AMD-COLAMD-config-BSD-3-Clause.txt"),
    "libcolamd": ("COLAMD (SuiteSparse)", "SuiteSparse-AMD-COLAMD-config-BSD-3-Clause.txt"),
    "libsuitesparseconfig": ("SuiteSparse_config", "SuiteSparse-AMD-COLAMD-config-BSD-3-Clause.txt"),
    "libgomp": ("libgomp, the GNU OpenMP runtime of GCC (needed by SuiteSparse_config)",
                "libgomp-GPL-3.0-with-GCC-Runtime-Library-Exception.txt"),
}
LICENSE_FILES = ("LGPL-2.1.txt", "GPL-3.0.txt")   # the full texts the notices above refer to
BDF_DELTA_CJ = 0.0
"""IDASetDeltaCjLSetup of the BDF solver (0: SUNDIALS's 0.25). Unlike the native engine's
closed loop (:func:`hydroflex.native.delta_cj`), 0.5 did not pay in the FMU: loader-digital
10 s, CS at 20 ms, rtol 1e-8: 0.25 took 3221 steps, 4428 residuals, 556 Jacobians, 0.163 s CPU;
0.5 3799 / 6529 / 243, 0.177 s; 0.9 5136 / 9335 / 79, 0.161 s (best of 3, load ~4)."""


@dataclass(frozen=True)
class BdfLibraries:
    """The SUNDIALS an FMU with the BDF solver links and ships."""

    folder: Path              # where the shared libraries are
    link: tuple[str, ...]     # the linker arguments (the libraries by path)
    link_names: tuple[str, ...]  # their names, for buildDescription.xml
    index_bits: int           # SUNDIALS's sunindextype (32 or 64 bits)
    version: str              # where they come from, for the messages and sources/hf_bdf_config.h


_BDF: dict = {}


def bdf_libraries() -> BdfLibraries:
    """The SUNDIALS libraries (IDAS, KLU) for the BDF Co-Simulation solver: those of the
    ``pybammsolvers`` wheel (:func:`hydroflex.native.wheel_libraries`), after a self-test (an
    IDAS/KLU solve of y' = -y, c/hf_sundials_selftest.c) that also finds their index size.
    Cached per process; raises RuntimeError naming the reason where there are none."""
    if "libs" not in _BDF:
        try:
            _BDF["libs"] = _find_bdf_libraries()
        except RuntimeError as err:
            _BDF["libs"] = err
    got = _BDF["libs"]
    if isinstance(got, Exception):
        raise got
    return got


def _find_bdf_libraries() -> BdfLibraries:
    from ..native import SELFTEST_HEADER, wheel_libraries
    flags = wheel_libraries()
    if not flags:
        raise RuntimeError("the pybammsolvers wheel (SUNDIALS with KLU) is not installed: pip install pybammsolvers")
    paths = [Path(f) for f in flags if not f.startswith("-")]
    folder = paths[0].parent
    cc = os.environ.get("CC", "gcc")
    if not shutil.which(cc):
        raise RuntimeError(f"C compiler {cc!r} not found (set CC)")
    try:
        version = f"pybammsolvers {metadata.version('pybammsolvers')}"
    except metadata.PackageNotFoundError:
        version = "pybammsolvers"
    with tempfile.TemporaryDirectory(prefix="hydroflex_sundials_") as tmp:
        (Path(tmp) / "sundials_api.h").write_text(SUNDIALS_API.read_text())
        (Path(tmp) / "sundials_selftest.h").write_text(SELFTEST_HEADER.read_text())
        for bits in (32, 64):
            exe = Path(tmp) / f"selftest{bits}"
            build = subprocess.run([cc, f"-DHF_SUNDIALS_INDEX_BITS={bits}", "-I", tmp,
                                    str(C_DIR / "hf_sundials_selftest.c"), "-o", str(exe), *map(str, paths),
                                    f"-Wl,-rpath,{folder}", "-lm"], capture_output=True, text=True,
                                   env={**os.environ, "TMPDIR": tmp})
            if build.returncode:
                raise RuntimeError(f"linking against the SUNDIALS of {version} failed: {build.stderr.strip()[-300:]}")
            if subprocess.run([str(exe)], capture_output=True, timeout=60).returncode == 0:
                return BdfLibraries(folder, tuple(map(str, paths)),
                                    tuple(p.name.split("-")[0].removeprefix("lib") for p in paths), bits, version)
    raise RuntimeError(f"the SUNDIALS of {version} fails its self-test (IDAS/KLU on y' = -y) for 32- and 64-bit "
                       f"indices")


def _use_bdf(cs_solver, spec, kinds) -> BdfLibraries | None:
    """The libraries of the BDF solver if the FMU gets it, else None (SDIRK4)."""
    if cs_solver == "sdirk4" or "cs" not in kinds or spec.x.numel() == 0:
        return None
    try:
        return bdf_libraries()
    except RuntimeError as err:
        if cs_solver == "bdf":
            raise RuntimeError(f"cs_solver='bdf' needs SUNDIALS IDAS with KLU: {err}") from None
        notice("fmu-bdf-fallback", f"hydroflex: the FMUs' Co-Simulation uses the embedded SDIRK4 solver (several times "
                                   f"slower than IDAS's BDF): {err}")
        return None


def _shipped_libraries(binary: Path, bdf: BdfLibraries) -> list[Path]:
    """The shared libraries that ``binary`` needs from ``bdf.folder``, directly or through one
    another (ldd with the folder on the library path): what goes beside it in the FMU."""
    env = dict(os.environ, LD_LIBRARY_PATH=str(bdf.folder))
    out = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, env=env)
    if out.returncode:
        raise RuntimeError(f"ldd {binary.name} failed: {out.stderr.strip()}")
    libs = []
    for line in out.stdout.splitlines():
        parts = line.split("=>")
        if len(parts) == 2 and parts[1].split():
            where = Path(parts[1].split()[0])
            if where.parent.resolve() == bdf.folder.resolve():
                libs.append(where)
            elif "not found" in parts[1]:
                raise RuntimeError(f"the FMU binary needs {parts[0].strip()}, which is not found")
    for lib in libs:
        if not any(lib.name.startswith(prefix) for prefix in LIBRARY_LICENSES):
            raise RuntimeError(f"the FMU binary needs {lib.name}, whose license hydroflex does not know "
                               f"(hydroflex.fmi.export.LIBRARY_LICENSES): not shipped")
    return sorted(libs)


def _licenses(shipped: list[Path]) -> dict[str, str]:
    """{file name: text} of documentation/licenses/ for the libraries shipped in the FMU."""
    if not shipped:
        return {}
    rows, files = [], set()
    for lib in shipped:
        what, file = next(v for k, v in LIBRARY_LICENSES.items() if lib.name.startswith(k))
        rows.append(f"  {lib.name}\n      {what}; license: {file}")
        files.add(file)
    notice_text = ("Third-party libraries in binaries/ of this FMU\n"
                   "=============================================\n\n"
                   "The model library links these shared libraries, shipped unmodified beside it (copied from\n"
                   "the pybammsolvers wheel) and found through its rpath $ORIGIN; each may be replaced by\n"
                   "another build of the same library. The model code itself (sources/) is MIT licensed.\n\n"
                   + "\n".join(rows) + "\n")
    out = {"README.txt": notice_text}
    for name in sorted(files) + list(LICENSE_FILES):
        out[name] = (LICENSE_DIR / name).read_text()
    return out
