"""Retargeting the synthetic demos to every built-in hand."""

import json

import numpy as np
import pytest

from fold_warp.data.clips import load_clip
from fold_warp.errors import DataError
from fold_warp.retarget import Reference, RetargetConfig, cached_retarget, continuous_euler_xyz, retarget
from fold_warp.sim.scene import build_scene

# fingertip error bounds (mm, mean over frames and tips) stated in the README (25 / 45 / 25 / 25 before
# the mounting-offset fit, the wrist in the IK and the IK's contact rows)
TIP_MEAN_MM = {"inspire": 20.0, "allegro": 20.0, "xhand": 15.0, "schunk": 20.0}
# and their largest single fingertip error on this clip (measured 39 / 50 / 37 / 46 mm): the xhand's was
# 113 mm when the penetration repair cleared a 2 mm thumb dent by swinging the thumb shut
TIP_MAX_MM = {"inspire": 50.0, "allegro": 60.0, "xhand": 50.0, "schunk": 55.0}
PENETRATION_MM = 3.0


@pytest.fixture(scope="module")
def ketchup_clip(synth_root):
    return load_clip("ketchup-30-130-s01-use_01", synth_root)


@pytest.mark.parametrize("hand", ["inspire", "allegro", "xhand", "schunk"])
def test_retarget_every_hand_within_bounds(hand, ketchup_clip, tmp_path):
    scene = build_scene(hand, "ketchup")
    ref = retarget(scene, ketchup_clip)
    m = ref.metrics
    assert m["frames"] == ketchup_clip.n_steps == 199
    assert m["fingertip_err_mm_mean"] < TIP_MEAN_MM[hand], m
    assert m["fingertip_err_mm_max"] < TIP_MAX_MM[hand], m
    assert m["penetration_mm_max"] < PENETRATION_MM, m
    assert m["joint_limit_violations"] == 0
    # the wrist follows the human wrist (up to the mounting offset, the IK's correction and the
    # repair) and moves smoothly
    for side in ("left", "right"):
        offset = np.asarray(m["mount_offset_m"][side])
        assert np.linalg.norm(offset) < 0.08
        mounted = ketchup_clip.wrist_pos[side] + ketchup_clip.wrist_rot[side] @ offset
        d = np.linalg.norm(ref.wrist_qpos[side][:, :3] - mounted, axis=1)
        assert np.median(d) < 0.02
        assert np.abs(np.diff(ref.wrist_qpos[side], axis=0)).max() < 0.1
    assert m["wrist_dev_mm_max"] < 80 and m["wrist_dev_deg_max"] < 30
    # demo contacts reach robot links on both parts
    parts = np.concatenate([ref.contact_links[s][..., 3].ravel() for s in ("left", "right")])
    assert (parts == 0).any() and (parts == 1).any()
    # couplings hold in the reference: coupled joints follow their drivers
    model = scene.model
    for e in range(model.neq):
        j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
        q1, q2 = ref.qpos[:, model.jnt_qposadr[j1]], ref.qpos[:, model.jnt_qposadr[j2]]
        np.testing.assert_allclose(q1, model.eq_data[e][0] + model.eq_data[e][1] * q2, atol=1e-9)
    # ctrl carries the position targets of every actuated joint
    h = scene.hands["right"]
    np.testing.assert_allclose(ref.ctrl[:, h.wrist_act], ref.wrist_qpos["right"])
    path = ref.save(tmp_path / "ref.npz")
    back = Reference.load(path)
    np.testing.assert_array_equal(back.qpos, ref.qpos)
    assert back.metrics == json.loads(json.dumps(ref.metrics))
    assert back.robot_links == ref.robot_links


