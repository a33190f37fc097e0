"""How the VOC's assistance falls with the level kp / kp0 (issue 25): VOCConfig.controller's three
controllers against plain references, and the lid's tracking under ``scaled`` as the level falls."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from fold_warp.env.assistance import feed_forward, voc_force
from fold_warp.env.state import ObjectState
from fold_warp.sim.voc import CONTROLLERS, ObjectMassTable, VOCConfig, voc_generalized

KP0, KV0 = 80.0, 5.0


@pytest.fixture(scope="module")
def case():
    """Random object states and reference steps on the real box's mass table (W = 6 worlds)."""
    from fold_warp.sim.scene import build_scene

    scene = build_scene("xhand", "box", n_anchors=8)
    tab = ObjectMassTable(scene.model, scene.obj_bodies["bottom"], scene.obj_hinge_qpos)
    g = torch.Generator().manual_seed(7)
    r = lambda *s, k=1.0: k * torch.randn(*s, generator=g)  # noqa: E731
    unit = lambda q: q / q.norm(dim=-1, keepdim=True)  # noqa: E731
    T, W = 9, 6
    tables = SimpleNamespace(obj_mass_table=tab, r_pos=r(T, 3, k=0.1), r_quat=unit(r(T, 4)), r_linvel=r(T, 3, k=0.3),
                             r_angvel=r(T, 3, k=2.0), r_alpha=0.5 + r(T, k=0.3), r_alpha_vel=r(T, k=2.0),
                             r_gacc=r(T, 7, k=3.0), hinge_damping=0.02, voc_dt=1 / 60, voc_substeps=2)
    obj = ObjectState(r(W, 3, k=0.1), unit(r(W, 4)), r(W, 3, k=0.3), r(W, 3, k=2.0), 0.5 + r(W, k=0.3), r(W, k=2.0))
    tn = torch.randint(1, T, (W,), generator=g)
    return tables, obj, tn


def _call(case, level, controller, force_range=50.0):
    tables, obj, tn = case
    W = len(tn)
    lv = torch.as_tensor(level, dtype=torch.float32).expand(W).clone()
    return voc_force(tables, obj, tn, lv * KP0, lv * KV0, torch.full((W,), force_range), KP0, 9.81,
                     controller=controller, kv0=KV0)


def test_dexmachina_is_a_clamped_plain_pd(case):
    """kp e + kv de on the seven DoF, clamped: e from a scipy reference (root position world, rotation
    error in the body frame, hinge), no mass matrix and no feed-forward."""
    from scipy.spatial.transform import Rotation

    tables, obj, tn = case
    tv = (tn - 1).clamp(min=0)
    kp = torch.tensor([80.0, 40.0, 8.0, 80.0, 1.0, 0.5])
    kv = torch.tensor([5.0, 2.5, 0.5, 0.0, 0.06, 5.0])
    fr = torch.tensor([50.0, 50.0, 50.0, 0.5, 50.0, 2.0])  # two worlds clamp
    got = voc_force(tables, obj, tn, kp, kv, fr, KP0, 9.81, controller="dexmachina").numpy()
    xyzw = lambda q: q.numpy()[:, [1, 2, 3, 0]]  # noqa: E731
    R, Rt = Rotation.from_quat(xyzw(obj.quat)), Rotation.from_quat(xyzw(tables.r_quat[tn]))
    e = np.concatenate([(tables.r_pos[tn] - obj.pos).numpy(), R.inv().apply((Rt * R.inv()).as_rotvec()),
                        (tables.r_alpha[tn] - obj.alpha).numpy()[:, None]], 1)
    de = np.concatenate([(tables.r_linvel[tv] - obj.linvel).numpy(),
                         R.inv().apply(tables.r_angvel[tv].numpy()) - obj.angvel_b.numpy(),
                         (tables.r_alpha_vel[tv] - obj.alpha_vel).numpy()[:, None]], 1)
    want = np.clip(kp.numpy()[:, None] * e + kv.numpy()[:, None] * de, -fr.numpy()[:, None], fr.numpy()[:, None])
    assert (np.abs(want) == fr.numpy()[:, None]).any()  # the clamp is exercised
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("level", [1.0, 0.3, 0.1, 0.01])
def test_scaled_is_the_level_times_the_full_gain_stable_pd(case, level):
    full = _call(case, 1.0, "stable_pd")
    got = _call(case, level, "scaled")
    np.testing.assert_allclose(got.numpy(), level * full.numpy(), rtol=1e-6, atol=1e-7)
    assert got.abs().max() > 0.1 * level  # the case has a force to scale
    if level < 1:  # and it is not what the stable PD at the scaled gains gives
        assert (got - _call(case, level, "stable_pd")).abs().max() > 1e-3 * full.abs().max()


