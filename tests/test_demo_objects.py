"""Objects, supports and demo sources from a demonstration's own data (issue 14).

The real-data tests use the development sample in ``../shared/realdata`` (DexMachina's layout) and
skip when it is absent; the synthetic-ARCTIC tests make their own root.
"""

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from fold_warp.assets.demo_objects import (_point_triangle_dist2, hinge_limits, load_dexmachina_object,
                                           load_template_object)
from fold_warp.data.demo import hinge_rot
from fold_warp.errors import DataError

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "dexmachina" / "arctic"
needs_real = pytest.mark.skipif(not (REAL / "processed").is_dir(), reason="../shared/realdata is absent")
TASKS = {"ketchup": "ketchup-30-130-s01-use_01", "notebook": "notebook-30-330-s01-use_01"}


def _surface_dist(points, mesh_file):
    import trimesh

    m = trimesh.load(mesh_file, process=False, force="mesh")
    return np.sqrt(_point_triangle_dist2(np.asarray(points), np.asarray(m.vertices)[np.asarray(m.faces)]).min(1))


@pytest.fixture(scope="module")
def real_scenes():
    from fold_warp.sim.scene import load_task_scene

    return {o: load_task_scene(t, REAL, "dexmachina", "inspire") for o, t in TASKS.items()}


@needs_real
@pytest.mark.parametrize("obj", sorted(TASKS))
def test_real_object_anchors_on_real_meshes(obj):
    o = load_dexmachina_object(REAL / obj)
    a = o.sample_anchors(256, seed=0)
    for part, name in ((0, "top"), (1, "bottom")):
        sel = a.part == part
        assert sel.sum() > 10
        d = _surface_dist(a.pos[sel], REAL / obj / f"{name}_watertight_tiny.obj")
        assert d.max() < 1e-3  # on the real part surface
        # inward normals: a step along them goes inside the part
        assert np.mean(o.part_sdf(a.pos[sel] + 1e-3 * a.normal[sel], part) < 0) > 0.95
    b, c = o.sample_anchors(256, seed=0), o.sample_anchors(256, seed=1)
    np.testing.assert_array_equal(a.pos, b.pos)
    assert not np.allclose(a.pos, c.pos)
    # area-weighted over both parts
    big = o.sample_anchors(4000, seed=2)
    areas = np.array([o.part_mesh(p).area for p in (0, 1)])
    assert abs(np.mean(big.part == 0) - areas[0] / areas.sum()) < 0.03


@needs_real
@pytest.mark.parametrize("obj", sorted(TASKS))
def test_real_object_model(obj):
    """Collision from the given decomposition, mass properties from the mesh (URDF mass), MJCF."""
    import mujoco

    o = load_dexmachina_object(REAL / obj)
    n_pieces = len(list((REAL / obj / "decomp").glob("*.obj")))
    m = o.build_spec().compile()
    coll = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    assert len(coll) == n_pieces and all(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in coll)
    urdf = ET.parse(REAL / obj / f"{obj}.urdf").getroot()
    for link in urdf.iter("link"):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link.get("name"))
        assert m.body_mass[b] == pytest.approx(float(link.find("inertial/mass").get("value")), rel=1e-6)
        com = np.array([float(x) for x in link.find("inertial/origin").get("xyz").split()])
        if obj == "ketchup":  # watertight meshes: the mesh's centre of mass is the URDF's
            np.testing.assert_allclose(m.body_ipos[b], com, atol=1e-3)
        assert (m.body_inertia[b] > 0).all()


