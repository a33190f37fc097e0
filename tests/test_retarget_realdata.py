"""Retargeting the real sample (``../shared/realdata``: DexMachina-processed ARCTIC clips with the real
object models) to every built-in hand: the fingertip error the README's table states.

Skipped when ``../shared/realdata`` is absent (a user's checkout); the inspire on the ketchup clip runs
by default, the other hand x clip cases are marked slow (about 10 s each on one CPU core)."""

from pathlib import Path

import numpy as np
import pytest

from fold_warp.retarget import RetargetConfig, retarget
from fold_warp.retarget.kinematics import wrist_targets
from fold_warp.sim.scene import load_task_scene

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "dexmachina" / "arctic"
pytestmark = pytest.mark.skipif(not (REAL / "processed").is_dir(), reason="../shared/realdata is absent")

KETCHUP, NOTEBOOK = "ketchup-30-130-s01-use_01", "notebook-30-330-s01-use_01"
# fingertip error mean (mm) on the real clips: the synthetic clips' bounds of test_retarget (the
# README's "synthetic bounds"), the allegro's notebook above them (20.6 mm: the Allegro is 1.5-1.9x a
# human hand); the xhand's was 20.6 mm on the notebook before it took the XHAND1's layout
TIP_MEAN_MM = {"inspire": 20.0, "allegro": 25.0, "xhand": 15.0, "schunk": 20.0}
CASES = [pytest.param(h, t, marks=() if (h, t) == ("inspire", KETCHUP) else pytest.mark.slow)
         for h in TIP_MEAN_MM for t in (KETCHUP, NOTEBOOK)]


@pytest.mark.parametrize("hand,task", CASES)
def test_real_clip_retargets_within_the_bounds(hand, task):
    clip, scene = load_task_scene(task, REAL, "dexmachina", hand)
    ref = retarget(scene, clip)
    m = ref.metrics
    assert m["fingertip_err_mm_mean"] < TIP_MEAN_MM[hand], m
    assert m["penetration_mm_max"] < 3.0, m  # as on the synthetic clips (tolerance 2 mm; a squeezed step may stay above)
    assert m["joint_limit_violations"] == 0
    # the wrist stays near the mounted human wrist, and the IK's correction and the repair move it
    # by at most 2.5 cm and 6 deg between steps (the human wrist itself turns up to 0.1 rad a step here)
    assert m["wrist_dev_mm_max"] < 80 and m["wrist_dev_deg_max"] < 30, m
    offsets = {s: np.asarray(m["mount_offset_m"][s]) for s in ("left", "right")}
    mounted = wrist_targets(clip, offsets)
    for side in ("left", "right"):
        assert np.linalg.norm(offsets[side]) < 0.08
        step = np.abs(np.diff(ref.wrist_qpos[side] - mounted[side], axis=0))
        assert step[:, :3].max() < 0.025 and np.degrees(step[:, 3:].max()) < 6.0, side


def test_the_ik_additions_lower_the_real_error():
    """The same clip and hand with the three additions off (knuckle-row offset only, the wrist at the
    human wrist, penetration left to the repair): the error this change started from (the allegro:
    the inspire, its thumb now the RH56's, starts at 12 mm)."""
    clip, scene = load_task_scene(KETCHUP, REAL, "dexmachina", "allegro")
    old = retarget(scene, clip, RetargetConfig(mount_fit_rounds=0, wrist_weight=None, collision_weight=None))
    new = retarget(scene, clip)
    assert old.metrics["fingertip_err_mm_mean"] > 25.0
    assert new.metrics["fingertip_err_mm_mean"] < 0.5 * old.metrics["fingertip_err_mm_mean"]
