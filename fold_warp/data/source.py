"""Demo sources: one way to name where demonstrations (and their object models) live.

A source is a folder (`root`) and a format, each given on the command line (``--root``,
``--format``) or by the task YAML (``root:``, ``format:``; a relative ``root`` is relative to the YAML
file's folder); the command line wins. Without a format the folder's layout decides:

- ``arctic``: ``raw_seqs/sNN/<seq>.object.npy`` + ``.mano.npy``, ``meta/object_vtemplates/<obj>/``
  (the object model; templates written by ``fold-warp demo synth`` stand for the built-in objects),
  ``processed/seqs/sNN/<seq>.npy`` (world joints, optional);
- ``dexmachina``: DexMachina's ``assets/arctic`` folder as it is: clips ``processed/sNN/<seq>.npy``
  (or ``sNN/<seq>.npy`` directly under the root, or the root being that ``processed`` folder), the
  object models ``<obj>/<obj>.urdf`` + part meshes + ``decomp/`` beside ``processed/``.

Objects: a DexMachina folder, and an ARCTIC layout holding real templates, are the object models of
their demonstrations: a missing one is a one-line DataError naming the path, never the built-in
object of the same name in silence (its shape differs: the real notebook retargets to 25 mm, the
built-in one to 28 mm). The built-in object stands in only where the user asks for it
(``builtin_object``, ``--builtin-object``) or where the layout says so: an ARCTIC layout whose
templates are those `fold-warp demo synth` writes (or that has none) is made of the built-in objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from fold_warp.errors import DataError

FORMATS = ("arctic", "dexmachina")
# sequences of the paper's clips that DexMachina's public release (assets/arctic/processed) lacks
NOT_IN_DEXMACHINA_RELEASE = ("s01/box_use_01", "s02/notebook_use_01")


def detect_format(root: str | Path) -> str:
    """The format of a demo folder from its layout (see the module docstring)."""
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"demo root folder not found: {root}")
    if (root / "raw_seqs").is_dir():
        return "arctic"
    for clips in (root / "processed", root):
        if any(p.is_dir() and any(p.glob("*.npy")) for p in clips.glob("s[0-9]*")):
            return "dexmachina"
    raise DataError(f"demo root {root}: neither an ARCTIC layout (raw_seqs/, meta/object_vtemplates/) nor a "
                    "DexMachina folder (processed/sNN/<seq>.npy or sNN/<seq>.npy); pass --format and check --root")


@dataclass(frozen=True)
class DemoSource:
    """A demo folder and its format; `loader_kw` go to the loader (ARCTIC: mano_dir, processed_dir);
    `builtin_object`: the built-in object stands in for a model the folder lacks (see the module
    docstring)."""

    root: Path
    format: str
    loader_kw: dict = field(default_factory=dict)
    builtin_object: bool = False

    def __post_init__(self):
        if self.format not in FORMATS:
            raise DataError(f"demo format {self.format!r}: expected one of {', '.join(FORMATS)}")

    # ----- clips -----
    def _clip_dirs(self) -> list:
        return [self.root / "processed", self.root]

    def clip_file(self, seq: str, task: str = "") -> Path:
        """DexMachina: the clip file of sequence 'sNN/<name>'; `task` names the asker in the error."""
        sid, name = seq.split("/") if "/" in seq else ("", seq)
        tried = [d / sid / f"{name}.npy" for d in self._clip_dirs()]
        for p in tried:
            if p.is_file():
                return p
        want, other = tried if (self.root / "processed").is_dir() else tried[::-1]
        note = (f"; {' and '.join(NOT_IN_DEXMACHINA_RELEASE)} are not in DexMachina's public release"
                if seq in NOT_IN_DEXMACHINA_RELEASE else "")
        raise DataError(f"{task or 'DexMachina clip ' + seq}: {want} is not in this DexMachina root (nor "
                        f"{other}){note}")

    def load_demo(self, seq: str, task: str = ""):
        """The demonstration of sequence `seq` with its object's part meshes (the source's own model,
        else the built-in object where that is allowed); `task` names the asker in a missing clip's error."""
        from fold_warp.data.arctic import load_arctic, parse_sequence
        from fold_warp.data.dexmachina import load_dexmachina

        if self.format == "arctic":
            return load_arctic(self.root, seq, **self.loader_kw)
        kw = dict(self.loader_kw)
        path = self.clip_file(seq, task)
        if "vtemplate_dir" not in kw:
            model = self.object_model(parse_sequence(seq)[1] if "/" in seq else seq.split("_")[0])
            if model is not None:
                kw["object_dir"] = model[1]
        return load_dexmachina(path, **kw)

    def sequences(self) -> list:
        """Every sequence ('sNN/<name>') the folder holds."""
        if self.format == "arctic":
            files = sorted((self.root / "raw_seqs").glob("s*/*.object.npy"))
            return [f"{f.parent.name}/{f.name[:-len('.object.npy')]}" for f in files]
        seen = []
        for d in self._clip_dirs():
            for f in sorted(d.glob("s[0-9]*/*.npy")):
                s = f"{f.parent.name}/{f.stem}"
                if s not in seen:
                    seen.append(s)
        return seen

    # ----- object models -----
    def object_model(self, obj: str):
        """('dexmachina' | 'arctic', folder) of the object's own model in this source, or None where the
        built-in object stands in (asked for, or a synthetic ARCTIC layout); a DataError naming the path
        where the source should hold the model and does not."""
        from fold_warp.assets.demo_objects import is_synthetic_template

        if self.format == "dexmachina":
            dirs = [self.root / obj]
            if self.root.name == "processed":
                dirs.append(self.root.parent / obj)
            for d in dirs:
                if (d / f"{obj}.urdf").is_file():
                    return "dexmachina", d
            if self.builtin_object:
                return None
            d = next((d for d in dirs if d.is_dir()), dirs[-1])
            what = f"{d / (obj + '.urdf')} not found" if d.is_dir() else f"no object folder {d}"
            raise DataError(f"object {obj!r}: {what} (a DexMachina root holds <obj>/<obj>.urdf + part meshes + "
                            f"decomp/ beside processed/); copy DexMachina's {obj}/ folder there, or pass "
                            "--builtin-object to use the built-in one")
        tdir = self.root / "meta" / "object_vtemplates"
        t = tdir / obj
        if t.is_dir():
            return None if is_synthetic_template(t) else ("arctic", t)
        real = [p.name for p in sorted(tdir.glob("*")) if p.is_dir() and not is_synthetic_template(p)]
        if real and not self.builtin_object:
            raise DataError(f"object {obj!r}: no template folder {t} (this ARCTIC root holds real templates: "
                            f"{', '.join(real)}); add it, or pass --builtin-object to use the built-in one")
        return None

    def describe(self) -> dict:
        return {"root": str(self.root), "format": self.format,
                **({"builtin_object": True} if self.builtin_object else {})}


