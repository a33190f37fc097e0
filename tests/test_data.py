"""Demo loaders, the synthetic generator, clips and resampling."""

import hashlib
import shutil

import numpy as np
import pytest

from fold_warp.data import load_arctic, load_dexmachina
from fold_warp.data import human_hand as hh
from fold_warp.data.clips import load_clip, resample
from fold_warp.data.tasks import Task, list_tasks, load_task, parse_task_name
from fold_warp.data.demo import Demo, HandTrack, hinge_rot
from fold_warp.data.synthetic import default_sequences, synthesize
from fold_warp.errors import DataError
from fold_warp.geometry import quat_to_mat


def _tree_digest(root):
    h = hashlib.sha1()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_synthetic_is_deterministic_and_varies_with_seed():
    a, b, c = synthesize("s01/ketchup_use_01", 0), synthesize("s01/ketchup_use_01", 0), synthesize("s01/ketchup_use_01", 5)
    np.testing.assert_array_equal(a["object_pos"], b["object_pos"])
    np.testing.assert_array_equal(a["hands"]["left"]["joints"], b["hands"]["left"]["joints"])
    assert np.abs(a["object_pos"] - c["object_pos"]).max() > 0.01


@pytest.mark.parametrize("seq", ["s01/box_use_01", "s07/box_grab_01", "s01/ketchup_use_01", "s01/mixer_use_01",
                                 "s01/notebook_use_01", "s01/waffleiron_use_01", "s01/laptop_use_01"])
def test_synthetic_is_realistic(seq):
    """Lid opened through most of its range (use), object lifted, hands touch it for most frames,
    no hand sample deeper than 5 mm inside either part, nothing below the table."""
    from fold_warp.assets.objects import get_object

    d = synthesize(seq, 0)
    obj = get_object(d["object"])
    R, p, a = quat_to_mat(d["object_quat"]), d["object_pos"], d["articulation"]
    lo, hi = obj.alpha_range
    if "use" in seq:
        assert a.max() - lo > 0.5 * (hi - lo)
    else:
        assert a.max() - lo < 0.02
    assert d["object_pos"][:, 2].max() - d["object_pos"][0, 2] > 0.07  # lifted
    for side, h in d["hands"].items():
        pts, rad, _ = hh.bone_samples(h["joints"])
        lb = np.einsum("tji,tsj->tsi", R, pts - p[:, None])
        lt = np.einsum("tji,tsj->tsi", hinge_rot(a), lb)
        clearance = np.minimum(obj.part_sdf(lt, 0), obj.part_sdf(lb, 1)) - rad
        assert clearance.min() > -0.005, (side, clearance.min())
        assert (pts[..., 2] - rad).min() > -0.002  # the table is z = 0
        touching = (h["contact_links"][..., 3] >= 0).any(axis=1)
        assert touching.mean() > 0.8
        assert not touching[0] and not touching[-1]  # approach and release phases


def test_human_skeleton_keeps_bone_lengths():
    flex = np.random.default_rng(0).uniform(-0.2, 1.0, (50, 5))
    kp = hh.keypoints_local(flex)
    for name, ks in hh.KEYPOINTS.items():
        for a, b in zip(ks[:-1], ks[1:]):
            L = np.linalg.norm(kp[:, b] - kp[:, a], axis=-1)
            assert np.ptp(L) < 1e-12


def test_arctic_roundtrip_units_and_world_composition(synth_root):
    seq = "s01/box_use_01"
    ref = synthesize(seq, 0)
    d = load_arctic(synth_root, seq)
    assert d.T == ref["T"] and d.fps == 30.0 and d.has_finger_keypoints
    np.testing.assert_allclose(d.object_pos, ref["object_pos"], atol=1e-5)  # float32 mm -> m
    np.testing.assert_allclose(d.articulation, ref["articulation"], atol=1e-6)
    np.testing.assert_allclose(np.abs((d.object_quat * ref["object_quat"]).sum(1)), 1.0, atol=1e-6)
    for side in ("left", "right"):
        np.testing.assert_allclose(d.hands[side].joints, ref["hands"][side]["joints"], atol=1e-6)
        np.testing.assert_allclose(d.hands[side].wrist_rot, ref["hands"][side]["wrist_rot"], atol=1e-5)
    # contacts come back in their part's canonical frame: on that part's surface
    from fold_warp.assets.objects import get_object

    obj = get_object("box")
    for side in ("left", "right"):
        c = d.hands[side].contact_links
        for pid in (0, 1):
            pts = c[c[..., 3] == pid][:, :3]
            assert len(pts) > 100
            assert np.abs(obj.part_sdf(pts, pid)).max() < 2e-4
    # meshes came back in metres, canonical frame, matching the built-in parts
    np.testing.assert_allclose(d.parts["top"][0].max(0), obj.part_mesh(0).vertices.max(0), atol=1e-6)