def test_stable_pd_is_unchanged(case):
    """The "stable_pd" controller (the default before issue 25; now "scaled") is the stable PD at the
    world's gains with the feed-forward and the reference's acceleration scaled by the level, exactly
    as voc_force computed it before."""
    tables, obj, tn = case
    assert VOCConfig().controller == "scaled" and VOCConfig(controller="stable_pd").controller == "stable_pd"
    tv = (tn - 1).clamp(min=0)
    W = len(tn)
    lv = torch.linspace(0.05, 1.0, W)
    kp, kv, fr = lv * KP0, lv * KV0, torch.full((W,), 50.0)
    tab = tables.obj_mass_table
    M = tab.mass_matrix(obj.quat, obj.alpha)
    ff = feed_forward(tables, obj.quat, obj.alpha, tv, lv, 9.81, obj.angvel_b)
    want = voc_generalized(obj.pos, obj.quat, obj.linvel, obj.angvel_b, obj.alpha, obj.alpha_vel, tables.r_pos[tn],
                           tables.r_quat[tn], tables.r_linvel[tv], tables.r_angvel[tv], tables.r_alpha[tn],
                           tables.r_alpha_vel[tv], kp, kv, fr, M, tables.voc_dt, ff, tables.r_gacc[tv] * lv[:, None],
                           tables.voc_substeps)
    got = voc_force(tables, obj, tn, kp, kv, fr, KP0, 9.81)  # the defaults
    np.testing.assert_allclose(got.numpy(), want.numpy(), rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(voc_force(tables, obj, tn, kp, kv, fr, KP0, 9.81, controller="stable_pd",
                                            kv0=KV0).numpy(), got.numpy())


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_zero_gains_give_exactly_zero(case, controller):
    assert _call(case, 0.5, controller).abs().max() > 0  # not zero at half the gains
    assert (_call(case, 0.0, controller) == 0).all()  # the force range left at 50
    assert (_call(case, 0.0, controller, force_range=0.0) == 0).all()


def test_controller_is_validated(case):
    with pytest.raises(ValueError, match="controller"):
        VOCConfig(controller="pd")
    with pytest.raises(ValueError, match="controller"):
        _call(case, 1.0, "pd")
    tables, obj, tn = case
    one = torch.ones(len(tn))
    with pytest.raises(ValueError, match="kv0"):
        voc_force(tables, obj, tn, one, one, one, KP0, 9.81, controller="scaled")


def test_scaled_lid_error_rises_as_the_level_falls(synth_root):
    """Hands parked, the level fixed, the synthetic ketchup's first 60 steps (the cap opens to 48 deg):
    under ``scaled`` the cap's mean error rises at every step down 1 -> 0.3 -> 0.1 -> 0 (about
    0.006 / 8.2 / 13.5 / 14.7 deg; the stable PD at scaled gains held the box's lid within ~1 deg
    down to 0.3 and was 35 deg off only at zero), its hinge force falls to exactly zero, and it
    tracks at level 1."""
    from fold_warp.data.clips import load_clip
    from fold_warp.env.check import voc_level_rows
    from fold_warp.retarget import RetargetConfig, retarget
    from fold_warp.sim.scene import build_scene

    clip = load_clip("ketchup-30-130-s01-use_01", synth_root)
    scene = build_scene("xhand", "ketchup", n_anchors=8)
    # the hands are parked, so any reference does: a quick one (as test_voc_tracking's)
    ref = retarget(scene, clip, RetargetConfig(iters_first=10, iters=2, mount_fit_rounds=0, collision_weight=None,
                                               repair_iters=0))
    levels = (1.0, 0.3, 0.1, 0.0)
    rows = voc_level_rows(scene, clip, ref, "scaled", levels=levels, nworld=1, steps=60, device="cpu")["levels"]
    lid = [rows[lv]["mean"][2] for lv in levels]
    assert lid[0] < 0.1, rows
    assert all(b > a + 0.5 for a, b in zip(lid, lid[1:])), lid
    hinge = [rows[lv]["force_mean"][2] for lv in levels]
    assert hinge[-1] == 0.0 and all(b < a for a, b in zip(hinge, hinge[1:])), hinge
    assert all(r["nan_worlds"] == 0 for r in rows.values())


def test_residual_authority_rows_survive_with_assistance_and_fail_without():
    """The residual-authority diagnostic (benchmarks/residual_authority.py) on the learning check's cell
    (allegro + the synthetic box-30-230, lifted mid-clip): with full assistance the reference actions
    survive (nearly) the whole horizon from random starts; with none the training's terminations end
    them far earlier; each row is counted in steps within the horizon."""
    from fold_warp.env.check import residual_authority_rows
    from fold_warp.profiling import field_setup

    scene, clip, ref = field_setup("allegro", "box-30-230-s01-use_01", 16)
    rows = residual_authority_rows(scene, clip, ref, levels=(1.0, 0.0), offsets=(0.0, 0.1), nworld=4, steps=40,
                                   device="cpu")
    assert [(r["level"], r["finger_offset"]) for r in rows] == [(1.0, 0.0), (1.0, 0.1), (0.0, 0.0), (0.0, 0.1)]
    full, none = rows[0], rows[2]
    assert full["steps_mean"] >= 36.0 and full["task_per_step"] > 0.6
    assert none["steps_mean"] < 0.75 * full["steps_mean"] and 1 <= none["steps_median"] <= 40
    assert all(0.0 <= r["task_per_step"] <= 1.0 and 1 <= r["steps_mean"] <= 40 for r in rows)


def test_residual_authority_a_squeeze_within_the_residuals_reach_carries_the_ketchup_bottle():
    """On inspire + the synthetic ketchup-30-130 at zero assistance, the residual's full output on the
    fingers (+0.1) and on the wrists towards the object (+0.1 = 1 cm) carries the bottle far longer
    than the reference actions alone (CPU, 16 worlds x 80 steps: 21.4 -> 61.9 steps); on allegro + the
    box it did not (17.9 -> 20.9, benchmarks/results/cpu_2026-12-23/)."""
    from fold_warp.env.check import residual_authority_rows
    from fold_warp.profiling import field_setup

    scene, clip, ref = field_setup("inspire", "ketchup-30-130-s01-use_01", 16)
    rows = residual_authority_rows(scene, clip, ref, levels=(0.0,), offsets=(0.0, 0.1), nworld=8, steps=60,
                                   device="cpu", wrist_offsets=(0.0, 0.1))
    assert [(r["finger_offset"], r["wrist_in_offset"]) for r in rows] == [(0.0, 0.0), (0.0, 0.1), (0.1, 0.0), (0.1, 0.1)]
    assert rows[3]["steps_mean"] >= 1.8 * rows[0]["steps_mean"], rows
