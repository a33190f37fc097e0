"""The torch half of training on a device, without Warp or MuJoCo installed: the checkpoint's RNG
round trip through a GPU `map_location` (issue 12's `TypeError: RNG state must be a torch.ByteTensor`)
and one PPO update at the paper's batch (4096 worlds x 16 steps, minibatch 32768, 5 mini-epochs,
hidden 512-256-128), timed. Needs only torch and numpy, so it runs on a device whose wheels are not
installed yet:

    PYTHONPATH=. python benchmarks/device/torch_smoke.py --device cuda --out smoke.json
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from fold_warp.rl.checkpoint import atomic_save, rng_state, set_rng_state
from fold_warp.rl.modules import ActorCritic
from fold_warp.rl.ppo import PPO, PPOConfig
from fold_warp.rl.storage import Rollout


def _draws(device) -> list:
    out = [torch.rand(3).tolist(), np.random.rand(3).tolist(), [random.random() for _ in range(3)]]
    if str(device).startswith("cuda"):
        out.append(torch.rand(3, device=device).tolist())
    return out


def rng_round_trip(device) -> dict:
    """Save the RNG states, draw, load them back the way a resume on `device` does (map_location the
    device), draw again: the same numbers."""
    state = rng_state()
    first = _draws(device)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "ck.pt"
        atomic_save({"rng": state}, p)
        back = torch.load(p, map_location=device, weights_only=False)
    set_rng_state(back["rng"])
    return {"same_draws_after_resume": _draws(device) == first}


def ppo_update(device, obs_dim: int, act_dim: int, cfg: PPOConfig, repeats: int) -> dict:
    torch.manual_seed(0)
    pol = ActorCritic(obs_dim, act_dim, cfg.hidden, cfg.init_log_std).to(device)
    ppo = PPO(pol, cfg)
    buf = Rollout(cfg.horizon, cfg.num_envs, obs_dim, act_dim, device)
    g = torch.Generator(device="cpu").manual_seed(0)
    for _ in range(cfg.horizon):
        obs = torch.randn(cfg.num_envs, obs_dim, device=device)
        with torch.no_grad():
            dist = pol.dist(obs)
            act = dist.sample()
            buf.add(obs, act, dist.log_prob(act).sum(-1), pol.value(obs), torch.randn(cfg.num_envs, device=device),
                    torch.rand(cfg.num_envs, device=device) < 0.01)
    buf.compute_gae(torch.zeros(cfg.num_envs, device=device), cfg.gamma, cfg.gae_lambda)
    stats = ppo.update(buf, generator=g)  # warm-up (allocations, kernels)
    ms = []
    for _ in range(repeats):
        if str(device).startswith("cuda"):
            torch.cuda.synchronize()
        t = time.perf_counter()
        stats = ppo.update(buf, generator=g)
        if str(device).startswith("cuda"):
            torch.cuda.synchronize()
        ms.append((time.perf_counter() - t) * 1000.0)
    return {"samples": cfg.num_envs * cfg.horizon, "minibatch": cfg.minibatch, "mini_epochs": cfg.mini_epochs,
            "update_ms": {"median": float(np.median(ms)), "min": float(np.min(ms))},
            "finite": all(np.isfinite(float(v)) for v in stats.values()), "stats": {k: float(v) for k, v in stats.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--obs-dim", type=int, default=428, help="observation size (the residual's: 300 + a 128-d latent)")
    ap.add_argument("--act-dim", type=int, default=44)
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    dev = torch.device(a.device)
    cfg = PPOConfig(num_envs=a.num_envs, minibatch=min(32768, a.num_envs * 16))
    res = {"device": a.device, "device_name": torch.cuda.get_device_name(dev) if dev.type == "cuda" else platform.processor(),
           "torch": torch.__version__, "rng": rng_round_trip(dev),
           "ppo_update": ppo_update(dev, a.obs_dim, a.act_dim, cfg, a.repeats)}
    text = json.dumps(res, indent=2)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")
    return 0 if res["rng"]["same_draws_after_resume"] and res["ppo_update"]["finite"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
