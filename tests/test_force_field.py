"""The ForceField pipeline on a batched simulator state built from a retargeted synthetic clip."""

import numpy as np
import pytest

from fold_warp.data.clips import load_clip
from fold_warp.field.allocation import objective, violation
from fold_warp.field.force_field import FieldConfig, ForceField
from fold_warp.geometry import quat_to_mat
from fold_warp.retarget import retarget
from fold_warp.sim.batch import BatchSim
from fold_warp.sim.scene import build_scene


@pytest.fixture(scope="module")
def setup(synth_root):
    clip = load_clip("ketchup-30-130-s01-use_01", synth_root)
    scene = build_scene("xhand", "ketchup", n_anchors=128)
    ref = retarget(scene, clip)
    return scene, clip, ref


def _sim_at(scene, clip, ref, steps, obj_offset=None, exact_target=False):
    import mujoco_warp as mjw

    B = len(steps)
    sim = BatchSim(scene.model, B, "cpu")
    k = np.minimum(steps + 1, clip.n_steps - 1) if exact_target else steps
    q = ref.qpos[steps].copy()
    qv = np.zeros((B, scene.model.nv))
    if exact_target:  # object exactly at the target with the target velocity (world -> body angular)
        q[:, scene.obj_root_qpos:scene.obj_root_qpos + 3] = clip.object_pos[k]
        q[:, scene.obj_root_qpos + 3:scene.obj_root_qpos + 7] = clip.object_quat[k]
        R = quat_to_mat(clip.object_quat[k])
        qv[:, scene.obj_root_dof:scene.obj_root_dof + 3] = clip.object_lin_vel[k]
        qv[:, scene.obj_root_dof + 3:scene.obj_root_dof + 6] = np.einsum("bji,bj->bi", R, clip.object_ang_vel[k])
    if obj_offset is not None:
        q[:, scene.obj_root_qpos:scene.obj_root_qpos + 3] += obj_offset
    sim.reset(qpos=q, qvel=qv)
    mjw.kinematics(sim.m, sim.d)
    return sim


def test_field_on_the_reference_state(setup):
    scene, clip, ref = setup
    steps = np.array([10, 60, 120, 180])
    rng = np.random.default_rng(0)
    sim = _sim_at(scene, clip, ref, steps, obj_offset=rng.normal(0, 0.01, (4, 3)))
    ff = ForceField(scene, sim, clip, FieldConfig(contact_threshold=0.015))
    ff.compute(steps, timed=True)
    o = ff.outputs()
    B, N = 4, 128
    assert o["forces"].shape == (B, N, 3) and o["mask"].shape == (B, N)
    np.testing.assert_array_equal(o["mask"], o["distance"] < 0.015)
    assert o["mask"].sum(1).min() > 0  # the retargeted hands touch the bottle
    assert (o["forces"][~o["mask"]] == 0).all()
    assert violation(o["forces"], o["anchor_normal"], o["mask"]).max() < 1e-2
    # the achieved wrench is the resultant of the field; the field fits the (pushable part of) the command
    f = o["forces"].astype(np.float64)
    res = np.concatenate([f.sum(1), np.cross(o["anchor_pos"], f).sum(1)], 1)
    np.testing.assert_allclose(o["wrench_achieved"], res, atol=1e-3)
    assert np.linalg.norm(o["wrench_cmd"], axis=1).min() > 0.5  # 1 cm off: a real command
    assert (objective(f, o["anchor_pos"], o["wrench_cmd"]) <= 0.5 * (o["wrench_cmd"] ** 2).sum(1) + 1e-9).all()
    ms = ff.stage_ms()
    assert set(ms) == set(ForceField.STAGES) | {"total"}
    # ProxSuite through the same pipeline: the same objective
    pf = ForceField(scene, sim, clip, FieldConfig(contact_threshold=0.015, solver="proxsuite"))
    pf.compute(steps)
    p = pf.outputs()
    ow = objective(f, o["anchor_pos"], o["wrench_cmd"])
    op = objective(p["forces"].astype(np.float64), p["anchor_pos"], p["wrench_cmd"])
    assert ((np.abs(ow - op) <= 1e-3 * op) | (np.abs(ow - op) < 1e-5)).all()


