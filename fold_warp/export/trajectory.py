"""Trajectories a real robot can replay, from a run's evaluation rollout (``eval_frames.npz``).

Per hand: the finger actuator targets in the hand model's own actuator order and units (the order of
the hand's MJCF, not the scene's), and the wrist pose trajectory — the pose of the hand's root body
(the palm) the floating wrist was commanded to, position (m) and quaternion (w, x, y, z) — in a
user-given robot base frame, resampled to a given rate; beside it the pose the simulated wrist
actually reached (``*_achieved``) and the simulation's own wrist joint targets. A report of the
joint-limit, velocity and acceleration margins, and, with an arm MJCF, an arm reachability check
(damped least squares IK on C MuJoCo), the object placement offset that makes the trajectory
reachable, and the arm joint trajectories. `replay_exported` drives the simulation with the exported
files and compares it with the evaluation rollout (the round trip).

Time: sample k of the evaluation is the state after control step k (k = 1..n); the export prepends
the start state (k = 0: the reference's first frame, the targets the environment resets to), so
t = k / 60 s and the trajectory starts where the robot should be before it starts.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fold_warp.errors import FoldError
from fold_warp.geometry import quat_mul, quat_to_mat

SIDES = ("left", "right")
PREFIX = {"left": "lh_", "right": "rh_"}
CONTROL_HZ = 60.0
FORMAT_VERSION = 1
# generic limits (not any vendor's numbers): override with --limits / limits=
DEFAULT_LIMITS = {
    "finger_vel": 6.0,  # joint units / s (rad/s, m/s for a slide)
    "finger_acc": 150.0,  # joint units / s^2
    "wrist_lin_vel": 1.0,  # m/s
    "wrist_lin_acc": 10.0,  # m/s^2
    "wrist_ang_vel": 3.0,  # rad/s
    "wrist_ang_acc": 40.0,  # rad/s^2
    "arm_vel": 3.0,  # rad/s (m/s for a slide)
    "arm_acc": 25.0,  # rad/s^2
}


def _err(msg: str):
    return FoldError(f"export-trajectory: {msg}")


# ---------------------------------------------------------------- inputs

def _pose7(vals, what: str) -> np.ndarray:
    try:
        v = np.asarray([float(x) for x in vals], dtype=np.float64)
    except (TypeError, ValueError):
        raise _err(f"{what}: expected 7 numbers x,y,z,qw,qx,qy,qz (m, quaternion w first)") from None
    if v.shape != (7,) or not np.isfinite(v).all():
        raise _err(f"{what}: expected 7 finite numbers x,y,z,qw,qx,qy,qz (m, quaternion w first), got {len(v)}")
    n = np.linalg.norm(v[3:])
    if n < 1e-6:
        raise _err(f"{what}: the quaternion {v[3:].tolist()} has zero length")
    v[3:] /= n
    return v


def parse_base_frames(specs) -> dict:
    """``--base-frame`` values -> {side: (7,) pose of the robot base in the simulation world}. Each
    value is ``x,y,z,qw,qx,qy,qz`` (both sides), ``left=...``/``right=...``, or a YAML file
    ``{left: [7 numbers] | {pos: [3], quat: [4]}, right: ...}`` (``both:`` for both). Unset: the world."""
    out = {s: np.array([0, 0, 0, 1.0, 0, 0, 0]) for s in SIDES}
    given = {s: False for s in SIDES}
    if specs is None:
        specs = []
    if isinstance(specs, (str, Path)):
        specs = [specs]
    if isinstance(specs, dict):
        specs = [specs]
    for spec in specs:
        if isinstance(spec, dict):
            items = spec.items()
        elif str(spec).lower().endswith((".yaml", ".yml")):
            import yaml

            p = Path(spec)
            if not p.is_file():
                raise _err(f"--base-frame {spec}: no such YAML file")
            try:
                data = yaml.safe_load(p.read_text())
            except yaml.YAMLError as e:
                raise _err(f"--base-frame {spec}: not valid YAML ({' '.join(str(e).split())})") from None
            if not isinstance(data, dict):
                raise _err(f"--base-frame {spec}: expected a mapping left:/right:/both: -> [x,y,z,qw,qx,qy,qz]")
            items = data.items()
        else:
            text = str(spec)
            side = "both"
            if "=" in text:
                side, text = text.split("=", 1)
            items = [(side.strip(), text.split(","))]
        for side, val in items:
            side = str(side).strip()
            if side not in ("left", "right", "both"):
                raise _err(f"--base-frame: side {side!r}: expected left, right or both")
            if isinstance(val, dict):
                if set(val) != {"pos", "quat"}:
                    raise _err(f"--base-frame {side}: expected pos: [x,y,z] and quat: [qw,qx,qy,qz]")
                val = list(val["pos"]) + list(val["quat"])
            pose = _pose7(val, f"--base-frame {side}")
            for s in (SIDES if side == "both" else (side,)):
                out[s], given[s] = pose, True
    return {s: (out[s], given[s]) for s in SIDES}


def parse_limits(spec) -> dict:
    """``key=value,...`` or a YAML file (a mapping) over DEFAULT_LIMITS -> the full limits dict."""
    lim = dict(DEFAULT_LIMITS)
    if not spec:
        return lim
    if isinstance(spec, dict):
        items = spec.items()
    elif str(spec).lower().endswith((".yaml", ".yml")):
        import yaml

        p = Path(spec)
        if not p.is_file():
            raise _err(f"--limits {spec}: no such YAML file")
        data = yaml.safe_load(p.read_text())
        if not isinstance(data, dict):
            raise _err(f"--limits {spec}: expected a mapping of {', '.join(DEFAULT_LIMITS)}")
        items = data.items()
    else:
        items = []
        for part in str(spec).split(","):
            if "=" not in part:
                raise _err(f"--limits {spec!r}: expected key=value,... with keys {', '.join(DEFAULT_LIMITS)}")
            k, v = part.split("=", 1)
            items.append((k.strip(), v))
    for k, v in items:
        if k not in DEFAULT_LIMITS:
            raise _err(f"--limits: unknown key {k!r}; expected {', '.join(DEFAULT_LIMITS)}")
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise _err(f"--limits {k}={v!r}: expected a positive number") from None
        if not np.isfinite(x) or x <= 0:
            raise _err(f"--limits {k}={v!r}: expected a positive number")
        lim[k] = x
    return lim


def check_rate(rate_hz) -> float:
    try:
        r = float(rate_hz)
    except (TypeError, ValueError):
        raise _err(f"--rate-hz {rate_hz!r}: expected a positive number of samples per second") from None
    if not np.isfinite(r) or not 0 < r <= 10000:
        raise _err(f"--rate-hz {rate_hz!r}: expected a rate in (0, 10000] Hz")
    return r


def check_out_dir(out) -> Path:
    """A folder that exists or can be made and is writable (probed with a temporary file)."""
    from fold_warp.paths import writable_folder

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise _err(f"--out {out} is a file; expected a folder")
    _, why = writable_folder(out)
    if why:
        raise _err(f"cannot write {out}: {why}")
    return out


def load_record(run_dir):
    """The run folder and what export-trajectory reads of its evaluation record (`load_eval_record`):
    body poses, the object's pose and hinge angle, the actuator targets and the rate."""
    from fold_warp.export.record import load_eval_record

    run = Path(run_dir)
    if not (run / "config.yaml").exists():
        raise _err(f"{run}: not a training run (no config.yaml)")
    try:
        z = load_eval_record(run)
    except FoldError as e:
        raise _err(str(e)) from None
    if "ctrl" not in z:
        raise _err(f"{run / 'eval_frames.npz'}: records no actuator targets (ctrl): it predates them; run "
                   f"`fold-warp evaluate --run-dir {run}` again")
    return run, {k: z[k] for k in ("xpos", "xquat", "pos", "quat", "alpha", "rate_hz", "ctrl") if k in z}