@needs_real
@pytest.mark.parametrize("obj", sorted(TASKS))
def test_frame_convention_matches_urdf_joint(obj):
    """top = R(URDF axis, alpha) = axis-angle [0,0,-1]*alpha, hinge qpos = alpha."""
    import mujoco
    from scipy.spatial.transform import Rotation

    j = next(j for j in ET.parse(REAL / obj / f"{obj}.urdf").getroot().iter("joint") if j.get("type") == "revolute")
    axis = np.array([float(x) for x in j.find("axis").get("xyz").split()])
    o = load_dexmachina_object(REAL / obj)
    m = o.build_spec().compile()
    d = mujoco.MjData(m)
    top = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "top")
    hinge = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "hinge")
    for alpha in (0.3, 1.2, 2.5):
        d.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
        d.qpos[m.jnt_qposadr[hinge]] = alpha
        mujoco.mj_kinematics(m, d)
        R = d.xmat[top].reshape(3, 3)
        np.testing.assert_allclose(R, Rotation.from_rotvec(axis * alpha).as_matrix(), atol=1e-9)
        np.testing.assert_allclose(R, hinge_rot(alpha), atol=1e-9)
        np.testing.assert_allclose(d.xpos[top], 0.0, atol=1e-12)


@needs_real
@pytest.mark.parametrize("obj", sorted(TASKS))
def test_demo_contacts_on_built_object(real_scenes, obj):
    clip, scene = real_scenes[obj]
    assert scene.meta["object"]["source"].endswith(obj)
    for side in ("left", "right"):
        c = clip.demo.hands[side].contact_links
        for part in (0, 1):
            pts = c[..., :3][c[..., 3] == part]
            if len(pts) < 20:
                continue
            pts = pts[np.random.default_rng(0).choice(len(pts), min(200, len(pts)), replace=False)]
            assert np.median(np.abs(scene.obj.part_sdf(pts, part))) < 5e-3


@needs_real
@pytest.mark.parametrize("obj", sorted(TASKS))
def test_hinge_limits_cover_the_data(real_scenes, obj):
    from fold_warp.data.source import resolve_source

    clip, scene = real_scenes[obj]
    lo, hi = scene.obj.alpha_range
    assert lo <= clip.articulation.min() and clip.articulation.max() + 0.049 <= hi
    full = resolve_source(REAL).load_demo(f"s01/{obj}_use_01")
    o = load_dexmachina_object(REAL / obj, alpha_data=full.articulation)
    assert o.alpha_range[0] <= full.articulation.min() and full.articulation.max() + 0.049 <= o.alpha_range[1]
    assert o.alpha_range[1] >= o.model_alpha_range[1]  # never narrower than the model's own limits
    assert hinge_limits((0.0, 1.0), [0.2, 1.7]) == (0.0, pytest.approx(1.75))
    assert hinge_limits((0.0, 1.0), [-0.2, 0.5]) == (pytest.approx(-0.25), 1.0)


@needs_real
@pytest.mark.parametrize("obj", sorted(TASKS))
def test_object_rests_on_support(real_scenes, obj):
    """The support is under the clip's lowest resting pose (here the first frame's level, to within the
    data's 0.1 mm); with the hands parked the object stays put for 1 s."""
    import mujoco

    from fold_warp.sim.scene import object_world_points

    clip, scene = real_scenes[obj]
    sup = scene.meta["support"]
    assert sup is not None and 0.93 < sup["top"] < 0.97  # DexMachina's support top (~0.95 m)
    low = object_world_points(scene.obj, clip.object_pos[0], clip.object_quat[0], clip.articulation[0])[:, 2].min()
    assert low - 1e-3 < sup["top"] <= low + 1e-6
    m = scene.model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "support")
    assert m.geom_pos[g][2] + m.geom_size[g][2] == pytest.approx(sup["top"], abs=1e-6)
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = scene.home_qpos, scene.home_ctrl
    a = scene.obj_root_qpos
    np.testing.assert_allclose(d.qpos[a:a + 3], clip.object_pos[0])
    mujoco.mj_forward(m, d)
    p0 = d.qpos[a:a + 3].copy()
    for _ in range(int(round(1.0 / m.opt.timestep))):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[a + 2] - p0[2]) < 0.01
    assert np.linalg.norm(d.qpos[a:a + 3] - p0) < 0.01
    # the hands' home pose is raised with the support, clear of it
    for h in scene.hands.values():
        assert scene.home_qpos[h.wrist_qpos[2]] > sup["top"] + 0.1


