"""Whole force-field pipeline per control step (contact map + wrench + QP inputs + solve +
resultants): the Warp solver against ProxSuite on all CPU cores of the same machine, in one run.

    python benchmarks/bench_field.py --nworld 256,1024,4096 --anchors 256 --device cuda --out F.json

Writes JSON: per world count the Warp pipeline (CUDA-graph replay on GPU) and per-stage ms, the
ProxSuite pipeline ms (the baseline, same states, same process), the speed-up, and the objective gap
between the two solutions.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nworld", default="256,1024,4096")
    ap.add_argument("--anchors", type=int, default=256)
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--task", default="box-30-230-s01-use_01")
    ap.add_argument("--device", default=None)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--proxsuite-repeats", type=int, default=1)
    ap.add_argument("--no-proxsuite", action="store_true")
    ap.add_argument("--out", default="bench_field.json")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    from fold_warp.field.allocation import objective
    from fold_warp.field.force_field import FieldConfig
    from fold_warp.profiling import _device_name, field_setup, make_field, time_field
    from fold_warp.sim.batch import resolve_device

    device = resolve_device(args.device)
    t0 = time.time()
    scene, clip, ref = field_setup(args.hand, args.task, args.anchors)
    print(f"setup (synthetic demo + retarget {args.hand}): {time.time() - t0:.1f} s", flush=True)
    rows = []
    for W in [int(x) for x in args.nworld.split(",")]:
        ff = make_field(scene, clip, ref, W, device)
        warp = time_field(ff, args.repeats)
        row = {"nworld": W, "warp": warp}
        if not args.no_proxsuite:
            pf = make_field(scene, clip, ref, W, device, FieldConfig(solver="proxsuite"))
            prox = time_field(pf, args.proxsuite_repeats, graph=False)
            row["proxsuite"] = prox
            row["speedup_vs_proxsuite"] = prox["total_ms"] / warp["total_ms"]
            a, b = ff.outputs(), pf.outputs()
            ow = objective(a["forces"].astype(np.float64), a["anchor_pos"], a["wrench_cmd"])
            op = objective(b["forces"].astype(np.float64), b["anchor_pos"], b["wrench_cmd"])
            rel = (ow - op) / np.maximum(np.abs(op), 1e-12)
            row["objective_gap"] = {"max_rel": float(rel.max()), "median_rel": float(np.median(rel)),
                                    "max_abs": float(np.abs(ow - op).max())}
        rows.append(row)
        msg = f"nworld {W}: warp {warp['total_ms']:.3f} ms/step (graph={warp['graph']})"
        if "proxsuite" in row:
            msg += (f", proxsuite {row['proxsuite']['total_ms']:.1f} ms, x{row['speedup_vs_proxsuite']:.0f}, "
                    f"max rel objective gap {row['objective_gap']['max_rel']:.1e}")
        print(msg + f", active anchors {warp['active_anchors']}", flush=True)
    out = {"device": device, "device_name": _device_name(device), "cpu_threads": os.cpu_count(),
           "host": platform.node(), "hand": args.hand, "task": args.task, "anchors": args.anchors, "rows": rows}
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
