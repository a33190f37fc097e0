"""Virtual object controller (VOC) and its curriculum (DexMachina's schedule, paper App. VOC).

The VOC is a PD controller on the object's 7 DoF (free root + hinge) towards the reference state at
t+1, applied as generalized forces (``qfrc_applied``, ``voc_generalized``: one stable PD with the
object's coupled 7 x 7 mass matrix, ``ObjectMassTable``, for the state at the end of the control
step, with the reference's acceleration; the object's weight, damping and velocity-product forces
cancelled; all with the assistance level kp / kp0), with per-world gains drawn between a lower
and an upper bound at every reset and every component clamped to +-force_range. Zero gains give
exactly zero force.

`VOCConfig.controller` picks how the assistance falls with the level (issue 25): ``stable_pd``
(the above: the gains themselves scaled, so the force stays nearly gain-independent wherever the
inertia is small against the stable PD's c, the lid: little changes until the last decays, and the
forced zero is a cliff: the box's lid 0.8 / 3.8 / 8.5 / 35 deg off at levels 0.3 / 0.1 / 0.01 / 0),
``scaled`` (the stable PD at the full gains, its force times the level: every part's assistance
falls linearly, the lid 2.8 / 17.6 / 34.7 / 34.8 deg; the same as ``stable_pd`` at level 1) or
``dexmachina`` (DexMachina's plain PD as Genesis applies it, `voc_pd`: kp e + kv de, clamped, no
feed-forward and no mass matrix; diverges here down to level 0.05). Allegro + the synthetic box,
hands parked, the level fixed over the clip: `fold_warp.env.check.voc_level_table`.

The curriculum is a small state machine, advanced once per training epoch with the means of the
last 30 finished episodes:

- nothing happens before `wait_epochs` (100);
- a *decay* (upper kp, kv x 0.9; lower = 0.8 x upper) needs task >= 0.6, contact, imitation and
  joint-reference rewards >= 0.01, mean episode length >= T - 2, and >= `min_spacing` (40) epochs
  since the last decay;
- a *dial-back* (undo the last decay) happens when the mean episode length, in steps run, has
  stayed below `rollback_len` (80) for more than `rollback_epochs` (500) epochs, at most once per
  that interval (the decay's length test reads the clip step each episode reached, so a random-start
  episode that runs to the clip's end is complete; the dial-back read the same and, with random
  starts, never fired: an episode that starts at step 300 and fails at once "reached" 301);
- the VOC becomes exactly zero when kp drops below `zero_kp` (0.05), and is forced to zero at
  `forced_zero_epoch` (4000 for clips of at most 200 frames, 9000 for longer ones).

Its state is a plain dict (``state_dict`` / ``load_state_dict``) saved in checkpoints.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np

CONTROLLERS = ("stable_pd", "scaled", "dexmachina")


@dataclass
class VOCConfig:
    controller: str = "scaled"  # one of CONTROLLERS (see the module docstring)
    kp: float = 80.0
    kv: float = 5.0
    force_range: float = 50.0
    decay: float = 0.9
    lower_ratio: float = 0.8
    wait_epochs: int = 100
    window: int = 30
    min_spacing: int = 40
    thresholds: dict = field(default_factory=lambda: {"task": 0.6, "contact": 0.01, "imitation": 0.01,
                                                       "joint_ref": 0.01})
    rollback_len: float = 80.0
    rollback_epochs: int = 500
    zero_kp: float = 0.05

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ValueError(f"VOCConfig.controller must be one of {', '.join(CONTROLLERS)}, not {self.controller!r}")


def forced_zero_epoch(clip_frames: int) -> int:
    """The paper's forced zero-assistance epoch: 4000 for clips of <= 200 frames, else 9000."""
    return 4000 if clip_frames <= 200 else 9000


def max_epochs(clip_frames: int) -> int:
    return 5000 if clip_frames <= 200 else 10000


