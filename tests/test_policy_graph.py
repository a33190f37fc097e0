"""The rollout's policy step (``fold_warp.rl.policy_graph``): the same numbers as the rollout's old
inline code, a storage key that changes exactly when a captured graph would read the wrong tensors,
and (GPU) the captured step against the eager one across a PPO update and a normaliser update."""

import pytest
import torch

from fold_warp.rl.modules import ActorCritic, RunningNorm
from fold_warp.rl.policies import ResidualPolicy
from fold_warp.rl.policy_graph import PolicyStepGraph, policy_step, storage_key
from fold_warp.rl.ppo import PPO, PPOConfig
from fold_warp.rl.storage import Rollout


def _residual(device="cpu", native=20, act=6):
    torch.manual_seed(3)
    imit = ActorCritic(native, act, (32, 32))
    imit.norm.update(torch.randn(200, native))
    res = ResidualPolicy(imit, native + 128, act, hidden=(32, 32), init_log_std=0.5)
    res.update_norm(torch.randn(200, native + 128))
    with torch.no_grad():  # a residual that has moved off its zero initialisation
        res.actor[-1].weight.normal_(0.0, 0.1)
    return res.to(device)


def _inline_step(policy, obs, noise):
    """The rollout's policy step as `train.epoch.collect` wrote it before `policy_step`."""
    base = policy.base_action(obs)
    d = policy.dist(obs, base)
    a = d.mean + d.stddev * noise
    return a, d.log_prob(a).sum(-1), policy.value(obs), base


@pytest.mark.parametrize("kind", ["residual", "actor_critic"])
def test_policy_step_equals_the_rollouts_inline_step(kind):
    pol = _residual() if kind == "residual" else ActorCritic(20, 6, (32, 32), -0.5)
    obs, noise = torch.randn(64, 148 if kind == "residual" else 20), torch.randn(64, 6)
    with torch.no_grad():
        got, ref = PolicyStepGraph(pol, enabled=True)(obs, noise), _inline_step(pol, obs, noise)  # CPU: eager
    for g, r in zip(got, ref):
        assert (g is None and r is None) or torch.equal(g, r)
    assert (got[3] is None) == (kind != "residual")


def test_the_policy_step_never_validates_its_distribution():
    """torch's Normal checks its mean for NaN by reading it back to the host: a synchronisation in every
    eager rollout step, and inside a CUDA graph capture an invalidated capture (the first H200 run of
    ``ppo.policy_graph`` stayed eager for it). The policy step skips the check; `dist` keeps it."""
    pol = _residual()
    obs = torch.randn(8, 148)
    obs[2, 0] = float("nan")
    with torch.no_grad():
        a, logp, v, base = policy_step(pol, obs, torch.randn(8, 6))
        assert torch.isnan(a[2]).all() and torch.isfinite(a[[0, 1, 3]]).all()
        with pytest.raises(ValueError, match="loc"):
            pol.dist(obs)


def test_storage_key_stays_through_updates_and_changes_when_a_tensor_moves():
    """A captured graph reads tensors at fixed addresses: the optimiser updates parameters in place and
    the normalisers their statistics (the key, and so the graph, stays: the normaliser once rebound them,
    so the graph was captured again after every epoch); load_state_dict copies in place; a rebound
    buffer and the inputs' shapes change the key."""
    pol = _residual()
    obs, noise = torch.randn(32, 148), torch.randn(32, 6)
    key = storage_key(pol, obs, noise)
    cfg = PPOConfig(num_envs=32, horizon=4, mini_epochs=1, minibatch=64, hidden=(32, 32))
    algo = PPO(pol, cfg)
    buf = Rollout(4, 32, 148, 6, "cpu")
    for _ in range(4):
        with torch.no_grad():
            a, logp, v, base = policy_step(pol, obs, noise)
        buf.add(obs, a, logp, v, torch.randn(32), torch.zeros(32), base)
    buf.compute_gae(torch.zeros(32), 0.99, 0.95)
    w0 = pol.actor[0].weight.clone()
    algo.update(buf)
    assert not torch.equal(pol.actor[0].weight, w0)  # the update moved the actor ...
    assert storage_key(pol, obs, noise) == key  # ... in place
    pol.load_state_dict(pol.state_dict())
    assert storage_key(pol, obs, noise) == key
    norm = next(m for m in pol.modules() if isinstance(m, RunningNorm) and m.mean.shape[0] == 148 and not m.frozen)
    m0, v0 = norm.mean.clone(), norm.var.clone()
    pol.update_norm(torch.randn(50, 148) + 3.0)
    assert not torch.equal(norm.mean, m0) and not torch.equal(norm.var, v0)  # the statistics moved ...
    assert storage_key(pol, obs, noise) == key  # ... in place
    norm.var = norm.var.clone()  # a rebound buffer: captured again
    assert storage_key(pol, obs, noise) != key
    key = storage_key(pol, obs, noise)
    assert storage_key(pol, obs[:16], noise[:16]) != key


