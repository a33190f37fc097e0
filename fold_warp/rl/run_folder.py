"""Run folders a researcher can trust: one writer per run folder, the saved settings compared
before a resume writes anything, an explicit fallback for unreadable checkpoints, and a run record
that a resume leaves equal to an uninterrupted run's.

A run folder (``fold_warp.train.runner.train``) holds:

- ``.lock``: the writer's pid, host and start time while it runs (``flock``: released by the
  kernel when the process ends, however it ends; content left behind names a killed writer);
- ``config.yaml``: stage, the ``TrainConfig`` fields, the effective preset (``rl.preset.Preset``:
  every setting, overrides applied; ``preset_version``), and the absolute paths / device type the
  run was started with;
- ``checkpoints/``: ``latest.pt`` and ``epoch_NNNNNN.pt`` (every ``checkpoint_every`` epochs and at
  the end), ``policy.pt`` (final), ``best.pt`` (the selected policy);
- ``scalars.jsonl`` (one JSON object per epoch), ``tb/`` (TensorBoard), ``summary.json`` (written
  when the run finishes; removed when a resume starts training again).

Every file is valid JSON/YAML/torch: non-finite numbers are written as ``null``. The files
themselves are written and read by ``rl.checkpoint``, the scalars by ``rl.logger``.
"""

from __future__ import annotations

import fnmatch
import json
import logging
import os
import socket
import sys
import time
from pathlib import Path

import torch

from fold_warp.errors import CheckpointError, ConfigMismatchError, RunLockedError, TrainError
from fold_warp.rl import distributed as D
from fold_warp.rl.checkpoint import (atomic_write_bytes, atomic_write_text, epoch_files, json_safe, load_checkpoint,
                                     load_checkpoint_file, read_json, read_yaml)
from fold_warp.rl.logger import trim_scalars

log = logging.getLogger(__name__)

LOCK_NAME = ".lock"
LAST_GOOD_FLAG = "--resume-from-last-good"
OVERRIDE_FLAG = "--override-config"

# The settings a resume may change, and only with --override-config: the epoch budget (names as the
# CLI spells them: `--epochs` is TrainConfig.epochs, the rest are preset keys). Each leaves what the
# run has done so far valid and only decides how long it goes on (or how often it checkpoints).
# Every other setting changes the experiment, or the checkpoint no longer fits it, and a difference
# is refused even with the flag: start a new run for it.
RESUME_SAFE_KEYS = ("--epochs", "epochs.*", "after_zero_epochs", "checkpoint_every", "ppo.policy_graph")
# The flag also accepts a preset key the saved config does not have at all: a setting the code added
# after the run began (the run ran with the code's built-in value then); it is named in the note and
# recorded in config.yaml. A key the run had, changed, is refused as above.

# TrainConfig fields that are not compared on resume: the folder itself (a run may be moved), where
# it runs (the device *type* is compared: a CPU generator state does not load into a CUDA one;
# cuda:0 -> cuda:1 is fine), the process count (checked against the checkpoint's world size) and
# the raw override strings (their effect is compared, key by key, in the effective preset).
_NOT_COMPARED = ("run_dir", "device", "distributed", "overrides")

# config.yaml's `preset_version`: 2 = the whole typed preset (rl.preset.Preset.to_dict); files without it
# hold the preset YAML with its overrides only (check_resume_config's `preset_upgrade` reads those)
PRESET_VERSION = 2

# files a run writes; a folder holding any of them holds a run
RUN_MARKERS = ("config.yaml", "summary.json", "scalars.jsonl", "encoder.pt")


# ------------------------------------------------------------------ the run-folder lock
def _read_holder(fd) -> dict | None:
    try:
        raw = os.pread(fd, 4096, 0)
    except OSError:
        return None
    if not raw.strip():
        return None
    try:
        h = json.loads(raw)
        return h if isinstance(h, dict) else {"raw": raw.decode(errors="replace")}
    except ValueError:
        return {"raw": raw.decode(errors="replace").strip()}


