import numpy as np
import pytest
import torch

from fold_warp.errors import SimulationError
from fold_warp.sim.batch import BatchSim


@pytest.fixture(scope="module")
def sim(allegro_box):
    sc = allegro_box
    return BatchSim(sc.model, 8, "cpu", home_qpos=sc.home_qpos, home_ctrl=sc.home_ctrl)


def test_sim_check_matches_c_mujoco_no_nan_no_overflow():
    from fold_warp.sim.check import sim_check

    res = sim_check("allegro", "box", nworld=8, steps=100, device="cpu")
    assert res["steps"] == 100 and res["nworld"] == 8
    assert res["nan_worlds"] == 0 and res["overflow_worlds"] == 0
    assert res["max_qpos_err_vs_mujoco"] < 1e-4  # float32 Warp vs float64 C over 200 physics steps
    assert 0.1 < res["max_abs_qvel"] < 50  # the fingers really moved, nothing exploded


def test_views_are_zero_copy(sim, allegro_box):
    q = sim.torch_view("qpos")
    assert q.shape == (8, allegro_box.model.nq) and q.dtype == torch.float32
    xf = sim.torch_view("xfrc_applied")
    assert xf.shape == (8, allegro_box.model.nbody, 6)
    q[5, 0] += 0.01
    assert abs(sim.numpy("qpos")[5, 0] - q[5, 0].item()) == 0.0
    q[5, 0] -= 0.01
    sim.reset()


def test_masked_reset_restores_exactly(sim):
    sim.reset()
    sim.step(5)
    snap_q, snap_v = sim.numpy("qpos")[2].copy(), sim.numpy("qvel")[2].copy()
    sim.torch_view("ctrl")[:, 0] += 0.05  # make the worlds move away from the snapshot
    sim.step(10)
    before = sim.numpy("qpos").copy()
    assert np.abs(before[2] - snap_q).max() > 1e-4
    sim.reset(np.array([2]), qpos=snap_q, qvel=snap_v)
    after_q, after_v = sim.numpy("qpos"), sim.numpy("qvel")
    np.testing.assert_array_equal(after_q[2], snap_q)
    np.testing.assert_array_equal(after_v[2], snap_v)
    others = np.arange(8) != 2
    np.testing.assert_array_equal(after_q[others], before[others])


def test_nan_world_is_reset_alone(sim, allegro_box):
    sim.reset()  # omitted arrays reset to home, whatever earlier resets gave
    sim.step(2)
    h0 = sim.health()
    sim.torch_view("qvel")[3, 4] = float("nan")
    sim.step()
    assert sim.nan_mask().tolist() == [w == 3 for w in range(8)]
    q = sim.numpy("qpos")
    np.testing.assert_allclose(q[3], allegro_box.home_qpos.astype(np.float32), atol=0)
    assert np.isfinite(q).all()
    assert not np.allclose(q[0], allegro_box.home_qpos, atol=1e-7)  # the others went on stepping
    for w in (1, 2, 4, 7):
        np.testing.assert_array_equal(q[w], q[0])
    h = sim.health()
    assert h["nan_events"] == h0["nan_events"] + 1 and h["nan_worlds"] >= 1


def test_overflow_is_counted_not_printed(allegro_box, capfd):
    sc = allegro_box
    small = BatchSim(sc.model, 4, "cpu", nconmax=1, home_qpos=sc.home_qpos, home_ctrl=sc.home_ctrl)
    small.step(3)  # the object starts 1 mm above the table: it lands within these steps
    h = small.health()
    assert h["overflow_worlds"] == 4 and 4 <= h["overflow_events"] <= 12
    small.step(3)  # resting: 4 contacts per world > 1 allowed, every step of every world counts
    assert small.health()["overflow_events"] == h["overflow_events"] + 12
    out = capfd.readouterr()
    assert "overflow" not in out.out and "overflow" not in out.err


def test_bad_input_errors(sim, allegro_box):
    nq = allegro_box.model.nq
    with pytest.raises(SimulationError, match=r"qpos: shape \(3,\), expected"):
        sim.reset(qpos=np.zeros(3))
    bad = np.zeros(nq)
    bad[1] = np.nan
    with pytest.raises(SimulationError, match="NaN"):
        sim.reset(qpos=bad)
    with pytest.raises(SimulationError, match="mask"):
        sim.reset(np.ones(3, dtype=bool))
    with pytest.raises(SimulationError, match="out of range"):
        sim.reset(np.array([9]))
    with pytest.raises(SimulationError, match="no field"):
        sim.torch_view("qposs")
    with pytest.raises(SimulationError, match="nworld"):
        BatchSim(allegro_box.model, 0, "cpu")


def test_scripted_ctrl_never_nan_for_actuators_without_a_control_range(allegro_box):
    """Regression: finger actuators with no ctrlrange made NaN targets in `sim check`."""
    import copy

    from fold_warp.sim.check import scripted_ctrl

    sc = copy.copy(allegro_box)
    sc.hands = {k: copy.copy(v) for k, v in allegro_box.hands.items()}
    h = sc.hands["right"]
    h.ctrl_lo, h.ctrl_hi = h.ctrl_lo.copy(), h.ctrl_hi.copy()
    n = len(h.wrist_act)
    h.ctrl_lo[n], h.ctrl_hi[n] = np.nan, np.nan  # as HandInfo reports an unlimited actuator
    c = scripted_ctrl(sc, 0.25)
    assert np.isfinite(c).all()
    j = sc.model.actuator_trnid[h.finger_act[0], 0]
    lo, hi = sc.model.jnt_range[j]
    assert lo <= c[h.finger_act[0]] <= hi and c[h.finger_act[0]] != sc.home_ctrl[h.finger_act[0]]


def test_posed_batch_is_built_at_the_home_pose_then_moved():
    """The encoder's dataset (`contact_region`) and `profile field` built their kinematics batch at the
    model's qpos0, where the inspire's hands sit inside the object and the table: 67 contacts, past
    the default buffers, so `train encoder --hand inspire` failed (found warming the GPU kernel cache)."""
    import mujoco

    from fold_warp.profiling import field_setup

    scene, clip, ref = field_setup("inspire", "box-30-230-s01-use_01", 64)
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon > 64  # the trap: qpos0 overflows the default nconmax
    q = ref.qpos[[0, 50, 120]]
    sim = BatchSim.posed(scene, q, "cpu")
    np.testing.assert_allclose(sim.numpy("qpos"), q.astype(np.float32), atol=1e-6)
    for w in range(3):
        d.qpos[:] = q[w]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(sim.numpy("xpos")[w], d.xpos, atol=1e-4)
