"""Issue 25 ("FoLD learns"): what stopped PPO from taking over from the VOC, one test per fix.

Each of these fails on the code before the fix: the imitator fed the dynamic object's errors, the
composed mean clipped, the normaliser moving inside a rollout, the critic on the actor's adapted rate,
the residual's log-std on the final action, no task-reward termination."""

import numpy as np
import pytest
import torch

from fold_warp.env.config import EnvConfig
from fold_warp.env.terminations import Terminations
from fold_warp.rl.modules import ActorCritic
from fold_warp.rl.policies import ResidualPolicy
from fold_warp.rl.ppo import PPO, PPOConfig
from fold_warp.rl.storage import Rollout


# ------------------------------------------------------------------ 1. the imitator's view
def test_imitator_view_is_what_stage_one_showed(make_env):
    """In imitator mode (the object prescribed) the imitator's view equals the native observation the
    imitator trained on, reset steps included; with a dynamic object it shows the reference, not the
    object's real state, and the hands' columns are the real ones."""
    n = None
    env = make_env(nworld=3, mode="imitator", random_start=True, imitator_view=True, field=False)
    for k in range(12):
        obs = env.observations()
        n = obs.shape[1] // 2
        np.testing.assert_allclose(obs[:, n:].numpy(), obs[:, :n].numpy(), atol=2e-5, rtol=1e-5)
        if k == 5:  # reset two worlds mid-rollout: their first step is the reset state's
            env.reset(torch.tensor([True, False, True]))
            continue
        env.step(env.reference_action())
    dyn = make_env(nworld=2, mode="residual", random_start=False, imitator_view=True, field=False,
                   latent_in_obs=False)
    q = dyn.views["qpos"]
    q[:, dyn.obj_q.start:dyn.obj_q.start + 3] += torch.tensor([0.05, 0.0, 0.0])  # the object 5 cm off
    dyn.sim.kinematics()
    obs = dyn.observations()
    n = obs.shape[1] // 2
    real, view = obs[:, :n], obs[:, n:]
    plain = make_env(nworld=2, mode="residual", random_start=False, field=False, latent_in_obs=False)
    assert plain.observations().shape[1] == n  # the view is appended, the native part unchanged
    hands = slice(0, int(len(dyn.finger_qpos)) * 2 + 14)  # finger q, v, wrist pos, quat: the same
    torch.testing.assert_close(real[:, hands], view[:, hands])
    o = hands.stop  # object position: real 5 cm off, the view on the reference
    assert torch.allclose(real[:, o] - view[:, o], torch.full((2,), 0.05), atol=1e-5)
    torch.testing.assert_close(view[:, o:o + 3], dyn.r_pos[dyn.t.long()])


def test_reference_anchors_are_the_prescribed_objects():
    """The reference anchor table equals MuJoCo's anchor positions at each step's reference qpos."""
    import mujoco

    from fold_warp.env.tables import reference_anchors
    from fold_warp.sim.scene import build_scene

    scene = build_scene("allegro", "box", n_anchors=16)
    m = scene.model
    rng = np.random.default_rng(0)
    q = np.tile(scene.home_qpos, (3, 1))
    a = scene.obj_root_qpos
    q[:, a:a + 3] += rng.normal(0, 0.05, (3, 3))
    quat = rng.normal(size=(3, 4))
    q[:, a + 3:a + 7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, scene.obj_hinge_qpos] = [0.0, 0.4, 1.1]
    part = np.asarray(scene.anchors.part)
    body = np.where(part == 0, scene.obj_bodies["top"], scene.obj_bodies["bottom"])
    got = reference_anchors(m, q, body, scene.anchors.pos)
    d = mujoco.MjData(m)
    for k in range(3):
        d.qpos[:] = q[k]
        mujoco.mj_forward(m, d)
        for i in range(len(body)):
            want = d.xpos[body[i]] + d.xmat[body[i]].reshape(3, 3) @ scene.anchors.pos[i]
            np.testing.assert_allclose(got[k, i], want, atol=1e-9)
    assert not np.allclose(got[1], got[2])  # the lid's anchors moved with the hinge


