"""The capturable control step (issue 26): counter-based draws, masked resets without host
synchronisation, state updated in place; on CUDA (pytest -m gpu) the captured step against the eager one
and the eager step under torch's sync detector."""

import traceback

import numpy as np
import pytest
import torch
from torch.overrides import TorchFunctionMode
from torch.utils._python_dispatch import TorchDispatchMode

from fold_warp.env.draws import WorldDraws, mix64

MASK64 = (1 << 64) - 1


def _splitmix_ref(x: int) -> int:
    """splitmix64's finaliser on Python integers (the reference)."""
    z = (x + 0x9E3779B97F4A7C15) & MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
    return z ^ (z >> 31)


def test_mix64_is_splitmix64_on_random_inputs():
    rng = np.random.default_rng(0)
    xs = [int(v) for v in rng.integers(0, 2**63, 200, dtype=np.int64)] + [0, 1, 2**63 - 1]
    xs += [-(2**63), -1, -12345]  # the sign bit set: the unsigned value wraps
    got = mix64(torch.tensor(xs, dtype=torch.int64)).tolist()
    want = [_splitmix_ref(x & MASK64) for x in xs]
    assert [g & MASK64 for g in got] == want


def test_draws_are_the_global_batch_sliced_uniform_and_resumable():
    full = WorldDraws(7, 12, "cpu")
    a, b = WorldDraws(7, 5, "cpu"), WorldDraws(7, 7, "cpu", offset=5)
    for stream in (0, 1, 0):
        u = full.uniform(stream)
        assert torch.equal(torch.cat([a.uniform(stream), b.uniform(stream)]), u)  # ranks see their slice
    big = WorldDraws(1, 200_000, "cpu")
    u = big.uniform()
    assert 0.0 <= float(u.min()) and float(u.max()) < 1.0
    assert abs(float(u.mean()) - 0.5) < 0.005 and abs(float(u.var()) - 1 / 12) < 0.002
    n = big.integers(3)
    assert set(n.tolist()) == {0, 1, 2} and abs(float((n == 2).float().mean()) - 1 / 3) < 0.01
    s1, s2 = big.uniform(0), big.uniform(1)
    assert not torch.equal(s1, s2)  # streams differ at neighbouring counters
    st = big.state_dict()
    nxt = big.uniform()
    again = WorldDraws(1, 200_000, "cpu")
    again.load_state_dict(st)
    assert torch.equal(again.uniform(), nxt)
    assert not torch.equal(WorldDraws(2, 100, "cpu").uniform(), WorldDraws(1, 100, "cpu").uniform())  # the seed
    with pytest.raises(ValueError, match="high"):
        big.integers(0)


def test_masked_reset_touches_only_the_masked_worlds(make_env):
    env = make_env(nworld=6, mode="baseline", field=False, random_start=True)
    a = torch.zeros(6, env.action_dim)
    for _ in range(4):
        env.step(a)
    keep = {k: getattr(env, k).clone() for k in ("t", "ep_start", "kp_gain", "ep_return")}
    q, v = env.views["qpos"].clone(), env.views["qvel"].clone()
    prev = {k: x.clone() for k, x in env.prev.items()}
    mask = torch.tensor([True, False, False, True, False, True])
    env.reset(mask)
    t0 = env.t.long()
    for w in range(6):
        if mask[w]:
            assert env.ep_start[w] == env.t[w] and float(env.ep_return[w]) == 0.0
            assert 0 <= int(t0[w]) < max(1, env.T - env.config.min_episode)
            np.testing.assert_array_equal(env.views["qpos"][w].numpy(), env.r_qpos[t0[w]].numpy())
        else:
            for k, x in keep.items():
                assert torch.equal(getattr(env, k)[w], x[w]), k
            assert torch.equal(env.views["qpos"][w], q[w]) and torch.equal(env.views["qvel"][w], v[w])
            for k, x in prev.items():
                assert torch.equal(env.prev[k][w], x[w]), k
    h = env.hand_state()  # the reset worlds' motion history starts from their new state
    for w in np.flatnonzero(mask.numpy()):
        assert torch.equal(env.prev["tips"][w], h.tips[w])


