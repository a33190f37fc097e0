"""The VOC alone (hands parked) tracks every built-in object's synthetic clip (issue 14)."""

import numpy as np
import pytest
import torch

from fold_warp.assets.objects import OBJECTS
from fold_warp.sim.voc import ObjectMassTable, VOCConfig, VOCCurriculum


def _parked_env(obj, synth_root, nworld=4, steps=60):
    from fold_warp.data.clips import load_clip
    from fold_warp.env import EnvConfig, FoldEnv
    from fold_warp.retarget import RetargetConfig, retarget
    from fold_warp.sim.scene import build_scene

    clip = load_clip(f"{obj}-30-130-s01-use_01", synth_root)
    scene = build_scene("xhand", obj, n_anchors=16)
    # the hands are parked, so any reference does: a quick one (no mounting fit, contact rows or repair)
    ref = retarget(scene, clip, RetargetConfig(iters_first=10, iters=2, mount_fit_rounds=0, collision_weight=None,
                                               repair_iters=0))
    # the hands collide: hands_away parks them above everything the object reaches (the notebook's lid
    # swept their home pose at 2.6 rad before)
    cur = VOCCurriculum(clip.demo.T, VOCConfig())  # the default (starting) gains, kp 80 / kv 5
    env = FoldEnv(scene, clip, ref, nworld, "cpu", EnvConfig(mode="baseline", hands_away=True, field=False,
                                                             early_termination=False, random_start=True), cur)
    return env


@pytest.mark.parametrize("obj", sorted(OBJECTS))
def test_voc_alone_tracks_every_object(obj, synth_root):
    env = _parked_env(obj, synth_root)
    worst = {"pos": 0.0, "rot": 0.0, "joint": 0.0}
    touch = 0.0
    for _ in range(60):
        _, _, done, info = env.step(env.reference_action())
        touch = max(touch, float(np.abs(env.cstats["pair_force"].numpy()).max()))  # hand-part contact force
        worst["pos"] = max(worst["pos"], info["pos_err"].max().item())
        worst["rot"] = max(worst["rot"], info["rot_err_deg"].max().item())
        worst["joint"] = max(worst["joint"], info["joint_err_deg"].max().item())
    assert worst["pos"] < 0.01 and worst["rot"] < 5.0 and worst["joint"] < 5.0, (obj, worst)
    assert env.sim.health()["nan_worlds"] == 0
    assert touch == 0.0, (obj, touch)  # the parked hands never touch the object


def test_mass_table_matches_mujoco():
    """The tabulated mass matrix at an orientation and hinge angle is MuJoCo's, and the whole
    object's inertia about its centre of mass is positive definite (the mixer's old parallel-axis
    shift with the whole mass to the bottom body's centre of mass was negative about x)."""
    import mujoco

    from fold_warp.sim.scene import build_scene

    scene = build_scene("xhand", "mixer", n_anchors=8)
    m = scene.model
    tab = ObjectMassTable(m, scene.obj_bodies["bottom"], scene.obj_hinge_qpos)
    d = mujoco.MjData(m)
    q = np.array([0.8, 0.2, -0.4, 0.3])
    q /= np.linalg.norm(q)
    a = 0.63
    d.qpos[scene.obj_root_qpos:scene.obj_root_qpos + 7] = [0.1, -0.2, 0.3, *q]
    d.qpos[scene.obj_hinge_qpos] = a
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    want = M[np.ix_(tab.dofs, tab.dofs)]
    got = tab.mass_matrix(torch.tensor(q[None], dtype=torch.float32), torch.tensor([a]))[0].numpy()
    np.testing.assert_allclose(got, want, atol=2e-4 * np.abs(want).max())
    _, inertia = tab(torch.tensor([a]))
    assert np.linalg.eigvalsh(inertia[0].numpy()).min() > 1e-5
    # gravity compensation = MuJoCo's bias force at rest
    g = tab.gravity(torch.tensor(q[None], dtype=torch.float32), torch.tensor([a]))[0].numpy()
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(g, d.qfrc_bias[tab.dofs], atol=1e-3 * np.abs(g).max())