# ---------------------------------------------------------------- frames and resampling

def _inv_apply(base: np.ndarray, pos: np.ndarray, quat: np.ndarray):
    """World poses (N, 3), (N, 4) -> the same poses in the frame `base` (7,) (its pose in the world)."""
    Rb = quat_to_mat(base[3:])
    p = (pos - base[:3]) @ Rb
    qb_inv = base[3:] * np.array([1, -1, -1, -1.0])
    q = quat_mul(np.broadcast_to(qb_inv, quat.shape), quat)
    return p, _continuous_quat(q)


def _apply(base: np.ndarray, pos: np.ndarray, quat: np.ndarray):
    """Poses in the frame `base` -> world."""
    Rb = quat_to_mat(base[3:])
    return pos @ Rb.T + base[:3], quat_mul(np.broadcast_to(base[3:], quat.shape), quat)


def _continuous_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with the sign of each chosen to be closest to the previous (w >= 0 at k = 0)."""
    q = np.asarray(q, np.float64) / np.linalg.norm(q, axis=-1, keepdims=True)
    out = q.copy()
    if out[0, 0] < 0:
        out[0] *= -1
    for k in range(1, len(out)):
        if np.dot(out[k], out[k - 1]) < 0:
            out[k] *= -1
    return out


def resample(t_src: np.ndarray, x: np.ndarray, t_new: np.ndarray, quat: bool = False) -> np.ndarray:
    """Shape-preserving cubic (PCHIP: no overshoot past the samples, continuous velocity) along axis 0;
    quaternions are interpolated componentwise after sign alignment and renormalised. Exact at the
    source samples (so the control rate reproduces the recording)."""
    from scipy.interpolate import PchipInterpolator

    x = np.asarray(x, np.float64)
    if quat:
        x = _continuous_quat(x)
    if len(t_src) < 2:
        return np.repeat(x[:1], len(t_new), 0)
    y = PchipInterpolator(t_src, x, axis=0)(t_new)
    if quat:
        y /= np.linalg.norm(y, axis=-1, keepdims=True)
    return y


def _rot_angle(q: np.ndarray) -> np.ndarray:
    return 2 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))


def _derivs(t: np.ndarray, x: np.ndarray):
    """(velocity, acceleration) by finite differences at the sample spacing (N-1, ...), (N-2, ...)."""
    if len(t) < 2:
        return np.zeros((0,) + x.shape[1:]), np.zeros((0,) + x.shape[1:])
    dt = np.diff(t).reshape((-1,) + (1,) * (x.ndim - 1))
    v = np.diff(x, axis=0) / dt
    a = np.diff(v, axis=0) / dt[1:] if len(v) > 1 else np.zeros((0,) + x.shape[1:])
    return v, a


def _wrist_rates(t, pos, quat):
    """Wrist linear / angular speed (N-1,) and acceleration magnitudes (N-2,)."""
    v, a = _derivs(t, pos)
    dq = quat_mul(quat[:-1] * np.array([1, -1, -1, -1.0]), quat[1:])  # body-frame increments
    dt = np.diff(t)
    w = np.zeros((len(dq), 3))
    ang = _rot_angle(dq)
    axis = dq[:, 1:] * np.sign(dq[:, :1] + 1e-300)
    nrm = np.linalg.norm(axis, axis=1, keepdims=True)
    w = np.where(nrm > 1e-12, axis / np.maximum(nrm, 1e-300), 0.0) * (ang / np.maximum(dt, 1e-12))[:, None]
    wa = np.diff(w, axis=0) / dt[1:, None] if len(w) > 1 else np.zeros((0, 3))
    return (np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1) if len(a) else np.zeros(0),
            np.linalg.norm(w, axis=1), np.linalg.norm(wa, axis=1) if len(wa) else np.zeros(0))


def _limit_entry(name, unit, x, lo, hi, t, vel_lim, acc_lim, unit_s):
    v, a = _derivs(t, x[:, None])
    v, a = np.abs(v[:, 0]), np.abs(a[:, 0])
    e = {"name": name, "unit": unit, "min": float(x.min()), "max": float(x.max())}
    if np.isfinite(lo) and np.isfinite(hi):
        margin = np.minimum(x - lo, hi - x)
        k = int(np.argmin(margin))
        e.update({"range": [float(lo), float(hi)], "limit_margin": float(margin[k]), "limit_margin_frame": k,
                  "limit_violations": int((margin < 0).sum())})
    else:
        e.update({"range": None, "limit_margin": None, "limit_violations": 0})
    vmax = float(v.max()) if len(v) else 0.0
    amax = float(a.max()) if len(a) else 0.0
    e.update({f"max_vel_{unit_s}": vmax, "vel_limit": vel_lim, "vel_margin": vel_lim - vmax,
              "vel_violations": int((v > vel_lim).sum()), "max_acc": amax, "acc_limit": acc_lim,
              "acc_margin": acc_lim - amax, "acc_violations": int((a > acc_lim).sum())})
    return e


# ---------------------------------------------------------------- the scene's layout

def hand_layout(scene, side: str) -> dict:
    """The hand's finger actuators in its own MJCF order (scene actuator ids ascending within the
    hand's prefix), their names without the prefix, joint ranges, units, and where each sits in the
    scene's `finger_act` (the environment's order)."""
    import mujoco

    from fold_warp.retarget.arm_ik import joint_unit as _joint_unit

    m = scene.model
    h = scene.hands[side]
    fa = [int(a) for a in h.finger_act]
    own = sorted(fa)
    p = PREFIX[side]
    names, joints, units, lo, hi, clo, chi, gear = [], [], [], [], [], [], [], []
    for a in own:
        n = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator_{a}"
        names.append(n[len(p):] if n.startswith(p) else n)
        j = int(m.actuator_trnid[a, 0])
        jn = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint_{j}"
        joints.append(jn[len(p):] if jn.startswith(p) else jn)
        units.append(_joint_unit(m, j))
        g = float(m.actuator_gear[a, 0])
        gear.append(g)
        r = m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf)
        lo.append(float(r[0]))
        hi.append(float(r[1]))
        cr = m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else (-np.inf, np.inf)
        clo.append(float(cr[0]))
        chi.append(float(cr[1]))
    root = int(h.bodies[0])
    wrist_names = [(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, int(a)) or "")[len(p):] for a in h.wrist_act]
    return {"scene_act": np.asarray(own), "env_index": np.asarray([fa.index(a) for a in own]), "names": names,
            "joints": joints, "units": units, "gear": gear, "joint_lo": np.asarray(lo), "joint_hi": np.asarray(hi),
            "ctrl_lo": np.asarray(clo), "ctrl_hi": np.asarray(chi), "root_body": root,
            "root_name": (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, root) or "")[len(p):],
            "wrist_act": np.asarray(h.wrist_act), "wrist_qpos": np.asarray(h.wrist_qpos), "wrist_names": wrist_names}


def wrist_target_poses(scene, side: str, wrist_q: np.ndarray):
    """World pose of the hand's root body with the floating wrist's joints at `wrist_q` (N, 6)."""
    import mujoco

    m = scene.model
    d = mujoco.MjData(m)
    h = scene.hands[side]
    root = int(h.bodies[0])
    pos, quat = np.zeros((len(wrist_q), 3)), np.zeros((len(wrist_q), 4))
    for k, q in enumerate(wrist_q):
        d.qpos[:] = scene.home_qpos
        d.qpos[h.wrist_qpos] = q
        mujoco.mj_kinematics(m, d)
        pos[k], quat[k] = d.xpos[root], d.xquat[root]
    return pos, _continuous_quat(quat)


def wrist_joints_from_poses(scene, side: str, pos: np.ndarray, quat: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Inverse of `wrist_target_poses` for the floating wrist (tx, ty, tz slides then rx, ry, rz hinges
    about the root body's x, y, z): (N, 6) joint values, Euler branch and 2 pi wraps chosen closest
    to the previous frame, starting from `seed` (6,)."""
    from fold_warp.retarget import continuous_euler_xyz

    m = scene.model
    h = scene.hands[side]
    root = int(h.bodies[0])
    b, Rb = m.body_pos[root].astype(np.float64), quat_to_mat(m.body_quat[root])
    jnt = [int(np.nonzero(m.jnt_qposadr == a)[0][0]) for a in h.wrist_qpos]
    axes = np.asarray([m.jnt_axis[j] for j in jnt], np.float64)
    if not (np.allclose(axes[:3], np.eye(3)) and np.allclose(axes[3:], np.eye(3))
            and int(m.body_parentid[root]) == 0):
        raise _err(f"{side} hand: the wrist is not the floating x, y, z slides + x, y, z hinges on a body of the "
                   "world; cannot turn poses back into its joint targets")
    t = (pos - b) @ Rb
    Rl = np.einsum("ji,njk->nik", Rb, quat_to_mat(quat))
    out = np.empty((len(pos), 6))
    out[:, 3:] = continuous_euler_xyz(Rl, seed=np.asarray(seed, np.float64)[3:])
    out[:, :3] = t
    return out