def test_top_part_rotates_about_minus_z_through_origin():
    T = 3
    hands = {s: HandTrack(np.zeros((T, 3)), np.tile(np.eye(3), (T, 1, 1))) for s in ("left", "right")}
    box = (np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0.0]]), np.array([[0, 1, 2]]))
    d = Demo("s01/x_use_01", "x", object_pos=np.tile([0.0, 0.0, 1.0], (T, 1)),
             object_quat=np.tile([1.0, 0, 0, 0], (T, 1)), articulation=np.array([0.0, np.pi / 2, np.pi]),
             fps=30.0, hands=hands, parts={"top": box, "bottom": box})
    w = d.object_points_world(np.array([[0.1, 0.0, 0.0]]), "top")
    # axis-angle [0, 0, -1] * alpha: +x swings to -y at alpha = pi/2
    np.testing.assert_allclose(w[:, 0], [[0.1, 0, 1], [0, -0.1, 1], [-0.1, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(d.object_points_world(np.array([[0.1, 0.0, 0.0]]), "bottom")[:, 0],
                               np.tile([0.1, 0, 1], (3, 1)))
    np.testing.assert_allclose(d.world_to_part(w, "top")[:, 0], np.tile([0.1, 0, 0], (3, 1)), atol=1e-12)


def test_dexmachina_loader_matches_arctic(synth_root):
    a = load_arctic(synth_root, "s01/mixer_use_01")
    b = load_dexmachina(synth_root / "dexmachina" / "s01" / "mixer_use_01.npy")
    np.testing.assert_allclose(b.object_pos, a.object_pos, atol=1e-6)
    np.testing.assert_allclose(b.articulation, a.articulation, atol=1e-6)
    np.testing.assert_allclose(b.joints_right, a.joints_right, atol=1e-6)
    ca, cb = a.hands["left"].contact_links, b.hands["left"].contact_links
    np.testing.assert_array_equal(ca[..., 3], cb[..., 3])
    on = ca[..., 3] >= 0
    np.testing.assert_allclose(cb[on][:, :3], ca[on][:, :3], atol=1e-5)


def test_without_keypoints_only_wrists(synth_root, tmp_path):
    root = tmp_path / "r"
    shutil.copytree(synth_root / "raw_seqs", root / "raw_seqs")
    shutil.copytree(synth_root / "meta", root / "meta")
    with pytest.warns(UserWarning, match="no finger keypoints"):
        d = load_arctic(root, "s01/ketchup_use_01")
    assert not d.has_finger_keypoints and d.joints_left is None
    full = load_arctic(synth_root, "s01/ketchup_use_01")
    # the synthetic MANO rot encodes our wrist frame through MANO_TO_HAND
    np.testing.assert_allclose(d.hands["right"].wrist_rot, full.hands["right"].wrist_rot, atol=1e-5)
    with pytest.raises(DataError, match="smplx"):
        pytest.importorskip  # noqa: B018 - keep flake quiet
        try:
            import smplx  # noqa: F401
            pytest.skip("smplx installed")
        except ImportError:
            load_arctic(root, "s01/ketchup_use_01", mano_dir=tmp_path)


def _corrupt_copy(synth_root, tmp_path):
    root = tmp_path / "c"
    for sub in ("raw_seqs/s01", "meta/object_vtemplates/ketchup", "processed/seqs/s01"):
        (root / sub).mkdir(parents=True)
    for name in ("ketchup_use_01.object.npy", "ketchup_use_01.mano.npy"):
        shutil.copy(synth_root / "raw_seqs/s01" / name, root / "raw_seqs/s01" / name)
    shutil.copy(synth_root / "processed/seqs/s01/ketchup_use_01.npy", root / "processed/seqs/s01/ketchup_use_01.npy")
    for p in (synth_root / "meta/object_vtemplates/ketchup").iterdir():
        shutil.copy(p, root / "meta/object_vtemplates/ketchup" / p.name)
    return root


@pytest.mark.parametrize("corruption, message", [
    ("metres", "look like metres"),
    ("nan", "non-finite"),
    ("shape", r"expected shape \(T, 7\)"),
    ("missing_mano", "ketchup_use_01.mano.npy"),
    ("short_joints", "frames"),
    ("mesh_metres", "look like metres"),
    ("missing_template", "mesh.obj"),
    ("not_pickle", "pickled dict"),
])
def test_corrupt_inputs_give_clear_errors_and_change_nothing(synth_root, tmp_path, corruption, message):
    root = _corrupt_copy(synth_root, tmp_path)
    raw = root / "raw_seqs/s01"
    obj = np.load(raw / "ketchup_use_01.object.npy")
    if corruption == "metres":
        obj[:, 4:] /= 1000.0
        np.save(raw / "ketchup_use_01.object.npy", obj)
    elif corruption == "nan":
        obj[7, 2] = np.nan
        np.save(raw / "ketchup_use_01.object.npy", obj)
    elif corruption == "shape":
        np.save(raw / "ketchup_use_01.object.npy", obj[:, :6])
    elif corruption == "missing_mano":
        (raw / "ketchup_use_01.mano.npy").unlink()
    elif corruption == "short_joints":
        p = root / "processed/seqs/s01/ketchup_use_01.npy"
        d = np.load(p, allow_pickle=True).item()
        d["world_coord"]["joints.left"] = d["world_coord"]["joints.left"][:-3]
        np.save(p, d, allow_pickle=True)
    elif corruption == "mesh_metres":
        import trimesh

        t = root / "meta/object_vtemplates/ketchup"
        m = trimesh.load(t / "mesh.obj", process=False, force="mesh")
        trimesh.Trimesh(m.vertices / 1000.0, m.faces, process=False).export(t / "mesh.obj")
    elif corruption == "missing_template":
        for p in (root / "meta/object_vtemplates/ketchup").iterdir():
            p.unlink()
    elif corruption == "not_pickle":
        np.save(raw / "ketchup_use_01.mano.npy", np.zeros(3))
    before = _tree_digest(root)
    with pytest.raises(DataError, match=message):
        load_arctic(root, "s01/ketchup_use_01")
    assert _tree_digest(root) == before


def test_dexmachina_units_checked(synth_root, tmp_path):
    p = tmp_path / "s01" / "box_use_01.npy"
    p.parent.mkdir()
    d = np.load(synth_root / "dexmachina/s01/box_use_01.npy", allow_pickle=True).item()
    d["params"]["obj_trans"] = d["params"]["obj_trans"] * 1000.0
    np.save(p, d, allow_pickle=True)
    with pytest.raises(DataError, match="millimetres"):
        load_dexmachina(p)


def test_resample_analytic_trajectory_exactly():
    from scipy.spatial.transform import Rotation

    T, fps = 31, 30.0
    t = np.arange(T) / fps
    v, w_rate, a_rate = np.array([0.1, -0.2, 0.05]), 0.7, 0.3
    R = Rotation.from_rotvec(np.outer(w_rate * t, [0.0, 0.6, 0.8])).as_matrix()
    q = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    hands = {s: HandTrack(np.outer(t, v), R.copy()) for s in ("left", "right")}
    part = (np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0.0]]), np.array([[0, 1, 2]]))
    d = Demo("s01/x_use_01", "x", np.outer(t, v), q, a_rate * t, fps, hands, {"top": part, "bottom": part})
    clip = resample(d, Task("x", "x", "s01/x_use_01"), rate_hz=60.0)
    tt = np.arange(61) / 60.0
    assert clip.n_steps == 61
    np.testing.assert_allclose(clip.object_pos, np.outer(tt, v), atol=1e-12)
    np.testing.assert_allclose(clip.articulation, a_rate * tt, atol=1e-12)
    np.testing.assert_allclose(clip.object_lin_vel, np.tile(v, (61, 1)), atol=1e-9)
    np.testing.assert_allclose(clip.articulation_vel, a_rate, atol=1e-9)
    np.testing.assert_allclose(clip.object_ang_vel, np.tile(w_rate * np.array([0, 0.6, 0.8]), (61, 1)), atol=1e-9)
    R_ref = Rotation.from_rotvec(np.outer(w_rate * tt, [0.0, 0.6, 0.8])).as_matrix()
    np.testing.assert_allclose(quat_to_mat(clip.object_quat), R_ref, atol=1e-12)
    np.testing.assert_allclose(clip.wrist_rot["left"], R_ref, atol=1e-12)
    slow = resample(d, Task("x", "x", "s01/x_use_01", motion_speed=0.5), rate_hz=60.0)
    assert slow.n_steps == 121
    np.testing.assert_allclose(slow.object_pos[::2], clip.object_pos, atol=1e-12)