# ------------------------------------------------------------------ 2. the composition's clip
def _residual(native=6, latent=4, act=3, view=False, seed=0):
    torch.manual_seed(seed)
    imit = ActorCritic(native, act, (16,))
    imit.norm.update(torch.randn(64, native))
    with torch.no_grad():
        imit.actor[-1].bias.copy_(torch.tensor([3.0, 0.0, -3.0]))  # saturated imitator means
    obs_dim = native * (2 if view else 1) + latent
    return ResidualPolicy(imit, obs_dim, act, latent_dim=latent, scale=0.1, hidden=(16,), imitator_view=view)


def test_residual_gets_a_gradient_where_the_imitator_saturates():
    res = _residual()
    with torch.no_grad():
        res.actor[-1].bias.fill_(0.5)
    obs = torch.randn(32, 10)
    base = torch.clamp(res.imitator.mean_action(obs[:, :6]), -1, 1)
    mu = res.mean_action(obs)
    torch.testing.assert_close(mu, base + 0.05)  # clip(imitator) + s * residual, not clipped again
    assert (mu[:, 0] > 1.0).all()  # the imitator's part saturated at +1: the sum is left to the env's clip
    mu[:, 0].sum().backward()
    g = res.actor[-1].bias.grad
    assert g[0].item() == pytest.approx(32 * 0.1)  # full gradient through the saturated dimension


def test_residual_reads_the_imitators_view_and_its_std_is_scaled():
    res = _residual(view=True)
    obs = torch.randn(8, 16)
    want = torch.clamp(res.imitator.mean_action(obs[:, -6:]), -1, 1)
    torch.testing.assert_close(res.mean_action(obs), want)  # zero-initialised residual: the view's action
    d = res.dist(obs)
    torch.testing.assert_close(d.stddev, torch.full_like(d.stddev, 0.1))  # s * exp(0): sigma 1 on the residual
    with pytest.raises(ValueError, match="expected 16"):
        ResidualPolicy(res.imitator, 10, 3, latent_dim=4, hidden=(16,), imitator_view=True)


def test_residual_policy_file_round_trip_keeps_the_view(tmp_path):
    from fold_warp.rl.checkpoint import load_run_policy, save_policy

    res = _residual(view=True)
    (tmp_path / "checkpoints").mkdir()
    save_policy(res, tmp_path / "checkpoints" / "policy.pt", "residual", 16, 3, (16,))
    back, _ = load_run_policy(tmp_path)
    assert back.imitator_view and back.obs_dim == 16
    obs = torch.randn(5, 16)
    torch.testing.assert_close(back.mean_action(obs), res.mean_action(obs))


def test_update_with_the_stored_imitator_action_equals_recomputing_it():
    """The rollout stores the frozen imitator's clipped action per transition (``Rollout.base``) and
    the PPO update reads it instead of running the imitator on every minibatch: the same update (the
    weights after it, its statistics) as without the stored action."""
    import copy

    res = _residual()
    g = torch.Generator().manual_seed(1)
    n, H = 32, 4
    bufs = [Rollout(H, n, 10, 3, "cpu") for _ in range(2)]
    for _ in range(H):
        o = torch.randn(n, 10, generator=g)
        with torch.no_grad():
            base = res.base_action(o)
            d = res.dist(o, base)
            a = d.mean + d.stddev * torch.randn(n, 3, generator=g)
            args = (o, a, d.log_prob(a).sum(-1), res.value(o), torch.randn(n, generator=g), torch.zeros(n))
        bufs[0].add(*args, base)
        bufs[1].add(*args)
        torch.testing.assert_close(bufs[0].base[bufs[0].k - 1], torch.clamp(res.imitator.mean_action(o[:, :6]), -1, 1))
    assert bufs[1].base is None and ActorCritic(3, 2).base_action(torch.zeros(1, 3)) is None
    cfg = PPOConfig(num_envs=n, horizon=H, minibatch=32, mini_epochs=2, hidden=(16,))
    out = []
    for buf in bufs:
        buf.compute_gae(torch.zeros(n), 0.99, 0.95)
        pol = copy.deepcopy(res)
        stats = PPO(pol, cfg).update(buf, torch.Generator().manual_seed(2))
        out.append((torch.cat([p.detach().flatten() for p in pol.parameters()]), stats))
    torch.testing.assert_close(out[0][0], out[1][0], atol=1e-6, rtol=1e-6)
    assert out[0][1] == pytest.approx(out[1][1], rel=1e-5, abs=1e-7)
    assert not torch.equal(out[0][0], torch.cat([p.detach().flatten() for p in res.parameters()]))  # it trained