def test_gain_bounds_follow_the_curriculum_without_a_rebuild(make_env):
    env = make_env(nworld=4, mode="baseline", field=False)
    kp_hi = env.voc.kp_hi
    assert float(env.gain_bounds[1]) == pytest.approx(kp_hi)
    assert float(env.kp_gain.max()) <= kp_hi + 1e-6
    env.voc._set_zero(0, "zero")  # the curriculum reaches zero: the next reset draws zero gains
    env.reset(torch.tensor([True, False, True, False]))
    assert float(env.gain_bounds[1]) == 0.0
    assert env.kp_gain[[0, 2]].abs().max() == 0 and env.kp_gain[[1, 3]].min() > 0
    env.apply_voc_gains()
    assert env.kp_gain.abs().max() == 0


def test_state_dict_round_trip_keeps_the_draws(make_env):
    env = make_env(nworld=4, mode="baseline", field=False, random_start=True)
    a = torch.zeros(4, env.action_dim)
    env.step(a)
    s = env.state_dict()
    env.reset()
    t_after = env.t.clone()
    other = make_env(nworld=4, mode="baseline", field=False, random_start=True)
    other.load_state_dict(s)
    other.reset()
    assert torch.equal(other.t, t_after)
    s.pop("draws")
    with pytest.raises(Exception, match="draws"):
        other.load_state_dict(s)


def test_replay_outputs_are_copies_of_every_tensor_the_step_returns(make_env):
    """What a replay returns (`clone_outputs` of the step's outputs) shares no storage with the graph's static
    buffers: the (obs, reward, done, info) tuple itself was handed out, and the rollout stored each
    observation after the next replay had overwritten it."""
    from fold_warp.env.step_graph import clone_outputs

    env = make_env(nworld=4, mode="residual", field=False)
    out = env._step(torch.zeros(4, env.action_dim))
    copy = clone_outputs(out)

    def leaves(x):
        if isinstance(x, torch.Tensor):
            return [x]
        if isinstance(x, dict):
            return [t for v in x.values() for t in leaves(v)]
        if isinstance(x, (tuple, list)):
            return [t for v in x for t in leaves(v)]
        return []

    a, b = leaves(out), leaves(copy)
    assert type(copy) is type(out) and len(a) == len(b) >= 4
    for x, y in zip(a, b):
        assert torch.equal(x, y) and (x.numel() == 0 or x.data_ptr() != y.data_ptr())


def test_step_graph_status_says_how_the_step_ran():
    from fold_warp.env.step_graph import StepGraph

    g = StepGraph(env=None)
    assert g.status() == "not captured yet"
    g.replays = 3
    assert g.status() == "captured (3 replays)"
    g.failed = "RuntimeError: no"
    assert g.status() == "eager: RuntimeError: no"


def _flagged_at(fallback: bool):
    """Where a spy's flagged op came from: the last library frame (else, with `fallback`, the op's
    caller), or None inside a zero-copy view of a Warp array (`wp.to_torch`) or without either."""
    stack = traceback.extract_stack()[:-2]  # without this helper and the spy's hook
    if any("to_torch" in (f.line or "") for f in stack[-7:]):
        return None
    mine = [f for f in stack if "fold_warp" in f.filename]
    return mine[-1] if mine else (stack[-1] if fallback else None)


class _HostDataSpy(TorchDispatchMode):
    """A torch dispatch mode that records the ops by which host data enters a step: a tensor made from
    Python values (`torch.tensor`, a list), a copy to another device, a value read back (`.item()`).
    On CUDA the first two are host-to-device copies that a graph capture refuses ("Cannot copy between
    CPU and CUDA tensors during CUDA graph capture", the H200 run of 2026-12-23) and the eager step
    waits on; the last, like a boolean mask's `nonzero`, synchronises. Zero-copy views of Warp arrays
    (`wp.to_torch`) are not counted."""

    def __init__(self):
        super().__init__()
        self.hits = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name, kw = str(func), kwargs or {}
        bad = ("lift_fresh" in name or "_local_scalar_dense" in name or "nonzero" in name
               or ("_to_copy" in name and "device" in kw))
        f = _flagged_at(fallback=True) if bad else None
        if f is not None:
            self.hits.append(f"{name} at {f.filename}:{f.lineno}: {f.line}")
        return func(*args, **kw)


