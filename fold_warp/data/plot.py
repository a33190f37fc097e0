"""A one-page picture of a demo: object trajectory, articulation, hand-object distances."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fold_warp.data.demo import SIDES, Demo


def hand_object_distance(demo: Demo, n_surface: int = 6000, seed: int = 0) -> dict:
    """Per hand (T,) distance (m) from the nearest keypoint (or the wrist) to the object surface,
    against a dense surface sample of both parts at each frame's articulation."""
    import trimesh
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    samples = {}
    for part, (v, f) in demo.parts.items():
        mesh = trimesh.Trimesh(v, f, process=False)
        pts, _ = trimesh.sample.sample_surface(mesh, n_surface, seed=int(rng.integers(1 << 31)))
        samples[part] = np.asarray(pts)
    out = {}
    for side in SIDES:
        h = demo.hands[side]
        q = h.joints if h.joints is not None else h.wrist_pos[:, None, :]
        best = np.full(demo.T, np.inf)
        for part, pts in samples.items():
            local = demo.world_to_part(q, part)  # (T, K, 3)
            tree = cKDTree(pts)
            dist, _ = tree.query(local.reshape(-1, 3))
            best = np.minimum(best, dist.reshape(demo.T, -1).min(axis=1))
        out[side] = best
    return out


def plot_demo(demo: Demo, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    t = np.arange(demo.T) / demo.fps
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for i, c in enumerate("xyz"):
        ax[0].plot(t, demo.object_pos[:, i], label=c)
    ax[0].set_ylabel("object position (m)")
    ax[0].legend(loc="upper right", ncol=3)
    ax[1].plot(t, np.degrees(demo.articulation), color="tab:purple")
    ax[1].set_ylabel("articulation (deg)")
    dist = hand_object_distance(demo)
    for side, color in zip(SIDES, ("tab:blue", "tab:red")):
        ax[2].plot(t, dist[side] * 100, color=color, label=f"{side} hand")
        cl = demo.hands[side].contact_links
        if cl is not None:
            touch = (cl[..., 3] >= 0).any(axis=1)
            ax[2].fill_between(t, 0, touch * 0.5, color=color, alpha=0.2, step="mid")
    what = "nearest keypoint" if demo.has_finger_keypoints else "wrist"
    ax[2].set_ylabel(f"{what} to object (cm)")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(loc="upper right")
    ax[2].set_ylim(bottom=0)
    fig.suptitle(f"{demo.name} ({demo.object_name}), {demo.T} frames at {demo.fps:g} Hz; shaded: contact")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
