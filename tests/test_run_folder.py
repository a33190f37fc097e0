"""Run folders (issue 18): --resume never starts over, one writer per folder, the saved settings
checked before anything is written, named errors for broken checkpoints with an explicit fallback,
and a resumed run's record (weights, best.pt, summary.json, scalars.jsonl) equal to an
uninterrupted run's, bit for bit on the CPU."""

import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from fold_warp.cli import main

TASK = "ketchup-30-130-s01-use_01"
EPOCHS = 4
# tiny baseline runs: the VOC forced to zero after epoch 1, so best.pt is selected within the budget
OVR = ["ppo.num_envs=4", "ppo.minibatch=32", "ppo.mini_epochs=1", "ppo.hidden=[32,32]", "checkpoint_every=2",
       "forced_zero_epoch=1", "selection_window=4"]


class Killed(Exception):
    """Stands for the process dying."""


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    from fold_warp.data.synthetic import write_arctic

    b = tmp_path_factory.mktemp("runfolder")
    write_arctic(b / "demos", seed=0, sequences=["s01/ketchup_use_01"])
    return b


def _args(base, run, *extra, stage="baseline", epochs=EPOCHS, task=TASK):
    return ["train", stage, "--hand", "xhand", "--task", task, "--root", str(base / "demos"), "--run-dir", str(run),
            "--device", "cpu", "--epochs", str(epochs), "--json", *OVR, *extra]


@pytest.fixture(scope="module")
def ref_run(base):
    """The uninterrupted run every resumed one is compared with."""
    run = base / "ref"
    assert main(_args(base, run)) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["best"]["epoch"] is not None  # best.pt is part of the comparison
    return run


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def _snapshot(run) -> dict:
    return {str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(run).rglob("*")) if p.is_file()}


def _strict_json(text):
    def bad(c):
        raise AssertionError(f"not valid JSON: {c}")

    return json.loads(text, parse_constant=bad)


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("error: "), err
    assert not any("Traceback" in x for x in err), err
    return err[-1]


def _assert_same_record(a: Path, b: Path):
    """b's record equals a's: weights, optimiser and selection state, best.pt bytes, summary.json
    (but the wall time and the folder name), scalars.jsonl (but the throughput)."""
    for name in ("policy.pt", "best.pt", "latest.pt"):
        assert (b / "checkpoints" / name).exists(), name
    pa = torch.load(a / "checkpoints" / "policy.pt", weights_only=False)["policy"]
    pb = torch.load(b / "checkpoints" / "policy.pt", weights_only=False)["policy"]
    assert pa.keys() == pb.keys()
    for k in pa:
        assert torch.equal(pa[k], pb[k]), k
    la = torch.load(a / "checkpoints" / "latest.pt", weights_only=False)
    lb = torch.load(b / "checkpoints" / "latest.pt", weights_only=False)
    assert la["epoch"] == lb["epoch"] == EPOCHS
    assert la["selection"] == lb["selection"]
    for sa, sb in zip(la["optimizer"]["state"].values(), lb["optimizer"]["state"].values()):
        for k in sa:
            assert torch.equal(torch.as_tensor(sa[k]), torch.as_tensor(sb[k])), k
    assert (a / "checkpoints" / "best.pt").read_bytes() == (b / "checkpoints" / "best.pt").read_bytes()

    def summary(run):
        s = _strict_json((run / "summary.json").read_text())
        s.pop("wall_s")
        return json.loads(json.dumps(s).replace(str(run), "<run>"))

    assert summary(a) == summary(b)

    def scalars(run):
        rows = [_strict_json(x) for x in (run / "scalars.jsonl").read_text().splitlines()]
        return [{k: v for k, v in r.items() if not k.startswith("perf/")} for r in rows]

    sa, sb = scalars(a), scalars(b)
    assert [r["epoch"] for r in sb] == list(range(EPOCHS))
    assert sa == sb


