"""Human keypoints -> robot hand references (wrist pose, finger joints, robot keypoints, contacts).

For every control step of a clip and each hand (`pipeline.retarget`):

1. wrist (`kinematics`): the robot palm frame takes the human wrist frame (both use x = thumb side,
   z = fingers, palm +y left / -y right), shifted by a per-hand mounting offset: the one that puts
   the robot's knuckle row where the human's is, refitted to the clip's fingertips (`ik`), or the
   offset given in the config;
2. hands (`ik`): damped least squares (Levenberg-Marquardt) on the actuated (driver) joints and the
   wrist, coupled joints following their equality constraints, joint limits enforced by
   projection, matching the robot fingertips to the human fingertips and, with a lower weight, the
   robot's intermediate keypoints to the human ones scaled by the robot/human finger-length ratio;
   the wrist held near the mounted human wrist by a prior, the hand held out of the object and the
   support by contact rows; warm-started from the previous step, so the solution is temporally
   coherent;
3. temporal smoothing (Gaussian over control steps) of the finger joints and wrist corrections;
4. penetration repair (`repair`): MuJoCo's collision detection at the demo object pose; every hand
   geom still more than `penetration_tol` inside the object or the table is pushed out (its finger
   chain opened or closed as little as needed, else the wrist taken back towards the mounted human
   wrist or moved out), repeated until clear.

Demo contacts (per human link, part frame) are mapped to robot links through the keypoint
correspondence (`contacts`). References (`reference`) are cached as ``.npz`` keyed by the content of
every input and the code version (`cache.input_digest`).

The trajectory export's arm IK (`arm_ik.ArmIK`: a user's arm MJCF tracking the exported wrist poses)
lives here too.
"""

from fold_warp.retarget.arm_ik import ArmIK
from fold_warp.retarget.cache import cached_retarget, input_digest, reference_path
from fold_warp.retarget.contacts import human_link_bodies, map_contacts
from fold_warp.retarget.kinematics import continuous_euler_xyz
from fold_warp.retarget.pipeline import retarget, summary
from fold_warp.retarget.reference import Reference, RetargetConfig

__all__ = ["ArmIK", "Reference", "RetargetConfig", "cached_retarget", "continuous_euler_xyz", "human_link_bodies",
           "input_digest", "map_contacts", "reference_path", "retarget", "summary"]
