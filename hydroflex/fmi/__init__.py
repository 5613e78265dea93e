"""FMU export (FMI 2.0 and 3.0, Model Exchange and Co-Simulation) of a compiled hydroflex model."""
from .export import export_fmu
from .spec import ExportSpec, VariableInfo

__all__ = ["export_fmu", "ExportSpec", "VariableInfo"]
