"""The paper's signal-level results reproduced (``mslms paper``): no MuJoCo, only the controller library."""

from .reproduction import BEYOND_PAPER, CaseRun, PaperConfig, PaperResult, PlantVariant, reproduce, run_case

__all__ = ["BEYOND_PAPER", "CaseRun", "PaperConfig", "PaperResult", "PlantVariant", "reproduce", "run_case"]
