"""`fold-warp pack` / `unpack`: a run root's records and portable checkpoints in one archive, to go on
training somewhere else: the next GPU session (a machine lent for 30 minutes), a cluster job's next slot.

A training checkpoint holds the worlds' simulator state (~15 kB a world: 60 MB at the paper's 4096), so
that a resume on the same machine is exact. The pack keeps what the runs need to continue and be read
(each stage folder's config.yaml, scalars.jsonl, summary.json, eval.json, encoder.pt, checkpoints/policy.pt
and a finished stage's best.pt, the cell's retargeting cache) and writes an unfinished stage's latest.pt
without the worlds (``FoldEnv.portable_state``): `train --resume` (or the sweep) on the unpacked folder continues the
policy, the optimiser, the VOC curriculum and the checkpoint selection from that epoch, with every world
restarted at a fresh start frame: statistically the run it continues, not bit for bit. `part_mb` splits
the archive into numbered parts (``NAME.part000``, ...), for transports that limit a file's size.
"""

from __future__ import annotations

import io
import itertools
import tarfile
from pathlib import Path

from fold_warp.errors import FoldError

KEPT = ("config.yaml", "scalars.jsonl", "summary.json", "eval.json", "encoder.pt")
KEPT_CHECKPOINTS = ("policy.pt", "best.pt")  # latest.pt: see _kept


def _parts(archive: Path) -> list:
    """The numbered parts of `archive` (``NAME.part000``, ...), in order."""
    return sorted(archive.parent.glob(archive.name + ".part[0-9][0-9][0-9]"))


def _kept(path: Path, root: Path) -> bool:
    rel = path.relative_to(root)
    if "cache" in rel.parts[:-1]:  # a cell's retargeted references: the resume does not retarget again
        return path.suffix == ".npz"
    if path.parent.name == "checkpoints":
        finished = (path.parent.parent / "summary.json").exists()
        if path.name == "latest.pt":  # a finished stage needs none (its summary ends the resume)
            return not finished
        if path.name == "best.pt" and not finished and (path.parent / "latest.pt").exists():
            return False  # the checkpoint holds it (the resume writes it back as of its epoch)
        return path.name in KEPT_CHECKPOINTS
    return path.name in KEPT


def portable_checkpoint(path) -> bytes:
    """`path` (a training checkpoint) with its env state reduced to ``FoldEnv.portable_state``, as
    the bytes of a torch file."""
    import torch

    from fold_warp.env.fold_env import FoldEnv
    from fold_warp.rl.checkpoint import load_checkpoint

    ck = load_checkpoint(path)
    if int(ck.get("world_size") or 1) > 1:
        raise FoldError(f"pack: {path} was written by {ck['world_size']} processes (each holds its own worlds): "
                        f"a portable checkpoint of a multi-process run is not supported")
    ck = {k: v for k, v in ck.items() if k != "_path"}
    ck["env"] = FoldEnv.portable_state(ck["env"])
    buf = io.BytesIO()
    torch.save(ck, buf)
    return buf.getvalue()


def pack_runs(run_root, out, part_mb: float | None = None) -> dict:
    """Pack `run_root` (a run folder, a cell or a sweep's root) into the gzipped tar `out` (or its parts
    with `part_mb`). Returns {"files": [written paths], "members": n, "bytes": total, "portable": [the
    checkpoints made portable]}."""
    root = Path(run_root)
    if not root.is_dir():
        raise FoldError(f"pack: {root} is not a folder")
    members = sorted(p for p in root.rglob("*") if p.is_file() and _kept(p, root))
    if not any(p.name == "config.yaml" for p in members):
        raise FoldError(f"pack: no run under {root} (no config.yaml)")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".partial")  # streamed to disk (a sweep's root can be large), then moved or split
    portable = []
    try:
        with tarfile.open(tmp, mode="w:gz") as tar:
            for p in members:
                arc = str(p.relative_to(root))
                if p.name == "latest.pt":
                    data = portable_checkpoint(p)
                    info = tarfile.TarInfo(arc)
                    info.size, info.mtime = len(data), int(p.stat().st_mtime)
                    tar.addfile(info, io.BytesIO(data))
                    portable.append(arc)
                else:
                    tar.add(p, arcname=arc)
        total = tmp.stat().st_size
        files = []
        for old in _parts(out):  # a shorter pack leaves no old part behind
            old.unlink()
        if part_mb:
            out.unlink(missing_ok=True)  # nor a whole archive of an earlier pack, which `unpack` would read first
            size = max(int(part_mb * 2**20), 1)
            with open(tmp, "rb") as f:
                for i in itertools.count():
                    chunk = f.read(size)
                    if not chunk:
                        break
                    part = out.with_name(f"{out.name}.part{i:03d}")
                    part.write_bytes(chunk)
                    files.append(str(part))
            tmp.unlink()
        else:
            tmp.replace(out)
            files.append(str(out))
    finally:
        tmp.unlink(missing_ok=True)
    return {"files": files, "members": len(members), "bytes": total, "portable": portable}


def unpack_runs(archive, into) -> dict:
    """Unpack `archive` (or its parts ``archive.part000``, ... when `archive` itself is absent) into
    `into`. A file that already exists there is an error naming it (nothing is overwritten).
    Returns {"members": n, "into": path}."""
    archive, into = Path(archive), Path(into)
    if archive.exists():
        data = archive.read_bytes()
    else:
        parts = _parts(archive)
        if not parts:
            raise FoldError(f"unpack: {archive} not found (nor its parts {archive.name}.part000, ...)")
        data = b"".join(p.read_bytes() for p in parts)
    try:
        tar = tarfile.open(fileobj=io.BytesIO(data), mode="r:gz")
        names = tar.getnames()
    except (tarfile.TarError, EOFError, OSError) as e:
        raise FoldError(f"unpack: {archive}: not a complete fold-warp pack ({type(e).__name__}: {e}); "
                        f"a part missing?") from None
    with tar:
        clash = [n for n in names if (into / n).exists()]
        if clash:
            raise FoldError(f"unpack: {into} already holds {len(clash)} of the pack's files ({', '.join(clash[:3])}"
                            f"{', ...' if len(clash) > 3 else ''}): unpack into an empty folder")
        into.mkdir(parents=True, exist_ok=True)
        tar.extractall(into, filter="data")  # relative paths only
    return {"members": len(names), "into": str(into)}
