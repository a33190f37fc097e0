"""The quickstart job as a library function (fold_warp.quickstart), without the CLI."""

import json
from pathlib import Path

import pytest

from fold_warp.errors import FoldError


def test_task_without_root_is_refused_before_anything_is_written(tmp_path):
    from fold_warp.quickstart import quickstart

    lines = []
    with pytest.raises(FoldError, match="--task needs --root"):
        quickstart(tmp_path / "qs", task="box-30-230-s01-use_01", log=lines.append)
    assert lines == [] and not (tmp_path / "qs").exists()


def test_train_or_reuse_keeps_finished_runs_and_restarts_unfinished_ones(tmp_path):
    """A rerun of the quickstart: a finished stage (summary.json) is reused as it is, an unfinished one
    (config.yaml or a checkpoint, no summary) trained again from an empty folder, an empty one trained."""
    from fold_warp.quickstart import train_or_reuse
    from fold_warp.rl import TrainConfig

    calls = []

    def fake_train(stage, cfg, progress=True):
        run = tmp_path / stage
        calls.append((stage, sorted(p.name for p in run.rglob("*")) if run.exists() else None, progress))
        return {"stage": stage, "epochs": 3}

    done = tmp_path / "imitator"
    done.mkdir()
    (done / "summary.json").write_text(json.dumps({"epochs": 6, "final_mean_reward": 1.5}))
    (done / "config.yaml").write_text("stage: imitator\n")
    half = tmp_path / "encoder"
    (half / "checkpoints").mkdir(parents=True)
    (half / "checkpoints" / "latest.pt").write_bytes(b"x")
    (half / "config.yaml").write_text("stage: encoder\n")
    started = tmp_path / "baseline"
    started.mkdir()
    (started / "config.yaml").write_text("stage: baseline\n")

    cfg = lambda st: TrainConfig(task="t", run_dir=str(tmp_path / st))  # noqa: E731
    assert train_or_reuse("imitator", cfg("imitator"), fake_train) == {"epochs": 6, "final_mean_reward": 1.5}
    assert calls == []  # reused, not trained
    assert (done / "config.yaml").exists()
    assert train_or_reuse("encoder", cfg("encoder"), fake_train) == {"stage": "encoder", "epochs": 3}
    assert train_or_reuse("baseline", cfg("baseline"), fake_train) == {"stage": "baseline", "epochs": 3}
    assert train_or_reuse("residual", cfg("residual"), fake_train) == {"stage": "residual", "epochs": 3}
    # the unfinished folders were removed before training; nothing of them is left for train to see
    assert calls == [("encoder", None, False), ("baseline", None, False), ("residual", None, False)]


def test_stage_list_names_every_step_the_job_runs():
    from fold_warp.train.pipeline import PIPELINE
    from fold_warp.quickstart import QUICKSTART_STAGES

    text = " ".join(QUICKSTART_STAGES)
    assert PIPELINE == ("imitator", "encoder", "residual")
    for word in ("simulation check", "retargeting", "force field", "imitator", "encoder", "residual",
                 "evaluation", "USD export"):
        assert word in text


@pytest.mark.slow
def test_quickstart_end_to_end(tmp_path):
    """The whole job (about 2 minutes on 2 cores): every artefact it lists exists, a rerun reuses the
    trained stages."""
    from fold_warp.quickstart import quickstart

    lines = []
    res = quickstart(tmp_path / "qs", device="cpu", log=lines.append)
    text = "\n".join(lines)
    for k in range(1, 7):
        assert f"[{k}/6]" in text
    for p in res["artefacts"].values():
        assert Path(p).exists()
    assert res["train"]["residual"]["epochs"] > 0 and res["sim_check"]["nan_worlds"] == 0
    again = quickstart(tmp_path / "qs", device="cpu", log=lambda _: None)
    assert again["train"] == res["train"]
