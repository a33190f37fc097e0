"""Videos of evaluation rollouts (`fold-warp render`) with MuJoCo's offscreen renderer.

Each frame shows the recorded rollout of one world (every body at its pose in ``eval_frames.npz``,
written by `fold-warp evaluate`), the reference object as a ghost (a transparent copy of the object's
geoms at the reference pose of that frame, tinted green), and the force field as arrows at the
active anchors (anchor -> anchor + force x `force_scale`, by default the USD export's `FORCE_SCALE`;
red, the anchors themselves as blue dots); under the picture, a strip of the metrics over time
(object position / rotation / articulation error, fingertip error, contact reward) with a cursor at
the current frame. With a second run (`compare`), the two rollouts side by side (the same camera on
the reference) and both runs' curves in the strip.

An imitator run records no field (its evaluation runs without one: the object is prescribed), so its
video has no arrows, and the result says so (``"field"``). The record holds body poses, not joint
positions, so the scenes are drawn from the body poses (`geom_poses`): no kinematics is replayed.

OpenGL: ``MUJOCO_GL`` as the user set it, else ``egl`` (an NVIDIA driver's or Mesa's libEGL: headless
on a GPU machine, software rendering on a CPU) or ``osmesa``, whichever is installed (`select_gl`;
it must run before Python imports mujoco). Where no context can be made, a one-line FoldError says
what to install or set.

Output by the suffix of `out`: ``.mp4`` (H.264 via imageio-ffmpeg: ``pip install 'fold-warp[render]'``;
without it the video is written as a ``.gif`` beside, and the result says so), ``.gif`` (Pillow), or
no suffix: a folder of PNG frames.
"""

from __future__ import annotations

import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fold_warp.errors import FoldError
from fold_warp.export.usd import FORCE_SCALE
from fold_warp.geometry import quat_to_mat

GHOST_RGBA = (0.3, 0.9, 0.4, 0.35)  # the reference object: a translucent green copy
ARROW_RGBA = (0.9, 0.1, 0.1, 1.0)
ANCHOR_RGBA = (0.1, 0.6, 1.0, 1.0)
ARROW_WIDTH = 0.004  # m
ANCHOR_RADIUS = 0.004  # m
# free camera at the reference's mean position: azimuth, elevation (deg), distance (m; None: `auto_distance`)
CAMERA = (150.0, -25.0, None)
GHOST_LIFT = 0.003  # m towards the camera: the ghost never z-fights an object that tracks the reference exactly
VIDEO_SUFFIXES = (".mp4", ".gif")
GL_BACKENDS = ("egl", "osmesa")
# the per-frame series of eval_frames.npz in the strip: (key, scale, title)
METRICS = (("pos_err_m", 100.0, "object position error [cm]"), ("rot_err_deg", 1.0, "object rotation error [deg]"),
           ("joint_err_deg", 1.0, "articulation error [deg]"), ("hand_fingertip_cm", 1.0, "fingertip error [cm]"),
           ("contact", 1.0, "contact reward"))
NO_GL_HELP = ("on a GPU machine set MUJOCO_GL=egl (the NVIDIA driver's libEGL); on a CPU install Mesa's EGL "
              "(apt-get install libegl1 libgl1-mesa-dri) for MUJOCO_GL=egl, or OSMesa (apt-get install libosmesa6) "
              "for MUJOCO_GL=osmesa")


def _err(msg: str) -> FoldError:
    return FoldError(f"render: {msg}")


# ---------------------------------------------------------------- OpenGL


def select_gl() -> str:
    """The OpenGL platform of MuJoCo's renderer in this process: ``MUJOCO_GL`` where set; else, while
    mujoco is not imported yet, egl where libEGL is installed, else osmesa where libOSMesa is (and
    sets ``MUJOCO_GL`` to it); a one-line FoldError where neither is. Once mujoco is imported its
    platform is fixed (glfw when ``MUJOCO_GL`` was unset), and that one is returned."""
    import ctypes.util

    gl = os.environ.get("MUJOCO_GL")
    if gl is not None:
        if gl.lower().strip() not in (*GL_BACKENDS, "glfw", "glx", "", "enable", "enabled", "on", "true", "1"):
            raise _err(f"MUJOCO_GL={gl!r} is not an OpenGL platform MuJoCo knows; {NO_GL_HELP}")
        return gl.lower().strip() or "glfw"
    if "mujoco" in sys.modules:
        return "glfw"
    for gl, lib in zip(GL_BACKENDS, ("EGL", "OSMesa")):
        if ctypes.util.find_library(lib):
            os.environ["MUJOCO_GL"] = gl
            return gl
    raise _err(f"no OpenGL library for offscreen rendering (neither libEGL nor libOSMesa is installed); {NO_GL_HELP}")