def test_reference_cache_hits(synth_root, ketchup_clip, tmp_path):
    scene = build_scene("xhand", "ketchup")
    a = cached_retarget(scene, ketchup_clip, tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1 and files[0].name.startswith("xhand__ketchup-30-130-s01-use_01__")
    mtime = files[0].stat().st_mtime_ns
    b = cached_retarget(scene, ketchup_clip, tmp_path)
    assert files[0].stat().st_mtime_ns == mtime
    np.testing.assert_array_equal(a.qpos, b.qpos)
    cached_retarget(scene, ketchup_clip, tmp_path, RetargetConfig(smooth_sigma=0.0))
    assert len(list(tmp_path.glob("*.npz"))) == 2  # another config, another key


def test_bad_reference_files(tmp_path):
    with pytest.raises(DataError, match="not found"):
        Reference.load(tmp_path / "none.npz")
    p = tmp_path / "junk.npz"
    np.savez(p, x=np.zeros(3))
    with pytest.raises(DataError, match="not a fold_warp reference"):
        Reference.load(p)


def test_retarget_needs_keypoints_and_matching_object(ketchup_clip):
    with pytest.raises(DataError, match="holds 'box'"):
        retarget(build_scene("xhand", "box"), ketchup_clip)


def test_continuous_euler_crosses_the_singularity_without_jumps():
    from scipy.spatial.transform import Rotation

    # yaw about world z through fingers-along-x (ry = +-90 deg)
    ang = np.linspace(-1.0, 1.0, 201)
    R = Rotation.from_euler("ZY", np.stack([ang, np.full_like(ang, 1.2)], 1)).as_matrix()
    e = continuous_euler_xyz(R)
    np.testing.assert_allclose(Rotation.from_euler("XYZ", e).as_matrix(), R, atol=1e-9)
    raw = Rotation.from_matrix(R).as_euler("XYZ")
    assert np.abs(np.diff(e, axis=0)).max() <= np.abs(np.diff(raw, axis=0)).max() + 1e-12
    assert np.abs(np.diff(e, axis=0)).max() < 0.2


def test_retarget_cli(synth_root, tmp_path, capsys):
    from fold_warp.cli import main

    out = tmp_path / "r.npz"
    assert main(["retarget", "--hand", "inspire", "--task", "ketchup-30-130-s01-use_01", "--root", str(synth_root),
                 "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    from fold_warp.retarget.pipeline import SUMMARY_KEYS

    ref = Reference.load(out)  # the summary is the saved reference's, plus where the scene came from
    assert {k: res[k] for k in SUMMARY_KEYS} == {k: ref.metrics[k] for k in SUMMARY_KEYS}
    assert res["frames"] == 199 and res["out"] == str(out)
    assert (res["hand"], res["task"], res["object"]) == ("inspire", "ketchup-30-130-s01-use_01", "built-in")


# ----- the reference cache is keyed on the content of every input -----

CACHE_HAND_XML = """<mujoco><worldbody>
<body name="base"><geom type="box" size=".04 .01 .05"/>
  <body name="f1" pos=".02 0 .05"><joint name="f1j" axis="1 0 0" range="0 1.5"/>
    <geom type="capsule" fromto="0 0 0 0 0 LEN" size=".008"/><site name="f1tip" pos="0 0 .045"/></body>
  <body name="f2" pos="0 0 .05" euler="0 -30 0"><joint name="f2j" axis="1 0 0" range="0 1.5"/>
    <geom type="capsule" fromto="0 0 0 0 0 .04" size=".008"/></body>
</body></worldbody>
<actuator><position joint="f1j" kp="2"/><position joint="f2j" kp="2"/></actuator></mujoco>"""


@pytest.fixture()
def counted_retarget(monkeypatch):
    """`cached_retarget` with a stand-in for the (slow) solver that counts the real retargets."""
    import fold_warp.retarget.cache as rt
    from fold_warp.data.demo import SIDES

    calls = []

    def fake(scene, clip, config=RetargetConfig(), progress=False):
        calls.append(clip.task.name)
        z = {s: np.zeros((2, 3)) for s in SIDES}
        return Reference(hand=scene.hand_name, task=clip.task.name, rate_hz=clip.rate_hz, qpos=np.zeros((2, 3)),
                         ctrl=np.zeros((2, 3)), wrist_qpos=z, finger_qpos=z, keypoints=z, fingertips=z,
                         contact_links=z, robot_links={s: [] for s in SIDES}, metrics={"n": len(calls)})

    monkeypatch.setattr(rt, "retarget", fake)
    return calls


def _edit_npy(path, fn):
    d = np.load(path, allow_pickle=True)
    obj = d.item() if d.dtype == object else d
    obj = fn(obj)
    np.save(path, obj, allow_pickle=True)


def test_cache_follows_hand_data_and_object_trajectory_not_mtimes(tmp_path, counted_retarget):
    import os

    from fold_warp.data.synthetic import write_arctic

    root, cache = tmp_path / "demos", tmp_path / "cache"
    write_arctic(root, sequences=["s01/ketchup_use_01"], seed=0)
    task = "ketchup-30-130-s01-use_01"
    scene = build_scene("xhand", "ketchup")
    cached_retarget(scene, load_clip(task, root), cache)
    assert len(counted_retarget) == 1
    # same content (clip loaded again, scene built again, object.npy touched): a hit
    obj_npy = root / "raw_seqs" / "s01" / "ketchup_use_01.object.npy"
    st = obj_npy.stat()
    os.utime(obj_npy, ns=(st.st_atime_ns, st.st_mtime_ns + 10**10))
    ref = cached_retarget(build_scene("xhand", "ketchup"), load_clip(task, root), cache)
    assert len(counted_retarget) == 1 and ref.metrics == {"n": 1}
    # the processed hand joints move 5 cm (object.npy untouched): a new key, a new retarget
    proc = root / "processed" / "seqs" / "s01" / "ketchup_use_01.npy"

    def shift(d):
        d["world_coord"]["joints.right"] = d["world_coord"]["joints.right"] + np.array([0.0, 0.0, 0.05])
        return d

    _edit_npy(proc, shift)
    ref = cached_retarget(scene, load_clip(task, root), cache)
    assert len(counted_retarget) == 2 and ref.metrics == {"n": 2}
    assert len(list(cache.glob("*.npz"))) == 2
    # the object trajectory changes by 1 mm: another key
    d = np.load(obj_npy)
    d[:, 4] += 1.0  # ARCTIC object.npy: translation in mm
    np.save(obj_npy, d)
    cached_retarget(scene, load_clip(task, root), cache)
    assert len(counted_retarget) == 3
    # unchanged since: hits
    cached_retarget(scene, load_clip(task, root), cache)
    assert len(counted_retarget) == 3


def test_cache_follows_the_hand_model_the_object_model_and_the_config(tmp_path, ketchup_clip, counted_retarget):
    cache = tmp_path / "cache"
    xml, spec = tmp_path / "hand.xml", tmp_path / "hand.yaml"
    xml.write_text(CACHE_HAND_XML.replace("LEN", ".04"))
    spec.write_text("root_body: base\nfingertips: [f1tip, f2]\nkeypoints: {16: f1tip}\n")
    user = lambda: build_scene("allegro", "ketchup", hand_mjcf=xml, hand_spec=spec)  # noqa: E731
    cached_retarget(user(), ketchup_clip, cache)
    cached_retarget(user(), ketchup_clip, cache)
    assert len(counted_retarget) == 1
    xml.write_text(CACHE_HAND_XML.replace("LEN", ".05"))  # same file, a longer finger link
    cached_retarget(user(), ketchup_clip, cache)
    assert len(counted_retarget) == 2
    spec.write_text("root_body: base\nfingertips: [f1tip, f2]\nkeypoints: {17: f1tip}\n")  # another keypoint map
    cached_retarget(user(), ketchup_clip, cache)
    assert len(counted_retarget) == 3
    # the object's collision model changes under the same name
    scene = build_scene("xhand", "ketchup")
    cached_retarget(scene, ketchup_clip, cache)
    g = next(i for i in range(scene.model.ngeom) if scene.model.geom_bodyid[i] == scene.obj_bodies["top"])
    scene.model.geom_size[g] *= 1.1
    cached_retarget(scene, ketchup_clip, cache)
    assert len(counted_retarget) == 5
    # another config
    cached_retarget(scene, ketchup_clip, cache, RetargetConfig(penetration_tol=0.003))
    assert len(counted_retarget) == 6
    cached_retarget(scene, ketchup_clip, cache, RetargetConfig(penetration_tol=0.003))
    assert len(counted_retarget) == 6
    assert len(list(cache.glob("*.npz"))) == 6


def test_cache_key_includes_the_code_version(monkeypatch, ketchup_clip):
    import fold_warp.retarget.cache as rt

    scene = build_scene("xhand", "ketchup")
    a = rt.input_digest(scene, ketchup_clip, RetargetConfig())
    assert rt.input_digest(scene, ketchup_clip, RetargetConfig()) == a
    monkeypatch.setattr(rt, "FORMAT_VERSION", rt.FORMAT_VERSION + 1)
    assert rt.input_digest(scene, ketchup_clip, RetargetConfig()) != a


# ----- the IK's parts: mounting-offset fit, contact rows, step acceptance -----

def _robot_made_clip(scene, clip, delta, posture=0.3):
    """`clip` with the keypoints the IK targets (tips, intermediate) made by the robot hands
    themselves: palm at the human wrist + `delta` (hand frame, per side), fingers at a fixed
    fraction of their ranges."""
    import dataclasses

    import mujoco

    from fold_warp.retarget.kinematics import HandKinematics, wrist_targets

    m, d = scene.model, mujoco.MjData(scene.model)
    kin = {s: HandKinematics(scene, s) for s in ("left", "right")}
    wrist = wrist_targets(clip, delta)
    joints = {s: clip.joints[s].copy() for s in kin}
    q = scene.home_qpos.copy()
    for t in range(clip.n_steps):
        for s, k in kin.items():
            q[k.wrist_q] = wrist[s][t]
            k.set_fingers(q, k.lo + posture * (k.hi - k.lo))
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for s, k in kin.items():
            for site, kp in k.tips:
                joints[s][t, kp] = d.site_xpos[site]
            for site, kp, _ in k.inter:
                joints[s][t, kp] = d.site_xpos[site]
    return dataclasses.replace(clip, joints=joints), kin


def test_mount_offset_fit_recovers_a_known_offset(ketchup_clip):
    """Keypoints the robot itself reaches with its palm at the human wrist + a known offset: from an
    offset 35 mm off, three rounds (the default) come within 8 mm of it, although the fingers' own
    reply absorbs most of an offset error (fingers re-solved with the offset's plain mean residual
    as the step stayed 23 mm off)."""
    import mujoco

    from fold_warp.retarget import ik

    scene = build_scene("xhand", "ketchup")
    delta = {"left": np.array([0.01, -0.015, 0.02]), "right": np.array([-0.012, 0.01, -0.018])}
    clip, kin = _robot_made_clip(scene, ketchup_clip, delta)
    targets = {s: ik.finger_targets(clip, s, kin[s], {}) for s in kin}
    obj_q = np.concatenate([clip.object_pos, clip.object_quat, clip.articulation[:, None]], axis=1)
    start = {s: delta[s] + np.array([0.02, 0.015, -0.025]) for s in kin}
    cfg = RetargetConfig(collision_weight=None)  # the object plays no part
    d = mujoco.MjData(scene.model)
    got = ik.fit_mount_offsets(scene, d, scene.home_qpos.copy(), clip, kin, start, obj_q, targets, cfg)
    for s in kin:
        assert np.linalg.norm(got[s] - delta[s]) < 0.008, (s, got[s], delta[s])


def test_ik_contact_rows_keep_the_hand_out_of_the_object(ketchup_clip):
    """With the repair off, the IK alone: the contact rows keep every hand geom within the
    tolerance of the object and the table, where fingertips matched without them sink in."""
    scene = build_scene("inspire", "ketchup")
    base = dict(repair_iters=0, mount_fit_rounds=0)
    free = retarget(scene, ketchup_clip, RetargetConfig(collision_weight=None, **base)).metrics
    kept = retarget(scene, ketchup_clip, RetargetConfig(**base)).metrics
    assert free["penetration_mm_max"] > 5.0, free
    assert kept["penetration_mm_max"] < 2.5, kept


def test_lm_steps_never_raise_the_cost(ketchup_clip):
    """Levenberg-Marquardt takes a step only where it lowers the cost (contact rows appear and vanish
    between iterations): from every start posture, with the wrist free and contacts on, the cost
    after 12 iterations is at most the cost at the start."""
    import mujoco

    from fold_warp.retarget import ik
    from fold_warp.retarget.kinematics import HandKinematics, mount_offsets, place_object, wrist_targets

    scene = build_scene("allegro", "ketchup")
    m, d = scene.model, mujoco.MjData(scene.model)
    kin = {s: HandKinematics(scene, s) for s in ("left", "right")}
    offsets, scales = mount_offsets(scene, kin, ketchup_clip, RetargetConfig())
    wrist = wrist_targets(ketchup_clip, offsets)
    others = set(range(m.ngeom)) - kin["left"].geoms - kin["right"].geoms
    obj_q = np.concatenate([ketchup_clip.object_pos, ketchup_clip.object_quat, ketchup_clip.articulation[:, None]], 1)
    jacp = np.zeros((3, m.nv))
    for t in (0, 100):
        for s, k in kin.items():
            targets = ik.finger_targets(ketchup_clip, s, k, scales[s])[t]
            prior = (wrist[s][t], np.array([1.0, 1.0, 1.0, 0.15, 0.15, 0.15]))
            for f in (0.0, 0.5, 1.0):
                q0 = k.lo + f * (k.hi - k.lo)
                costs = []
                for iters in (0, 12):
                    qpos = scene.home_qpos.copy()
                    place_object(scene, qpos, obj_q[t])
                    qpos[k.wrist_q] = wrist[s][t]
                    costs.append(ik.solve_hand(m, d, qpos, k, targets, q0, jacp, iters, 1e-4, prior,
                                               (others, 30.0, 0.001))[1])
                assert costs[1] <= costs[0], (t, s, f, costs)


def test_wrist_reset_lets_the_ik_leave_a_pushed_correction(ketchup_clip):
    """The xhand's long fingers start the synthetic ketchup clip inside the bottle: the contact rows push
    both wrists 4 cm off the mounted human wrist, and a correction warm-started step to step stayed
    there (the left wrist's median 18 mm off). Restarting every 10th step from the mounted wrist
    (`wrist_reset_every`, the default) lets the IK come back: the median falls below half, and the
    fingertips come closer too (10.8 -> 8.6 mm): the pushed correction was a local minimum of the same cost."""
    from fold_warp.retarget.kinematics import wrist_targets

    scene = build_scene("xhand", "ketchup")
    res = {}
    for every in (0, 10):
        ref = retarget(scene, ketchup_clip, RetargetConfig(wrist_reset_every=every, mount_fit_rounds=0, repair_iters=0))
        offsets = {s: np.asarray(ref.metrics["mount_offset_m"][s]) for s in ("left", "right")}
        mounted = wrist_targets(ketchup_clip, offsets)
        res[every] = (ref.metrics["fingertip_err_mm_mean"],
                      np.median(np.linalg.norm(ref.wrist_qpos["left"][:, :3] - mounted["left"][:, :3], axis=1)))
    assert res[0][1] > 0.015 and res[10][1] < 0.5 * res[0][1], res
    assert res[10][0] < res[0][0] - 1.0, res
