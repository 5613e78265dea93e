"""FMU export (FMI 2.0 and 3.0, Model Exchange and Co-Simulation) of a compiled hydroflex model or a
discrete controller, its cross-check through fmpy, a co-simulation master over FMUs, and the import
of a Co-Simulation FMU as the sampled controller of a hydroflex plant (FMUController)."""
from .bridge import build_shipped, export_model, interface_markdown, spec_from_model
from .controller import SHIPPED_CONTROLLERS, load_controller, spec_from_controller
from .cosim import CoSimulationError, cosimulate, read_table
from .crosscheck import crosscheck, crosscheck_controller
from .export import export_fmu
from .importer import FMUController
from .spec import DiscretePart, ExportSpec, VariableInfo

__all__ = ["export_fmu", "ExportSpec", "VariableInfo", "DiscretePart", "export_model", "spec_from_model",
           "spec_from_controller", "load_controller", "SHIPPED_CONTROLLERS", "build_shipped",
           "interface_markdown", "crosscheck", "crosscheck_controller", "cosimulate", "read_table",
           "CoSimulationError", "FMUController"]
