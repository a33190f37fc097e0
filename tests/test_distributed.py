"""Two gloo processes over 2 + 2 worlds reproduce one process over the same 4 worlds."""

import os
import socket

import pytest
import torch


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


OVR = {"ppo.num_envs": 4, "ppo.minibatch": 64, "ppo.mini_epochs": 2, "ppo.hidden": [32, 32],
       "checkpoint_every": 1, "bc_warmstart_steps": 0}


def _worker(rank, world, port, root, run_dir):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank), OMP_NUM_THREADS="1")
    from fold_warp.train import TrainConfig, train
    from fold_warp.rl import distributed as D

    cfg = TrainConfig(hand="xhand", task="ketchup-30-130-s01-use_01", root=root, run_dir=run_dir, device="cpu",
                      epochs=1, overrides=dict(OVR), distributed=True)
    train("imitator", cfg, progress=False)
    D.shutdown()


def _rollout_data(n_envs=8, H=16, obs_dim=6, act_dim=2):
    g = torch.Generator().manual_seed(0)
    return {k: torch.randn(*shape, generator=g) for k, shape in
            (("obs", (H, n_envs, obs_dim)), ("act", (H, n_envs, act_dim)), ("rew", (H, n_envs)))}


def _update(data, lo, hi, norm_batches=True):
    from fold_warp.rl.modules import ActorCritic
    from fold_warp.rl.ppo import PPO, PPOConfig
    from fold_warp.rl.storage import Rollout

    torch.manual_seed(1)
    H, _, od = data["obs"].shape
    ad = data["act"].shape[2]
    pol = ActorCritic(od, ad, (16, 16))
    buf = Rollout(H, hi - lo, od, ad, "cpu")
    for t in range(H):
        o = data["obs"][t, lo:hi]
        pol.update_norm(o)
        with torch.no_grad():
            d = pol.dist(o)
            a = data["act"][t, lo:hi]
            buf.add(o, a, d.log_prob(a).sum(-1), pol.value(o), data["rew"][t, lo:hi], torch.zeros(hi - lo))
    with torch.no_grad():
        buf.compute_gae(pol.value(data["obs"][-1, lo:hi]), 0.99, 0.95)
    PPO(pol, PPOConfig(mini_epochs=3, minibatch=10 ** 6, hidden=(16, 16))).update(buf)
    return pol.state_dict()


def _ppo_worker(rank, world, port, out):
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    from fold_warp.rl import distributed as D

    D.init("cpu")
    sd = _update(_rollout_data(), 4 * rank, 4 * rank + 4)
    if rank == 0:
        torch.save(sd, out)
    D.shutdown()


def test_distributed_ppo_update_equals_single_process(tmp_path):
    """The same rollout split over two gloo processes gives the same update (gradients, normaliser
    and advantage statistics all-reduced) as one process holding all of it."""
    import torch.multiprocessing as mp

    ref = _update(_rollout_data(), 0, 8)
    mp.spawn(_ppo_worker, args=(2, _free_port(), str(tmp_path / "d.pt")), nprocs=2, join=True)
    got = torch.load(tmp_path / "d.pt")
    for k in ref:
        torch.testing.assert_close(got[k], ref[k], atol=1e-5, rtol=1e-5)


def test_two_gloo_processes_equal_one(synth_root, tmp_path):
    """End to end: 2 + 2 worlds in two processes vs 4 worlds in one. The physics of a world does not
    depend on its batch in exact arithmetic, but MuJoCo-Warp's contact ordering does at the float
    level, so after an epoch of 16 steps the policies agree to a few 1e-3."""
    import torch.multiprocessing as mp

    from fold_warp.train import TrainConfig, train

    single = TrainConfig(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root),
                         run_dir=str(tmp_path / "single"), device="cpu", epochs=1, overrides=dict(OVR))
    train("imitator", single, progress=False)
    mp.spawn(_worker, args=(2, _free_port(), str(synth_root), str(tmp_path / "dist")), nprocs=2, join=True)
    a = torch.load(tmp_path / "single" / "checkpoints" / "policy.pt", weights_only=False)["policy"]
    b = torch.load(tmp_path / "dist" / "checkpoints" / "policy.pt", weights_only=False)["policy"]
    for k in a:
        torch.testing.assert_close(b[k], a[k], atol=5e-3, rtol=5e-2)
    assert (tmp_path / "dist" / "checkpoints" / "env_rank1.pt").exists()


def test_distributed_without_torchrun_is_a_clear_error(tmp_path, synth_root):
    from fold_warp.errors import TrainError
    from fold_warp.train import TrainConfig, train

    for k in ("RANK", "WORLD_SIZE"):
        os.environ.pop(k, None)
    with pytest.raises(TrainError, match="torchrun"):
        train("imitator", TrainConfig(root=str(synth_root), run_dir=str(tmp_path / "x"), distributed=True),
              progress=False)


def test_sweep_runs_a_grid_then_skips_finished_cells(synth_root, tmp_path):
    import yaml

    from fold_warp.train.sweep import sweep

    grid = yaml.safe_load(open("configs/sweeps/quickstart.yaml"))
    grid["run_root"] = str(tmp_path / "sw")
    grid["methods"] = ["dexmachina"]
    (tmp_path / "g.yaml").write_text(yaml.safe_dump(grid))
    first = sweep(tmp_path / "g.yaml", synth_root, "cpu")
    assert first["cells"] == {"xhand/ketchup-30-130-s01-use_01": {"baseline": "trained"}}
    assert (tmp_path / "sw" / "report" / "report.md").exists()
    again = sweep(tmp_path / "g.yaml", synth_root, "cpu")
    assert again["cells"] == {"xhand/ketchup-30-130-s01-use_01": {"baseline": "done"}}
