"""Procedural robot hands and articulated objects (see hands.py, objects.py)."""

from fold_warp.assets.hands import HANDS, HandInfo, build_hand_spec, get_design, load_user_hand  # noqa: F401
from fold_warp.assets.objects import OBJECTS, Anchors, ArticulatedObject, get_object  # noqa: F401