class VOCCurriculum:
    """Gain bounds and the decay schedule (host side; one update per epoch)."""

    def __init__(self, clip_frames: int, config: VOCConfig | None = None, enabled: bool = True,
                 episode_steps: int | None = None):
        """`clip_frames`: the clip's length in source frames (the paper's 200-frame budget groups);
        `episode_steps`: its length in control steps (60 Hz), the unit of the episode-length tests
        (default `clip_frames`). Episode lengths fed to `add_episodes` are the clip step each
        episode reached, so random-start episodes that run to the clip's end count as complete."""
        config = VOCConfig() if config is None else config
        self.config = config
        self.clip_frames = int(clip_frames)
        self.episode_steps = int(episode_steps) if episode_steps is not None else self.clip_frames
        self.forced_zero = forced_zero_epoch(clip_frames)
        c = config
        self.kp_hi, self.kv_hi = (c.kp, c.kv) if enabled else (0.0, 0.0)
        self.kp_lo, self.kv_lo = self.kp_hi, self.kv_hi
        self.force_range = c.force_range if enabled else 0.0
        self.zero = not enabled
        self.enabled_at_start = bool(enabled)
        self.last_decay = -10 ** 9
        self.last_rollback = -10 ** 9
        self.short_since = None
        self.history = []  # (epoch, event, kp_hi)
        self.stats = {k: deque(maxlen=c.window) for k in ("task", "contact", "imitation", "joint_ref", "length", "steps")}
        self._prev = []  # gain bounds before each decay, for dial-backs

    @property
    def gains(self) -> dict:
        return {"kp": (self.kp_lo, self.kp_hi), "kv": (self.kv_lo, self.kv_hi), "force_range": self.force_range}

    def add_episodes(self, **values) -> None:
        """Append finished episodes' mean rewards (task, contact, imitation, joint_ref), `length` (the
        clip step each reached: the decay's test) and `steps` (the steps each ran: the dial-back's;
        default `length`)."""
        if "steps" not in values and "length" in values:
            values = {**values, "steps": values["length"]}
        n = None
        for k, v in values.items():
            v = np.atleast_1d(np.asarray(v, dtype=float))
            n = len(v) if n is None else n
            self.stats[k].extend(v.tolist())

    def _mean(self, k):
        return float(np.mean(self.stats[k])) if self.stats[k] else 0.0

    def update(self, epoch: int):
        """Advance the schedule at `epoch`; returns the event ('decay', 'rollback', 'zero',
        'forced_zero') or None."""
        c = self.config
        if self.zero:
            return None
        if epoch >= self.forced_zero:
            return self._set_zero(epoch, "forced_zero")
        if epoch < c.wait_epochs or len(self.stats["length"]) < c.window:
            return None
        length = self._mean("length")
        if self._mean("steps") < c.rollback_len:
            self.short_since = epoch if self.short_since is None else self.short_since
            if epoch - self.short_since > c.rollback_epochs and epoch - self.last_rollback > c.rollback_epochs \
                    and self._prev:
                self.kp_lo, self.kp_hi, self.kv_lo, self.kv_hi = self._prev.pop()
                self.last_rollback = epoch
                self.short_since = epoch
                self.history.append((epoch, "rollback", self.kp_hi))
                return "rollback"
        else:
            self.short_since = None
        ok = all(self._mean(k) >= v for k, v in c.thresholds.items())
        if ok and length >= self.episode_steps - 2 and epoch - self.last_decay >= c.min_spacing:
            self._prev.append((self.kp_lo, self.kp_hi, self.kv_lo, self.kv_hi))
            self.kp_hi *= c.decay
            self.kv_hi *= c.decay
            self.kp_lo, self.kv_lo = c.lower_ratio * self.kp_hi, c.lower_ratio * self.kv_hi
            self.last_decay = epoch
            if self.kp_hi < c.zero_kp:
                return self._set_zero(epoch, "zero")
            self.history.append((epoch, "decay", self.kp_hi))
            return "decay"
        return None

    def _set_zero(self, epoch, event):
        self.kp_lo = self.kp_hi = self.kv_lo = self.kv_hi = 0.0
        self.force_range = 0.0
        self.zero = True
        self.history.append((epoch, event, 0.0))
        return event

    def state_dict(self) -> dict:
        return {"config": asdict(self.config), "clip_frames": self.clip_frames, "episode_steps": self.episode_steps,
                "forced_zero": self.forced_zero, "enabled_at_start": self.enabled_at_start, "kp": [self.kp_lo, self.kp_hi],
                "kv": [self.kv_lo, self.kv_hi], "force_range": self.force_range, "zero": self.zero,
                "last_decay": self.last_decay, "last_rollback": self.last_rollback, "short_since": self.short_since,
                "history": list(self.history), "stats": {k: list(v) for k, v in self.stats.items()},
                "prev": [list(p) for p in self._prev]}

    def load_state_dict(self, s: dict) -> None:
        self.config = VOCConfig(**s["config"])
        self.clip_frames = s["clip_frames"]
        self.episode_steps = s.get("episode_steps", self.clip_frames)
        self.enabled_at_start = s.get("enabled_at_start", not s["zero"])
        self.forced_zero = s.get("forced_zero", forced_zero_epoch(self.clip_frames))
        (self.kp_lo, self.kp_hi), (self.kv_lo, self.kv_hi) = s["kp"], s["kv"]
        self.force_range, self.zero = s["force_range"], s["zero"]
        self.last_decay, self.last_rollback, self.short_since = s["last_decay"], s["last_rollback"], s["short_since"]
        self.history = [tuple(h) for h in s["history"]]
        self.stats = {k: deque(v, maxlen=self.config.window) for k, v in s["stats"].items()}
        self.stats.setdefault("steps", deque(self.stats["length"], maxlen=self.config.window))  # an older record
        self._prev = [tuple(p) for p in s["prev"]]