def test_every_task_config_resolves_on_the_synthetic_root(synth_root):
    tasks = list_tasks()
    assert len(tasks) == 13
    groups = {t.group for t in tasks}
    assert groups == {"dexmachina", "ablation", "chord"}
    for t in tasks:
        c = load_clip(t, synth_root)
        n_src = (c.demo.T if t.end is None else t.end - t.start)
        assert c.n_steps == int(np.floor((n_src - 1) / 30.0 / t.motion_speed * 60.0 + 1e-9)) + 1
        assert c.demo.frame_range == (t.start, t.start + n_src)
    assert load_task("box-30-230-s01-use_01").label == "Box-200"
    assert load_task("notebook-253-400-s02-use_01").label == "Notebook-147"
    assert load_task("s01_box_use_01").end is None


def test_every_synthetic_task_clip_leaves_the_sr_thresholds_of_its_start_pose(synth_root):
    """An object left standing must fail SR on the synthetic clips, or SR cannot tell a policy that
    carries it from one that moves nothing (with lifts of 8-16 cm every clip but box-30-230 scored
    a standing object SR 1.0). The clip held at its first frame, scored as the evaluation does."""
    from fold_warp.data.synthetic import LIFT_RANGE
    from fold_warp.eval.metrics import POS_THRESH, trajectory_metrics

    assert LIFT_RANGE[0] > POS_THRESH
    for t in list_tasks():
        c = load_clip(t, synth_root)
        p, q, a = c.object_pos, c.object_quat, c.articulation
        hold = lambda x: np.repeat(x[:1], len(x), 0)  # noqa: E731
        m = trajectory_metrics(hold(p), hold(q), hold(a), p, q, a)
        lift = p[:, 2].max() - p[0, 2]
        if t.name == "notebook-253-400-s02-use_01":  # starts in the air, after the lift
            assert lift < 0.01 and m["sr"] > 0.5, (t.name, lift, m["sr"])
            continue
        assert lift > POS_THRESH and m["sr"] < 0.6, (t.name, lift, m["sr"])


