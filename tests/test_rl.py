"""PPO, the residual composition, the field encoder, exact resume, a short imitator run."""

import json

import numpy as np
import pytest
import torch

from fold_warp.rl.policies import ResidualPolicy
from fold_warp.rl.modules import ActorCritic
from fold_warp.rl.ppo import PPO, PPOConfig
from fold_warp.rl.storage import Rollout


class PointMassReach:
    """x' = x + 0.1 a (2-D, actions in [-1, 1]); reward -|x - goal|; 20-step episodes."""

    def __init__(self, n, seed=0):
        self.n, self.g = n, torch.Generator().manual_seed(seed)
        self.reset_all()

    def reset_all(self):
        self.x = torch.rand(self.n, 2, generator=self.g) * 2 - 1
        self.goal = torch.rand(self.n, 2, generator=self.g) * 2 - 1
        self.t = torch.zeros(self.n, dtype=torch.long)

    def obs(self):
        return torch.cat([self.x, self.goal - self.x], 1)

    def step(self, a):
        self.x = self.x + 0.1 * a.clamp(-1, 1)
        r = -(self.x - self.goal).norm(dim=1)
        self.t += 1
        done = self.t >= 20
        if done.any():
            k = int(done.sum())
            self.x[done] = torch.rand(k, 2, generator=self.g) * 2 - 1
            self.goal[done] = torch.rand(k, 2, generator=self.g) * 2 - 1
            self.t[done] = 0
        return self.obs(), r, done


def _returns(env, policy, episodes=1):
    env.reset_all()
    tot = torch.zeros(env.n)
    for _ in range(20 * episodes):
        _, r, _ = env.step(policy.act(env.obs(), deterministic=True))
        tot += r
    return float(tot.mean() / episodes)


def test_ppo_solves_point_mass_reach():
    torch.manual_seed(0)
    env = PointMassReach(64)
    cfg = PPOConfig(num_envs=64, horizon=20, lr=3e-3, mini_epochs=4, minibatch=320, hidden=(64, 64), init_log_std=-0.5)
    pol = ActorCritic(4, 2, cfg.hidden, cfg.init_log_std)
    algo = PPO(pol, cfg)
    before = _returns(PointMassReach(256, seed=5), pol)
    buf = Rollout(cfg.horizon, 64, 4, 2, "cpu")
    obs = env.obs()
    for _ in range(60):
        buf.k = 0
        for _ in range(cfg.horizon):
            pol.update_norm(obs)
            with torch.no_grad():
                d = pol.dist(obs)
                a = d.sample()
                buf_v = pol.value(obs)
            nobs, r, done = env.step(a)
            buf.add(obs, a, d.log_prob(a).sum(-1), buf_v, r, done)
            obs = nobs
        with torch.no_grad():
            buf.compute_gae(pol.value(obs), cfg.gamma, cfg.gae_lambda)
        algo.update(buf)
    after = _returns(PointMassReach(256, seed=5), pol)
    # random start ~0.9 from the goal: doing nothing scores about -20 * 0.9; reaching it in ~9 steps about -5
    assert before < -12.0 and after > -7.0, (before, after)


def test_residual_policy_starts_at_the_imitator_mean():
    torch.manual_seed(1)
    imit = ActorCritic(20, 6, (32, 32))
    imit.norm.update(torch.randn(100, 20))
    res = ResidualPolicy(imit, 20 + 128, 6, hidden=(32, 32))
    obs = torch.randn(50, 148)
    res.update_norm(obs)
    base = torch.clamp(imit.mean_action(obs[:, :20]), -1, 1)
    assert torch.equal(res.mean_action(obs), base)
    assert all(not p.requires_grad for p in imit.parameters())
    assert any(p.requires_grad for p in res.actor.parameters())