# ------------------------------------------------------------------ 3. normaliser and learning rate
def _buffer(policy, n=64, H=8, obs_dim=3, act_dim=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    buf = Rollout(H, n, obs_dim, act_dim, "cpu")
    for _ in range(H):
        o = torch.randn(n, obs_dim, generator=g) * 5 + 2
        with torch.no_grad():
            d = policy.dist(o)
            a = d.sample()
            buf.add(o, a, d.log_prob(a).sum(-1), policy.value(o), torch.randn(n, generator=g), torch.zeros(n))
    buf.compute_gae(torch.zeros(n), 0.99, 0.95)
    return buf


def test_collect_leaves_the_normaliser_to_the_epoch_end(make_env):
    """A rollout does not move the normaliser, so the old log-probs and the update see the same
    statistics: a critic-only update (actor frozen) measures KL 0 and no clipping (the per-step
    normaliser logged KL 8.9, clip fraction 0.84, at the imitator's first epoch); `update_norm` then
    applies the epoch's observations once."""
    from fold_warp.train.epoch import EpochRecord, collect, update_norm

    env = make_env(nworld=2, mode="baseline", field=False, random_start=True)
    obs = env.observations()
    pol = ActorCritic(obs.shape[1], env.action_dim, (16,))
    pol.update_norm(obs)
    cfg = PPOConfig(num_envs=2, horizon=4, hidden=(16,), mini_epochs=1, minibatch=8, lr_schedule="adaptive")
    buf = Rollout(4, 2, obs.shape[1], env.action_dim, "cpu")
    mean0, count0 = pol.norm.mean.clone(), float(pol.norm.count)
    last = collect(env, pol, buf, EpochRecord(), torch.Generator().manual_seed(0), obs, cfg, 0)
    assert torch.equal(pol.norm.mean, mean0) and float(pol.norm.count) == count0
    with torch.no_grad():
        buf.compute_gae(pol.value(last), cfg.gamma, cfg.gae_lambda)
    stats = PPO(pol, cfg).update(buf, critic_only=True)
    assert stats["approx_kl"] == pytest.approx(0.0, abs=1e-6) and stats["clip_frac"] == 0.0
    update_norm(pol, buf)
    assert float(pol.norm.count) == pytest.approx(count0 + 8)


def test_critic_keeps_the_base_rate_and_the_actor_adapts_per_mini_epoch():
    torch.manual_seed(0)
    pol = ActorCritic(3, 2, (16,))
    cfg = PPOConfig(lr=1e-3, mini_epochs=4, minibatch=64, hidden=(16,), lr_schedule="adaptive", desired_kl=1e-3)
    algo = PPO(pol, cfg)
    algo.opt.param_groups[0]["kl_engaged"] = True  # as after the KL reached half the target once
    algo.cfg.desired_kl = 1.0
    algo.update(_buffer(pol))  # tiny KL against a huge target: the actor's rate rises once per mini-epoch
    assert algo.lr == pytest.approx(1e-3 * 1.5 ** 4)  # 8 minibatches a mini-epoch: x1.5 per mini-epoch, not minibatch
    critic = [g for g in algo.opt.param_groups if g.get("fixed_lr")]
    assert len(critic) == 1 and critic[0]["lr"] == 1e-3
    ids = {id(p) for p in critic[0]["params"]}
    assert ids == {id(p) for p in pol.critic.parameters()}


def test_zero_initialised_residual_keeps_its_base_rate_until_it_moves():
    """A zero-initialised residual's first epochs have KL ~0: the rate stays at its base (it had gone
    3e-4 -> 4.3e-3 in three quickstart epochs); once the KL reached half the target, the schedule adapts
    as usual, and the flag survives the optimiser's state_dict (exact resumes)."""
    res = _residual(native=3, latent=0, act=3)
    cfg = PPOConfig(lr=3e-4, mini_epochs=2, minibatch=128, hidden=(16,), lr_schedule="adaptive", desired_kl=0.5)
    algo = PPO(res, cfg)
    for e in range(3):
        stats = algo.update(_buffer(res, obs_dim=3, act_dim=3, seed=e))
        assert 0 < stats["approx_kl"] < 0.25
    assert algo.lr == 3e-4 and not algo.opt.param_groups[0].get("kl_engaged")
    algo._adapt_lr(0.3)  # the KL reached half the target once: engaged, and no change inside the band
    assert algo.lr == 3e-4
    algo._adapt_lr(0.01)
    assert algo.lr == pytest.approx(4.5e-4)
    again = PPO(_residual(native=3, latent=0, act=3), cfg)
    again.opt.load_state_dict(algo.opt.state_dict())
    assert again.opt.param_groups[0]["kl_engaged"] is True


def test_residual_update_does_not_depend_on_the_scale():
    """The residual's std is scaled with its mean (s * exp(log_std)), so the log-likelihood's gradient
    on the residual network, and so PPO's KL and step, are those of a standalone policy whatever s is:
    with the std on the final action, s = 0.1 shrank the KL 100x and the adaptive rate ran from 3e-4
    to 4.3e-3 in three quickstart epochs chasing it."""
    grads = []
    for scale in (0.1, 1.0):
        res = _residual(native=3, latent=0, act=3)
        res.scale = scale
        with torch.no_grad():
            res.actor[-1].weight.normal_(0, 0.1, generator=torch.Generator().manual_seed(1))
        obs = torch.randn(16, 3, generator=torch.Generator().manual_seed(2))
        eps = torch.randn(16, 3, generator=torch.Generator().manual_seed(3))
        d = res.dist(obs)
        a = (d.mean + d.stddev * eps).detach()
        res.zero_grad()
        res.dist(obs).log_prob(a).sum().backward()
        grads.append(torch.cat([p.grad.flatten() for p in res.actor.parameters()]))
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-4, atol=1e-6)