def resolve_source(root=None, format=None, task=None, builtin_object: bool = False, **loader_kw) -> DemoSource:
    """The demo source: `root`/`format` (the command line) over the task's own (its YAML), the format
    detected from the folder when neither names one; `builtin_object` lets the built-in object stand
    in for a model the folder lacks."""
    t_root = getattr(task, "root", "") if task is not None else ""
    t_fmt = getattr(task, "format", "") if task is not None else ""
    r = root or t_root
    if not r:
        raise DataError("no demo root: pass --root DIR (an ARCTIC layout or a DexMachina folder) or set `root:` "
                        "in the task YAML")
    fmt = format or t_fmt or detect_format(r)
    if fmt not in FORMATS:
        raise DataError(f"demo format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if not Path(r).is_dir():
        raise DataError(f"demo root folder not found: {r}")
    kw = {k: v for k, v in loader_kw.items() if v is not None}
    if fmt == "dexmachina":
        kw.pop("mano_dir", None)
        kw.pop("processed_dir", None)
    return DemoSource(Path(r), fmt, kw, bool(builtin_object))


def unavailable(tasks, root=None, format=None, builtin_object: bool = False) -> dict:
    """{task: one-line reason} for each task whose clip file or object model this source lacks,
    checked without loading a clip (a sweep's grid before its first cell trains); {} when all are there."""
    from fold_warp.data.tasks import load_task

    out = {}
    for name in tasks:
        try:
            t = load_task(name)
            src = resolve_source(root, format, t, builtin_object)
            if src.format == "dexmachina":
                src.clip_file(t.sequence, t.name)
            elif not (src.root / "raw_seqs" / f"{t.sequence}.object.npy").is_file():
                raise DataError(f"{t.name}: {src.root / 'raw_seqs' / (t.sequence + '.object.npy')} is not in this "
                                "ARCTIC root")
            src.object_model(t.object)
        except DataError as e:
            out[str(name)] = str(e)
    return out


def check_format(format: str | None, root=None, task=None) -> None:
    """An explicit `format` (``--format``) for commands whose settings carry none of their own (train,
    sweep: the format comes from the task YAML or the folder's layout) must agree with that, never be
    dropped silently: a DataError naming both otherwise. `task`: a task name or YAML path, or None
    (then `root`'s layout decides)."""
    if not format:
        return
    if task:
        from fold_warp.data.tasks import load_task

        t = load_task(task)
        src = resolve_source(root, None, t)
        if src.format != format:
            raise DataError(f"--format {format}: {src.root} is a {src.format} folder (its layout"
                            f"{' or the task YAML' if t.format else ''} says so); point --root at the "
                            f"{format} folder or set `format:` in the task YAML")
    elif root:
        got = detect_format(root)
        if got != format:
            raise DataError(f"--format {format}: {root} is laid out as a {got} folder")