_FACTORIES = {torch.eye, torch.zeros, torch.ones, torch.empty, torch.full, torch.arange, torch.linspace,
              torch.rand, torch.randn, torch.randint, torch.tensor, torch.as_tensor, torch.from_numpy}
_READS = {torch.Tensor.cpu, torch.Tensor.numpy, torch.Tensor.tolist, torch.Tensor.item}


class _HostTensorSpy(TorchFunctionMode):
    """What `_HostDataSpy` cannot see on the CPU, where a host tensor *is* a device tensor: a factory
    call without a `device` (`torch.eye(3)` is a host tensor on a CUDA run, and its `.to(pos)` a copy
    that on the CPU dispatches nothing), a tensor from a numpy array, and a `.cpu()` / `.numpy()` /
    `.tolist()` / `.item()` read (no-ops on the CPU; on CUDA a copy a capture refuses, the H100 run of
    2026-12-23's "Cannot copy between CPU and CUDA tensors" from the field encoder's cache)."""

    def __init__(self):
        super().__init__()
        self.hits = []

    def __torch_function__(self, func, types, args=(), kwargs=None):
        kw = kwargs or {}
        bad = func in _READS or (func in _FACTORIES and kw.get("device") is None
                                 and not (func is torch.as_tensor and args and isinstance(args[0], torch.Tensor)))
        f = _flagged_at(fallback=False) if bad else None
        if f is not None:
            self.hits.append(f"{getattr(func, '__name__', func)} at {f.filename}:{f.lineno}: {f.line}")
        return func(*args, **kw)


@pytest.mark.parametrize("mode,extra", [("residual", {}), ("baseline", {}), ("imitator", {}),
                                        ("residual", {"random_start": True, "field": True}),
                                        ("residual", {"random_start": True, "field": True, "hands_away": True}),
                                        ("baseline", {"rewards": "chord", "finger_action": "residual", "field": False})],
                         ids=["residual", "baseline", "imitator", "residual-random-field", "residual-hands-away", "chord"])
def test_the_step_takes_no_host_data_and_reads_nothing_back(make_env, mode, extra):
    """What a captured CUDA step requires, checked on the CPU: no tensor from Python values, no copy
    across devices, no value read back, in any stage of the step (with resets and the field's latent),
    in every configuration the GPU capture tests use, CHORD's rewards included; and a second env
    sharing the same encoder (as the training's probe env does) steps in between."""
    from fold_warp.field.encoder import FieldEncoder, field_latent_fn

    env = make_env(nworld=8, mode=mode, term_pos=0.01, min_episode=30, **extra)
    other = make_env(nworld=1, mode=mode, term_pos=0.01, min_episode=30, **extra)
    env.latent_fn = other.latent_fn = field_latent_fn(FieldEncoder())
    a = torch.rand((8, env.action_dim), generator=torch.Generator().manual_seed(0)) * 2 - 1
    for _ in range(2):  # the first steps build the lazily created state
        env.step(a)
        other.step(a[:1])
    env.t[:4] = env.T - 3  # half the worlds reach the clip's end inside the spied steps
    spy, tspy = _HostDataSpy(), _HostTensorSpy()
    dones = []
    with spy, tspy:
        for _ in range(6):
            dones.append(env._step(a)[2])
    assert int(torch.stack(dones).sum()) > 0  # resets ran inside the spied steps
    hits = spy.hits + tspy.hits
    assert hits == [], "\n".join(sorted(set(hits)))