@needs_real
def test_source_resolution_on_the_real_layout(tmp_path):
    from fold_warp.data.clips import load_clip
    from fold_warp.data.source import detect_format, resolve_source

    assert detect_format(REAL) == "dexmachina"
    src = resolve_source(REAL)
    assert src.clip_file("s01/ketchup_use_01") == REAL / "processed" / "s01" / "ketchup_use_01.npy"
    assert src.object_model("ketchup") == ("dexmachina", REAL / "ketchup")
    assert src.object_model("mixer") == ("dexmachina", REAL / "mixer")  # added to the sample in round 3
    with pytest.raises(DataError, match="no object folder .*waffleiron"):  # not in the sample: never built in silently
        src.object_model("waffleiron")
    assert resolve_source(REAL, builtin_object=True).object_model("waffleiron") is None  # asked for
    assert set(src.sequences()) >= {"s01/ketchup_use_01", "s01/notebook_use_01"}
    # the root may be the processed/ folder itself: the object models are found beside it
    p = resolve_source(REAL / "processed", "dexmachina")
    assert p.object_model("notebook") == ("dexmachina", REAL / "notebook")
    # any clip of the folder by a parsed task name (not in configs/tasks)
    clip = load_clip("notebook-10-70-s01-use_01", REAL)
    assert clip.demo.frame_range == (10, 70) and clip.demo.source.endswith("notebook_use_01.npy")
    # the demo's part meshes are the real ones
    np.testing.assert_allclose(clip.demo.parts["bottom"][0].min(0),
                               load_dexmachina_object(REAL / "notebook").part_mesh(1).vertices.min(0))
    with pytest.raises(DataError, match="is not in this DexMachina root"):
        src.clip_file("s09/ketchup_use_01")
    with pytest.raises(DataError, match="neither an ARCTIC layout"):
        detect_format(tmp_path)
    # a task YAML naming the source (relative root)
    link = tmp_path / "data"
    link.symlink_to(REAL.resolve())
    y = tmp_path / "tasks" / "k.yaml"
    y.parent.mkdir()
    y.write_text("name: k\nobject: ketchup\nsequence: s01/ketchup_use_01\nstart: 0\nend: 40\n"
                 "root: ../data\nformat: dexmachina\n")
    clip = load_clip(str(y))
    assert clip.task.format == "dexmachina" and Path(clip.task.root).resolve() == REAL.resolve()
    y.write_text("name: k\nobject: ketchup\nsequence: s01/ketchup_use_01\nformat: arctc\n")
    with pytest.raises(DataError, match="format"):
        load_clip(str(y))


@needs_real
def test_cli_retarget_on_the_real_folder(tmp_path, capsys):
    import json

    from fold_warp.cli import main

    out = tmp_path / "ref.npz"
    rc = main(["retarget", "--root", str(REAL), "--format", "dexmachina", "--task", "ketchup-30-130-s01-use_01",
               "--hand", "inspire", "--out", str(out), "--json"])
    assert rc == 0 and out.exists()
    res = json.loads(capsys.readouterr().out)
    assert res["object"].endswith("ketchup") and 0.93 < res["support"]["top"] < 0.97
    assert res["fingertip_err_mm_mean"] < 35 and res["penetration_mm_max"] <= 2.5
    # a --format that contradicts the folder is an error, not dropped
    rc = main(["train", "imitator", "--root", str(REAL), "--format", "arctic", "--task", "ketchup-30-130-s01-use_01",
               "--run-dir", str(tmp_path / "run")])
    assert rc == 2 and "dexmachina folder" in capsys.readouterr().err