def test_no_deviation_no_field(setup):
    """Object exactly at the target, moving with the target velocity: zero wrench, zero field. The
    angular velocity is given to MuJoCo in the body frame, as the free joint stores it."""
    scene, clip, ref = setup
    steps = np.array([20, 90, 150])
    sim = _sim_at(scene, clip, ref, steps, exact_target=True)
    ff = ForceField(scene, sim, clip)
    ff.compute(steps)
    o = ff.outputs()
    np.testing.assert_allclose(o["wrench_raw"], 0.0, atol=2e-3)
    assert np.abs(o["forces"]).max() < 1e-2


def test_dilation_and_current_articulation(setup):
    scene, clip, ref = setup
    steps = np.array([60, 100])
    sim = _sim_at(scene, clip, ref, steps, obj_offset=np.array([[0.0, 0.0, -0.01]] * 2))
    plain = ForceField(scene, sim, clip, FieldConfig(contact_threshold=0.01))
    dil = ForceField(scene, sim, clip, FieldConfig(contact_threshold=0.01, dilation_radius=0.03,
                                                   anchor_articulation="current"))
    plain.compute(steps)
    dil.compute(steps)
    a, b = plain.outputs(), dil.outputs()
    assert (b["mask"] >= a["mask"]).all() and b["mask"].sum() > a["mask"].sum()
    with pytest.raises(Exception, match=r"step indices"):
        plain.compute(np.array([0, 10_000]))


def test_profile_field_cli(synth_root, capsys):
    import json

    from fold_warp.cli import main

    assert main(["profile", "field", "--nworld", "4", "--anchors", "64", "--hand", "xhand", "--task",
                 "ketchup-30-130-s01-use_01", "--root", str(synth_root), "--device", "cpu", "--repeats", "2",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["stages_ms"]) == {"wrench", "contact_map", "qp_inputs", "solve", "resultants", "total"}
    assert res["nworld"] == 4 and res["anchors"] == 64 and res["total_ms"] > 0


def test_warm_started_field_matches_a_cold_one_and_resets(setup):
    """Consecutive control steps with the warm start (the default) give the cold field; reset
    worlds start cold; the stale warm start of another state is harmless."""
    scene, clip, ref = setup
    rng = np.random.default_rng(3)
    off = rng.normal(0, 0.01, (4, 3))
    warm = ForceField(scene, _sim_at(scene, clip, ref, np.array([10, 60, 120, 180]), off), clip,
                      FieldConfig(contact_threshold=0.015))
    assert warm.config.warm_start
    for k, steps in enumerate([np.array([10, 60, 120, 180]), np.array([11, 61, 121, 181]), np.array([40, 62, 122, 182])]):
        sim = _sim_at(scene, clip, ref, steps, off)
        warm.sim.d.qpos.assign(sim.d.qpos)
        warm.sim.d.xpos.assign(sim.d.xpos)
        warm.sim.d.xmat.assign(sim.d.xmat)
        warm.sim.d.geom_xpos.assign(sim.d.geom_xpos)
        warm.sim.d.geom_xmat.assign(sim.d.geom_xmat)
        warm.sim.d.qvel.assign(sim.d.qvel)
        if k == 2:
            warm.reset_worlds(np.array([True, False, False, False]))
        warm.compute(steps)
        cold = ForceField(scene, sim, clip, FieldConfig(contact_threshold=0.015, warm_start=False))
        cold.compute(steps)
        a, b = warm.outputs(), cold.outputs()
        ia = warm.solver_info()
        assert (ia.status == 0).all()
        oa = objective(a["forces"].astype(np.float64), a["anchor_pos"], a["wrench_cmd"])
        ob = objective(b["forces"].astype(np.float64), b["anchor_pos"], b["wrench_cmd"])
        np.testing.assert_allclose(oa, ob, rtol=1e-5, atol=1e-7)
        if k == 1:
            assert (ia.iterations == 0).all()  # dual Newton from the previous step only
        if k == 2:
            assert ia.iterations[0] > 0  # reset: cold
    st = warm.warm_state()
    assert st["NU"].shape == (4, 6) and st["WOK"].shape == (4,)
    warm.load_warm_state(st)