def _describe(h: dict) -> str:
    if "pid" not in h:
        return repr(h.get("raw", h))
    since = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(h["started"])) if "started" in h else "?"
    return f"pid {h['pid']} on {h.get('host', '?')} (since {since})"


class RunLock:
    """An exclusive ``flock`` on ``<run>/.lock`` for the run's life; the file names the holder.

    The kernel drops the lock when the holder exits, however it exits (kill -9 included), so a
    lock never outlives its process; a ``.lock`` that still names a pid when it is acquired was
    left by a writer that did not finish cleanly, and is reported (``stale``) and taken over.
    """

    def __init__(self, run_dir):
        self.run = Path(run_dir)
        self.path = self.run / LOCK_NAME
        self.fd = None
        self.stale = None
        self.created = False  # the file did not exist before acquire()

    def acquire(self, quiet: bool = False) -> "RunLock":
        import fcntl

        self.run.mkdir(parents=True, exist_ok=True)
        self.created = not self.path.exists()
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = _read_holder(fd)
                os.close(fd)
                who = _describe(holder) if holder else "another process"
                raise RunLockedError(f"{self.run} is in use by another training process: {who}; wait for it to "
                                     f"finish (or stop it) or choose another --run-dir") from None
            try:  # the file may have been removed and re-created between our open and flock
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        old = _read_holder(fd)
        if old is not None:
            self.stale = old
            if not quiet:
                log.warning(f"note: {self.path} names {_describe(old)}, which no longer holds it (killed?); "
                            f"taking it over")
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time(),
              "argv": " ".join(sys.argv)[:500]}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(me).encode(), 0)
        os.fsync(fd)
        self.fd = fd
        return self

    def release(self, remove: bool = False) -> None:
        """Clear the holder record and unlock (``remove``: delete the file too, still holding it)."""
        import fcntl

        if self.fd is None:
            return
        try:
            os.ftruncate(self.fd, 0)
            if remove:
                self.path.unlink(missing_ok=True)
        finally:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


# ------------------------------------------------------------------ resuming
def resume_checkpoint(run_dir, from_last_good: bool = False, quiet: bool = False):
    """The checkpoint a resume continues from: ``latest.pt``; when it is missing or unreadable, the
    newest readable ``epoch_*.pt`` only if `from_last_good` (else an error that names the broken
    file, the readable one and the flag). Returns (path, checkpoint)."""
    ckdir = Path(run_dir) / "checkpoints"
    latest = ckdir / "latest.pt"
    epochs = epoch_files(ckdir)
    if not latest.exists() and not epochs:
        raise CheckpointError(f"--resume: no checkpoint in {ckdir} (latest.pt missing): nothing to resume; "
                              f"start the run without --resume (into a new --run-dir)")
    try:
        return latest, load_checkpoint(latest)
    except CheckpointError as e:
        first = e
    broken = [str(first)]
    for p in epochs:
        try:
            ck = load_checkpoint(p)
        except CheckpointError as e:
            broken.append(str(e))
            continue
        if not from_last_good:
            raise CheckpointError(f"{first}; the newest readable checkpoint is {p} (epoch {ck['epoch']}): pass "
                                  f"{LAST_GOOD_FLAG} to resume from it") from None
        if not quiet:
            log.warning(f"note: {'; '.join(broken)}; resuming from {p} (epoch {ck['epoch']}, {LAST_GOOD_FLAG})")
        return p, ck
    raise CheckpointError(f"{first}; and no readable epoch_*.pt in {ckdir} ({len(epochs)} tried): nothing to "
                          f"resume from") from None


