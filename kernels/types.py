"""What the kernels share: vector types, MuJoCo geom-type codes, the object's hinge axis.

Installed as ``fold_warp.kernels.types``; every kernel module and host-side user imports these from
here instead of defining its own.
"""

from __future__ import annotations

import mujoco
import warp as wp

# FP32 vectors: a wrench (force, torque), MuJoCo-Warp's contact friction (5 coefficients), a
# generalized force on the object's 7 DoF (root wrench + hinge torque)
vec5 = wp.types.vector(length=5, dtype=float)
vec6 = wp.types.vector(length=6, dtype=float)
vec7 = wp.types.vector(length=7, dtype=float)

# FP64 vectors of the allocation QP: solver info (4), pyramid-facet slacks/duals (5), a wrench (6)
vec4d = wp.types.vector(length=4, dtype=wp.float64)
vec5d = wp.types.vector(length=5, dtype=wp.float64)
vec6d = wp.types.vector(length=6, dtype=wp.float64)

# MuJoCo geom types (mujoco.mjtGeom) as plain ints, usable inside Warp kernels
GEOM_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
GEOM_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
GEOM_ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)
GEOM_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
GEOM_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
GEOM_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)

# The articulated object's hinge: the top part rotates about the canonical origin by the axis-angle
# HINGE_AXIS * alpha (ARCTIC's convention), i.e. R_z(-alpha). Kernels that write the rotation or the
# hinge torque out for this axis (R_z(-alpha), torque . axis = -t_z) are checked against it in tests.
HINGE_AXIS = (0.0, 0.0, -1.0)
