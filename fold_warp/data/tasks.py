"""Tasks: the paper's clip names and the task YAMLs.

A task name like ``box-30-230-s01-use_01`` means sequence ``s01/box_use_01`` of the object ``box``,
source frames [30, 230). The paper's tasks live in ``configs/tasks/<name>.yaml`` (DexMachina
comparison, the ablation's Notebook-147, the five complete CHORD sequences); any other name of that
form is parsed directly, so every clip resolves against any demo root, synthetic or real. A YAML may
name its demo source (``root:``, ``format:``) and a support footprint (``support:``); see
`fold_warp.data.source` for how a source is resolved and `fold_warp.data.clips` for the clip.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path

from fold_warp.errors import DataError
from fold_warp.paths import configs_dir

_NAME = re.compile(r"^(?P<obj>[a-z]+)-(?P<start>\d+)-(?P<end>\d+)-(?P<sid>s\d+)-(?P<kind>use|grab)_(?P<num>\d+)$")


@dataclass(frozen=True)
class Task:
    name: str
    object: str
    sequence: str  # 's01/box_use_01'
    start: int = 0
    end: int | None = None  # exclusive; None = to the end of the sequence
    label: str = ""
    group: str = "custom"
    motion_speed: float = 1.0
    root: str = ""  # demo folder (relative to the YAML's folder); the command line's --root wins
    format: str = ""  # 'arctic' or 'dexmachina'; empty: the command line's, else detected from the folder
    support: dict | None = None  # optional support footprint: {center: [x, y], size: [sx, sy]} (m, world)

    def to_dict(self) -> dict:
        return asdict(self)


def parse_task_name(name: str) -> Task:
    m = _NAME.match(name)
    if not m:
        raise DataError(f"task {name!r}: not a built-in task (`fold-warp demo tasks` lists them) and not of the "
                        "form '<object>-<start>-<end>-sNN-<use|grab>_NN' (e.g. 'box-30-230-s01-use_01'); for a task of "
                        "your own, write a YAML anywhere and pass its path (--task my_task.yaml; keys name, object, "
                        "sequence, start, end, as `fold-warp demo tasks --json` shows them)")
    start, end = int(m["start"]), int(m["end"])
    if end <= start:
        raise DataError(f"task {name!r}: end frame {end} must be after start frame {start}")
    return Task(name=name, object=m["obj"], sequence=f"{m['sid']}/{m['obj']}_{m['kind']}_{m['num']}",
                start=start, end=end, label=name)


def task_files() -> list:
    return sorted((configs_dir() / "tasks").glob("*.yaml"))


def list_tasks() -> list:
    return [load_task(p) for p in task_files()]


def load_task(name_or_path: str | Path) -> Task:
    """A task from a YAML file path, a config name in configs/tasks/, or a parsable task name."""
    import yaml

    p = Path(str(name_or_path))
    if p.suffix not in (".yaml", ".yml"):
        p = configs_dir() / "tasks" / f"{name_or_path}.yaml"
        if not p.exists():
            return parse_task_name(str(name_or_path))
    if not p.exists():
        raise DataError(f"task config not found: {p}")
    try:
        raw = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise DataError(f"{p}: not valid YAML: {e}") from e
    known = set(Task.__dataclass_fields__)
    unknown = sorted(set(raw) - known - {"source_frames"})
    if unknown:
        raise DataError(f"{p}: unknown keys {unknown}; expected {sorted(known)}")
    missing = [k for k in ("name", "object", "sequence") if k not in raw]
    if missing:
        raise DataError(f"{p}: missing keys {missing}")
    raw.pop("source_frames", None)
    if raw.get("root"):
        r = Path(str(raw["root"])).expanduser()
        raw["root"] = str(r if r.is_absolute() else (p.parent / r))
    if raw.get("format") and raw["format"] not in ("arctic", "dexmachina"):
        raise DataError(f"{p}: format {raw['format']!r}; expected 'arctic' or 'dexmachina'")
    sup = raw.get("support")
    if sup is not None:
        ok = isinstance(sup, dict) and set(sup) <= {"center", "size"} and all(
            isinstance(sup.get(k), (list, tuple)) and len(sup[k]) == 2 for k in ("center", "size"))
        if not ok or not min(sup["size"]) > 0:
            raise DataError(f"{p}: support {sup!r}; expected {{center: [x, y], size: [sx, sy]}} in metres, sizes > 0")
    t = Task(**raw)
    if t.end is not None and t.end <= t.start:
        raise DataError(f"{p}: end {t.end} must be after start {t.start}")
    if not t.motion_speed > 0:
        raise DataError(f"{p}: motion_speed must be positive, got {t.motion_speed}")
    return t
