"""Real demo sources (issue 27, items 1-4): no silent built-in object, units judged on the whole
object with degenerate convex pieces dropped, the support under the clip's lowest resting pose, and
the paper's clips on DexMachina's layout (a missing clip is one line).

The real-data tests use the development sample in ``../shared/realdata`` and skip when it is absent;
the cases it lacks are built in tmp_path (a real object folder copied and altered, a real clip's arrays
changed) or in memory.
"""

import shutil
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from fold_warp.errors import AssetError, DataError

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "dexmachina" / "arctic"
needs_real = pytest.mark.skipif(not (REAL / "processed").is_dir(), reason="../shared/realdata is absent")
PAPER = ["ketchup-30-130-s01-use_01", "box-30-230-s01-use_01", "mixer-30-200-s01-use_01", "ketchup-30-330-s01-use_01",
         "mixer-30-330-s01-use_01", "notebook-30-330-s02-use_01", "waffleiron-30-330-s01-use_01"]


def _dex_root(tmp_path, clips=(), objects=(), name="root"):
    """A DexMachina root in tmp_path: the real sample's clips linked under processed/s01, the named
    object folders copied (so that a test may alter them)."""
    root = tmp_path / name
    (root / "processed" / "s01").mkdir(parents=True)
    for c in clips:
        (root / "processed" / "s01" / f"{c}.npy").symlink_to((REAL / "processed" / "s01" / f"{c}.npy").resolve())
    for o in objects:
        shutil.copytree(REAL / o, root / o)
        for p in (root / o).rglob("*"):
            p.chmod(0o644 if p.is_file() else 0o755)
        (root / o).chmod(0o755)
    return root


def _one_line(e) -> str:
    msg = str(e.value)
    assert "\n" not in msg
    return msg


# ---------------------------------------------------------------- 1: no silent built-in object
@needs_real
def test_missing_object_folder_or_urdf_is_an_error_naming_the_path(tmp_path):
    from fold_warp.data.clips import load_clip
    from fold_warp.data.source import resolve_source
    from fold_warp.sim.scene import object_for_source

    root = _dex_root(tmp_path, clips=["notebook_use_01", "mixer_use_01"], objects=["mixer"])
    with pytest.raises(DataError) as e:
        load_clip("notebook-30-90-s01-use_01", root)
    msg = _one_line(e)
    assert f"no object folder {root / 'notebook'}" in msg and "--builtin-object" in msg
    (root / "mixer" / "mixer.urdf").unlink()  # the mixer folder without its URDF
    with pytest.raises(DataError) as e:
        load_clip("mixer-30-90-s01-use_01", root, "dexmachina")
    assert f"{root / 'mixer' / 'mixer.urdf'} not found" in _one_line(e)
    src = resolve_source(root)
    with pytest.raises(DataError, match="mixer.urdf not found"):
        object_for_source(src, "mixer")
    # the built-in object only where asked for
    clip = load_clip("mixer-30-90-s01-use_01", root, builtin_object=True)
    from fold_warp.assets.objects import get_object

    builtin = get_object("mixer")
    np.testing.assert_allclose(clip.demo.parts["bottom"][0], builtin.part_mesh(1).vertices)
    src = resolve_source(root, builtin_object=True)
    assert src.describe()["builtin_object"] is True
    assert type(object_for_source(src, "mixer")) is type(builtin)


