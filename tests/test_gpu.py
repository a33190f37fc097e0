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
    from fold_warp.env import EnvConfig, FoldEnv

    scene, clip, ref = field_setup("xhand", "ketchup-30-130-s01-use_01", 64)
    out = {}
    for dev in ("cpu", "cuda"):
        env = FoldEnv(scene, clip, ref, 8, dev, EnvConfig(mode="residual", field=True))
        for _ in range(10):
            _, r, _, info = env.step(env.reference_action())
        out[dev] = r.cpu().numpy()
        assert env.sim.health()["nan_worlds"] == 0
    np.testing.assert_allclose(out["cuda"], out["cpu"], rtol=0.05, atol=0.05)


# ---------------------------------------------------------------- training on CUDA (issue 12)
_TINY = {"ppo.num_envs": 64, "ppo.minibatch": 256, "ppo.mini_epochs": 1, "ppo.hidden": [64, 64],
         "checkpoint_every": 1, "bc_warmstart_steps": 20, "encoder.samples_per_step": 1,
         "forced_zero_epoch": 1, "selection_window": 4, "ppo.horizon": 64}  # best.pt selected within two epochs


@pytest.fixture(scope="module")
def cuda_runs(synth_root, tmp_path_factory):
    """Every training stage, two epochs each, on CUDA (tiny preset)."""
    from fold_warp.train import TrainConfig, train

    base = tmp_path_factory.mktemp("cuda_runs")
    kw = dict(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root), device="cuda", overrides=_TINY)
    out = {}
    for stage in ("imitator", "encoder", "residual", "baseline"):
        out[stage] = train(stage, TrainConfig(run_dir=str(base / stage), epochs=2, **kw), progress=False)
    return base, kw, out


def test_every_training_stage_runs_on_cuda(cuda_runs):
    base, _, out = cuda_runs
    for stage in ("imitator", "residual", "baseline"):
        s = out[stage]
        assert s["epochs"] == 2 and np.isfinite(s["wall_s"]), (stage, s)
        assert (base / stage / "checkpoints" / "policy.pt").exists()
    assert np.isfinite(out["encoder"]["final_loss"]) and out["encoder"]["final_loss"] < out["encoder"]["first_loss"]
    assert out["imitator"]["best"]["epoch"] is not None  # best is tracked for the imitator too


def test_resume_on_cuda(cuda_runs):
    """Round 1: `--resume` on CUDA died with 'RNG state must be a torch.ByteTensor'."""
    import torch

    from fold_warp.train import TrainConfig, train

    base, kw, _ = cuda_runs
    for name in ("imit_a", "imit_a2"):  # two uninterrupted runs: how far the GPU alone moves the result
        train("imitator", TrainConfig(run_dir=str(base / name), epochs=3, **kw), progress=False)
    b = TrainConfig(run_dir=str(base / "imit_b"), epochs=2, **kw)
    train("imitator", b, progress=False)
    b.epochs = 3  # a larger budget on resume: allowed with override_config (run_folder.RESUME_SAFE_KEYS)
    s = train("imitator", b, resume=True, progress=False, override_config=True)
    assert s["epochs"] == 3
    load = lambda n: torch.load(base / n / "checkpoints" / "policy.pt", weights_only=False)["policy"]  # noqa: E731
    pa, pa2, pb = load("imit_a"), load("imit_a2"), load("imit_b")
    # same seed: equal up to the GPU's non-associative sums (MuJoCo-Warp's contact order comes from
    # atomics, and contact dynamics amplify it: the H100 of 2026-12-23 saw 0.016 on one weight after
    # 3 epochs), so the resumed run must stay as close to the uninterrupted one as a second
    # uninterrupted run is
    for k in pa:
        drift = float((pa2[k].float() - pa[k].float()).abs().max())
        err = float((pb[k].float() - pa[k].float()).abs().max())
        assert err <= 3.0 * drift + 5e-3, (k, err, drift)


def test_evaluation_and_usd_export_of_a_cuda_run(cuda_runs, tmp_path):
    from fold_warp.eval.evaluate import evaluate
    from fold_warp.export.usd import export_run

    base, _, _ = cuda_runs
    res = evaluate(base / "residual", episodes=1, device="cuda")
    assert 0.0 <= res["aggregate"]["sr"] <= 1.0 and np.isfinite(res["aggregate"]["pos_cm"])
    assert "replay" in res
    out = export_run(base / "residual", tmp_path / "r.usda", worlds=(0,), frames=(0, 10))
    assert out.exists() and out.stat().st_size > 1000


