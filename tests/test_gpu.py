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


def test_warp_allocation_on_cuda_matches_cpu_and_proxsuite():
    from fold_warp.assets.objects import get_object
    from fold_warp.field.allocation import ProxSuiteAllocator, WarpAllocator, objective

    rng = np.random.default_rng(0)
    A = get_object("box").sample_anchors(256, 0)
    B = 64
    P, Nn = np.tile(A.pos, (B, 1, 1)), np.tile(A.normal, (B, 1, 1))
    mask = rng.uniform(size=(B, 256)) < rng.uniform(0.02, 0.6, (B, 1))
    w = rng.uniform(-1, 1, (B, 6)) * [125, 125, 125, 15, 15, 15]
    fg, ig = WarpAllocator(B, 256, "cuda")(P, Nn, mask, w)
    fc, _ = WarpAllocator(B, 256, "cpu")(P, Nn, mask, w)
    np.testing.assert_allclose(fg, fc, atol=1e-6)
    fp, _ = ProxSuiteAllocator(eps_abs=1e-10)(P, Nn, mask, w)
    og, op = objective(fg, P, w), objective(fp, P, w)
    assert ((np.abs(og - op) <= 1e-3 * op) | (np.abs(og - op) < 1e-6)).all()


def test_force_field_graph_replay_matches_eager(tmp_path):
    import warp as wp

    from fold_warp.profiling import field_setup, make_field

    scene, clip, ref = field_setup("xhand", "ketchup-30-130-s01-use_01", 128)
    ff = make_field(scene, clip, ref, 256, "cuda")
    ff.compute()
    eager = ff.outputs()
    g = ff.capture()
    assert g is not None
    ff.forces.zero_()
    wp.capture_launch(g)
    replay = ff.outputs()
    np.testing.assert_allclose(replay["forces"], eager["forces"], atol=1e-6)
    assert replay["mask"].sum() > 0


def test_env_on_cuda_runs_and_matches_cpu_rewards(tmp_path):
    import torch

    from fold_warp.profiling import field_setup
    from fold_warp.sim.env import EnvConfig, FoldEnv

    scene, clip, ref = field_setup("xhand", "ketchup-30-130-s01-use_01", 64)
    out = {}
    for dev in ("cpu", "cuda"):
        env = FoldEnv(scene, clip, ref, 8, dev, EnvConfig(mode="residual", field=True))
        for _ in range(10):
            _, r, _, info = env.step(env.reference_action())
        out[dev] = r.cpu().numpy()
        assert env.sim.health()["nan_worlds"] == 0
    np.testing.assert_allclose(out["cuda"], out["cpu"], rtol=0.05, atol=0.05)
