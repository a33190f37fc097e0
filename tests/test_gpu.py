"""GPU-only checks (run on the device machine: pytest -m gpu)."""

import numpy as np
import pytest

pytestmark = pytest.mark.gpu


def test_cuda_graph_sim_matches_c_mujoco():
    from fold_warp.sim.check import sim_check

    res = sim_check("allegro", "box", nworld=64, steps=100, device="cuda")
    assert res["device"].startswith("cuda")
    assert res["nan_worlds"] == 0 and res["overflow_worlds"] == 0
    assert res["max_qpos_err_vs_mujoco"] < 1e-4


def test_cuda_nan_world_reset_inside_graph(allegro_box):
    from fold_warp.sim.batch import BatchSim

    sc = allegro_box
    sim = BatchSim(sc.model, 16, "cuda", home_qpos=sc.home_qpos, home_ctrl=sc.home_ctrl)
    assert sim.use_graph
    sim.step(3)
    sim.torch_view("qvel")[5, 2] = float("nan")
    sim.step()
    assert sim.nan_mask().tolist() == [w == 5 for w in range(16)]
    q = sim.numpy("qpos")
    assert np.isfinite(q).all()
    np.testing.assert_allclose(q[5], sc.home_qpos.astype(np.float32), atol=0)