def check_gl() -> str:
    """The OpenGL platform (`select_gl`) after making one tiny context with it: the errors of
    `make_renderer`, before any work."""
    gl = select_gl()  # before mujoco is imported: the platform is fixed then
    import mujoco

    make_renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16).close()
    return gl


def make_renderer(model, width: int, height: int, max_geom: int = 10000):
    """A `mujoco.Renderer` of `width` x `height` pixels (the model's offscreen buffer grown to fit);
    a one-line FoldError naming what to install or set where no OpenGL context can be made."""
    gl = select_gl()
    import mujoco

    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), int(width))
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), int(height))
    try:
        with warnings.catch_warnings():  # glfw warns (several lines) before it fails without a display
            warnings.simplefilter("ignore")
            return mujoco.Renderer(model, height=int(height), width=int(width), max_geom=max_geom)
    except Exception as e:  # noqa: BLE001 - GL failures come as ImportError, OpenGL errors, mujoco.FatalError
        why = " ".join(str(e).split()) or type(e).__name__
        needs = " (glfw needs a display)" if gl == "glfw" else ""
        raise _err(f"cannot create an OpenGL context with MUJOCO_GL={gl}{needs} ({why[:200]}); {NO_GL_HELP}") from None


# ---------------------------------------------------------------- scenes from recorded body poses


def geom_poses(model, xpos: np.ndarray, xquat: np.ndarray) -> tuple:
    """World poses of every geom from the body poses (nbody, 3), (nbody, 4) wxyz: (ngeom, 3)
    positions and (ngeom, 9) row-major rotations, as `mj_kinematics` would give for those bodies."""
    R = quat_to_mat(xquat)[model.geom_bodyid]
    pos = xpos[model.geom_bodyid] + np.einsum("gij,gj->gi", R, model.geom_pos)
    return pos, (R @ quat_to_mat(model.geom_quat)).reshape(-1, 9)


def _copy_geom(dst, src) -> None:
    for k in ("type", "dataid", "matid", "texcoord", "size", "pos", "mat", "rgba", "emission", "specular",
              "shininess", "reflectance", "castshadow", "texid", "texrepeat", "texuniform"):
        if not hasattr(src, k):
            continue
        v = getattr(src, k)
        setattr(dst, k, v.copy() if isinstance(v, np.ndarray) else v)


def auto_distance(model, root_body: int) -> float:
    """A camera distance that frames the object and the hands around it: 2.5 x the bound on how far
    the object reaches from its root body at any hinge angle (`env.tables.object_radius`), at least
    0.6 m."""
    from fold_warp.env.tables import object_radius

    return max(0.6, 2.5 * object_radius(model, root_body))


def toward_camera(cam) -> np.ndarray:
    """Unit vector from a free camera's look-at point towards the camera (MuJoCo's azimuth/elevation)."""
    az, el = np.radians(cam.azimuth), np.radians(cam.elevation)
    return -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _check_selection(W: int, T: int, world: int, frames) -> tuple:
    a, b = (0, T) if frames is None else frames
    if not 0 <= a < b <= T:
        raise _err(f"frames {a}:{b} outside the recorded 0:{T}")
    if not 0 <= int(world) < W:
        raise _err(f"world {world} not recorded (0..{W - 1})")
    return a, b