def _quat_to_mat(q):
    import torch

    w, x, y, z = q.unbind(-1)
    return torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1).reshape(q.shape[:-1] + (3, 3))


class ObjectMassTable:
    """The whole object's centre of mass and rotational inertia about it, in the bottom (root) body's
    frame, as functions of the hinge angle (tabulated on the host with MuJoCo's kinematics over the
    hinge range, interpolated in torch).

    The VOC's force and torque act at this point: a two-part object's centre of mass can lie far from
    the root body's own (the mixer's head: 6 cm), so a PD on the root body's centre of mass with the
    whole object's mass is not decoupled, the object's weight there makes a torque, and a
    parallel-axis shift with the whole mass to the root body's centre of mass gives a negative
    (clamped to ~0) inertia: no rotational assistance at all about that axis."""

    def __init__(self, model, bottom: int, hinge_qpos: int, alpha_range=None, n: int = 65, device=None):
        import mujoco
        import torch

        m = model
        lo, hi = (float(m.qpos0[hinge_qpos]) - np.pi, float(m.qpos0[hinge_qpos]) + np.pi)
        j = [i for i in range(m.njnt) if m.jnt_qposadr[i] == hinge_qpos]
        if j and m.jnt_limited[j[0]]:
            lo, hi = float(m.jnt_range[j[0], 0]), float(m.jnt_range[j[0], 1])
        if alpha_range is not None:
            lo, hi = min(lo, float(alpha_range[0])), max(hi, float(alpha_range[1]))
        self.alphas = np.linspace(lo, hi, n)
        sub = [i for i in range(m.nbody) if self._under(m, i, bottom)]
        d = mujoco.MjData(m)
        rj = int(m.body_jntadr[bottom])
        root, rdof = int(m.jnt_qposadr[rj]), int(m.jnt_dofadr[rj])
        hj = j[0]
        hdof = int(m.jnt_dofadr[hj])
        lid = [i for i in sub if self._under(m, i, int(m.jnt_bodyid[hj]))]
        self.dofs = list(range(rdof, rdof + 6)) + [hdof]
        coms, inertias, mass_mats, lid_moments = [], [], [], []
        M = np.zeros((m.nv, m.nv))
        for a in self.alphas:
            d.qpos[:] = m.qpos0
            d.qpos[root:root + 7] = [0, 0, 0, 1, 0, 0, 0]  # the root body at the world origin
            d.qpos[hinge_qpos] = a
            mujoco.mj_forward(m, d)
            mujoco.mj_fullM(m, d, M)
            mass_mats.append(M[np.ix_(self.dofs, self.dofs)].copy())
            self.hinge_axis, self.hinge_anchor = d.xaxis[hj].copy(), d.xanchor[hj].copy()
            lm = m.body_mass[lid]
            lid_moments.append((lm[:, None] * (d.xipos[lid] - self.hinge_anchor)).sum(0))
            mass = m.body_mass[sub]
            c = (mass[:, None] * d.xipos[sub]).sum(0) / mass.sum()
            inertia = np.zeros((3, 3))
            for i in sub:
                R = d.ximat[i].reshape(3, 3)
                r = d.xipos[i] - c
                inertia += R @ np.diag(m.body_inertia[i]) @ R.T + m.body_mass[i] * (r @ r * np.eye(3) - np.outer(r, r))
            coms.append(c)
            inertias.append(inertia)
        self.mass = float(m.body_mass[sub].sum())
        dev = torch.device("cpu") if device is None else device
        self.t_alpha = torch.as_tensor(self.alphas, dtype=torch.float32, device=dev)
        self.t_com = torch.as_tensor(np.array(coms), dtype=torch.float32, device=dev)
        self.t_inertia = torch.as_tensor(np.array(inertias), dtype=torch.float32, device=dev)
        self.coms, self.inertias = np.array(coms), np.array(inertias)
        self.t_mass_matrix = torch.as_tensor(np.array(mass_mats), dtype=torch.float32, device=dev)
        self.t_lid_moment = torch.as_tensor(np.array(lid_moments), dtype=torch.float32, device=dev)
        self.t_hinge_axis = torch.as_tensor(self.hinge_axis, dtype=torch.float32, device=dev)

    @staticmethod
    def _under(m, i, root):
        while i > 0:
            if i == root:
                return True
            i = int(m.body_parentid[i])
        return False

    def lookup(self, alpha):
        """The interpolation of every table at hinge angles `alpha` (W,): (lower index, weight), to
        pass as `lookup` to the methods below when several are evaluated at the same angles (the VOC:
        one lookup instead of five)."""
        import torch

        a = self.t_alpha
        x = torch.clamp(alpha, a[0], a[-1])
        i = torch.clamp(torch.searchsorted(a, x.contiguous()) - 1, 0, len(a) - 2)
        return i, ((x - a[i]) / (a[i + 1] - a[i])).clamp(0.0, 1.0)

    def _lerp(self, table, alpha, lookup=None):
        i, u = self.lookup(alpha) if lookup is None else lookup
        u = u.reshape((-1,) + (1,) * (table.ndim - 1))
        return table[i] + u * (table[i + 1] - table[i])

    def __call__(self, alpha):
        """(W,) hinge angles -> centre of mass (W, 3) and inertia (W, 3, 3), root body frame."""
        lk = self.lookup(alpha)
        return self._lerp(self.t_com, alpha, lk), self._lerp(self.t_inertia, alpha, lk)

    def mass_matrix(self, quat, alpha, lookup=None):
        """(W, 7, 7) MuJoCo's mass matrix of the object's own DoF (free root: world-frame translation,
        body-frame rotation; hinge) at orientation `quat` (W, 4) and hinge angle `alpha` (W,)."""
        import torch

        M0 = self._lerp(self.t_mass_matrix, alpha, lookup)
        T = torch.eye(7, dtype=M0.dtype, device=M0.device).repeat(len(alpha), 1, 1)
        T[:, :3, :3] = _quat_to_mat(quat)
        return T @ M0 @ T.transpose(1, 2)

    def gravity(self, quat, alpha, g: float = 9.81, lookup=None):
        """(W, 7) the generalized force that holds the object's weight (the negated gravity force)."""
        import torch

        from fold_warp.sim.rewards import quat_apply, quat_apply_inv

        W = len(alpha)
        up = torch.zeros(W, 3, dtype=torch.float32, device=alpha.device)
        up[:, 2].fill_(g)  # (`up[:, 2] = g` makes a host tensor of g first)
        com_w = quat_apply(quat, self._lerp(self.t_com, alpha, lookup))
        up_b = quat_apply_inv(quat, up)
        out = torch.zeros(W, 7, dtype=torch.float32, device=alpha.device)
        out[:, :3] = self.mass * up
        out[:, 3:6] = self.mass * quat_apply_inv(quat, torch.cross(com_w, up, dim=-1))
        lid = torch.cross(self._lerp(self.t_lid_moment, alpha, lookup), up_b, dim=-1)
        out[:, 6] = (lid * self.t_hinge_axis).sum(-1)
        return out

    def velocity_forces(self, quat, alpha, angvel_b, lookup=None):
        """(W, 7) the velocity-product (centrifugal and gyroscopic) generalized forces of the object
        turning at body-frame angular velocity `angvel_b` (W, 3), taken as one rigid body at its hinge
        angle: m R (w x (w x c)) on the root's world translation (c: the centre of mass in the root
        frame, away from the root's origin on the real objects) and w x (I_O w) on its body-frame
        rotation (I_O: the inertia about the root's origin, the rotation block of the tabulated mass
        matrix); MuJoCo's qfrc_bias minus gravity at zero hinge speed. The hinge row is left at zero
        (the lid's own reaction is not fed forward)."""
        import torch

        c = self._lerp(self.t_com, alpha, lookup)
        i_o = self._lerp(self.t_mass_matrix, alpha, lookup)[:, 3:6, 3:6]
        w = angvel_b
        out = torch.zeros(len(alpha), 7, dtype=c.dtype, device=c.device)
        centripetal = torch.cross(w, torch.cross(w, c, dim=-1), dim=-1)
        out[:, :3] = self.mass * (_quat_to_mat(quat) @ centripetal.unsqueeze(-1)).squeeze(-1)
        out[:, 3:6] = torch.cross(w, (i_o @ w.unsqueeze(-1)).squeeze(-1), dim=-1)
        return out


