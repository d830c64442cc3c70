"""PointNet++ backbones, CPU-first.

The fast formulation: farthest-point sampling, ball query and the 3-NN interpolation weights
depend only on the point positions, never on the network's weights. They are computed once per
observation (`compute_geometry`, no gradients) and stored with it in the replay buffer as small
integer index tensors, so a training step is only gathers and shared MLPs. The geometry of a
batch is the stack of its observations' geometries.

Two named sizes (`NET_SIZES`): `paper` (set abstraction at ratio 0.2 / radius 0.2 m and ratio 0.25
/ radius 0.4 m with 64 neighbours, a global SA, three feature-propagation levels, 128-d per point,
as in the paper's code) and `cpu` (8 neighbours, narrow layers, 32-d per point; meant for 400-point
clouds).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class SALevel:
    ratio: float  # centroids = ratio x points of the previous level
    radius: float  # ball-query radius (m)
    k: int  # neighbours per centroid
    mlp: tuple[int, ...]


@dataclass(frozen=True)
class NetConfig:
    sa: tuple[SALevel, SALevel]
    global_mlp: tuple[int, ...]
    fp_mlps: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]  # coarse -> fine
    head_hidden: int

    @property
    def point_dim(self) -> int:
        return self.fp_mlps[-1][-1]

    @property
    def global_dim(self) -> int:
        return self.global_mlp[-1]


NET_SIZES: dict[str, NetConfig] = {
    "paper": NetConfig(
        sa=(SALevel(0.2, 0.2, 64, (64, 64, 128)), SALevel(0.25, 0.4, 64, (128, 128, 256))),
        global_mlp=(256, 512, 1024),
        fp_mlps=((256, 256), (256, 128), (128, 128, 128)),
        head_hidden=256,
    ),
    "cpu": NetConfig(
        sa=(SALevel(0.25, 0.2, 8, (16, 32)), SALevel(0.25, 0.4, 8, (32, 64))),
        global_mlp=(64, 64),
        fp_mlps=((64,), (64, 32), (32, 32)),
        head_hidden=32,
    ),
}


def mlp(sizes: tuple[int, ...] | list[int], last_act: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_act:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Squash(nn.Module):
    """tanh into (-1, 1) that keeps its input from the last forward pass, for the actors'
    penalties (computed only when one is on): `Hyper.action_l2` on the action (HER's DDPG) and
    `Hyper.preact_l2` on the pre-activation (rlkit's TD3), which still pulls once tanh has
    saturated."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.last_input = x
        return torch.tanh(x)


class GroupedMLP(nn.Module):
    """K independent MLPs evaluated together: input (..., K, in) -> (..., K, out).

    One batched einsum per layer instead of K small matmuls (the per-primitive heads)."""

    def __init__(self, k: int, sizes: tuple[int, ...]):
        super().__init__()
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            w = torch.empty(k, a, b)
            for j in range(k):  # the same initialisation as nn.Linear, per head
                nn.init.kaiming_uniform_(w[j].T, a=5**0.5)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.empty(k, b).uniform_(-(a**-0.5), a**-0.5)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n = len(self.weights)
        for j, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.einsum("...ki,kio->...ko", x, w) + b
            if j < n - 1:
                x = torch.relu(x)
        return x


# ---- geometry (positions only, computed once per observation) ---------------------------------
def farthest_point_sample(pos: torch.Tensor, n: int) -> torch.Tensor:
    """(B, N, 3) -> (B, n) indices; deterministic start at point 0."""
    b, npts, _ = pos.shape
    idx = torch.zeros(b, n, dtype=torch.long)
    dist = torch.full((b, npts), float("inf"))
    far = torch.zeros(b, dtype=torch.long)
    ar = torch.arange(b)
    for i in range(n):
        idx[:, i] = far
        d = ((pos - pos[ar, far][:, None]) ** 2).sum(-1)
        dist = torch.minimum(dist, d)
        far = dist.argmax(-1)
    return idx


def ball_query(pos: torch.Tensor, centres: torch.Tensor, radius: float, k: int) -> torch.Tensor:
    """Indices (B, S, k) of up to k points of `pos` within `radius` of each centre, nearest first;
    missing neighbours repeat the nearest one (the centre itself is always within)."""
    d = torch.cdist(centres, pos)  # (B, S, N)
    k_eff = min(k, pos.shape[1])
    dk, ik = d.topk(k_eff, dim=-1, largest=False)
    ik = torch.where(dk <= radius, ik, ik[..., :1])
    if k_eff < k:
        ik = torch.cat([ik, ik[..., :1].expand(*ik.shape[:2], k - k_eff)], dim=-1)
    return ik


def three_nn(fine: torch.Tensor, coarse: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """For each fine point, its 3 nearest coarse points (B, Nf, 3) and inverse-distance weights."""
    d, i = torch.cdist(fine, coarse).topk(min(3, coarse.shape[1]), dim=-1, largest=False)
    w = 1.0 / (d + 1e-8)
    return i, w / w.sum(-1, keepdim=True)


Geometry = dict[str, torch.Tensor]
GEOMETRY_KEYS = ("fps1", "group1", "fps2", "group2", "nn21", "w21", "nn10", "w10")


@torch.no_grad()
def compute_geometry(pos: torch.Tensor, cfg: NetConfig) -> Geometry:
    """Sampling, grouping and interpolation indices for positions (B, N, 3)."""
    pos = pos.float()
    n0 = pos.shape[1]
    s1 = max(1, int(round(cfg.sa[0].ratio * n0)))
    s2 = max(1, int(round(cfg.sa[1].ratio * s1)))
    fps1 = farthest_point_sample(pos, s1)
    c1 = torch.gather(pos, 1, fps1[..., None].expand(-1, -1, 3))
    group1 = ball_query(pos, c1, cfg.sa[0].radius, cfg.sa[0].k)
    fps2 = farthest_point_sample(c1, s2)
    c2 = torch.gather(c1, 1, fps2[..., None].expand(-1, -1, 3))
    group2 = ball_query(c1, c2, cfg.sa[1].radius, cfg.sa[1].k)
    nn21, w21 = three_nn(c1, c2)
    nn10, w10 = three_nn(pos, c1)
    return {
        "fps1": fps1,
        "group1": group1,
        "fps2": fps2,
        "group2": group2,
        "nn21": nn21,
        "w21": w21,
        "nn10": nn10,
        "w10": w10,
    }


def _gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C), idx (B, ...) -> (B, ..., C)."""
    b = x.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(x, 1, flat[..., None].expand(-1, -1, x.shape[-1]))
    return out.reshape(*idx.shape, x.shape[-1])


DENSE_INTERP_MAX = 65536  # N x S up to which interpolation is a dense batched matmul


def _interpolate(coarse: torch.Tensor, nn_idx: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Inverse-distance 3-NN interpolation of coarse features (B, S, C) to fine points (B, N, C).

    For small clouds (the `cpu` size) one batched matmul with the (B, N, S) interpolation matrix:
    16% faster forward + backward on one core than gathering (B, N, 3, C) and reducing. For large
    ones (the `paper` size) that matrix would cost more than it saves: gather and reduce."""
    b, n, _ = nn_idx.shape
    s = coarse.shape[1]
    if n * s <= DENSE_INTERP_MAX:
        m = torch.zeros(b, n, s, dtype=coarse.dtype, device=coarse.device)
        m.scatter_(2, nn_idx, w.to(coarse.dtype))
        return torch.bmm(m, coarse)
    return (_gather(coarse, nn_idx) * w[..., None].to(coarse.dtype)).sum(2)


class PointNet2(nn.Module):
    """PointNet++ with per-point (segmentation) and global (classification) outputs.

    forward(pos (B, N, 3), feats (B, N, F), geom) -> (per_point (B, N, D), global (B, G)).
    The absolute position is a per-point input feature too (set abstraction itself only sees
    positions relative to each centroid).
    """

    def __init__(self, in_feats: int, cfg: NetConfig):
        super().__init__()
        self.cfg = cfg
        in_feats = in_feats + 3
        sa1, sa2 = cfg.sa
        self.sa1 = mlp((in_feats + 3, *sa1.mlp))
        self.sa2 = mlp((sa1.mlp[-1] + 3, *sa2.mlp))
        self.glob = mlp((sa2.mlp[-1] + 3, *cfg.global_mlp))
        g, c2, c1 = cfg.global_dim, sa2.mlp[-1], sa1.mlp[-1]
        f3, f2, f1 = cfg.fp_mlps
        self.fp3 = mlp((g + c2, *f3))
        self.fp2 = mlp((f3[-1] + c1, *f2))
        self.fp1 = mlp((f2[-1] + in_feats, *f1))

    def forward(self, pos: torch.Tensor, feats: torch.Tensor, geom: Geometry):
        feats = torch.cat([pos, feats], -1)
        c1 = _gather(pos, geom["fps1"])  # (B, S1, 3)
        g1 = _gather(torch.cat([pos, feats], -1), geom["group1"])  # (B, S1, k, 3 + F)
        g1 = torch.cat([g1[..., :3] - c1[:, :, None], g1[..., 3:]], -1)
        f1 = self.sa1(g1).amax(dim=2)  # (B, S1, C1)
        c2 = _gather(c1, geom["fps2"])
        g2 = _gather(torch.cat([c1, f1], -1), geom["group2"])
        g2 = torch.cat([g2[..., :3] - c2[:, :, None], g2[..., 3:]], -1)
        f2 = self.sa2(g2).amax(dim=2)  # (B, S2, C2)
        glob = self.glob(torch.cat([c2, f2], -1)).amax(dim=1)  # (B, G)
        up3 = self.fp3(torch.cat([glob[:, None].expand(-1, f2.shape[1], -1), f2], -1))
        interp2 = _interpolate(up3, geom["nn21"], geom["w21"])
        up2 = self.fp2(torch.cat([interp2, f1], -1))
        interp1 = _interpolate(up2, geom["nn10"], geom["w10"])
        per_point = self.fp1(torch.cat([interp1, feats], -1))
        return per_point, glob