# ---------------------------------------------------------------- arm reachability (the IK: fold_warp.retarget.arm_ik)

def _arm_mjcf_specs(spec) -> dict:
    """``--arm-mjcf PATH`` (both sides) or ``left=PATH`` / ``right=PATH`` values -> {side: Path}."""
    if spec is None:
        return {}
    specs = [spec] if isinstance(spec, (str, Path)) else list(spec)
    out = {}
    for s in specs:
        s = str(s)
        side = "both"
        if "=" in s and s.split("=", 1)[0] in ("left", "right", "both"):
            side, s = s.split("=", 1)
        p = Path(s)
        if not p.is_file():
            raise _err(f"--arm-mjcf {s}: no such file")
        for sd in (SIDES if side == "both" else (side,)):
            out[sd] = p
    return out


def _arm(path, site, ik):
    """The arm's IK solver (`fold_warp.retarget.arm_ik.ArmIK`); its errors on the arm's MJCF named as
    this command's."""
    from fold_warp.retarget.arm_ik import ArmIK

    try:
        return ArmIK(path, site, **(ik or {}))
    except FoldError as e:
        raise _err(str(e)) from None


def _reach_eval(arms, targets, bases, offset, frames, restarts=4):
    """Reachability of the wrist targets shifted by `offset` (world, m) over `frames`: per side
    (q, pos err, rot err, reached mask, world residual), and a score (unreached count, total error)."""
    res, n_bad, tot = {}, 0, 0.0
    for side, arm in arms.items():
        pw, qw = targets[side]
        p, q = _inv_apply(bases[side], pw[frames] + offset, qw[frames])
        Q, pe, re = arm.track(p, q, restarts=restarts)
        ok = arm.reached(pe, re)
        # residual in the world: where the flange got minus the target
        got = np.asarray([arm._fk(x)[0] for x in Q])
        resid = (got - p) @ quat_to_mat(bases[side][3:]).T
        res[side] = (Q, pe, re, ok, resid)
        n_bad += int((~ok).sum())
        tot += float(pe.sum() + arm.cfg["rot_weight"] * re.sum())
    return res, (n_bad, tot)


