"""User hands (--hand-mjcf / --hand-spec): YAML sections, fingertip order, collision geoms, the hand
frame, one-line errors, URDF visual meshes, the home pose, --nconmax, and the real Inspire URDF."""

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fold_warp.assets.hands import load_user_hand
from fold_warp.cli import main
from fold_warp.errors import AssetError
from fold_warp.geometry import quat_to_mat
from fold_warp.sim.scene import build_scene

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "hands"
REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "dexmachina"
INSPIRE = REAL / "inspire_hand"
FINGERS = ("thumb", "index", "middle", "ring", "pinky")
# a rotation that is no axis permutation (axis (0.3, -0.5, 0.8), 70 deg), w x y z
_ax = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
Q_ROOT = np.concatenate([[np.cos(np.radians(35))], np.sin(np.radians(35)) * _ax])


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def rotated_builtin(tmp_path, hand, q_frame=Q_ROOT, frame=True, keypoints=True):
    """The built-in hand's generated MJCF (both sides) without its floating wrist, everything in the root
    body `palm` turned by q_frame (so the hand frame is q_frame in the root body's frame), described by a
    YAML with left/right sections and (frame=True) the matching `frame:`."""
    R = quat_to_mat(q_frame)
    sections = {}
    for side in ("left", "right"):
        xml = (ASSETS / f"{hand}_{side}.xml").read_text()
        xml = re.sub(r'\s*<joint name="wrist_[^"]*"[^>]*/>', "", xml)
        xml = re.sub(r'\s*<general name="act_wrist_[^"]*"[^>]*/>', "", xml)
        spec = mujoco.MjSpec.from_string(xml)
        palm = spec.body("palm")
        for e in list(palm.bodies) + list(palm.geoms) + list(palm.sites):  # the files use quat only
            q = np.asarray(e.quat, float)
            e.pos = (R @ np.asarray(e.pos, float)).tolist()
            e.quat = _qmul(q_frame, q).tolist()
        (tmp_path / f"{side}.xml").write_text(spec.to_xml())
        tips = [f"tip_{f}" for f in FINGERS if f'site name="tip_{f}"' in xml]
        lines = [f"  mjcf: {side}.xml", "  root_body: palm", f"  fingertips: [{', '.join(tips)}]"]
        if keypoints:
            lines.append("  keypoints: {" + ", ".join(f"{k}: kp_{k:02d}" for k in range(16)) + "}")
        if frame:
            lines.append(f"  frame: {{rotation: [{', '.join(f'{v:.12g}' for v in q_frame)}]}}")
        sections[side] = "\n".join(lines)
    (tmp_path / "hand.yaml").write_text(f"name: rot_{hand}\nleft:\n{sections['left']}\nright:\n{sections['right']}\n")
    return tmp_path / "right.xml", tmp_path / "hand.yaml"


@pytest.fixture(scope="module")
def ketchup_clip(synth_root):
    from fold_warp.data.clips import load_clip

    return load_clip("ketchup-30-130-s01-use_01", synth_root)


def test_rotated_root_body_retargets_like_the_builtin_hand(tmp_path, ketchup_clip):
    """Root cause of the 1499 mm on the real Inspire: the added wrist's slides moved along R^2 e_i
    (R = the root body's rotation) instead of the world axes, and the mount offset used the root body's
    frame instead of the hand frame."""
    from fold_warp.retarget import retarget

    xml, spec = rotated_builtin(tmp_path, "inspire")
    user = build_scene(None, "ketchup", hand_mjcf=xml, hand_spec=spec)
    # the wrist's slides are world-aligned and its hinges give the hand frame, as on the built-in hand
    m, d = user.model, mujoco.MjData(user.model)
    h = user.hands["right"]
    target = np.array([0.11, -0.23, 0.37, 0.4, -0.7, 1.1])
    d.qpos[:] = user.home_qpos
    d.qpos[h.wrist_qpos] = target
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.xpos[h.bodies[0]], target[:3], atol=1e-9)
    from scipy.spatial.transform import Rotation

    hand_frame = d.xmat[h.bodies[0]].reshape(3, 3) @ quat_to_mat(np.asarray(h.info.extra["frame_quat"]))
    np.testing.assert_allclose(hand_frame, Rotation.from_euler("XYZ", target[3:]).as_matrix(), atol=1e-9)
    ref_u = retarget(user, ketchup_clip).metrics
    ref_b = retarget(build_scene("inspire", "ketchup"), ketchup_clip).metrics
    assert ref_b["fingertip_err_mm_mean"] < 25.0
    assert abs(ref_u["fingertip_err_mm_mean"] - ref_b["fingertip_err_mm_mean"]) < 3.0, (ref_u, ref_b)
    assert abs(ref_u["fingertip_err_mm_max"] - ref_b["fingertip_err_mm_max"]) < 10.0, (ref_u, ref_b)
