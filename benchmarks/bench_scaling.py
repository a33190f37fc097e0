"""End-to-end stage-2 training throughput on 1, 2, 4 GPUs (torchrun, one process per GPU), in one run.

    python benchmarks/bench_scaling.py --gpus 1,2,4 --hand allegro --task box-30-230-s01-use_01 \\
        --root DEMOS --epochs 20 --envs-per-gpu 4096 --out S.json

Each point trains the full `residual` stage (field on, encoder
optional) from a shared imitator for `--epochs` epochs and reports env steps/s summed over
processes, and the speed-up against 1 GPU.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gpus", default="1,2,4")
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--task", default="box-30-230-s01-use_01")
    ap.add_argument("--root", required=True)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--envs-per-gpu", type=int, default=4096)
    ap.add_argument("--out", default="bench_scaling.json")
    args = ap.parse_args(argv)
    base = Path(tempfile.mkdtemp(prefix="fold_scaling_"))
    common = ["--hand", args.hand, "--task", args.task, "--root", args.root, "--preset", "paper", "--json"]
    # a shared stage-1 imitator (short) for every point
    subprocess.run([sys.executable, "-m", "fold_warp.cli", "train", "imitator", *common, "--run-dir",
                    str(base / "imitator"), "--epochs", "2", f"ppo.num_envs={args.envs_per_gpu}"], check=True)
    rows = []
    for k in [int(x) for x in args.gpus.split(",")]:
        run = base / f"residual_{k}"
        cmd = ["torchrun", f"--nproc-per-node={k}", "-m", "fold_warp.cli", "train", "residual", *common, "--run-dir",
               str(run), "--epochs", str(args.epochs), "--distributed", f"ppo.num_envs={args.envs_per_gpu * k}",
               "checkpoint_every=1000000"]
        env = dict(os.environ)
        subprocess.run(cmd, check=True, env=env)
        s = json.loads((run / "summary.json").read_text())
        rows.append({"gpus": k, "env_steps": s["env_steps"], "wall_s": s["wall_s"],
                     "env_steps_per_s": s["env_steps"] / s["wall_s"]})
        print(rows[-1], flush=True)
    for r in rows:
        r["speedup"] = r["env_steps_per_s"] / rows[0]["env_steps_per_s"]
    import torch

    out = {"gpu": torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none", "rows": rows,
           "hand": args.hand, "task": args.task, "envs_per_gpu": args.envs_per_gpu, "epochs": args.epochs}
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
