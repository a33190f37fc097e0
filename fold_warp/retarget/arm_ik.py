"""The arm IK of the trajectory export: a user's arm (MJCF) tracking the exported wrist poses.

Damped least squares on the position and orientation of the arm's flange site, on C MuJoCo, joint
ranges enforced by clamping, warm-started along the trajectory (`ArmIK`). `fold_warp.export.trajectory`
uses it for the arm reachability check, the object placement search and the arm joint trajectories;
its errors on the arm's MJCF name the command's options (``--arm-mjcf``, ``--arm-site``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fold_warp.errors import FoldError
from fold_warp.geometry import quat_to_mat

# tolerances and solver settings; `max_offset` and `grid_step` are the placement search's (export)
IK_DEFAULTS = {"pos_tol": 0.005, "rot_tol_deg": 2.0, "iters": 200, "damping": 1e-2, "rot_weight": 0.2,
               "max_offset": 0.5, "grid_step": 0.05}


def joint_unit(model, j: int) -> str:
    """'m' for a slide joint of `model`, else 'rad'."""
    import mujoco

    return "m" if int(model.jnt_type[j]) == mujoco.mjtJoint.mjJNT_SLIDE else "rad"


class ArmIK:
    """A user's arm (MJCF: hinge/slide joints, a site at the flange) whose world frame is the robot
    base frame; damped least squares on position + orientation of the flange site, joint ranges
    enforced by clamping, warm-started along the trajectory."""

    def __init__(self, path, site: str | None = None, **cfg):
        import mujoco

        path = Path(path)
        try:
            self.m = mujoco.MjModel.from_xml_path(str(path))
        except Exception as e:  # noqa: BLE001 - MuJoCo's parse errors
            raise FoldError(f"--arm-mjcf {path}: MuJoCo could not load it ({' '.join(str(e).split())})") from None
        m = self.m
        self.path = path
        bad = [j for j in range(m.njnt) if int(m.jnt_type[j]) not in (mujoco.mjtJoint.mjJNT_HINGE,
                                                                        mujoco.mjtJoint.mjJNT_SLIDE)]
        if bad or m.njnt == 0:
            raise FoldError(f"--arm-mjcf {path}: expected an arm of hinge/slide joints only "
                       f"({'no joints' if m.njnt == 0 else 'it has free/ball joints'})")
        if m.nsite == 0:
            raise FoldError(f"--arm-mjcf {path}: no site; put a site at the flange (where the hand's root body mounts)")
        if site is None:
            names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i) or "" for i in range(m.nsite)]
            pick = [i for i, n in enumerate(names) if n in ("flange", "attachment_site", "tool0", "ee", "end_effector")]
            self.site = pick[0] if pick else m.nsite - 1
        else:
            self.site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
            if self.site < 0:
                raise FoldError(f"--arm-site {site}: no such site in {path}")
        self.site_name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, self.site)
        self.cfg = {**IK_DEFAULTS, **cfg}
        self.d = mujoco.MjData(m)
        self.lo = np.where(m.jnt_limited.astype(bool), m.jnt_range[:, 0], -np.inf)
        self.hi = np.where(m.jnt_limited.astype(bool), m.jnt_range[:, 1], np.inf)
        self.joint_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint_{j}" for j in range(m.njnt)]
        self.units = [joint_unit(m, j) for j in range(m.njnt)]
        self.q0 = np.clip(m.qpos0.copy(), self.lo, self.hi)

    def _fk(self, q):
        import mujoco

        self.d.qpos[:] = q
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comPos(self.m, self.d)
        return self.d.site_xpos[self.site].copy(), self.d.site_xmat[self.site].reshape(3, 3).copy()

    def _err(self, q, p, R):
        sp, sR = self._fk(q)
        ep = p - sp
        from scipy.spatial.transform import Rotation

        er = Rotation.from_matrix(R @ sR.T).as_rotvec()
        return ep, er

    def solve(self, p, R, q, iters: int | None = None):
        """(q, position error m, rotation error rad) for the target site pose p, R from `q`."""
        import mujoco

        c = self.cfg
        iters = c["iters"] if iters is None else iters
        jp, jr = np.zeros((3, self.m.nv)), np.zeros((3, self.m.nv))
        w = c["rot_weight"]
        lam2 = c["damping"] ** 2
        q = np.clip(np.asarray(q, np.float64).copy(), self.lo, self.hi)
        best, since = None, 0
        for _ in range(iters):
            ep, er = self._err(q, p, R)
            pe, re = float(np.linalg.norm(ep)), float(np.linalg.norm(er))
            if best is None or pe + w * re < best[1] + w * best[2] - 1e-7:
                best, since = (q.copy(), pe, re), 0
            else:
                since += 1
                if since >= 15:  # stalled (a limit or out of reach)
                    break
            if pe < 0.1 * c["pos_tol"] and re < np.radians(0.1 * c["rot_tol_deg"]):
                break
            mujoco.mj_jacSite(self.m, self.d, jp, jr, self.site)
            J = np.vstack([jp, w * jr])
            e = np.concatenate([ep, w * er])
            dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
            n = np.linalg.norm(dq)
            if n > 0.5:
                dq *= 0.5 / n
            q = np.clip(q + dq, self.lo, self.hi)
        return best

    def track(self, pos, quat, q_start=None, restarts: int = 8, seed: int = 0):
        """IK along a trajectory (N poses in the base frame): (q (N, nq), pos err (N,), rot err (N,)).
        The first frame is solved from the arm's qpos0 and `restarts` random starts (the best kept);
        later frames warm-start from the previous solution (falling back to restarts when it fails)."""
        rng = np.random.default_rng(seed)
        R = quat_to_mat(quat)
        N = len(pos)
        Q, pe, re = np.zeros((N, self.m.nq)), np.zeros(N), np.zeros(N)
        lo = np.where(np.isfinite(self.lo), self.lo, -np.pi)
        hi = np.where(np.isfinite(self.hi), self.hi, np.pi)
        prev = self.q0 if q_start is None else q_start
        for k in range(N):
            starts = [prev]
            if k == 0:
                starts += [rng.uniform(lo, hi) for _ in range(restarts)]
            best = None
            for s in starts:
                r = self.solve(pos[k], R[k], s)
                if best is None or self._score(r) < self._score(best):
                    best = r
                if self.reached(best[1], best[2]):
                    break
            if not self.reached(best[1], best[2]) and k > 0:  # the warm start got stuck (a limit, a fold)
                for _ in range(2 * restarts):
                    r = self.solve(pos[k], R[k], rng.uniform(lo, hi))
                    if self._score(r) < self._score(best):
                        best = r
                    if self.reached(best[1], best[2]):
                        break
            Q[k], pe[k], re[k] = best
            prev = Q[k]
        return Q, pe, re

    def _score(self, r):
        return r[1] + self.cfg["rot_weight"] * r[2]

    def reached(self, pe, re):
        return (np.asarray(pe) <= self.cfg["pos_tol"]) & (np.asarray(re) <= np.radians(self.cfg["rot_tol_deg"]))
