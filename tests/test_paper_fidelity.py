"""FoLD as the paper specifies it (issue 17): each test fails on the round-1 code.

Motion-term history per world, the imitator's inputs equal in both stages, selection on unassisted
episodes, one contact threshold, PPO's stabilisers (time-out bootstrap, adaptive KL, value
normalisation), the VOC schedule's units and immediate gain updates, the joint-reference and
imitation terms on what the paper names, no warm start for the baseline by default."""

import numpy as np
import pytest
import torch

from fold_warp.rl.modules import ActorCritic
from fold_warp.rl.ppo import PPO, PPOConfig
from fold_warp.rl.storage import Rollout
from fold_warp.sim import rewards as R
from fold_warp.sim.voc import VOCCurriculum


def _actions(env, k, seed=0):
    g = torch.Generator().manual_seed(seed + k)
    return (env.reference_action() + 0.3 * (torch.rand(env.nworld, env.action_dim, generator=g) * 2 - 1)).clamp(-1, 1)


def test_reset_of_one_world_leaves_the_others_motion_term(make_env):
    """Round 1 cleared every world's motion history whenever any world reset (term exactly 1)."""
    a = make_env(mode="residual", field=False, early_termination=False)
    b = make_env(mode="residual", field=False, early_termination=False)
    for k in range(3):
        a.step(_actions(a, k))
        b.step(_actions(b, k))
    mask = torch.zeros(8, dtype=torch.bool)
    mask[3] = True
    b.reset(mask)
    _, _, _, ia = a.step(_actions(a, 3))
    _, _, _, ib = b.step(_actions(b, 3))
    ma, mb = ia["terms"]["motion"], ib["terms"]["motion"]
    assert ma[5].item() < 0.999  # the term carries signal under perturbed actions
    torch.testing.assert_close(mb[5], ma[5], atol=1e-6, rtol=0)
    assert mb[3].item() != pytest.approx(ma[3].item(), abs=1e-6)  # world 3 restarted from its reset state


def test_imitator_sees_the_same_inputs_in_both_stages(make_env):
    """Round 1: the tip-distance feature was to the object origin in stage 1, to the nearest anchor
    (from the field) in stage 2."""
    imit = make_env(mode="imitator", field=False, nworld=2)
    res = make_env(mode="residual", field=True, nworld=2)
    oi, orr = imit.observations(), res.observations()
    assert orr.shape[1] == oi.shape[1] + 128
    torch.testing.assert_close(orr[:, :oi.shape[1]], oi, atol=1e-6, rtol=0)
    # the feature is a distance to the object's surface: a numpy reference over the anchors
    _, tips, _, _ = imit.hand_state()
    anchors = imit.anchor_world().numpy()
    tips = tips.reshape(2, -1, 3).numpy()
    d = np.linalg.norm(tips[:, :, None] - anchors[:, None], axis=-1).min(-1)
    n_tip = tips.shape[1]
    feat = oi[:, -1 - n_tip:-1].numpy()
    np.testing.assert_allclose(feat, d, atol=1e-5)
    assert d.min() < 0.05  # the reference grasp is near the surface, far nearer than the object origin


def test_anchor_world_matches_the_field_pipeline(make_env):
    env = make_env(mode="residual", field=True, nworld=3,
               field_config={"anchor_articulation": "current"})
    for k in range(4):
        env.step(_actions(env, k))
    env.field.compute()
    import warp as wp

    torch.testing.assert_close(env.anchor_world(), wp.to_torch(env.field.world_pos), atol=2e-5, rtol=0)