def test_synthetic_arctic_root_uses_builtin_then_template(tmp_path, monkeypatch):
    """A `demo synth` root stands for the built-in objects (no support: it rests on the table); the
    same template without the synthetic mark is built as a mesh object (computed, cached hulls)."""
    from fold_warp.data.source import detect_format, resolve_source
    from fold_warp.data.synthetic import write_arctic
    from fold_warp.sim.scene import load_task_scene

    monkeypatch.setenv("FOLD_WARP_CACHE", str(tmp_path / "cache"))
    root = tmp_path / "demos"
    write_arctic(root, sequences=["s01/laptop_use_01"], seed=0)
    assert detect_format(root) == "arctic"
    assert resolve_source(root).object_model("laptop") is None
    clip, scene = load_task_scene("laptop-30-130-s01-use_01", root, None, "inspire")
    assert scene.meta["support"] is None and scene.meta["object"]["source"] == "built-in"
    assert scene.model.ngeom and "support" not in scene.to_xml()

    tpl = root / "meta" / "object_vtemplates" / "laptop"
    (tpl / "object_params.json").unlink()
    for f in ("top.obj", "bottom.obj"):  # mesh.obj + parts.json only, as ARCTIC ships them
        (tpl / f).unlink()
    assert resolve_source(root).object_model("laptop") == ("arctic", tpl)
    clip2, scene2 = load_task_scene("laptop-30-130-s01-use_01", root, None, "inspire")
    o = scene2.obj
    assert o.kind == "arctic" and all(len(p.pieces) == 1 for p in o.parts.values())
    assert len(list((tmp_path / "cache" / "convex").glob("*.npz"))) == 2
    lo, hi = o.alpha_range
    assert lo <= clip2.articulation.min() and clip2.articulation.max() < hi
    from fold_warp.assets.templates import load_vtemplate

    parts = load_vtemplate(tpl)
    a = o.sample_anchors(200, 0)
    for pid, name in ((0, "top"), (1, "bottom")):
        v, f = parts[name]
        d = np.sqrt(_point_triangle_dist2(a.pos[a.part == pid], v[f]).min(1))
        assert d.max() < 1e-3
    # the laptop's parts are boxes: the computed hulls are the parts, and it rests on the table
    import mujoco

    m, d = scene2.model, mujoco.MjData(scene2.model)
    d.qpos[:], d.ctrl[:] = scene2.home_qpos, scene2.home_ctrl
    mujoco.mj_forward(m, d)
    z0 = d.qpos[scene2.obj_root_qpos + 2]
    for _ in range(60):
        mujoco.mj_step(m, d)
    assert abs(d.qpos[scene2.obj_root_qpos + 2] - z0) < 0.01
    # a missing template is a one-line error naming the folder
    shutil.rmtree(tpl)
    (tpl).mkdir()
    with pytest.raises(Exception, match="object_vtemplates"):
        load_template_object(tpl)


@needs_real
def test_cli_env_check_on_the_real_folder(tmp_path, capsys):
    import json

    from fold_warp.cli import main

    rc = main(["env", "check", "--root", str(REAL), "--format", "dexmachina", "--task", "ketchup-30-130-s01-use_01",
               "--hand", "inspire", "--nworld", "2", "--steps", "20", "--device", "cpu", "--cache-dir",
               str(tmp_path), "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["object"].endswith("ketchup") and 0.93 < res["support_top_m"] < 0.97
    assert res["nan_worlds"] == 0 and res["voc_pos_err_cm"] < 1.5


@needs_real
def test_cli_train_tiny_on_the_real_folder(tmp_path, capsys):
    """`train` on DexMachina's folder as it is, format from its layout (no --format)."""
    import json

    from fold_warp.cli import main

    rc = main(["train", "imitator", "--root", str(REAL), "--task", "ketchup-30-130-s01-use_01", "--hand", "inspire",
               "--run-dir", str(tmp_path / "imitator"), "--device", "cpu", "--epochs", "1", "ppo.num_envs=4",
               "--json"])
    assert rc == 0
    out = capsys.readouterr().out
    res = json.loads(out[out.index("{"):])
    assert res["epochs"] == 1 and res["env_steps"] > 0


def test_quickstart_task_needs_root(capsys):
    from fold_warp.cli import main

    assert main(["quickstart", "--task", "box-30-230-s01-use_01"]) == 2
    assert "needs --root" in capsys.readouterr().err