def semi_implicit_share(substeps: int) -> float:
    """The share of dt^2 a by which `substeps` semi-implicit Euler steps (velocity first, then the
    pose with the new velocity) under a constant acceleration a move the pose over dt:
    x(dt) = x + dt v + (n + 1) / (2 n) dt^2 a (1 for one step, 3/4 for the 60 Hz control step's two)."""
    n = int(substeps)
    return (n + 1) / (2.0 * n)


def _errors(pos, quat, linvel, angvel_b, alpha, alpha_vel, tpos, tquat, tlinvel, tangvel, talpha, talpha_vel):
    """The object's velocity (W, 7), pose error (target minus pose) and velocity error (target minus
    velocity) on its seven DoF, as `voc_generalized` takes them (root position world, rotation in the
    body frame, hinge)."""
    import torch

    from fold_warp.sim.rewards import quat_apply_inv, quat_err_rotvec

    vel = torch.cat([linvel, angvel_b, alpha_vel[:, None]], 1)
    e = torch.cat([tpos - pos, quat_apply_inv(quat, quat_err_rotvec(tquat, quat)), (talpha - alpha)[:, None]], 1)
    ev = torch.cat([tlinvel, quat_apply_inv(quat, tangvel), talpha_vel[:, None]], 1) - vel
    return vel, e, ev