def test_the_section_hook_sees_every_section_in_order_and_changes_nothing(make_env):
    """``SectionGraphs`` cuts its captures where the step closes a section (``env.section_hook``): the
    hook is called with each name in the step's order, the field's and the encoder's included, the
    eager profile's synchronisations are skipped, and the step's outputs are those of a twin without it."""
    from fold_warp.field.encoder import FieldEncoder, field_latent_fn

    envs = [make_env(nworld=4, mode="residual", random_start=True) for _ in range(2)]
    torch.manual_seed(0)
    enc = field_latent_fn(FieldEncoder(latent_dim=envs[0].config.latent_dim))
    for e in envs:
        e.latent_fn = enc
    names = []
    envs[0].section_hook = names.append
    envs[0].profile = {}  # the hook takes precedence: nothing is timed
    a = torch.rand((4, envs[0].action_dim), generator=torch.Generator().manual_seed(1)) * 2 - 1
    outs = [e._step(a) for e in envs]
    assert names == ["actions", "assistance", "physics", "contacts", "rewards", "observations", "terminations",
                     "resets", "field", "encoder", "observations"]
    assert envs[0].profile == {}
    for x, y in zip(outs[0][:3], outs[1][:3]):
        assert torch.equal(x, y)


def test_section_graphs_need_a_cuda_env(make_env):
    from fold_warp.env.step_graph import SectionGraphs

    with pytest.raises(RuntimeError, match="CPU"):
        SectionGraphs(make_env(nworld=2, mode="residual"))


# ------------------------------------------------------------------ CUDA
def _cuda_envs(env_setup, device="cuda", nworld=64, **kw):
    """The captured env and two eager twins (the second measures how far two eager runs drift apart:
    MuJoCo-Warp's contact order comes from atomics, so GPU runs of contact-rich steps need not be
    bit-identical, and contact dynamics amplify the difference)."""
    from fold_warp.env import EnvConfig, FoldEnv

    scene, clip, ref = env_setup
    mk = lambda graph: FoldEnv(scene, clip, ref, nworld, device, EnvConfig(cuda_graph=graph, **kw))  # noqa: E731
    return mk(True), mk(False), mk(False)


def _world_dev(a, b):
    """Per-world largest absolute difference of (W, ...) tensors -> (W,)."""
    return (a - b).abs().reshape(a.shape[0], -1).amax(1)


