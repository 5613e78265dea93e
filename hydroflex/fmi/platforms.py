"""The platforms an FMU carries binaries for, and the C compiler that builds each.

* ``linux``: the host's Linux x86-64 with gcc (``$CC``): ``binaries/linux64`` (FMI 2.0),
  ``binaries/x86_64-linux`` (FMI 3.0), a ``.so`` built ``-fPIC``;
* ``windows``: Windows x86-64 with the mingw-w64 cross compiler ``x86_64-w64-mingw32-gcc``
  (Debian package ``gcc-mingw-w64-x86-64``): ``binaries/win64`` / ``binaries/x86_64-windows``,
  a ``.dll``. The FMI headers mark the ``fmi2*``/``fmi3*`` functions ``__declspec(dllexport)``
  under ``_WIN32``, so the DLL exports those and nothing else; x86-64 Windows has one calling
  convention, which is FMI's. The DLL links libgcc statically (``-static-libgcc``) and takes
  nothing but KERNEL32 and the C runtime msvcrt (both part of every Windows) from the system.

``platforms(choice)`` turns the ``--platform`` option into the list to build: ``"auto"`` (the
default) is Linux plus every other platform whose compiler is found, ``"linux"``, ``"windows"``
or ``"all"`` (both, each compiler required). The environment variable ``HYDROFLEX_FMU_PLATFORM``
sets the default (the test suite sets ``linux``: its FMUs are run on the host only, and a
Windows binary doubles an export's compile time). :func:`runner` says how to run a target's
executables here (natively, or under wine64 for Windows), for the self-test of the BDF solver's
libraries.
"""
from __future__ import annotations

import os
import platform as host
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..cachedir import cache_dir

PLATFORM_CHOICES = ("auto", "linux", "windows", "all")


@dataclass(frozen=True)
class Platform:
    """One target of the FMU's binaries: its name, compiler and folders."""

    name: str                   # "linux" or "windows"
    cc: str                     # the C compiler command
    folder2: str                # binaries/<folder> in FMI 2.0
    folder3: str                # binaries/<folder> in FMI 3.0
    suffix: str                 # the shared library's file suffix
    cflags: tuple[str, ...]     # beyond hydroflex.fmi.export.CFLAGS
    ldflags: tuple[str, ...]    # linking the shared library
    package: str                # the Debian package of the compiler (for the messages)

    def folder(self, fmi_version: str) -> str:
        """The folder under ``binaries/`` for ``fmi_version`` ("2.0" or "3.0")."""
        return self.folder2 if fmi_version == "2.0" else self.folder3

    def found(self) -> bool:
        """True if the compiler is on the PATH."""
        return shutil.which(self.cc) is not None


def linux() -> Platform:
    """The host's Linux x86-64 (gcc, or ``$CC``); RuntimeError on another host."""
    if host.system() != "Linux" or host.machine() not in ("x86_64", "AMD64"):
        raise RuntimeError(f"export builds its Linux binary on the host; {host.system()} {host.machine()} is not "
                           f"supported yet (only Linux x86_64). The sources/ of the FMU build elsewhere.")
    return Platform("linux", os.environ.get("CC", "gcc"), "linux64", "x86_64-linux", ".so", ("-fPIC",), (), "gcc")


WINDOWS = Platform("windows", "x86_64-w64-mingw32-gcc", "win64", "x86_64-windows", ".dll", (),
                   ("-static-libgcc", "-Wl,--no-insert-timestamp"), "gcc-mingw-w64-x86-64")


def platform_choice(choice: str | None = None) -> str:
    """``choice``, or for None ``$HYDROFLEX_FMU_PLATFORM``, else "auto"; ValueError if unknown."""
    choice = choice or os.environ.get("HYDROFLEX_FMU_PLATFORM") or "auto"
    if choice not in PLATFORM_CHOICES:
        raise ValueError(f"platform (--platform, HYDROFLEX_FMU_PLATFORM) must be one of "
                         f"{', '.join(PLATFORM_CHOICES)}, not {choice!r}")
    return choice


def platforms(choice: str | None = None) -> list[Platform]:
    """The platforms to build for ``choice`` (see :func:`platform_choice`); RuntimeError naming
    the missing compiler of a platform asked for by name, ValueError for an unknown choice."""
    choice = platform_choice(choice)
    wanted = {"auto": [linux(), WINDOWS], "linux": [linux()], "windows": [WINDOWS],
              "all": [linux(), WINDOWS]}[choice]
    out = []
    for target in wanted:
        if target.found():
            out.append(target)
        elif choice != "auto" or target.name == "linux":
            raise RuntimeError(f"platform {target.name}: the C compiler {target.cc!r} is not found (Debian package "
                               f"{target.package}{'; or set CC' if target.name == 'linux' else ''})")
    return out


@dataclass(frozen=True)
class Runner:
    """How to run an executable built for a target on this host: ``[*command, exe]`` with ``env``."""

    command: tuple[str, ...]
    env: dict | None            # None: the current environment


def wine() -> str | None:
    """The wine64 command (on the PATH, or Debian's ``/usr/lib/wine/wine64``), or None."""
    for name in ("wine64", "wine"):
        if shutil.which(name):
            return shutil.which(name)
    return "/usr/lib/wine/wine64" if Path("/usr/lib/wine/wine64").is_file() else None


def runner(target: Platform) -> Runner | None:
    """How to run ``target``'s executables here: Linux natively; Windows under wine64 (quiet,
    no Mono/Gecko prompts, in ``$WINEPREFIX`` or else its own prefix in the hydroflex cache);
    None where wine64 is not found."""
    if target.name == "linux":
        return Runner((), None)
    command = wine()
    if command is None:
        return None
    env = dict(os.environ, WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    env.setdefault("WINEPREFIX", str(cache_dir() / "wine"))
    return Runner((command,), env)