def placement_search(arms, targets, bases, n_frames: int):
    """The object placement offset (a world translation of the whole motion, m) that makes every
    wrist pose reachable: zero when it already is; else Gauss-Newton-like steps by the mean world
    residual of the unreached frames (least squares over the translation), then a 3 x 3 x 3 grid
    of `grid_step` around the best, within `max_offset`. Evaluated on a subsample of <= 40 frames."""
    cfg = next(iter(arms.values())).cfg
    sub = np.unique(np.linspace(0, n_frames - 1, min(n_frames, 40)).round().astype(int))
    tried = []
    d = np.zeros(3)
    res, sc = _reach_eval(arms, targets, bases, d, sub)
    tried.append((sc, d.copy()))
    if sc[0] == 0:
        return d, tried, "reachable without an offset"
    for _ in range(12):
        resid = [r[4][~r[3]] for r in res.values() if (~r[3]).any()]
        if not resid:
            break
        step = np.concatenate(resid).mean(0) * 1.2
        d = d + step
        if np.linalg.norm(d) > cfg["max_offset"]:
            d *= cfg["max_offset"] / np.linalg.norm(d)
        res, sc = _reach_eval(arms, targets, bases, d, sub, restarts=2)
        tried.append((sc, d.copy()))
        if sc[0] == 0:
            break
    best_sc, best_d = min(tried, key=lambda x: x[0])
    if best_sc[0] > 0:
        g = cfg["grid_step"]
        for dx in (-g, 0, g):
            for dy in (-g, 0, g):
                for dz in (-g, 0, g):
                    c = best_d + np.array([dx, dy, dz])
                    if (dx, dy, dz) == (0, 0, 0) or np.linalg.norm(c) > cfg["max_offset"]:
                        continue
                    _, s = _reach_eval(arms, targets, bases, c, sub, restarts=1)
                    tried.append((s, c))
        best_sc, best_d = min(tried, key=lambda x: x[0])
    how = "least squares over the translation" + ("" if best_sc[0] == 0 else " + grid; still unreachable frames")
    return best_d, tried, how


# ---------------------------------------------------------------- export