def test_task_names_parse_and_reject():
    t = parse_task_name("laptop-10-90-s03-use_02")
    assert (t.object, t.sequence, t.start, t.end) == ("laptop", "s03/laptop_use_02", 10, 90)
    for bad in ("box-30-230", "box-230-30-s01-use_01", "Box-30-230-s01-use_01"):
        with pytest.raises(DataError):
            parse_task_name(bad)
    with pytest.raises(DataError, match="only 420 frames"):
        load_clip("ketchup-30-999-s01-use_01", _synth_small())


_SMALL = {}


def _synth_small():
    if "root" not in _SMALL:
        import tempfile

        from fold_warp.data.synthetic import write_arctic

        root = tempfile.mkdtemp()
        write_arctic(root, sequences=["s01/ketchup_use_01"])
        _SMALL["root"] = root
    return _SMALL["root"]


def test_default_sequences_cover_the_paper_tasks():
    seqs = set(default_sequences())
    assert {t.sequence for t in list_tasks()} <= seqs


def test_demo_cli(synth_root, tmp_path, capsys):
    import json

    from fold_warp.cli import main

    assert main(["demo", "info", "--root", str(synth_root), "--seq", "s01/box_use_01", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    for key in ("T", "fps", "object_pos_min_m", "object_pos_max_m", "articulation_max_rad",
                "has_finger_keypoints", "n_contact_frames"):
        assert key in info
    assert info["T"] == 889 and info["has_finger_keypoints"] is True and info["n_contact_frames"] > 700
    png = tmp_path / "d.png"
    assert main(["demo", "plot", "--root", str(synth_root), "--seq", "s01/ketchup_use_01", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["demo", "info", "--root", str(tmp_path / "nope"), "--seq", "s01/box_use_01"]) == 2
    assert "not found" in capsys.readouterr().err
