"""`fold-warp render`: videos of evaluation rollouts (fold_warp.export.render).

Without OpenGL: the scenes built from a run's record (body poses -> geom poses as MuJoCo's kinematics
gives them, the ghost at the reference pose, the field's arrows), the metrics strip, the frame
composition, the writers and the one-line errors. With OpenGL (checked in a fresh process, since the
platform is fixed when mujoco is first imported): rendered frames of a tiny evaluated run, where the
ghost and the arrows show up in the pixels, and the command end to end with --compare."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fold_warp.errors import FoldError

STEPS = 12
SIZE = (160, 128)  # width, height per rollout in the GL tests


def run_cli(argv, capsys):
    from fold_warp.cli import main

    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return rc, lines[0]


def _fresh(code: str, env_extra=None, timeout=600) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=timeout)


def _gl_works() -> bool:
    """Whether this machine makes an offscreen context with render's own platform choice."""
    p = _fresh("from fold_warp.export.render import check_gl; print(check_gl())", timeout=120)
    return p.returncode == 0


HAVE_GL = _gl_works()
needs_gl = pytest.mark.skipif(not HAVE_GL, reason="no OpenGL context can be made here (see render.NO_GL_HELP)")


@pytest.fixture(scope="module")
def runs(synth_root, tmp_path_factory):
    """Two tiny baseline runs (policies as created, seeds 0 and 1: different rollouts, the field on),
    evaluated over STEPS control steps; and an imitator-like copy of the first without the field."""
    from fold_warp.eval.evaluate import evaluate
    from fold_warp.train import TrainConfig, train

    base = tmp_path_factory.mktemp("renderruns")
    kw = dict(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root), device="cpu",
              overrides={"ppo.num_envs": 4, "ppo.horizon": 4, "ppo.minibatch": 16, "ppo.mini_epochs": 1,
                         "ppo.hidden": [32, 32]})
    for seed in (0, 1):
        train("baseline", TrainConfig(run_dir=str(base / f"b{seed}"), epochs=0, seed=seed, **kw), progress=False)
        evaluate(base / f"b{seed}", episodes=2, device="cpu", steps=STEPS)
    nf = base / "nofield"
    nf.mkdir()
    shutil.copy(base / "b0" / "config.yaml", nf / "config.yaml")
    z = dict(np.load(base / "b0" / "eval_frames.npz"))
    np.savez(nf / "eval_frames.npz", **{k: v for k, v in z.items() if k not in ("anchors", "forces", "mask")})
    return base


# ---------------------------------------------------------------- scenes, no GL


def test_geom_poses_are_mujocos_kinematics(allegro_box):
    import mujoco

    from fold_warp.export.render import geom_poses

    m = allegro_box.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    d.qpos[:] = allegro_box.home_qpos + rng.normal(0, 0.3, m.nq)
    mujoco.mj_normalizeQuat(m, d.qpos)
    mujoco.mj_kinematics(m, d)
    pos, mat = geom_poses(m, d.xpos, d.xquat)
    np.testing.assert_allclose(pos, d.geom_xpos, atol=1e-12)
    np.testing.assert_allclose(mat, d.geom_xmat, atol=1e-12)


def _scene_geoms(scn):
    return [scn.geoms[i] for i in range(scn.ngeom)]


