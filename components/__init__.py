"""The hydroflex component library (installed as ``hydroflex.components``)."""
from .signals import Constant, Gain, Ramp, RealInput, RealOutput
from .translational import (Compliant, Damper, Fixed, Flange, Force, ForceSensor, Mass,
                            PositionSensor, Rod, SpeedSensor, Spring, SpringDamper)
from .hydraulic import (P_ATM, CheckValve, Cylinder, FlowSensor, FlowSource, Hose,
                        HydraulicPort, HydraulicTwoPort, LoadSensingPump, Orifice, PistonVolume,
                        PressureSensor,
                        PressureSource, Pump, ReliefValve, SignalFlowSource, SignalPressureSource,
                        Tank, VariableOrifice, Volume, bulk_modulus,
                        pressure_floor)
from .rotational import (AngleSensor, AngularSpeedSensor, Inertia, RotCompliant, RotDamper,
                         RotFixed, RotFlange, RotSpring, RotSpringDamper, Torque, TorqueSensor)
from . import planar
from .actuators import PlanarCylinder
from .vehicle import Tyre
from .displacement import FixedPump, HydraulicMotor, VariablePump
from .accumulator import Accumulator
from .valves import (DigitalFlowControlUnit, DigitalValveSystem4, MaxSelect, OnOffValve,
                     ProportionalValve43, PumpMotor, ShuttleValve)
