"""The learning check of issue 25: does FoLD beat replaying its imitator, in one GPU call?

Trains the grid's cell (``configs/sweeps/learning_check.yaml``: allegro + box-30-230, the imitator,
the field encoder, the FoLD residual and the DexMachina baseline under the paper preset with a faster
VOC schedule), evaluates both at zero assistance with the replay row (the frozen imitator alone on
the dynamic object), and writes ``learning_check.json``:

- ``device_name`` (as torch reports it), ``budget`` (the grid's overrides and the epochs each stage ran),
- ``rows``: one per method (``replay``, ``baseline``, ``fold``) with method, hand, task, sr, pos_cm, rot_deg,
  joint_deg (and add_auc, contact_mean),
- ``curves``: per stage, per epoch, the task reward, the VOC's upper kp, the actor's learning rate, the
  KL and the zero-assistance probe (eval/sr ... every ``eval_every`` epochs),
- ``bar``: FoLD SR >= replay + 0.10 with the lid error below replay's, the baseline's SR above replay's;
  beside it (not criteria) the imitator's probe range and ``static_sr``, the SR of an object that never
  moves (the ``static object`` row: where it is near 1 no policy can beat a replay that leaves the
  object standing by the margin, and SR says nothing on that clip).

A ``learning_check.png`` beside it plots the curves. At tiny sizes (``--override``) the same driver is a
CPU test (tests/test_device_drivers.py).

    python benchmarks/device/learning_check.py --root DEMOS --device cuda --out $OUT/learning_check.json
        [--grid configs/sweeps/learning_check.yaml] [--run-root R] [--split] [--override key=value ...]
        [--eval-steps N]   (fewer than the whole clip: quick checks only)  [--seed S]  (the training seed)
    python benchmarks/device/learning_check.py --root DEMOS --run-root R --partial "NVIDIA H200" --out ...
        (a check cut off: the curves of R's runs so far, without evaluating)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROW_KEYS = {"sr": "sr", "pos_cm": "pos_cm", "rot_deg": "rot_deg", "joint_deg": "joint_deg", "add_auc": "add_auc",
            "contact_mean": "contact_mean", "diverged": "diverged", "sim_nan_worlds": "sim_nan_worlds"}
CURVE_KEYS = ("reward/task", "voc/kp_upper", "loss/lr", "loss/approx_kl", "loss/clip_frac", "episode/mean_length",
              "eval/sr", "eval/pos_cm", "eval/rot_deg", "eval/joint_deg")
SR_MARGIN = 0.10


def _grid(path, run_root, overrides) -> dict:
    from fold_warp.rl.preset import Preset
    from fold_warp.train.sweep import load_grid

    g = load_grid(path)
    if run_root:
        g["run_root"] = str(run_root)
    ov = dict(g.get("overrides") or {})
    for kv in overrides:
        k, _, v = kv.partition("=")
        ov[k] = v
    g["overrides"] = ov
    Preset.load(g.get("preset", "quickstart"), ov)  # a bad key or value is an error now, not after training
    return g


def _train(grid, root, device, split: bool, log_dir: Path, seed: int = 0) -> dict:
    """The cell's stages (training seed `seed`): the shared ones (imitator, encoder) in this process, then
    the methods' own stages, as concurrent processes on the one device with `split`."""
    from fold_warp.rl.stages import METHODS
    from fold_warp.train.sweep import cell_stages, run_cell

    hand, task = grid["hands"][0], grid["tasks"][0]
    stages = cell_stages(grid)
    own = [METHODS[m].name for m in grid["methods"]]
    shared = [s for s in stages if s not in own]
    times = {}
    t0 = time.time()
    run_cell(hand, task, shared, grid, root, device, seed)
    times["shared_s"] = time.time() - t0
    t0 = time.time()
    if split and len(own) > 1:
        gpath = log_dir / "learning_check_grid.json"
        gpath.write_text(json.dumps(grid))
        procs = []
        for st in own:
            code = ("import json, logging, sys; from fold_warp.train.sweep import run_cell; "
                    "logging.basicConfig(level=logging.INFO, format='%(message)s', stream=sys.stderr); "
                    f"g = json.load(open({str(gpath)!r})); run_cell({hand!r}, {task!r}, [{st!r}], g, {str(root)!r}, "
                    f"{device!r}, {seed!r})")
            log = open(log_dir / f"learning_check_{st}.log", "w")
            procs.append((st, subprocess.Popen([sys.executable, "-c", code], stdout=log, stderr=subprocess.STDOUT)))
        failed = [st for st, p in procs if p.wait() != 0]
        if failed:
            raise SystemExit(f"learning check: stage(s) {failed} failed (logs in {log_dir})")
    else:
        run_cell(hand, task, own, grid, root, device, seed)
    times["methods_s"] = time.time() - t0
    return times


