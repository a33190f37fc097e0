"""Built-in robot hands, the floating wrist, mirroring, and users' own hands (the public names).

The code lives in three rooms: `hand_designs` (the four built-in designs), `hand_spec` (the design
data model, the MjSpec builder, mirroring, the floating wrist) and `user_hand` (the URDF/MJCF
loader of a user's hand); this module re-exports their public names.

The conventions (hand frame, mirroring, the floating wrist, keypoint sites) are described in
`fold_warp.assets.hand_spec`.
"""

from fold_warp.assets.hand_designs import HANDS, allegro, get_design, inspire, schunk, xhand
from fold_warp.assets.hand_spec import (ABD, FINGERS, FLEX, HAND_CONAFFINITY, HAND_CONTYPE, HUMAN_KEYPOINTS, TWIST,
                                        WRIST_JOINTS, Finger, HandDesign, HandInfo, Joint, Segment, SubPalm,
                                        add_floating_wrist, build_hand_spec, mirror_spec)
from fold_warp.assets.user_hand import SIDE_KEYS, USER_HAND_KEYS, load_user_hand

__all__ = ["ABD", "FINGERS", "FLEX", "HANDS", "HAND_CONAFFINITY", "HAND_CONTYPE", "HUMAN_KEYPOINTS", "SIDE_KEYS",
           "TWIST", "USER_HAND_KEYS", "WRIST_JOINTS", "Finger", "HandDesign", "HandInfo", "Joint", "Segment",
           "SubPalm", "add_floating_wrist", "allegro", "build_hand_spec", "get_design", "inspire",
           "load_user_hand", "mirror_spec", "schunk", "xhand"]
