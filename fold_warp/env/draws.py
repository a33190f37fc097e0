"""Per-world random draws without host synchronisation and without a generator object: a counter-based
hash (splitmix64) of (seed, draw counter, stream, global world index), computed with integer tensor ops
on the environment's device.

Why not a ``torch.Generator``: the control step is captured as one CUDA graph (``env/step_graph.py``),
and a graph replays the random offsets it was captured with unless each generator is registered with
it; a counter that lives in a device tensor and is incremented by the step itself replays correctly by
construction, gives the same numbers on the CPU and on a GPU, draws for the global batch of a
distributed run by indexing (each process computes only its own worlds: no global draw and slice), and
is saved and restored as one integer (exact resumes).
"""

from __future__ import annotations

_GOLDEN = 0x9E3779B97F4A7C15
_M1 = 0xBF58476D1CE4E5B9
_M2 = 0x94D049BB133111EB
_STREAM = 0x632BE59BD9B4E019


def _s64(c: int) -> int:
    """An unsigned 64-bit constant as the signed int64 it wraps to."""
    return c - (1 << 64) if c >= 1 << 63 else c


def _shr(x, k: int):
    """Logical right shift of int64 `x` (torch's >> is arithmetic on negative values)."""
    return (x >> k) & ((1 << (64 - k)) - 1)


def mix64(x):
    """splitmix64's finaliser on an int64 tensor (wrapping arithmetic)."""
    x = x + _s64(_GOLDEN)
    x = (x ^ _shr(x, 30)) * _s64(_M1)
    x = (x ^ _shr(x, 27)) * _s64(_M2)
    return x ^ _shr(x, 31)


class WorldDraws:
    """Draws for worlds ``offset .. offset + nworld`` of a global batch. Each call to `uniform` or
    `integers` consumes one counter value (the counter is a device tensor, advanced in place);
    `stream` separates draws made at the same counter (start frames, VOC gains)."""

    def __init__(self, seed: int, nworld: int, device, offset: int = 0):
        import torch

        self.seed = int(seed)
        self.counter = torch.zeros((), dtype=torch.int64, device=device)
        self.world = torch.arange(int(offset), int(offset) + int(nworld), dtype=torch.int64, device=device)
        self._seed_hash = _s64(int(mix64(torch.tensor(self.seed, dtype=torch.int64))) & ((1 << 64) - 1))

    def _bits(self, stream: int):
        """(W,) int64 hashes of this counter value and `stream`; advances the counter."""
        h = mix64(mix64(self.counter + self._seed_hash) + _s64((int(stream) * _STREAM) & ((1 << 64) - 1)) + self.world)
        self.counter += 1
        return h

    def uniform(self, stream: int = 0):
        """(W,) float32 in [0, 1): the hash's top 24 bits (exact in float32)."""
        import torch

        return _shr(self._bits(stream), 40).to(torch.float32) * (1.0 / (1 << 24))

    def integers(self, high: int, stream: int = 0):
        """(W,) int64 in [0, high)."""
        if int(high) < 1:
            raise ValueError(f"WorldDraws.integers: high must be >= 1, not {high}")
        return _shr(self._bits(stream), 11) % int(high)

    def state_dict(self) -> dict:
        return {"seed": self.seed, "counter": int(self.counter)}

    def load_state_dict(self, s: dict) -> None:
        self.counter.fill_(int(s["counter"]))
