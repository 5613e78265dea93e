"""SUNDIALS and SuiteSparse KLU as static PIC archives, for an FMU binary that carries its solver.

A BDF Co-Simulation FMU links IDAS, the serial N_Vector, the sparse SUNMatrix and the KLU linear
solver of SUNDIALS, and KLU, BTF, AMD, COLAMD and SuiteSparse_config of SuiteSparse, *into* its
one shared library, with their symbols hidden (``-Wl,--exclude-libs,ALL`` and a version script
exporting ``fmi2*``/``fmi3*`` only, :func:`hydroflex.fmi.export`): an importer that holds another
SUNDIALS in its global namespace cannot bind the FMU's calls to it, and the FMU needs nothing but
libc and libm.

:func:`build_static_libs` builds the archives once from Debian's source packages ``sundials``
(6.4.1 in bookworm) and ``suitesparse`` (5.12.0), fetched with ``apt-get source --download-only``
(a ``deb-src`` entry is needed), SUNDIALS with its CMake build, the five SuiteSparse libraries
with their own Makefiles (``static`` target, OpenMP off: no libgomp). The compiler is an
argument, so the same recipe cross-compiles (``cc="x86_64-w64-mingw32-gcc"``: ``ar``/``ranlib``
of the same prefix, CMake's ``CMAKE_SYSTEM_NAME=Windows``). The result sits in the hydroflex
cache directory (:func:`hydroflex.cachedir.cache_dir`, ``static-libs/``), one folder per target,
compiler, index size and source version, with a manifest of each archive's SHA-256 that is
checked before every use (a damaged cache is rebuilt).

Requirements: the C compiler with its ``ar`` and ``ranlib``; to build (not to use the cache)
``make`` and ``cmake`` (Debian's or ``pip install cmake``); and for the sources ``apt-get`` with a ``deb-src`` entry or a ``sources`` folder that
holds the two ``.orig.tar.xz`` files. Where any is missing :class:`StaticBuildError` names it.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..cachedir import cache_dir
from ..progress import notice

__all__ = ["StaticLibs", "StaticBuildError", "build_static_libs", "PACKAGES", "ARCHIVES"]

RECIPE = 5
"""Bumped whenever the build commands below change (a new cache folder)."""
PACKAGES = ("sundials", "suitesparse")
"""Debian source packages the archives are built from."""
SUITESPARSE_LIBS = (("SuiteSparse_config", "SuiteSparse_config", "libsuitesparseconfig.a"),
                    ("AMD", "AMD/Lib", "libamd.a"), ("COLAMD", "COLAMD/Lib", "libcolamd.a"),
                    ("BTF", "BTF/Lib", "libbtf.a"), ("KLU", "KLU/Lib", "libklu.a"))
ARCHIVES = ("libsundials_idas.a", "libsundials_sunlinsolklu.a", "libsundials_sunmatrixsparse.a",
            "libsundials_nvecserial.a", "libklu.a", "libbtf.a", "libamd.a", "libcolamd.a",
            "libsuitesparseconfig.a")
"""The archives in link order (each after those that call it)."""
SUNDIALS_OPTIONS = ("-DBUILD_SHARED_LIBS=OFF", "-DBUILD_STATIC_LIBS=ON", "-DCMAKE_POSITION_INDEPENDENT_CODE=ON",
                    "-DCMAKE_BUILD_TYPE=Release", "-DBUILD_ARKODE=OFF", "-DBUILD_CVODE=OFF", "-DBUILD_CVODES=OFF",
                    "-DBUILD_IDA=OFF", "-DBUILD_IDAS=ON", "-DBUILD_KINSOL=OFF", "-DBUILD_FORTRAN_MODULE_INTERFACE=OFF",
                    "-DEXAMPLES_ENABLE_C=OFF", "-DEXAMPLES_ENABLE_CXX=OFF", "-DEXAMPLES_INSTALL=OFF",
                    "-DBUILD_TESTING=OFF", "-DSUNDIALS_PRECISION=double", "-DENABLE_KLU=ON")
HIDDEN = "-fvisibility=hidden"
LICENSES = {"SUNDIALS-LICENSE.txt": ("sundials", "LICENSE"), "SUNDIALS-NOTICE.txt": ("sundials", "NOTICE"),
            "KLU-License.txt": ("suitesparse", "KLU/Doc/License.txt"),
            "BTF-License.txt": ("suitesparse", "BTF/Doc/License.txt"),
            "AMD-License.txt": ("suitesparse", "AMD/Doc/License.txt"),
            "COLAMD-License.txt": ("suitesparse", "COLAMD/Doc/License.txt"),
            "LGPL-2.1.txt": ("suitesparse", "KLU/Doc/lesser.txt")}
"""The upstream license files copied into ``licenses/`` of the build (name: (package, path in it));
SuiteSparse_config's notice (its source's header: no licensing restrictions) goes beside them."""
LGPL_SOURCES = "SuiteSparse-KLU-BTF-src.tar.xz"
"""The source of the LGPL-2.1 libraries (KLU, BTF, with the SuiteSparse_config they build with),
as built: shipped in a BDF FMU so that its user can modify them and relink (LGPL-2.1 section 6)."""
LGPL_PARTS = ("KLU/Source", "KLU/Include", "KLU/Lib", "KLU/Doc/License.txt", "KLU/Doc/lesser.txt", "KLU/README.txt",
              "BTF/Source", "BTF/Include", "BTF/Lib", "BTF/Doc", "BTF/README.txt", "SuiteSparse_config")


class StaticBuildError(RuntimeError):
    """The static libraries cannot be built here (the message names the missing tool or step)."""


@dataclass(frozen=True)
class StaticLibs:
    """Built static archives: link ``archives`` (in this order) and compile with ``-I include``."""

    root: Path                     # the cache folder
    include: Path                  # SUNDIALS and SuiteSparse headers
    licenses: Path                 # the upstream license files (:data:`LICENSES`)
    lgpl_sources: Path             # :data:`LGPL_SOURCES`
    archives: tuple[Path, ...]     # :data:`ARCHIVES`, in link order
    index_bits: int                # SUNDIALS's sunindextype (32 or 64)
    version: str                   # e.g. "SUNDIALS 6.4.1, SuiteSparse 5.12.0 (Debian sources ...)"
    cc: str                        # the compiler they were built with
    build_commands: str            # the commands that built them (for the FMU's relinking notes)


def build_static_libs(cc: str = "gcc", *, index_bits: int = 64, system_name: str | None = None,
                      sources: str | os.PathLike | None = None, jobs: int | None = None) -> StaticLibs:
    """Static PIC archives of SUNDIALS (IDAS, KLU interface) and SuiteSparse KLU for ``cc``,
    built once and cached (their SHA-256 checked on every call).

    cc: the C compiler (name on PATH or path), e.g. "gcc" or "x86_64-w64-mingw32-gcc"; ``ar`` and
    ``ranlib`` of the same prefix are used. index_bits: SUNDIALS's index size, 32 or 64.
    system_name: CMake's CMAKE_SYSTEM_NAME for a cross build (default: "Windows" for a mingw
    compiler, else the host). sources: a folder with (or to receive) the Debian ``.orig.tar.xz``
    sources (default: ``static-libs/sources`` in the cache). jobs: parallel make jobs (default:
    the number of CPUs). Raises :class:`StaticBuildError` naming what is missing.
    """
    if index_bits not in (32, 64):
        raise ValueError(f"build_static_libs: index_bits must be 32 or 64, not {index_bits!r}")
    tools = _toolchain(cc, ("cc", "ar", "ranlib"))
    if system_name is None and "mingw" in Path(cc).name:
        system_name = "Windows"
    top = cache_dir() / "static-libs"
    src = Path(sources) if sources else top / "sources"
    tarballs = _sources(src)
    target = _run([tools["cc"], "-dumpmachine"], "the C compiler").strip()
    compiler = _run([tools["cc"], "--version"], "the C compiler").splitlines()[0]
    key = hashlib.sha256(json.dumps([RECIPE, target, compiler, index_bits, system_name,
                                     sorted((p.name, p.stat().st_size) for p in tarballs.values())]).encode()
                         ).hexdigest()[:16]
    root = top / f"{target}-{index_bits}-{key}"
    got = _verified(root)
    if got is not None:
        return got
    if root.exists():
        notice(f"static-libs-damaged-{key}", f"hydroflex: the cached static libraries in {root} fail their "
                                             f"SHA-256 check: rebuilding them")
        shutil.rmtree(root)
    tools.update(_toolchain(cc, ("make", "cmake")))          # needed to build only
    top.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="build-", dir=top) as tmp:
        work = Path(tmp)
        prefix = work / "out"
        commands = _build(tools, tarballs, work, prefix, index_bits, system_name, jobs or os.cpu_count() or 1)
        versions = {name: re.sub(r"\+.*", "", p.name.split("_")[1].split(".orig")[0]).split(":")[-1]
                    for name, p in tarballs.items()}
        manifest = {"version": f"SUNDIALS {versions['sundials']}, SuiteSparse {versions['suitesparse']} "
                               f"(Debian source packages: {', '.join(p.name for p in tarballs.values())})",
                    "cc": cc, "index_bits": index_bits, "commands": commands,
                    "sha256": {str(p.relative_to(prefix)): _sha256(p) for p in _payload(prefix)}}
        (prefix / "MANIFEST.json").write_text(json.dumps(manifest, indent=1))
        try:
            os.replace(prefix, root)                     # whole or not at all
        except OSError:
            if _verified(root) is None:                  # another process made it first: keep theirs
                raise
    got = _verified(root)
    if got is None:
        raise StaticBuildError(f"the static libraries built in {root} fail their SHA-256 check")
    return got


def _toolchain(cc: str, roles) -> dict[str, str]:
    """The tools of ``roles`` (cc, ar, ranlib of the compiler's prefix; make, cmake) by path;
    StaticBuildError names the missing one."""
    m = re.match(r"(.*-)?(gcc|cc|clang)(-[\d.]+)?$", Path(cc).name)
    prefix = (m.group(1) or "") if m else ""
    names = {"cc": cc, "ar": prefix + "ar", "ranlib": prefix + "ranlib", "make": "make", "cmake": "cmake"}
    out = {}
    for role in roles:
        name = names[role]
        found = shutil.which(name)
        if not found:
            hint = {"cmake": " (apt-get install cmake, or pip install cmake)", "make": " (apt-get install make)"}
            raise StaticBuildError(f"static SUNDIALS/KLU build: {role} {name!r} not found{hint.get(role, '')}")
        out[role] = found
    return out


def _sources(folder: Path) -> dict[str, Path]:
    """{package: its .orig.tar.xz}, fetched with apt-get source --download-only where absent."""
    def find():
        return {p: sorted(folder.glob(f"{p}_*.orig.tar.*")) for p in PACKAGES}
    got = find()
    if not all(got.values()):
        if not shutil.which("apt-get"):
            raise StaticBuildError(f"static SUNDIALS/KLU build: no sources in {folder} and no apt-get to fetch "
                                   f"them ({', '.join(PACKAGES)} Debian source packages)")
        folder.mkdir(parents=True, exist_ok=True)
        notice("static-libs-sources", f"hydroflex: fetching the Debian sources of {' and '.join(PACKAGES)} "
                                      f"(apt-get source --download-only) into {folder}")
        proc = subprocess.run(["apt-get", "source", "--download-only", *PACKAGES], cwd=folder,
                              capture_output=True, text=True)
        got = find()
        if proc.returncode or not all(got.values()):
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            raise StaticBuildError(f"static SUNDIALS/KLU build: apt-get source {' '.join(PACKAGES)} failed "
                                   f"(a deb-src entry is needed): {last}")
    return {p: hits[-1] for p, hits in got.items()}


def _build(tools, tarballs, work: Path, prefix: Path, index_bits: int, system_name, jobs: int) -> str:
    """Unpack, build SuiteSparse's five libraries with make and SUNDIALS with CMake, install into
    ``prefix`` (lib/, include/); return the commands, as text, for the FMU's relinking notes."""
    lib, inc = prefix / "lib", prefix / "include"
    lib.mkdir(parents=True)
    inc.mkdir()
    log: list[str] = []
    ss_tar = tarballs["suitesparse"]
    notice(f"static-libs-ss-{work.name}", f"hydroflex: building SuiteSparse KLU, BTF, AMD, COLAMD and "
                                          f"SuiteSparse_config from {ss_tar.name} (static, PIC, no OpenMP)")
    top = _unpack(ss_tar, work, [d for _, d, _ in SUITESPARSE_LIBS])
    flags = f"-O3 -fPIC {HIDDEN}"
    for name, sub, archive in SUITESPARSE_LIBS:
        cmd = [tools["make"], "-C", str(top / sub), f"-j{jobs}", "static", f"CC={tools['cc']}",
               f"AR={tools['ar']}", "ARFLAGS=rv", f"RANLIB={tools['ranlib']}", "CFOPENMP=", "AUTOCC=no", "CUDA=no",
               f"OPTIMIZATION={flags}"]
        _run(cmd, f"make of SuiteSparse {name}")
        log.append(" ".join(["make", "-C", f"SuiteSparse/{sub}", "static", "CC=$CC", "CFOPENMP=", "AUTOCC=no",
                             "CUDA=no", f"OPTIMIZATION='{flags}'"]))
        shutil.copy2(top / sub / archive, lib / archive)
    for d in ("SuiteSparse_config",) + tuple(f"{n}/Include" for n, _, _ in SUITESPARSE_LIBS[1:]):
        for h in (top / d).glob("*.h"):
            shutil.copy2(h, inc / h.name)
    su_tar = tarballs["sundials"]
    notice(f"static-libs-su-{work.name}", f"hydroflex: building SUNDIALS IDAS with KLU from {su_tar.name} "
                                          f"(static, PIC, {index_bits}-bit indices)")
    su = _unpack(su_tar, work, None)
    build = work / "sundials-build"
    found = {"KLU": "libklu.a", "AMD": "libamd.a", "COLAMD": "libcolamd.a", "BTF": "libbtf.a",
             "SUITESPARSECONFIG": "libsuitesparseconfig.a"}   # by path: FindKLU's search misses them on Windows
    options = [*SUNDIALS_OPTIONS, f"-DSUNDIALS_INDEX_SIZE={index_bits}", f"-DKLU_INCLUDE_DIR={inc}",
               f"-DKLU_LIBRARY_DIR={lib}", *(f"-D{k}_LIBRARY={lib / a}" for k, a in found.items()),
               f"-DCMAKE_C_FLAGS={HIDDEN}"]
    cross = [f"-DCMAKE_SYSTEM_NAME={system_name}"] if system_name else []
    _run([tools["cmake"], "-S", str(su), "-B", str(build), f"-DCMAKE_C_COMPILER={tools['cc']}",
          f"-DCMAKE_AR={tools['ar']}", f"-DCMAKE_RANLIB={tools['ranlib']}", f"-DCMAKE_INSTALL_PREFIX={prefix}",
          "-DCMAKE_INSTALL_LIBDIR=lib", *cross, *options], "cmake configure of SUNDIALS")
    _run([tools["cmake"], "--build", str(build), f"-j{jobs}"], "cmake build of SUNDIALS")
    _run([tools["cmake"], "--install", str(build)], "cmake install of SUNDIALS")
    log.append(" ".join(["cmake -S sundials -B build -DCMAKE_C_COMPILER=$CC", *cross, *SUNDIALS_OPTIONS,
                         f"-DSUNDIALS_INDEX_SIZE={index_bits}", "-DKLU_INCLUDE_DIR=$PREFIX/include",
                         "-DKLU_LIBRARY_DIR=$PREFIX/lib", *(f"-D{k}_LIBRARY=$PREFIX/lib/{a}" for k, a in found.items()),
                         f"-DCMAKE_C_FLAGS={HIDDEN}",
                         "-DCMAKE_INSTALL_PREFIX=$PREFIX -DCMAKE_INSTALL_LIBDIR=lib"]))
    log.append("cmake --build build && cmake --install build")
    (prefix / "licenses").mkdir()
    for name, (package, path) in LICENSES.items():
        shutil.copy2((top if package == "suitesparse" else su) / path, prefix / "licenses" / name)
    config = (top / "SuiteSparse_config" / "SuiteSparse_config.c").read_text()
    notice_start = config.index("/* Copyright")
    (prefix / "licenses" / "SuiteSparse_config-notice.txt").write_text(
        config[notice_start:config.index("*/", notice_start) + 2] + "\n")
    with tarfile.open(prefix / LGPL_SOURCES, "w:xz") as tf:
        for part in LGPL_PARTS:
            tf.add(top / part, f"{top.name}/{part}", filter=_as_released)
    missing = [a for a in ARCHIVES if not (lib / a).is_file()]
    if missing:
        raise StaticBuildError(f"static SUNDIALS/KLU build: {', '.join(missing)} not produced in {lib}")
    return "\n".join(log)


def _unpack(tarball: Path, into: Path, parts: list[str] | None) -> Path:
    """Extract ``tarball`` (only the folders ``parts`` of its top folder, if given) into ``into``;
    return its top folder."""
    with tarfile.open(tarball) as tf:
        top = None
        members = []
        for m in tf:
            head, _, rest = m.name.partition("/")
            top = top or head
            if parts is None or any(rest == p or rest.startswith(p.split("/")[0] + "/") for p in parts):
                members.append(m)
        tf.extractall(into, members=members, filter="data")
    return into / top


def _as_released(member: tarfile.TarInfo) -> tarfile.TarInfo | None:
    """A member of the LGPL sources tarball as the release has it: no build products, no owner,
    folders without the build's time (the same tarball from every build)."""
    if member.name.endswith((".o", ".a")):
        return None
    member.uid = member.gid = 0
    member.uname = member.gname = ""
    if member.isdir():
        member.mtime = 0
    return member


def _run(cmd: list[str], what: str) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        lines = (proc.stderr.strip() or proc.stdout.strip()).splitlines()
        tail = [line.strip() for line in lines if "rror" in line][:3] or lines[-3:]
        raise StaticBuildError(f"static SUNDIALS/KLU build: {what} failed (exit {proc.returncode}): "
                               + " | ".join(tail))
    return proc.stdout


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _payload(root: Path) -> list[Path]:
    """The files of a build that its manifest hashes: the archives, licenses and LGPL sources."""
    return [*(root / "lib" / a for a in ARCHIVES), *(root / "licenses" / n for n in LICENSES),
            root / "licenses" / "SuiteSparse_config-notice.txt", root / LGPL_SOURCES]


def _verified(root: Path) -> StaticLibs | None:
    """The StaticLibs of a cache folder whose files match its manifest's SHA-256, else None."""
    try:
        manifest = json.loads((root / "MANIFEST.json").read_text())
        if any(_sha256(p) != manifest["sha256"][str(p.relative_to(root))] for p in _payload(root)):
            return None
        return StaticLibs(root, root / "include", root / "licenses", root / LGPL_SOURCES,
                          tuple(root / "lib" / a for a in ARCHIVES), manifest["index_bits"], manifest["version"],
                          manifest["cc"], manifest["commands"])
    except (OSError, ValueError, KeyError):
        return None