@pytest.mark.parametrize("obj", ["mixer", "notebook"])
def test_velocity_forces_are_mujocos_bias_without_gravity(obj):
    """The VOC's velocity-product feed-forward (the object turning with its centre of mass away from
    the root's origin: without it the real ketchup lagged 1.4 cm at kp 80) is MuJoCo's qfrc_bias
    minus gravity on the root's six DoF at zero hinge speed, at a random orientation, hinge angle and
    angular velocity."""
    import mujoco

    from fold_warp.sim.scene import build_scene

    scene = build_scene("xhand", obj, n_anchors=8)
    m = scene.model
    tab = ObjectMassTable(m, scene.obj_bodies["bottom"], scene.obj_hinge_qpos)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    a, w = 0.41, rng.normal(size=3) * 4.0
    r0 = scene.obj_root_qpos
    d.qpos[r0:r0 + 7] = [0.1, -0.2, 0.3, *q]
    d.qpos[scene.obj_hinge_qpos] = a
    dof = tab.dofs[0]
    d.qvel[dof:dof + 3] = rng.normal(size=3)  # the translation's speed adds nothing
    d.qvel[dof + 3:dof + 6] = w
    mujoco.mj_forward(m, d)
    bias = d.qfrc_bias[tab.dofs].copy()
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    want = (bias - d.qfrc_bias[tab.dofs])[:6]
    got = tab.velocity_forces(torch.tensor(q[None], dtype=torch.float32), torch.tensor([a]),
                              torch.tensor(w[None], dtype=torch.float32))[0].numpy()
    assert np.abs(want).max() > 1e-3  # the case has velocity products to feed forward
    np.testing.assert_allclose(got[:6], want, atol=2e-3 * np.abs(want).max())
    assert got[6] == 0.0


def test_parked_home_clears_the_object_sweep(synth_root):
    """parked_home raises only the wrists' z slides, by just enough that every hand geom's bounding
    sphere sits PARK_CLEARANCE above the object's reach (root height + object_radius) over the clip;
    object_radius bounds every object geom's bounding sphere at any hinge angle."""
    import mujoco

    from fold_warp.data.clips import load_clip
    from fold_warp.env.tables import PARK_CLEARANCE, object_radius, parked_home
    from fold_warp.sim.scene import build_scene

    clip = load_clip("notebook-30-330-s02-use_01", synth_root)
    scene = build_scene("xhand", "notebook", n_anchors=8)
    m, root = scene.model, scene.obj_bodies["bottom"]
    q = parked_home(scene, clip)
    changed = np.flatnonzero(q != scene.home_qpos)
    assert set(changed) <= {int(scene.hands[s].wrist_qpos[2]) for s in ("left", "right")}
    d = mujoco.MjData(m)
    R = object_radius(m, root)
    for alpha in np.linspace(*m.jnt_range[m.jnt_qposadr.tolist().index(scene.obj_hinge_qpos)], 7):
        d.qpos[:] = scene.home_qpos
        d.qpos[scene.obj_hinge_qpos] = alpha
        mujoco.mj_kinematics(m, d)
        og = [g for g in range(m.ngeom) if m.geom_bodyid[g] in scene.obj_bodies.values()]
        reach = max(np.linalg.norm(d.geom_xpos[g] - d.xpos[root]) + m.geom_rbound[g] for g in og)
        assert reach <= R + 1e-9
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    top = clip.object_pos[:, 2].max() + R
    for s in ("left", "right"):
        low = min(d.geom_xpos[g, 2] - m.geom_rbound[g] for g in scene.hands[s].geoms)
        if int(scene.hands[s].wrist_qpos[2]) in changed:  # raised by just enough
            assert low == pytest.approx(top + PARK_CLEARANCE, abs=1e-9)
        else:  # already clear at the home pose
            assert low >= top + PARK_CLEARANCE