# ------------------------------------------------------------------ 5. DexMachina's termination
def test_task_reward_termination_every_fifth_step():
    term = Terminations(EnvConfig(task_termination=0.6), imitator=False)
    z = torch.zeros(4)
    info = lambda: {"pos_err": z.clone(), "rot_err_deg": z.clone()}  # noqa: E731
    steps = torch.tensor([5, 5, 7, 10])
    task_sum = torch.tensor([2.9, 3.1, 0.0, 5.9])  # below 0.6 t / above / off the check / below
    done, out = term(torch.full((4,), 20), 100, info(), torch.zeros(4, dtype=torch.bool), torch.zeros(4), steps,
                     task_sum)
    assert done.tolist() == [True, False, False, True] and out["failed"].tolist() == [True, False, False, True]
    assert not out["time_out"][0]  # a failure, not a truncation
    off = Terminations(EnvConfig(), imitator=False)  # the default: off
    done, _ = off(torch.full((4,), 20), 100, info(), torch.zeros(4, dtype=torch.bool), torch.zeros(4), steps, task_sum)
    assert not done.any()
    imit = Terminations(EnvConfig(task_termination=0.6), imitator=True)
    done, _ = imit(torch.full((4,), 20), 100, info(), torch.zeros(4, dtype=torch.bool), torch.zeros(4), steps, task_sum)
    assert not done.any()
    with pytest.raises(Exception, match="task_termination"):
        EnvConfig(task_termination=1.5).validate()


def test_env_ends_a_shut_lid_episode_by_the_task_reward(make_env):
    """The environment feeds the episode's own task-reward sum: with the object pushed far off (task
    reward ~0) but inside the 15 cm / 40 deg thresholds, it ends at the first check."""
    env = make_env(nworld=2, mode="residual", field=False, random_start=False, task_termination=0.6,
                   term_pos=10.0, term_rot=3.2)
    for g in (env.kp_gain, env.kv_gain, env.force_range):  # no VOC: nothing pulls the object back
        g.zero_()
    q = env.views["qpos"]
    q[:, env.obj_q.start:env.obj_q.start + 3] += torch.tensor([0.0, 0.0, 0.3])
    env.sim.kinematics()
    ends = []
    for k in range(6):
        _, _, done, info = env.step(env.reference_action())
        ends.append(bool(done[0]))
    assert ends.index(True) == 4  # the fifth step's check
    assert info["failed"].dtype == torch.bool


