"""Physics throughput of the batched simulator vs single-thread C MuJoCo, in one process.

    python benchmarks/bench_sim.py --hand allegro --object box --nworld 1024,4096,8192 \
        --steps 200 --device cuda --out bench_sim.json

Each control step is `substeps` (2) physics steps; the rate reported is physics steps/s summed
over worlds, with fingers cycling open/closed. The C MuJoCo rate on one core of the same machine,
same scene, is the baseline of the ratio.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import mujoco
import numpy as np


def c_mujoco_rate(scene, steps: int) -> float:
    from fold_warp.sim.check import scripted_ctrl

    d = mujoco.MjData(scene.model)
    d.qpos[:] = scene.home_qpos
    t0 = time.perf_counter()
    for k in range(steps):
        d.ctrl[:] = scripted_ctrl(scene, k / 120.0)
        mujoco.mj_step(scene.model, d)
    return steps / (time.perf_counter() - t0)


def warp_rate(scene, nworld: int, steps: int, device: str, nconmax: int) -> dict:
    import warp as wp

    from fold_warp.sim.batch import BatchSim
    from fold_warp.sim.check import scripted_ctrl

    sim = BatchSim(scene.model, nworld, device, nconmax=nconmax, home_qpos=scene.home_qpos,
                   home_ctrl=scene.home_ctrl)
    ctrl = sim.torch_view("ctrl")
    ctrl[:] = ctrl.new_tensor(scripted_ctrl(scene, 0.25))  # fingers half closed, moving
    sim.step(3)  # compile + graph capture
    wp.synchronize_device(sim.device)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(sim.device)
    dt = time.perf_counter() - t0
    h = sim.health()
    return {"nworld": nworld, "control_steps": steps, "seconds": dt,
            "physics_steps_per_s": nworld * steps * sim.substeps / dt,
            "control_steps_per_s": nworld * steps / dt, "graph": sim.use_graph, **h}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hand", default="allegro")
    p.add_argument("--object", default="box")
    p.add_argument("--nworld", default="1024,4096,8192")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--c-steps", type=int, default=2000)
    p.add_argument("--nconmax", type=int, default=64)
    p.add_argument("--device", default=None)
    p.add_argument("--out", default="bench_sim.json")
    args = p.parse_args(argv)

    from fold_warp.sim.batch import init_warp, resolve_device
    from fold_warp.sim.scene import build_scene

    wp = init_warp()
    device = resolve_device(args.device)
    scene = build_scene(args.hand, args.object)
    c_rate = c_mujoco_rate(scene, args.c_steps)
    rows = []
    for nw in [int(x) for x in args.nworld.split(",")]:
        r = warp_rate(scene, nw, args.steps, device, args.nconmax)
        r["ratio_vs_c_mujoco_1thread"] = r["physics_steps_per_s"] / c_rate
        rows.append(r)
        print(f"{args.hand}+{args.object} nworld {nw:6d}: {r['physics_steps_per_s']:12.0f} physics steps/s "
              f"({r['ratio_vs_c_mujoco_1thread']:.1f}x C MuJoCo 1 thread), nan {r['nan_worlds']}, "
              f"overflow {r['overflow_worlds']}", flush=True)
    out = {"benchmark": "bench_sim", "hand": args.hand, "object": args.object, "device": device,
           "device_name": wp.get_device(device).name, "host": platform.node(), "cpu": platform.processor(),
           "nv": int(scene.model.nv), "substeps": 2, "nconmax": args.nconmax,
           "c_mujoco_1thread_steps_per_s": c_rate, "results": rows,
           "versions": {"mujoco": mujoco.__version__, "warp": wp.__version__}}
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    print(f"c mujoco 1 thread: {c_rate:.0f} steps/s; wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