@needs_real
def test_cli_retarget_without_the_object_folder_exits_2(tmp_path, capsys):
    from fold_warp.cli import main

    root = _dex_root(tmp_path, clips=["notebook_use_01"])
    rc = main(["retarget", "--root", str(root), "--format", "dexmachina", "--task", "notebook-30-90-s01-use_01",
               "--hand", "inspire", "--out", str(tmp_path / "ref.npz"), "--json"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not (tmp_path / "ref.npz").exists()
    assert err.count("\n") == 0 and str(root / "notebook") in err


def test_arctic_roots_keep_the_builtin_objects_of_synthetic_templates(tmp_path):
    """`demo synth` roots (templates marked synthetic, or none) stand for the built-in objects; an
    ARCTIC root holding real templates errors on a missing one."""
    import json

    from fold_warp.assets.demo_objects import SYNTHETIC_MARK
    from fold_warp.data.source import DemoSource

    tpl = tmp_path / "meta" / "object_vtemplates"
    (tpl / "laptop").mkdir(parents=True)
    (tpl / "laptop" / "object_params.json").write_text(json.dumps({"source": SYNTHETIC_MARK}))
    src = DemoSource(tmp_path, "arctic")
    assert src.object_model("laptop") is None and src.object_model("box") is None
    assert DemoSource(tmp_path / "nothing", "arctic").object_model("box") is None
    (tpl / "ketchup").mkdir()  # a real template (no synthetic mark)
    assert src.object_model("ketchup") == ("arctic", tpl / "ketchup")
    assert src.object_model("laptop") is None
    with pytest.raises(DataError) as e:
        src.object_model("box")
    assert f"no template folder {tpl / 'box'}" in _one_line(e)
    assert DemoSource(tmp_path, "arctic", builtin_object=True).object_model("box") is None


# ---------------------------------------------------------------- 2: units and degenerate pieces
def _add_piece(folder: Path, link: str, name: str, vertices: np.ndarray, faces=None) -> Path:
    """A convex piece (its hull, or `faces`) written to decomp/ and listed under `link` in the decomp URDF."""
    import trimesh

    f = folder / "decomp" / name
    m = trimesh.Trimesh(vertices, process=False).convex_hull if faces is None else trimesh.Trimesh(vertices, faces)
    m.export(f)
    u = folder / "decomp" / f"{folder.name}_decomp.urdf"
    tree = ET.parse(u)
    el = next(lk for lk in tree.getroot().iter("link") if lk.get("name") == link)
    c = ET.SubElement(el, "collision")
    ET.SubElement(ET.SubElement(c, "geometry"), "mesh", filename=name)
    tree.write(u)
    return f


@needs_real
def test_degenerate_convex_piece_is_dropped_with_a_warning(tmp_path):
    """DexMachina's laptop has a genuine 6-vertex piece ~0.5 mm across: the object loads without it."""
    from fold_warp.assets.demo_objects import load_dexmachina_object

    folder = _dex_root(tmp_path, objects=["ketchup"]) / "ketchup"
    n_top = len(load_dexmachina_object(folder).parts[0].pieces)
    import trimesh

    c = trimesh.load(folder / "top_watertight_tiny.obj", process=False, force="mesh").vertices.mean(0)
    octa = c + 0.00025 * np.concatenate([np.eye(3), -np.eye(3)])  # 6 vertices, 0.5 mm wide (0.87 mm diagonal)
    f = _add_piece(folder, "top", "top_watertight_tiny_part99.obj", octa)
    with pytest.warns(UserWarning, match=r"part99\.obj: degenerate convex piece \(6 vertices, 0\.87 mm across"):
        o = load_dexmachina_object(folder)
    assert len(o.parts[0].pieces) == n_top and o.describe()["dropped_pieces"] == [str(f)]
    m = o.build_spec().compile()
    assert sum(1 for g in range(m.ngeom) if m.geom_contype[g]) == n_top + len(o.parts[1].pieces)
    # a flat piece (no volume) is dropped the same way
    flat = c + np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0]])
    _add_piece(folder, "bottom", "bottom_watertight_tiny_part99.obj", flat, [[0, 1, 2], [1, 3, 2]])
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        o = load_dexmachina_object(folder)
    assert sum("degenerate convex piece" in str(x.message) for x in w) == 2
    assert len(o.describe()["dropped_pieces"]) == 2


@needs_real
def test_units_are_judged_on_the_whole_object(tmp_path):
    import trimesh

    from fold_warp.assets.demo_objects import load_dexmachina_object

    folder = _dex_root(tmp_path, objects=["ketchup"]) / "ketchup"
    top = folder / "top_watertight_tiny.obj"
    m = trimesh.load(top, process=False, force="mesh")
    c = m.vertices.mean(0)
    # a part a few millimetres across is fine when the object is hand-sized
    scale = 0.004 / np.linalg.norm(np.ptp(m.vertices, 0))
    trimesh.Trimesh(c + (m.vertices - c) * scale, m.faces, process=False).export(top)
    o = load_dexmachina_object(folder)
    assert np.linalg.norm(np.ptp(o.part_mesh(0).vertices, 0)) == pytest.approx(0.004, rel=1e-3)
    # the whole object in millimetres is not
    for name in ("top_watertight_tiny.obj", "bottom_watertight_tiny.obj"):
        mm = trimesh.load(folder / name, process=False, force="mesh")
        trimesh.Trimesh(mm.vertices * 1000.0, mm.faces, process=False).export(folder / name)
    with pytest.raises(AssetError) as e:
        load_dexmachina_object(folder)
    assert "the object is" in _one_line(e) and "millimetres?" in str(e.value)
    # a convex piece in other units than the part meshes
    folder = _dex_root(tmp_path, objects=["ketchup"], name="root2") / "ketchup"
    p = folder / "decomp" / "bottom_watertight_tiny_part0.obj"
    pm = trimesh.load(p, process=False, force="mesh")
    trimesh.Trimesh(pm.vertices * 1000.0, pm.faces, process=False).export(p)
    with pytest.raises(AssetError) as e:
        load_dexmachina_object(folder)
    assert str(p) in _one_line(e) and "outside the object's bounds" in str(e.value)


