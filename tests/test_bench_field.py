"""benchmarks/bench_field.py's FoldEnv-state sequence (``--env-steps``): the states it records are the
env's own consecutive steps, and the warm field solves every one of them."""

import importlib.util
import json
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_field.py"


def _module():
    spec = importlib.util.spec_from_file_location("bench_field", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_env_sequence_records_consecutive_env_steps(env_setup):
    scene, clip, ref = env_setup
    seq = _module().env_sequence(scene, clip, ref, nworld=4, steps=5, noise=0.1, device="cpu", seed=2)
    assert len(seq) == 5
    for (q0, _, t0, _), (q1, v1, t1, done1) in zip(seq, seq[1:]):
        assert q1.shape == q0.shape and v1.shape[0] == 4 and np.isfinite(q1).all()
        live = ~done1  # a world that did not reset advanced one clip step; the state moved
        assert (t1[live] == t0[live] + 1).all(), (t0, t1, done1)
        assert np.abs(q1 - q0).max() > 0


def test_bench_field_times_the_warm_field_on_env_states(tmp_path):
    out = tmp_path / "f.json"
    _module().main(["--device", "cpu", "--nworld", "8", "--repeats", "3", "--env-steps", "3", "--no-proxsuite",
                    "--no-ipm", "--env-warm-steps", "8,0", "--out", str(out)])
    row = json.loads(out.read_text())["rows"][0]
    e, cold = row["warp_warm_env"], row["warp_warm_env_ws0"]
    for r in (e, cold):
        assert r["ms"] > 0 and r["not_converged"] == 0 and sum(r["status_counts"].values()) == 8
        assert 0 <= r["ipm_iterations"]["mean"] <= r["ipm_iterations"]["max"] <= 30
    # warm_steps 0: every world of the last state solved cold (the interior point runs in each)
    assert cold["ipm_iterations"]["mean"] >= 6 > e["ipm_iterations"]["mean"]
    assert json.loads(out.read_text())["env_steps"] == 3
