"""The frozen field encoder's inference per control step (the residual's latent) at the training batch
sizes, in each precision, in one process:

    python benchmarks/bench_encoder.py --nworld 1024,4096 --anchors 256 --device cuda --out E.json
    python benchmarks/bench_encoder.py --quick            # CPU smoke run (small batches, a few repeats)

Per world count, on the same random fields (positions, normals, forces on ~30 % active anchors, the
anchor sampler's two contiguous parts):
- ``fp32``: float32 matmuls (the baseline; TF32 off);
- ``tf32``: TF32 matmuls (what training uses with ``tf32: true``);
- ``bf16``: bfloat16 autocast (``encoder_bf16: true``);
each as ms per call (eager, and replayed as a CUDA graph on GPU, which is how it runs inside the
captured control step), its speed-up over ``fp32`` and its latent's deviation from ``fp32``
(the largest and the median |dz| relative to the latent's RMS).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import torch


def _fields(W: int, N: int, device, seed: int = 0):
    g = torch.Generator(device="cpu").manual_seed(seed)
    pos = torch.randn(W, N, 3, generator=g) * 0.05
    nrm = torch.nn.functional.normalize(torch.randn(W, N, 3, generator=g), dim=-1)
    active = torch.rand(W, N, generator=g) < 0.3
    force = torch.randn(W, N, 3, generator=g) * 5.0 * active[..., None]
    part = (torch.arange(N) >= N // 2).long()
    return [x.to(device) for x in (pos, nrm, force, active, part)]


def _time(fn, repeats: int, cuda: bool) -> float:
    """ms per call (after two warm-up calls)."""
    for _ in range(2):
        fn()
    if cuda:
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    if cuda:
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / repeats * 1e3


def _variant(model, inputs, precision: str, repeats: int, cuda: bool) -> tuple[dict, torch.Tensor]:
    torch.backends.cuda.matmul.allow_tf32 = precision == "tf32"

    def call():
        with torch.no_grad(), torch.autocast("cuda", torch.bfloat16, enabled=precision == "bf16" and cuda):
            return model(*inputs).float()

    z = call()
    res = {"ms_eager": _time(call, repeats, cuda)}
    if cuda:
        s = torch.cuda.Stream()
        s.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(s):
            call()
        torch.cuda.current_stream().wait_stream(s)
        g = torch.cuda.CUDAGraph()
        with torch.cuda.graph(g):
            out = call()
        res["ms_graph"] = _time(g.replay, repeats, cuda)
        z = out.clone()
    return res, z


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nworld", default="1024,4096")
    ap.add_argument("--anchors", type=int, default=256)
    ap.add_argument("--device", default=None)
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--quick", action="store_true", help="CPU smoke run: --device cpu --nworld 16,64 --repeats 3")
    ap.add_argument("--out", default="bench_encoder.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.device, args.nworld, args.repeats = args.device or "cpu", "16,64", min(args.repeats, 3)
    from fold_warp.field.encoder import FieldEncoder

    device = torch.device(args.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    cuda = device.type == "cuda"
    torch.manual_seed(0)
    model = FieldEncoder().to(device).eval()
    precisions = ("fp32", "tf32", "bf16") if cuda else ("fp32",)
    rows = []
    for W in [int(x) for x in args.nworld.split(",")]:
        inputs = _fields(W, args.anchors, device)
        row, ref = {"nworld": W, "anchors": args.anchors}, None
        for prec in precisions:
            res, z = _variant(model, inputs, prec, args.repeats, cuda)
            if ref is None:
                ref = z
            else:
                dz = (z - ref).abs() / ref.pow(2).mean().sqrt().clamp_min(1e-12)
                res["latent_dev_rel_max"] = float(dz.max())
                res["latent_dev_rel_median"] = float(dz.median())
                for k in ("ms_eager", "ms_graph"):
                    if k in res:
                        res["speedup_" + k[3:]] = row["fp32"][k] / res[k]
            row[prec] = res
        rows.append(row)
        print(json.dumps(row), flush=True)
    torch.backends.cuda.matmul.allow_tf32 = False
    out = {"device": str(device), "device_name": torch.cuda.get_device_name(device) if cuda else platform.processor()
           or platform.machine(), "torch": torch.__version__, "rows": rows}
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {args.out}")
    return out


if __name__ == "__main__":
    main()