# ---------------------------------------------------------------- 3: the support from the whole clip
def _box_clip(z_lowest, name="box-0-119-s01-use_01", crop=None):
    """An in-memory clip of the built-in box whose lowest point follows `z_lowest` (T,) (30 fps); with
    `crop` = (start, end), (obj, the clip of those frames, the whole sequence)."""
    from fold_warp.assets.objects import get_object
    from fold_warp.data.clips import resample
    from fold_warp.data.tasks import Task
    from fold_warp.data.demo import Demo, HandTrack

    obj = get_object("box")
    T = len(z_lowest)
    quat = np.tile([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0], (T, 1))  # resting closed (-y up), as build_scene's home
    pos = np.zeros((T, 3))
    pos[:, 2] = np.asarray(z_lowest) + obj.rest_height()
    hands = {s: HandTrack(pos + [0.2 * (1 if s == "right" else -1), 0, 0.1], np.tile(np.eye(3), (T, 1, 1)))
             for s in ("left", "right")}
    parts = {n: (np.asarray(obj.part_mesh(p).vertices), np.asarray(obj.part_mesh(p).faces)) for n, p in
             (("top", 0), ("bottom", 1))}
    d = Demo("s01/box_use_01", "box", pos, quat, np.zeros(T), 30.0, hands, parts, frame_range=(0, T))
    if crop is not None:
        return obj, resample(d.crop(*crop), Task(name, "box", "s01/box_use_01", *crop), 60.0), d
    return obj, resample(d, Task(name, "box", "s01/box_use_01"), 60.0)


def test_a_clip_cut_from_a_carry_gets_the_support_its_sequence_rests_on():
    """Rest on the support at 0.95 m, lift 20 cm, hold still in the air for 1.5 s (a rest by speed),
    carry, set down: a clip of frames 60-110 (in the air throughout) put its support under the held
    pose, 20 cm above the one the object rests on (the synthetic mixer-30-200: 9 cm, and the VOC
    pressed the mixer into it: 21 cm off). Its whole sequence puts it at 0.95 m."""
    from fold_warp.sim.scene import support_for_clip

    z = np.concatenate([np.full(40, 0.95), np.linspace(0.95, 1.15, 20), np.full(45, 1.15),
                        1.15 - 0.05 * np.sin(np.arange(25) / 5.0), np.linspace(1.15, 0.95, 20), np.full(30, 0.95)])
    obj, clip, seq = _box_clip(z, "box-60-110-s01-use_01", crop=(60, 110))
    with pytest.warns(UserWarning, match="dips"):  # the carry's swing below the held pose
        alone = support_for_clip(obj, clip)  # the clip's frames alone: under the held pose
    assert alone.top == pytest.approx(1.15, abs=1e-6)
    with pytest.warns(UserWarning, match=r"starts 20\.0 cm above its support .*lowest resting pose \(source frame"):
        sup = support_for_clip(obj, clip, sequence=seq)
    assert sup.top == pytest.approx(0.95, abs=1e-6) and (sup.frame < 40 or sup.frame >= 160)
    assert sup.start_gap == pytest.approx(0.2, abs=1e-6)


def test_no_synthetic_task_gets_a_support(synth_root):
    """Every synthetic sequence starts and ends on the table (z = 0), so no task of it has a support,
    wherever its frames start (mixer-30-200 and notebook-253-400 start in the air)."""
    from fold_warp.data.tasks import list_tasks
    from fold_warp.sim.scene import load_task_scene

    for t in list_tasks():
        _, scene = load_task_scene(t, synth_root, None, "xhand", n_anchors=8)
        assert scene.meta.get("support") is None, (t.name, scene.meta.get("support"))