# ------------------------------------------------------------------ config comparison
def resolved_settings(train: dict, device_type: str | None = None) -> dict:
    """What a run's paths and device resolve to: absolute demo root and stage-input folders (a
    relative path means another folder from another working directory), and the device type."""
    def absolute(p):
        return str(Path(p).expanduser().resolve()) if p else p

    if device_type is None:
        dev = train.get("device")
        device_type = ("cuda" if torch.cuda.is_available() else "cpu") if dev is None else str(dev).split(":")[0]
    return {"root": absolute(train.get("root")), "imitator_run": absolute(train.get("imitator_run")),
            "encoder_run": absolute(train.get("encoder_run")), "hand_mjcf": absolute(train.get("hand_mjcf")),
            "hand_spec": absolute(train.get("hand_spec")), "device": device_type}


def _flatten(d, prefix, out) -> None:
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            _flatten(v, key + ".", out)
        else:
            out[key] = v


def comparable(cfg: dict) -> dict:
    """The settings of a config.yaml dump, flat, named as the CLI spells them (`--seed`,
    `ppo.lr`)."""
    out = {"stage": cfg.get("stage")}
    for k, v in (cfg.get("train") or {}).items():
        if k not in _NOT_COMPARED and k not in (cfg.get("resolved") or {}):
            out["--" + k.replace("_", "-")] = v
    for k, v in (cfg.get("resolved") or {}).items():
        out["--" + k.replace("_", "-")] = v
    _flatten(cfg.get("preset") or {}, "", out)
    return out


def _normalise(cfg: dict, train_defaults: dict | None = None) -> dict:
    import yaml

    cfg = yaml.safe_load(yaml.safe_dump(json_safe(cfg, finite=False), sort_keys=False))
    if train_defaults:  # a TrainConfig field added after the run was saved: it ran with the default
        cfg["train"] = {**json_safe(train_defaults, finite=False), **(cfg.get("train") or {})}
    if "resolved" not in cfg:  # a config.yaml written before the resolved settings were recorded
        cfg["resolved"] = resolved_settings(cfg.get("train") or {})
    return cfg


_UNSET = "<unset>"


def config_differences(saved: dict, new: dict, train_defaults: dict | None = None) -> dict:
    """{key: (saved, new)} for every setting that differs (`train_defaults`: the TrainConfig
    defaults, for fields the saved config predates)."""
    a, b = comparable(_normalise(saved, train_defaults)), comparable(_normalise(new))
    return {k: (a.get(k, _UNSET), b.get(k, _UNSET)) for k in list(a) + [k for k in b if k not in a]
            if a.get(k, _UNSET) != b.get(k, _UNSET)}


def is_safe_key(key: str) -> bool:
    return any(fnmatch.fnmatchcase(key, p) for p in RESUME_SAFE_KEYS)


def _short(v) -> str:
    s = v if isinstance(v, str) and v and " " not in v else json.dumps(v)
    return s if len(s) <= 100 else s[:40] + "..." + s[-57:]  # paths differ at the end