def test_scene_holds_the_rollout_the_ghost_and_the_arrows(runs):
    import mujoco

    from fold_warp.export.render import ANCHOR_RADIUS, GHOST_LIFT, GHOST_RGBA, RolloutView, toward_camera
    from fold_warp.geometry import axis_angle_quat, quat_mul, quat_to_mat
    from fold_warp.kernels.types import HINGE_AXIS

    v = RolloutView(runs / "b0", world=1, force_scale=0.02)
    z = np.load(runs / "b0" / "eval_frames.npz")
    assert v.has_field and list(v.frames) == list(range(STEPS))
    m = v.model
    scn = mujoco.MjvScene(m, maxgeom=5000)
    t = 5
    v.update(scn, t, ghost=False, field=False)
    base = _scene_geoms(scn)
    n0 = len(base)
    # toward_camera is MuJoCo's own free-camera placement (the eyes of the stereo pair around it)
    eyes = np.mean([scn.camera[0].pos, scn.camera[1].pos], axis=0)
    np.testing.assert_allclose(eyes, v.cam.lookat + v.cam.distance * toward_camera(v.cam), atol=1e-4)
    # every geom of the rollout sits where the record's body poses put it (world 1, frame t)
    R = quat_to_mat(z["xquat"][1, t])
    for g in base:
        if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and m.geom_bodyid[g.objid] > 0:
            b = m.geom_bodyid[g.objid]
            np.testing.assert_allclose(g.pos, z["xpos"][1, t, b] + R[b] @ m.geom_pos[g.objid], atol=1e-5)

    v.update(scn, t, ghost=True, field=False)
    ghost = _scene_geoms(scn)[n0:]
    obj_in_scene = [g.objid for g in base if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in v.obj_geoms]
    assert len(ghost) == len(obj_in_scene) > 0 and scn.ngeom == n0 + len(ghost)
    # the ghost: the object at the reference pose of frame t, the bottom part at (ref_pos, ref_quat),
    # the top one turned by the hinge HINGE_AXIS * alpha about the object's origin (as the USD export),
    # lifted GHOST_LIFT towards the camera
    top = v.scene.obj_bodies["top"]
    lift = GHOST_LIFT * toward_camera(v.cam)
    for g, gid in zip(ghost, obj_in_scene):
        q = z["ref_quat"][t]
        if m.geom_bodyid[gid] == top:
            q = quat_mul(q, axis_angle_quat(HINGE_AXIS, float(z["ref_alpha"][t])))
        Rg = quat_to_mat(q)
        np.testing.assert_allclose(g.pos, z["ref_pos"][t] + Rg @ m.geom_pos[gid] + lift, atol=1e-6)
        np.testing.assert_allclose(g.mat.reshape(3, 3), Rg @ quat_to_mat(m.geom_quat[gid]), atol=1e-6)
        np.testing.assert_allclose(g.rgba, GHOST_RGBA, atol=1e-6)
        assert g.type == m.geom_type[gid] and g.transparent

    v.update(scn, t, ghost=False, field=True)
    extra = _scene_geoms(scn)[n0:]
    on = z["mask"][1, t]
    f = z["forces"][1, t][on]
    moving = np.linalg.norm(f, axis=1) > 1e-6 / 0.02
    dots = [g for g in extra if g.type == mujoco.mjtGeom.mjGEOM_SPHERE]
    arrows = [g for g in extra if g.type == mujoco.mjtGeom.mjGEOM_ARROW]
    assert on.sum() > 0 and len(dots) == on.sum() and len(arrows) == moving.sum() > 0
    np.testing.assert_allclose([g.pos for g in dots], z["anchors"][1, t][on], atol=1e-6)
    np.testing.assert_allclose([g.size[0] for g in dots], ANCHOR_RADIUS, atol=1e-7)
    # an arrow from the anchor, as long as |f| x scale, along f (the connector's z axis)
    np.testing.assert_allclose([g.pos for g in arrows], z["anchors"][1, t][on][moving], atol=1e-6)
    np.testing.assert_allclose([g.size[2] for g in arrows], 0.02 * np.linalg.norm(f[moving], axis=1), rtol=1e-5)
    axis = np.array([g.mat.reshape(3, 3)[:, 2] for g in arrows])
    np.testing.assert_allclose(axis, f[moving] / np.linalg.norm(f[moving], axis=1, keepdims=True), atol=1e-5)


