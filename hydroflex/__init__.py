"""hydroflex: acausal modelling, simulation and FMU export of hydraulic mobile machines.

Pipeline: declare (:mod:`hydroflex.core`, ``hydroflex.components``) -> compose
(:class:`System`) -> compile (:mod:`hydroflex.compile`) -> simulate (:mod:`hydroflex.simulate`)
-> export (:mod:`hydroflex.fmi`).
"""
from .core import Component, Connector, ModelError, Param, System, Var, der, time
from .compile import CompiledModel, StructureError, compile_model
from .eliminate import PivotWarning
from .initialize import InitializationError, InitializationWarning
from .simulate import BoundsWarning, InputWarning, SimulationError, simulate
from .models import list_models, load_model
from .results import to_csv

__version__ = "0.1.0"
__all__ = ["Component", "Connector", "ModelError", "Param", "System", "Var", "der", "time",
           "CompiledModel", "StructureError", "compile_model", "PivotWarning",
           "InitializationError", "BoundsWarning", "InputWarning", "InitializationWarning",
           "SimulationError", "simulate", "list_models", "load_model", "to_csv"]
