"""Write docs/components.md: every component of hydroflex.components, one row each, with its
law's one-line summary and its counterparts in OpenHydraulics, Hopsan and Simscape.

    python docs/make_components_table.py            (from the repository root; a second)

The rows come from the library itself (every Component class in hydroflex.components and
its domain modules, private and discrete-block ones left out); the summary is the first
paragraph of the class docstring, or ``LAW`` below where that paragraph does not state the
law.  The counterparts are written by hand in ``COUNTERPARTS``: a new component adds its row
there (``"Name": ("OpenHydraulics name", "Hopsan name", "Simscape name")``, "" for none;
the key is the name as imported: ``"Line"``, or ``"rotational.Spring"``,
``"hydraulic.PressureValve"`` for a class only in its domain package or module), and
``LAW`` a one-line law if the docstring's first paragraph lacks it; then run the script.
tests/test_docs_components.py fails while a component has no entry or the file is stale.
"""
from __future__ import annotations

import importlib
import inspect
import os
import pathlib
import pkgutil
import sys
import tempfile

OH = "OpenHydraulics."
HOP = "Hopsan "
SIM = "Simscape "

COUNTERPARTS = {
    # hydraulic: sources, volumes, restrictions, valves
    "Tank": ("Components.Volumes.Tank", "HydraulicTankC", "Reservoir (IL)"),
    "PressureSource": ("Basic.ConstPressureSource", "HydraulicPressureSourceC",
                       "Pressure Source (IL)"),
    "SignalPressureSource": ("Basic.VarPressureSource", "HydraulicPressureSourceC (input)",
                             "Controlled Pressure Source (IL)"),
    "FlowSource": ("Basic.ConstVolumeSource", "HydraulicFlowSourceQ", "Flow Rate Source (IL)"),
    "SignalFlowSource": ("Basic.VarVolumeSource", "HydraulicFlowSourceQ (input)",
                         "Controlled Flow Rate Source (IL)"),
    "Volume": ("Basic.VolumeClosed", "HydraulicVolumeMultiPort", "Constant Volume Chamber (IL)"),
    "PistonVolume": ("Basic.FluidPower2MechTrans", "", "Translational Mechanical Converter (IL)"),
    "Orifice": ("Basic.SharpEdgedOrifice", "HydraulicTurbulentOrifice", "Orifice (IL)"),
    "VariableOrifice": ("Basic.VariableRestriction", "HydraulicTurbulentOrifice (input)",
                        "Orifice (IL), variable"),
    "HydraulicTwoPort": ("Interfaces.PartialFluidComponent (two ports)", "", ""),
    "hydraulic.PressureValve": ("", "HydraulicPressureReliefValveG (its law)",
                                "Pressure Relief Valve (IL) (its law)"),
    "CheckValve": ("Components.Valves.CheckValve", "HydraulicCheckValve", "Check Valve (IL)"),
    "ReliefValve": ("Components.Valves.ReliefValve", "HydraulicPressureReliefValveG",
                    "Pressure Relief Valve (IL)"),
    "Hose": ("Components.Lines.Line (one segment)", "HydraulicHose", "Pipe (IL), one segment"),
    "Line": ("Components.Lines.Line", "HydraulicTLMlossless / HydraulicTLMRLineR", "Pipe (IL)"),
    "LineSegment": ("Basic.WallFriction + inertance", "", "Pipe (IL) segment"),
    "ShuttleValve": ("Components.Valves.ShuttleValve", "Hydraulic33ShuttleValve",
                     "Shuttle Valve (IL)"),
    "MaxSelect": ("", "", ""),
    "OnOffValve": ("", "Hydraulic22DirectionalValve", "2-Way Directional Valve (IL)"),
    "DigitalFlowControlUnit": ("", "", ""),
    "DigitalValveSystem4": ("", "", ""),
    "ProportionalValve43": ("Components.Valves.DirectionalValves.V4_3CC",
                            "Hydraulic43LoadSensingValve", "4-Way Directional Valve (IL)"),
    # the valves of hydraulic.control_valves and .directional (branch h-libvalve; rows that
    # wait for those classes are left out of the table until they are present)
    "CounterbalanceValve": ("", "HydraulicCounterBalanceValveG / HydraulicOverCenterValve",
                            "Counterbalance Valve (IL)"),
    "PilotCheckValve": ("", "HydraulicPilotControlledCheckValve",
                        "Pilot-Operated Check Valve (IL)"),
    "ReducingValve": ("", "HydraulicPressureReducingValveG", "Pressure-Reducing Valve (IL)"),
    "ReducingRelievingValve": ("", "HydraulicPressureControlValve33",
                               "Pressure-Reducing 3-Way Valve (IL)"),
    "SequenceValve": ("", "HydraulicPressureControlValveG", ""),
    "TwoStageReliefValve": ("", "HydraulicPressureRelief2ValveG (relief with spool dynamics)",
                            ""),
    "FlowControlValve": ("", "", "Pressure-Compensated Flow Control Valve (IL)"),
    "PressureCompensator": ("Components.Valves.PostPCValve (a post-compensator)",
                            "HydraulicPressureCompensatingValveG",
                            "Pressure Compensator Valve (IL)"),
    "LSSection": ("Components.Valves.DirectionalValves.V6_3CCLS", "Hydraulic43LoadSensingValve",
                  ""),
    "DirectionalValve43": ("Components.Valves.DirectionalValves.V4_3CC / V4_3OC / V4_3OCTandem / "
                           "V4_3OCFloat", "Hydraulic43Valve / Hydraulic43ValveNeutralToTank / "
                           "Hydraulic43ValveNeutralSupplyToTank", "4-Way Directional Valve (IL)"),
    # actuators, pumps, motors, accumulator
    "Cylinder": ("Components.Cylinders.DoubleActingCylinder", "HydraulicCylinderC",
                 "Double-Acting Actuator (IL)"),
    "PlanarCylinder": ("", "", "Double-Acting Actuator (IL) + Multibody joint"),
    "Pump": ("Components.MotorsPumps.VariableDisplacementPump",
             "HydraulicVariableDisplacementPump", "Variable-Displacement Pump (IL)"),
    "LoadSensingPump": ("Components.MotorsPumps.PCLSPump", "HydraulicPressureControlledPump",
                        "Variable-Displacement Pump (IL) + LS control"),
    "PumpMotor": ("Components.MotorsPumps.Motor", "HydraulicMachineC",
                  "Variable-Displacement Pump (IL), four-quadrant"),
    "displacement.DisplacementPump": ("Basic.BaseClasses.PartialPumpMotor", "", ""),
    "FixedPump": ("Components.MotorsPumps.ConstantDisplacementPump",
                  "HydraulicFixedDisplacementPump", "Fixed-Displacement Pump (IL)"),
    "VariablePump": ("Components.MotorsPumps.VariableDisplacementPump",
                     "HydraulicVariableDisplacementPump", "Variable-Displacement Pump (IL)"),
    "HydraulicMotor": ("Components.MotorsPumps.Motor", "HydraulicFixedDisplacementMotorQ",
                       "Fixed-Displacement Motor (IL)"),
    "Accumulator": ("Components.Volumes.Accumulator", "HydraulicAckumulator",
                    "Gas-Charged Accumulator (IL)"),
    # sensors
    "PressureSensor": ("Components.Sensors.PressureSensor", "HydraulicPressureSensor",
                       "Pressure Sensor (IL)"),
    "FlowSensor": ("Components.Sensors.FlowSensor", "HydraulicFlowSensor",
                   "Flow Rate Sensor (IL)"),
    # translational (MSL Mechanics.Translational in the Modelica column's stead)
    "Mass": ("(MSL) Translational.Components.Mass", "MechanicTranslationalMass", "Mass"),
    "Spring": ("(MSL) Translational.Components.Spring", "MechanicTranslationalSpring",
               "Translational Spring"),
    "Damper": ("(MSL) Translational.Components.Damper", "", "Translational Damper"),
    "SpringDamper": ("(MSL) Translational.Components.SpringDamper", "", ""),
    "Compliant": ("(MSL) Translational.Interfaces.PartialCompliant", "", ""),
    "Fixed": ("(MSL) Translational.Components.Fixed", "MechanicFixedPosition",
              "Mechanical Translational Reference"),
    "Rod": ("(MSL) Translational.Components.Rod", "", ""),
    "Force": ("(MSL) Translational.Sources.Force", "MechanicTranslationalCSource (force)",
              "Ideal Force Source"),
    "PositionSensor": ("(MSL) Translational.Sensors.PositionSensor", "MechanicPositionSensor",
                       "Ideal Translational Motion Sensor"),
    "SpeedSensor": ("(MSL) Translational.Sensors.SpeedSensor", "MechanicSpeedSensor",
                    "Ideal Translational Motion Sensor"),
    "ForceSensor": ("(MSL) Translational.Sensors.ForceSensor", "MechanicForceSensor",
                    "Ideal Force Sensor"),
    # rotational
    "Inertia": ("(MSL) Rotational.Components.Inertia", "MechanicRotationalInertia", "Inertia"),
    "rotational.Spring": ("(MSL) Rotational.Components.Spring", "MechanicTorsionalSpring",
                          "Rotational Spring"),
    "rotational.Damper": ("(MSL) Rotational.Components.Damper", "", "Rotational Damper"),
    "rotational.SpringDamper": ("(MSL) Rotational.Components.SpringDamper", "", ""),
    "rotational.Compliant": ("(MSL) Rotational.Interfaces.PartialCompliant", "", ""),
    "rotational.Fixed": ("(MSL) Rotational.Components.Fixed", "",
                         "Mechanical Rotational Reference"),
    "Torque": ("(MSL) Rotational.Sources.Torque", "", "Ideal Torque Source"),
    "AngleSensor": ("(MSL) Rotational.Sensors.AngleSensor", "MechanicAngleSensor",
                    "Ideal Rotational Motion Sensor"),
    "AngularSpeedSensor": ("(MSL) Rotational.Sensors.SpeedSensor", "MechanicAngularVelocitySensor",
                           "Ideal Rotational Motion Sensor"),
    "TorqueSensor": ("(MSL) Rotational.Sensors.TorqueSensor", "MechanicTorqueSensor",
                     "Ideal Torque Sensor"),
    "Engine": ("", "", "Generic Engine (Driveline), speed governor"),
    # planar multibody, beam, tyre
    "planar.Fixed": ("(PlanarMechanics) Parts.Fixed", "", "World Frame (Multibody)"),
    "planar.Body": ("(PlanarMechanics) Parts.Body", "", "Solid (Multibody)"),
    "planar.Bar": ("(PlanarMechanics) Parts.FixedTranslation", "", "Rigid Transform (Multibody)"),
    "planar.PointMass": ("(PlanarMechanics) Parts.Body (no inertia)", "", "Solid (Multibody)"),
    "planar.FixedTranslation": ("(PlanarMechanics) Parts.FixedTranslation", "",
                                "Rigid Transform (Multibody)"),
    "planar.ExternalLoad": ("(PlanarMechanics) Sources.WorldForce", "",
                            "External Force and Torque (Multibody)"),
    "planar.Revolute": ("(PlanarMechanics) Joints.Revolute", "", "Revolute Joint (Multibody)"),
    "planar.Prismatic": ("(PlanarMechanics) Joints.Prismatic", "", "Prismatic Joint (Multibody)"),
    "planar.LineForce": ("(PlanarMechanics) Sources.RelativeForce", "",
                         "Internal Force (Multibody)"),
    "planar.RelativeAngleSensor": ("(PlanarMechanics) Sensors.RelativeSensor", "",
                                   "Transform Sensor (Multibody)"),
    "planar.PositionSensor": ("(PlanarMechanics) Sensors.AbsolutePosition", "",
                              "Transform Sensor (Multibody)"),
    "planar.VelocitySensor": ("(PlanarMechanics) Sensors.AbsoluteVelocity", "",
                              "Transform Sensor (Multibody)"),
    "planar.AccelerationSensor": ("(PlanarMechanics) Sensors.AbsoluteSensor", "",
                                  "Transform Sensor (Multibody)"),
    "beam.BendingJoint": ("", "", "Revolute Joint + Rotational Spring-Damper"),
    "beam.Segment": ("", "", "Solid (Multibody)"),
    "beam.GBEBeam": ("", "", "Flexible Beam (Multibody, reduced order)"),
    "Tyre": ("", "", "Tire (Magic Formula), vertical part"),
    # signals (MSL Blocks in the Modelica column's stead) and continuous control
    "Constant": ("(MSL) Blocks.Sources.Constant", "SignalConstant", "Constant (Simulink)"),
    "Gain": ("(MSL) Blocks.Math.Gain", "SignalGain", "Gain (Simulink)"),
    "Ramp": ("(MSL) Blocks.Sources.Ramp", "SignalRamp", "Ramp (Simulink)"),
    "Step": ("(MSL) Blocks.Sources.Step", "SignalStep / SignalSoftStep", "Step (Simulink)"),
    "Sine": ("(MSL) Blocks.Sources.Sine", "SignalSineWave", "Sine Wave (Simulink)"),
    "Pulse": ("(MSL) Blocks.Sources.Pulse", "SignalPulseWave", "Pulse Generator (Simulink)"),
    "TimeTable": ("(MSL) Blocks.Sources.TimeTable", "Signal1DLookupTable (of time)",
                  "1-D Lookup Table / From Workspace (Simulink)"),
    "LimPID": ("(MSL) Blocks.Continuous.LimPID", "SignalPID", "PID Controller (Simulink)"),
    "FirstOrder": ("(MSL) Blocks.Continuous.FirstOrder", "SignalFirstOrderTransferFunction",
                   "Transfer Fcn (Simulink)"),
    "SlewRateLimiter": ("(MSL) Blocks.Nonlinear.SlewRateLimiter", "SignalRateLimiter",
                        "Rate Limiter (Simulink)"),
    "Limiter": ("(MSL) Blocks.Nonlinear.Limiter", "SignalSaturation", "Saturation (Simulink)"),
    "DeadZone": ("(MSL) Blocks.Nonlinear.DeadZone", "SignalDeadZone", "Dead Zone (Simulink)"),
}
"""name -> (OpenHydraulics (or, marked (MSL)/(PlanarMechanics), the Modelica library's),
Hopsan default library, Simscape Fluids isothermal liquid (IL) or another Simscape/Simulink
block) names; "" where the library has none."""

