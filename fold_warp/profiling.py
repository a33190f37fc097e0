"""Per-stage timing of the field pipeline on realistic states (used by `fold-warp profile field`
and benchmarks/bench_field.py).

The state: a synthetic demo clip retargeted to the hand; world w sits at reference step t_w (spread
over the clip) with the object displaced by a few mm/degrees, so the contact map, the wrench and
the QPs look like those of training.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np


def field_setup(hand: str = "allegro", task: str = "box-30-230-s01-use_01", nanchor: int = 256,
                root: str | Path | None = None, seed: int = 0, progress: bool = False, format: str | None = None):
    """(scene, clip, reference) for the profiling states; synthesises the demo when neither `root`
    nor the task YAML names a demo source."""
    from fold_warp.data.tasks import load_task
    from fold_warp.data.synthetic import write_arctic
    from fold_warp.retarget import retarget
    from fold_warp.sim.scene import load_task_scene

    t = load_task(task)
    if root is None and not t.root:
        root, format = Path(tempfile.mkdtemp(prefix="fold_profile_")), "arctic"
        write_arctic(root, sequences=[t.sequence], seed=seed)
    clip, scene = load_task_scene(t, root, format, hand, n_anchors=nanchor)
    return scene, clip, retarget(scene, clip, progress=progress)


def field_states(scene, clip, ref, nworld: int, seed: int = 0, offset: int = 0):
    """(steps (nworld,), qpos (nworld, nq)): reference states with the object perturbed (the same
    perturbation for every `offset`: clip steps later, for consecutive control steps)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    steps = np.linspace(0, clip.n_steps - 2, nworld).astype(np.int64)
    steps = np.minimum(steps + offset, clip.n_steps - 2)
    q = ref.qpos[steps].copy()
    a = scene.obj_root_qpos
    q[:, a:a + 3] += rng.normal(0, 0.005, (nworld, 3))
    rot = Rotation.from_rotvec(rng.normal(0, 0.03, (nworld, 3))) * Rotation.from_quat(q[:, a + 3:a + 7][:, [1, 2, 3, 0]])
    q[:, a + 3:a + 7] = rot.as_quat()[:, [3, 0, 1, 2]]
    return steps, q


def make_field(scene, clip, ref, nworld: int, device: str, config=None, seed: int = 0):
    from fold_warp.field.force_field import FieldConfig, ForceField
    from fold_warp.sim.batch import BatchSim

    steps, q = field_states(scene, clip, ref, nworld, seed)
    sim = BatchSim.posed(scene, q, device)
    ff = ForceField(scene, sim, clip, config or FieldConfig())
    ff._set_step(steps)
    return ff


