import numpy as np
import warp as wp

from fold_warp.kernels.world_state import check_worlds, write_masked
from fold_warp.sim.batch import init_warp


def test_check_worlds_matches_numpy():
    init_warp()
    rng = np.random.default_rng(0)
    nw, nq, nv = 37, 9, 8
    qpos = rng.normal(size=(nw, nq)).astype(np.float32)
    qvel = rng.normal(size=(nw, nv)).astype(np.float32)
    qacc = rng.normal(size=(nw, nv)).astype(np.float32)
    for arr in (qpos, qvel, qacc):
        idx = rng.integers(0, arr.size, 6)
        arr.flat[idx] = rng.choice([np.nan, np.inf, -np.inf], 6)
    ovf = rng.integers(0, 2, nw) * rng.integers(1, 16, nw)
    nan0 = rng.integers(0, 3, nw)
    ovf0 = rng.integers(0, 3, nw)
    A = lambda x, dt=float: wp.array(x, dtype=dt, device="cpu")  # noqa: E731
    d_ovf, bad, nanc, ovfc = A(ovf, int), wp.zeros(nw, dtype=wp.bool, device="cpu"), A(nan0, int), A(ovf0, int)
    check_worlds(A(qpos), A(qvel), A(qacc), d_ovf, bad, nanc, ovfc)
    want_bad = ~(np.isfinite(qpos).all(1) & np.isfinite(qvel).all(1) & np.isfinite(qacc).all(1))
    assert want_bad.any() and not want_bad.all()
    np.testing.assert_array_equal(bad.numpy(), want_bad)
    np.testing.assert_array_equal(nanc.numpy(), nan0 + want_bad)
    np.testing.assert_array_equal(ovfc.numpy(), ovf0 + (ovf != 0))
    np.testing.assert_array_equal(d_ovf.numpy(), 0)


def test_write_masked_matches_numpy():
    init_warp()
    rng = np.random.default_rng(1)
    src = rng.normal(size=(20, 5)).astype(np.float32)
    dst = rng.normal(size=(20, 5)).astype(np.float32)
    mask = rng.random(20) < 0.4
    out = wp.array(dst, dtype=float, device="cpu")
    write_masked(wp.array(mask, dtype=wp.bool, device="cpu"), wp.array(src, dtype=float, device="cpu"), out)
    np.testing.assert_array_equal(out.numpy(), np.where(mask[:, None], src, dst))
