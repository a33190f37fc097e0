"""The `fold-warp` command. Thin layer over the Python API; every error the project raises on bad
input is printed as one line (`error: ...`) with exit code 2.

The library's messages (``logging``, under the ``fold_warp`` logger) go to stderr as plain lines:
progress notes and warnings by default, warnings only with `--quiet`, debug messages too with
`--verbose`."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from fold_warp import __version__
from fold_warp.console import format_fields
from fold_warp.errors import FoldError

REPO_ASSETS = Path(__file__).resolve().parent.parent / "assets"
DESCRIPTION = " ".join(__doc__.split("\n\n")[0].split())  # the docstring's first paragraph, whole


def _add_hand_args(p, hand_default="allegro"):
    p.add_argument("--hand", default=hand_default, help="built-in hand: inspire, allegro, xhand, schunk")
    p.add_argument("--object", default="box", help="built-in object: box, ketchup, mixer, notebook, waffleiron, laptop")
    p.add_argument("--hand-mjcf", default=None, help="your own right hand (MJCF or URDF) instead of --hand")
    p.add_argument("--hand-spec", default=None, help="YAML naming root_body, fingertips, keypoints, wrist_joints")
    p.add_argument("--anchors", type=int, default=256, help="surface anchors on the object")


def _add_nconmax_arg(p, default):
    p.add_argument("--nconmax", type=int, default=default,
                   help=f"contacts per world (default {default}; a hand with many collision geoms needs more)")


def _scene(args):
    from fold_warp.sim.scene import build_scene

    return build_scene(args.hand, args.object, n_anchors=args.anchors, hand_mjcf=args.hand_mjcf,
                       hand_spec=args.hand_spec)


def _print(obj, as_json: bool):
    print(json.dumps(obj, indent=2) if as_json else format_fields(obj))


def cmd_assets_build(args):
    from fold_warp.assets.build import build_assets

    paths = build_assets(args.out)
    print(f"wrote {len(paths)} files under {args.out}")


def cmd_scene_info(args):
    _print(_scene(args).info(), args.json)


def cmd_scene_export(args):
    scene = _scene(args)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(scene.to_xml())
    print(f"wrote {out} (nq {scene.model.nq}, nv {scene.model.nv}, nu {scene.model.nu})")


def cmd_sim_check(args):
    from fold_warp.sim.check import sim_check

    res = sim_check(args.hand, args.object, args.nworld, args.steps, args.device, args.hand_mjcf, args.hand_spec,
                    nconmax=args.nconmax)
    _print(res, args.json)


def _demo_kw(args) -> dict:
    """ARCTIC loader options (ignored for DexMachina folders, see fold_warp.data.source)."""
    kw = {}
    if getattr(args, "mano_dir", None):
        kw["mano_dir"] = args.mano_dir
    if getattr(args, "processed_dir", None):
        kw["processed_dir"] = args.processed_dir
    if getattr(args, "builtin_object", False):
        kw["builtin_object"] = True
    return kw


def _load_demo(args):
    from fold_warp.data import load_demo

    return load_demo(args.root, args.seq, format=args.format, **_demo_kw(args))


def _task_scene(args, hand=None):
    """(clip, scene) of --task on the demo source named by --root/--format or the task YAML."""
    from fold_warp.sim.scene import load_task_scene

    return load_task_scene(args.task, getattr(args, "root", None), getattr(args, "format", None),
                           hand or args.hand, hand_mjcf=getattr(args, "hand_mjcf", None),
                           hand_spec=getattr(args, "hand_spec", None), n_anchors=getattr(args, "anchors", 256),
                           **_demo_kw(args))


def cmd_demo_synth(args):
    from fold_warp.data.synthetic import write_arctic

    objects = args.objects.split(",") if args.objects else None
    seqs = args.sequences.split(",") if args.sequences else None
    paths = write_arctic(args.out, objects=objects, seed=args.seed, sequences=seqs)
    n = len({p.name for p in paths if p.name.endswith(".object.npy")})
    print(f"wrote {n} sequences ({len(paths)} files) under {args.out} (ARCTIC layout, seed {args.seed})")


def cmd_demo_info(args):
    info = _load_demo(args).summary()
    _print(info, args.json)


def cmd_demo_plot(args):
    from fold_warp.data.plot import plot_demo

    out = plot_demo(_load_demo(args), args.out)
    print(f"wrote {out}")


def cmd_demo_tasks(args):
    from fold_warp.data.tasks import list_tasks

    tasks = [t.to_dict() for t in list_tasks()]
    if args.json:
        print(json.dumps(tasks, indent=2))
    else:
        for t in tasks:
            end = "end" if t["end"] is None else t["end"]
            print(f"{t['name']:<32} {t['label']:<16} {t['group']:<10} {t['sequence']} [{t['start']}, {end})")


def cmd_retarget(args):
    from fold_warp.retarget import RetargetConfig, retarget, summary

    clip, scene = _task_scene(args)
    ref = retarget(scene, clip, RetargetConfig(), progress=not args.json)
    ref.save(args.out)
    _print(dict(summary(ref, scene), out=str(args.out)), args.json)


def cmd_profile_field(args):
    from fold_warp.profiling import profile_field

    res = profile_field(args.hand, args.task, args.nworld, args.anchors, args.device, args.repeats, args.root,
                        format=args.format)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"field pipeline, {res['nworld']} worlds x {res['anchors']} anchors on {res['device_name']}:")
        for k, v in res["stages_ms"].items():
            print(f"  {k:>12}: {v:8.3f} ms")
        print(f"  {'step':>12}: {res['total_ms']:8.3f} ms (graph replay: {res['graph']})")
        print(f"  active anchors per world: {res['active_anchors']}")


def cmd_env_check(args):
    from fold_warp.env.check import env_check

    steps = None if args.full_clip else args.steps
    res = env_check(args.hand, args.task, args.root, args.mode, args.nworld, steps, args.voc_kp, args.voc_kv,
                    args.device, args.field == "on", args.hand_mjcf, args.hand_spec,
                    args.cache_dir, args.seed, format=args.format, loader_kw=_demo_kw(args),
                    nconmax=args.nconmax)
    if not args.full_clip and res["steps"] < args.steps:  # env_check clamps to the clip: say so, on stderr
        print(f"note: --steps {args.steps} is more than the clip has; ran {res['steps']}, the whole clip "
              "(--full-clip asks for that)", file=sys.stderr)
    _print(res, args.json)


def cmd_train(args):
    from fold_warp.data.source import check_format
    from fold_warp.train.pipeline import parse_overrides, train_stages

    check_format(args.format, args.root, args.task)
    res = train_stages(args.stage, args.run_dir, resume=args.resume, from_last_good=args.resume_from_last_good,
                       override_config=args.override_config, progress=not args.json,
                       distributed=args.distributed, hand=args.hand, task=args.task, root=args.root,
                       preset=args.preset, format=args.format or "", device=args.device, seed=args.seed,
                       epochs=args.epochs, hand_mjcf=args.hand_mjcf or "", hand_spec=args.hand_spec or "",
                       builtin_object=args.builtin_object, overrides=parse_overrides(args.overrides))
    print(json.dumps(res, indent=2, default=float))


def cmd_evaluate(args):
    from fold_warp.eval.evaluate import evaluate

    res = evaluate(args.run_dir, args.episodes, args.device)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"wrote {Path(args.run_dir) / 'eval.json'}")
        print(f"{res['method']} ({res['hand']}, {res['task']}):")
        _print(res["aggregate"], False)
        rep = res.get("replay") or {}
        if rep.get("available"):
            print(f"replay ({rep['source']}: zero residual, zero assistance, dynamic object):")
            _print(rep["aggregate"], False)
        elif rep:
            print(f"replay: none ({rep['reason']})")
        st = res.get("static_object")
        if st:  # the floor: where its SR is ~1 the clip's SR cannot tell a policy from one that moves nothing
            keys = ("sr", "add_auc", "pos_cm", "rot_deg", "joint_deg")
            print("static object (held at its start pose, " + ", ".join(f"{k} {st[k]:.3f}" for k in keys) + ")")


def cmd_report(args):
    from fold_warp.eval.report import report

    res = report(args.runs, args.out)
    print(Path(res["report"]).read_text())
    print(f"wrote {res['report']}, {res['csv']}, " + ", ".join(res["plots"]))


def cmd_pack(args):
    from fold_warp.train.pack import pack_runs

    res = pack_runs(args.runs, args.out, args.part_mb)
    mb = res["bytes"] / 2**20
    print(f"packed {res['members']} files of {args.runs} ({mb:.1f} MiB; portable checkpoints: "
          f"{', '.join(res['portable']) or 'none'}) into {', '.join(res['files'])}")


def cmd_unpack(args):
    from fold_warp.train.pack import unpack_runs

    res = unpack_runs(args.archive, args.into)
    print(f"unpacked {res['members']} files into {res['into']}; continue with `fold-warp train ... --resume` "
          f"or the sweep (portable checkpoints restart the worlds)")


def parse_frames(text: str | None) -> tuple | None:
    """``--frames a:b`` -> (a, b), control steps [a, b) with 0 <= a < b; None/empty -> None."""
    if not text:
        return None
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = int(parts[0]), int(parts[1])
    except ValueError:
        raise FoldError(f"--frames {text!r}: expected a:b, two integers (control steps [a, b)), e.g. 0:120") from None
    if not 0 <= a < b:
        raise FoldError(f"--frames {text!r}: expected 0 <= a < b")
    return a, b


def parse_worlds(text: str) -> tuple:
    """``--worlds 0,1,3`` -> (0, 1, 3): distinct non-negative world indices."""
    try:
        worlds = tuple(int(w) for w in text.split(","))
    except ValueError:
        raise FoldError(f"--worlds {text!r}: expected comma-separated world indices, e.g. 0 or 0,1,3") from None
    if any(w < 0 for w in worlds) or len(set(worlds)) != len(worlds):
        raise FoldError(f"--worlds {text!r}: expected distinct world indices >= 0")
    return worlds


def cmd_export_usd(args):
    from fold_warp.export.usd import export_run

    frames, worlds = parse_frames(args.frames), parse_worlds(args.worlds)  # export_run checks --out first
    print(f"wrote {export_run(args.run_dir, args.out, worlds, frames)}")


def cmd_render(args):
    from fold_warp.export.render import render_run

    res = render_run(args.run_dir, args.out, compare=args.compare, world=args.world, frames=parse_frames(args.frames),
                     width=args.width, height=args.height, stride=args.stride, force_scale=args.force_scale,
                     camera=(args.azimuth, args.elevation, args.distance), metrics=not args.no_metrics)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    w, h = res["size"] or (0, 0)
    print(f"wrote {res['out']} ({res['frames']} frames at {res['fps']:g} fps, {w}x{h}, {res['format']} via "
          f"{res['encoder']}, MUJOCO_GL={res['gl']})")
    for r in res["runs"]:
        print(f"  {r['label']} (world {r['world']}, control steps {r['frames'][0]}:{r['frames'][1]}): "
              f"field {r['field']}")
    if "note" in res:
        print(f"note: {res['note']}")


def cmd_export_trajectory(args):
    from fold_warp.export.trajectory import export_trajectory

    ik = {k: v for k, v in (("pos_tol", args.ik_pos_tol), ("rot_tol_deg", args.ik_rot_tol_deg)) if v is not None}
    res = export_trajectory(args.run_dir, args.out, rate_hz=args.rate_hz, base_frame=args.base_frame,
                            limits=args.limits, world=args.world, arm_mjcf=args.arm_mjcf, arm_site=args.arm_site,
                            search_placement=not args.no_placement_search, ik=ik, verify=args.verify)
    if args.json:
        print(json.dumps(res, indent=2))
        return
    print(f"wrote {', '.join(res['files'])} under {res['out']} ({res['frames']} frames at {res['rate_hz']:g} Hz, "
          f"{res['duration_s']:.3f} s)")
    for side, h in res["hands"].items():
        bad = {k: v for k, v in h["violations"].items() if v}
        print(f"  {side}: finger limit margin {h['finger_limit_margin']}, velocity margin {h['finger_vel_margin']:.3g}"
              f"; {'violations ' + str(bad) if bad else 'no limit violations'}")
    for side, a in (res.get("arm") or {}).items():
        if side in ("left", "right"):
            print(f"  {side} arm: {a['reachable_fraction']:.0%} of frames reachable ({a['unreachable_frames']} not)")
    if "arm" in res:
        print(f"  object placement offset {res['arm']['object_offset_m']} m ({res['arm']['placement']})")
    if "round_trip" in res:
        print(f"  round trip: {json.dumps(res['round_trip'])}")


def cmd_profile_train(args):
    from fold_warp.profiling import profile_train

    res = profile_train(args.hand, args.task, args.nworld, args.steps, args.device, args.root, args.nvtx,
                        format=args.format)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"stage-2 training, {res['nworld']} worlds on {res['device_name']} (ms per control step):")
        for k, v in {**res["ms_per_control_step"], **res["field_stages_ms"]}.items():
            print(f"  {k:>22}: {v:9.3f}")
        print(f"  {'total':>22}: {res['total_ms']:9.3f}  ({res['env_steps_per_s']:,.0f} env steps/s)")


def cmd_sweep(args):
    from fold_warp.data.source import check_format
    from fold_warp.train.sweep import sweep

    check_format(args.format, args.root)
    gpus = args.gpus.split(",") if args.gpus else None
    res = sweep(args.grid, args.root, args.device, args.parallel, gpus, not args.no_eval,
                builtin_object=args.builtin_object)
    print(json.dumps(res, indent=2))


DEMO_ROOT_HELP = ("demo source folder: an ARCTIC layout (raw_seqs/, meta/object_vtemplates/) or a DexMachina "
                  "folder (its assets/arctic as it is: processed/sNN/<seq>.npy, object models <obj>/ beside); "
                  "default: the task YAML's root")
DEMO_FORMAT_HELP = "arctic or dexmachina (default: the task YAML's, else detected from the folder's layout)"


def _add_demo_args(p, root_help: str = DEMO_ROOT_HELP, loader_opts: bool = True, root_required: bool = False):
    p.add_argument("--root", default=None, required=root_required, help=root_help)
    p.add_argument("--format", default=None, choices=["arctic", "dexmachina"], help=DEMO_FORMAT_HELP)
    p.add_argument("--builtin-object", action="store_true",
                   help="use the built-in object where the demo root has no model of the task's object (default: "
                        "an error naming the missing path)")
    if not loader_opts:
        return
    p.add_argument("--mano-dir", default=None, help="your MANO model folder (finger keypoints via smplx)")
    p.add_argument("--processed-dir", default=None, help="ARCTIC processed/seqs folder (world joints)")


def cmd_quickstart(args):
    from fold_warp.quickstart import quickstart

    quickstart(args.out, task=args.task, root=args.root, format=args.format, hand=args.hand, device=args.device)


def build_parser() -> argparse.ArgumentParser:
    from fold_warp.rl.stages import STAGES

    p = argparse.ArgumentParser(prog="fold-warp", description=DESCRIPTION)
    p.add_argument("--version", action="version", version=f"fold-warp {__version__}")
    v = p.add_mutually_exclusive_group()
    v.add_argument("-q", "--quiet", action="store_true", help="library messages: warnings only (no progress notes)")
    v.add_argument("-v", "--verbose", action="store_true",
                   help="library messages: debug ones too, and Warp's own log (as FOLD_WARP_VERBOSE=1)")
    sub = p.add_subparsers(dest="cmd", required=True)

    a = sub.add_parser("assets", help="built-in hand/object files").add_subparsers(dest="sub", required=True)
    b = a.add_parser("build", help="regenerate assets/ (MJCF, OBJ, anchors)")
    b.add_argument("--out", default=str(REPO_ASSETS))
    b.set_defaults(func=cmd_assets_build)

    s = sub.add_parser("scene", help="compose the bimanual scene").add_subparsers(dest="sub", required=True)
    i = s.add_parser("info", help="sizes of the composed scene")
    _add_hand_args(i)
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=cmd_scene_info)
    e = s.add_parser("export", help="write a self-contained MJCF")
    _add_hand_args(e)
    e.add_argument("--out", required=True)
    e.set_defaults(func=cmd_scene_export)

    sm = sub.add_parser("sim", help="batched simulation").add_subparsers(dest="sub", required=True)
    c = sm.add_parser("check", help="scripted finger motion; world 0 vs C MuJoCo")
    _add_hand_args(c)
    c.add_argument("--nworld", type=int, default=8)
    c.add_argument("--steps", type=int, default=100)
    c.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: cuda if available)")
    c.add_argument("--json", action="store_true")
    _add_nconmax_arg(c, 64)
    c.set_defaults(func=cmd_sim_check)

    dm = sub.add_parser("demo", help="demonstrations").add_subparsers(dest="sub", required=True)
    ds = dm.add_parser("synth", help="write synthetic demonstrations in ARCTIC's layout")
    ds.add_argument("--out", required=True)
    ds.add_argument("--objects", default=None, help="comma-separated built-in objects (default: all)")
    ds.add_argument("--sequences", default=None, help="comma-separated sequences, e.g. s01/box_use_01")
    ds.add_argument("--seed", type=int, default=0)
    ds.set_defaults(func=cmd_demo_synth)
    di = dm.add_parser("info", help="summary of one sequence")
    _add_demo_args(di)
    di.add_argument("--seq", required=True, help="e.g. s01/box_use_01")
    di.add_argument("--json", action="store_true")
    di.set_defaults(func=cmd_demo_info)
    dp = dm.add_parser("plot", help="PNG of object trajectory, articulation and hand-object distances")
    _add_demo_args(dp)
    dp.add_argument("--seq", required=True)
    dp.add_argument("--out", required=True, help="PNG path")
    dp.set_defaults(func=cmd_demo_plot)
    dt = dm.add_parser("tasks", help="the task configs (paper clips)")
    dt.add_argument("--json", action="store_true")
    dt.set_defaults(func=cmd_demo_tasks)

    rt = sub.add_parser("retarget", help="human demo -> robot hand references (.npz)")
    _add_hand_args(rt)
    _add_demo_args(rt)
    rt.add_argument("--task", required=True, help="task name, e.g. box-30-230-s01-use_01, or a YAML path")
    rt.add_argument("--out", required=True, help="reference .npz")
    rt.add_argument("--json", action="store_true")
    rt.set_defaults(func=cmd_retarget)

    en = sub.add_parser("env", help="the batched environment").add_subparsers(dest="sub", required=True)
    ec = en.add_parser("check", help="VOC-only tracking and per-term rewards on a short rollout")
    _add_hand_args(ec)
    _add_demo_args(ec)
    ec.add_argument("--task", required=True)
    ec.add_argument("--mode", default="residual", choices=["imitator", "residual", "baseline"])
    ec.add_argument("--nworld", type=int, default=8)
    length = ec.add_mutually_exclusive_group()
    length.add_argument("--steps", type=int, default=60,
                        help="control steps of each rollout (default 60; at most the clip's length - 2)")
    length.add_argument("--full-clip", action="store_true", help="roll out the whole clip")
    ec.add_argument("--voc-kp", type=float, default=80.0)
    ec.add_argument("--voc-kv", type=float, default=5.0)
    ec.add_argument("--field", default="on", choices=["on", "off"])
    ec.add_argument("--cache-dir", default=None, help="retargeted references are cached here (default: "
                    "$FOLD_WARP_CACHE/references, FOLD_WARP_CACHE defaulting to ~/.cache/fold_warp)")
    ec.add_argument("--seed", type=int, default=0)
    ec.add_argument("--device", default=None)
    ec.add_argument("--json", action="store_true")
    _add_nconmax_arg(ec, 128)
    ec.set_defaults(func=cmd_env_check)

    tr = sub.add_parser("train", help="training stages (imitator, encoder, residual, baseline, ablations, pipeline)")
    tr.add_argument("stage", choices=[*STAGES, "pipeline"])
    tr.add_argument("--hand", default="allegro")
    tr.add_argument("--hand-mjcf", default=None, help="your own right hand (MJCF or URDF) instead of --hand")
    tr.add_argument("--hand-spec", default=None, help="YAML naming root_body, fingertips, keypoints, wrist_joints")
    tr.add_argument("--task", required=True)
    _add_demo_args(tr, loader_opts=False)
    tr.add_argument("--preset", default="quickstart", help="configs/train/<preset>.yaml: paper, quickstart, or a path")
    tr.add_argument("--run-dir", required=True)
    tr.add_argument("--epochs", type=int, default=None, help="override the preset's budget (for chunked runs: "
                    "the total to reach, continued with --resume)")
    tr.add_argument("--resume", action="store_true",
                    help="continue the run in --run-dir from its latest checkpoint (an error when it has none); "
                         "its saved config.yaml must match this command's settings (pipeline: finished stages "
                         "are skipped, interrupted ones resumed, new ones started)")
    tr.add_argument("--resume-from-last-good", action="store_true",
                    help="with --resume: when latest.pt is missing or unreadable, continue from the newest "
                         "readable checkpoints/epoch_*.pt (without it that is an error)")
    tr.add_argument("--override-config", action="store_true",
                    help="with --resume: allow the epoch budget to differ from the saved config.yaml (the keys "
                         "in fold_warp.rl.run_folder.RESUME_SAFE_KEYS); other settings never change on resume")
    tr.add_argument("--device", default=None)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--json", action="store_true", help="no progress bar; print the summary as JSON")
    tr.add_argument("--distributed", action="store_true",
                    help="under torchrun: one process per GPU (gloo on CPU), gradients all-reduced")
    tr.add_argument("overrides", nargs="*", help="key=value preset overrides, e.g. ppo.lr=1e-4 ppo.num_envs=64")
    tr.set_defaults(func=cmd_train)

    ev = sub.add_parser("evaluate", help="zero-assistance evaluation of a trained run (eval.json)")
    ev.add_argument("--run-dir", required=True)
    ev.add_argument("--episodes", type=int, default=1, help="rollouts (worlds); deterministic, so all agree")
    ev.add_argument("--device", default=None)
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(func=cmd_evaluate)
    rp = sub.add_parser("report", help="tables (Markdown, CSV) and plots from evaluated runs")
    rp.add_argument("--runs", nargs="+", required=True)
    rp.add_argument("--out", required=True)
    rp.set_defaults(func=cmd_report)
    ux = sub.add_parser("export-usd", help="a run's evaluation rollout as a USD stage")
    ux.add_argument("--run-dir", required=True)
    ux.add_argument("--worlds", default="0")
    ux.add_argument("--frames", default=None, help="a:b control steps")
    ux.add_argument("--out", required=True, help="rollout.usda or .usd")
    ux.set_defaults(func=cmd_export_usd)
    rd = sub.add_parser("render", help="a video of a run's evaluation rollout: reference ghost, field arrows, metrics")
    rd.add_argument("--run-dir", required=True)
    rd.add_argument("--out", required=True, help="rollout.mp4 (needs imageio-ffmpeg: the `render` extra; else "
                                                 "a .gif is written beside), rollout.gif, or a folder for PNG frames")
    rd.add_argument("--compare", default=None, metavar="R2", help="a second run side by side (e.g. baseline vs FoLD)")
    rd.add_argument("--world", type=int, default=0, help="which evaluation rollout")
    rd.add_argument("--frames", default=None, help="a:b control steps")
    rd.add_argument("--stride", type=int, default=1, help="every k-th control step (plays in real time)")
    rd.add_argument("--width", type=int, default=640, help="pixels per rollout")
    rd.add_argument("--height", type=int, default=480)
    from fold_warp.export.render import CAMERA, FORCE_SCALE

    views = ("camera azimuth, deg", "camera elevation, deg", "camera distance to the reference object, m")
    for flag, default, what in zip(("--azimuth", "--elevation", "--distance"), CAMERA, views):
        rd.add_argument(flag, type=float, default=default, help=f"{what} (default {default:g})" if default is not None
                        else f"{what} (default: from the object's size)")
    rd.add_argument("--force-scale", type=float, default=FORCE_SCALE, help=f"field arrows, m per N (default "
                                                                           f"{FORCE_SCALE:g}, as the USD export)")
    rd.add_argument("--no-metrics", action="store_true", help="no metrics strip under the video")
    rd.add_argument("--json", action="store_true")
    rd.set_defaults(func=cmd_render)
    xt = sub.add_parser("export-trajectory", help="robot files (NPZ, CSV, JSON) of a run's evaluation rollout")
    xt.add_argument("--run-dir", required=True)
    xt.add_argument("--out", required=True, help="output folder")
    xt.add_argument("--rate-hz", default="60", help="resampling rate (default: the 60 Hz control rate)")
    xt.add_argument("--base-frame", action="append", default=None,
                    help="robot base pose in the sim world: x,y,z,qw,qx,qy,qz (both hands), left=... / right=..., "
                         "or a YAML; repeatable")
    xt.add_argument("--limits", default=None, help="key=value,... or YAML: finger_vel, finger_acc, wrist_lin_vel, "
                                                   "wrist_lin_acc, wrist_ang_vel, wrist_ang_acc, arm_vel, arm_acc")
    xt.add_argument("--world", type=int, default=0, help="which evaluation rollout")
    xt.add_argument("--arm-mjcf", action="append", default=None,
                    help="arm MJCF (both sides) or left=PATH / right=PATH: IK reachability and arm joints")
    xt.add_argument("--arm-site", default=None, help="the arm's flange site (default flange/attachment_site/last)")
    xt.add_argument("--ik-pos-tol", type=float, default=None, help="m (default 0.005)")
    xt.add_argument("--ik-rot-tol-deg", type=float, default=None, help="deg (default 2)")
    xt.add_argument("--no-placement-search", action="store_true")
    xt.add_argument("--verify", action="store_true", help="replay the export in simulation (round trip)")
    xt.add_argument("--json", action="store_true")
    xt.set_defaults(func=cmd_export_trajectory)

    sw = sub.add_parser("sweep", help="a hand x task x method grid of runs, resumable, then the report")
    sw.add_argument("--grid", required=True, help="configs/sweeps/<name>.yaml")
    _add_demo_args(sw, "demo source folder for every task of the grid (format from its layout)", loader_opts=False,
                   root_required=True)
    sw.add_argument("--device", default=None)
    sw.add_argument("--parallel", type=int, default=1, help="cells at a time, one GPU each")
    sw.add_argument("--gpus", default=None, help="GPU ids for --parallel (default 0..K-1)")
    sw.add_argument("--no-eval", action="store_true")
    sw.set_defaults(func=cmd_sweep)

    pk = sub.add_parser("pack", help="a run root's records and portable checkpoints in one archive, to resume elsewhere")
    pk.add_argument("runs", help="a run folder, a cell (<run_root>/<hand>/<task>) or a sweep's run root")
    pk.add_argument("--out", required=True, help="the archive (.tar.gz)")
    pk.add_argument("--part-mb", type=float, default=None,
                    help="split into OUT.part000, ... of at most this many MiB (a transport's file limit)")
    pk.set_defaults(func=cmd_pack)
    up = sub.add_parser("unpack", help="unpack `fold-warp pack`'s archive (or its parts) into a folder")
    up.add_argument("archive", help="the archive; without it, its parts ARCHIVE.part000, ...")
    up.add_argument("--into", required=True, help="the folder to unpack into (no file of the pack may exist there)")
    up.set_defaults(func=cmd_unpack)

    pr = sub.add_parser("profile", help="per-stage timings").add_subparsers(dest="sub", required=True)
    pf = pr.add_parser("field", help="force-field pipeline per control step")
    pf.add_argument("--nworld", type=int, default=256)
    pf.add_argument("--anchors", type=int, default=256)
    pf.add_argument("--hand", default="allegro")
    pf.add_argument("--task", default="box-30-230-s01-use_01")
    _add_demo_args(pf, "demo source folder (default: the task YAML's, else synthesise the task's sequence)",
                   loader_opts=False)
    pf.add_argument("--repeats", type=int, default=10)
    pf.add_argument("--device", default=None)
    pf.add_argument("--json", action="store_true")
    pf.set_defaults(func=cmd_profile_field)
    pt = pr.add_parser("train", help="stage-2 training per control step: physics, field, encoder, policy, PPO")
    pt.add_argument("--hand", default="allegro")
    pt.add_argument("--task", default="box-30-230-s01-use_01")
    _add_demo_args(pt, "demo source folder (default: the task YAML's, else synthesise the task's sequence)",
                   loader_opts=False)
    pt.add_argument("--nworld", type=int, default=256)
    pt.add_argument("--steps", type=int, default=16)
    pt.add_argument("--nvtx", action="store_true", help="NVTX ranges per section (Nsight Systems)")
    pt.add_argument("--device", default=None)
    pt.add_argument("--json", action="store_true")
    pt.set_defaults(func=cmd_profile_train)

    q = sub.add_parser("quickstart", help="run the whole pipeline on the embedded synthetic default")
    q.add_argument("--out", default="runs/quickstart")
    _add_demo_args(q, "run on this demo source instead of the synthetic default (with --task)", loader_opts=False)
    q.add_argument("--task", default=None, help="with --root: the task (default box-30-230-s01-use_01)")
    q.add_argument("--hand", default="allegro")
    q.add_argument("--device", default=None)
    q.set_defaults(func=cmd_quickstart)
    return p


class _StderrHandler(logging.StreamHandler):
    """A handler writing to the current ``sys.stderr`` (looked up per message, so a redirected or
    captured stderr gets the lines)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _):
        pass


