"""The `fold-warp` command. Thin layer over the Python API; every error the project raises on bad
input is printed as one line (`error: ...`) with exit code 2."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fold_warp.errors import FoldError

REPO_ASSETS = Path(__file__).resolve().parent.parent / "assets"

# stages of the quickstart and whether this version builds them
QUICKSTART_STAGES = [
    ("assets: built-in hands, objects, bimanual scene", True),
    ("simulation check: batched MuJoCo-Warp vs C MuJoCo", True),
    ("demonstrations: synthetic ARCTIC-format generator and loaders", False),
    ("retargeting to the robot hands", False),
    ("hand imitator (stage 1 PPO)", False),
    ("offline field dataset and field encoder", False),
    ("residual policy with VOC curriculum (stage 2 PPO)", False),
    ("zero-assistance evaluation and report", False),
    ("USD export of a rollout", False),
]


def _add_hand_args(p, hand_default="allegro"):
    p.add_argument("--hand", default=hand_default, help="built-in hand: inspire, allegro, xhand, schunk")
    p.add_argument("--object", default="box", help="built-in object: box, ketchup, mixer, notebook, waffleiron, laptop")
    p.add_argument("--hand-mjcf", default=None, help="your own right hand (MJCF or URDF) instead of --hand")
    p.add_argument("--hand-spec", default=None, help="YAML naming root_body, fingertips, keypoints, wrist_joints")
    p.add_argument("--anchors", type=int, default=256, help="surface anchors on the object")


def _scene(args):
    from fold_warp.sim.scene import build_scene

    return build_scene(args.hand, args.object, n_anchors=args.anchors, hand_mjcf=args.hand_mjcf,
                       hand_spec=args.hand_spec)


def _print(obj, as_json: bool):
    if as_json:
        print(json.dumps(obj, indent=2))
    else:
        for k, v in obj.items():
            print(f"{k:>24}: {v}")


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

    res = sim_check(args.hand, args.object, args.nworld, args.steps, args.device, args.hand_mjcf, args.hand_spec)
    _print(res, args.json)


def cmd_quickstart(args):
    from fold_warp.sim.check import sim_check

    print("fold-warp quickstart: stages of the FoLD pipeline")
    for name, built in QUICKSTART_STAGES:
        print(f"  [{'built' if built else 'not built yet'}] {name}")
    res = sim_check("allegro", "box", nworld=4, steps=30, device=args.device)
    print("simulation check (allegro + box, 4 worlds, 30 control steps):")
    _print(res, False)
    missing = [n for n, b in QUICKSTART_STAGES if not b]
    print(f"\n{len(missing)} stages are not built yet in this version: " + "; ".join(missing))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fold-warp", description=__doc__.splitlines()[0])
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
    c.set_defaults(func=cmd_sim_check)

    q = sub.add_parser("quickstart", help="run the whole pipeline on the embedded synthetic default")
    q.add_argument("--out", default="runs/quickstart")
    q.add_argument("--device", default=None)
    q.set_defaults(func=cmd_quickstart)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
    except FoldError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
