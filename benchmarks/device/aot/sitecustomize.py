"""Kernel-cache warmer, loaded through PYTHONPATH by benchmarks/device/warm_cache.sh.

Run a workload on the CPU with this on the path: every Warp module the workload loaded is compiled
ahead of time for one CUDA architecture (FOLD_AOT_ARCH, default 90: H100/H200) into Warp's kernel
cache, for the default block size and for every block size the workload launched tiled kernels with.
A GPU machine that gets this cache loads those modules instead of compiling them (Warp keys the cache
on each module's content hash, so a module that differs there is compiled as usual)."""
import os
import sys

try:
    import warp as wp
    from warp._src import context as _ctx
except Exception:  # noqa: BLE001 - no warp: nothing to warm
    wp = None

_arch = int(os.environ.get("FOLD_AOT_ARCH", "90"))
if wp is not None and _arch:
    _tiled: dict = {}
    _orig = wp.launch_tiled

    def _launch_tiled(kernel, *args, **kw):
        """Record the block size this tiled launch gets on CUDA (None or <= 0: Warp's 256), then launch
        exactly as asked."""
        bd = kw.get("block_dim")
        if isinstance(bd, int) or bd is None:
            _tiled.setdefault(kernel.module.name, set()).add(bd if bd and bd > 0 else 256)
        return _orig(kernel, *args, **kw)

    wp.launch_tiled = _launch_tiled

    def _warm():
        import time
        from concurrent.futures import ThreadPoolExecutor
        t0, jobs = time.time(), []
        for name, mod in list(_ctx.user_modules.items()):
            if not mod.execs:
                continue
            dims = {mod.options["block_dim"]} | _tiled.get(name, set())
            jobs += [(mod, bd) for bd in sorted(dims)]

        def one(job):
            mod, bd = job
            try:
                return mod._compile(None, None, output_arch=_arch, options=mod.resolve_options(wp.config, block_dim=bd))
            except Exception as e:  # noqa: BLE001 - a module that cannot be built ahead is built on the GPU
                print(f"[aot] {mod.name} block_dim={bd}: {type(e).__name__}: {e}"[:300], file=sys.stderr)
                return None

        if not jobs:
            return
        with ThreadPoolExecutor(int(os.environ.get("FOLD_AOT_THREADS", "2"))) as ex:
            done = sum(bool(r) for r in ex.map(one, jobs))
        print(f"[aot] sm{_arch}: {done} new of {len(jobs)} module variants in {time.time() - t0:.0f} s", file=sys.stderr)

    import threading
    threading._register_atexit(_warm)  # before the interpreter stops taking new threads
