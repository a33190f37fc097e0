"""The control step as one CUDA graph: FoldEnv's stages (torch ops and Warp launches on the env's one
stream, the simulator's physics and the force field issued inline) captured once with
``torch.cuda.graph`` around ``wp.capture_begin(external=True)``, then replayed every step.

What a captured step needs from the code it records, and FoldEnv's step keeps:
- no host synchronisation (masked resets, solve_ex, no ``.item()`` / ``bool(tensor)``);
- state updated in place (``copy_``, ``masked_fill_``): a tensor rebound during the capture is not
  the one the replay reads next time;
- values that change between replays in device tensors (the VOC's gain bounds, the draw counter),
  not Python numbers baked into the graph;
- no Warp graph launched inside it (the simulator and the field check ``is_capturing`` and issue
  their launches inline).

The first step after construction or `invalidate` runs eagerly (it creates the lazily built state
and loads every kernel); the next one is captured and replayed. Outputs are copied out of the graph's
static buffers (a caller may keep them across steps). A capture records and runs nothing, so one that
fails leaves the state as it was: that step and the rest of the run are eager, with a warning naming
the error (`failed`).
"""

from __future__ import annotations

import logging

log = logging.getLogger(__name__)


def clone_outputs(x):
    """A copy of every tensor in `x` (a tensor, or tuples, lists and dicts of them): what a replay
    hands out must not be the graph's static buffers, which the next replay overwrites. (The step's
    (obs, reward, done, info) tuple was returned as it was: the rollout stored each step's observation
    after the next replay had overwritten it with the next one, so every captured run of the H100 of
    2026-12-23 trained on observations one step late: KL 11.6 with the actor frozen.)"""
    import torch

    if isinstance(x, torch.Tensor):
        return x.clone()
    if isinstance(x, dict):
        return {k: clone_outputs(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return type(x)(clone_outputs(v) for v in x)
    return x


class StepGraph:
    def __init__(self, env):
        self.env = env
        self.graph = None
        self.key = None
        self.warm = False
        self.failed = None  # the capture's error, after which the step stays eager
        self.replays = 0
        self._in = self._out = None

    def status(self) -> str:
        """How the step ran: ``captured`` (with the replay count), ``eager: <why>`` after a failed capture,
        or ``not captured yet``."""
        if self.failed is not None:
            return f"eager: {self.failed}"
        return f"captured ({self.replays} replays)" if self.replays else "not captured yet"

    def invalidate(self) -> None:
        """Drop the graph (a buffer it reads was replaced): the next step runs eagerly, the one after
        is captured again."""
        self.graph, self.key, self.warm = None, None, False

    def _key(self):
        e = self.env
        return (id(e.latent_fn), e.sim._current_key(), e.nworld)

    def __call__(self, a):
        e = self.env
        if self.failed is not None:
            return e._step(a)
        key = self._key()
        if self.graph is not None and key == self.key:
            self._in.copy_(a)
            self._replay()
            self.replays += 1
            return clone_outputs(self._out)
        if not self.warm or key != self.key:  # warm-up: a real, eager step
            self.graph, self.key, self.warm = None, key, True
            return e._step(a)
        try:
            self._capture(a)
        except Exception as err:  # noqa: BLE001 - any capture failure: eager from here on, said once
            # a capture records and runs nothing, so the state is as it was: run this step eagerly
            self.failed, self.graph = f"{type(err).__name__}: {err}", None
            log.warning("the control step could not be captured as a CUDA graph (%s); running it eagerly",
                        self.failed)
            return e._step(a)
        self._replay()
        self.replays += 1
        return clone_outputs(self._out)

    def _replay(self) -> None:
        self.graph.replay()

    def _capture(self, a) -> None:
        import torch
        import warp as wp

        from fold_warp.sim.batch import warp_stream

        e = self.env
        self._in = a.clone()
        g = torch.cuda.CUDAGraph()
        ws = warp_stream(e.stream)
        torch.cuda.synchronize(e.tdev)
        with wp.ScopedStream(ws), torch.cuda.graph(g, stream=e.stream, capture_error_mode="thread_local"):
            wp.capture_begin(stream=ws, force_module_load=False, external=True)
            try:
                self._out = e._step(self._in)
            finally:
                wp.capture_end(stream=ws)
        self.graph = g


class SectionGraphs(StepGraph):
    """The control step captured as one CUDA graph per profiling section (the names FoldEnv's step
    closes, ``fold_env._Sections``), all in one memory pool, replayed in the step's order: the work of
    the whole step's graph, each section timed on the device with CUDA events between replays
    (``ms``: the sums per section, ``replays`` steps). Put in place of the env's `graph` (``profile
    train``'s ``captured_ms_per_control_step``): where a captured step's time goes, without the host
    launches and synchronisations the eager sections' times are mostly made of. A section closed
    twice in a step (the observations) sums its parts. CUDA only."""

    def __init__(self, env):
        if env.stream is None:
            raise RuntimeError("SectionGraphs: the environment runs on the CPU (nothing to capture)")
        super().__init__(env)
        self.ms = {}
        self._g = None

    def _begin(self) -> None:
        import torch
        import warp as wp

        self._g = torch.cuda.CUDAGraph()
        self._g.capture_begin(pool=self._pool, capture_error_mode="thread_local")
        wp.capture_begin(stream=self._ws, force_module_load=False, external=True)

    def _close(self, name: str) -> None:
        import warp as wp

        self._tick += 1  # no segment is empty (the one after the last section would be): one ~2 us kernel each
        wp.capture_end(stream=self._ws)
        self._g.capture_end()
        self.graph.append((name, self._g))
        self._g = None

    def _boundary(self, name: str) -> None:
        self._close(name)
        self._begin()

    def _capture(self, a) -> None:
        import torch
        import warp as wp

        from fold_warp.sim.batch import warp_stream

        e = self.env
        self._in = a.clone()
        self._pool = torch.cuda.graph_pool_handle()
        self._ws = warp_stream(e.stream)
        self._tick = torch.zeros((), dtype=torch.int64, device=e.tdev)
        self.graph = []
        torch.cuda.synchronize(e.tdev)
        with wp.ScopedStream(self._ws), torch.cuda.stream(e.stream):
            self._begin()
            e.section_hook = self._boundary
            try:
                self._out = e._step(self._in)
            finally:
                e.section_hook = None
                if self._g is not None:
                    self._close("(after the last section)")

    def _replay(self) -> None:
        import torch

        e = self.env
        ev = [torch.cuda.Event(enable_timing=True) for _ in range(len(self.graph) + 1)]
        with torch.cuda.stream(e.stream):
            ev[0].record()
            for i, (_, g) in enumerate(self.graph):
                g.replay()
                ev[i + 1].record()
        e.stream.synchronize()
        for i, (name, _) in enumerate(self.graph):
            self.ms[name] = self.ms.get(name, 0.0) + ev[i].elapsed_time(ev[i + 1])
