"""torch.distributed glue for multi-GPU (or multi-process CPU, `gloo`) training.

Launched with ``torchrun --nproc-per-node K fold-warp train ... --distributed``: one process per
GPU, each with its own worlds on its own device (``cuda:LOCAL_RANK``; the CPU with gloo), gradients
and observation-normaliser statistics all-reduced, advantages normalised with global statistics,
exploration noise and random starts drawn for the global batch and sliced per rank (so K processes
reproduce one process over the same worlds), checkpoints and logs from rank 0.
"""

from __future__ import annotations

import os

import torch
import torch.distributed as dist

from fold_warp.errors import TrainError


def enabled() -> bool:
    return dist.is_available() and dist.is_initialized()


def rank() -> int:
    return dist.get_rank() if enabled() else 0


def world_size() -> int:
    return dist.get_world_size() if enabled() else 1


def is_main() -> bool:
    return rank() == 0


def init(device: str | None = None) -> str:
    """Join the process group torchrun set up; returns this rank's device ('cuda:N' or 'cpu')."""
    if enabled():
        return _device(device)
    if "RANK" not in os.environ or "WORLD_SIZE" not in os.environ:
        raise TrainError("--distributed needs torchrun (RANK/WORLD_SIZE unset): torchrun --nproc-per-node K fold-warp train ...")
    dev = _device(device)
    dist.init_process_group("nccl" if dev.startswith("cuda") else "gloo")
    return dev


def _device(device):
    local = int(os.environ.get("LOCAL_RANK", 0))
    want = device or ("cuda" if torch.cuda.is_available() else "cpu")
    return f"cuda:{local}" if want.startswith("cuda") else "cpu"


def all_reduce_sum(t: torch.Tensor) -> torch.Tensor:
    if enabled():
        dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t


def average_gradients(params) -> None:
    if not enabled():
        return
    n = world_size()
    for p in params:
        if p.grad is not None:
            dist.all_reduce(p.grad, op=dist.ReduceOp.SUM)
            p.grad /= n


def barrier() -> None:
    if enabled():
        dist.barrier()


def shutdown() -> None:
    """Leave the process group once every rank got here: a rank that tears gloo down while another
    still has work in flight aborts that one ("terminate called without an active exception")."""
    if enabled():
        dist.barrier()
        dist.destroy_process_group()


def agree(err, device):
    """Every rank learns whether any rank failed its start checks (rank 0 alone holds the run's lock),
    so none waits at a barrier for one that stopped. Returns this rank's error, or one saying another
    rank failed."""
    if not enabled():
        return err
    flag = torch.tensor([0.0 if err is None else 1.0], device=device if str(device).startswith("cuda") else "cpu")
    all_reduce_sum(flag)
    if err is None and float(flag.item()) > 0:
        return TrainError("another process of this distributed run could not start (it printed why)")
    return err