def test_extra_geoms_start_clean_whatever_the_spare_slots_held(runs):
    """Bug: the ghost copied a few fields into a spare scene slot and kept the rest, its label included,
    so leftover memory was drawn as text over the frame (seen in CI as a failed colour check). Every
    extra geom starts from mjv_initGeom: no label, no stale emission."""
    import mujoco

    from fold_warp.export.render import RolloutView

    v = RolloutView(runs / "b0", world=0, force_scale=0.02)
    scn = mujoco.MjvScene(v.model, maxgeom=5000)
    v.update(scn, 4, ghost=False, field=False)
    n0 = scn.ngeom
    for k in range(n0, scn.maxgeom):  # what an earlier frame, or garbage, could leave there
        scn.geoms[k].label = "junk"
        scn.geoms[k].emission = 7.0
    v.update(scn, 4, ghost=True, field=True)
    assert scn.ngeom > n0
    extra = [scn.geoms[k] for k in range(n0, scn.ngeom)]
    assert [g.label for g in extra] == [""] * len(extra)
    assert all(g.emission != 7.0 for g in extra)


def test_auto_distance_frames_the_object_at_every_hinge_angle():
    """The default camera distance is 2.5 x `env.tables.object_radius` (one bound for the parked hands
    and the camera): at any hinge angle every object geom's bounding sphere lies within it, also for a
    lid whose body sits away from the object's origin (the built-in and sample objects put both parts
    at the origin; a per-geom bound in its own body would miss the 0.3 m here)."""
    import mujoco

    from fold_warp.export.render import auto_distance

    spec = mujoco.MjSpec()
    bottom = spec.worldbody.add_body(name="bottom")
    bottom.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.03, 0.02], pos=[0.02, 0, 0])
    top = bottom.add_body(name="top", pos=[0.3, 0.0, 0.05])
    top.add_joint(name="hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], range=[0, 2.5])
    top.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.08, 0.03, 0.01], pos=[0.08, 0, 0])
    m = spec.compile()
    d = mujoco.MjData(m)
    root = m.body("bottom").id
    dist = auto_distance(m, root)
    reach = []
    for a in np.linspace(0.0, 2.5, 11):
        d.qpos[0] = a
        mujoco.mj_kinematics(m, d)
        reach.append(max(np.linalg.norm(d.geom_xpos[g] - d.xpos[root]) + m.geom_rbound[g] for g in range(m.ngeom)))
    assert 2.5 * max(reach) <= dist < 2.5 * 1.3 * max(reach)


def test_a_record_without_field_draws_no_arrows(runs):
    import mujoco

    from fold_warp.export.render import RolloutView

    v = RolloutView(runs / "nofield")
    assert not v.has_field and v.field_arrows(0)[0].shape == (0, 3)
    scn = mujoco.MjvScene(v.model, maxgeom=5000)
    v.update(scn, 3, ghost=False, field=False)
    n = scn.ngeom
    v.update(scn, 3, ghost=False, field=True)
    assert scn.ngeom == n


def test_selection_and_record_errors(runs, tmp_path):
    from fold_warp.export.render import RolloutView

    with pytest.raises(FoldError, match=f"render: frames 3:{STEPS + 1} outside the recorded 0:{STEPS}"):
        RolloutView(runs / "b0", frames=(3, STEPS + 1))
    with pytest.raises(FoldError, match=r"render: world 2 not recorded \(0..1\)"):
        RolloutView(runs / "b0", world=2)
    with pytest.raises(FoldError, match="no evaluation record"):
        RolloutView(tmp_path)


# ---------------------------------------------------------------- strip, composition, writers


class _FakeView:
    def __init__(self, n, seed, a=0):
        rng = np.random.default_rng(seed)
        self.rec = {k: rng.random((1, n + a)) for k in ("pos_err_m", "rot_err_deg", "joint_err_deg", "contact")}
        self.world, self.a, self.rate_hz, self.label = 0, a, 60.0, f"run {seed}"
        self.frames = range(a, a + n)