def test_support_is_under_the_lowest_resting_pose_not_the_first_frame():
    """Held still in the air for 1 s (a rest by speed, but not the lowest), set down 19 cm lower and
    left there: the support is under the set-down pose, with a warning that the clip starts above it."""
    from fold_warp.sim.scene import object_world_points, support_for_clip

    z = np.concatenate([np.full(30, 1.164), np.linspace(1.164, 0.975, 30), np.full(60, 0.975)])
    obj, clip = _box_clip(z)
    low0 = object_world_points(obj, clip.object_pos[0], clip.object_quat[0], clip.articulation[0])[:, 2].min()
    assert low0 == pytest.approx(1.164, abs=1e-6)
    with pytest.warns(UserWarning, match=r"starts 18\.9 cm above its support .*lowest resting pose \(source frame"):
        sup = support_for_clip(obj, clip)
    assert sup.top == pytest.approx(0.975, abs=1e-6) and sup.frame >= 59 and sup.start_gap == pytest.approx(0.189)
    lows = [object_world_points(obj, p, q, a)[:, 2].min()
            for p, q, a in zip(clip.object_pos, clip.object_quat, clip.articulation)]
    assert min(lows) >= sup.top - 1e-9  # nothing of the clip inside the support
    # the footprint covers the set-down pose
    v = object_world_points(obj, clip.object_pos[-1], clip.object_quat[-1], clip.articulation[-1])
    c, s = np.asarray(sup.center), np.asarray(sup.size)
    assert (v[:, :2] >= c - s / 2).all() and (v[:, :2] <= c + s / 2).all()


def test_support_ignores_a_fast_dip_and_falls_back_when_the_object_never_rests():
    from fold_warp.sim.scene import support_for_clip

    z = np.full(120, 0.95)
    z[60:64] = [0.94, 0.93, 0.93, 0.94]  # swung through 2 cm below its rest level in 4 frames
    obj, clip = _box_clip(z)
    with pytest.warns(UserWarning, match=r"dips 20 mm below its support's top at source frame 61"):
        sup = support_for_clip(obj, clip)
    assert sup.top == pytest.approx(0.95, abs=1e-6)
    moving = 1.0 + 0.1 * np.sin(np.arange(90) / 30.0 * 2 * np.pi)  # never still
    obj, clip = _box_clip(moving)
    with pytest.warns(UserWarning, match=r"starts 9\.9 cm above its support .*never rests in the clip"):
        sup = support_for_clip(obj, clip)
    assert sup.top == pytest.approx(moving.min(), abs=2e-3) and "never rests" in sup.origin
    # resting on the table: no support
    obj, clip = _box_clip(np.concatenate([np.zeros(40), np.linspace(0, 0.2, 40), np.full(40, 0.2)]))
    assert support_for_clip(obj, clip) is None


@needs_real
def test_real_clip_starting_in_the_air_gets_its_support_where_it_is_set_down(tmp_path):
    """The real ketchup clip (at rest on its support until source frame 36, then carried) with its
    first frames lifted: held 20 cm up, then lowered onto the support by frame 30. The support stays at
    DexMachina's 0.95 m, not 20 cm up under the first frame (where the clip would set the object
    down inside it)."""
    from fold_warp.sim.scene import load_task_scene, object_world_points

    root = _dex_root(tmp_path, objects=["ketchup"])
    d = np.load(REAL / "processed" / "s01" / "ketchup_use_01.npy", allow_pickle=True).item()
    lift = np.zeros(len(d["params"]["obj_trans"]))
    lift[:10], lift[10:30] = 0.2, np.linspace(0.2, 0.0, 20)
    d["params"]["obj_trans"] = d["params"]["obj_trans"] + lift[:, None] * [0, 0, 1]
    np.save(root / "processed" / "s01" / "ketchup_use_01.npy", d, allow_pickle=True)
    with pytest.warns(UserWarning, match=r"ketchup-0-60-s01-use_01: the object starts 20\.0 cm above its support"):
        clip, scene = load_task_scene("ketchup-0-60-s01-use_01", root, "dexmachina", "inspire", n_anchors=32)
    sup = scene.meta["support"]
    # the lowest resting pose of the whole sequence: set back down at its end, 0.2 mm below where it stood
    low = [object_world_points(scene.obj, p, q, a)[:, 2].min() for p, q, a in
           zip(clip.object_pos[60:], clip.object_quat[60:], clip.articulation[60:])]  # at rest, frames 30-60
    assert 0.93 < sup["top"] < 0.97 and abs(sup["top"] - min(low)) < 1e-3 and sup["frame"] >= 29
    assert sup["start_gap"] == pytest.approx(0.2, abs=2e-3)
    assert scene.meta["object"]["source"] == str(root / "ketchup")
    m = scene.model
    import mujoco

    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "support")
    assert m.geom_pos[g][2] + m.geom_size[g][2] == pytest.approx(sup["top"], abs=1e-6)


