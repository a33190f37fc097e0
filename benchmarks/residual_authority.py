"""Can a residual of the paper's scale (0.1) carry the object where the VOC curriculum leaves it?
Reference actions (a perfect imitator's stand-in) plus a constant finger offset, at fixed assistance
levels, from random start frames under the training's terminations (`env.check.residual_authority_rows`).
A learning check whose residual stalls at short episodes can be set beside this: if a constant offset
already survives, the residual had the authority and the learning did not find it.

    python benchmarks/residual_authority.py --hand allegro --task box-30-230-s01-use_01 \\
        --levels 0.7,0.49,0 --offsets 0,0.1 --nworld 16 --steps 80 --device cpu --out F.json
"""

from __future__ import annotations

import argparse
import json


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--task", default="box-30-230-s01-use_01")
    ap.add_argument("--levels", default="0.7,0.49,0")
    ap.add_argument("--offsets", default="0,0.1", help="finger offsets (action units)")
    ap.add_argument("--wrist-in", default="0", help="wrist offsets towards the object (action units; 0.1 = 1 cm)")
    ap.add_argument("--nworld", type=int, default=16)
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--task-termination", type=float, default=0.6, help="DexMachina's rule (the paper preset's)")
    ap.add_argument("--root", default=None, help="demo root (default: the synthetic demo)")
    ap.add_argument("--format", default=None, help="the root's format (dexmachina for DexMachina's assets/arctic)")
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default="residual_authority.json")
    a = ap.parse_args(argv)

    from fold_warp.env.check import residual_authority_rows
    from fold_warp.profiling import _device_name, field_setup
    from fold_warp.sim.batch import resolve_device

    device = resolve_device(a.device)
    scene, clip, ref = field_setup(a.hand, a.task, 256, root=a.root, format=a.format)
    rows = residual_authority_rows(scene, clip, ref, [float(x) for x in a.levels.split(",")],
                                   [float(x) for x in a.offsets.split(",")], a.nworld, a.steps, a.task_termination,
                                   device, wrist_offsets=[float(x) for x in a.wrist_in.split(",")])
    out = {"device": _device_name(device), "hand": a.hand, "task": a.task, "root": a.root, "format": a.format,
           "task_termination": a.task_termination,
           "rows": rows}
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    for r in rows:
        print(f"level {r['level']:.2f}  finger {r['finger_offset']:+.2f}  wrist in {r['wrist_in_offset']:+.2f}: survived {r['steps_mean']:.1f} "
              f"(median {r['steps_median']:.0f}) of {r['horizon']} steps, task {r['task_per_step']:.3f}/step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