# ------------------------------------------------------------------ 4. the VOC's controller in the env
def test_env_applies_the_configured_voc_controller(make_env):
    """FoldEnv's assistance is VOCConfig.controller's (the default "scaled": the full-gain stable PD
    times the level, so the lid's assistance falls with the level), not always the gain-scaled PD."""
    from fold_warp.env.assistance import voc_force
    from fold_warp.sim.voc import VOCConfig

    assert VOCConfig().controller == "scaled"
    env = make_env(nworld=2, mode="residual", field=False, random_start=False, hands_away=True)
    env.kp_gain[:], env.kv_gain[:] = 20.0, 1.25  # level 0.25
    q = env.views["qpos"]
    q[:, env.obj_q.start + 2] += 0.02  # off the reference: the PD acts (on it, only the feed-forward does)
    q[:, env.hinge_q] += 0.2
    env.sim.kinematics()
    obj = type(env.object_state())(*(x.clone() for x in env.object_state()))
    tn = torch.clamp(env.t.long() + 1, max=env.T - 1)
    g = float(-env.scene.model.opt.gravity[2])
    args = (env, obj, tn, env.kp_gain, env.kv_gain, env.force_range, 80.0, g)
    want = voc_force(*args, "scaled", 5.0)
    full = voc_force(env, obj, tn, torch.full((2,), 80.0), torch.full((2,), 5.0), env.force_range, 80.0, g, "scaled",
                     5.0)
    torch.testing.assert_close(want, 0.25 * full)
    env.step(env.reference_action())
    torch.testing.assert_close(env.views["qfrc_applied"][:, env.voc_dofs], want)
    assert not torch.allclose(want, voc_force(*args, "stable_pd"))


# ------------------------------------------------------------------ 6. the curriculum's dial-back
def test_dial_back_reads_the_steps_run_not_the_clip_step_reached():
    """Random-start episodes that start late and fail at once reach a late clip step but run a few
    steps: the dial-back fires on the steps run (it read the clip step and never fired)."""
    from fold_warp.sim.voc import VOCConfig, VOCCurriculum

    cur = VOCCurriculum(200, VOCConfig(wait_epochs=0, min_spacing=1, rollback_epochs=50), episode_steps=400)
    good = dict(task=[0.9] * 30, contact=[0.5] * 30, imitation=[0.5] * 30, joint_ref=[0.5] * 30)
    cur.add_episodes(**good, length=[399] * 30, steps=[250] * 30)
    assert cur.update(0) == "decay"
    bad = dict(task=[0.1] * 30, contact=[0.5] * 30, imitation=[0.5] * 30, joint_ref=[0.5] * 30)
    events = []
    for e in range(1, 80):
        cur.add_episodes(**bad, length=[350] * 30, steps=[10] * 30)
        events.append(cur.update(e))
    assert events.count("rollback") == 1 and cur.kp_hi == 80.0
    old = VOCCurriculum(200, VOCConfig(wait_epochs=0, min_spacing=1, rollback_epochs=50), episode_steps=400)
    old.add_episodes(**good, length=[399] * 30)  # no `steps`: the clip step stands in (older callers)
    assert old.update(0) == "decay" and list(old.stats["steps"]) == [399.0] * 30
    state = cur.state_dict()
    del state["stats"]["steps"]  # a checkpoint written before `steps` existed still loads
    again = VOCCurriculum(200)
    again.load_state_dict(state)
    assert list(again.stats["steps"]) == list(again.stats["length"])


def test_observation_layout_in_one_place(make_env):
    """observation_dim / native_dim / imitator_columns describe FoldEnv's columns [native, latent,
    imitator's view], as the policy, the trainer and the replay read them."""
    from fold_warp.env.observations import imitator_columns, native_dim, observation_dim

    plain = make_env(nworld=2, mode="residual", field=False, latent_in_obs=False)
    n = plain.obs_dim
    for view, latent in ((False, True), (True, True), (True, False)):
        env = make_env(nworld=2, mode="residual", field=False, imitator_view=view, latent_in_obs=latent)
        L = env.config.latent_dim if latent else 0
        obs = env.observations()
        assert obs.shape[1] == observation_dim(n, L, view) and native_dim(obs.shape[1], L, view) == n
        want = obs[:, n + L:] if view else obs[:, :n]
        assert torch.equal(imitator_columns(obs, n, view), want)