# ---------------------------------------------------------------- 4: the paper's clips on DexMachina's layout
@needs_real
def test_missing_paper_clips_are_one_line_each():
    from fold_warp.data.clips import load_clip
    from fold_warp.data.source import unavailable

    for task, seq in (("box-30-230-s01-use_01", "s01/box_use_01"),
                      ("notebook-30-330-s02-use_01", "s02/notebook_use_01")):
        with pytest.raises(DataError) as e:
            load_clip(task, REAL, "dexmachina")
        msg = _one_line(e)
        assert msg.startswith(f"{task}: {REAL / 'processed' / seq}.npy is not in this DexMachina root")
        assert "not in DexMachina's public release" in msg
    with pytest.raises(DataError) as e:
        load_clip("waffleiron-30-330-s01-use_01", REAL)
    msg = _one_line(e)
    assert str(REAL / "processed" / "s01" / "waffleiron_use_01.npy") in msg and "public release" not in msg
    gone = unavailable(PAPER, REAL)
    assert sorted(gone) == ["box-30-230-s01-use_01", "notebook-30-330-s02-use_01", "waffleiron-30-330-s01-use_01"]
    assert all("\n" not in m for m in gone.values())


@needs_real
@pytest.mark.parametrize("task", ["ketchup-30-130-s01-use_01", "ketchup-30-330-s01-use_01", "mixer-30-200-s01-use_01",
                                  "mixer-30-330-s01-use_01"])
def test_sample_paper_clips_resolve_on_the_real_root(task):
    from fold_warp.data.clips import load_clip
    from fold_warp.data.tasks import load_task

    t = load_task(task)
    clip = load_clip(task, REAL, "dexmachina")
    assert clip.demo.frame_range == (t.start, t.end) and clip.demo.source.endswith(f"{t.object}_use_01.npy")
    assert clip.n_steps == 2 * (t.end - t.start - 1) + 1


def test_paper_real_sweep_is_table_one():
    import yaml

    from fold_warp.data.tasks import load_task
    from fold_warp.paths import configs_dir
    from fold_warp.train.sweep import load_grid

    g = load_grid(configs_dir() / "sweeps" / "paper_real.yaml")
    assert g["hands"] == ["inspire", "allegro", "xhand", "schunk"] and g["methods"] == ["fold", "dexmachina"]
    assert g["tasks"] == PAPER == yaml.safe_load((configs_dir() / "sweeps" / "paper.yaml").read_text())["tasks"]
    assert g["preset"] == "paper" and g["format"] == "dexmachina"
    assert [load_task(t).label for t in g["tasks"]] == ["Ketchup-100", "Box-200", "Mixer-170", "Ketchup-300",
                                                         "Mixer-300", "Notebook-300", "Waffleiron-300"]


def test_sweep_skips_a_task_the_root_lacks_in_one_line(tmp_path, monkeypatch, caplog):
    """A grid task whose clip the demo root does not hold is skipped before anything trains, one line
    on stderr, its cells marked missing; the others train (run_cell stubbed); the grid's format and
    builtin_object reach the cells' TrainConfig."""
    import yaml

    from fold_warp.data.synthetic import write_arctic
    from fold_warp.train import sweep as S

    root = tmp_path / "demos"
    write_arctic(root, objects=["box"], seed=0)
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump({"hands": ["allegro"], "tasks": ["box-30-230-s01-use_01", "ketchup-30-130-s01-use_01"],
                                    "methods": ["fold"], "preset": "quickstart", "run_root": str(tmp_path / "runs")}))
    cells = []
    monkeypatch.setattr(S, "run_cell", lambda h, t, *a, **k: cells.append((h, t)) or {"imitator": "trained"})
    out = S.sweep(grid, root, "cpu", evaluate=False)
    assert cells == [("allegro", "box-30-230-s01-use_01")]
    assert out["cells"]["allegro/ketchup-30-130-s01-use_01"].startswith("missing: ")
    err = [r.getMessage() for r in caplog.records if "skipping" in r.getMessage()]  # the CLI prints them
    assert len(err) == 1 and "ketchup-30-130-s01-use_01" in err[0]