def _compare_captured_with_eager(envs, steps: int = 40, decay_at: int = 15, latent: bool = True, tol: float = 2e-4,
                                 early: int = 5):
    """Steps the three envs with the same random actions (a VOC decay at `decay_at`), world by world
    (the worlds are independent simulations). A world *parts* for a pair of runs at the first step where
    their observations or rewards differ by more than `tol`, or their done flags differ: MuJoCo-Warp's
    contact sums come from atomics, so two eager GPU runs part too, and contact dynamics amplify the
    difference (the H100 of 2026-12-23: the two eager runs of the imitator's contact-rich step differ
    above 1e-5 from the first step; a whole-batch maximum cannot tell a correct capture from a wrong
    one). The captured run must not part from the eager one in more worlds than the second eager run
    does (2x + 2: a world near a termination threshold may flip either way). Every output a step
    returned must survive the next replay unchanged (a caller keeps it: the rollout stores it after the
    next step). Where the two eager runs part in every world (the H100 of 2026-12-23: all 64 worlds of
    each contact-rich configuration, 4-10 of the hands-away one), that count cannot fail a wrong capture,
    so the first `early` replays are also compared by size: the median world's observation difference
    between captured and eager may be at most 10x the eager pair's + `tol` (atomics' order gives ~1e-5
    there; a stale or wrong buffer gives O(0.1) in every world). Returns (worlds where captured and eager
    never parted, episodes ended)."""
    from fold_warp.field.encoder import FieldEncoder, field_latent_fn

    g_env, e_env, e2_env = envs
    torch.manual_seed(0)
    if latent:
        enc = field_latent_fn(FieldEncoder().to(g_env.tdev))
        for e in envs:
            e.latent_fn = enc
    dev = g_env.tdev
    gen = torch.Generator(device=dev).manual_seed(0)
    W = g_env.nworld
    parted_ge = torch.zeros(W, dtype=torch.bool, device=dev)
    parted_ee = torch.zeros_like(parted_ge)
    n_done, kept = 0, None
    for k in range(steps):
        if k == decay_at:  # a VOC decay mid-run reaches the captured resets
            for e in envs:
                e.voc.kp_lo = e.voc.kp_hi = 0.5 * e.voc.kp_hi
                e.voc.kv_lo = e.voc.kv_hi = 0.5 * e.voc.kv_hi
                e.apply_voc_gains()
        a = torch.rand((W, g_env.action_dim), generator=gen, device=dev) * 2 - 1
        out_g = g_env.step(a)
        if kept is not None:  # the previous step's outputs, after this replay
            for x, x0 in zip(kept[0], kept[1]):
                assert torch.equal(x, x0), f"step {k}: a returned output changed at the next replay"
        og, rg, dg, ig = out_g
        kept = ((og, rg, dg, ig["episode_return"]), (og.clone(), rg.clone(), dg.clone(), ig["episode_return"].clone()))
        oe, re_, de, ie = e_env.step(a)
        oe2, re2, de2, _ = e2_env.step(a)
        dev_ge, dev_ee = _world_dev(og, oe), _world_dev(oe, oe2)
        parted_ge |= (dev_ge > tol) | ((rg - re_).abs() > tol) | (dg != de)
        parted_ee |= (dev_ee > tol) | ((re_ - re2).abs() > tol) | (de != de2)
        if 1 <= k <= early:  # step 0 is the captured env's eager warm-up; 1 its capture, then replays
            m_ge, m_ee = float(dev_ge.median()), float(dev_ee.median())
            assert m_ge <= 10 * m_ee + tol, (f"step {k}: the median world's captured-vs-eager difference is {m_ge:.3g}, "
                                             f"the eager pair's {m_ee:.3g}")
        n_done += int(de.sum())
    n_ge, n_ee = int(parted_ge.sum()), int(parted_ee.sum())
    print(f"worlds parted of {W}: captured-vs-eager {n_ge}, eager-vs-eager {n_ee}; episodes ended {n_done}")
    assert n_ge <= 2 * n_ee + 2, (f"captured and eager parted in {n_ge} of {W} worlds, the two eager runs in {n_ee}")
    if dev.type == "cuda":
        assert g_env.graph.failed is None and g_env.graph.replays >= steps - 5, g_env.step_mode
        assert g_env.step_mode.startswith("captured (") and e_env.step_mode == "eager"
    return W - n_ge, n_done


def test_the_gpu_comparison_passes_on_the_cpu_where_every_run_is_the_same(env_setup):
    """The GPU tests' world-by-world comparison, on the CPU (where `cuda_graph` is ignored and the three
    runs are identical): no world parts, and the sequence has resets."""
    envs = _cuda_envs(env_setup, device="cpu", nworld=8, mode="residual", random_start=True, term_pos=0.01,
                      field=False, min_episode=5)
    together, n_done = _compare_captured_with_eager(envs, steps=12, decay_at=4)
    assert together == 8 and n_done > 0, (together, n_done)


class _OneStepLate:
    """An env whose step hands out the previous step's outputs (what the graph's static tuple did)."""

    def __init__(self, env):
        self.env, self.prev = env, None

    def __getattr__(self, name):
        return getattr(self.env, name)

    def step(self, a):
        from fold_warp.env.step_graph import clone_outputs

        now = clone_outputs(self.env.step(a))
        out, self.prev = self.prev or now, now
        return out


def test_the_gpu_comparison_fails_a_capture_that_hands_out_the_previous_steps_outputs(env_setup):
    """The comparison can fail: a 'captured' env one step late parts at once, by size and by count."""
    g, e, e2 = _cuda_envs(env_setup, device="cpu", nworld=8, mode="residual", random_start=True, term_pos=0.01,
                          field=False, min_episode=5)
    with pytest.raises(AssertionError, match="median world"):
        _compare_captured_with_eager((_OneStepLate(g), e, e2), steps=6, decay_at=4)