def test_voc_gains_follow_the_schedule_at_once_and_mark_assisted_episodes(env_setup, make_env):
    cur = VOCCurriculum(env_setup[1].demo.T, episode_steps=env_setup[1].n_steps)
    env = make_env(mode="residual", field=False, voc=cur, nworld=4)
    assert (env.kp_gain == 80.0).all() and env.assisted.all()
    cur._set_zero(10, "forced_zero")
    env.apply_voc_gains()  # zero is zero for every running episode, immediately
    assert (env.kp_gain == 0).all() and (env.kv_gain == 0).all() and (env.force_range == 0).all()
    _, _, _, info = env.step(env.reference_action())
    assert info["episode_assisted"].all()  # these episodes had help earlier: not for selection
    env.reset()
    _, _, _, info = env.step(env.reference_action())
    assert not info["episode_assisted"].any()
    # a decay redraws within the new bounds for every world
    cur2 = VOCCurriculum(200)
    env2 = make_env(mode="residual", field=False, voc=cur2, nworld=64)
    cur2.kp_hi, cur2.kp_lo = 72.0, 57.6
    env2.apply_voc_gains()
    assert env2.kp_gain.min() >= 57.6 - 1e-4 and env2.kp_gain.max() <= 72.0 + 1e-4 and env2.kp_gain.std() > 1.0


def test_voc_length_threshold_counts_control_steps():
    """Round 1 compared 60 Hz episode lengths with the source frame count (30 fps)."""
    frames, steps = 100, 199  # a 100-frame clip at 30 fps is 199 control steps
    cur = VOCCurriculum(frames, episode_steps=steps)
    n = 30
    cur.add_episodes(task=[0.7] * n, contact=[0.05] * n, imitation=[0.05] * n, joint_ref=[0.05] * n,
                     length=[150] * n)  # > frames - 2 but far from the clip's end
    assert cur.update(100) is None
    cur.add_episodes(task=[0.7] * n, contact=[0.05] * n, imitation=[0.05] * n, joint_ref=[0.05] * n,
                     length=[steps - 1] * n)
    assert cur.update(101) == "decay"
    assert VOCCurriculum(frames).forced_zero == 4000  # the budget groups stay in source frames


def test_joint_reference_on_achieved_positions_and_imitation_on_fingertips(make_env):
    env = make_env(mode="residual", field=False, nworld=3)
    a = _actions(env, 0)
    _, _, _, info = env.step(a)
    tt = env.t.long()
    q = env.views["qpos"][:, env.finger_act_qpos]
    expect = torch.exp(-500.0 * 0.5 * (q - env.r_finger_ctrl[tt]) ** 2 / env.joint_ranges).mean(-1)
    torch.testing.assert_close(info["terms"]["joint_ref"], expect, atol=1e-6, rtol=0)
    ctrl = torch.cat([env.views["ctrl"][:, fa] for fa in env.finger_act], 1)
    on_targets = torch.exp(-500.0 * 0.5 * (ctrl - env.r_finger_ctrl[tt]) ** 2 / env.joint_ranges).mean(-1)
    assert (on_targets - expect).abs().max() > 1e-3  # the two definitions really differ here
    kp, tips, wpos, wquat = env.hand_state()
    imi = R.imitation_reward(wpos, wquat, tips, env.r_wrist_pos[tt], env.r_wrist_quat[tt], env.r_tips[tt],
                             torch.ones(tips.shape[1:3], dtype=torch.bool))
    torch.testing.assert_close(info["terms"]["imitation"], imi, atol=1e-6, rtol=0)
    kp_env = make_env(mode="residual", field=False, nworld=3, imitation_points="keypoints",
                  joint_ref_on="targets")
    _, _, _, info2 = kp_env.step(a)
    torch.testing.assert_close(info2["terms"]["joint_ref"], on_targets, atol=1e-6, rtol=0)


def test_time_out_bootstrap_makes_truncation_not_terminal():
    """Constant reward 1, a critic that knows V = 1 / (1 - gamma): a truncated step's return is
    r + gamma V(final), a terminal one's is r."""
    gamma, V = 0.9, 10.0
    buf = Rollout(1, 2, 1, 1, "cpu")
    time_out = torch.tensor([True, False])
    done = torch.tensor([True, True])
    r = torch.ones(2) + gamma * V * time_out.float()  # what the runner stores for a time-out
    buf.add(torch.zeros(2, 1), torch.zeros(2, 1), torch.zeros(2), torch.full((2,), V), r, done)
    buf.compute_gae(torch.full((2,), V), gamma, 0.95)
    torch.testing.assert_close(buf.ret[0], torch.tensor([V, 1.0]))