def test_metrics_strip_cursor_walks_each_panel_left_to_right():
    from fold_warp.export.render import metrics_strip

    views = [_FakeView(30, 0), _FakeView(25, 1, a=4)]  # the common frames: 25
    s = metrics_strip(views, 640)
    assert s.image.dtype == np.uint8 and s.image.shape[1] == 640 and s.image.shape[2] == 3
    assert s.cursor.shape == (25, 4, 3)  # 4 series both record (no fingertip error in these)
    x, y0, y1 = s.cursor[..., 0], s.cursor[..., 1], s.cursor[..., 2]
    assert (np.diff(x, axis=0) >= 0).all() and (x[-1] - x[0] > 50).all()
    assert (x >= 0).all() and (x < 640).all() and (y0 < y1).all() and (y1 <= s.image.shape[0]).all()
    # the cursor is drawn black over the panel's height at its column only
    img = s.at(10)
    c = s.cursor[10, 0]
    assert (img[c[1]:c[2], c[0] - 1:c[0] + 1] == 0).all()
    allowed = np.zeros(img.shape[:2], bool)
    for x, y0, y1 in s.cursor[10]:
        allowed[y0:y1, x - 1:x + 1] = True
    assert not (np.any(img != s.image, axis=2) & ~allowed).any()


def test_compose_puts_panels_side_by_side_and_the_strip_under():
    from fold_warp.export.render import compose, label_panel

    a = np.full((48, 64, 3), 10, np.uint8)
    b = np.full((48, 32, 3), 200, np.uint8)
    strip = np.full((16, 96, 3), 77, np.uint8)
    f = compose([a, b], strip)
    assert f.shape == (64, 96, 3)
    assert (f[:48, :64] == 10).all() and (f[:48, 64:] == 200).all() and (f[48:] == 77).all()
    assert compose([a]).shape == (48, 64, 3)
    with pytest.raises(ValueError):
        compose([a], strip)
    lab = label_panel(a, "residual t = 0.50 s")
    assert lab.shape == a.shape and (lab[:20] != 10).any() and (lab[30:] == 10).all()


def _frames(n=5, h=40, w=56):
    out = []
    for i in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[:, : (i + 1) * 8] = (200, 30, 30)
        out.append(f)
    return out


def test_writers_gif_png_and_mp4(tmp_path):
    from PIL import Image

    from fold_warp.export.render import have_mp4_encoder, write_frames

    frames = _frames()
    assert write_frames(iter(frames), tmp_path / "a.gif", "gif", 60.0) == 5
    with Image.open(tmp_path / "a.gif") as im:
        assert im.n_frames == 5 and im.size == (56, 40)
        im.seek(2)
        px = np.asarray(im.convert("RGB"))
        assert np.abs(px.astype(int) - frames[2]).max() < 20
    assert write_frames(iter(frames), tmp_path / "png", "png", 60.0) == 5
    got = sorted(p.name for p in (tmp_path / "png").iterdir())
    assert got == [f"frame_{i:05d}.png" for i in range(5)]
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "png" / "frame_00003.png")), frames[3])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "png"]  # no temporary file left
    if not have_mp4_encoder():
        pytest.skip("imageio-ffmpeg not installed (the `render` extra): mp4 not checked")
    import imageio_ffmpeg

    assert write_frames(iter(frames), tmp_path / "v.mp4", "mp4", 30.0) == 5
    gen = imageio_ffmpeg.read_frames(str(tmp_path / "v.mp4"))
    meta = next(gen)
    back = [np.frombuffer(b, np.uint8).reshape(48, 64, 3) for b in gen]  # padded to multiples of 16
    assert meta["size"] == (64, 48) and meta["fps"] == 30.0 and len(back) == 5
    assert np.abs(back[4][:40, :40].astype(int) - frames[4][:40, :40]).mean() < 12  # lossy, but the picture