def time_field(ff, repeats: int = 10, graph: bool = True, before_each=None) -> dict:
    """Whole-pipeline ms per control step (graph replay on CUDA when `graph`), and per-stage ms.
    `before_each(r)`: called untimed before repeat r (and with r = -1 before one untimed first step
    after the capture), e.g. to move every world one clip step on; then each repeat is timed alone."""
    import warp as wp

    ff.compute()  # compile / warm up
    ff.reset_timings()
    for _ in range(max(1, repeats // 2)):
        ff.compute(timed=True)
    stages = ff.stage_ms()
    g = ff.capture() if graph else None
    step = (lambda: wp.capture_launch(g)) if g is not None else ff.compute  # noqa: E731
    if before_each is not None:
        before_each(-1)
        ff.compute()
    wp.synchronize_device(ff.device)
    t_all, total = time.perf_counter(), 0.0
    for r in range(repeats):
        if before_each is not None:
            before_each(r)
            wp.synchronize_device(ff.device)
            t0 = time.perf_counter()
            step()
            wp.synchronize_device(ff.device)
            total += time.perf_counter() - t0
        else:
            step()
    wp.synchronize_device(ff.device)
    if before_each is None:
        total = time.perf_counter() - t_all
    out = ff.outputs()
    active = out["mask"].sum(1)
    return {"total_ms": 1000.0 * total / repeats, "graph": g is not None, "stages_ms": stages,
            "active_anchors": {"mean": float(active.mean()), "min": int(active.min()), "max": int(active.max())},
            "status_counts": {int(k): int(v) for k, v in zip(*np.unique(out["status"], return_counts=True))}}


def profile_field(hand: str, task: str, nworld: int, nanchor: int, device: str | None, repeats: int = 10,
                  root=None, format: str | None = None) -> dict:
    from fold_warp.sim.batch import resolve_device

    device = resolve_device(device)
    scene, clip, ref = field_setup(hand, task, nanchor, root, format=format)
    ff = make_field(scene, clip, ref, nworld, device)
    res = time_field(ff, repeats)
    res.update(hand=hand, task=task, nworld=nworld, anchors=nanchor, device=device, device_name=_device_name(device))
    return res


def _device_name(device: str) -> str:
    import platform

    import warp as wp

    if str(device).startswith("cuda"):
        return wp.get_device(device).name
    return f"CPU ({platform.processor() or platform.machine()}, {__import__('os').cpu_count()} threads)"


def paper_ppo_config(nworld: int, hidden=(512, 256, 128)):
    """The paper preset's PPO settings for a batch of `nworld` worlds: its minibatch scaled with the
    batch (half the rollout, as 32768 of 16 x 4096), the rest as the paper has them. What
    `profile train` times (its update used to be a minibatch of a quarter, no value normalisation,
    and the one cold update: cuBLAS handles, Adam's state)."""
    from fold_warp.rl.ppo import PPOConfig
    from fold_warp.rl.preset import Preset

    p = Preset.load("paper").ppo
    return PPOConfig(**{**p.to_dict(), "num_envs": nworld, "hidden": tuple(hidden),
                        "minibatch": max(p.minibatch * nworld // p.num_envs, 1)})


def profile_train(hand: str, task: str, nworld: int, steps: int, device: str | None, root=None, nvtx: bool = False,
                  hidden=(512, 256, 128), format: str | None = None) -> dict:
    """Per-stage time per control step of stage-2 training: the environment's sections (VOC,
    physics, contact statistics, the field's own stages, the encoder, rewards/observations,
    resets), policy inference and the PPO update (its time divided by the rollout horizon). The
    sections are timed eagerly (synchronised after each: mostly host launches on a GPU) and, on
    CUDA, as captured (``captured_ms_per_control_step``: a graph per section, device time)."""
    import torch
    import warp as wp

    from fold_warp.field.encoder import FieldEncoder, field_latent_fn
    from fold_warp.rl.modules import ActorCritic
    from fold_warp.rl.policies import ResidualPolicy
    from fold_warp.rl.ppo import PPO
    from fold_warp.rl.preset import Preset
    from fold_warp.rl.storage import Rollout
    from fold_warp.sim.batch import resolve_device
    from fold_warp.env import EnvConfig, FoldEnv

    device = resolve_device(device)
    scene, clip, ref = field_setup(hand, task, 256, root, format=format)
    env = FoldEnv(scene, clip, ref, nworld, device, EnvConfig(mode="residual", random_start=True))
    env.latent_fn = field_latent_fn(FieldEncoder().to(env.tdev))
    obs = env.observations()
    imit = ActorCritic(obs.shape[1] - env.config.latent_dim, env.action_dim, hidden).to(env.tdev)
    pol = ResidualPolicy(imit, obs.shape[1], env.action_dim, hidden=hidden).to(env.tdev)
    cfg, tf32 = paper_ppo_config(nworld, hidden), Preset.load("paper").tf32
    if env.tdev.type == "cuda" and tf32:  # as training sets it (``train.runner``)
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    algo = PPO(pol, cfg)
    for _ in range(2):  # warm-up: compile and allocate
        obs, *_ = env.step(pol.act(obs))
    env.profile, env.nvtx = {}, nvtx
    env.field.reset_timings()
    t_pol = 0.0
    buf = Rollout(cfg.horizon, nworld, obs.shape[1], env.action_dim, env.tdev)
    for _ in range(steps):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        with torch.no_grad():
            base = pol.base_action(obs)  # as the trainer's rollout does (stored for the update)
            d = pol.dist(obs, base)
            a = d.sample()
            lp, v = d.log_prob(a).sum(-1), pol.value(obs)
        wp.synchronize_device(device)
        t_pol += time.perf_counter() - t0
        nobs, r, done, _ = env.step(a)
        if buf.k < cfg.horizon:
            buf.add(obs, a, lp, v, r, done, base)
        obs = nobs
    with torch.no_grad():
        buf.compute_gae(pol.value(obs), cfg.gamma, cfg.gae_lambda)
    t_upd = []  # the first update is cold (cuBLAS handles, Adam's state, autotuning): timed apart
    for _ in range(3):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        algo.update(buf)
        wp.synchronize_device(device)
        t_upd.append((time.perf_counter() - t0) / max(buf.k, 1))
    ms = {k: 1000.0 * v / steps for k, v in env.profile.items()}
    ms["policy_inference"] = 1000.0 * t_pol / steps
    ms["ppo_update_per_step"] = 1000.0 * min(t_upd[1:])
    field_stages = {f"field.{k}": v for k, v in env.field.stage_ms().items() if k != "total"}
    total = sum(ms.values())
    # the whole rollout step (policy inference + env step) timed as a block, without the sections'
    # synchronisations: eager, and with the env's step as one CUDA graph where it is captured
    env.profile = None
    graph, env.graph = env.graph, None
    whole = {"eager": _rollout_step_ms(env, pol, obs, steps, device)}
    if graph is not None:
        env.graph = graph
        whole["captured"] = _rollout_step_ms(env, pol, obs, steps, device)
        whole["captured_ok"] = graph.failed is None and graph.replays > 0
        if graph.failed:
            whole["capture_error"] = graph.failed
    # the env's step again as one CUDA graph per section, each replay timed on the device
    sections = _section_graph_ms(env, pol, obs, steps) if env.stream is not None else None
    upd = ms["ppo_update_per_step"]
    return {"hand": hand, "task": task, "nworld": nworld, "steps": steps, "device": device,
            "device_name": _device_name(device), "ms_per_control_step": ms, "field_stages_ms": field_stages,
            "total_ms": total, "env_steps_per_s": nworld / (total / 1000.0),
            "ppo_update_first_per_step_ms": 1000.0 * t_upd[0], "ppo": {k: cfg.to_dict()[k] for k in
                                                                        ("minibatch", "mini_epochs", "value_norm")},
            "rollout_step_ms": whole,  # policy + env, no PPO update; add ppo_update_per_step for a training step
            # CUDA: the env step's sections as captured, device ms each (step_graph.SectionGraphs), and their sum
            "captured_ms_per_control_step": sections,
            "captured_sections_total_ms": None if not sections or "error" in sections else sum(sections.values()),
            "training_env_steps_per_s": {k: nworld / ((v + upd) / 1000.0) for k, v in whole.items()
                                         if isinstance(v, float)}}


def _section_graph_ms(env, pol, obs, steps: int) -> dict:
    """Device ms per control step of each of the env step's sections, captured one graph per section
    (``step_graph.SectionGraphs`` in place of the env's graph) and replayed in order on the policy's
    sampled actions; or {"error": ...} where the capture fails."""
    import torch

    from fold_warp.env.step_graph import SectionGraphs

    kept, env.graph = env.graph, SectionGraphs(env)
    try:
        for _ in range(2 + steps):  # its eager warm-up, its capture, then the timed replays
            if env.graph.replays == 1:
                env.graph.ms = {}
            with torch.no_grad():
                obs, *_ = env.step(pol.act(obs))
        sg = env.graph
    finally:
        env.graph = kept
    if sg.failed is not None:
        return {"error": sg.failed}
    n = max(sg.replays - 1, 1)
    return {k: v / n for k, v in sg.ms.items()}


def _rollout_step_ms(env, pol, obs, steps: int, device) -> float:
    """ms per rollout step (sampled action + env step) over `steps` steps after two warm-up steps
    (the step graph's warm-up and capture), synchronised only at the ends."""
    import torch
    import warp as wp

    for _ in range(2):
        with torch.no_grad():
            obs, *_ = env.step(pol.act(obs))
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        with torch.no_grad():
            obs, *_ = env.step(pol.act(obs))
    wp.synchronize_device(device)
    return 1000.0 * (time.perf_counter() - t0) / max(steps, 1)
