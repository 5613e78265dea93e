"""Signals and control: :mod:`~hydroflex.components.control.interfaces`
(RealInput, RealOutput), :mod:`.signals`
(continuous sources: Constant, Gain, Ramp, Step, Sine, Pulse, TimeTable), :mod:`.continuous`
(continuous blocks a System contains: LimPID, FirstOrder, SlewRateLimiter, Limiter,
DeadZone), :mod:`.blocks` (the discrete-time blocks of
:class:`hydroflex.discrete.Controller`: filters, PID, GMA, state machines, c2d).

``hydroflex.components.control.PID`` (any name of :mod:`.blocks`) still works as before the
domains: the blocks load on first use, since they need :mod:`hydroflex.discrete`."""
from importlib import import_module

from . import continuous, interfaces, signals  # noqa: F401


def __getattr__(name):
    blocks = import_module(f"{__name__}.blocks")
    if name == "blocks":
        return blocks
    if name.startswith("__") or not hasattr(blocks, name):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(blocks, name)


def __dir__():
    return sorted(set(globals()) | set(import_module(f"{__name__}.blocks").__all__))
