"""Hydraulic domain: :mod:`~hydroflex.components.hydraulic.interfaces`
(the port, the two-port partial, the oil :data:`OIL`,
the low-pressure bulk modulus), :mod:`.basic` (sources, volumes, orifices and pressure valves,
the cylinder, pumps, sensors), :mod:`.valves` (directional valves, load sensing, digital
flow-control units, pump-motor), :mod:`.control_valves` (load-holding, pressure- and
flow-control valves, the LS section), :mod:`.directional` (4/3 valve with selectable centre),
:mod:`.displacement` (shaft-driven pumps and motor),
:mod:`.accumulator`, :mod:`.actuators` (the cylinder between planar frames),
:mod:`.lines` (the line in N segments with friction and inertance)."""
from .interfaces import (OIL, P_ATM, Fluid, FluidProperty, HydraulicPort, HydraulicTwoPort,
                         OilParams, bulk_modulus, pressure_floor)
from .basic import (CheckValve, Cylinder, DisplacementParams, FlowSensor, FlowSource, Hose,
                    LoadSensingPump, Orifice, PistonVolume, PressureSensor, PressureSource,
                    PressureValve, Pump, ReliefValve, SignalFlowSource, SignalPressureSource,
                    Tank, VariableOrifice, Volume)
from .valves import (DigitalFlowControlUnit, DigitalValveSystem4, MaxSelect, OnOffValve,
                     ProportionalValve43, PumpMotor, ShuttleValve)
from .control_valves import (CounterbalanceValve, FlowControlValve, LSSection, PilotCheckValve,
                             PressureCompensator, ReducingRelievingValve, ReducingValve,
                             SequenceValve, TwoStageReliefValve)
from .directional import DirectionalValve43
from .displacement import FixedPump, HydraulicMotor, VariablePump
from .accumulator import Accumulator
from .actuators import PlanarCylinder
from .lines import Line, LineSegment
