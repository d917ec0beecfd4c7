"""Signal generators and linear signal-level plants (numpy/scipy only)."""

from .gearmesh import (
    GearMeshBlock,
    GearMeshGenerator,
    GearMeshSpec,
    SpeedProfile,
    Tachometer,
    ToneLine,
    mesh_orders,
)
from .paper_cases import PAPER_CASES, paper_case
from .plants import second_order_plant

__all__ = ["PAPER_CASES", "paper_case", "second_order_plant"]
__all__ += ["GearMeshBlock", "GearMeshGenerator", "GearMeshSpec", "SpeedProfile"]
__all__ += ["Tachometer", "ToneLine", "mesh_orders"]
