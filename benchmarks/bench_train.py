"""End-to-end training throughput of real `train` runs (stage 1 imitator and stage 2 residual with
the field encoder, paper preset by default, a few epochs), with `profile train`'s per-stage
breakdown of one stage-2 control step beside it.

    python benchmarks/bench_train.py --hand allegro --task box-30-230-s01-use_01 --device cuda \
        --nworld 4096 --epochs 6 --out F.json            # --root DIR: a demo root (default: synthetic)

Env steps/s per stage are the median of the per-epoch rates in `scalars.jsonl` after the first
epoch (which compiles kernels and captures graphs); `wall_s` is the whole stage, setup included.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def _rates(run: Path) -> list:
    rows = [json.loads(x) for x in (run / "scalars.jsonl").read_text().splitlines() if x.strip()]
    return [r["perf/env_steps_per_s"] for r in rows if "perf/env_steps_per_s" in r]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--task", default="box-30-230-s01-use_01")
    ap.add_argument("--root", default=None, help="demo root (default: a synthetic one in a temp folder)")
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--nworld", type=int, default=4096)
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--encoder-epochs", type=int, default=5)
    ap.add_argument("--device", default=None)
    ap.add_argument("--profile-steps", type=int, default=16)
    ap.add_argument("--out", default="bench_train.json")
    ap.add_argument("overrides", nargs="*", help="extra key=value preset overrides")
    args = ap.parse_args(argv)

    from fold_warp.profiling import _device_name, profile_train
    from fold_warp.train import TrainConfig, train
    from fold_warp.sim.batch import resolve_device

    device = resolve_device(args.device)
    tmp = Path(tempfile.mkdtemp(prefix="bench_train_"))
    root = args.root
    if root is None:
        from fold_warp.data.synthetic import write_arctic

        root = tmp / "demos"
        write_arctic(root, seed=0)
    ov = {"ppo.num_envs": args.nworld, "bc_warmstart_steps": 200, "checkpoint_every": 10 ** 6}
    ov.update(dict(kv.split("=", 1) for kv in args.overrides))
    stages = {}
    for stage, epochs in (("imitator", args.epochs), ("encoder", args.encoder_epochs), ("residual", args.epochs)):
        cfg = TrainConfig(hand=args.hand, task=args.task, root=str(root), run_dir=str(tmp / "runs" / stage),
                          preset=args.preset, device=device, epochs=epochs, overrides=dict(ov))
        s = train(stage, cfg, progress=False)
        row = {"epochs": epochs, "wall_s": s["wall_s"]}
        if stage != "encoder":
            r = _rates(tmp / "runs" / stage)
            row.update(env_steps_per_s_median=float(np.median(r[1:] if len(r) > 1 else r)),
                       env_steps_per_s_per_epoch=r)
        stages[stage] = row
        print(f"{stage}: {row.get('env_steps_per_s_median', float('nan')):,.0f} env steps/s "
              f"({epochs} epochs, {s['wall_s']:.1f} s)", flush=True)
    prof = profile_train(args.hand, args.task, args.nworld, args.profile_steps, device, root)
    out = {"device": device, "device_name": _device_name(device), "cpu_threads": os.cpu_count(), "hand": args.hand,
           "task": args.task, "preset": args.preset, "nworld": args.nworld, "overrides": ov, "stages": stages,
           "profile_train": prof}
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    print(f"profile train: {prof['total_ms']:.1f} ms per control step ({prof['env_steps_per_s']:,.0f} env steps/s)")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
