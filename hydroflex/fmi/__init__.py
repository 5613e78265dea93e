"""FMU export (FMI 2.0 and 3.0, Model Exchange and Co-Simulation) of a compiled hydroflex model,
its cross-check through fmpy, and a co-simulation master over FMUs."""
from .bridge import build_shipped, export_model, interface_markdown, spec_from_model
from .cosim import CoSimulationError, cosimulate, read_table
from .crosscheck import crosscheck
from .export import export_fmu
from .spec import ExportSpec, VariableInfo

__all__ = ["export_fmu", "ExportSpec", "VariableInfo", "export_model", "spec_from_model", "build_shipped",
           "interface_markdown", "crosscheck", "cosimulate", "read_table", "CoSimulationError"]