# ------------------------------------------------------------------ item 6: the record of a resumed run
def test_resumed_record_equals_uninterrupted(base, ref_run, monkeypatch, capsys):
    """Killed after logging epoch 3 (the checkpoint is epoch 2, best.pt may be newer): the resume trims
    scalars.jsonl to the checkpoint, puts back the reward window, the selection state and the best.pt
    of epoch 2, and ends with ref_run's record."""
    from fold_warp.rl.logger import Logger

    run = base / "killed"
    log = Logger.log

    def dying_log(self, epoch, scalars):
        log(self, epoch, scalars)
        if epoch == 3:
            raise Killed

    monkeypatch.setattr(Logger, "log", dying_log)
    with pytest.raises(Killed):
        main(_args(base, run))
    monkeypatch.setattr(Logger, "log", log)
    lines = (run / "scalars.jsonl").read_text().splitlines()
    assert [json.loads(x)["epoch"] for x in lines] == [0, 1, 2, 3]  # epochs 2 and 3 after the checkpoint
    assert torch.load(run / "checkpoints" / "latest.pt", weights_only=False)["epoch"] == 2
    assert not (run / "summary.json").exists()
    capsys.readouterr()
    assert main(_args(base, run, "--resume")) == 0  # the lock died with the run
    assert "resuming" in capsys.readouterr().err
    _assert_same_record(ref_run, run)


def test_kill_9_then_resume(base, ref_run, capsys):
    """A real SIGKILL after the first checkpoint: the lock it held is reported as stale, the resume ends
    with ref_run's record."""
    run = base / "kill9"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-m", "fold_warp.cli", *_args(base, run)], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        while not (run / "checkpoints" / "epoch_000002.pt").exists():
            assert p.poll() is None and time.time() - t0 < 240, "the run ended before its first checkpoint"
            time.sleep(0.05)
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.kill()
        p.wait()
    assert not (run / "summary.json").exists()
    assert json.loads((run / ".lock").read_text())["pid"] == p.pid  # left behind by the killed writer
    capsys.readouterr()
    assert main(_args(base, run, "--resume")) == 0
    err = capsys.readouterr().err
    assert f"pid {p.pid}" in err and "no longer holds it" in err
    assert (run / ".lock").read_text() == ""  # released
    _assert_same_record(ref_run, run)


# ------------------------------------------------------------------ item 5: a corrupt checkpoint
def test_truncated_latest_is_named_and_the_fallback_is_explicit(base, ref_run, capsys):
    run = _copy(ref_run, base / "corrupt")
    for name in ("summary.json", "checkpoints/policy.pt"):  # killed after its last checkpoint
        (run / name).unlink()
    for name in ("latest.pt", "epoch_000004.pt"):
        p = run / "checkpoints" / name
        p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    before = _snapshot(run)
    assert main(_args(base, run, "--resume")) == 2
    line = _error_line(capsys)
    assert str(run / "checkpoints" / "latest.pt") in line and "unreadable checkpoint" in line
    assert "epoch_000002.pt (epoch 2)" in line and "--resume-from-last-good" in line
    assert _snapshot(run) == before
    assert main(_args(base, run, "--resume", "--resume-from-last-good")) == 0
    err = capsys.readouterr().err
    assert "resuming from" in err and "epoch_000002.pt" in err
    _assert_same_record(ref_run, run)


# ------------------------------------------------------------------ item 1: --resume without a checkpoint
def test_resume_without_a_checkpoint_is_an_error_that_writes_nothing(base, ref_run, capsys):
    run = _copy(ref_run, base / "nolatest")
    (run / "checkpoints" / "latest.pt").unlink()
    before = _snapshot(run)
    assert main(_args(base, run, "--resume")) == 0  # finished: nothing to resume, nothing written
    assert "nothing to do" in capsys.readouterr().err
    assert _snapshot(run) == before
    (run / "summary.json").unlink()  # not finished
    before = _snapshot(run)
    assert main(_args(base, run, "--resume")) == 2
    line = _error_line(capsys)
    assert "latest.pt" in line and "epoch_000004.pt" in line and "--resume-from-last-good" in line
    for p in (run / "checkpoints").glob("epoch_*.pt"):
        p.unlink()
    before = _snapshot(run)
    assert main(_args(base, run, "--resume")) == 2
    assert "has no checkpoint" in _error_line(capsys)
    assert _snapshot(run) == before  # the finished policy.pt, best.pt, scalars: all untouched
    # a folder that never held a run: an error, and no folder made
    assert main(_args(base, base / "never", "--resume")) == 2
    assert "nothing to resume" in _error_line(capsys)
    assert not (base / "never").exists()
    (base / "empty").mkdir()  # one the user made: left empty
    assert main(_args(base, base / "empty", "--resume")) == 2
    assert "nothing to resume" in _error_line(capsys)
    assert list((base / "empty").iterdir()) == []
    # a fresh start into a run: refused
    assert main(_args(base, run)) == 2
    assert "already holds a run" in _error_line(capsys)
    assert _snapshot(run) == before


