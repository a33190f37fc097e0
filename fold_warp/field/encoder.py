"""PointNet-style field encoder (paper App. "Compensatory Force-Field Encoding").

Per anchor: position, normal, force (scaled), log force magnitude, activity flag and a learned
part embedding -> shared MLP; pooled by mean, max and force-magnitude-weighted mean, globally and
per object part (9 pooled vectors), concatenated and mapped to a 128-d latent. Invariant to the
anchor order. A local decoder reconstructs each anchor's force from the latent and the anchor's
geometry; an auxiliary head predicts the 7-d generalized force. Loss: SmoothL1 on forces +
beta_w SmoothL1 on the generalized force + beta_d (1 - cos) on active anchors' force directions.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from fold_warp.nets import mlp


class FieldEncoder(nn.Module):
    def __init__(self, latent_dim: int = 128, hidden: int = 128, part_dim: int = 8, force_scale: float = 10.0):
        super().__init__()
        self.part_emb = nn.Embedding(2, part_dim)
        self.point = mlp(11 + part_dim, (hidden, hidden), hidden)
        self.head = mlp(9 * hidden, (256,), latent_dim)
        self.decoder = mlp(latent_dim + 6 + part_dim, (256, 128), 3)
        self.aux = mlp(latent_dim, (128,), 7)
        self.register_buffer("force_scale", torch.tensor(float(force_scale)))
        self.latent_dim = latent_dim

    def _features(self, pos, nrm, force, active, part):
        f = force / self.force_scale
        mag = force.norm(dim=-1, keepdim=True)
        pe = self.part_emb(part).expand(pos.shape[0], -1, -1)
        x = torch.cat([pos * 10.0, nrm, f, torch.log1p(mag), active.float()[..., None], pe], -1)
        return self.point(x), mag.squeeze(-1), pe

    def forward(self, pos, nrm, force, active, part):
        """pos/nrm/force (B, N, 3), active (B, N) bool, part (N,) long -> latent (B, latent_dim)."""
        h, mag, _ = self._features(pos, nrm, force, active, part)
        pooled = []
        for sel in self._selections(part):
            pooled += self._pool(h if sel is None else sel(h), mag if sel is None else sel(mag))
        return self.head(torch.cat(pooled, -1))

    @staticmethod
    def _pool(h, w):
        """Mean, max and `w`-weighted mean (the mean where the weights sum to ~0) of the anchors `h`
        (B, n, H) of one selection; n = 0 gives 0, -1e4 and 0 (the masked form's values)."""
        if h.shape[1] == 0:
            z = h.new_zeros(h.shape[0], h.shape[2])
            return [z, torch.full_like(z, -1e4), z]
        mean = h.mean(1)
        ws = w.sum(1, keepdim=True)
        wsum = torch.bmm(w.unsqueeze(1).to(h.dtype), h).squeeze(1)
        wmean = torch.where(ws > 1e-9, wsum / ws.clamp_min(1e-9).to(h.dtype), mean)
        return [mean, h.amax(1), wmean]

    def _selections(self, part):
        """All anchors, part 0's, part 1's: as views (a part's anchors contiguous) or gathers (the
        anchor samplers draw faces at random, so usually gathers). Computed once per part tensor and
        cached for the life of the encoder, one entry per part tensor: the host read it needs must not
        happen inside a captured step (the warm-up step fills the entry), and a gather's index tensor
        must outlive every CUDA graph that reads it. One encoder serves several envs (the training's,
        its probe's); a single-entry cache made the probe's entry replace the training env's, freeing
        the index tensor its captured step still read (the H100 learning check of 2026-12-23 died of
        an out-of-bounds gather at the residual's second epoch)."""
        cache = self.__dict__.setdefault("_sel_cache", {})
        c = cache.get(id(part))
        if c is not None and c[0] is part and c[1] == part._version:
            return c[2]
        p = part.detach().cpu().numpy()
        sels = [None]
        for k in (0, 1):
            idx = np.flatnonzero(p == k)
            if idx.size and idx[-1] - idx[0] + 1 == idx.size:
                sels.append(lambda x, a=int(idx[0]), n=int(idx.size): x.narrow(1, a, n))
            else:
                it = torch.as_tensor(idx, dtype=torch.long, device=part.device)
                sels.append(lambda x, it=it: x.index_select(1, it))
        cache[id(part)] = (part, part._version, sels)  # holds `part`: its id is not reused meanwhile
        return sels

    def decode(self, z, pos, nrm, part):
        pe = self.part_emb(part).expand(pos.shape[0], -1, -1)
        zz = z[:, None, :].expand(-1, pos.shape[1], -1)
        return self.decoder(torch.cat([zz, pos * 10.0, nrm, pe], -1)) * self.force_scale

    def loss(self, batch, beta_w: float = 0.1, beta_d: float = 0.1):
        pos, nrm, force, active, part, gen = batch
        z = self(pos, nrm, force, active, part)
        pred = self.decode(z, pos, nrm, part)
        l_f = nn.functional.smooth_l1_loss(pred / self.force_scale, force / self.force_scale)
        l_w = nn.functional.smooth_l1_loss(self.aux(z) / self.force_scale, gen / self.force_scale)
        strong = active & (force.norm(dim=-1) > 1e-3)
        if strong.any():
            cos = nn.functional.cosine_similarity(pred[strong], force[strong], dim=-1)
            l_d = (1.0 - cos).mean()
        else:
            l_d = torch.zeros((), device=pos.device)
        return l_f + beta_w * l_w + beta_d * l_d, {"force": l_f.item(), "gen": l_w.item(), "dir": l_d.item()}


def dataset_tensors(ds: dict, device="cpu"):
    t = lambda k, dt=torch.float32: torch.as_tensor(ds[k], dtype=dt, device=device)  # noqa: E731
    return (t("pos"), t("normal"), t("force"), torch.as_tensor(ds["active"], dtype=torch.bool, device=device),
            torch.as_tensor(ds["part"], dtype=torch.long, device=device), t("gen"))


def train_encoder(ds: dict, epochs: int = 300, batch: int = 256, lr: float = 1e-3, beta_w: float = 0.1,
                  beta_d: float = 0.1, device="cpu", seed: int = 0, latent_dim: int = 128, progress: bool = False):
    """Fit the encoder/decoder on a field dataset; returns (model, history of epoch losses)."""
    torch.manual_seed(seed)
    data = dataset_tensors(ds, device)
    scale = float(np.percentile(np.linalg.norm(ds["force"], axis=-1)[ds["active"]], 95)) if ds["active"].any() else 1.0
    model = FieldEncoder(latent_dim, force_scale=max(scale, 1e-3)).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    n = data[0].shape[0]
    g = torch.Generator(device="cpu").manual_seed(seed)
    hist = []
    it = range(epochs)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="field encoder", unit="epoch")
    for _ in it:
        perm = torch.randperm(n, generator=g)
        tot = 0.0
        for s in range(0, n, batch):
            i = perm[s:s + batch].to(device)
            b = tuple(x[i] if k != 4 else x for k, x in enumerate(data))
            loss, _ = model.loss(b, beta_w, beta_d)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            tot += loss.item() * len(i)
        hist.append(tot / n)
        if progress:
            it.set_postfix(loss=f"{hist[-1]:.4f}")
    return model, hist


def field_latent_fn(model: FieldEncoder, bf16: bool = False):
    """A FoldEnv.latent_fn: the frozen encoder applied to the env's current field. `bf16`: under
    bfloat16 autocast on CUDA (half the point MLP's memory traffic; the latent returned in float32;
    ``benchmarks/bench_encoder.py`` measures its time and its deviation from float32). On CPU it is
    float32 whatever `bf16` says."""
    import warp as wp

    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)

    def fn(env):
        ff = env.field
        ws = ff.warp_solver
        pos = wp.to_torch(ws.pos).float()
        nrm = wp.to_torch(ws.nrm).float()
        force = wp.to_torch(ff.forces)
        active = wp.to_torch(ff.mask).bool()
        part = env.anchor_part
        with torch.no_grad(), torch.autocast("cuda", torch.bfloat16, enabled=bf16 and pos.is_cuda):
            return model(pos, nrm, force, active, part).float()

    return fn