@pytest.mark.parametrize("order", [("cpu", "cuda"), ("cuda", "cpu")])
def test_cpu_and_cuda_objects_mix_in_one_process(order):
    """Round 1: a CPU simulator's kinematics launched on cuda:0 (Warp's default device there), an
    illegal memory access that killed the CUDA context."""
    from fold_warp.field.dataset import contact_region
    from fold_warp.profiling import field_setup
    from fold_warp.env import EnvConfig, FoldEnv

    scene, clip, ref = field_setup("xhand", "ketchup-30-130-s01-use_01", 64)
    rewards = {}
    for dev in order:
        env = FoldEnv(scene, clip, ref, 4, dev, EnvConfig(mode="residual", field=True))
        for _ in range(3):
            _, r, _, _ = env.step(env.reference_action())
        rewards[dev] = r.cpu().numpy()
        pos, nrm, mask = contact_region(scene, clip, ref)  # a CPU BatchSim inside
        assert mask.any()
    np.testing.assert_allclose(rewards["cuda"], rewards["cpu"], rtol=0.05, atol=0.05)


def _alloc_instances(B, seed=0):
    from fold_warp.assets.objects import get_object

    rng = np.random.default_rng(seed)
    A = get_object("box").sample_anchors(256, seed)
    P, Nn = np.tile(A.pos, (B, 1, 1)), np.tile(A.normal, (B, 1, 1))
    mask = rng.uniform(size=(B, 256)) < rng.uniform(0.02, 0.6, (B, 1))
    mask[0] = True  # every anchor active
    w = rng.uniform(-1, 1, (B, 6)) * [125, 125, 125, 15, 15, 15] * rng.choice([0.02, 0.2, 1.0, 5.0], (B, 1))
    return P, Nn, mask, w


