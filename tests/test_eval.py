"""Evaluation metrics against hand-computed trajectories; USD export re-opened with pxr."""

import numpy as np
import pytest

from fold_warp.eval.metrics import add_auc, aggregate, trajectory_metrics
from fold_warp.geometry import axis_angle_quat


def _traj(T=10):
    pos = np.zeros((T, 3))
    quat = np.tile([1.0, 0, 0, 0], (T, 1))
    arti = np.zeros(T)
    return pos, quat, arti


def test_no_failure_early_failure_and_threshold_edges():
    p, q, a = _traj()
    m = trajectory_metrics(p, q, a, p, q, a)
    assert m["sr"] == 1.0 and m["pos_cm"] == 0.0 and m["rot_deg"] == 0.0 and not m["diverged"]
    p2 = p.copy()
    p2[3:, 0] = 0.2  # 20 cm off from frame 3 on
    m = trajectory_metrics(p2, q, a, p, q, a)
    assert m["sr"] == pytest.approx(0.3) and m["length"] == 3
    assert m["pos_cm"] == pytest.approx(100 * 0.2 * 7 / 10)  # errors after the failure still count
    p3 = p.copy()
    p3[:, 0] = 0.15  # exactly at the threshold: not a failure (strictly greater fails)
    assert trajectory_metrics(p3, q, a, p, q, a)["sr"] == 1.0
    q40 = np.tile(axis_angle_quat([0, 0, 1], np.radians(39.9)), (10, 1))
    q41 = q40.copy()
    q41[5:] = axis_angle_quat([0, 0, 1], np.radians(40.5))
    assert trajectory_metrics(p, q40, a, p, q, a)["sr"] == 1.0
    m = trajectory_metrics(p, q41, a, p, q, a)
    assert m["sr"] == pytest.approx(0.5)
    assert m["rot_deg"] == pytest.approx((5 * 39.9 + 5 * 40.5) / 10, abs=1e-6)
    a2 = a + np.radians(10)
    assert trajectory_metrics(p, q, a2, p, q, a)["joint_deg"] == pytest.approx(10.0)
    bad = p.copy()
    bad[7] = np.nan
    m = trajectory_metrics(bad, q, a, p, q, a)
    assert m["diverged"] and m["sr"] == pytest.approx(0.7)
    with pytest.raises(Exception, match=r"\(T, 3\)"):
        trajectory_metrics(p[:, :2], q, a, p, q, a)


def test_macro_averages_exclude_diverged_cells_for_every_method():
    cells = [
        {"hand": "inspire", "task": "box", "method": "fold", "sr": 1.0, "pos_cm": 2.0, "rot_deg": 3.0, "joint_deg": 4.0},
        {"hand": "inspire", "task": "box", "method": "dexmachina", "sr": 0.5, "pos_cm": 4.0, "rot_deg": 5.0, "joint_deg": 6.0},
        {"hand": "inspire", "task": "mixer", "method": "fold", "sr": 0.8, "pos_cm": 1.0, "rot_deg": 1.0, "joint_deg": 1.0},
        {"hand": "inspire", "task": "mixer", "method": "dexmachina", "sr": 0.2, "pos_cm": 9.0, "rot_deg": 9.0,
         "joint_deg": 9.0, "diverged": True},
        {"hand": "allegro", "task": "box", "method": "fold", "sr": 0.6, "pos_cm": 3.0, "rot_deg": 2.0, "joint_deg": 2.0},
        {"hand": "allegro", "task": "box", "method": "dexmachina", "sr": 0.4, "pos_cm": 5.0, "rot_deg": 4.0, "joint_deg": 4.0},
    ]
    agg = aggregate(cells)
    assert agg["excluded_diverged"] == [["inspire", "mixer"]]
    assert agg["per_hand"]["fold"]["inspire"]["sr"] == pytest.approx(1.0)  # mixer excluded for fold too
    assert agg["overall"]["fold"]["sr"] == pytest.approx((1.0 + 0.6) / 2)
    assert agg["overall"]["dexmachina"]["pos_cm"] == pytest.approx((4.0 + 5.0) / 2)
    assert agg["n_cells"] == 4


def test_add_auc():
    pts = {"top": np.random.default_rng(0).normal(0, 0.05, (100, 3)), "bottom": np.zeros((1, 3))}
    p, q, a = _traj(20)
    assert add_auc(pts, p, q, a, p, q, a) == {"top": 1.0, "bottom": 1.0}
    off = add_auc(pts, p + [0.05, 0, 0], q, a, p, q, a)
    assert off["bottom"] == pytest.approx(4 / 9)  # below 0.06 .. 0.09 of the 9 thresholds 0.01 .. 0.09


def test_usd_export_reopens_with_prims_time_range_and_transforms(allegro_box, tmp_path):
    pytest.importorskip("pxr")
    import mujoco
    from pxr import Usd, UsdGeom

    from fold_warp.export.usd import export_rollout

    scene = allegro_box
    m = scene.model
    d = mujoco.MjData(m)
    W, T = 2, 5
    xpos = np.zeros((W, T, m.nbody, 3))
    xquat = np.zeros((W, T, m.nbody, 4))
    for w in range(W):
        for t in range(T):
            d.qpos[:] = scene.home_qpos
            d.qpos[scene.obj_root_qpos + 2] += 0.01 * t + 0.1 * w
            mujoco.mj_kinematics(m, d)
            xpos[w, t], xquat[w, t] = d.xpos, d.xquat
    bodies = [scene.obj_bodies["bottom"], scene.obj_bodies["top"], int(scene.hands["right"].bodies[0])]
    N = 4
    anchors = np.random.default_rng(0).normal(size=(W, T, N, 3))
    forces = np.ones((W, T, N, 3))
    mask = np.ones((W, T, N), bool)
    out = export_rollout(m, bodies, xpos, xquat, tmp_path / "r.usda", 60.0, worlds=(0, 1), anchors=anchors,
                         forces=forces, mask=mask,
                         ghost=(bodies[:2], xpos[0, :, bodies[0]], xquat[0, :, bodies[0]], np.zeros(T)))
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.GetTimeCodesPerSecond() == 60.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, T - 1.0)
    prim = stage.GetPrimAtPath("/World/world_1/obj_bottom")
    assert prim.IsValid() and any(c.GetTypeName() == "Cube" for c in prim.GetChildren())
    xf = UsdGeom.Xformable(prim)
    for t in range(T):
        mat = xf.GetLocalTransformation(Usd.TimeCode(t))
        np.testing.assert_allclose(np.array(mat.ExtractTranslation()), xpos[1, t, bodies[0]], atol=1e-6)
    assert stage.GetPrimAtPath("/World/world_0/ghost_obj_top").IsValid()
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/world_0/force_field"))
    pts = np.array(curves.GetPointsAttr().Get(Usd.TimeCode(2)))
    np.testing.assert_allclose(pts[0], anchors[0, 2, 0], atol=1e-5)
    np.testing.assert_allclose(pts[1], anchors[0, 2, 0] + 0.01, atol=1e-5)
    with pytest.raises(Exception, match="not recorded"):
        export_rollout(m, bodies, xpos, xquat, tmp_path / "x.usda", 60.0, worlds=(5,))
