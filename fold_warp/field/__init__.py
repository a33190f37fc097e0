"""The compensatory force field: allocation QP, contact map, corrective wrench, the ForceField."""

from fold_warp.field.allocation import AllocationError, admissible_set, allocate, tangent_basis

__all__ = ["allocate", "admissible_set", "tangent_basis", "AllocationError"]
