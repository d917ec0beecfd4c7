"""Signal generators and linear signal-level plants (numpy/scipy only)."""

from .paper_cases import PAPER_CASES, paper_case
from .plants import second_order_plant

__all__ = ["PAPER_CASES", "paper_case", "second_order_plant"]
