"""The library functions behind `fold-warp` commands, called without the CLI: the train command's
stages and overrides (fold_warp.train.pipeline), the --format check (fold_warp.data.source.check_format)."""

import json
import logging

import pytest

from fold_warp.errors import DataError, FoldError


def test_parse_overrides():
    from fold_warp.train.pipeline import parse_overrides

    assert parse_overrides(["ppo.lr=1e-4", "ppo.hidden=[32,32]", "a=b=c"]) == {
        "ppo.lr": "1e-4", "ppo.hidden": "[32,32]", "a": "b=c"}
    assert parse_overrides([]) == {}
    with pytest.raises(FoldError, match="override 'ppo.lr': expected key=value"):
        parse_overrides(["ppo.lr"])


@pytest.fixture
def fake_train(monkeypatch):
    """fold_warp.train.runner.train replaced by a recorder: (stage, config, resume) per call."""
    import fold_warp.train.runner as runner

    calls = []

    def train(stage, cfg, resume=False, progress=True, from_last_good=False, override_config=False):
        calls.append((stage, cfg, resume, progress, from_last_good, override_config))
        return {"stage": stage, "run_dir": cfg.run_dir}

    monkeypatch.setattr(runner, "train", train)
    return calls


def test_single_stage_goes_to_the_run_folder_as_given(fake_train, tmp_path):
    from fold_warp.train.pipeline import train_stages

    res = train_stages("baseline", tmp_path / "r", resume=True, from_last_good=True, override_config=True,
                       progress=False, distributed=True, task="t", epochs=7, overrides={"ppo.lr": "1"})
    assert res == {"stage": "baseline", "run_dir": str(tmp_path / "r")}
    (st, cfg, resume, progress, last_good, override), = fake_train
    assert (st, resume, progress, last_good, override) == ("baseline", True, False, True, True)
    assert cfg.epochs == 7 and cfg.overrides == {"ppo.lr": "1"} and cfg.distributed


def test_pipeline_resume_starts_never_begun_stages_and_keeps_the_encoder_in_one_process(fake_train, tmp_path,
                                                                                        caplog):
    from fold_warp.train.pipeline import PIPELINE, train_stages

    caplog.set_level(logging.INFO, logger="fold_warp")

    (tmp_path / "p" / "imitator").mkdir(parents=True)
    (tmp_path / "p" / "imitator" / "summary.json").write_text(json.dumps({"epochs": 2}))
    res = train_stages("pipeline", tmp_path / "p", resume=True, distributed=True, task="t")
    assert list(res) == list(PIPELINE)
    assert [c[0] for c in fake_train] == list(PIPELINE)
    assert [c[1].run_dir for c in fake_train] == [str(tmp_path / "p" / s) for s in PIPELINE]
    # finished imitator: resumed (train skips it); encoder and residual never started: fresh starts
    assert [c[2] for c in fake_train] == [True, False, False]
    assert [c[1].distributed for c in fake_train] == [True, False, True]
    err = [r.getMessage() for r in caplog.records]  # the library logs; the CLI prints them on stderr
    assert err == [f"encoder: {tmp_path / 'p' / 'encoder'} never started: starting it",
                   f"residual: {tmp_path / 'p' / 'residual'} never started: starting it"]



def test_the_cli_prints_the_library_messages_and_quiet_hides_the_notes(fake_train, tmp_path, capsys):
    """`fold-warp` shows the library's log on stderr as plain lines (INFO and up); `--quiet` keeps
    warnings only, `--verbose` adds debug messages; main() leaves the `fold_warp` logger as it found it."""
    import logging

    from fold_warp.cli import main
    from fold_warp.train.pipeline import PIPELINE

    argv = ["train", "pipeline", "--run-dir", str(tmp_path / "p"), "--resume", "--task", "t"]
    notes = [f"{st}: {tmp_path / 'p' / st} never started: starting it" for st in PIPELINE]
    assert main(argv) == 0
    assert capsys.readouterr().err.splitlines() == notes
    assert main(["--quiet", *argv]) == 0
    assert capsys.readouterr().err == ""
    assert main(["--verbose", *argv]) == 0
    err = capsys.readouterr().err.splitlines()
    assert all(n in err for n in notes)
    logger = logging.getLogger("fold_warp")
    assert logger.handlers == [] and logger.level == logging.NOTSET
    with pytest.raises(SystemExit):  # one or the other
        main(["--quiet", "--verbose", *argv])
    capsys.readouterr()
    assert main([*argv, "-q"]) == 0  # after the command too
    assert capsys.readouterr().err == ""


def test_verbosity_flags_move_before_the_command_up_to_a_double_dash():
    from fold_warp.cli import _verbosity_first

    assert _verbosity_first(["train", "imitator", "--task", "t", "-q"]) == ["-q", "train", "imitator", "--task", "t"]
    assert _verbosity_first(["-v", "env", "check"]) == ["-v", "env", "check"]
    assert _verbosity_first(["sweep", "--", "-q"]) == ["sweep", "--", "-q"]

def test_check_format_against_the_folder_and_the_task(synth_root, tmp_path):
    from fold_warp.data.source import check_format

    task = "ketchup-30-130-s01-use_01"
    check_format(None, synth_root, task)  # no --format: nothing to check
    check_format("arctic", synth_root, task)
    check_format("arctic", synth_root)
    with pytest.raises(DataError, match=f"--format dexmachina: {synth_root} is a arctic folder"):
        check_format("dexmachina", synth_root, task)
    with pytest.raises(DataError, match=f"--format dexmachina: {synth_root} is laid out as a arctic folder"):
        check_format("dexmachina", synth_root)
    y = tmp_path / "k.yaml"
    y.write_text(f"name: k\nobject: ketchup\nsequence: s01/ketchup_use_01\nroot: {synth_root}\nformat: arctic\n")
    with pytest.raises(DataError, match="or the task YAML"):
        check_format("dexmachina", None, str(y))