def _rollout_of(pol, n=256, H=4, scale=100.0, seed=0):
    g = torch.Generator().manual_seed(seed)
    buf = Rollout(H, n, 3, 2, "cpu")
    for _ in range(H):
        obs = torch.randn(n, 3, generator=g)
        with torch.no_grad():
            d = pol.dist(obs)
            a = d.mean + d.stddev * torch.randn(n, 2, generator=g)
            buf.add(obs, a, d.log_prob(a).sum(-1), pol.value(obs), scale + obs[:, 0], torch.zeros(n, dtype=torch.bool))
    buf.compute_gae(torch.full((n,), scale * 4), 0.9, 0.95)
    return buf


def test_value_normalisation_fits_large_returns():
    """Returns of a few hundred: the clipped value loss moves raw values 0.2 per update, so only a
    normalised critic gets there in a few updates."""
    def fit(value_norm):
        torch.manual_seed(0)
        cfg = PPOConfig(lr=1e-3, mini_epochs=4, minibatch=256, hidden=(32,), value_norm=value_norm)
        pol = ActorCritic(3, 2, cfg.hidden)
        algo = PPO(pol, cfg)
        for k in range(15):
            algo.update(_rollout_of(pol, seed=k))
        buf = _rollout_of(pol, seed=99)
        rel = ((pol.value(buf.obs.reshape(-1, 3)) - buf.ret.reshape(-1)).abs().mean() / buf.ret.abs().mean()).item()
        return pol, buf, rel

    pol, buf, rel = fit(True)
    assert pol.value_norm.stats.mean.item() == pytest.approx(buf.ret.mean().item(), rel=0.1)
    assert rel < 0.15, rel
    _, _, rel_raw = fit(False)
    assert rel_raw > 0.5, rel_raw


def test_adaptive_learning_rate_follows_the_kl():
    torch.manual_seed(0)
    cfg = PPOConfig(lr=1e-2, mini_epochs=5, minibatch=64, hidden=(32,), lr_schedule="adaptive", desired_kl=1e-4,
                    clip=10.0)
    pol = ActorCritic(3, 2, cfg.hidden)
    algo = PPO(pol, cfg)
    algo.update(_rollout_of(pol))
    assert algo.lr < 1e-2 / 1.4  # large steps: KL above 2 x desired, the rate came down
    cfg2 = PPOConfig(lr=1e-5, mini_epochs=2, minibatch=256, hidden=(32,), lr_schedule="adaptive", desired_kl=1.0)
    algo2 = PPO(ActorCritic(3, 2, cfg2.hidden), cfg2)
    algo2.opt.param_groups[0]["kl_engaged"] = True  # the rate rises only once the KL has reached half the target
    algo2.update(_rollout_of(algo2.policy))
    assert algo2.lr > 1e-5 * 1.4  # tiny steps: the rate went up


def test_critic_only_update_leaves_the_actor():
    torch.manual_seed(0)
    cfg = PPOConfig(lr=1e-2, mini_epochs=2, minibatch=256, hidden=(32,))
    pol = ActorCritic(3, 2, cfg.hidden)
    algo = PPO(pol, cfg)
    actor0 = [p.clone() for p in pol.actor.parameters()]
    critic0 = [p.clone() for p in pol.critic.parameters()]
    algo.update(_rollout_of(pol), critic_only=True)
    assert all(torch.equal(a, b) for a, b in zip(actor0, pol.actor.parameters()))
    assert any(not torch.equal(a, b) for a, b in zip(critic0, pol.critic.parameters()))


def test_one_contact_threshold_for_the_dataset_and_the_online_field():
    import inspect

    from fold_warp.field import dataset
    from fold_warp.field.force_field import FieldConfig
    from fold_warp.rl.preset import load_preset

    for name in ("paper", "quickstart"):
        assert FieldConfig(**load_preset(name)["field"]).contact_threshold == FieldConfig().contact_threshold
    sig = inspect.signature(dataset.build_field_dataset)
    assert sig.parameters["threshold"].default is None  # None = FieldConfig's: the online field's