def export_trajectory(run_dir, out_dir, *, rate_hz: float = CONTROL_HZ, base_frame=None, limits=None, world: int = 0,
                      arm_mjcf=None, arm_site: str | None = None, search_placement: bool = True,
                      ik: dict | None = None, verify: bool = False) -> dict:
    """Write ``trajectory.npz``, ``<side>.csv`` (and ``<side>_arm.csv``), ``metadata.json`` and
    ``report.json`` under `out_dir` from `run_dir`'s evaluation record; returns a summary dict.
    `base_frame`: `parse_base_frames` input; `limits`: `parse_limits` input; `arm_mjcf`: a path (both
    sides) or ``side=path`` values; `ik`: IK_DEFAULTS overrides; `verify`: replay the export in the
    simulation (`replay_exported`) and put the round-trip errors in the report."""
    from fold_warp.rl.setup import TrainConfig, read_run_config, setup_run

    rate = check_rate(rate_hz)
    bases = parse_base_frames(base_frame)
    lim = parse_limits(limits)
    arm_paths = _arm_mjcf_specs(arm_mjcf)
    out = check_out_dir(out_dir)
    run, arr = load_record(run_dir)
    W, n = arr["ctrl"].shape[:2]
    if not 0 <= int(world) < W:
        raise _err(f"--world {world}: the record holds worlds 0..{W - 1}")
    arms = {s: _arm(p, arm_site, ik) for s, p in arm_paths.items()}
    cfg = read_run_config(run)
    tc = TrainConfig(**cfg["train"])
    scene, clip, ref = setup_run(tc, cfg["stage"], cfg.get("preset"))
    m = scene.model
    if arr["ctrl"].shape[2] != m.nu or arr["xpos"].shape[2] != m.nbody:
        raise _err(f"{run}/eval_frames.npz: {arr['ctrl'].shape[2]} actuators / {arr['xpos'].shape[2]} bodies, the "
                   f"run's scene has {m.nu} / {m.nbody}; run `fold-warp evaluate --run-dir {run}` again")
    src_rate = float(arr.get("rate_hz", CONTROL_HZ))
    t_src = np.arange(n + 1) / src_rate
    N = int(np.floor(t_src[-1] * rate + 1e-9)) + 1
    t = np.arange(N) / rate
    ctrl = np.concatenate([ref.ctrl[:1], arr["ctrl"][world]], 0).astype(np.float64)  # (n+1, nu)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise _err(f"cannot create the folder {out}: {e.strerror or e}") from None
    import mujoco

    d0 = mujoco.MjData(m)
    d0.qpos[:] = ref.qpos[0]
    mujoco.mj_kinematics(m, d0)

    npz = {"t": t}
    meta_hands, report_hands, summary_hands, targets_world = {}, {}, {}, {}
    for side in SIDES:
        L = hand_layout(scene, side)
        fingers = resample(t_src, ctrl[:, L["scene_act"]], t)
        wq = resample(t_src, ctrl[:, L["wrist_act"]], t)
        pw, qw = wrist_target_poses(scene, side, wq)
        targets_world[side] = (pw, qw)
        base, given = bases[side]
        pb, qb = _inv_apply(base, pw, qw)
        root = L["root_body"]
        ach_p = np.concatenate([d0.xpos[root][None], arr["xpos"][world][:, root]], 0)
        ach_q = np.concatenate([d0.xquat[root][None], arr["xquat"][world][:, root]], 0)
        ap, aq = _inv_apply(base, resample(t_src, ach_p, t), resample(t_src, ach_q, t, quat=True))
        npz.update({f"{side}.finger_targets": fingers, f"{side}.wrist_pos": pb, f"{side}.wrist_quat": qb,
                    f"{side}.wrist_pos_achieved": ap, f"{side}.wrist_quat_achieved": aq,
                    f"{side}.wrist_joint_targets": wq})
        entries = [_limit_entry(L["names"][i], L["units"][i], fingers[:, i], L["joint_lo"][i], L["joint_hi"][i], t,
                                lim["finger_vel"], lim["finger_acc"], "per_s") for i in range(len(L["names"]))]
        lv, la, av, aa = _wrist_rates(t, pb, qb)
        wrist = {"max_lin_vel_m_s": float(lv.max(initial=0)), "lin_vel_limit": lim["wrist_lin_vel"],
                 "lin_vel_margin": lim["wrist_lin_vel"] - float(lv.max(initial=0)),
                 "max_lin_acc_m_s2": float(la.max(initial=0)), "lin_acc_limit": lim["wrist_lin_acc"],
                 "lin_acc_margin": lim["wrist_lin_acc"] - float(la.max(initial=0)),
                 "max_ang_vel_rad_s": float(av.max(initial=0)), "ang_vel_limit": lim["wrist_ang_vel"],
                 "ang_vel_margin": lim["wrist_ang_vel"] - float(av.max(initial=0)),
                 "max_ang_acc_rad_s2": float(aa.max(initial=0)), "ang_acc_limit": lim["wrist_ang_acc"],
                 "ang_acc_margin": lim["wrist_ang_acc"] - float(aa.max(initial=0)),
                 "lin_vel_violations": int((lv > lim["wrist_lin_vel"]).sum()),
                 "lin_acc_violations": int((la > lim["wrist_lin_acc"]).sum()),
                 "ang_vel_violations": int((av > lim["wrist_ang_vel"]).sum()),
                 "ang_acc_violations": int((aa > lim["wrist_ang_acc"]).sum())}
        report_hands[side] = {"fingers": entries, "wrist": wrist}
        viol = {k: sum(e[f"{k}_violations"] for e in entries) for k in ("limit", "vel", "acc")}
        margins = [e["limit_margin"] for e in entries if e["limit_margin"] is not None]
        summary_hands[side] = {
            "finger_limit_margin": min(margins) if margins else None,
            "finger_vel_margin": min(e["vel_margin"] for e in entries) if entries else None,
            "finger_acc_margin": min(e["acc_margin"] for e in entries) if entries else None,
            "wrist_lin_vel_margin": wrist["lin_vel_margin"], "wrist_ang_vel_margin": wrist["ang_vel_margin"],
            "violations": {**{f"finger_{k}": v for k, v in viol.items()},
                           **{k: wrist[f"{k}_violations"] for k in ("lin_vel", "lin_acc", "ang_vel", "ang_acc")}}}
        meta_hands[side] = {
            "actuators": L["names"], "actuator_joints": L["joints"], "units": L["units"], "gear": L["gear"],
            "joint_range": [[float(a), float(b)] for a, b in zip(L["joint_lo"], L["joint_hi"])],
            "ctrl_range": [[float(a), float(b)] for a, b in zip(L["ctrl_lo"], L["ctrl_hi"])],
            "order": "the hand model's own actuator order (its MJCF's)",
            "wrist_body": L["root_name"], "wrist_actuators": L["wrist_names"],
            "base_frame": {"pos": base[:3].tolist(), "quat_wxyz": base[3:].tolist(),
                           "given": bool(given),
                           "meaning": "the robot base's pose in the simulation world; wrist poses are expressed in it"
                           if given else "none given: the simulation world frame"},
            "csv": f"{side}.csv"}

    reach = None
    if arms:
        reach = _arm_export(arms, targets_world, {s: bases[s][0] for s in SIDES}, t, lim, out, npz, search_placement)
    for side in SIDES:  # after the arm step: a placement offset shifts the wrist positions
        cols = (["t", "wrist_x", "wrist_y", "wrist_z", "wrist_qw", "wrist_qx", "wrist_qy", "wrist_qz"]
                + meta_hands[side]["actuators"])
        _write_csv(out / f"{side}.csv", cols, np.column_stack([t, npz[f"{side}.wrist_pos"], npz[f"{side}.wrist_quat"],
                                                               npz[f"{side}.finger_targets"]]))
    np.savez_compressed(out / "trajectory.npz", **npz)
    ev = {}
    if (run / "eval.json").exists():
        try:
            ev = json.loads((run / "eval.json").read_text())
        except json.JSONDecodeError:
            ev = {}
    meta = {
        "format": "fold_warp robot trajectory", "format_version": FORMAT_VERSION,
        "source": {"run": str(run.resolve()), "stage": cfg["stage"], "policy": ev.get("policy"),
                   "hand": scene.hand_name, "task": clip.task.name, "evaluation": str((run / "eval_frames.npz").resolve()),
                   "world": int(world), "eval_aggregate": ev.get("aggregate")},
        "rate_hz": rate, "source_rate_hz": src_rate, "frames": N, "duration_s": float(t[-1]),
        "time": "t = 0 is the start state (the reference's first frame: move the robot there first); the source "
                "sample k is the state after control step k, at t = k / source_rate_hz",
        "resampling": "PCHIP (shape-preserving cubic, exact at the source samples); quaternions componentwise "
                      "after sign alignment, renormalised",
        "units": {"position": "m", "quaternion": "w, x, y, z (unit, sign continuous)", "time": "s",
                  "finger_targets": "the actuator's joint units (rad for a hinge, m for a slide); position targets"},
        "frames_note": "wrist_pos / wrist_quat: the commanded pose of the hand's root body (`wrist_body`) in the "
                       "robot base frame; *_achieved: the pose the simulated wrist reached; wrist_joint_targets: "
                       "the simulation's floating-wrist joint targets (tx, ty, tz m; rx, ry, rz rad intrinsic XYZ)",
        "hands": meta_hands,
        "npz_keys": sorted(npz),
        "limits": lim,
    }
    if reach is not None:
        meta["arm"] = reach["meta"]
    report = {"limits": lim, "hands": report_hands, "summary": summary_hands}
    if reach is not None:
        report["arm"] = reach["report"]
    summary = {"out": str(out), "frames": N, "rate_hz": rate, "duration_s": float(t[-1]), "hands": summary_hands,
               "files": sorted(["trajectory.npz", "metadata.json", "report.json"] + [f"{s}.csv" for s in SIDES]
                               + [f"{s}_arm.csv" for s in arms])}
    if reach is not None:
        summary["arm"] = reach["summary"]
    (out / "metadata.json").write_text(json.dumps(meta, indent=2))
    (out / "report.json").write_text(json.dumps(report, indent=2))
    if verify:
        rt = replay_exported(run, out, world=world)
        report["round_trip"] = rt
        summary["round_trip"] = rt
        (out / "report.json").write_text(json.dumps(report, indent=2))
    return summary