def _curves(run: Path) -> dict:
    p = run / "scalars.jsonl"
    out = {"epoch": []}
    if not p.exists():
        return out
    rows = [json.loads(x) for x in p.read_text().splitlines() if x.strip()]
    for r in rows:
        out["epoch"].append(r.get("epoch", r.get("step")))
        for k in CURVE_KEYS:
            out.setdefault(k, []).append(r.get(k))
    return out


def _row(method, hand, task, agg) -> dict:
    return {"method": method, "hand": hand, "task": task, **{k: agg.get(src) for k, src in ROW_KEYS.items()}}


def _divergence(row) -> str:
    """The log line's warning for a row whose evaluation diverged (a NaN world: its errors are not
    tracking errors), '' otherwise."""
    if not row.get("diverged"):
        return ""
    return f"  DIVERGED ({row.get('sim_nan_worlds') or 0} NaN world(s): pos/rot/lid are not tracking errors)"


def check(grid, device, steps=None) -> dict:
    """Evaluate the cell's runs (zero assistance, the replay row; `steps` control steps, None: the whole
    clip, the protocol) and build learning_check.json's body."""
    import torch

    from fold_warp.eval.evaluate import evaluate
    from fold_warp.rl.stages import METHODS

    hand, task = grid["hands"][0], grid["tasks"][0]
    base = Path(grid["run_root"]) / hand / task
    rows, curves, epochs, replay, health, static = [], {}, {}, None, {}, None
    for m in grid["methods"]:
        run = base / METHODS[m].name
        ev = evaluate(run, 1, device, steps=steps)
        if replay is None and ev.get("replay", {}).get("available"):
            replay = _row("replay", hand, task, ev["replay"]["aggregate"])
        static = static or _row("static object", hand, task, ev["static_object"])
        rows.append(_row("fold" if m == "fold" else "baseline" if m == "dexmachina" else m, hand, task, ev["aggregate"]))
        curves[METHODS[m].name] = _curves(run)
    for st in ("imitator", "encoder", *(METHODS[m].name for m in grid["methods"])):
        s = base / st / "summary.json"
        if s.exists():
            d = json.loads(s.read_text())
            epochs[st] = d.get("epochs")
            if "step_mode" in d:  # how each PPO stage's step ran, and the critic warm-up's KL (~0 when the
                health[st] = {k: d.get(k) for k in ("step_mode", "frozen_actor_kl_max")}  # rollout is consistent)
    curves["imitator"] = _curves(base / "imitator")
    if replay is not None:
        rows.insert(0, replay)
    rows.append(static)
    by = {r["method"]: r for r in rows}
    bar = {"sr_margin": SR_MARGIN}
    if "replay" in by and "fold" in by:
        bar["fold_sr_gain"] = by["fold"]["sr"] - by["replay"]["sr"]
        bar["fold_lid_below_replay"] = by["fold"]["joint_deg"] < by["replay"]["joint_deg"]
        bar["fold_passed"] = bool(bar["fold_sr_gain"] >= SR_MARGIN and bar["fold_lid_below_replay"])
    if "replay" in by and "baseline" in by:
        bar["baseline_above_replay"] = bool(by["baseline"]["sr"] > by["replay"]["sr"])
    bar["passed"] = bool(bar.get("fold_passed") and bar.get("baseline_above_replay"))
    bar["static_sr"] = static["sr"]  # not a criterion: the SR of moving nothing (saturated near 1)
    probes = [x for x in curves["imitator"].get("eval/sr", []) if x is not None]
    if probes:  # not a criterion: how far the replay row's imitator moved between its probes (the H100's
        # inspire + ketchup check: 0.15-1.0 over 80 epochs, 0.157 for the final policy the replay row uses)
        bar["imitator_probe_sr"] = {"min": min(probes), "max": max(probes), "last": probes[-1], "n": len(probes)}
    dev = torch.device(device) if device else torch.device("cpu")
    name = torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu"
    return {"device_name": name, "hand": hand, "task": task, "preset": grid.get("preset"),
            "budget": {"overrides": grid["overrides"], "epochs": epochs}, "rows": rows, "bar": bar, "curves": curves,
            "stages": health}


