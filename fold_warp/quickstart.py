"""`fold-warp quickstart`: every stage of the pipeline once, small, on the embedded synthetic default
(allegro + box, the ``box-30-230-s01-use_01`` clip of a generated ARCTIC-layout demo) or on a given
demo source; progress is written line by line as each stage finishes."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np

from fold_warp.console import format_fields
from fold_warp.errors import FoldError
from fold_warp.train.pipeline import PIPELINE

DEFAULT_TASK = "box-30-230-s01-use_01"

# stages of the pipeline the quickstart runs
QUICKSTART_STAGES = (
    "assets: built-in hands, objects, bimanual scene",
    "simulation check: batched MuJoCo-Warp vs C MuJoCo",
    "demonstrations: synthetic ARCTIC-format generator and loaders",
    "retargeting to the robot hands",
    "compensatory force field: contact map, wrench, batched QP",
    "FoldEnv: rewards, VOC curriculum, observations, field in the loop",
    "hand imitator (stage 1 PPO)",
    "offline field dataset and field encoder",
    "residual policy with VOC curriculum (stage 2 PPO)",
    "zero-assistance evaluation and report",
    "USD export of a rollout",
)


def train_or_reuse(stage: str, cfg, train=None) -> dict:
    """The summary of `stage` in ``cfg.run_dir``: a finished run (summary.json) is reused as it is, an
    unfinished one (a checkpoint or config.yaml but no summary) is removed and trained afresh, an
    empty folder trained. `train`: the training function (default `fold_warp.rl.train`)."""
    run = Path(cfg.run_dir)
    summary = run / "summary.json"
    if summary.exists():
        return json.loads(summary.read_text())
    if (run / "checkpoints" / "latest.pt").exists() or (run / "config.yaml").exists():
        shutil.rmtree(run)
    if train is None:
        from fold_warp.train import train
    return train(stage, cfg, progress=False)


def quickstart(out="runs/quickstart", *, task: str | None = None, root=None, format: str | None = None,
               hand: str = "allegro", device: str | None = None, log=print) -> dict:
    """Run the pipeline under `out` and write each stage's result through `log` (one call per line or
    block): a simulation check, the demo (generated under ``out/demos`` unless `root` names a demo
    source; `task` needs `root`), its retargeting to `hand` (``out/references``), the force field's
    timing, the three training stages on the ``quickstart`` preset (``out/train/<stage>``; a rerun
    reuses finished stages, see `train_or_reuse`), the zero-assistance evaluation of the imitator and
    the residual policy, their report (``out/report``) and a USD export of the residual rollout
    (``out/rollout.usda``). Returns the artefacts' paths and the stages' results."""
    from fold_warp.data.synthetic import write_arctic
    from fold_warp.profiling import make_field, time_field
    from fold_warp.retarget import retarget
    from fold_warp.sim.check import sim_check
    from fold_warp.sim.scene import load_task_scene

    out = Path(out)
    if task and not root:
        raise FoldError("quickstart --task needs --root (a demo source); without both it runs the synthetic default")
    task, given = task or DEFAULT_TASK, bool(root)  # given: a demo source, not the synthetic default
    log("fold-warp quickstart: stages of the FoLD pipeline")
    for name in QUICKSTART_STAGES:
        log(f"  - {name}")
    check = sim_check("allegro", "box", nworld=4, steps=30, device=device)
    log("\n[1/6] simulation check (allegro + box, 4 worlds, 30 control steps):")
    log(format_fields(check))
    t = time.time()
    if given:
        fmt = format
    else:
        root, fmt = str(out / "demos"), "arctic"
        write_arctic(out / "demos", sequences=["s01/box_use_01"], seed=0)
    clip, scene = load_task_scene(task, root, fmt, hand)
    where = f"{scene.meta['source']['format']} folder {root}" if given else f"ARCTIC layout under {out / 'demos'}"
    log(f"\n[2/6] {'demo' if given else 'synthetic demo'} {clip.demo.name} -> task {task}: {clip.n_steps} "
        f"control steps ({time.time() - t:.1f} s, {where}; object {scene.meta['object'].get('source', 'built-in')}, "
        f"support {'none (table)' if scene.meta['support'] is None else scene.meta['support']['top']})")
    t = time.time()
    ref = retarget(scene, clip)
    ref_path = ref.save(out / "references" / f"{hand}__{task}.npz")
    m = ref.metrics
    log(f"[3/6] retargeted to {hand} in {time.time() - t:.1f} s: fingertip error {m['fingertip_err_mm_mean']:.1f} mm "
        f"mean, penetration <= {m['penetration_mm_max']:.1f} mm -> {ref_path}")
    from fold_warp.sim.batch import resolve_device

    ff = make_field(scene, clip, ref, 8, resolve_device(device))
    tf = time_field(ff, repeats=3, graph=False)
    o = ff.outputs()
    log(f"[4/6] force field, 8 worlds x {ff.nanchor} anchors: {tf['total_ms']:.1f} ms/step, active anchors "
        f"{tf['active_anchors']}, |wrench| {np.linalg.norm(o['wrench_cmd'], axis=1).mean():.2f} (mean), "
        f"fit residual {np.linalg.norm(o['wrench_cmd'] - o['wrench_achieved'], axis=1).mean():.3f}")
    from fold_warp.rl import TrainConfig

    t = time.time()
    res = {}
    for st in PIPELINE:
        cfg = TrainConfig(hand=hand, task=task, root=str(root), run_dir=str(out / "train" / st), format=fmt or "",
                          preset="quickstart", device=device, overrides={"encoder.samples_per_step": 1})
        res[st] = train_or_reuse(st, cfg)
    ret = res["residual"]["final_mean_reward"]  # null until enough episodes ran at zero assistance
    ret = "n/a (no episode finished at zero assistance yet)" if ret is None else f"{ret:.3f}"
    log(f"[5/6] training pipeline (quickstart preset, {time.time() - t:.0f} s): imitator "
        f"{res['imitator']['epochs']} epochs, encoder loss {res['encoder']['first_loss']:.3f} -> "
        f"{res['encoder']['final_loss']:.3f}, residual {res['residual']['epochs']} epochs (VOC zero at epoch "
        f"{res['residual']['voc_zero_epoch']}, mean return of the last unassisted episodes {ret}) "
        f"-> {out / 'train'}")
    from fold_warp.eval.evaluate import evaluate
    from fold_warp.eval.report import report
    from fold_warp.export.usd import export_run

    t = time.time()
    runs = [out / "train" / "imitator", out / "train" / "residual"]
    for r in runs:
        evaluate(r, episodes=2, device=device)
    rep = report(runs, out / "report")
    usd = export_run(out / "train" / "residual", out / "rollout.usda", worlds=(0, 1), frames=(0, 120))
    log(f"[6/6] zero-assistance evaluation, report and USD export ({time.time() - t:.0f} s):\n")
    log(Path(rep["report"]).read_text().split("\n![")[0])
    artefacts = {"report": rep["report"], "metrics table": rep["csv"],
                 "eval.json": out / "train" / "residual" / "eval.json", "USD rollout": usd}
    log("artefacts:")
    for name, p in artefacts.items():
        log(f"  {name:>14}: {p}")
    log(f"  {'plots':>14}: " + ", ".join(rep["plots"]))
    log("\nThe quickstart preset trains for a handful of epochs only: the numbers show the pipeline working,\n"
        "not FoLD's results. Next: `fold-warp train pipeline --preset paper --device cuda ...` (README).")
    return {"sim_check": check, "reference": ref_path, "field": tf, "train": res, "artefacts": artefacts,
            "plots": rep["plots"]}