def test_window_selection_ignores_assisted_episodes():
    from fold_warp.train.epoch import EpochRecord

    rec = EpochRecord()
    W = 3
    for k in range(2):
        done = torch.tensor([k == 1, True, False])
        info = {"terms": {"task": torch.ones(W)}, "episode_return": torch.tensor([5.0, 7.0 + k, 1.0]),
                "episode_end": torch.tensor([20, 30, 5]), "episode_length": torch.tensor([10, 15, 5]),
                "episode_assisted": torch.tensor([False, k == 0, True]),
                "episode_terms": {t: torch.full((W,), 2.0) for t in EpochRecord.TERMS}}
        rec.add(info, done)
    eps = rec.finished()
    np.testing.assert_allclose(eps["return"], [7.0, 5.0, 8.0])  # time order: step 0 world 1, step 1 worlds 0, 1
    np.testing.assert_array_equal(eps["assisted"], [True, False, False])
    np.testing.assert_allclose(eps["return"][~eps["assisted"]], [5.0, 8.0])
    np.testing.assert_allclose(eps["end"], [30, 20, 30])


@pytest.fixture(scope="module")
def stage1(synth_root, tmp_path_factory):
    """A 1-epoch imitator and a small encoder beside it (the inputs of every stage-2 run)."""
    from fold_warp.train import TrainConfig, train

    base = tmp_path_factory.mktemp("fidelity")
    kw = dict(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root), device="cpu",
              overrides={"ppo.num_envs": 4, "ppo.minibatch": 32, "ppo.mini_epochs": 1, "ppo.hidden": [32, 32],
                         "checkpoint_every": 1, "bc_warmstart_steps": 20, "encoder.samples_per_step": 1})
    train("imitator", TrainConfig(run_dir=str(base / "imitator"), epochs=1, **kw), progress=False)
    train("encoder", TrainConfig(run_dir=str(base / "encoder"), epochs=2, **kw), progress=False)
    return base, kw, TrainConfig


def test_ablation_without_voc_gets_the_whole_budget(stage1):
    """Round 1: the no-VOC ablation 'reached zero' at epoch 0 and stopped after `after_zero_epochs`."""
    from fold_warp.train import train

    base, kw, TrainConfig = stage1
    ov = {**kw["overrides"], "after_zero_epochs": 1, "forced_zero_epoch": 0}
    s = train("residual-novoc", TrainConfig(run_dir=str(base / "residual-novoc"), epochs=3, **{**kw, "overrides": ov}),
              progress=False)
    assert s["epochs"] == 3
    s = train("residual", TrainConfig(run_dir=str(base / "residual"), epochs=3, **{**kw, "overrides": ov}),
              progress=False)
    assert s["epochs"] == 1 and s["voc_zero_epoch"] == 0  # VOC forced to zero at 0: e0 + 1 epochs
    assert s["step_mode"] == "eager"  # the summary says how the step ran (on CUDA: captured, or why not)


def test_baseline_has_no_warm_start_unless_asked(stage1):
    from fold_warp.train import train

    base, kw, TrainConfig = stage1
    s = train("baseline", TrainConfig(run_dir=str(base / "baseline"), epochs=1, **kw), progress=False)
    assert s["bc_warmstart_steps"] == 0
    ov = {**kw["overrides"], "bc_warmstart_stages": ["imitator", "baseline"]}
    s = train("baseline", TrainConfig(run_dir=str(base / "baseline-bc"), epochs=1, **{**kw, "overrides": ov}),
              progress=False)
    assert s["bc_warmstart_steps"] == 20


def test_missing_encoder_is_an_error_naming_the_file(stage1, tmp_path):
    from fold_warp.train import train
    from fold_warp.errors import TrainError

    base, kw, TrainConfig = stage1
    cfg = TrainConfig(run_dir=str(tmp_path / "residual"), epochs=1, imitator_run=str(base / "imitator"),
                      encoder_run=str(tmp_path / "nowhere"), **kw)
    with pytest.raises(TrainError, match=r"nowhere/encoder\.pt.*train encoder"):
        train("residual", cfg, progress=False)


