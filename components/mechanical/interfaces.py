"""Mechanical connectors: translational and rotational flanges, planar frames.

Each carries its across variables (position, angle) and the through variables the outside
exerts on the component through it, positive into the component (MSL conventions).  The
domain modules use them under short names: ``translational.Flange``, ``rotational.Flange``,
``planar.Frame``.
"""
from __future__ import annotations

from hydroflex.core import Across, Connector, Through

__all__ = ["Flange", "RotationalFlange", "Frame"]


class Flange(Connector):
    """Translational flange: position s [m], force f [N] on the component (positive in +s)."""

    domain = "translational"
    s = Across(0.0, unit="m", doc="absolute position", nominal=0.1)
    f = Through(0.0, unit="N", doc="force on the component, positive in +s", nominal=1e3)


class RotationalFlange(Connector):
    """Rotational flange: angle phi [rad], torque tau [N.m] on the component."""

    domain = "rotational"
    phi = Across(0.0, unit="rad", doc="absolute angle")
    tau = Through(0.0, unit="N.m", doc="torque on the component", nominal=1e3)


class Frame(Connector):
    """Planar frame: x, y [m], phi [rad]; fx, fy [N], tau [N.m] on the component (world frame)."""

    domain = "planar"
    x = Across(0.0, unit="m", doc="x position", nominal=1.0, state_priority=-1)
    y = Across(0.0, unit="m", doc="y position", nominal=1.0, state_priority=-1)
    phi = Across(0.0, unit="rad", doc="angle", state_priority=-1)
    fx = Through(0.0, unit="N", doc="force x on the component", nominal=1e3)
    fy = Through(0.0, unit="N", doc="force y on the component", nominal=1e3)
    tau = Through(0.0, unit="N.m", doc="torque on the component", nominal=1e3)