def _toy_fields(n=24, N=48, seed=0):
    rng = np.random.default_rng(seed)
    pos = rng.normal(0, 0.1, (n, N, 3)).astype(np.float32)
    nrm = rng.normal(size=(n, N, 3)).astype(np.float32)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    # contact patches (as contact maps are): the anchors nearest to a random point
    centre = pos[np.arange(n), rng.integers(N, size=n)]
    dist = np.linalg.norm(pos - centre[:, None], axis=-1)
    active = dist <= np.sort(dist, axis=1)[:, [N // 4]]
    # smooth fields (as allocations are): per sample an affine function of position on the active anchors
    A, b = rng.normal(0, 40, (n, 3, 3)), rng.normal(0, 5, (n, 1, 3))
    force = ((np.einsum("sij,snj->sni", A, pos) + b) * active[..., None]).astype(np.float32)
    part = (np.arange(N) % 2).astype(np.int64)
    gen = np.concatenate([force.sum(1), np.cross(pos, force).sum(1), -np.cross(pos, force)[:, part == 0, 2].sum(1)[:, None]], 1)
    return {"pos": pos, "normal": nrm, "force": force, "active": active, "part": part, "gen": gen.astype(np.float32)}


def test_encoder_overfits_and_is_permutation_invariant():
    from fold_warp.field.encoder import dataset_tensors, train_encoder

    ds = _toy_fields()
    model, hist = train_encoder(ds, epochs=300, batch=8, lr=2e-3, seed=0)
    assert hist[-1] < 0.1 * hist[0], (hist[0], hist[-1])
    pos, nrm, force, active, part, gen = dataset_tensors(ds)
    with torch.no_grad():
        z = model(pos, nrm, force, active, part)
        pred = model.decode(z, pos, nrm, part)
        rel = ((pred - force)[active].norm(dim=-1).mean() / force[active].norm(dim=-1).mean()).item()
        perm = torch.randperm(pos.shape[1], generator=torch.Generator().manual_seed(3))
        z2 = model(pos[:, perm], nrm[:, perm], force[:, perm], active[:, perm], part[perm])
    assert rel < 0.65, rel  # mean force error on active anchors relative to their mean force
    torch.testing.assert_close(z2, z, atol=1e-5, rtol=1e-5)


@pytest.fixture(scope="module")
def tiny_train(synth_root, tmp_path_factory):
    from fold_warp.rl import TrainConfig

    base = tmp_path_factory.mktemp("runs")
    kw = dict(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root), device="cpu",
              overrides={"ppo.num_envs": 4, "ppo.minibatch": 32, "ppo.mini_epochs": 1, "ppo.hidden": [32, 32],
                         "checkpoint_every": 1, "bc_warmstart_steps": 50})
    return base, kw, TrainConfig


def test_resumed_run_equals_an_uninterrupted_run(tiny_train):
    from fold_warp.train import train

    base, kw, TrainConfig = tiny_train
    a = TrainConfig(run_dir=str(base / "a"), epochs=3, **kw)
    train("imitator", a, progress=False)
    b = TrainConfig(run_dir=str(base / "b"), epochs=2, **kw)
    train("imitator", b, progress=False)
    b.epochs = 3  # a larger budget on resume: allowed with override_config (run_folder.RESUME_SAFE_KEYS)
    s = train("imitator", b, resume=True, progress=False, override_config=True)
    assert s["epochs"] == 3
    pa = torch.load(base / "a" / "checkpoints" / "policy.pt", weights_only=False)["policy"]
    pb = torch.load(base / "b" / "checkpoints" / "policy.pt", weights_only=False)["policy"]
    for k in pa:
        torch.testing.assert_close(pb[k], pa[k], atol=1e-6, rtol=1e-6)
    with pytest.raises(Exception, match="already holds a run"):
        train("imitator", b, progress=False)


def test_short_imitator_run_beats_the_untrained_policy(tiny_train, synth_root):
    from fold_warp.train import train
    from fold_warp.rl.checkpoint import load_policy
    from fold_warp.rl.setup import setup_run
    from fold_warp.env import EnvConfig, FoldEnv

    base, kw, TrainConfig = tiny_train
    cfg = TrainConfig(run_dir=str(base / "imit"), epochs=3, **kw)
    summary = train("imitator", cfg, progress=False)
    assert json.loads((base / "imit" / "summary.json").read_text())["stage"] == "imitator"
    trained = load_policy(base / "imit" / "checkpoints" / "policy.pt")
    scene, clip, ref = setup_run(cfg, "imitator")

    def score(policy):
        # from the start frames the run trained from (random starts, the run's seed): with 4 worlds the
        # warm start sees 4 stretches of the clip, and the clip's first frames need not be among them
        env = FoldEnv(scene, clip, ref, 4, "cpu", EnvConfig(mode="imitator", field=False, random_start=True,
                                                             seed=cfg.seed))
        tot = 0.0
        obs = env.observations()
        for _ in range(30):
            obs, _, _, info = env.step(policy.act(obs, deterministic=True))
            tot += float(info["terms"]["imitation"].mean() + info["terms"]["joint_ref"].mean())
        return tot / 30

    untrained = ActorCritic(trained.norm.mean.shape[0], trained.actor[-1].out_features, (32, 32))
    assert score(trained) > score(untrained) + 0.1
    assert summary["env_steps"] == 3 * 4 * 16


def test_pipeline_cli(synth_root, tmp_path, capsys):
    from fold_warp.cli import main

    args = ["train", "pipeline", "--hand", "xhand", "--task", "ketchup-30-130-s01-use_01", "--root", str(synth_root),
            "--run-dir", str(tmp_path / "p"), "--device", "cpu", "--epochs", "2", "--json", "ppo.num_envs=4",
            "ppo.minibatch=32", "ppo.mini_epochs=1", "ppo.hidden=[32,32]", "encoder.samples_per_step=1",
            "bc_warmstart_steps=20"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"imitator", "encoder", "residual"}
    assert out["residual"]["epochs"] == 2
    for st in ("imitator", "encoder", "residual"):
        assert (tmp_path / "p" / st / "summary.json").exists() and (tmp_path / "p" / st / "config.yaml").exists()
        assert list((tmp_path / "p" / st / "tb").glob("events.out.tfevents.*"))  # TensorBoard scalars
    lines = (tmp_path / "p" / "residual" / "scalars.jsonl").read_text().splitlines()
    last = json.loads(lines[-1])
    assert {"reward/task", "reward/contact", "loss/policy_loss", "voc/kp_upper", "field/active_anchors"} <= set(last)


def test_evaluation_records_every_frame_and_prescribed_object_tracks(tiny_train):
    """Regression: on the CPU, `.cpu()` of a simulator-state view is the view itself; the evaluation
    once recorded the final state for every frame. In imitator mode the object is prescribed, so the
    zero-assistance metrics must be perfect, and the recorded trajectory must move."""
    import numpy as np

    from fold_warp.eval.evaluate import evaluate
    from fold_warp.export.usd import export_run
    from fold_warp.train import train

    base, kw, TrainConfig = tiny_train
    cfg = TrainConfig(run_dir=str(base / "evalrun"), epochs=1, **kw)
    train("imitator", cfg, progress=False)
    res = evaluate(base / "evalrun", episodes=1, device="cpu")
    agg = res["aggregate"]
    assert agg["sr"] == 1.0 and agg["pos_cm"] < 0.1 and agg["rot_deg"] < 0.5 and not agg["diverged"]
    z = np.load(base / "evalrun" / "eval_frames.npz")
    assert np.ptp(z["pos"][0], axis=0).max() > 0.05  # the object really moves over the clip
    np.testing.assert_allclose(z["pos"][0], z["ref_pos"], atol=1e-3)
    out = export_run(base / "evalrun", base / "r.usda", worlds=(0,), frames=(0, 10))
    assert out.exists() and out.stat().st_size > 1000


def _pool_reference(h, mag, part):
    """The encoder's pooling in its masked form (NumPy): per selection (all, part 0, part 1) the mean,
    the max (-1e4 where empty) and the magnitude-weighted mean (the mean where the weights sum to ~0)."""
    out = []
    for sel in (None, 0, 1):
        m = np.ones(part.shape) if sel is None else (part == sel).astype(np.float64)
        cnt = max(m.sum(), 1.0)
        mean = (h * m[None, :, None]).sum(1) / cnt
        mx = np.where(m[None, :, None] > 0, h, -1e4).max(1)
        w = mag * m[None]
        ws = w.sum(1, keepdims=True)
        wmean = np.where(ws > 1e-9, (h * w[..., None]).sum(1) / np.maximum(ws, 1e-9), mean)
        out += [mean, mx, wmean]
    return np.concatenate(out, -1)


@pytest.mark.parametrize("layout", ["contiguous", "shuffled", "one part empty"])
def test_encoder_pooling_matches_the_masked_reference(layout):
    """The pooling by views / gathers and a batched matmul equals the masked form on random fields,
    whatever the parts' layout (the anchor sampler's contiguous parts, a shuffled order, a part without
    anchors); the encoder's latent through the same head."""
    from fold_warp.field.encoder import FieldEncoder

    rng = np.random.default_rng(7)
    B, N = 5, 37
    part = {"contiguous": (np.arange(N) >= 15), "shuffled": rng.permutation(np.arange(N) >= 15),
            "one part empty": np.zeros(N, bool)}[layout].astype(np.int64)
    pos, nrm = rng.normal(0, 0.05, (B, N, 3)), rng.normal(0, 1, (B, N, 3))
    active = rng.random((B, N)) < 0.4
    force = rng.normal(0, 5, (B, N, 3)) * active[..., None]
    force[0] = 0.0  # a sample without force: the weighted mean falls back to the mean
    t = lambda x, dt=torch.float32: torch.as_tensor(x, dtype=dt)  # noqa: E731
    torch.manual_seed(0)
    enc = FieldEncoder(16, hidden=8)
    with torch.no_grad():
        pt = t(part, torch.long)
        h, mag, _ = enc._features(t(pos), t(nrm), t(force), t(active, torch.bool), pt)
        ref = _pool_reference(h.double().numpy(), mag.double().numpy(), part)
        z = enc(t(pos), t(nrm), t(force), t(active, torch.bool), pt)
        z_ref = enc.head(torch.as_tensor(ref, dtype=torch.float32))
    np.testing.assert_allclose(z.numpy(), z_ref.numpy(), rtol=1e-5, atol=1e-5)
    assert enc._sel_cache[id(pt)][0] is pt  # computed once for this part tensor


def test_encoder_keeps_each_part_tensors_selections_while_another_env_uses_it():
    """One encoder serves the training env and its probe env (two part tensors, alternately): each
    keeps its own selections, so nothing is recomputed (a host read) inside a captured step and a
    gather's index tensor that a CUDA graph reads is never freed (the single-entry cache freed it: the
    H100 learning check of 2026-12-23 died of an out-of-bounds gather)."""
    import gc
    import weakref

    from fold_warp.field.encoder import FieldEncoder

    enc = FieldEncoder(16, hidden=8)
    rng = np.random.default_rng(3)
    parts = [torch.as_tensor(rng.permutation(np.arange(n) >= n // 3).astype(np.int64)) for n in (37, 37)]
    first = enc._selections(parts[0])
    index = weakref.ref(first[1].__defaults__[0])  # the gather's index tensor (a shuffled layout)
    for _ in range(3):
        assert enc._selections(parts[1]) is enc._selections(parts[1])
        gc.collect()
        assert enc._selections(parts[0]) is first and index() is not None
    with torch.no_grad():
        x = torch.randn(2, 37, 4)
        torch.testing.assert_close(first[1](x), x[:, parts[0] == 0])


def test_profile_times_the_paper_ppo_update():
    """`profile train` times the paper's PPO update (its minibatch: half the rollout at any batch size,
    value normalisation, the adaptive rate), not an ad-hoc one."""
    from fold_warp.profiling import paper_ppo_config

    c = paper_ppo_config(4096)
    assert (c.minibatch, c.mini_epochs, c.horizon, c.value_norm, c.lr_schedule) == (32768, 5, 16, True, "adaptive")
    c = paper_ppo_config(8, hidden=(32,))
    assert (c.num_envs, c.minibatch, c.hidden) == (8, 64, (32,))
