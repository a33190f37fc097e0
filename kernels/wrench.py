"""Corrective wrench (paper eqs. 2-4) and field resultants; both differentiable with Warp's tape.

corrective_wrench, per world, world-frame state (p, q, v, omega) and target (p*, q*, v*, omega*):

    F   = kp (p* - p) + kd (v* - v)
    tau = kR Log(R* R^T) + kw (omega* - omega)
    w~  = [R^T F; R^T tau]                     (object frame)
    w   = clip(w~ / scale, -limit, limit) * scale   (scale = force scale x3, torque scale x3)

Quaternions are w, x, y, z. resultants: total force and torque about the object-frame origin of a
field, and the 7-d generalized force (root wrench + the hinge torque about the hinge axis
[0, 0, -1] through the origin, from the top part's anchors).
"""

from __future__ import annotations

import warp as wp

from fold_warp.kernels.types import HINGE_AXIS, vec6, vec7

_HINGE = wp.constant(wp.vec3(*HINGE_AXIS))


@wp.func
def quat_wxyz(q: wp.vec4) -> wp.quat:
    return wp.quat(q[1], q[2], q[3], q[0])


@wp.func
def rotvec_of(q: wp.quat) -> wp.vec3:
    """Log map of a unit quaternion (shortest rotation), smooth through zero."""
    v = wp.vec3(q[0], q[1], q[2])
    s = q[3]
    if s < 0.0:
        v = -v
        s = -s
    n = wp.length(v)
    if n < 1e-7:
        return v * (2.0 / s)
    return v * (2.0 * wp.atan2(n, s) / n)


@wp.kernel
def _corrective_wrench(
    pos: wp.array(dtype=wp.vec3), quat: wp.array(dtype=wp.vec4), linvel: wp.array(dtype=wp.vec3),
    angvel: wp.array(dtype=wp.vec3), tpos: wp.array(dtype=wp.vec3), tquat: wp.array(dtype=wp.vec4),
    tlinvel: wp.array(dtype=wp.vec3), tangvel: wp.array(dtype=wp.vec3),
    kp: float, kd: float, kr: float, kw: float, force_scale: float, torque_scale: float, limit: float,
    raw: wp.array(dtype=vec6), cmd: wp.array(dtype=vec6),
):
    i = wp.tid()
    q = quat_wxyz(quat[i])
    qt = quat_wxyz(tquat[i])
    F = kp * (tpos[i] - pos[i]) + kd * (tlinvel[i] - linvel[i])
    tau = kr * rotvec_of(qt * wp.quat_inverse(q)) + kw * (tangvel[i] - angvel[i])
    Fo = wp.quat_rotate_inv(q, F)
    To = wp.quat_rotate_inv(q, tau)
    r = vec6(Fo[0], Fo[1], Fo[2], To[0], To[1], To[2])
    raw[i] = r
    c = vec6()
    for j in range(3):
        c[j] = wp.clamp(r[j] / force_scale, -limit, limit) * force_scale
        c[j + 3] = wp.clamp(r[j + 3] / torque_scale, -limit, limit) * torque_scale
    cmd[i] = c


def corrective_wrench(pos, quat, linvel, angvel, tpos, tquat, tlinvel, tangvel, raw, cmd, *, kp=200.0, kd=20.0,
                      kr=20.0, kw=2.0, force_scale=25.0, torque_scale=3.0, limit=5.0) -> None:
    """Paper gains by default (Table "online compensatory force-field construction parameters")."""
    wp.launch(_corrective_wrench, dim=pos.shape[0],
              inputs=[pos, quat, linvel, angvel, tpos, tquat, tlinvel, tangvel, float(kp), float(kd), float(kr),
                      float(kw), float(force_scale), float(torque_scale), float(limit)],
              outputs=[raw, cmd], device=pos.device)


@wp.kernel
def _resultants(forces: wp.array2d(dtype=wp.vec3), pos: wp.array2d(dtype=wp.vec3), part: wp.array(dtype=int),
                total: wp.array(dtype=vec6), generalized: wp.array(dtype=vec7)):
    w, a = wp.tid()
    f = forces[w, a]
    t = wp.cross(pos[w, a], f)
    hinge = float(0.0)
    if part[a] == 0:
        hinge = wp.dot(t, _HINGE)  # the torque about the hinge axis
    wp.atomic_add(total, w, vec6(f[0], f[1], f[2], t[0], t[1], t[2]))
    wp.atomic_add(generalized, w, vec7(f[0], f[1], f[2], t[0], t[1], t[2], hinge))


def resultants(forces, pos, part, total, generalized) -> None:
    """total (B,) vec6 and generalized (B,) vec7 (zeroed here, then accumulated per anchor)."""
    total.zero_()
    generalized.zero_()
    wp.launch(_resultants, dim=forces.shape, inputs=[forces, pos, part], outputs=[total, generalized],
              device=forces.device)


@wp.kernel
def _object_state(
    qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float), root_q: int, root_v: int, hinge_q: int,
    step: wp.array(dtype=int), ref_pos: wp.array(dtype=wp.vec3), ref_quat: wp.array(dtype=wp.vec4),
    ref_linvel: wp.array(dtype=wp.vec3), ref_angvel: wp.array(dtype=wp.vec3), ref_alpha: wp.array(dtype=float),
    pos: wp.array(dtype=wp.vec3), quat: wp.array(dtype=wp.vec4), linvel: wp.array(dtype=wp.vec3),
    angvel: wp.array(dtype=wp.vec3), tpos: wp.array(dtype=wp.vec3), tquat: wp.array(dtype=wp.vec4),
    tlinvel: wp.array(dtype=wp.vec3), tangvel: wp.array(dtype=wp.vec3), talpha: wp.array(dtype=float),
):
    """Object root state from MuJoCo's free joint (qvel angular part is in the body frame) and the
    target = the reference at the next step (clamped to the clip's end)."""
    w = wp.tid()
    p = wp.vec3(qpos[w, root_q], qpos[w, root_q + 1], qpos[w, root_q + 2])
    q4 = wp.vec4(qpos[w, root_q + 3], qpos[w, root_q + 4], qpos[w, root_q + 5], qpos[w, root_q + 6])
    q4 = q4 / wp.length(q4)
    pos[w] = p
    quat[w] = q4
    linvel[w] = wp.vec3(qvel[w, root_v], qvel[w, root_v + 1], qvel[w, root_v + 2])
    wl = wp.vec3(qvel[w, root_v + 3], qvel[w, root_v + 4], qvel[w, root_v + 5])
    angvel[w] = wp.quat_rotate(quat_wxyz(q4), wl)
    k = wp.min(step[w] + 1, ref_pos.shape[0] - 1)
    tpos[w] = ref_pos[k]
    tquat[w] = ref_quat[k]
    tlinvel[w] = ref_linvel[k]
    tangvel[w] = ref_angvel[k]
    talpha[w] = ref_alpha[k]


def object_state(qpos, qvel, root_q, root_v, hinge_q, step, ref, out) -> None:
    """`ref`: dict of device arrays pos/quat/linvel/angvel/alpha (T,); `out`: dict of (B,) arrays."""
    wp.launch(_object_state, dim=qpos.shape[0],
              inputs=[qpos, qvel, int(root_q), int(root_v), int(hinge_q), step, ref["pos"], ref["quat"],
                      ref["linvel"], ref["angvel"], ref["alpha"]],
              outputs=[out["pos"], out["quat"], out["linvel"], out["angvel"], out["tpos"], out["tquat"],
                       out["tlinvel"], out["tangvel"], out["talpha"]], device=qpos.device)