class RolloutView:
    """One world of a run's evaluation record as MuJoCo scenes (`update`; no OpenGL needed): the
    rollout, the ghost of the reference object and the field's arrows (`force_scale` m per N), seen
    from a free camera aimed at the reference object's mean position over the frames (`camera`: azimuth,
    elevation in deg, distance in m or None: `auto_distance`)."""

    def __init__(self, run_dir, world: int = 0, frames=None, camera=CAMERA, force_scale: float = FORCE_SCALE):
        import mujoco

        from fold_warp.export.record import load_eval_record, run_scene

        self.run = Path(run_dir)
        self.rec = load_eval_record(self.run)
        W, T = self.rec["xpos"].shape[:2]
        self.world = int(world)
        self.a, self.b = _check_selection(W, T, self.world, frames)  # before the scene is built
        self.scene = run_scene(self.run)
        m = self.model = self.scene.model
        if self.rec["xpos"].shape[2] != m.nbody:
            raise _err(f"{self.run}/eval_frames.npz records {self.rec['xpos'].shape[2]} bodies, the run's scene has "
                       f"{m.nbody}; run `fold-warp evaluate --run-dir {self.run}` again")
        self.rate_hz = float(self.rec["rate_hz"])
        self.has_field = "anchors" in self.rec
        self.label = self._label()
        self.data = mujoco.MjData(m)
        self.data.qpos[:] = self.scene.home_qpos
        mujoco.mj_kinematics(m, self.data)  # the static geoms (table, support) and lights
        obj = {self.scene.obj_bodies["bottom"], self.scene.obj_bodies["top"]}
        self.obj_geoms = {int(g) for g in range(m.ngeom) if int(m.geom_bodyid[g]) in obj}
        self.ghost_pos, self.ghost_mat = self._ghost_poses()
        self.opt = mujoco.MjvOption()
        self.opt.sitegroup[:] = 0  # site poses are not recorded
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.lookat[:] = self.rec["ref_pos"][self.a:self.b].mean(0)  # the task's, the same for every run
        az, el, dist = camera
        self.cam.azimuth, self.cam.elevation = float(az), float(el)
        self.cam.distance = auto_distance(m, self.scene.obj_bodies["bottom"]) if dist is None else float(dist)
        self.force_scale = float(force_scale)
        m.vis.headlight.ambient[:] = 0.35  # brighter than MuJoCo's default: the scene has one light
        m.vis.headlight.diffuse[:] = 0.6

    def _label(self) -> str:
        import json

        from fold_warp.rl.setup import read_run_config

        p = self.run / "eval.json"
        info = json.loads(p.read_text()) if p.exists() else {}
        cfg = read_run_config(self.run)
        method = info.get("method", cfg["stage"])
        where = "" if self.run.name == method else f" ({self.run.name})"
        return f"{method}{where}: {info.get('hand', self.scene.hand_name)}, {info.get('task', cfg['train']['task'])}"

    def _ghost_poses(self) -> tuple:
        """(T, n, 3), (T, n, 9) world poses of the object's geoms (sorted ids) at the reference pose:
        the scene's kinematics with the object's free joint and hinge at the reference's values."""
        import mujoco

        m, s, r = self.model, self.scene, self.rec
        d = mujoco.MjData(m)
        d.qpos[:] = s.home_qpos
        ids = sorted(self.obj_geoms)
        T = r["ref_pos"].shape[0]
        pos, mat = np.zeros((T, len(ids), 3)), np.zeros((T, len(ids), 9))
        for t in range(T):
            d.qpos[s.obj_root_qpos:s.obj_root_qpos + 3] = r["ref_pos"][t]
            d.qpos[s.obj_root_qpos + 3:s.obj_root_qpos + 7] = r["ref_quat"][t]
            d.qpos[s.obj_hinge_qpos] = r["ref_alpha"][t]
            mujoco.mj_kinematics(m, d)
            pos[t], mat[t] = d.geom_xpos[ids], d.geom_xmat[ids]
        return pos, mat

    @property
    def frames(self) -> range:
        return range(self.a, self.b)

    def field_arrows(self, t: int) -> tuple:
        """(anchors (n, 3), tips (n, 3)) of the active anchors of frame `t` (world frame; tip = anchor +
        force x `force_scale`); empty without a recorded field."""
        if not self.has_field:
            return np.zeros((0, 3)), np.zeros((0, 3))
        w = self.world
        on = self.rec["mask"][w, t].astype(bool)
        p0 = self.rec["anchors"][w, t][on].astype(np.float64)
        return p0, p0 + self.rec["forces"][w, t][on] * self.force_scale

    def update(self, scn, t: int, ghost: bool = True, field: bool = True) -> None:
        """Fill the MjvScene `scn` with frame `t`: the recorded bodies, then the ghost (`ghost`) and the
        field's arrows and anchors (`field`) as extra geoms."""
        import mujoco

        m, d, w = self.model, self.data, self.world
        xpos, xquat = self.rec["xpos"][w, t].astype(np.float64), self.rec["xquat"][w, t].astype(np.float64)
        d.xpos[:], d.xquat[:] = xpos, xquat
        d.xmat[:] = quat_to_mat(xquat).reshape(-1, 9)
        d.geom_xpos[:], d.geom_xmat[:] = geom_poses(m, xpos, xquat)
        mujoco.mjv_updateScene(m, d, self.opt, None, self.cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
        if ghost:
            lift = GHOST_LIFT * toward_camera(self.cam)
            ids = sorted(self.obj_geoms)
            row = {g: i for i, g in enumerate(ids)}
            src = [k for k in range(scn.ngeom) if scn.geoms[k].objtype == mujoco.mjtObj.mjOBJ_GEOM
                   and scn.geoms[k].objid in row]
            for k in src:
                g = self._new_geom(scn)
                _copy_geom(g, scn.geoms[k])
                i = row[scn.geoms[k].objid]
                g.pos[:], g.mat[:] = self.ghost_pos[t, i] + lift, self.ghost_mat[t, i].reshape(3, 3)
                g.rgba[:] = GHOST_RGBA
                g.transparent = 1
                g.category = mujoco.mjtCatBit.mjCAT_DECOR
        if field:
            p0, p1 = self.field_arrows(t)
            for a, b in zip(p0, p1):
                g = self._new_geom(scn)
                mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, ANCHOR_RADIUS), a, np.eye(3).ravel(),
                                    np.asarray(ANCHOR_RGBA, np.float32))
                if np.linalg.norm(b - a) > 1e-6:
                    g = self._new_geom(scn)
                    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                                        np.asarray(ARROW_RGBA, np.float32))
                    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, ARROW_WIDTH, a, b)

    @staticmethod
    def _new_geom(scn):
        if scn.ngeom >= scn.maxgeom:
            raise _err(f"the scene holds at most {scn.maxgeom} geoms; fewer anchors or a larger max_geom")
        scn.ngeom += 1
        g = scn.geoms[scn.ngeom - 1]
        # a slot past ngeom holds whatever an earlier frame (or nothing) left there, its label included:
        # MuJoCo draws a label that is not empty, so every field starts from mjv_initGeom's defaults
        import mujoco

        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.ones(4, np.float32))
        return g