def _write_csv(path: Path, cols, table):
    with open(path, "w") as f:
        f.write(",".join(cols) + "\n")
        for row in table:
            f.write(",".join(f"{x:.9g}" for x in row) + "\n")


def _arm_export(arms, targets_world, bases, t, lim, out, npz, search_placement):
    N = len(t)
    zero_res, zero_sc = _reach_eval(arms, targets_world, bases, np.zeros(3), np.arange(N))
    at_zero = {s: {"unreachable_frames": np.nonzero(~r[3])[0].tolist(), "max_pos_err_m": float(r[1].max()),
                   "max_rot_err_deg": float(np.degrees(r[2].max()))} for s, r in zero_res.items()}
    offset, how = np.zeros(3), "not searched"
    if zero_sc[0] == 0:
        how = "reachable without an offset"
        res = zero_res
    elif search_placement:
        offset, _, how = placement_search(arms, targets_world, bases, N)
        res, _ = _reach_eval(arms, targets_world, bases, offset, np.arange(N))
    else:
        res = zero_res
    rep, meta, summ = {}, {}, {}
    for side, arm in arms.items():
        Q, pe, re, ok, _ = res[side]
        npz[f"{side}.arm_qpos"] = Q
        npz[f"{side}.arm_reached"] = ok
        _write_csv(out / f"{side}_arm.csv", ["t"] + arm.joint_names + ["reached", "pos_err_m", "rot_err_deg"],
                   np.column_stack([t, Q, ok.astype(float), pe, np.degrees(re)]))
        entries = [_limit_entry(arm.joint_names[j], arm.units[j], Q[:, j], arm.lo[j], arm.hi[j], t, lim["arm_vel"],
                                lim["arm_acc"], "per_s") for j in range(Q.shape[1])]
        bad = np.nonzero(~ok)[0].tolist()
        rep[side] = {"mjcf": str(arm.path.resolve()), "site": arm.site_name, "unreachable_frames": bad,
                     "reachable_fraction": float(ok.mean()), "max_pos_err_m": float(pe.max()),
                     "max_rot_err_deg": float(np.degrees(re.max())), "joints": entries,
                     "at_zero_offset": at_zero[side]}
        meta[side] = {"mjcf": str(arm.path.resolve()), "site": arm.site_name, "joints": arm.joint_names,
                      "units": arm.units, "csv": f"{side}_arm.csv"}
        summ[side] = {"reachable_fraction": float(ok.mean()), "unreachable_frames": len(bad),
                      "unreachable_at_zero_offset": len(at_zero[side]["unreachable_frames"]),
                      "joint_limit_violations": sum(e["limit_violations"] for e in entries),
                      "vel_violations": sum(e["vel_violations"] for e in entries),
                      "acc_violations": sum(e["acc_violations"] for e in entries)}
    cfg = next(iter(arms.values())).cfg
    npz["object_offset"] = offset
    place = {"offset_m": offset.tolist(), "how": how,
             "meaning": "translate the object (equivalently the whole motion) by this vector in the simulation "
                        "world; the exported wrist poses and arm joints are those of the shifted motion"}
    common = {"tolerance": {"pos_m": cfg["pos_tol"], "rot_deg": cfg["rot_tol_deg"]},
              "ik": "damped least squares on C MuJoCo (position + orientation of the flange site, joint ranges "
                    "clamped)",
              "mount": "the hand's root body coincides with the arm's flange site"}
    for s in meta:
        meta[s].update(common)
    if np.any(offset != 0):
        for side in arms:
            pw, qw = targets_world[side]
            pb, qb = _inv_apply(bases[side], pw + offset, qw)
            npz[f"{side}.wrist_pos"] = pb  # the shifted motion is the one the arms replay
            npz[f"{side}.wrist_pos_unshifted"] = _inv_apply(bases[side], pw, qw)[0]
    return {"report": {**rep, "placement": place, **common}, "meta": {**meta, "placement": place},
            "summary": {**summ, "object_offset_m": offset.tolist(), "placement": how}}