def partial(grid, device_name: str) -> dict:
    """learning_check.json's body from the run folders alone, for a check that did not finish (the
    machine went back mid-training): every stage's curves so far, no rows and no bar."""
    hand, task = grid["hands"][0], grid["tasks"][0]
    base = Path(grid["run_root"]) / hand / task
    curves = {p.name: _curves(p) for p in sorted(base.iterdir()) if (p / "scalars.jsonl").exists()} if base.is_dir() else {}
    return {"device_name": device_name, "hand": hand, "task": task, "partial": True, "budget": grid.get("overrides"),
            "epochs": {st: len(c["epoch"]) for st, c in curves.items()}, "rows": [], "curves": curves, "bar": None}


def plot(result, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("reward/task", "task reward"), ("voc/kp_upper", "VOC kp (upper)"),
              ("episode/mean_length", "episode length (steps)"), ("eval/sr", "zero-assistance SR"),
              ("loss/lr", "actor learning rate"), ("loss/approx_kl", "KL"), ("eval/pos_cm", "zero-assistance pos. (cm)"),
              ("eval/joint_deg", "lid error (deg)"))
    fig, axes = plt.subplots(2, 4, figsize=(17, 7))
    for ax, (k, title) in zip(axes.ravel(), panels):
        for st, c in result["curves"].items():
            pts = [(e, v) for e, v in zip(c.get("epoch", []), c.get(k, [])) if v is not None]
            if pts:
                ax.plot(*zip(*pts), label=st, marker="." if k.startswith("eval/") else None)
        if k.startswith("eval/"):
            for method, ls in (("replay", "--"), ("static object", ":")):
                rep = next((r for r in result["rows"] if r["method"] == method), None)
                if rep is not None and rep.get(k.split("/")[1]) is not None:
                    ax.axhline(rep[k.split("/")[1]], color="k", ls=ls, lw=1, label=method)
        ax.set_title(title)
        ax.set_xlabel("epoch")
        if k == "loss/lr":
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    what = " (partial: training did not finish)" if result.get("partial") else ""
    fig.suptitle(f"learning check: {result['hand']} + {result['task']} on {result['device_name']}{what}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default=str(Path(__file__).resolve().parents[2] / "configs/sweeps/learning_check.yaml"))
    ap.add_argument("--root", required=True, help="demo root (fold-warp demo synth --out DIR)")
    ap.add_argument("--device", default=None)
    ap.add_argument("--run-root", default=None, help="where the runs go (default: the grid's run_root)")
    ap.add_argument("--split", action="store_true", help="the methods' stages as concurrent processes")
    ap.add_argument("--override", action="append", default=[], help="key=value on top of the grid's overrides")
    ap.add_argument("--seed", type=int, default=0, help="the training seed of every stage (one check per seed: "
                    "a result on one seed is one draw)")
    ap.add_argument("--eval-steps", type=int, default=None, help="evaluate this many steps (default: the whole clip)")
    ap.add_argument("--partial", metavar="DEVICE_NAME", default=None,
                    help="no training: the curves of the runs under --run-root so far (a check cut off), on DEVICE_NAME")
    ap.add_argument("--out", default="learning_check.json")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    grid = _grid(a.grid, a.run_root, a.override)
    if a.partial:
        result = partial(grid, a.partial)
        out.write_text(json.dumps(result, indent=2))
        plot(result, out.with_suffix(".png"))
        print("partial:", json.dumps(result["epochs"]))
        return 0
    t0 = time.time()
    times = _train(grid, a.root, a.device, a.split, out.parent, a.seed)
    result = check(grid, a.device, a.eval_steps)
    result["seed"] = a.seed
    result["wall_s"] = {**times, "total_s": time.time() - t0}
    out.write_text(json.dumps(result, indent=2))
    plot(result, out.with_suffix(".png"))
    for r in result["rows"]:
        print(f"{r['method']:>13}: SR {r['sr']:.3f}  ADD-AUC {r['add_auc']:.3f}  pos {r['pos_cm']:.2f} cm  "
              f"rot {r['rot_deg']:.2f} deg  lid {r['joint_deg']:.2f} deg" + _divergence(r))
    print("bar:", json.dumps(result["bar"]))
    return 0


if __name__ == "__main__":
    import logging

    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)  # the library's notes and warnings
    sys.exit(main())
