"""What long work tells the person waiting: progress bars, stages and one-line notices.

Everything goes to stderr, and only where someone watches: a terminal on both stdout and
stderr, or a notebook. Piped or redirected output carries the results alone. ``set_quiet(True)``
(the CLI's ``--quiet``, or ``HYDROFLEX_QUIET=1``) silences bars, stages and notices.

- :func:`bar`: a tqdm bar over counted work (runs of a demo, a sweep, a cross-check);
- :func:`stage`: one line for work that takes a while with nothing to count (compiling a
  model, building the native engine), shown only when it lasts longer than ``after`` seconds,
  closed with its duration;
- :func:`notice`: a one-line message shown once per process and key (the engine a run falls
  back to, with the fix).
"""
from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

__all__ = ["bar", "notice", "set_quiet", "stage", "watched"]

_QUIET = [os.environ.get("HYDROFLEX_QUIET", "") not in ("", "0")]
_SHOWN: set = set()
_LOCK = threading.Lock()


def set_quiet(quiet: bool = True) -> None:
    """Silence (or restore) progress bars, stages and notices for this process."""
    _QUIET[0] = bool(quiet)


def watched() -> bool:
    """True where a person watches the output: not quiet, and a terminal on stdout and stderr
    or a Jupyter kernel."""
    if _QUIET[0]:
        return False
    if "ipykernel" in sys.modules:
        return True
    try:
        return sys.stdout.isatty() and sys.stderr.isatty()
    except (AttributeError, ValueError):        # replaced or closed streams
        return False


def bar(total: int, desc: str, enabled: bool | None = None, initial: int = 0, unit: str = "run"):
    """A tqdm progress bar on stderr (disabled where nobody watches, or ``enabled=False``)."""
    from tqdm.auto import tqdm
    show = watched() if enabled is None else (enabled and not _QUIET[0])
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, disable=not show,
                file=sys.stderr, leave=False, dynamic_ncols=True)


@contextlib.contextmanager
def stage(desc: str, after: float = 1.0):
    """``with stage("compiling loader-prop"):`` prints ``desc ...`` once the work has lasted
    ``after`` seconds and ``desc: 6.1 s`` when it ends (nothing for quick work)."""
    if not watched():
        yield
        return
    t0 = time.perf_counter()
    shown = threading.Event()

    def show():
        with _LOCK:
            sys.stderr.write(f"hydroflex: {desc} ...")
            sys.stderr.flush()
            shown.set()

    timer = threading.Timer(after, show)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        with _LOCK:
            if shown.is_set():
                sys.stderr.write(f"\rhydroflex: {desc}: {time.perf_counter() - t0:.1f} s\n")
                sys.stderr.flush()


def notice(key: str, message: str) -> None:
    """Print ``message`` on stderr once per process for ``key`` (unless quiet)."""
    with _LOCK:
        if _QUIET[0] or key in _SHOWN:
            return
        _SHOWN.add(key)
    print(message, file=sys.stderr, flush=True)
