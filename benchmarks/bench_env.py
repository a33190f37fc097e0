"""FoldEnv control steps/s with random actions, with and without the force field, the step captured
as one CUDA graph or eager (`EnvConfig.cuda_graph`; the CPU is always eager), and the physics-only rate
of the same scene (BatchSim.step, no env work) as the baseline in the same run.

    python benchmarks/bench_env.py --nworld 1024,4096 --field on,off --graph on,off --device cuda --out F.json
"""

from __future__ import annotations

import argparse
import json
import os
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nworld", default="1024,4096")
    ap.add_argument("--field", default="on,off")
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--task", default="box-30-230-s01-use_01")
    ap.add_argument("--graph", default="on,off", help="the step as one CUDA graph (on), eager (off), or both")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default="bench_env.json")
    args = ap.parse_args(argv)

    import torch
    import warp as wp

    from fold_warp.profiling import _device_name, field_setup
    from fold_warp.sim.batch import BatchSim, resolve_device
    from fold_warp.env import EnvConfig, FoldEnv

    device = resolve_device(args.device)
    scene, clip, ref = field_setup(args.hand, args.task, 256)
    rows = []
    sync = (lambda: torch.cuda.synchronize()) if device.startswith("cuda") else (lambda: None)  # noqa: E731
    for W in [int(x) for x in args.nworld.split(",")]:
        sim = BatchSim(scene.model, W, device, home_qpos=ref.qpos[0], home_ctrl=ref.ctrl[0])
        sim.step(2)
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        sim.step(args.steps)
        wp.synchronize_device(device)
        phys = W * args.steps / (time.perf_counter() - t0)
        row = {"nworld": W, "physics_control_steps_per_s": phys}
        for fld in args.field.split(","):
            for gr in args.graph.split(","):
                env = FoldEnv(scene, clip, ref, W, device, EnvConfig(mode="residual", field=fld == "on",
                                                                    random_start=True, cuda_graph=gr == "on"))
                g = torch.Generator(device=env.tdev).manual_seed(0)
                for _ in range(3):  # warm-up (and the capture)
                    env.step(torch.rand(W, env.action_dim, generator=g, device=env.tdev) * 2 - 1)
                sync()
                t0 = time.perf_counter()
                for _ in range(args.steps):
                    env.step(torch.rand(W, env.action_dim, generator=g, device=env.tdev) * 2 - 1)
                sync()
                rate = W * args.steps / (time.perf_counter() - t0)
                captured = env.graph is not None and env.graph.failed is None and env.graph.replays > 0
                key = f"field_{fld}_graph_{gr}"
                row[f"env_steps_per_s_{key}"] = rate
                row[f"ratio_to_physics_{key}"] = rate / phys
                row[f"captured_{key}"] = captured
                if env.graph is not None and env.graph.failed:
                    row[f"capture_error_{key}"] = env.graph.failed
                print(f"nworld {W} field {fld} graph {gr} (captured: {captured}): {rate:,.0f} env steps/s "
                      f"(physics alone {phys:,.0f} control steps/s)", flush=True)
                del env
            if f"env_steps_per_s_field_{fld}_graph_on" in row and f"env_steps_per_s_field_{fld}_graph_off" in row:
                row[f"graph_speedup_field_{fld}"] = (row[f"env_steps_per_s_field_{fld}_graph_on"]
                                                    / row[f"env_steps_per_s_field_{fld}_graph_off"])
        rows.append(row)
    out = {"device": device, "device_name": _device_name(device), "cpu_threads": os.cpu_count(), "hand": args.hand,
           "task": args.task, "rows": rows}
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