def check_resume_config(config_path, new: dict, override: bool = False, train_defaults: dict | None = None,
                        preset_upgrade=None) -> dict:
    """Compare the run's saved config.yaml with the settings of this resume, before anything is
    written. Returns the accepted differences ({} when equal); raises ConfigMismatchError (one line
    naming every differing key) otherwise. `preset_upgrade`: maps a saved preset to the current
    typed record (a config.yaml without ``preset_version`` holds the YAML and its overrides only; one
    written before a preset key existed lacks it, and the run ran at that key's default), so equal
    settings compare equal."""
    config_path = Path(config_path)
    if not config_path.exists():
        raise ConfigMismatchError(f"{config_path} is missing: the settings of this run cannot be checked, so it "
                                  f"cannot be resumed")
    saved = read_yaml(config_path, ConfigMismatchError)
    if not isinstance(saved, dict):
        raise ConfigMismatchError(f"{config_path}: not a run config (expected a mapping)")
    if preset_upgrade is not None:  # every version: a preset key added since the run was saved ran at its default
        try:
            saved["preset"] = preset_upgrade(saved.get("preset") or {})
        except TrainError as e:
            raise ConfigMismatchError(f"{config_path}: its preset cannot be read by this version ({e}): start a new "
                                      f"run") from None
    diff = config_differences(saved, new, train_defaults)
    if not diff:
        return {}
    unsafe = [k for k in diff if not is_safe_key(k) and not (diff[k][0] == _UNSET and not k.startswith("-"))]
    if override and not unsafe:
        return diff
    shown = [k for k in diff if k in unsafe] if override else list(diff)
    parts = [f"{k} {_short(diff[k][0])} -> {_short(diff[k][1])}" for k in shown[:12]]
    if len(shown) > 12:
        parts.append(f"... and {len(shown) - 12} more ({', '.join(shown[12:])})")
    safe = ", ".join(RESUME_SAFE_KEYS)
    if override:
        tail = f"{OVERRIDE_FLAG} allows only {safe}; start a new run for other settings"
    elif unsafe:
        tail = (f"a run continues with the settings it started with: resume with the saved ones, or start a new "
                f"run ({OVERRIDE_FLAG} allows only {safe})")
    else:
        tail = f"pass {OVERRIDE_FLAG} to continue with the new value"
    raise ConfigMismatchError(f"{config_path.parent}: this resume's settings differ from its config.yaml: "
                              f"{', '.join(parts)} ({tail})")


# ------------------------------------------------------------------ folder state
def holds_run(run_dir) -> list:
    """The run files in `run_dir` (empty: nothing a fresh start would overwrite)."""
    run = Path(run_dir)
    found = [m for m in RUN_MARKERS if (run / m).exists()]
    ck = run / "checkpoints"
    if ck.is_dir():
        found += [f"checkpoints/{p.name}" for p in sorted(ck.glob("*.pt"))][:3]
    return found


def run_status(run_dir) -> str:
    """'finished' (summary.json), 'interrupted' (a checkpoint, no summary), 'started' (run files but
    no checkpoint), or 'empty'."""
    run = Path(run_dir)
    if read_json(run / "summary.json") is not None:
        return "finished"
    ck = run / "checkpoints"
    if (ck / "latest.pt").exists() or epoch_files(ck):
        return "interrupted"
    return "started" if holds_run(run) else "empty"


def clean_failed_start(run_dir) -> bool:
    """After a fresh start failed before it recorded anything (no epoch logged, no checkpoint, no
    encoder): remove what it wrote (config.yaml, tb/, field_dataset.npz, an empty checkpoints/).
    Returns whether the folder is free of run files again."""
    import shutil

    run = Path(run_dir)
    ck = run / "checkpoints"
    if (run / "scalars.jsonl").exists() or (run / "encoder.pt").exists() or (ck.is_dir() and any(ck.glob("*.pt"))):
        return False
    for name in ("config.yaml", "field_dataset.npz", "summary.json"):
        (run / name).unlink(missing_ok=True)
    shutil.rmtree(run / "tb", ignore_errors=True)
    if ck.is_dir():
        for p in ck.glob("*.tmp"):
            p.unlink(missing_ok=True)
        try:
            ck.rmdir()
        except OSError:
            pass
    return True


def remove_empty_dir(path) -> None:
    """Remove `path` if it is an empty folder (one a failed start made)."""
    try:
        Path(path).rmdir()
    except OSError:
        pass


# ------------------------------------------------------------------ config.yaml and the resume
def config_dump(stage: str, train: dict, preset: dict, device_type: str) -> dict:
    """config.yaml: the stage, the TrainConfig fields as given, the whole effective preset, and what
    the paths and device resolved to (compared on resume: ``check_resume_config``)."""
    return {"stage": stage, "train": train, "preset": preset, "preset_version": PRESET_VERSION,
            "resolved": resolved_settings(train, device_type)}


def write_config(run, cfg_dump: dict) -> None:
    import yaml

    atomic_write_text(Path(run) / "config.yaml", yaml.safe_dump(json_safe(cfg_dump, finite=False), sort_keys=False))