LAW = {
    "Step": "y = offset + height*cubic_step((t - t_start)/t_rise): a step smoothed over t_rise",
    "Sine": "y = offset + amplitude*sin(2 pi f (t - t_start) + phase) from t_start",
    "Pulse": "amplitude during the first width of every period from t_start, edges smoothed "
             "over t_rise",
    "TimeTable": "y(t) from (t_k, y_k) points: linear interpolation or hold (jumps smoothed "
                 "over t_rise), ends held",
    "LimPID": "y = clip(k (e + x_i + D)), D = Td de/dt through a Td/N filter, back-calculation "
              "anti-windup",
    "SlewRateLimiter": "der(y) = clip((u - y)/T, falling, rising)",
    "Engine": "tau = clip(k_droop (w_set - w), 0, min(tau_peak, P_max/w)), J der(w) = tau + "
              "flange.tau",
    "Line": "N segments rho (L/N)/A der(q) = dp - friction (Hagen-Poiseuille/Blasius) between "
            "N+1 volumes (dp/dt = B/V sum q; half volumes at the ends)",
    "LineSegment": "rho l/A der(q) = dp - friction_drop(q) (Hagen-Poiseuille laminar, Blasius "
                   "turbulent)",
    "PistonVolume": "V = V0 + A s, dp/dt = B/V (q - A der(s)), flange.f = -(p - P_ATM) A",
    "Orifice": "q = Cd A sqrt(2/rho) dp/(dp^2 + dp_t^2)^(1/4)",
    "FixedPump": "Q = D w/(2 pi) - C_leak dp, tau = dp D/(2 pi)/eta_hm (shaft-driven or at n)",
    "VariablePump": "as FixedPump with D = D_max eps, T der(eps) = clip(eps_cmd, -1, 1) - eps",
    "displacement.DisplacementPump": "partial: Q = D w/(2 pi) - C_leak dp, "
                                     "tau = dp D/(2 pi)/eta_hm",
    "HydraulicMotor": "Q = D w/(2 pi) + C_leak dp, tau = eta_hm dp D/(2 pi)",
    "Hose": "a Volume (with the hose wall's modulus) and an Orifice(Cd 0.8) in series",
}
"""name -> one-line law, where the docstring's first paragraph does not state it."""

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "components.md"

