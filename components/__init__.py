"""The hydroflex component library (installed as ``hydroflex.components``), one subpackage
per domain, each with its connectors in one ``interfaces`` module:

- :mod:`.hydraulic`: ports, the two-port partial and the oil (:data:`OIL`, declared once);
  sources, volumes, orifices, pressure valves, cylinder, pumps (shared declarations in
  ``DisplacementParams``), directional and digital valves, motor, accumulator;
- :mod:`.mechanical`: translational, rotational (``rotational.Spring``, ``rotational.Fixed``,
  ...), planar multibody, the flexible beam, the tyre;
- :mod:`.control`: signal connectors and sources, the continuous blocks a System contains
  (``LimPID``, ``FirstOrder``, ...), the discrete-time controller blocks;
- lines (:mod:`.hydraulic.lines`) and the engine (:mod:`.mechanical.engine`).

The everyday names are importable from here; the domain modules also under their short
paths (``hydroflex.components.rotational``, ``.translational``, ``.planar``, ``.valves``,
...), as before.  Each component's docstring ends with a Parameters section generated from
its declarations (:func:`hydroflex.core.parameters_section`).  The names of hydroflex 0.1
that carried a prefix (``RotSpring``, ``RotFixed``, ``RotFlange``, ...) still import, with a
DeprecationWarning, until hydroflex 0.3.
"""
import sys as _sys

from . import control, hydraulic, mechanical
from .control.interfaces import RealInput, RealOutput
from .control.signals import Constant, Gain, Pulse, Ramp, Sine, Step, TimeTable
from .control.continuous import DeadZone, FirstOrder, LimPID, Limiter, SlewRateLimiter
from .mechanical.interfaces import Flange, Frame, RotationalFlange
from .mechanical.translational import (Compliant, Damper, Fixed, Force, ForceSensor, Mass,
                                       PositionSensor, Rod, SpeedSensor, Spring, SpringDamper)
from .mechanical import beam, planar, rotational, translational, vehicle
from .mechanical.rotational import (AngleSensor, AngularSpeedSensor, Inertia, Torque,
                                    TorqueSensor)
from .mechanical.vehicle import Tyre
from .mechanical.engine import Engine
from .hydraulic import (OIL, P_ATM, Accumulator, CheckValve, Cylinder, DigitalFlowControlUnit,
                        DigitalValveSystem4, FixedPump, FlowSensor, FlowSource, Fluid, Hose,
                        HydraulicMotor, HydraulicPort, HydraulicTwoPort, LoadSensingPump,
                        MaxSelect, OnOffValve, Orifice, PistonVolume, PlanarCylinder,
                        PressureSensor, PressureSource, ProportionalValve43, Pump, PumpMotor,
                        ReliefValve, ShuttleValve, SignalFlowSource, SignalPressureSource, Tank,
                        VariableOrifice, VariablePump, Volume, bulk_modulus, pressure_floor)
from .hydraulic import (CounterbalanceValve, DirectionalValve43, FlowControlValve, LSSection,
                        PilotCheckValve, PressureCompensator, ReducingRelievingValve,
                        ReducingValve, SequenceValve, TwoStageReliefValve)
from .hydraulic import (accumulator, actuators, control_valves, directional, displacement, lines,
                        valves)
from .hydraulic.lines import Line, LineSegment
from .control import continuous, signals
from .mechanical import engine
from .deprecation import deprecated_names

# the module paths of hydroflex 0.1 (one module per domain file) resolve to their new homes
for _old, _module in {"translational": translational, "rotational": rotational,
                      "planar": planar, "beam": beam, "vehicle": vehicle, "valves": valves,
                      "displacement": displacement, "accumulator": accumulator,
                      "actuators": actuators, "signals": signals}.items():
    _sys.modules.setdefault(f"{__name__}.{_old}", _module)

__getattr__ = deprecated_names(__name__, {
    f"Rot{name}": (f"hydroflex.components.rotational.{name}",
                   lambda name=name: getattr(rotational, name))
    for name in ("Flange", "Compliant", "Spring", "Damper", "SpringDamper", "Fixed")})
