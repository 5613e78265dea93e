"""Mechanical domain: :mod:`~hydroflex.components.mechanical.interfaces`
(translational and rotational flanges, the planar
frame), :mod:`.translational`, :mod:`.rotational` (``rotational.Spring``, ...),
:mod:`.planar` (multibody), :mod:`.beam` (the flexible GBE beam), :mod:`.vehicle` (tyre),
:mod:`.engine` (the diesel engine: a droop speed source with a torque limit)."""
from . import interfaces, translational, rotational, planar, beam, vehicle, engine  # noqa: F401