@pytest.mark.parametrize("block_dim", [32, 64, 128])
def test_tiled_allocation_cuda_matches_cpu_and_proxsuite(block_dim):
    """The one-block-per-world solver on CUDA (several block sizes) = the CPU backend = ProxSuite;
    every world certified, cold and warm."""
    from fold_warp.field.allocation import ProxSuiteAllocator, WarpAllocator, objective, violation

    B = 128
    P, Nn, mask, w = _alloc_instances(B)
    g = WarpAllocator(B, 256, "cuda", block_dim=block_dim)
    fg, ig = g(P, Nn, mask, w)
    fc, ic = WarpAllocator(B, 256, "cpu")(P, Nn, mask, w)
    assert (ig.status == 0).all() and (ic.status == 0).all()
    og, oc = objective(fg, P, w), objective(fc, P, w)
    np.testing.assert_allclose(og, oc, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(fg, fc, atol=1e-4)
    np.testing.assert_allclose(ig.objective, og, rtol=1e-9, atol=1e-12)
    assert violation(fg, Nn, mask).max() < 1e-9
    fp, _ = ProxSuiteAllocator(eps_abs=1e-10)(P, Nn, mask, w)
    op = objective(fp, P, w)
    assert (og <= op * (1 + 1e-6) + 1e-9).all()
    fw, iw = g(P, Nn, mask, w * 1.01, warm=True)
    assert (iw.status == 0).all() and iw.iterations.sum() < ig.iterations.sum()
    np.testing.assert_allclose(objective(fw, P, w * 1.01), objective(WarpAllocator(B, 256, "cpu")(P, Nn, mask, w * 1.01)[0], P, w * 1.01), rtol=1e-8, atol=1e-10)


def test_tiled_allocation_warm_steps_on_cuda_match_cpu():
    """FieldConfig.warm_steps on CUDA: each budget (0: cold) sends the same worlds to the cold path
    as the CPU backend, with the same Newton work and the same certified optimum."""
    from fold_warp.field.allocation import WarpAllocator, objective

    B = 128
    P, Nn, mask, w = _alloc_instances(B)
    w2 = w * 1.05 * (1 + 0.5 * np.random.default_rng(1).uniform(-1, 1, w.shape))
    for ws in (0, 3):
        out = {}
        for dev in ("cuda", "cpu"):
            s = WarpAllocator(B, 256, dev, warm_steps=ws)
            s(P, Nn, mask, w)
            out[dev] = s(P, Nn, mask, w2, warm=True)
        (fg, ig), (fc, ic) = out["cuda"], out["cpu"]
        assert (ig.status == 0).all() and (ic.status == 0).all()
        # the same path per world, up to worlds that rounding certifies a step earlier or later
        assert ((ig.iterations > 0) != (ic.iterations > 0)).sum() <= 2
        assert abs(ig.newton_steps.mean() - ic.newton_steps.mean()) < 0.1
        np.testing.assert_allclose(objective(fg, P, w2), objective(fc, P, w2), rtol=1e-8, atol=1e-10)
        if ws == 0:
            assert (ig.iterations >= 6).all()


def test_tiled_allocation_graph_replay_matches_eager_and_resets():
    """The solver inside a CUDA graph (warm flag per world on the device): replay = eager, and a
    captured reset_worlds makes the masked worlds start cold."""
    import warp as wp

    from fold_warp.field.allocation import WarpAllocator

    B = 64
    P, Nn, mask, w = _alloc_instances(B, 1)
    s = WarpAllocator(B, 256, "cuda")
    f0, i0 = s(P, Nn, mask, w)
    rm = wp.array((np.arange(B) % 4 == 0).astype(np.int32), dtype=wp.int32, device="cuda")
    s.reset_worlds(rm)  # load the modules before capturing
    s.solve_arrays(warm=True)
    with wp.ScopedCapture(device="cuda") as cap:
        s.reset_worlds(rm)
        s.solve_arrays(warm=True)
    s.work["WOK"].fill_(1)
    wp.capture_launch(cap.graph)
    wp.synchronize_device("cuda")
    f1, i1 = s.forces.numpy(), s.read_info()
    np.testing.assert_allclose(f1, f0, atol=1e-4)
    assert (i1.status == 0).all()
    assert (i1.iterations[::4] > 0).all() and (np.delete(i1.iterations, np.s_[::4]) == 0).all()


def test_force_field_warm_graph_replay_on_a_sequence():
    """The whole field step captured once with the warm start; replays over consecutive states =
    an eager cold field on each state; no non-converged world."""
    import mujoco_warp as mjw
    import warp as wp

    from fold_warp.field.allocation import objective
    from fold_warp.field.force_field import FieldConfig
    from fold_warp.profiling import field_setup, field_states, make_field

    scene, clip, ref = field_setup("xhand", "ketchup-30-130-s01-use_01", 128)
    ff = make_field(scene, clip, ref, 256, "cuda")
    assert ff.config.warm_start
    g = ff.capture()
    cold = make_field(scene, clip, ref, 256, "cuda", FieldConfig(warm_start=False))
    steps, q = field_states(scene, clip, ref, 256)
    for r in range(4):
        st = np.minimum(steps + r, clip.n_steps - 2)
        qq = ref.qpos[st].copy()
        qq[:, scene.obj_root_qpos:scene.obj_root_qpos + 7] = q[:, scene.obj_root_qpos:scene.obj_root_qpos + 7]
        for f in (ff, cold):
            f.sim.reset(qpos=qq)
            mjw.kinematics(f.sim.m, f.sim.d)
            f._set_step(st)
        wp.capture_launch(g)
        cold.compute()
        a, b = ff.outputs(), cold.outputs()
        oa = objective(a["forces"].astype(np.float64), a["anchor_pos"], a["wrench_cmd"])
        ob = objective(b["forces"].astype(np.float64), b["anchor_pos"], b["wrench_cmd"])
        np.testing.assert_allclose(oa, ob, rtol=1e-5, atol=1e-7)
        assert (ff.solver_info().status != 1).all()


def test_field_gradients_cuda_match_cpu():
    """allocate_differentiable on CUDA (Warp solver + projection kernel on the device): forces and
    gradients to wrench, anchors and normals equal the CPU path's."""
    import torch

    from fold_warp.field.gradients import allocate_differentiable

    rng = np.random.default_rng(0)
    B, N = 64, 128
    P = rng.uniform(-0.05, 0.05, (B, N, 3))
    Nn = rng.normal(size=(B, N, 3))
    Nn /= np.linalg.norm(Nn, axis=-1, keepdims=True)
    mask = rng.random((B, N)) < 0.2
    w = rng.uniform(-1, 1, (B, 6)) * np.array([125.0, 125.0, 125.0, 15.0, 15.0, 15.0]) * 0.3
    U = rng.normal(size=(B, N, 3))
    out = {}
    for dev in ("cpu", "cuda"):
        p, n, wt = (torch.tensor(x, device=dev, requires_grad=True) for x in (P, Nn, w))
        f = allocate_differentiable(p, n, torch.tensor(mask, device=dev), wt)
        assert f.device.type == dev
        (f * torch.tensor(U, device=dev)).sum().backward()
        out[dev] = [t.detach().cpu().numpy() for t in (f, p.grad, n.grad, wt.grad)]
    for a, b in zip(out["cpu"], out["cuda"]):
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(a).max()))