@pytest.mark.parametrize("substeps", [2, 6])
def test_voc_keeps_a_fast_object_on_the_reference(substeps):
    """A 7-DoF object (random coupled mass matrix, no other forces) under the VOC alone, integrated as
    MuJoCo does (semi-implicit Euler: velocity, then pose; the body-frame angular velocity turns the
    quaternion) over `substeps` physics steps per control step, follows a reference that turns at
    11 rad/s (the real ketchup bottle's fastest), translates at 0.5 m/s with a sudden turn and opens
    the hinge at 3 rad/s. The PD used to take its pose error from where the object is, not where it
    coasts to, and ran the object up to one control step ahead at any constant speed (11 deg a step
    here at 60 Hz, the real ketchup's 10.9 deg). Now the error is at most what the integrator leaves
    where the speed changes at once, and the PD closes it."""
    from scipy.spatial.transform import Rotation

    from fold_warp.env.tables import reference_gacc
    from fold_warp.sim.voc import semi_implicit_share, voc_generalized

    rng = np.random.default_rng(5)
    A = rng.normal(size=(7, 7))
    M = A @ A.T * 0.02 + np.diag([0.3, 0.3, 0.3, 2e-3, 3e-3, 1e-3, 1e-3])  # kg, kg m^2
    h, T = 1.0 / 120.0, 90
    dt = h * substeps
    t = np.maximum(np.arange(T) - 5, 0) * dt  # at rest for five steps, then moving at once
    pos = np.stack([0.5 * t, np.where(t < 0.5, 0.0, 0.8 * (t - 0.5)), 0.9 + 0.0 * t], 1)
    rot = Rotation.from_rotvec(np.outer(np.minimum(t, 0.6) * 11.0, [0.0, 0.6, 0.8]))  # stops at once at 0.6 s
    quat = rot.as_quat()[:, [3, 0, 1, 2]]
    alpha = 0.2 + 3.0 * np.minimum(t, 0.4)
    f64 = lambda x: torch.tensor(np.asarray(x), dtype=torch.float64)  # noqa: E731
    linvel, alpha_vel = np.zeros((T, 3)), np.zeros(T)
    angvel = np.zeros((T, 3))
    linvel[:-1], alpha_vel[:-1] = np.diff(pos, axis=0) / dt, np.diff(alpha) / dt  # forward differences
    angvel[:-1] = (rot[1:] * rot[:-1].inv()).as_rotvec() / dt  # world frame
    gacc = reference_gacc(f64(quat), f64(linvel), f64(angvel), f64(alpha_vel), dt).numpy()
    x, q, a_ = pos[0].copy(), Rotation.from_quat(rot[0].as_quat()), alpha[0]
    v = np.zeros(7)  # linear (world), angular (body), hinge: starts at rest, as the clip does
    err = []
    kp, kv, fr = f64([80.0]), f64([5.0]), f64([1e6])
    for k in range(T - 1):
        tn, tv = k + 1, k
        qw = q.as_quat()[[3, 0, 1, 2]]
        f = voc_generalized(f64(x[None]), f64(qw[None]), f64(v[None, :3]), f64(v[None, 3:6]), f64([a_]),
                            f64([v[6]]), f64(pos[tn][None]), f64(quat[tn][None]), f64(linvel[tv][None]),
                            f64(angvel[tv][None]), f64([alpha[tn]]), f64([alpha_vel[tv]]), kp, kv, fr,
                            f64(M[None]), dt, None, f64(gacc[tv][None]), substeps)[0].numpy()
        acc = np.linalg.solve(M, f)
        for _ in range(substeps):
            v = v + h * acc
            x = x + h * v[:3]
            q = q * Rotation.from_rotvec(h * v[3:6])  # body frame
            a_ = a_ + h * v[6]
        err.append((np.linalg.norm(x - pos[tn]), np.degrees((rot[tn] * q.inv()).magnitude()),
                    np.degrees(abs(a_ - alpha[tn]))))
    err = np.array(err)
    # where the reference's speed changes at once, semi-implicit Euler under the step's constant force
    # lands (1 - s) dt dv short of the pose, s = semi_implicit_share (the PD then closes it)
    short = (1 - semi_implicit_share(substeps)) * dt
    dv = [np.abs(np.diff(linvel[:-1], axis=0)).sum(1).max(), np.degrees(np.linalg.norm(np.diff(angvel[:-1], axis=0), axis=1).max()),
          np.degrees(np.abs(np.diff(alpha_vel[:-1])).max())]
    bound = short * np.array(dv)
    assert (err.max(0) <= bound).all(), (err.max(0), bound)  # a step's lead at 11 rad/s: 11 deg (60 Hz)
    assert (err[-1] < 0.05 * bound).all(), (err[-1], bound)  # and closed once the speed is constant


_REAL = __import__("pathlib").Path(__file__).resolve().parents[1] / ".." / "shared" / "realdata" / "dexmachina" / "arctic"


@pytest.mark.skipif(not (_REAL / "processed").is_dir(), reason="../shared/realdata is absent")
@pytest.mark.parametrize("task", ["ketchup-30-130-s01-use_01", "notebook-30-330-s01-use_01"])
def test_voc_alone_tracks_the_real_clips(task, tmp_path):
    """The whole real clip, hands parked, default gains: within 1 cm / 5 deg / 5 deg at every step
    (ketchup was 2.10 cm / 10.9 deg / 4.1 deg, notebook 1.74 / 6.9 / 7.5: the PD ran the object a
    step ahead; now about 0.3-0.4 cm / 1.6 / 1.0)."""
    from fold_warp.env import EnvConfig, FoldEnv
    from fold_warp.retarget import cached_retarget
    from fold_warp.sim.scene import load_task_scene

    clip, scene = load_task_scene(task, _REAL, "dexmachina", "xhand")
    ref = cached_retarget(scene, clip, tmp_path)
    env = FoldEnv(scene, clip, ref, 1, "cpu", EnvConfig(mode="baseline", hands_away=True, field=False,
                                                        early_termination=False, random_start=False),
                  VOCCurriculum(clip.demo.T, VOCConfig()))
    env.reset()
    worst = np.zeros(3)
    for _ in range(clip.n_steps - 2):
        _, _, _, info = env.step(env.reference_action())
        worst = np.maximum(worst, [info["pos_err"].max().item(), info["rot_err_deg"].max().item(),
                                   info["joint_err_deg"].max().item()])
    assert worst[0] < 0.01 and worst[1] < 5.0 and worst[2] < 5.0, (task, worst)
