"""kernels/rewards.reward_terms (the reward stage in one Warp launch) against the torch reward stage
(env/reward_terms.py) on the states of a running FoldEnv, with random actions, contacts and resets,
both imitation point sets; and on random inputs that reach every branch of the contact term."""

import numpy as np
import pytest
import torch


def _inputs(env, a):
    import fold_warp.env.state as S  # noqa: F401 - the env's own readers

    hands = env.hand_state()
    fingers = env.views["qpos"][:, env.finger_act_qpos]
    n = env.n_slots
    t = env._torch
    contacts = {"acc_pos": t(env.cstats["acc_pos"])[:, :n], "acc_w": t(env.cstats["acc_w"])[:, :n],
                "pair_force": t(env.cstats["pair_force"]), "depth": t(env.cstats["depth"])}
    return env.t, env.object_state(), hands, fingers, contacts, a, env.prev


def _compare(env, a, points):
    from fold_warp.env.reward_terms import reward_terms as torch_terms
    from fold_warp.kernels.rewards import REWARD_TERMS, reward_terms

    args = _inputs(env, a)
    want, want_info = torch_terms(env, *args, imitation_points=points)
    got, got_info = reward_terms(env, *args, imitation_points=points)
    assert set(got) == set(REWARD_TERMS) <= set(want)
    for k in REWARD_TERMS:
        torch.testing.assert_close(got[k], want[k], rtol=2e-5, atol=2e-6, msg=lambda m: f"{k}: {m}")
    for k in ("pos_err", "rot_err_deg", "joint_err_deg", "contact_reward"):
        torch.testing.assert_close(got_info[k], want_info[k], rtol=2e-5, atol=2e-4, msg=lambda m: f"{k}: {m}")
    assert torch.equal(got_info["step"], want_info["step"])
    return want


@pytest.mark.parametrize("points", ["fingertips", "keypoints"])
def test_reward_kernel_matches_the_torch_stage_on_env_states(make_env, points):
    env = make_env(nworld=6, mode="residual", field=False, random_start=True, term_pos=0.02, min_episode=5)
    g = torch.Generator().manual_seed(3)
    seen_contact = seen_reset = False
    for k in range(8):
        a = torch.rand((6, env.action_dim), generator=g) * 2 - 1
        _, _, done, _ = env.step(a)
        want = _compare(env, a, points)
        seen_contact |= bool((want["contact"] < 1).any())
        seen_reset |= bool(done.any())
    assert seen_contact and seen_reset


def test_reward_kernel_matches_the_torch_stage_on_random_inputs(make_env):
    """Random contact statistics and demo contacts (robot only, demo only, both, neither on each part),
    forces above the 500 N threshold, negative and positive depths, unnormalised-free random poses."""
    from fold_warp.env.state import HandState, ObjectState

    env = make_env(nworld=16, mode="residual", field=False)
    W, rng = 16, np.random.default_rng(0)
    r = lambda *s: torch.as_tensor(rng.normal(size=s), dtype=torch.float32)  # noqa: E731

    def unit(x):
        return x / x.norm(dim=-1, keepdim=True)

    S = env.n_slots
    acc_w = torch.as_tensor(rng.choice([0.0, 1e-7, 0.5, 3.0], size=(W, S, 2)), dtype=torch.float32)
    contacts = {"acc_pos": r(W, S, 2, 3) * acc_w[..., None], "acc_w": acc_w,
                "pair_force": torch.as_tensor(rng.uniform(0, 900, (W, 2, 2)), dtype=torch.float32),
                "depth": r(W, 2) * 0.003}
    t = torch.as_tensor(rng.integers(0, env.T + 3, W), dtype=torch.int32)  # past the end: clamped
    obj = ObjectState(r(W, 3), unit(r(W, 4)), r(W, 3), r(W, 3), r(W), r(W))
    F = env.r_tips.shape[2]
    hands = HandState(r(W, 2, 21, 3) * 0.1, r(W, 2, F, 3) * 0.1, r(W, 2, 3) * 0.1, unit(r(W, 2, 4)))
    prev = {"tips": hands.tips + r(W, 2, F, 3) * 0.01, "wpos": hands.wpos + r(W, 2, 3) * 0.01,
            "wquat": unit(hands.wquat + r(W, 2, 4) * 0.05)}
    fingers = r(W, env.r_finger_ctrl.shape[1]) * 0.3
    a = r(W, env.action_dim)
    saved = env.r_contacts
    try:  # demo contacts on random parts (-1: none) at every step
        rc = saved.clone()
        rc[..., 3] = torch.as_tensor(rng.integers(-1, 2, rc.shape[:2]), dtype=torch.float32)
        env.r_contacts = rc
        from fold_warp.env.reward_terms import reward_terms as torch_terms
        from fold_warp.kernels.rewards import REWARD_TERMS, reward_terms

        for points in ("fingertips", "keypoints"):
            want, _ = torch_terms(env, t, obj, hands, fingers, contacts, a, prev, points)
            got, _ = reward_terms(env, t, obj, hands, fingers, contacts, a, prev, points)
            for k in REWARD_TERMS:
                torch.testing.assert_close(got[k], want[k], rtol=2e-5, atol=2e-6, msg=lambda m: f"{k}: {m}")
        c = want["contact"]
        assert (c > 0).all() and (c < 1).all() and want["high_force"].max() > 0 and want["penetration"].max() > 0
    finally:
        env.r_contacts = saved