def test_latent_after_an_auto_reset_describes_the_new_state(make_env):
    """The field and latent are computed after the resets: a reset world's next observation carries
    its new state's latent, not the previous episode's last one."""
    import warp as wp

    env = make_env(mode="residual", field=True, nworld=4, early_termination=False)
    env.latent_fn = lambda e: wp.to_torch(e.field.world_pos).sum(1).repeat(1, 43)[:, :128]  # noqa: E731
    for k in range(3):
        env.step(_actions(env, k))
    env.views["qvel"][2, 0] = float("nan")  # world 2 resets in the next step
    obs, _, done, _ = env.step(_actions(env, 3))
    assert done[2] and int(env.t[2]) == 0
    fresh = env.refresh_latent()
    torch.testing.assert_close(obs[:, -128:], fresh[:, -128:], atol=1e-5, rtol=0)
    torch.testing.assert_close(obs, fresh, atol=1e-5, rtol=0)


def test_zero_assistance_probe_logs_the_learning_curve(stage1):
    """`eval_every`: the current policy's zero-assistance rollout in scalars.jsonl; for a zero-init
    residual after a critic-only epoch it is exactly the replay (the imitator on the dynamic object)."""
    import json

    from fold_warp.eval.evaluate import evaluate
    from fold_warp.train import train

    base, kw, TrainConfig = stage1
    ov = {**kw["overrides"], "eval_every": 1, "ppo.critic_warmup_epochs": 1}
    train("residual", TrainConfig(run_dir=str(base / "probe" / "residual"), epochs=1, imitator_run=str(base / "imitator"),
                                  encoder_run=str(base / "encoder"), **{**kw, "overrides": ov}), progress=False)
    rows = [json.loads(x) for x in (base / "probe" / "residual" / "scalars.jsonl").read_text().splitlines()]
    assert {"eval/sr", "eval/pos_cm", "eval/rot_deg", "eval/joint_deg"} <= set(rows[0])
    res = evaluate(base / "probe" / "residual", episodes=1, device="cpu")
    assert rows[0]["eval/sr"] == pytest.approx(res["replay"]["aggregate"]["sr"], abs=1e-6)
    assert rows[0]["eval/pos_cm"] == pytest.approx(res["replay"]["aggregate"]["pos_cm"], rel=1e-4)


@pytest.mark.parametrize("stale", [False, True], ids=["consistent", "static-buffer"])
def test_the_critic_warmup_checks_that_the_rollout_is_what_the_policy_saw(stage1, monkeypatch, caplog, stale):
    """With the actor frozen the update's KL is ~0 unless the stored rollout is not what the policy
    acted on. `static-buffer` replays the H100 bug of 2026-12-23: every step returns one observation
    tensor that the next step overwrites (the captured step's static output buffer), so each stored
    observation is the next step's: the run warns and its summary's `frozen_actor_kl_max` says so."""
    import logging

    from fold_warp.env import FoldEnv
    from fold_warp.train import train

    if stale:
        step = FoldEnv.step

        def static_step(self, actions):
            obs, r, done, info = step(self, actions)
            buf = self.__dict__.setdefault("_static_obs", obs.clone())
            buf.copy_(obs)
            return buf, r, done, info

        monkeypatch.setattr(FoldEnv, "step", static_step)
    base, kw, TrainConfig = stage1
    ov = {**kw["overrides"], "ppo.critic_warmup_epochs": 2, "bc_warmstart_steps": 0}
    with caplog.at_level(logging.WARNING, logger="fold_warp.train.runner"):
        s = train("imitator", TrainConfig(run_dir=str(base / f"frozen_kl_{stale}"), epochs=2, **{**kw, "overrides": ov}),
                  progress=False)
    warned = [r for r in caplog.records if "the actor is frozen" in r.getMessage()]
    if stale:
        assert s["frozen_actor_kl_max"] > 1e-3 and len(warned) == 1
    else:
        assert s["frozen_actor_kl_max"] < 1e-6 and not warned
