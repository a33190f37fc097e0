"""`fold-warp pack` / `unpack` (fold_warp.train.pack) and the portable env state behind them: a run
continued from a pack resumes its policy, optimiser, curriculum and record, with fresh worlds."""

import json

import pytest
import torch


def test_a_portable_env_state_restarts_every_world_and_keeps_the_curriculum(make_env):
    from fold_warp.env import FoldEnv
    from fold_warp.errors import SimulationError

    env = make_env(nworld=4, mode="baseline", field=False, random_start=True, seed=5)
    env.voc.kp_hi, env.voc.kp_lo = 40.0, 32.0  # as after decays
    env.voc.history.append((12, "decay", 40.0))
    for _ in range(3):
        env.step(torch.zeros(4, env.action_dim))
    full = env.state_dict()
    port = FoldEnv.portable_state(full)
    assert set(port) == {"portable", "nworld", "draws", "voc"} and port["nworld"] == 4
    assert FoldEnv.portable_state(port) == port  # idempotent
    fresh = make_env(nworld=4, mode="baseline", field=False, random_start=True, seed=5)
    fresh.load_state_dict(port)
    assert fresh.voc.kp_hi == 40.0 and fresh.voc.kp_lo == 32.0
    assert [tuple(h) for h in fresh.voc.history] == [(12, "decay", 40.0)]
    assert torch.equal(fresh.t, fresh.ep_start)  # every world at the start frame of a new episode
    assert float(fresh.ep_return.abs().sum()) == 0.0
    kp = fresh.kp_gain
    assert bool(((kp >= 32.0 - 1e-6) & (kp <= 40.0 + 1e-6)).all()), kp  # gains drawn in the loaded bounds
    assert int(fresh.draws.counter) > int(full["draws"]["counter"])  # the restart drew past the saved counter
    with pytest.raises(SimulationError, match="portable state of 4 worlds, this env has 2"):
        make_env(nworld=2, mode="baseline", field=False).load_state_dict(port)


def test_pack_then_unpack_then_resume_continues_the_run(synth_root, tmp_path, capsys):
    from fold_warp.cli import main
    from fold_warp.rl import TrainConfig
    from fold_warp.train import train

    kw = dict(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root), device="cpu",
              overrides={"ppo.num_envs": 4, "ppo.minibatch": 32, "ppo.mini_epochs": 1, "ppo.hidden": [32, 32],
                         "checkpoint_every": 1, "bc_warmstart_steps": 5, "eval_every": 0,
                         "ppo.critic_warmup_epochs": 0})
    a = tmp_path / "a" / "baseline"
    train("baseline", TrainConfig(run_dir=str(a), epochs=2, **kw), progress=False)
    (a / "summary.json").unlink()  # as if cut off after its second checkpoint
    saved = torch.load(a / "checkpoints" / "latest.pt", weights_only=False)
    assert main(["pack", str(tmp_path / "a"), "--out", str(tmp_path / "p" / "cell.tar.gz")]) == 0  # whole, then
    assert (tmp_path / "p" / "cell.tar.gz").exists()
    assert main(["pack", str(tmp_path / "a"), "--out", str(tmp_path / "p" / "cell.tar.gz"), "--part-mb", "0.3"]) == 0
    assert not (tmp_path / "p" / "cell.tar.gz").exists()  # in parts: no stale whole archive for unpack to prefer
    assert not list((tmp_path / "p").glob("*.partial"))
    out = capsys.readouterr().out.splitlines()[-1]
    assert "portable checkpoints: baseline/checkpoints/latest.pt" in out
    parts = sorted((tmp_path / "p").glob("cell.tar.gz.part*"))
    assert len(parts) >= 2 and all(p.stat().st_size <= 0.3 * 2**20 for p in parts)
    assert main(["unpack", str(tmp_path / "p" / "cell.tar.gz"), "--into", str(tmp_path / "b")]) == 0
    b = tmp_path / "b" / "baseline"
    assert not list((b / "checkpoints").glob("epoch_*.pt"))  # the numbered checkpoints stay behind
    packed = torch.load(b / "checkpoints" / "latest.pt", weights_only=False)
    assert packed["env"]["portable"] and packed["epoch"] == saved["epoch"] == 2
    assert packed["env"]["voc"] == saved["env"]["voc"] and packed["selection"] == saved["selection"]
    for k, v in saved["policy"].items():
        assert torch.equal(packed["policy"][k], v)
    assert (b / "checkpoints" / "latest.pt").stat().st_size < (a / "checkpoints" / "latest.pt").stat().st_size
    # the unpacked run resumes (another folder: run_dir is not a setting) to a larger budget
    s = train("baseline", TrainConfig(run_dir=str(b), epochs=3, **kw), resume=True, progress=False,
              override_config=True)
    assert s["epochs"] == 3
    rows = [json.loads(x) for x in (b / "scalars.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [0, 1, 2]
    # nothing is overwritten: unpacking again into the same folder names the clash
    assert main(["unpack", str(tmp_path / "p" / "cell.tar.gz"), "--into", str(tmp_path / "b")]) == 2
    assert "already holds" in capsys.readouterr().err
    (parts[-1]).unlink()  # a part missing: a clean error, not a traceback
    assert main(["unpack", str(tmp_path / "p" / "cell.tar.gz"), "--into", str(tmp_path / "c")]) == 2
    assert "not a complete fold-warp pack" in capsys.readouterr().err
    assert main(["pack", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.tar.gz")]) == 2
    assert "is not a folder" in capsys.readouterr().err


def test_a_portable_resume_of_a_residual_env_sees_the_fresh_state_s_latent(make_env):
    """The residual's first observation after a portable load carries the latent of the restarted worlds'
    field, not the zeros or the saved run's last latent."""
    import warp as wp

    from fold_warp.env import FoldEnv

    def latent(e):  # a function of the field's current anchor positions (as the encoder is)
        return wp.to_torch(e.field.world_pos).sum(1).repeat(1, 43)[:, :128]

    env = make_env(nworld=3, mode="residual", field=True, random_start=True, seed=1)
    env.latent_fn = latent
    for _ in range(2):
        env.step(torch.zeros(3, env.action_dim))
    port = FoldEnv.portable_state(env.state_dict())
    fresh = make_env(nworld=3, mode="residual", field=True, random_start=True, seed=1)
    fresh.latent_fn = latent
    fresh.load_state_dict(port)
    assert torch.equal(fresh.t, fresh.ep_start)
    assert float(fresh.latent.abs().sum()) > 0
    torch.testing.assert_close(fresh.latent, latent(fresh))
