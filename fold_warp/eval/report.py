"""Paper-style tables and plots from evaluated runs (``eval.json`` / ``eval_frames.npz``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from fold_warp.errors import FoldError
from fold_warp.eval.metrics import KEYS, POS_THRESH, ROT_THRESH_DEG, aggregate

LABELS = {"sr": "SR", "pos_cm": "Pos. (cm)", "rot_deg": "Rot. (deg)", "joint_deg": "Joint (deg)",
          "contact_mean": "Contact Mean"}


def _load(run: Path) -> dict:
    p = run / "eval.json"
    if not p.exists():
        raise FoldError(f"{run}: no eval.json; run `fold-warp evaluate --run-dir {run}` first")
    return json.loads(p.read_text())


def report(runs, out) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    evals = [(Path(r), _load(Path(r))) for r in runs]
    cells = [{"hand": e["hand"], "task": e["task"], "method": e["method"], "diverged": e["aggregate"]["diverged"],
              **{k: e["aggregate"][k] for k in KEYS}} for _, e in evals]
    agg = aggregate(cells)
    methods = sorted(agg["overall"])
    hands = sorted({c["hand"] for c in cells})
    # tables: methods x hands (per-hand macro averages) and the overall macro average
    lines = ["| method | hand | " + " | ".join(LABELS[k] for k in KEYS) + " |", "|---|---|" + "---|" * len(KEYS)]
    rows = []
    for m in methods:
        for h in hands + ["all"]:
            v = agg["overall"].get(m) if h == "all" else agg["per_hand"][m].get(h)
            if not v:
                continue
            rows.append([m, h] + [v.get(k, float("nan")) for k in KEYS])
            lines.append(f"| {m} | {h} | " + " | ".join(f"{v.get(k, float('nan')):.3f}" for k in KEYS) + " |")
    if agg["excluded_diverged"]:
        lines.append("")
        lines.append("Excluded (numerically diverged, for every method): " +
                     ", ".join(f"{h}/{t}" for h, t in agg["excluded_diverged"]))
    md = "# Evaluation (zero assistance, deterministic)\n\n" + "\n".join(lines) + "\n"
    with open(out / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "hand"] + list(KEYS))
        w.writerows(rows)
    plots = []
    # per-frame errors against the thresholds
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for run, e in evals:
        z = np.load(run / "eval_frames.npz")
        t = np.arange(z["pos_err_m"].shape[1]) / float(z["rate_hz"])
        ax[0].plot(t, 100 * z["pos_err_m"][0], label=f"{e['method']} {e['hand']} {e['task']}")
        ax[1].plot(t, z["rot_err_deg"][0])
    ax[0].axhline(100 * POS_THRESH, color="k", ls="--", lw=1)
    ax[1].axhline(ROT_THRESH_DEG, color="k", ls="--", lw=1)
    ax[0].set_ylabel("root position error (cm)")
    ax[1].set_ylabel("root rotation error (deg)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=100)
    plt.close(fig)
    plots.append("errors.png")
    # SR per hand and method
    fig, ax = plt.subplots(figsize=(6, 3.5))
    width = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        ax.bar(np.arange(len(hands)) + i * width, [agg["per_hand"][m].get(h, {}).get("sr", 0) for h in hands], width,
               label=m)
    ax.set_xticks(np.arange(len(hands)) + 0.4 - width / 2)
    ax.set_xticklabels(hands)
    ax.set_ylabel("SR")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "sr.png", dpi=100)
    plt.close(fig)
    plots.append("sr.png")
    # training curves
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for run, e in evals:
        p = run / "scalars.jsonl"
        if p.exists():
            rs = [json.loads(x) for x in p.read_text().splitlines()]
            ys = [r.get("reward/task", np.nan) for r in rs]
            ax.plot([r["epoch"] for r in rs], ys, label=f"{e['method']} {e['hand']}")
    ax.set_xlabel("epoch")
    ax.set_ylabel("object tracking reward (mean per step)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "training.png", dpi=100)
    plt.close(fig)
    plots.append("training.png")
    # a force field on the object: arrows at the anchors, the contact region highlighted
    for run, e in evals:
        z = np.load(run / "eval_frames.npz")
        if "anchors" not in z.files:
            continue
        t = int(np.argmax(z["mask"][0].sum(-1)))
        p, f, m = z["anchors"][0, t], z["forces"][0, t], z["mask"][0, t]
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
        ax.scatter(*p[~m].T, s=4, c="0.7")
        ax.scatter(*p[m].T, s=12, c="tab:blue", label="contact region")
        ax.quiver(*p[m].T, *(f[m] * 0.01).T, color="tab:red", label="force (1 cm per N)")
        ax.set_title(f"{e['method']} {e['hand']} {e['task']}: field at step {t}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "field.png", dpi=100)
        plt.close(fig)
        plots.append("field.png")
        break
    md += "\n" + "\n".join(f"![{p}]({p})" for p in plots) + "\n"
    (out / "report.md").write_text(md)
    (out / "aggregate.json").write_text(json.dumps(agg, indent=2))
    return {"report": str(out / "report.md"), "csv": str(out / "metrics.csv"), "plots": [str(out / p) for p in plots],
            "aggregate": agg}