HEAD = """# Component library

Every component of `hydroflex.components` with its law in one line (the full law, its
parameters with units and its connectors are in each class's docstring) and its nearest
counterpart in OpenHydraulics (Modelica; where OpenHydraulics has none, the Modelica Standard
Library or PlanarMechanics, marked), Hopsan's default library and Simscape (Fluids, isothermal
liquid "IL", or the Simscape/Simulink block named).  A counterpart is the nearest component,
not an identical law.  The discrete-time controller blocks (`hydroflex.components.control.
blocks`: PID, LowPass, RateLimiter, Saturation, ...) run at a sample time in a
`hydroflex.discrete.Controller` and are not listed here; the continuous `LimPID`,
`FirstOrder`, `SlewRateLimiter`, `Limiter` and `DeadZone` below are parts of a System.

Generated by `python docs/make_components_table.py`; a new component adds its counterparts
to the `COUNTERPARTS` dict in that script.

| component | module | law | OpenHydraulics / Modelica | Hopsan | Simscape |
|---|---|---|---|---|---|
"""


def components() -> dict[str, type]:
    """{name as imported: class} for every public Component class of the library."""
    import hydroflex.components as lib
    from hydroflex.core import Component
    found = {}
    top = {id(v): n for n, v in vars(lib).items() if inspect.isclass(v)}
    for info in pkgutil.walk_packages(lib.__path__, lib.__name__ + "."):
        if info.name.endswith(".blocks"):
            continue
        module = importlib.import_module(info.name)
        for name, cls in vars(module).items():
            if (inspect.isclass(cls) and issubclass(cls, Component) and not name.startswith("_")
                    and cls.__module__ == module.__name__):
                domain = info.name.split(".")[2]          # hydraulic, mechanical, control
                key = (top.get(id(cls))
                       or (f"{domain}.{name}" if getattr(getattr(lib, domain), name, None) is cls
                           else f"{info.name.rsplit('.', 1)[-1]}.{name}"))
                found[key] = cls
    return dict(sorted(found.items(), key=lambda kv: (kv[1].__module__, kv[0])))