@pytest.mark.gpu
@pytest.mark.parametrize("mode", ["residual", "baseline", "imitator"])
def test_captured_step_matches_eager_with_resets_decays_and_the_field(env_setup, mode):
    envs = _cuda_envs(env_setup, mode=mode, random_start=True, term_pos=0.03, field=True,
                      min_episode=5 if mode == "imitator" else 30)  # the imitator's resets: clip ends
    together, n_done = _compare_captured_with_eager(envs, latent=mode != "imitator")
    assert n_done > 0  # the sequence had resets


@pytest.mark.gpu
def test_captured_step_matches_eager_without_contacts(env_setup):
    """Hands parked away from the object (no hand contact; the object still rests on its support, whose
    contacts come from atomics too: on the H100 of 2026-12-23 the two eager runs parted in a few of the
    64 worlds and the captured one in 10): the captured residual step parts from the eager one in no
    more worlds than the comparison allows, resets (tracking failures after the VOC's decay) and the
    field's latent (in the observation) included."""
    envs = _cuda_envs(env_setup, mode="residual", random_start=True, term_pos=0.01, field=True, hands_away=True,
                      min_episode=30)
    together, n_done = _compare_captured_with_eager(envs, steps=40, decay_at=5)
    assert n_done > 0


@pytest.mark.gpu
def test_eager_step_never_synchronises_with_the_host(env_setup):
    from fold_warp.env import EnvConfig, FoldEnv

    scene, clip, ref = env_setup
    env = FoldEnv(scene, clip, ref, 64, "cuda", EnvConfig(cuda_graph=False, mode="residual", term_pos=0.03))
    a = torch.zeros((64, env.action_dim), device="cuda")
    env.step(a)  # the first step builds the lazily created state
    torch.cuda.set_sync_debug_mode("error")
    try:
        for _ in range(5):
            env._step(a)
    finally:
        torch.cuda.set_sync_debug_mode("default")


@pytest.mark.gpu
def test_one_warp_stream_per_torch_stream_survives_new_envs_and_collection(env_setup):
    """Warp unregisters an external stream's handle when any wrapper of it is collected: a second
    env (or a temporary `wp.stream_from_torch`) made the env stream unknown to Warp and the next
    capture failed with "unknown stream" (H100, 2026-12-23). `warp_stream` hands out one wrapper."""
    import gc

    import warp as wp

    from fold_warp.env import EnvConfig, FoldEnv
    from fold_warp.sim.batch import warp_stream

    scene, clip, ref = env_setup
    envs = [FoldEnv(scene, clip, ref, 8, "cuda", EnvConfig(mode="residual")) for _ in range(2)]
    gc.collect()
    ws = warp_stream(envs[0].stream)
    assert ws is warp_stream(envs[1].stream) and wp.get_stream("cuda:0").cuda_stream == ws.cuda_stream
    g = torch.cuda.CUDAGraph()
    with torch.cuda.graph(g, stream=envs[0].stream):
        wp.capture_begin(stream=ws, force_module_load=False, external=True)
        wp.capture_end(stream=ws)


@pytest.mark.gpu
def test_section_graphs_replay_the_step_and_time_every_section(env_setup):
    """The step captured one graph per section (``SectionGraphs``, what ``profile train`` times) in place
    of the whole step's graph: it matches the eager step as the whole graph must (resets, a VOC decay,
    the field and its latent), and every section gets a positive device time that together come within
    reach of the whole step's replay."""
    from fold_warp.env.step_graph import SectionGraphs

    envs = _cuda_envs(env_setup, mode="residual", random_start=True, term_pos=0.03, field=True, min_episode=30)
    envs[0].graph = SectionGraphs(envs[0])
    together, n_done = _compare_captured_with_eager(envs)
    assert n_done > 0
    ms = envs[0].graph.ms
    assert set(ms) >= {"actions", "assistance", "physics", "rewards", "observations", "resets", "field", "encoder"}
    assert all(v > 0 for k, v in ms.items() if not k.startswith("("))