def _log_to_stderr(args):
    """The library's messages on stderr, one plain line each, at the level of --quiet / --verbose; returns
    the function that undoes it (main() may run several times in one process)."""
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    logger = logging.getLogger("fold_warp")
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    before = logger.level
    logger.addHandler(handler)
    logger.setLevel(level)

    def undo():
        logger.removeHandler(handler)
        logger.setLevel(before)

    return undo


def _quiet_warp() -> None:
    """Warp prints a banner (and a line per module it loads) on standard output when it starts at its
    default log level, before a command's own output: `--json` would not parse. Sets the level
    ``sim.batch.init_warp`` sets (FOLD_WARP_VERBOSE=1 keeps Warp's), without starting Warp: an
    automatic or CPU device still needs no CUDA probe here."""
    import os

    if os.environ.get("FOLD_WARP_VERBOSE"):
        return
    import warp as wp

    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)


VERBOSITY_FLAGS = ("-q", "--quiet", "-v", "--verbose")


def _verbosity_first(argv):
    """`-q` / `-v` anywhere on the command line (up to a `--`), moved before the command, where the
    parser reads them: `fold-warp train imitator ... -q` is `fold-warp -q train imitator ...`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    end = argv.index("--") if "--" in argv else len(argv)
    flags = [a for a in argv[:end] if a in VERBOSITY_FLAGS]
    return flags + [a for a in argv[:end] if a not in VERBOSITY_FLAGS] + argv[end:]


def main(argv=None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(_verbosity_first(argv))
    if extra:  # key=value overrides may sit anywhere after `train STAGE`
        if hasattr(args, "overrides") and all("=" in x and not x.startswith("-") for x in extra):
            args.overrides = list(args.overrides) + extra
        else:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
    undo_logging = _log_to_stderr(args)
    try:
        if getattr(args, "device", None) is not None:  # before any loading, retargeting or allocation
            from fold_warp.sim.batch import check_device

            check_device(args.device)
        if hasattr(args, "device") and not args.verbose:  # a command that runs Warp
            _quiet_warp()
        rc = args.func(args)
    except FoldError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        undo_logging()
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
