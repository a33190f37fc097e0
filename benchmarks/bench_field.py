"""Whole force-field pipeline per control step (contact map + wrench + QP inputs + solve +
resultants): the Warp solver against ProxSuite on all CPU cores of the same machine, in one run.

    python benchmarks/bench_field.py --nworld 256,1024,4096 --anchors 256 --device cuda --out F.json
    python benchmarks/bench_field.py --quick            # CPU smoke run (small batches, a few repeats)

Per world count (same states, same process):
- ``warp_cold``: the field with the Warp solver (method "tiled", one block per world), no warm start:
  every step solves from scratch (CUDA-graph replay on GPU, ms per step);
- ``warp_warm``: the same on a sequence of consecutive control steps (every world advances one clip
  step per call, so the contact map and the wrench change as in training), warm-started from the
  previous step's dual; only the field's replay is timed;
- ``warp_ipm``: the previous one-thread-per-world kernel (method "ipm"), the "before";
- ``proxsuite``: the ProxSuite pipeline (the reference; cold), and the speed-up of each Warp variant;
- ``warp_warm_env`` (with ``--env-steps N``): the warm field on a sequence recorded from FoldEnv itself
  (residual mode, random starts, physics in the loop, episode resets; actions: the reference's plus
  Gaussian noise of ``--env-noise``, about a 0.1-scaled residual's), what the training's step solves:
  the objects drift and the hands move with the dynamics, where ``warp_warm``'s states follow the clip;
  with ``--env-warm-steps`` a list, ``warp_warm_env_ws<k>`` for each other Newton budget k of the warm
  attempt (``FieldConfig.warm_steps``; 0: every world cold), on the same states;
- solver statistics: status counts (1 = not certified), interior-point iterations, Newton steps and
  dual evaluations (Newton's and its line searches'; mean / max), the largest certificate gap
  relative to the objective; the objective gap to ProxSuite on the same states (relative to the ProxSuite objective), and of the warm-started
  solution to a cold one on the last state of the sequence.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np


def _set_state(ff, scene, clip, ref, offset: int) -> None:
    from fold_warp.profiling import field_states

    steps, q = field_states(scene, clip, ref, ff.nworld, offset=offset)
    ff.sim.reset(qpos=q)
    ff.sim.kinematics()
    ff._set_step(steps)


def env_sequence(scene, clip, ref, nworld: int, steps: int, noise: float, device, seed: int = 0) -> list:
    """`steps` consecutive FoldEnv states [(qpos, qvel, clip step, reset mask)] of `nworld` worlds on
    `device` (residual mode, random starts, the field off: only the states matter), driven by the
    reference actions plus N(0, noise) per action."""
    import torch

    from fold_warp.env import EnvConfig, FoldEnv

    env = FoldEnv(scene, clip, ref, nworld, device, EnvConfig(mode="residual", field=False, random_start=True,
                                                              seed=seed))
    g = torch.Generator(device=env.tdev).manual_seed(seed)
    out = []
    for _ in range(steps):
        a = env.reference_action()
        a = a + noise * torch.randn(a.shape, generator=g, device=env.tdev)
        _, _, done, _ = env.step(a)
        out.append((env.views["qpos"].cpu().numpy().copy(), env.views["qvel"].cpu().numpy().copy(),
                    env.t.cpu().numpy().astype(np.int64).copy(), done.cpu().numpy().copy()))
    return out


def _set_recorded(ff, rec) -> None:
    q, v, t, done = rec
    if done.any():  # a world that reset starts a new episode: its solve starts cold, as in FoldEnv
        ff.reset_worlds(done)
    ff.sim.reset(qpos=q, qvel=v)
    ff.sim.kinematics()
    ff._set_step(np.minimum(t, ff.n_steps - 1))


def _solver_stats(ff) -> dict:
    info = ff.solver_info()
    out = {"status_counts": {int(k): int(v) for k, v in zip(*np.unique(info.status, return_counts=True))},
           "not_converged": int((info.status == 1).sum()),
           "ipm_iterations": {"mean": float(info.iterations.mean()), "max": int(info.iterations.max())}}
    if info.newton_steps is not None:
        out["newton_steps"] = {"mean": float(info.newton_steps.mean()), "max": int(info.newton_steps.max())}
    if info.dual_evals is not None:  # Newton's and its line searches' evaluations: the unit of its work
        out["dual_evals"] = {"mean": float(info.dual_evals.mean()), "max": int(info.dual_evals.max())}
    ok = info.status <= 1
    if ok.any():
        rel = info.gap[ok] / np.maximum(np.abs(info.objective[ok]), 1e-12)
        out["certificate_gap_rel_max"] = float(rel.max())
    return out


def _time(ff, repeats: int, graph: bool, load=None) -> dict:
    """ms per field step: graph replay on CUDA (eager elsewhere); per-stage ms (eager, timed).
    `load(ff, k)` puts every world at state k of a sequence: each repeat r first loads state r + 1
    (untimed), the sequence starting cold from state 0."""
    from fold_warp.profiling import time_field

    def advance(r):
        if r < 0:
            ff.reset_worlds()
        load(ff, r + 1)

    t = time_field(ff, repeats, graph, before_each=advance if load is not None else None)
    res = {"ms": t["total_ms"], "graph": t["graph"], "stages_ms": t["stages_ms"], "active_anchors": t["active_anchors"]}
    if ff.config.solver == "warp":
        res.update(_solver_stats(ff))
    return res


def _rel_gap(a, b):
    """Objective of field output `a` relative to `b` (the reference), on the same QP inputs."""
    from fold_warp.field.allocation import objective

    oa = objective(a["forces"].astype(np.float64), a["anchor_pos"], a["wrench_cmd"])
    ob = objective(b["forces"].astype(np.float64), b["anchor_pos"], b["wrench_cmd"])
    rel = (oa - ob) / np.maximum(np.abs(ob), 1e-12)
    return {"max_rel": float(rel.max()), "median_rel": float(np.median(rel)), "min_rel": float(rel.min()),
            "max_abs": float(np.abs(oa - ob).max())}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nworld", default="256,1024,4096")
    ap.add_argument("--anchors", type=int, default=256)
    ap.add_argument("--hand", default="allegro")
    ap.add_argument("--task", default="box-30-230-s01-use_01")
    ap.add_argument("--device", default=None)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--block-dim", default="32", help="lanes per world (tiled solver); a list sweeps")
    ap.add_argument("--proxsuite-repeats", type=int, default=1)
    ap.add_argument("--no-proxsuite", action="store_true")
    ap.add_argument("--no-ipm", action="store_true", help="skip the old one-thread-per-world kernel")
    ap.add_argument("--quick", action="store_true", help="CPU smoke run: --device cpu --nworld 32,128 --repeats 3")
    ap.add_argument("--env-steps", type=int, default=0,
                    help="also time the warm field on this many FoldEnv states (warp_warm_env); 0: not")
    ap.add_argument("--env-noise", type=float, default=0.1, help="action noise of that rollout")
    ap.add_argument("--env-warm-steps", default="8",
                    help="Newton budgets of the warm attempt timed on those states (a list; 0: cold; 8: the default)")
    ap.add_argument("--out", default="bench_field.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.device, args.nworld, args.repeats = args.device or "cpu", "32,128", min(args.repeats, 3)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    from fold_warp.field.force_field import FieldConfig
    from fold_warp.profiling import _device_name, field_setup, make_field
    from fold_warp.sim.batch import resolve_device

    device = resolve_device(args.device)
    graph = str(device).startswith("cuda")
    t0 = time.time()
    scene, clip, ref = field_setup(args.hand, args.task, args.anchors)
    print(f"setup (synthetic demo + retarget {args.hand}): {time.time() - t0:.1f} s", flush=True)
    seq = (scene, clip, ref)
    bds = [int(x) for x in args.block_dim.split(",")]
    rows = []
    for W in [int(x) for x in args.nworld.split(",")]:
        row = {"nworld": W}
        for bd in bds:
            sfx = "" if len(bds) == 1 else f"_bd{bd}"
            cold = make_field(scene, clip, ref, W, device, FieldConfig(warm_start=False, block_dim=bd))
            row["warp_cold" + sfx] = _time(cold, args.repeats, graph)
            warm = make_field(scene, clip, ref, W, device, FieldConfig(warm_start=True, block_dim=bd))
            row["warp_warm" + sfx] = _time(warm, args.repeats, graph, load=lambda f, k: _set_state(f, *seq, k))
            # the warm-started solution on the last state of the sequence against a cold solve of it
            cold2 = make_field(scene, clip, ref, W, device, FieldConfig(warm_start=False, block_dim=bd))
            _set_state(cold2, *seq, args.repeats)
            cold2.compute()
            row["warm_vs_cold_objective_gap" + sfx] = _rel_gap(warm.outputs(), cold2.outputs())
            print(f"nworld {W} block_dim {bd}: cold {row['warp_cold' + sfx]['ms']:.3f} ms "
                  f"(ipm {row['warp_cold' + sfx]['ipm_iterations']}, newton {row['warp_cold' + sfx]['newton_steps']}, "
                  f"not converged {row['warp_cold' + sfx]['not_converged']}), warm {row['warp_warm' + sfx]['ms']:.3f} ms "
                  f"(ipm {row['warp_warm' + sfx]['ipm_iterations']}, newton {row['warp_warm' + sfx]['newton_steps']}, "
                  f"not converged {row['warp_warm' + sfx]['not_converged']}), warm vs cold max rel objective "
                  f"{row['warm_vs_cold_objective_gap' + sfx]['max_rel']:.1e}", flush=True)
        if args.env_steps:
            rec = env_sequence(scene, clip, ref, W, args.env_steps + 2, args.env_noise, device)[1:]
            for ws in [int(x) for x in args.env_warm_steps.split(",")]:
                key = "warp_warm_env" if ws == FieldConfig().warm_steps else f"warp_warm_env_ws{ws}"
                envf = make_field(scene, clip, ref, W, device, FieldConfig(warm_start=True, block_dim=bds[0],
                                                                           warm_steps=ws))
                row[key] = e = _time(envf, len(rec) - 1, graph, load=lambda f, k: _set_recorded(f, rec[k]))
                print(f"nworld {W}: warm (warm_steps {ws}) on FoldEnv states {e['ms']:.3f} ms (ipm "
                      f"{e['ipm_iterations']}, newton {e['newton_steps']}, not converged {e['not_converged']}, "
                      f"active {e['active_anchors']})", flush=True)
        if not args.no_ipm:
            old = make_field(scene, clip, ref, W, device, FieldConfig(warm_start=False, solver_method="ipm"))
            row["warp_ipm"] = _time(old, args.repeats, graph)
            print(f"nworld {W}: old ipm kernel {row['warp_ipm']['ms']:.3f} ms "
                  f"(iterations {row['warp_ipm']['ipm_iterations']}, not converged {row['warp_ipm']['not_converged']})",
                  flush=True)
        if not args.no_proxsuite:
            pf = make_field(scene, clip, ref, W, device, FieldConfig(solver="proxsuite", warm_start=False))
            row["proxsuite"] = _time(pf, args.proxsuite_repeats, graph=False)
            key0 = "warp_cold" if len(bds) == 1 else f"warp_cold_bd{bds[0]}"
            ref_out = pf.outputs()
            cold0 = make_field(scene, clip, ref, W, device, FieldConfig(warm_start=False, block_dim=bds[0]))
            cold0.compute()
            row["objective_gap"] = _rel_gap(cold0.outputs(), ref_out)
            for k in [k for k in row if k.startswith("warp_")]:
                row["speedup_" + k] = row["proxsuite"]["ms"] / row[k]["ms"]
            if "warp_ipm" in row:
                row["objective_gap_ipm"] = _rel_gap(old.outputs(), ref_out)
            print(f"nworld {W}: proxsuite {row['proxsuite']['ms']:.1f} ms, speed-up cold x{row['speedup_' + key0]:.0f}, "
                  f"max rel objective gap to proxsuite {row['objective_gap']['max_rel']:.1e}", flush=True)
        rows.append(row)
    out = {"device": device, "device_name": _device_name(device), "cpu_threads": os.cpu_count(),
           "host": platform.node(), "hand": args.hand, "task": args.task, "anchors": args.anchors,
           "repeats": args.repeats, "block_dims": bds, "env_steps": args.env_steps, "env_noise": args.env_noise,
           "env_warm_steps": args.env_warm_steps,
           "rows": rows}
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