def voc_pd(pos, quat, linvel, angvel_b, alpha, alpha_vel, tpos, tquat, tlinvel, tangvel, talpha, talpha_vel, kp, kv,
           force_range):
    """DexMachina's VOC as Genesis applies it (VOCConfig.controller ``dexmachina``): a plain PD on the
    seven DoF, f = kp e + kv de (W, 7), e the target pose minus the pose and de the target velocity
    minus the velocity (`voc_generalized`'s conventions, without its coasting), every component
    clamped to +-force_range; no mass matrix, no feed-forward. The force falls with the gains on
    every part, but held over the control step as an explicit PD it diverges wherever kv dt is
    large against the inertia: the box's lid, kv dt / I = 5 / 60 / 0.0027 = 31 at the full gains
    (allegro + the synthetic box, hands parked: NaN at levels 1 down to 0.05, stable only from 0.03,
    where the object already lies on the table). Zero gains give exactly zero."""
    import torch

    _, e, ev = _errors(pos, quat, linvel, angvel_b, alpha, alpha_vel, tpos, tquat, tlinvel, tangvel, talpha,
                       talpha_vel)
    f = kp[:, None] * e + kv[:, None] * ev
    r = force_range[:, None]
    return torch.maximum(torch.minimum(f, r), -r)


def voc_generalized(pos, quat, linvel, angvel_b, alpha, alpha_vel, tpos, tquat, tlinvel, tangvel, talpha,
                    talpha_vel, kp, kv, force_range, mass_matrix, dt: float, feedforward=None, accel=None,
                    substeps: int = 1):
    """The VOC as generalized forces (W, 7) on the object's own DoF (free root: world force at the
    root body's origin, body-frame torque; hinge torque), in MuJoCo's qfrc order.

    Stable PD (Tan et al. 2011) on all seven DoF together with the object's coupled mass matrix
    M (W, 7, 7), for the state at the end of the control step `dt` over which the force is held:
    the step's acceleration a solves (M + c I) a = M accel + kp e + kv ev, with e the target pose
    minus the pose the object would coast to (pose + dt v), ev the target velocity minus the
    velocity, c = (kp s dt + kv) dt and s = semi_implicit_share(substeps) (how much of dt^2 a the
    integrator turns into pose); f = M a + `feedforward` (W, 7, the forces that cancel the object's
    own: weight, damping, velocity products), every component clamped to +-force_range.

    On the reference (the object at step t's pose with the velocity it arrived with, the target
    t+1's pose and the velocity of the step t -> t+1, `accel` the reference's acceleration over it)
    the PD's errors are those the acceleration itself closes, and a = accel (one substep; with more,
    a little over it, which closes the pose the integrator's earlier velocity update leaves short).
    The PD used to take the pose error from where the object is, not where it coasts to: at a
    constant speed v it then pushed until the object ran one control step ahead (the real ketchup
    turning at 11 rad/s: 10.9 deg off; now 1.6). With separate per-part PDs, each near dead-beat at
    these gains, the lid's reaction on the base and the base's on the lid were fed back twice: the
    hinge oscillated at the control rate and diverged on the mixer. Errors: root position (world),
    Log(q* q^-1) and angular velocity in the body frame (the object's `angvel_b` in its body frame,
    as MuJoCo's free joint holds it; the target's `tangvel` in the world frame), hinge.
    Zero gains, `accel` and `feedforward` give exactly zero."""
    import torch

    vel, e, ev = _errors(pos, quat, linvel, angvel_b, alpha, alpha_vel, tpos, tquat, tlinvel, tangvel, talpha,
                         talpha_vel)
    e = e - dt * vel
    M = mass_matrix
    k = kp[:, None] * e + kv[:, None] * ev
    if accel is not None:
        k = k + (M @ accel.unsqueeze(-1)).squeeze(-1)
    c = ((kp * semi_implicit_share(substeps) * dt + kv) * dt).reshape(-1, 1, 1)
    eye = torch.eye(M.shape[-1], dtype=M.dtype, device=M.device)
    # solve_ex: no error check, so no host synchronisation on a GPU (M + c I is positive definite)
    f = (M @ torch.linalg.solve_ex(M + c * eye, k.unsqueeze(-1))[0]).squeeze(-1)
    if feedforward is not None:
        f = f + feedforward
    r = force_range[:, None]
    return torch.maximum(torch.minimum(f, r), -r)