def test_running_norm_updates_in_place_to_the_moments_of_all_its_data():
    """Chan's parallel update, in place, against NumPy's moments of every batch seen together with the
    initial prior (mean 0, variance 1, weight 1e-4)."""
    import numpy as np

    norm = RunningNorm(4)
    ptrs = [t.data_ptr() for t in (norm.mean, norm.var, norm.count)]
    g = torch.Generator().manual_seed(3)
    batches = [torch.randn(n, 4, generator=g, dtype=torch.float64).float() * s + o
               for n, s, o in ((7, 1.0, 0.0), (50, 3.0, 2.0), (1, 1.0, -5.0), (200, 0.5, 1.0))]
    for b in batches:
        norm.update(b)
    assert [t.data_ptr() for t in (norm.mean, norm.var, norm.count)] == ptrs
    x = np.concatenate([b.numpy().astype(np.float64) for b in batches])
    w0, n = 1e-4, len(x)
    mean = x.sum(0) / (n + w0)  # the prior's mean is 0
    var = (w0 * (1.0 + mean ** 2) + ((x - mean) ** 2).sum(0)) / (n + w0)
    np.testing.assert_allclose(norm.mean.numpy(), mean, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(norm.var.numpy(), var, rtol=1e-4, atol=1e-5)
    assert float(norm.count) == pytest.approx(n + w0)


def test_the_policy_graph_is_off_by_default_and_eager_on_the_cpu():
    pol = _residual()
    assert PPOConfig().policy_graph is False
    step = PolicyStepGraph(pol, enabled=True)
    step(torch.randn(8, 148), torch.randn(8, 6))
    assert step.graph is None and step.replays == 0 and step.status() == "not captured yet"
    assert PolicyStepGraph(pol).status() == "eager"


def test_a_resume_may_turn_the_policy_graph_on():
    from fold_warp.rl.run_folder import is_safe_key

    assert is_safe_key("ppo.policy_graph") and not is_safe_key("ppo.lr")


@pytest.mark.gpu
def test_captured_policy_step_matches_eager_across_updates():
    """On a GPU: the captured policy step equals the eager one (1e-5) at every call of three 'epochs',
    with a PPO update (in place: the same graph) and a normaliser update (rebound: captured again)
    between them; every output survives the next replay."""
    if not torch.cuda.is_available():
        pytest.skip("no CUDA device")
    pol = _residual("cuda")
    step = PolicyStepGraph(pol, enabled=True)
    obs = torch.randn(256, 148, device="cuda")
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")  # the eager step must not read back to the host either
    try:
        policy_step(pol, obs, torch.randn_like(obs[:, :6]))
    finally:
        torch.cuda.set_sync_debug_mode(0)
    cfg = PPOConfig(num_envs=256, horizon=4, mini_epochs=1, minibatch=512, hidden=(32, 32))
    algo = PPO(pol, cfg)
    gen = torch.Generator(device="cuda").manual_seed(0)
    for epoch in range(3):
        buf = Rollout(4, 256, 148, 6, "cuda")
        kept = None
        for _ in range(4):
            obs = torch.randn(256, 148, device="cuda", generator=gen)
            noise = torch.randn(256, 6, device="cuda", generator=gen)
            got = step(obs, noise)
            if kept is not None:
                assert all(torch.equal(x, y) for x, y in zip(kept[0], kept[1]))
            kept = (got, tuple(x.clone() for x in got))
            with torch.no_grad():
                ref = policy_step(pol, obs, noise)
            for g, r in zip(got, ref):
                torch.testing.assert_close(g, r, rtol=1e-5, atol=1e-5)
            buf.add(obs, *got[:3], torch.randn(256, device="cuda", generator=gen), torch.zeros(256, device="cuda"),
                    got[3])
        buf.compute_gae(torch.zeros(256, device="cuda"), 0.99, 0.95)
        algo.update(buf, gen)
        pol.update_norm(buf.obs.reshape(-1, 148))
    assert step.failed is None and step.captures == 3 and step.replays == 12, step.status()