# ------------------------------------------------------------------ item 2: one writer per folder
def test_a_second_writer_is_refused_and_a_killed_holder_is_reported(base, ref_run, capsys, caplog):
    from fold_warp.rl.run_folder import RunLock

    run = _copy(ref_run, base / "locked")
    code = ("import sys, time; from fold_warp.rl.run_folder import RunLock; RunLock(sys.argv[1]).acquire(); "
            "print('locked', flush=True); time.sleep(120)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(run)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        before = _snapshot(run)
        for extra in ((), ("--resume",)):  # a second run, and a second --resume, while the first writes
            assert main(_args(base, run, *extra)) == 2
            line = _error_line(capsys)
            assert f"in use by another training process: pid {holder.pid}" in line, line
        assert _snapshot(run) == before
    finally:
        holder.kill()
        holder.wait()
    lock = RunLock(run).acquire()
    try:
        assert lock.stale["pid"] == holder.pid  # named, and taken over
        assert f"pid {holder.pid}" in caplog.text  # a warning (the CLI prints it on stderr)
        with pytest.raises(Exception, match=f"pid {os.getpid()}"):  # one writer, even in one process
            RunLock(run).acquire()
    finally:
        lock.release()
    assert RunLock(run).acquire().stale is None  # a clean release leaves nothing to report


# ------------------------------------------------------------------ items 3 and 4: settings on resume
def test_changed_settings_on_resume_are_one_line_errors_that_write_nothing(base, ref_run, capsys):
    run = _copy(ref_run, base / "changed")
    before = _snapshot(run)
    config = (run / "config.yaml").read_bytes()
    cases = [
        (("--seed", "7", "ppo.lr=0.01", "ppo.num_envs=8"), ["--seed 0 -> 7", "ppo.lr 0.0003 -> 0.01", "ppo.num_envs 4 -> 8"]),
        (("--hand", "inspire"), ["--hand xhand -> inspire"]),
        (("--preset", "paper"), ["--preset quickstart -> paper", "epochs.imitator 6 -> 1000"]),
        (("ppo.clip=0.5",), ["ppo.clip 0.2 -> 0.5"]),
        (("--override-config", "--seed", "7"), ["--seed 0 -> 7", "--override-config allows only"]),
    ]
    for extra, expected in cases:
        assert main(_args(base, run, "--resume", *extra)) == 2
        line = _error_line(capsys)
        for x in expected:
            assert x in line, (x, line)
        assert (run / "config.yaml").read_bytes() == config
        assert _snapshot(run) == before
    # a larger budget needs the flag
    assert main(_args(base, run, "--resume", epochs=EPOCHS + 1)) == 2
    line = _error_line(capsys)
    assert f"--epochs {EPOCHS} -> {EPOCHS + 1}" in line and "--override-config" in line
    assert _snapshot(run) == before
    # unchanged settings on a finished run: its summary, nothing trained or rewritten
    assert main(_args(base, run, "--resume")) == 0
    out = capsys.readouterr()
    assert "nothing to do" in out.err
    assert json.loads(out.out) == _strict_json((run / "summary.json").read_text())
    assert _snapshot(run) == before
    # the flag lets the budget grow: one more epoch, recorded in config.yaml
    assert main(_args(base, run, "--resume", "--override-config", epochs=EPOCHS + 1)) == 0
    import yaml

    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["train"]["epochs"] == EPOCHS + 1
    assert cfg["resume_changes"] == [{"epoch": EPOCHS, "changed": {"--epochs": [EPOCHS, EPOCHS + 1]}}]
    assert _strict_json((run / "summary.json").read_text())["epochs"] == EPOCHS + 1
    rows = [_strict_json(x) for x in (run / "scalars.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in rows] == list(range(EPOCHS + 1))


# ------------------------------------------------------------------ item 8: failed starts, the device
def test_a_failed_start_leaves_nothing_behind(base, capsys):
    """The demo root lacks the task's sequence: found only once the run has begun (config.yaml,
    checkpoints/ and the lock are written by then)."""
    run = base / "failed"
    missing = "box-30-230-s01-use_01"
    assert main(_args(base, run, stage="imitator", task=missing)) == 2
    assert "box" in _error_line(capsys)
    assert not run.exists()
    run.mkdir()  # a folder the user made: left as it was (empty)
    assert main(_args(base, run, "--preset", "nosuchpreset")) == 2
    assert "nosuchpreset" in _error_line(capsys)
    assert main(_args(base, run, stage="imitator", task=missing)) == 2
    _error_line(capsys)
    assert list(run.iterdir()) == []
    assert main(_args(base, run, stage="encoder", task=missing)) == 2
    _error_line(capsys)
    assert list(run.iterdir()) == []


def test_train_on_a_missing_gpu_fails_before_any_work(base, capsys):
    dev = f"cuda:{torch.cuda.device_count()}" if torch.cuda.is_available() else "cuda"
    run = base / "nogpu"
    args = _args(base, run)
    args[args.index("--device") + 1] = dev
    t0 = time.perf_counter()
    assert main(args) == 2
    assert time.perf_counter() - t0 < 2.0  # no retargeting, no environment
    line = _error_line(capsys)
    assert dev in line and "CUDA" in line
    assert not run.exists()
    # the Python API checks it too, before the demo is read
    from fold_warp.errors import FoldError
    from fold_warp.train import TrainConfig, train

    t0 = time.perf_counter()
    with pytest.raises(FoldError, match="CUDA"):
        train("imitator", TrainConfig(hand="xhand", task=TASK, root=str(base / "demos"), run_dir=str(run), device=dev))
    assert time.perf_counter() - t0 < 2.0
    assert not run.exists()


# ------------------------------------------------------------------ strict JSON records
def test_summary_and_scalars_are_strict_json(tmp_path):
    from fold_warp.rl.checkpoint import write_json
    from fold_warp.rl.logger import Logger, trim_scalars

    out = write_json(tmp_path / "s.json", {"a": float("nan"), "b": [float("inf"), 1.5], "c": {"d": -math.inf}})
    assert out == {"a": None, "b": [None, 1.5], "c": {"d": None}}
    assert _strict_json((tmp_path / "s.json").read_text()) == out
    log = Logger(tmp_path)
    for e in range(4):
        log.log(e, {"x": float("nan") if e == 1 else e})
    log.close()
    with open(tmp_path / "scalars.jsonl", "a") as f:
        f.write('{"epoch": 4, "x": ')  # torn by a kill
    assert trim_scalars(tmp_path / "scalars.jsonl", 3) == 2
    rows = [_strict_json(x) for x in (tmp_path / "scalars.jsonl").read_text().splitlines()]
    assert rows == [{"epoch": 0, "x": 0.0}, {"epoch": 1, "x": None}, {"epoch": 2, "x": 2.0}]


# ------------------------------------------------------------------ the pipeline
def test_pipeline_resume_skips_finished_resumes_interrupted_starts_new(base, monkeypatch, capsys):
    """(The encoder stage is replaced by a fake that writes an untrained encoder: the real one builds
    its field dataset for minutes on a CPU.)"""
    from fold_warp.field.encoder import FieldEncoder
    from fold_warp.rl import checkpoint as C
    from fold_warp.train import runner

    def fake_encoder(config, preset, run, progress):
        m = FieldEncoder(preset.latent_dim)
        C.atomic_save({"model": m.state_dict(), "latent_dim": m.latent_dim, "force_scale": float(m.force_scale)},
                      run / "encoder.pt")
        return C.write_json(run / "summary.json", {"stage": "encoder", "epochs": config.epochs})

    monkeypatch.setattr(runner, "_train_encoder", fake_encoder)
    p = base / "pipe"

    def pipe(*extra, epochs=1):
        a = _args(base, p, "--resume", *extra, stage="pipeline", epochs=epochs)
        return main(a)

    assert pipe() == 0
    out = capsys.readouterr()
    first = json.loads(out.out)
    for st in ("imitator", "encoder", "residual"):
        assert f"{st}: {p / st} never started: starting it" in out.err
    assert first["residual"]["epochs"] == 1
    imit = _snapshot(p / "imitator")
    enc = _snapshot(p / "encoder")
    (p / "residual" / "summary.json").unlink()  # killed after its last checkpoint
    (p / "residual" / "checkpoints" / "policy.pt").unlink()
    assert pipe() == 0
    out = capsys.readouterr()
    again = json.loads(out.out)
    assert f"imitator: {p / 'imitator'} finished (1 epochs): nothing to do" in out.err
    assert f"encoder: {p / 'encoder'} finished (1 epochs): nothing to do" in out.err
    assert f"residual: resuming {p / 'residual'} from latest.pt (epoch 1)" in out.err
    assert _snapshot(p / "imitator") == imit and _snapshot(p / "encoder") == enc
    for st in first:
        first[st].pop("wall_s", None)
        again[st].pop("wall_s", None)
    assert again == first
    # a different budget: refused at the first stage, nothing written
    assert pipe(epochs=2) == 2
    assert "--epochs 1 -> 2" in _error_line(capsys)
    assert _snapshot(p / "imitator") == imit
    # an encoder run that did not finish cannot be resumed (it keeps no checkpoints)
    (p / "encoder" / "summary.json").unlink()
    assert main(_args(base, p / "encoder", "--resume", stage="encoder", epochs=1)) == 2
    assert "keeps no checkpoints" in _error_line(capsys)


def test_config_comparison_rules(tmp_path):
    """A preset key the saved config lacks (added to the code later) needs --override-config; a
    TrainConfig field it lacks counts as its default; a key it had, changed, is refused even with
    the flag unless it is in RESUME_SAFE_KEYS; paths compare resolved."""
    import yaml

    from fold_warp.errors import ConfigMismatchError
    from fold_warp.rl.run_folder import check_resume_config

    saved = {"stage": "residual", "train": {"hand": "xhand", "seed": 0, "epochs": 10, "root": "demos"},
             "preset": {"ppo": {"lr": 3e-4, "hidden": [32, 32]}, "epochs": {"residual": 6}},
             "resolved": {"root": str((tmp_path / "demos").resolve()), "device": "cpu"}}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(saved))
    defaults = {"format": "", "hand": "allegro"}

    def new(**kw):
        cfg = json.loads(json.dumps(saved))
        cfg["train"]["format"] = ""  # a field added after the run was saved, at its default
        cfg["preset"]["ppo"]["hidden"] = (32, 32)  # a tuple from the Python API
        for k, v in kw.items():
            node = cfg
            *path, last = k.split("/")
            for p in path:
                node = node.setdefault(p, {})
            node[last] = v
        return cfg

    assert check_resume_config(tmp_path / "config.yaml", new(), train_defaults=defaults) == {}
    with pytest.raises(ConfigMismatchError, match=r"selection_window <unset> -> 30 \(pass --override-config"):
        check_resume_config(tmp_path / "config.yaml", new(**{"preset/selection_window": 30}), train_defaults=defaults)
    got = check_resume_config(tmp_path / "config.yaml", new(**{"preset/selection_window": 30, "train/epochs": 20,
                                                               "preset/epochs/residual": 12}),
                              override=True, train_defaults=defaults)
    assert got == {"selection_window": ("<unset>", 30), "--epochs": (10, 20), "epochs.residual": (6, 12)}
    with pytest.raises(ConfigMismatchError, match=r"ppo.hidden \[32, 32\] -> \[64, 64\]"):
        check_resume_config(tmp_path / "config.yaml", new(**{"preset/ppo/hidden": [64, 64]}), override=True,
                            train_defaults=defaults)
    with pytest.raises(ConfigMismatchError, match=r"--root .*demos -> .*other"):
        check_resume_config(tmp_path / "config.yaml", new(**{"resolved/root": str(tmp_path / "other")}),
                            train_defaults=defaults)
    with pytest.raises(ConfigMismatchError, match=r"--device cpu -> cuda"):
        check_resume_config(tmp_path / "config.yaml", new(**{"resolved/device": "cuda"}), override=True,
                            train_defaults=defaults)


def test_a_preset_key_added_after_the_run_counts_as_its_default(tmp_path):
    """A typed (preset_version 2) config.yaml written before `control_hz` / `motion_speed` /
    `epochs.chord` existed resumes without --override-config when this version runs them at their
    defaults (it ran at them); a non-default value of such a key is still refused."""
    import yaml

    from fold_warp.errors import ConfigMismatchError
    from fold_warp.rl.run_folder import PRESET_VERSION, check_resume_config
    from fold_warp.rl.preset import Preset
    from fold_warp.train.runner import _saved_preset

    cur = Preset.from_dict({}).to_dict()  # every key at its default
    old = json.loads(json.dumps(cur))
    for k in ("control_hz", "motion_speed"):
        assert k in old
        del old[k]
    del old["epochs"]["chord"]
    base = {"stage": "imitator", "train": {"hand": "xhand", "seed": 0}, "preset_version": PRESET_VERSION,
            "resolved": {"root": None, "device": "cpu"}}
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({**base, "preset": old}))
    assert check_resume_config(tmp_path / "config.yaml", {**base, "preset": cur}, preset_upgrade=_saved_preset) == {}
    changed = json.loads(json.dumps(cur))
    changed["control_hz"] = 20
    with pytest.raises(ConfigMismatchError, match="control_hz"):
        check_resume_config(tmp_path / "config.yaml", {**base, "preset": changed}, preset_upgrade=_saved_preset)
