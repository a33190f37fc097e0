"""`fold-warp env check`: short rollouts of the batched environment on a task, the VOC's tracking
and the per-term rewards, without training anything."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np


def reference_cache(cache_dir=None) -> Path:
    """Where the checks cache retargeted references: `cache_dir`, else the user cache ($FOLD_WARP_CACHE,
    default ~/.cache/fold_warp) under references/, never the working directory."""
    from fold_warp.assets.demo_objects import cache_dir as user_cache

    return Path(cache_dir) if cache_dir else user_cache() / "references"


def env_check(hand, task, root, mode="residual", nworld=8, steps=60, voc_kp=80.0, voc_kv=5.0, device=None,
              field=True, hand_mjcf=None, hand_spec=None, cache_dir=None, seed=0, format=None,
              loader_kw=None, nconmax=128) -> dict:
    """Two rollouts of `steps` control steps (at most the clip's length - 2; None: the whole clip) in
    `nworld` worlds: the VOC alone (hands parked away, no field: how well the VOC's `voc_kp`/`voc_kv`
    make the object follow the reference) and the reference actions with the VOC (per-term rewards, the
    field on or off, throughput). Returns the mean and max VOC errors (cm, deg), the mean of each
    reward term, NaN/overflow world counts of both rollouts and env steps per second. The reference is
    retargeted once and cached under `reference_cache(cache_dir)`; `loader_kw` are the demo loader
    options (mano_dir, processed_dir)."""
    import time

    import torch

    from fold_warp.env import EnvConfig, FoldEnv
    from fold_warp.retarget import cached_retarget
    from fold_warp.sim.scene import load_task_scene
    from fold_warp.sim.voc import VOCConfig, VOCCurriculum

    clip, scene = load_task_scene(task, root, format, hand, hand_mjcf=hand_mjcf, hand_spec=hand_spec,
                                  **(loader_kw or {}))
    ref = cached_retarget(scene, clip, reference_cache(cache_dir))
    steps = clip.n_steps - 2 if steps is None else min(steps, clip.n_steps - 2)
    voc = lambda: VOCCurriculum(clip.demo.T, VOCConfig(kp=voc_kp, kv=voc_kv), enabled=voc_kp > 0 or voc_kv > 0)  # noqa: E731
    env = FoldEnv(scene, clip, ref, nworld, device, EnvConfig(mode=mode, hands_away=True, early_termination=False,
                                                             field=False, seed=seed, nconmax=nconmax), voc())
    errs = []
    for _ in range(steps):
        _, _, _, info = env.step(env.reference_action())
        errs.append(torch.stack([100 * info["pos_err"], info["rot_err_deg"], info["joint_err_deg"]], 1))
    errs = torch.stack(errs).cpu().numpy()  # (steps, W, 3): one host transfer
    err_mean, err_max = np.nanmean(errs, (0, 1)), np.nanmax(errs, (0, 1))
    h1 = env.sim.health()
    env = FoldEnv(scene, clip, ref, nworld, device, EnvConfig(mode=mode, field=field, seed=seed, nconmax=nconmax), voc())
    terms = {}
    env.step(env.reference_action())  # compile/warm up
    env.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        _, reward, _, info = env.step(env.reference_action())
        for k, v in info["terms"].items():
            terms.setdefault(k, []).append(v.mean().item())
        terms.setdefault("total", []).append(reward.mean().item())
    if str(env.device).startswith("cuda"):
        torch.cuda.synchronize()
    dt = time.perf_counter() - t0
    h2 = env.sim.health()
    sup = scene.meta.get("support")
    return {"hand": scene.hand_name, "task": clip.task.name, "object": scene.meta["object"].get("source", "built-in"),
            "support_top_m": None if sup is None else sup["top"], "mode": mode, "nworld": nworld, "steps": steps,
            "rewards": {k: round(float(np.mean(v)), 5) for k, v in terms.items()},
            **{f"voc_{k}": round(float(v), 4) for k, v in zip(("pos_err_cm", "rot_err_deg", "joint_err_deg"), err_mean)},
            **{f"voc_{k}_max": round(float(v), 4) for k, v in zip(("pos_err_cm", "rot_err_deg", "joint_err_deg"), err_max)},
            "nan_worlds": h1["nan_worlds"] + h2["nan_worlds"],
            "overflow_worlds": h1["overflow_worlds"] + h2["overflow_worlds"],
            "env_steps_per_s": round(nworld * steps / dt, 1), "device": env.device}


def voc_level_table(hand, task, root, controller="stable_pd", levels=(1.0, 0.3, 0.1, 0.01, 0.0), nworld=4, steps=None,
                    device=None, cache_dir=None, seed=0, format=None, loader_kw=None, nconmax=128) -> dict:
    """How the VOC's assistance falls with the level (issue 25) on a task: `voc_level_rows` over the
    clip (or `steps`), the reference retargeted once and cached under `cache_dir`."""
    from fold_warp.retarget import cached_retarget
    from fold_warp.sim.scene import load_task_scene

    clip, scene = load_task_scene(task, root, format, hand, **(loader_kw or {}))
    ref = cached_retarget(scene, clip, reference_cache(cache_dir))
    return voc_level_rows(scene, clip, ref, controller, levels, nworld, steps, device, seed, nconmax)


def _hold_level(env, cfg, level: float) -> None:
    """Every world's VOC gains at `level` x the config's (kp, kv), the force range the config's (zero at
    level 0), whatever the curriculum drew."""
    env.kp_gain[:], env.kv_gain[:] = level * cfg.kp, level * cfg.kv
    env.force_range[:] = cfg.force_range if level > 0 else 0.0


def voc_level_rows(scene, clip, ref, controller="stable_pd", levels=(1.0, 0.3, 0.1, 0.01, 0.0), nworld=4, steps=None,
                   device=None, seed=0, nconmax=128) -> dict:
    """For each assistance level, the hands parked away and every world's gains fixed at that level
    of the config's (kp = level kp0, kv = level kv0, the force range the config's, zero at level 0),
    a rollout from step 0 with the reference actions over the clip (or `steps`) under
    VOCConfig.controller `controller`. Returns per level the mean and max tracking errors (pos cm,
    rot deg, lid joint deg), the mean |VOC force| per part (root force N, root torque N m, hinge
    torque N m) and the NaN world count."""
    import torch

    from fold_warp.env import EnvConfig, FoldEnv
    from fold_warp.sim.voc import VOCConfig, VOCCurriculum

    steps = clip.n_steps - 2 if steps is None else min(steps, clip.n_steps - 2)
    cfg = VOCConfig(controller=controller)
    rows = {}
    for level in levels:
        env = FoldEnv(scene, clip, ref, nworld, device, EnvConfig(mode="residual", hands_away=True, field=False,
                                                                 early_termination=False, random_start=False,
                                                                 seed=seed, nconmax=nconmax),
                      VOCCurriculum(clip.demo.T, cfg))
        err, frc = [], []
        for _ in range(steps):
            _hold_level(env, cfg, level)
            _, _, _, info = env.step(env.reference_action())
            err.append(torch.stack([100 * info["pos_err"], info["rot_err_deg"], info["joint_err_deg"]], 1))
            f = env.views["qfrc_applied"][:, env.voc_dofs].abs()
            frc.append(torch.stack([f[:, :3].norm(dim=1), f[:, 3:6].norm(dim=1), f[:, 6]], 1))
        err, frc = torch.stack(err).cpu().numpy(), torch.stack(frc).cpu().numpy()  # (steps, W, 3)
        rows[float(level)] = {"mean": [round(float(x), 4) for x in np.nanmean(err, (0, 1))],
                              "max": [round(float(x), 4) for x in np.nanmax(err, (0, 1))],
                              "force_mean": [round(float(x), 5) for x in np.nanmean(frc, (0, 1))],
                              "nan_worlds": env.sim.health()["nan_worlds"]}
    return {"hand": scene.hand_name, "task": clip.task.name, "controller": controller, "nworld": nworld,
            "steps": steps, "columns": ["pos_cm", "rot_deg", "lid_deg"], "levels": rows}


def residual_authority_rows(scene, clip, ref, levels=(0.7, 0.49, 0.0), offsets=(0.0, 0.1), nworld=16, steps=80,
                            task_termination=0.6, device=None, seed=0, nconmax=128, wrist_offsets=(0.0,)) -> list:
    """Can a residual of the paper's scale carry the object at a given assistance level? For each VOC
    level (every world's gains fixed at level x the config's, zero force range at 0) and each constant
    finger offset (added to every finger dimension of the reference actions: +0.1 is what a residual of
    scale 0.1 reaches at its output's +1), rollouts from random start frames under the training's
    terminations (DexMachina's task-reward rule at `task_termination`, the position and rotation
    thresholds) for up to `steps` control steps, no resets. Each of `wrist_offsets` adds that much
    (action units: 0.1 is the residual's full output on a wrist position dimension, 1 cm at the default
    wrist scale) to each wrist's position action, horizontally towards the object's centre (a squeeze of
    the two palms). Returns one row per (level, finger offset, wrist offset): the steps each world
    survived (mean, median) and the mean task reward per step."""
    import torch

    from fold_warp.env import EnvConfig, FoldEnv
    from fold_warp.sim.voc import VOCConfig, VOCCurriculum

    cfg = VOCConfig()
    rows = []
    for level, d, dw in itertools.product(levels, offsets, wrist_offsets):
        env = FoldEnv(scene, clip, ref, nworld, device,
                      EnvConfig(mode="residual", field=False, random_start=True, auto_reset=False,
                                task_termination=task_termination, seed=seed, nconmax=nconmax),
                      VOCCurriculum(clip.demo.T, cfg))
        alive = torch.ones(nworld, dtype=torch.bool, device=env.tdev)
        end = torch.full((nworld,), float(steps), device=env.tdev)
        task = torch.zeros(nworld, device=env.tdev)
        for k in range(steps):
            _hold_level(env, cfg, level)
            a = env.reference_action()
            if dw:  # both wrists towards the object, horizontally (each hand's first 3 action columns)
                inward = env.object_state().pos[:, None] - env.hand_state().wpos  # (W, 2, 3)
                inward[..., 2] = 0.0
                inward = inward / inward.norm(dim=-1, keepdim=True).clamp_min(1e-6)
                for s, o in enumerate((0, env.n_act[0])):
                    a[:, o:o + 3] += dw * inward[:, s]
            o = 0
            for s in range(2):
                a[:, o + 6:o + env.n_act[s]] += d
                o += env.n_act[s]
            _, _, done, info = env.step(a.clamp(-1.0, 1.0))
            task += torch.where(alive, info["terms"]["task"], 0.0)
            end = torch.where(alive & done, float(k + 1), end)
            alive &= ~done
            if not bool(alive.any()):
                break
        rows.append({"level": float(level), "finger_offset": float(d), "wrist_in_offset": float(dw),
                     "steps_mean": round(float(end.mean()), 2), "steps_median": float(end.median()),
                     "task_per_step": round(float((task / end).mean()), 4),
                     "nworld": int(nworld), "horizon": int(steps)})
    return rows

