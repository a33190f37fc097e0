"""The run's learning record: ``scalars.jsonl`` (one strict-JSON object per epoch) and TensorBoard
events (``tb/``), and the trim a resume applies to them (``trim_scalars``)."""

from __future__ import annotations

import json
from pathlib import Path

from fold_warp.rl.checkpoint import atomic_write_text, json_safe


def trim_scalars(path, epoch: int) -> int:
    """Keep the lines of `scalars.jsonl` for epochs before `epoch` (a checkpoint of epoch k holds
    epochs 0..k-1); drops later and torn lines. Returns how many lines were dropped."""
    path = Path(path)
    if not path.exists():
        return 0
    keep, dropped = [], 0
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
            ok = int(rec["epoch"]) < epoch
        except (ValueError, KeyError, TypeError):
            ok = False
        if ok:
            keep.append(line)
        else:
            dropped += 1
    if dropped:
        atomic_write_text(path, "".join(x + "\n" for x in keep))
    return dropped


class Logger:
    """`scalars.jsonl` (strict JSON: non-finite values as null) and TensorBoard events. A resumed run
    passes `purge_step` = the checkpoint's epoch: TensorBoard then hides the events logged after it
    (scalars.jsonl is trimmed by ``trim_scalars`` before)."""

    def __init__(self, run_dir: Path, purge_step: int | None = None):
        self.path = Path(run_dir) / "scalars.jsonl"
        self.tb = None
        try:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(Path(run_dir) / "tb"), purge_step=purge_step or None)
        except Exception:  # noqa: BLE001 - TensorBoard is optional
            self.tb = None

    def close(self) -> None:
        if self.tb is not None:
            self.tb.flush()
            self.tb.close()

    def log(self, epoch: int, scalars: dict) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(json_safe({"epoch": int(epoch), **{k: float(v) for k, v in scalars.items()}}),
                               allow_nan=False) + "\n")
        if self.tb is not None:
            for k, v in scalars.items():
                self.tb.add_scalar(k, float(v), epoch)