# ---------------------------------------------------------------- the metrics strip and frame composition


@dataclass
class Strip:
    """The metrics strip: an RGB image (h, w, 3) and, per frame of the selection, the cursor's pixel
    column in each panel with the panel's top and bottom row: `cursor` (n_frames, n_panels, 3)."""

    image: np.ndarray
    cursor: np.ndarray

    def at(self, i: int) -> np.ndarray:
        """The strip with the cursor of the selection's frame `i` drawn (black, 2 px wide)."""
        img = self.image.copy()
        for x, y0, y1 in self.cursor[i]:
            img[y0:y1, max(0, x - 1):x + 1] = 0
        return img


def metrics_strip(views, width: int, height: int | None = None) -> Strip:
    """One panel per series of `METRICS` that every view records (three per row, two below 480 px),
    `height` pixels in all (default 110 per row), each run's
    curve over the views' common frames (time in s from the first), the runs told apart by colour."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    keys = [(k, s, title) for k, s, title in METRICS if all(k in v.rec for v in views)]
    n = min(len(v.frames) for v in views)
    t = np.arange(n) / views[0].rate_hz
    ncol = max(1, min(len(keys), 3 if width >= 480 else 2))
    nrow = max(1, -(-len(keys) // ncol))
    height = height or 110 * nrow
    dpi = 100
    fig, axes = plt.subplots(nrow, ncol, figsize=(width / dpi, height / dpi), dpi=dpi, squeeze=False)
    for ax in axes.ravel()[len(keys):]:
        ax.axis("off")
    for ax, (k, s, title) in zip(axes.ravel(), keys):
        for j, v in enumerate(views):
            ax.plot(t, v.rec[k][v.world, v.a:v.a + n] * s, lw=1.2, color=f"C{j}", label=v.label)
        ax.set_title(title, fontsize=7, pad=2)
        ax.tick_params(labelsize=6, pad=1)
        ax.set_xlim(t[0], max(t[-1], t[0] + 1e-3))
    if len(views) > 1:
        axes.ravel()[0].legend(fontsize=5, loc="upper left", frameon=False)
    fig.tight_layout(pad=0.3, h_pad=0.4, w_pad=0.6)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    H = img.shape[0]
    cur = np.zeros((n, len(keys), 3), dtype=np.int64)
    for j, ax in enumerate(axes.ravel()[:len(keys)]):
        x = ax.transData.transform(np.stack([t, np.zeros(n)], 1))[:, 0]
        (_, y0), (_, y1) = ax.transAxes.transform([(0, 0), (0, 1)])
        cur[:, j, 0] = np.clip(np.round(x), 0, img.shape[1] - 1)
        cur[:, j, 1], cur[:, j, 2] = H - int(round(y1)), H - int(round(y0))
    plt.close(fig)
    return Strip(img, cur)


def label_panel(img: np.ndarray, text: str) -> np.ndarray:
    """`img` with `text` written at its top left (white on a dark band)."""
    from PIL import Image, ImageDraw

    im = Image.fromarray(img)
    dr = ImageDraw.Draw(im)
    box = dr.textbbox((6, 4), text)
    dr.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=(20, 20, 20))
    dr.text((6, 4), text, fill=(255, 255, 255))
    return np.asarray(im)


def compose(panels, strip: np.ndarray | None = None) -> np.ndarray:
    """One video frame: the panels (H, W_i, 3) side by side, the strip (h, sum W_i, 3) under them."""
    top = np.concatenate(list(panels), axis=1)
    if strip is None:
        return top
    if strip.shape[1] != top.shape[1]:
        raise ValueError(f"strip width {strip.shape[1]} != panels' {top.shape[1]}")
    return np.concatenate([top, strip], axis=0)


# ---------------------------------------------------------------- writing


def have_mp4_encoder() -> bool:
    import importlib.util

    return importlib.util.find_spec("imageio_ffmpeg") is not None


def check_out(out) -> tuple:
    """(path, kind) of the output, checked before any work and without writing anything: kind 'mp4',
    'gif' or 'png' (a name without a suffix: a folder of PNG frames, new or empty); an .mp4 without
    the encoder becomes the .gif beside it (kind 'gif')."""
    from fold_warp.paths import writable_folder

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix and suffix not in VIDEO_SUFFIXES:
        raise _err(f"--out {out}: expected a .mp4 or .gif file, or a folder name (no suffix) for PNG frames")
    if suffix and out.is_dir():
        raise _err(f"--out {out} is a folder; expected a .mp4 or .gif file name")
    if not suffix and (out.is_file() or out.is_dir() and any(out.iterdir())):
        raise _err(f"--out {out}: a folder for PNG frames must be new or empty")
    _, why = writable_folder(out if not suffix else out.parent)
    if why:
        raise _err(f"cannot write {out}: {why}")
    kind = suffix[1:] or "png"
    if kind == "mp4" and not have_mp4_encoder():
        return out.with_suffix(".gif"), "gif"
    return out, kind


def _even16(img: np.ndarray) -> np.ndarray:
    """Padded (black) to multiples of 16 pixels: H.264 in yuv420p wants even sizes, ffmpeg 16."""
    h, w = img.shape[:2]
    return np.pad(img, ((0, -h % 16), (0, -w % 16), (0, 0)))


def write_frames(frames, out: Path, kind: str, fps: float) -> int:
    """Write the RGB frames (an iterable of (H, W, 3) uint8) as `kind` ('mp4', 'gif', 'png'); returns
    the frame count. A video is written under a temporary name and renamed when complete (a failure
    leaves nothing); PNG frames go straight into the folder."""
    out.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    if kind == "png":
        from PIL import Image

        out.mkdir(parents=True, exist_ok=True)
        for n, f in enumerate(frames, 1):
            Image.fromarray(f).save(out / f"frame_{n - 1:05d}.png")
        return n
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp{out.suffix}")
    try:
        if kind == "mp4":
            import imageio_ffmpeg

            writer = None
            for n, f in enumerate(frames, 1):
                f = _even16(f)  # a no-op for render_run's frames, padded already
                if writer is None:
                    writer = imageio_ffmpeg.write_frames(str(tmp), (f.shape[1], f.shape[0]), fps=fps,
                                                         codec="libx264", pix_fmt_out="yuv420p", quality=8,
                                                         macro_block_size=16, ffmpeg_log_level="error")
                    writer.send(None)
                writer.send(np.ascontiguousarray(f))
            if writer is not None:
                writer.close()
        else:
            from PIL import Image

            ims = [Image.fromarray(f) for f in frames]
            n = len(ims)
            if n:
                ims[0].save(tmp, save_all=True, append_images=ims[1:], duration=round(1000.0 / fps), loop=0)
        if n:
            os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return n


# ---------------------------------------------------------------- the command


def render_run(run_dir, out, *, compare=None, world: int = 0, frames=None, width: int = 640, height: int = 480,
               stride: int = 1, camera=CAMERA, force_scale: float = FORCE_SCALE, metrics: bool = True) -> dict:
    """Render `run_dir`'s evaluation rollout (world `world`, control steps `frames` = (a, b) or all,
    every `stride`-th) to `out` (see the module docstring for the formats), beside `compare`'s
    rollout when given (the frames both records hold); `width` x `height` pixels per rollout, the
    metrics strip under them (`metrics`); `camera`, `force_scale`: see `RolloutView`. Plays in real
    time (fps = control rate / stride). The output path and the OpenGL context are checked before
    any work. Returns what was written: path, format, encoder, frames, fps, size (pixels), the GL
    platform, and per run its label, world, frames and what its field shows."""
    if int(stride) < 1:
        raise _err(f"--stride {stride}: expected an integer >= 1")
    if int(width) < 16 or int(height) < 16:
        raise _err(f"--width/--height {width}x{height}: expected at least 16 pixels each")
    path, kind = check_out(out)
    gl = check_gl()
    views = [RolloutView(r, world, frames, camera, force_scale)
             for r in [run_dir] + ([compare] if compare else [])]
    if len({v.rate_hz for v in views}) > 1:
        raise _err(f"the runs were recorded at different rates ({', '.join(f'{v.rate_hz:g}' for v in views)} Hz)")
    n = min(len(v.frames) for v in views)
    sel = list(range(0, n, int(stride)))
    renderers = [make_renderer(v.model, width, height) for v in views]
    strip = metrics_strip(views, len(views) * int(width)) if metrics else None

    size = []

    def gen():
        for i in sel:
            panels = []
            for v, r in zip(views, renderers):
                t = v.a + i
                v.update(r.scene, t)
                panels.append(label_panel(r.render(), f"{v.label}   t = {t / v.rate_hz:.2f} s"))
            frame = compose(panels, strip.at(i) if strip is not None else None)
            frame = _even16(frame) if kind == "mp4" else frame
            size[:] = [frame.shape[1], frame.shape[0]]
            yield frame

    try:
        count = write_frames(gen(), path, kind, views[0].rate_hz / int(stride))
    finally:
        for r in renderers:
            r.close()
    res = {"out": str(path), "format": kind, "frames": count, "fps": views[0].rate_hz / int(stride),
           "size": size, "gl": gl,
           "encoder": {"mp4": "imageio-ffmpeg (libx264)", "gif": "Pillow", "png": "Pillow"}[kind],
           "runs": [{"run": str(v.run), "label": v.label, "world": v.world, "frames": [v.a, v.a + n],
                     "field": "arrows at the active anchors" if v.has_field else
                     "none recorded (an imitator run's evaluation has no field: its object is prescribed)"}
                    for v in views]}
    if Path(out).suffix.lower() == ".mp4" and kind != "mp4":
        res["note"] = (f"no mp4 encoder (imageio-ffmpeg) is installed: wrote {path.name} instead; "
                       "pip install 'fold-warp[render]' for mp4")
    return res