# ---------------------------------------------------------------- the round trip

def load_exported(out_dir) -> dict:
    out = Path(out_dir)
    try:
        meta = json.loads((out / "metadata.json").read_text())
        z = dict(np.load(out / "trajectory.npz"))
    except (OSError, ValueError) as e:
        raise _err(f"{out}: not an exported trajectory ({e})") from None
    return {"meta": meta, **z}


def replay_exported(run_dir, out_dir, world: int = 0, c_mujoco: bool = True) -> dict:
    """Drive the simulation with the exported robot files only (wrist poses in the base frame turned
    back into the floating wrist's joint targets, finger targets mapped from the hand's own order)
    and compare with the evaluation rollout (every body of both hands, the object's parts):
    `batchsim`: the evaluation environment's start state and its MuJoCo-Warp simulator with ctrl =
    the exported targets (dynamic object; bit-exact when the export reproduces the recorded
    targets); `foldenv_actions`: the zero-assistance evaluation environment fed the actions that
    produce the targets (float32 actions: one-ulp ctrl differences, which contacts can amplify);
    `c_mujoco`: plain C MuJoCo from the same start state (ctrl = the targets, the env's substeps per control
    step; another solver, so it drifts where contacts differ)."""
    import mujoco
    import torch

    from fold_warp.eval.evaluate import eval_env, rollout
    from fold_warp.rl.setup import TrainConfig, read_run_config, setup_run

    run, arr = load_record(run_dir)
    ex = load_exported(out_dir)
    meta = ex["meta"]
    cfg = read_run_config(run)
    tc = TrainConfig(**cfg["train"])
    scene, clip, ref = setup_run(tc, cfg["stage"], cfg.get("preset"))
    m = scene.model
    n = arr["ctrl"].shape[1]
    src_rate = float(meta["source_rate_hz"])
    t_src = np.arange(n + 1) / src_rate
    t = ex["t"]
    ctrl = np.zeros((n + 1, m.nu))
    ctrl[:] = ref.ctrl[0]
    off = ex.get("object_offset", np.zeros(3))
    for side in SIDES:
        L = hand_layout(scene, side)
        base = np.asarray(meta["hands"][side]["base_frame"]["pos"] + meta["hands"][side]["base_frame"]["quat_wxyz"])
        pw, qw = _apply(base, ex[f"{side}.wrist_pos"], ex[f"{side}.wrist_quat"])
        pw = pw - off
        pw, qw = resample(t, pw, t_src), resample(t, qw, t_src, quat=True)
        ctrl[:, L["wrist_act"]] = wrist_joints_from_poses(scene, side, pw, qw, ref.ctrl[0][L["wrist_act"]])
        ctrl[:, L["scene_act"]] = resample(t, ex[f"{side}.finger_targets"], t_src)
    rec_ctrl = np.concatenate([ref.ctrl[:1], arr["ctrl"][world]], 0)
    out = {"frames": int(n), "ctrl_max_abs_err": float(np.abs(ctrl - rec_ctrl).max())}
    stage = cfg["stage"]
    from fold_warp.rl.stages import get_stage

    st = get_stage(stage)
    mode = st.mode
    preset = cfg.get("preset") or {}
    bodies = np.concatenate([scene.hands[s].bodies for s in SIDES])
    obj = np.asarray([scene.obj_bodies["bottom"], scene.obj_bodies["top"]])
    ev_x, ev_q = arr["xpos"][world], arr["xquat"][world]

    def errors(xpos, xquat):
        dq = quat_mul(xquat[:, obj] * np.array([1, -1, -1, -1.0]), ev_q[:, obj])
        return {"hand_body_pos_max_err_m": float(np.linalg.norm(xpos[:, bodies] - ev_x[:, bodies], axis=-1).max()),
                "hand_body_pos_mean_err_m": float(np.linalg.norm(xpos[:, bodies] - ev_x[:, bodies], axis=-1).mean()),
                "object_pos_max_err_m": float(np.linalg.norm(xpos[:, obj] - ev_x[:, obj], axis=-1).max()),
                "object_rot_max_err_deg": float(np.degrees(_rot_angle(dq)).max())}

    import warp as wp

    env = eval_env(scene, clip, ref, 1, "cpu", mode, preset, tc.seed, env=st.env)
    q0 = env.sim.torch_view("qpos")[0].cpu().numpy().astype(np.float64)
    v0 = env.sim.torch_view("qvel")[0].cpu().numpy().astype(np.float64)
    if mode != "imitator":
        # the evaluation's start state, then its simulator driven by the exported targets alone (the
        # assistance is exactly zero, so the environment adds nothing to the physics)
        cv, xp, xq = env.sim.torch_view("ctrl"), env.sim.torch_view("xpos"), env.sim.torch_view("xquat")
        hx, hq = [], []
        with wp.ScopedDevice(env.device):
            for k in range(1, n + 1):
                cv[0] = torch.as_tensor(ctrl[k], dtype=cv.dtype)
                env.sim.step()
                env.sim.kinematics()  # the positions of the state reached, as the environment records them
                hx.append(xp[0].cpu().numpy().copy())
                hq.append(xq[0].cpu().numpy().copy())
        out["batchsim"] = {"ctrl_max_abs_err": float(np.abs(ctrl[1:].astype(np.float32) - arr["ctrl"][world]).max()),
                           **errors(np.asarray(hx), np.asarray(hq))}
        env = eval_env(scene, clip, ref, 1, "cpu", mode, preset, tc.seed, env=st.env)
    # through the environment's action interface: the targets become the actions that produce them
    # (float32: one-ulp differences in ctrl, which contacts can amplify)
    sw, sr = env.config.wrist_scale
    scale = np.array([sw] * 3 + [sr] * 3)
    acts = []
    for k in range(1, n + 1):
        a = []
        for s, side in enumerate(SIDES):
            h = scene.hands[side]
            a.append((ctrl[k, h.wrist_act] - env.r_wrist_q[min(k, env.T - 1), s].cpu().numpy()) / scale)
            if env.config.finger_action == "residual":  # CHORD's control: fingers relative to the reference
                ref_next = env.r_ctrl[min(k, env.T - 1)].cpu().numpy()[h.finger_act]
                a.append((ctrl[k, h.finger_act] - ref_next) / env.config.finger_scale)
            else:
                lo, hi = env.finger_lo[s].cpu().numpy(), env.finger_hi[s].cpu().numpy()
                a.append(2 * (ctrl[k, h.finger_act] - lo) / (hi - lo) - 1)
        acts.append(np.concatenate(a))
    acts = torch.as_tensor(np.asarray(acts), dtype=torch.float32)
    step = iter(range(n))
    sim = rollout(env, lambda obs: acts[next(step)][None], n, record_field=False)
    out["foldenv_actions"] = {"ctrl_max_abs_err": float(np.abs(sim["ctrl"][0] - arr["ctrl"][world]).max()),
                              **errors(sim["xpos"][0], sim["xquat"][0])}
    if mode != "imitator" and c_mujoco:
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:], d.ctrl[:] = q0, v0, ref.ctrl[0]
        mujoco.mj_forward(m, d)
        hx, hq = [], []
        for k in range(1, n + 1):
            d.ctrl[:] = ctrl[k]
            for _ in range(env.substeps):
                mujoco.mj_step(m, d)
            mujoco.mj_kinematics(m, d)
            hx.append(d.xpos.copy())
            hq.append(d.xquat.copy())
        out["c_mujoco"] = errors(np.asarray(hx), np.asarray(hq))
    return out