def test_output_path_is_checked_before_any_work(tmp_path, monkeypatch, capsys):
    import fold_warp.export.render as R

    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    (tmp_path / "d.mp4").mkdir()
    for out, says in ((tmp_path / "r.avi", "expected a .mp4 or .gif file"), (tmp_path / "d.mp4", "is a folder"),
                      (tmp_path / "full", "must be new or empty"), ("/proc/r.gif", "cannot write /proc/r.gif")):
        rc, line = run_cli(["render", "--run-dir", tmp_path / "none", "--out", out], capsys)
        assert rc == 2 and line.startswith("error: render: ") and says in line, line
    assert R.check_out(tmp_path / "frames") == (tmp_path / "frames", "png")
    assert R.check_out(tmp_path / "full" / "sub") == (tmp_path / "full" / "sub", "png")
    monkeypatch.setattr(R, "have_mp4_encoder", lambda: False)
    assert R.check_out(tmp_path / "v.mp4") == (tmp_path / "v.gif", "gif")
    for bad in (["--stride", "0"], ["--width", "8"]):
        rc, line = run_cli(["render", "--run-dir", tmp_path / "none", "--out", tmp_path / "a.gif", *bad], capsys)
        assert rc == 2 and "render: --" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.mp4", "full"]


def test_gl_platform_choice(monkeypatch):
    import ctypes.util

    import fold_warp.export.render as R

    env = {}
    monkeypatch.setattr(R.os, "environ", env)
    assert R.select_gl() == "glfw"  # mujoco is imported here already: its platform is fixed
    monkeypatch.delitem(sys.modules, "mujoco")  # as in a fresh process
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    with pytest.raises(FoldError) as e:
        R.select_gl()
    msg = str(e.value)
    assert "\n" not in msg and "neither libEGL nor libOSMesa" in msg and "MUJOCO_GL=egl" in msg
    assert "apt-get install libegl1" in msg and "libosmesa6" in msg and env == {}
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: "libOSMesa.so.8" if name == "OSMesa" else None)
    assert R.select_gl() == "osmesa" and env == {"MUJOCO_GL": "osmesa"}
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: f"lib{name}.so.1")
    env.clear()
    assert R.select_gl() == "egl" and env == {"MUJOCO_GL": "egl"}
    env["MUJOCO_GL"] = "OSMesa "
    assert R.select_gl() == "osmesa"  # the user's own, as MuJoCo reads it
    env["MUJOCO_GL"] = "vulkan"
    with pytest.raises(FoldError, match="MUJOCO_GL='vulkan' is not an OpenGL platform MuJoCo knows"):
        R.select_gl()