def _twin_steps(envs, steps, gen_device, tol):
    g = torch.Generator(device=gen_device).manual_seed(5)
    done_any = False
    for _ in range(steps):
        a = torch.rand((envs[0].nworld, envs[0].action_dim), generator=g, device=gen_device) * 2 - 1
        (o1, r1, d1, i1), (o2, r2, d2, i2) = (e.step(a) for e in envs)
        torch.testing.assert_close(r1, r2, rtol=tol, atol=tol)
        torch.testing.assert_close(o1, o2, rtol=tol, atol=tol)
        assert torch.equal(d1, d2)
        done_any |= bool(d1.any())
    return done_any


def test_env_with_fused_rewards_steps_as_the_torch_stage(make_env):
    """`EnvConfig.fused_rewards`: the env's rewards, observations and terminations over steps with resets
    are those of the torch reward stage."""
    envs = [make_env(nworld=6, mode="residual", field=False, random_start=True, term_pos=0.02, min_episode=5,
                     fused_rewards=f) for f in (True, False)]
    assert _twin_steps(envs, 10, "cpu", 1e-5)


@pytest.mark.gpu
def test_fused_rewards_on_cuda_captured_match_the_torch_stage(env_setup):
    """On CUDA, the reward kernel on env states equals the torch stage, and an env with fused rewards,
    its step captured, steps as the eager torch one does (the rewards; the observations and done flags
    of contact-rich steps may part with MuJoCo-Warp's atomics, as two eager runs do)."""
    from fold_warp.env import EnvConfig, FoldEnv

    scene, clip, ref = env_setup
    mk = lambda **kw: FoldEnv(scene, clip, ref, 64, "cuda", EnvConfig(mode="residual", field=False,  # noqa: E731
                                                                     random_start=True, term_pos=0.02, **kw))
    env = mk(cuda_graph=False)
    g = torch.Generator(device="cuda").manual_seed(3)
    for _ in range(6):
        a = torch.rand((64, env.action_dim), generator=g, device="cuda") * 2 - 1
        env.step(a)
        for points in ("fingertips", "keypoints"):
            _compare(env, a, points)
    fused, eager = mk(fused_rewards=True), mk(cuda_graph=False)
    g = torch.Generator(device="cuda").manual_seed(4)
    for k in range(4):  # the first steps, before contact dynamics amplify the atomics' order
        a = torch.rand((64, env.action_dim), generator=g, device="cuda") * 2 - 1
        (_, r1, _, _), (_, r2, _, _) = fused.step(a), eager.step(a)
        torch.testing.assert_close(r1, r2, rtol=1e-4, atol=1e-4)
    assert fused.step_mode.startswith("captured (")


def test_the_kernel_replaces_the_torch_stages_ops(make_env):
    """What the fusion is for: the torch stage dispatches hundreds of ops a step (each a kernel launch
    on a GPU), the kernel's launcher a few (casts, its outputs and their views)."""
    from torch.utils._python_dispatch import TorchDispatchMode

    from fold_warp.env.reward_terms import reward_terms as torch_terms
    from fold_warp.kernels.rewards import reward_terms

    class Count(TorchDispatchMode):
        n = 0

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            Count.n += 1
            return func(*args, **(kwargs or {}))

    env = make_env(nworld=4, mode="residual", field=False)
    a = torch.zeros((4, env.action_dim))
    env.step(a)
    args = _inputs(env, a)
    n = {}
    for name, fn in (("torch", torch_terms), ("kernel", reward_terms)):
        Count.n = 0
        with Count():
            fn(env, *args)
        n[name] = Count.n
    assert n["torch"] > 300 and n["kernel"] * 10 < n["torch"], n
