"""A run's files: atomic writes (a reader or a crash sees the old file or the new one), RNG states,
strict JSON/YAML records, training checkpoints (``latest.pt``, ``epoch_NNNNNN.pt``: read back on the
CPU, a missing or unreadable one a ``CheckpointError`` naming it), and the policy and encoder files
(``save_policy`` / ``load_policy`` / ``load_run_policy``, ``save_encoder`` / ``load_encoder``) that
the evaluation and the exports read too.

The run folder around them (the lock, its status, the resume checks, config.yaml) is
``rl.run_folder``'s; the scalars and TensorBoard record ``rl.logger``'s.
"""

from __future__ import annotations

import json
import math
import os
import random
import re
from pathlib import Path

import numpy as np
import torch

from fold_warp.errors import CheckpointError, TrainError
from fold_warp.rl import distributed as D


# ------------------------------------------------------------------ atomic writes, RNG states
def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_save(obj, path) -> None:
    """torch.save to `path.tmp`, fsync, rename over `path`: a reader (or a crash) sees the old file
    or the new one, never a partial one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        torch.save(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def atomic_write_bytes(path, data: bytes) -> None:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None}


def set_rng_state(s: dict) -> None:
    # RNG states are CPU ByteTensors whatever device the run uses (a checkpoint loaded with a CUDA
    # map_location would have moved them, and set_state then refuses them)
    torch.set_rng_state(s["torch"].cpu())
    np.random.set_state(s["numpy"])
    random.setstate(s["python"])
    if s.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([x.cpu() for x in s["cuda"]])


# ------------------------------------------------------------------ JSON records
def json_safe(x, finite: bool = True):
    """Plain JSON/YAML values: numpy/torch scalars and arrays, tuples and paths -> Python; with
    `finite`, non-finite floats -> None (strict JSON has no NaN)."""
    if isinstance(x, dict):
        return {str(k): json_safe(v, finite) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v, finite) for v in x]
    if isinstance(x, (torch.Tensor, np.ndarray)):
        return json_safe(x.tolist(), finite)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) or not finite else None
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(path, obj) -> dict:
    """Atomically write `obj` as strict JSON (NaN/inf -> null); returns what was written."""
    clean = json_safe(obj)
    atomic_write_text(path, json.dumps(clean, indent=2, allow_nan=False) + "\n")
    return clean


def read_yaml(path, error=None):
    """A YAML file's content; unreadable YAML is an `error` (default TrainError) naming the file."""
    import yaml

    try:
        return yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as e:
        raise (error or TrainError)(f"{path}: unreadable YAML ({str(e).splitlines()[0]})") from None


def read_json(path):
    """A JSON file or None when it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


# ------------------------------------------------------------------ checkpoints
def epoch_files(ckdir) -> list:
    """`epoch_NNNNNN.pt` files, newest epoch first."""
    ckdir = Path(ckdir)
    out = []
    for p in ckdir.glob("epoch_*.pt"):
        m = re.fullmatch(r"epoch_(\d+)\.pt", p.name)
        if m:
            out.append((int(m.group(1)), p))
    return [p for _, p in sorted(out, reverse=True)]


def load_checkpoint_file(path):
    """Any torch file of a run, on the CPU; a missing or unreadable one is a CheckpointError naming it."""
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # noqa: BLE001 - torch raises RuntimeError, EOFError, UnpicklingError, ...
        why = (str(e).strip().splitlines() or [type(e).__name__])[0][:200]
        raise CheckpointError(f"{path}: unreadable checkpoint (truncated or corrupt: {type(e).__name__}: {why})") from None


def load_checkpoint(path) -> dict:
    """A training checkpoint, on the CPU (move tensors to the device where they are used); a
    missing, truncated or foreign file is a CheckpointError naming it."""
    ck = load_checkpoint_file(path)
    if not isinstance(ck, dict) or not {"epoch", "policy", "stage"} <= set(ck):
        raise CheckpointError(f"{path}: not a training checkpoint (expected a dict with epoch, stage, policy)")
    return ck


def save_training_state(run, state: dict) -> int:
    """A training checkpoint of epoch ``state["epoch"]``: latest.pt and epoch_NNNNNN.pt from rank 0,
    holding the selected policy's file (best.pt) as of this epoch; with several processes every
    rank's own worlds beside them (env_rank<r>.pt). Returns the epoch."""
    ckdir = Path(run) / "checkpoints"
    best = ckdir / "best.pt"
    state = {**state, "world_size": D.world_size(),
             "best_pt": best.read_bytes() if D.is_main() and best.exists() else None}
    if D.world_size() > 1:
        atomic_save({"epoch": state["epoch"], "env": state["env"]}, ckdir / f"env_rank{D.rank()}.pt")
    D.barrier()
    if D.is_main():
        atomic_save(state, ckdir / "latest.pt")
        atomic_save(state, ckdir / f"epoch_{state['epoch']:06d}.pt")
    return state["epoch"]