@pytest.mark.parametrize("gl", ["osmesa", "nope"])
def test_no_context_is_one_line_naming_what_to_install(gl, tmp_path):
    """As a user runs it: a fresh process, MUJOCO_GL pointing at a platform that cannot work here."""
    import ctypes.util

    if gl == "osmesa" and ctypes.util.find_library("OSMesa"):
        pytest.skip("OSMesa is installed here")
    code = ("import sys; from fold_warp.cli import main; sys.exit(main(['render', '--run-dir', %r, '--out', %r]))"
            % (str(tmp_path / "none"), str(tmp_path / "r.gif")))
    p = _fresh(code, {"MUJOCO_GL": gl}, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: render: "), p.stderr
    assert f"MUJOCO_GL={gl}" in lines[0] or f"MUJOCO_GL={gl!r}" in lines[0]
    assert "apt-get install libegl1" in lines[0] and "libosmesa6" in lines[0]
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- with OpenGL


RENDER_SCRIPT = """
import sys, numpy as np
from fold_warp.export.render import check_gl, make_renderer, RolloutView
check_gl()
v = RolloutView(sys.argv[1], world=0, force_scale=0.02)
r = make_renderer(v.model, %d, %d)
out = {}
for name, ghost, field in (("plain", False, False), ("ghost", True, False), ("field", False, True)):
    v.update(r.scene, 6, ghost=ghost, field=field)
    out[name] = r.render().copy()
np.savez(sys.argv[2], **out)
"""


@needs_gl
def test_rendered_frames_show_the_ghost_and_the_arrows(runs, tmp_path):
    code = "import sys; sys.argv = ['x', %r, %r]\n" % (str(runs / "b0"), str(tmp_path / "f.npz"))
    p = _fresh(code + RENDER_SCRIPT % SIZE)
    assert p.returncode == 0, p.stderr[-2000:]
    f = np.load(tmp_path / "f.npz")
    w, h = SIZE
    for k in ("plain", "ghost", "field"):
        assert f[k].shape == (h, w, 3) and f[k].dtype == np.uint8
    plain = f["plain"].astype(int)
    assert plain.std() > 5  # a picture, not a blank buffer
    # the ghost: pixels that changed turned greener (a translucent green copy of the object)
    g = f["ghost"].astype(int)
    changed = np.abs(g - plain).sum(2) > 30
    assert changed.sum() > 30
    d = (g - plain)[changed]
    # grey changes (all channels alike) are the ghost's shadow on the table, wherever the rollout put it
    # (it depends on the trained policy); the translucent copy itself shifts the colour towards green
    tinted = d[np.ptp(d, axis=1) > 10]
    assert len(tinted) > 30
    shift = tinted.mean(0)  # the copy's net colour shift: green gains on red and on blue
    assert shift[1] > shift[0] + 5 and shift[1] > shift[2] + 5, shift
    assert (tinted[:, 1] > tinted[:, 0]).mean() > 0.6
    # the field: red arrows (and blue anchor dots) where the plain frame had something else
    fl = f["field"].astype(int)
    changed = np.abs(fl - plain).sum(2) > 30
    assert changed.sum() > 30
    px = fl[changed]
    red = (px[:, 0] > px[:, 1] + 40) & (px[:, 0] > px[:, 2] + 40)
    blue = (px[:, 2] > px[:, 0] + 40)
    assert red.sum() > 10 and blue.sum() > 0
    assert (red | blue).mean() > 0.6


@needs_gl
def test_render_command_side_by_side_with_compare(runs, tmp_path):
    from fold_warp.export.render import have_mp4_encoder

    out = tmp_path / "cmp.mp4"
    w, h = SIZE
    code = ("import sys; from fold_warp.cli import main; sys.exit(main(%r))"
            % ["render", "--run-dir", str(runs / "b0"), "--compare", str(runs / "b1"), "--out", str(out),
               "--frames", "2:8", "--width", str(w), "--height", str(h), "--world", "1", "--json"])
    p = _fresh(code)
    assert p.returncode == 0, p.stderr[-2000:]
    res = json.loads(p.stdout)
    kind = "mp4" if have_mp4_encoder() else "gif"
    assert res["format"] == kind and Path(res["out"]) == out.with_suffix("." + kind)
    assert res["frames"] == 6 and res["fps"] == 60.0 and res["gl"] in ("egl", "osmesa")
    assert res["size"][0] == 2 * w and res["size"][1] > h  # two rollouts, the strip under them
    assert [r["label"] for r in res["runs"]] == ["baseline (b0): xhand, ketchup-30-130-s01-use_01",
                                                 "baseline (b1): xhand, ketchup-30-130-s01-use_01"]
    assert all(r["frames"] == [2, 8] and r["world"] == 1 and r["field"].startswith("arrows") for r in res["runs"])
    assert ("note" in res) == (kind == "gif")
    if kind == "mp4":
        import imageio_ffmpeg

        gen = imageio_ffmpeg.read_frames(res["out"])
        meta = next(gen)
        frames = [np.frombuffer(b, np.uint8).reshape(meta["size"][1], meta["size"][0], 3) for b in gen]
        assert len(frames) == 6 and meta["size"][0] == 2 * w
    else:
        from PIL import Image

        with Image.open(res["out"]) as im:
            assert im.n_frames == 6 and im.size == tuple(res["size"])
        frames = []
    if frames:  # the two halves show different rollouts (seeds 0 and 1)
        a, b = frames[-1][:h, :w].astype(int), frames[-1][:h, w:2 * w].astype(int)
        assert np.abs(a - b).mean() > 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [Path(res["out"]).name]
