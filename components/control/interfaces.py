"""Real signal connectors (the continuous sources and the control library build on these)."""
from __future__ import annotations

from hydroflex.core import Connector, Signal

__all__ = ["RealInput", "RealOutput"]


class RealInput(Connector):
    """Real signal input ``u``; left unconnected at the top level it becomes a model input."""

    domain = "signal"
    causality = "input"
    u = Signal(0.0, doc="signal value")


class RealOutput(Connector):
    """Real signal output ``u`` (drives every input it is connected to)."""

    domain = "signal"
    causality = "output"
    u = Signal(0.0, doc="signal value")