def summary(name: str, cls: type) -> str:
    """The law in one line: LAW, else the docstring's first paragraph."""
    if name in LAW:
        return LAW[name]
    doc = inspect.getdoc(cls) or ""
    first = " ".join(doc.split("\n\n", 1)[0].split())
    if len(first) > 160 and ". " in first:            # a long paragraph: its first sentence
        first = first.split(". ", 1)[0] + "."
    return first


def cell(text: str) -> str:
    return text.replace("|", "\\|") if text else "—"


def table() -> str:
    rows = []
    for name, cls in components().items():
        if name not in COUNTERPARTS:
            raise SystemExit(f"make_components_table.py: {name} ({cls.__module__}) has no entry "
                             "in COUNTERPARTS; add its OpenHydraulics, Hopsan, Simscape names")
        module = cls.__module__.removeprefix("hydroflex.components.")
        oh, hop, sim = COUNTERPARTS[name]
        rows.append(f"| `{name}` | {module} | {cell(summary(name, cls))} | {cell(oh)} "
                    f"| {cell(hop)} | {cell(sim)} |")
    return HEAD + "\n".join(rows) + "\n"


def main():
    text = table()
    fd, tmp = tempfile.mkstemp(dir=OUT.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, OUT)
    print(f"wrote {OUT.relative_to(ROOT)} ({text.count(chr(10)) - HEAD.count(chr(10))} rows)",
          file=sys.stderr)


if __name__ == "__main__":
    main()