# ------------------------------------------------------------------ policy and encoder files
def save_policy(policy, path, stage: str, obs_dim: int, act_dim: int, hidden) -> None:
    """A policy file (policy.pt, best.pt): weights and what rebuilds the network (``load_policy``,
    ``load_run_policy``)."""
    from fold_warp.rl.policies import ResidualPolicy

    meta = {"stage": stage, "policy": policy.state_dict(), "obs_dim": obs_dim, "act_dim": act_dim,
            "hidden": list(hidden), "kind": "actor_critic"}
    if isinstance(policy, ResidualPolicy):
        meta.update(kind="residual", scale=policy.scale, use_latent=policy.use_latent, latent_dim=policy.latent_dim,
                    imitator_view=policy.imitator_view,
                    imitator_obs_dim=int(policy.imitator.norm.mean.shape[0]),
                    imitator_hidden=[m.out_features for m in policy.imitator.actor if hasattr(m, "out_features")][:-1])
    atomic_save(meta, path)


def load_policy(path, device="cpu"):
    """An ActorCritic policy file (an imitator's or a baseline's policy.pt)."""
    from fold_warp.rl.modules import ActorCritic

    path = Path(path)
    if not path.exists():
        raise TrainError(f"policy checkpoint not found: {path}")
    s = torch.load(path, map_location=device, weights_only=False)
    p = ActorCritic(s["obs_dim"], s["act_dim"], tuple(s["hidden"])).to(device)
    p.load_state_dict(s["policy"])
    return p


def load_run_policy(run_dir, device="cpu"):
    """The selected policy of a run (best.pt after the VOC reached zero, else policy.pt), in eval mode,
    and its file."""
    from fold_warp.env import LATENT_DIM
    from fold_warp.rl.modules import ActorCritic
    from fold_warp.rl.policies import ResidualPolicy

    run = Path(run_dir)
    path = run / "checkpoints" / "best.pt"
    if not path.exists():
        path = run / "checkpoints" / "policy.pt"
    if not path.exists():
        raise TrainError(f"{run}: no trained policy (checkpoints/policy.pt); train it first")
    s = torch.load(path, map_location=device, weights_only=False)
    if s.get("kind") == "residual":
        imit = ActorCritic(s["imitator_obs_dim"], s["act_dim"], tuple(s["imitator_hidden"])).to(device)
        p = ResidualPolicy(imit, s["obs_dim"], s["act_dim"], latent_dim=s.get("latent_dim", LATENT_DIM),
                           scale=s["scale"], hidden=tuple(s["hidden"]), use_latent=s["use_latent"],
                           imitator_view=s.get("imitator_view", False)).to(device)
    else:
        p = ActorCritic(s["obs_dim"], s["act_dim"], tuple(s["hidden"])).to(device)
    p.load_state_dict(s["policy"])
    p.eval()
    return p, path


def save_encoder(model, path) -> None:
    atomic_save({"model": model.state_dict(), "latent_dim": model.latent_dim, "force_scale": float(model.force_scale)},
                path)


def load_encoder(path, device="cpu"):
    """The field encoder of an encoder run (encoder.pt)."""
    from fold_warp.field.encoder import FieldEncoder

    path = Path(path)
    if not path.exists():
        raise TrainError(f"field encoder not found: {path} (train it first: fold-warp train encoder ...)")
    s = torch.load(path, map_location=device, weights_only=False)
    m = FieldEncoder(s["latent_dim"], force_scale=s["force_scale"]).to(device)
    m.load_state_dict(s["model"])
    return m