def check_resume(run, stage: str, cfg_dump: dict, *, checkpoints: bool = True, from_last_good: bool = False,
                 override: bool = False, train_defaults: dict | None = None, preset_upgrade=None):
    """Everything a resume checks before it writes: a run to resume, the saved settings, a readable
    checkpoint (`checkpoints`: the stage keeps them). Returns (checkpoint or None, accepted setting
    changes, summary of a finished run whose settings are unchanged or None)."""
    run = Path(run)
    status = run_status(run)
    if status == "empty":
        raise CheckpointError(f"--resume: no run in {run} (no config.yaml, no checkpoints/latest.pt): nothing "
                              f"to resume; start it without --resume")
    if not checkpoints and status != "finished":
        raise TrainError(f"--resume: {run} is an {stage} run that did not finish, and the {stage} stage keeps no "
                         f"checkpoints: delete {run} and start it again")
    if status == "started":
        raise CheckpointError(f"--resume: {run} has no checkpoint (no checkpoints/latest.pt or epoch_*.pt: it "
                              f"stopped before its first one, or they were removed): nothing to resume; start a new "
                              f"run (delete it, or choose another --run-dir)")
    changes = check_resume_config(run / "config.yaml", cfg_dump, override, train_defaults, preset_upgrade)
    if not checkpoints and changes:
        raise ConfigMismatchError(f"{run}: the {stage} stage keeps no checkpoints, so a finished {stage} run cannot "
                                  f"continue with other settings ({', '.join(changes)}): start a new run")
    if status == "finished" and not changes:
        return None, {}, read_json(run / "summary.json")
    path, ck = resume_checkpoint(run, from_last_good, quiet=not D.is_main())
    if ck["stage"] != stage:
        raise CheckpointError(f"{path}: a checkpoint of stage {ck['stage']}, not {stage}")
    if ck.get("world_size", 1) != D.world_size():
        raise CheckpointError(f"{path}: saved by {ck.get('world_size', 1)} processes, resumed with {D.world_size()}")
    if D.world_size() > 1:  # each rank's own worlds
        ep = load_checkpoint_file(run / "checkpoints" / f"env_rank{D.rank()}.pt")
        if isinstance(ep, dict) and "epoch" in ep and "env" in ep:
            if ep["epoch"] != ck["epoch"]:
                raise CheckpointError(f"{run / 'checkpoints'}/env_rank{D.rank()}.pt holds epoch {ep['epoch']}, "
                                      f"{path} epoch {ck['epoch']}: multi-process runs keep the environment "
                                      f"states of the latest checkpoint only")
            ep = ep["env"]
        ck["env"] = ep
    ck["_path"] = str(path)
    return ck, changes, None


def prepare_resume(run, ck: dict, changes: dict, cfg_dump: dict) -> None:
    """Rank 0, after every check passed: the record goes back to the checkpoint's epoch (accepted
    setting changes are recorded in config.yaml's ``resume_changes``)."""
    import yaml

    run = Path(run)
    k = int(ck["epoch"])
    if changes:
        saved = yaml.safe_load((run / "config.yaml").read_text()) or {}
        cfg_dump["resume_changes"] = list(saved.get("resume_changes") or []) + [
            {"epoch": k, "changed": {key: [a, b] for key, (a, b) in changes.items()}}]
        write_config(run, cfg_dump)
        log.warning(f"note: {run}: resuming with " + ", ".join(f"{key} {a} -> {b}" for key, (a, b) in changes.items())
                    + f" ({OVERRIDE_FLAG})")
    trim_scalars(run / "scalars.jsonl", k)
    best = run / "checkpoints" / "best.pt"
    if "best_pt" in ck:  # the selected policy as of the checkpoint (a later one belongs to the lost epochs)
        if ck["best_pt"] is None:
            best.unlink(missing_ok=True)
        else:
            atomic_write_bytes(best, ck["best_pt"])
    (run / "summary.json").unlink(missing_ok=True)  # training again: not finished until it says so
