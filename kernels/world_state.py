"""Per-world health checks and masked state writes for batched MuJoCo-Warp data.

``check_worlds`` flags worlds whose state is not finite (NaN/Inf in qpos, qvel or qacc) and counts,
per world, steps with a non-finite state and steps with an overflow bit set; it then clears the
overflow bitmask so the next step reports afresh. ``write_masked`` copies given rows into the
state arrays for the worlds selected by a mask. Both are pure device launches (graph-capturable).
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def _check_worlds(
    qpos: wp.array2d(dtype=float),
    qvel: wp.array2d(dtype=float),
    qacc: wp.array2d(dtype=float),
    overflow: wp.array(dtype=int),
    bad: wp.array(dtype=wp.bool),
    nan_count: wp.array(dtype=int),
    overflow_count: wp.array(dtype=int),
):
    w = wp.tid()
    nonfinite = int(0)
    for i in range(qpos.shape[1]):
        if not wp.isfinite(qpos[w, i]):
            nonfinite += 1
    for i in range(qvel.shape[1]):
        if not (wp.isfinite(qvel[w, i]) and wp.isfinite(qacc[w, i])):
            nonfinite += 1
    bad[w] = nonfinite > 0
    if nonfinite > 0:
        nan_count[w] = nan_count[w] + 1
    if overflow[w] != 0:
        overflow_count[w] = overflow_count[w] + 1
        overflow[w] = 0


def check_worlds(qpos, qvel, qacc, overflow, bad, nan_count, overflow_count) -> None:
    """Launch the health check over all worlds (arrays as in mujoco_warp.Data, counters int32)."""
    wp.launch(_check_worlds, dim=qpos.shape[0], inputs=[qpos, qvel, qacc, overflow],
              outputs=[bad, nan_count, overflow_count], device=qpos.device)


@wp.kernel
def _write_masked(mask: wp.array(dtype=wp.bool), src: wp.array2d(dtype=float), dst: wp.array2d(dtype=float)):
    w, i = wp.tid()
    if mask[w]:
        dst[w, i] = src[w, i]


def write_masked(mask, src, dst) -> None:
    """dst[w] = src[w] for every world w with mask[w] (src, dst: (nworld, n) float arrays)."""
    if dst.shape[1] == 0:
        return
    wp.launch(_write_masked, dim=dst.shape, inputs=[mask, src], outputs=[dst], device=dst.device)
