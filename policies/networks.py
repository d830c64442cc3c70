"""PointNet++ backbones, CPU-first.

The fast formulation: farthest-point sampling, ball query and the 3-NN interpolation weights
depend only on the point positions, never on the network's weights. They are computed once per
observation (`compute_geometry`, no gradients) and stored with it in the replay buffer as small
integer index tensors, so a training step is only gathers and shared MLPs. The geometry of a
batch is the stack of its observations' geometries. Each feature-propagation level applies its
first Linear to the coarse rows before interpolating them (interpolation is linear), the same
function on a quarter of the rows.

Three named sizes (`NET_SIZES`): `paper` (set abstraction at ratio 0.2 / radius 0.2 m and ratio 0.25
/ radius 0.4 m with 64 neighbours, a global SA, three feature-propagation levels, 128-d per point,
heads of [128, 128, 128], as in the authors' code), `cpu` (8 neighbours, narrower layers, 64-d
per point, heads of two hidden layers of 64; meant for clouds of a few hundred points) and
`small` (`cpu` at half the widths: 32-d per point, heads of two hidden layers of 32).

As in the authors' code, each cloud is mean-centred and scaled to unit max-abs before the
backbone, positions are not a per-point input feature by default (set abstraction sees each
neighbour's offset from its centroid, the global level the centroids' normalised positions;
`NetConfig.pos_feature` adds them, as the authors' `pos_in_feature` does), and every
backbone layer is Linear -> BatchNorm -> ReLU (`norm="batch"`; "cloud" normalises each cloud on
its own in the set-abstraction levels only, "none" leaves normalisation out).
BatchNorm normalises each channel over batch x points, so per-point features differ between
points at a scale the heads can use; LayerNorm, which normalises over channels, does not.
The agents put their networks in train mode only inside an update and copy the running
statistics to the target networks.

The geometry (sampling, grouping, interpolation) is computed on the clouds in metres: it only
picks indices, and the radii are the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from itertools import islice

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

GOAL_FEATS = 10  # NetConfig.goal_features: goal offset, hand offset, two (cos, sin) pairs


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
    heads: tuple[int, ...]  # hidden layers of every head (actor, critic, per primitive)
    # each point's normalised position as three more input features (the authors'
    # `pos_in_feature`, off in their configurations; `Hyper.pos_feature`)
    pos_feature: bool = False
    # one more input feature, 1 on the hand's points (`Hyper.hand_feature`; the observation's
    # `hand_mask`): the hand as a third class beside object and background
    hand_feature: bool = False
    # ten more input features (`Hyper.goal_features`, policies.common.goal_channels), six of
    # them displacements that scale with the cloud
    goal_features: bool = False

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
        heads=(128, 128, 128),
    ),
    "cpu": NetConfig(
        sa=(SALevel(0.25, 0.2, 8, (32, 32)), SALevel(0.25, 0.4, 8, (64, 64))),
        global_mlp=(64, 128),
        fp_mlps=((64,), (64, 64), (64, 64)),
        heads=(64, 64),
    ),
    # `cpu` at half the width everywhere: one update about half of `cpu`'s. (Also halving the
    # first level's centroids made it a third, but LiftCube then stalled at 0.3-0.55:
    # results/learning-lift-probes/NOTES.md)
    "small": NetConfig(
        sa=(SALevel(0.25, 0.2, 8, (16, 16)), SALevel(0.25, 0.4, 8, (32, 32))),
        global_mlp=(32, 64),
        fp_mlps=((32,), (32, 32), (32, 32)),
        heads=(32, 32),
    ),
}
NORMS = ("batch", "cloud", "none")


class PointBatchNorm(nn.BatchNorm1d):
    """BatchNorm1d over every leading dimension of (..., C): batch x points (x neighbours)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return super().forward(x.reshape(-1, x.shape[-1])).reshape(x.shape)


class CloudNorm(nn.Module):
    """Each channel normalised over the points (and neighbours) of its own cloud, then a learned
    affine: x (B, ..., C). The same function in training, acting and targets (no running
    statistics, no dependence on the rest of the batch)."""

    def __init__(self, c: int, eps: float = 1e-5):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(c))
        self.bias = nn.Parameter(torch.zeros(c))
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        dims = tuple(range(1, x.dim() - 1))
        var, mean = torch.var_mean(x, dim=dims, keepdim=True, unbiased=False)
        inv = torch.rsqrt(var + self.eps) * self.weight
        return torch.addcmul(self.bias - mean * inv, x, inv)


def mlp(
    sizes: tuple[int, ...] | list[int], last_act: bool = True, norm: str = "none"
) -> nn.Sequential:
    """Linear layers with ReLU between them (after the last too when `last_act`); with
    norm="batch" (or "cloud") a BatchNorm (a CloudNorm) before every ReLU."""
    if norm not in NORMS:
        raise ValueError(f"unknown norm {norm!r}; have {NORMS}")
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or last_act:
            if norm == "batch":
                layers.append(PointBatchNorm(sizes[i + 1]))
            elif norm == "cloud":
                layers.append(CloudNorm(sizes[i + 1]))
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Squash(nn.Module):
    """The actors' output layer: tanh into (-1, 1), except that each (theta_x, theta_y) pair at
    `yaw_at` (the indices of theta_x) is squashed radially, tanh(|v|) v / |v|, into the unit disk.
    A yaw is atan2(theta_x, theta_y), so only the pair's direction matters: with two independent
    tanh the actor saturates both and can then only express the four diagonal yaws (measured on
    LiftCube: every grasp at one of them); radially the direction stays free however far the
    pair's magnitude saturates. Then times an optional fixed mask (0 for the parameter dimensions
    a primitive does not read, so they neither reach the critic nor get tuned).

    Keeps its input from the last forward pass for the actors' penalties (computed only when one
    is on): `Hyper.action_l2` on the action (HER's DDPG) and `Hyper.preact_l2` on the
    pre-activation (rlkit's TD3), which still pulls once tanh has saturated."""

    def __init__(self, mask: torch.Tensor | None = None, yaw_at: tuple[int, ...] = ()):
        super().__init__()
        self.register_buffer("mask", mask, persistent=False)
        self.yaw_at = tuple(yaw_at)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.last_input = x
        y = torch.tanh(x)
        if self.yaw_at:
            parts = []
            start = 0
            for j in self.yaw_at:
                v = x[..., j : j + 2]
                r = v.norm(dim=-1, keepdim=True)
                parts += [y[..., start:j], v * (torch.tanh(r) / r.clamp(min=1e-6))]
                start = j + 2
            y = torch.cat([*parts, y[..., start:]], -1)
        return y if self.mask is None else y * self.mask


def min_of_heads(heads: list[nn.Sequential], x: torch.Tensor) -> torch.Tensor:
    """min over `heads` (MLPs of one shape, one output: a critic's twins) of head(x)[..., 0].
    The same numbers as evaluating each, with the heads' first layers (and the activation after
    them) as one matmul on the shared input."""
    if len(heads) == 1 or len(heads[0]) == 1:  # one head, or heads without hidden layers
        return torch.stack([h(x)[..., 0] for h in heads]).amin(0)
    first = [h[0] for h in heads]
    y = F.linear(x, torch.cat([m.weight for m in first]), torch.cat([m.bias for m in first]))
    y = heads[0][1](y)  # the activation after the first layer (elementwise, no parameters)
    width = first[0].out_features
    q = None
    for j, h in enumerate(heads):
        out = y[..., j * width : (j + 1) * width]
        for layer in h[2:]:
            out = layer(out)
        q = out[..., 0] if q is None else torch.minimum(q, out[..., 0])
    return q


# ---- geometry (positions only, computed once per observation) ---------------------------------
def farthest_point_sample(
    pos: torch.Tensor, n: int, member: torch.Tensor | None = None
) -> torch.Tensor:
    """(B, N, 3) -> (B, n) indices, starting at the point farthest from the cloud's mean
    (deterministic, and not tied to an index: starting at point 0, the first object point,
    made that one point a centroid at every level, and the critic map preferred it).
    With `member` (B, N) bool, only member points are sampled (each row needs >= 1; rows with
    fewer than n members repeat points once the members are used up).
    In numpy: n small steps, each a few microseconds there against ~15 in torch (3.4x faster on
    a 256-point cloud, the same indices)."""
    p = pos.detach().cpu().numpy().astype(np.float32, copy=False)
    b, npts, _ = p.shape
    idx = np.zeros((b, n), np.int64)
    if member is None:
        mean = p.mean(1, keepdims=True, dtype=np.float32)
        dist = np.full((b, npts), np.inf, np.float32)
    else:
        m = member.detach().cpu().numpy()
        w = m[..., None].astype(np.float32)
        mean = (p * w).sum(1, keepdims=True) / np.maximum(w.sum(1, keepdims=True), 1.0)
        # non-members at -inf: never the farthest, and min() keeps them there
        dist = np.where(m, np.float32(np.inf), np.float32(-np.inf))
    far = np.minimum(((p - mean) ** 2).sum(-1), dist).argmax(-1)
    ar = np.arange(b)
    for i in range(n):
        idx[:, i] = far
        np.minimum(dist, ((p - p[ar, far][:, None]) ** 2).sum(-1), out=dist)
        far = dist.argmax(-1)
    return torch.from_numpy(idx).to(pos.device)


def split_sample(pos: torch.Tensor, n: int, is_obj: torch.Tensor | None) -> torch.Tensor:
    """n centroid indices (B, n) of a cloud (B, N, 3): plain farthest-point sampling without a
    segmentation; with `is_obj` (B, N), farthest-point sampling within the object and within the
    background separately, each getting its share of the n (at least one centroid for an object
    that has points), object centroids first.

    Why: on one metric cloud a 4 cm cube among a 0.8 m table got 1 of 64 set-abstraction
    centroids (measured on LiftCube, 64 + 192 points), so all its points interpolated the same
    features and the critic map could not tell one grasp point from another. Sampling each part
    at the same ratio keeps the object as finely described as the observation has it."""
    if is_obj is None:
        return farthest_point_sample(pos, n)
    rows = []
    for b in range(pos.shape[0]):
        m = is_obj[b]
        n_obj = int(m.sum())
        if n_obj in (0, pos.shape[1]):
            rows.append(farthest_point_sample(pos[b : b + 1], n)[0])
            continue
        k_obj = min(n - 1, n_obj, max(1, int(round(n * n_obj / pos.shape[1]))))
        parts = [
            farthest_point_sample(pos[b : b + 1], k_obj, m[None])[0],
            farthest_point_sample(pos[b : b + 1], n - k_obj, ~m[None])[0],
        ]
        rows.append(torch.cat(parts))
    return torch.stack(rows)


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
def compute_geometry(
    pos: torch.Tensor, cfg: NetConfig, is_obj: torch.Tensor | None = None
) -> Geometry:
    """Sampling, grouping and interpolation indices for positions (B, N, 3); with the object
    mask `is_obj` (B, N) the centroids are drawn from object and background separately
    (`split_sample`)."""
    pos = pos.float()
    n0 = pos.shape[1]
    s1 = max(1, int(round(cfg.sa[0].ratio * n0)))
    s2 = max(1, int(round(cfg.sa[1].ratio * s1)))
    fps1 = split_sample(pos, s1, is_obj)
    c1 = torch.gather(pos, 1, fps1[..., None].expand(-1, -1, 3))
    group1 = ball_query(pos, c1, cfg.sa[0].radius, cfg.sa[0].k)
    obj1 = None if is_obj is None else torch.gather(is_obj, 1, fps1)
    fps2 = split_sample(c1, s2, obj1)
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


def _dense_matrix(nn_idx: torch.Tensor, w: torch.Tensor, s: int) -> torch.Tensor:
    """The (B, N, S) matrix with each fine point's three inverse-distance weights in its row."""
    m = torch.zeros(*nn_idx.shape[:2], s, dtype=w.dtype, device=w.device)
    return m.scatter_(2, nn_idx, w)


def interpolation_matrix(geom: Geometry, level: str, s: int) -> torch.Tensor:
    """The dense (B, N, S) inverse-distance interpolation matrix of `level` ("21": level-2
    centroids to level-1 centroids, "10": level-1 centroids to the points), built once per batch
    and kept in `geom` (the actor and critic backbones, online and target, share a batch's)."""
    key = "m" + level
    if key not in geom:
        geom[key] = _dense_matrix(geom["nn" + level], geom["w" + level], s)
    return geom[key]


def _interpolate(
    coarse: torch.Tensor,
    nn_idx: torch.Tensor,
    w: torch.Tensor,
    base: torch.Tensor | None = None,
    geom: Geometry | None = None,
    level: str = "",
) -> torch.Tensor:
    """Inverse-distance 3-NN interpolation of coarse features (B, S, C) to fine points (B, N, C),
    plus `base` (B, N, C) when given.

    For small clouds (the `cpu` size) one batched matmul with the (B, N, S) interpolation matrix
    (`geom`'s cached one of `level` when given): 16% faster forward + backward on one core than
    gathering (B, N, 3, C) and reducing. For large ones (the `paper` size) that matrix would cost
    more than it saves: gather and reduce."""
    n, s = nn_idx.shape[1], coarse.shape[1]
    if n * s <= DENSE_INTERP_MAX:
        m = _dense_matrix(nn_idx, w, s) if geom is None else interpolation_matrix(geom, level, s)
        m = m.to(coarse.dtype)
        if base is None:
            return torch.bmm(m, coarse)
        return torch.baddbmm(base.to(coarse.dtype), m, coarse)
    out = (_gather(coarse, nn_idx) * w[..., None].to(coarse.dtype)).sum(2)
    return out if base is None else out + base


def _propagate(fp: nn.Sequential, coarse: torch.Tensor, skip: torch.Tensor, spread) -> torch.Tensor:
    """A feature-propagation level, fp(cat([spread(coarse), skip], -1)), with fp's first Linear
    moved before `spread`: spread is linear in the coarse rows (an interpolation whose weights
    sum to 1, or the global feature broadcast to every centroid), so W [spread(c), s] + b =
    spread(W_c c) + (W_s s + b), the same numbers (to rounding) computed on the 4x fewer coarse
    rows (measured: the finest level's first layer was the update's largest matmul).
    spread(h, base) returns spread(h) + base."""
    lin = fp[0]
    c = coarse.shape[-1]
    pre = spread(F.linear(coarse, lin.weight[:, :c]), F.linear(skip, lin.weight[:, c:], lin.bias))
    for layer in islice(fp, 1, None):  # (fp[1:] would build a new Sequential per call)
        pre = layer(pre)
    return pre


def _broadcast(h: torch.Tensor, base: torch.Tensor) -> torch.Tensor:
    """The global feature's share (B, C) added at every centroid of base (B, S, C)."""
    return base + h[:, None]


def normalise_cloud(pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Each cloud (B, N, 3) mean-centred and scaled to unit max-abs, and the scale (B, 1, 1)
    (an all-zero cloud, the observation after a simulation error, stays zero)."""
    centred = pos - pos.mean(1, keepdim=True)
    scale = centred.abs().amax(dim=(1, 2), keepdim=True).clamp(min=1e-6)
    return centred / scale, scale


class PointNet2(nn.Module):
    """PointNet++ with per-point (segmentation) and global (classification) outputs.

    forward(pos (B, N, 3) in metres, feats (B, N, F), geom) -> (per_point (B, N, D), global
    (B, G)). The `vectors` channels of feats (the goal flow) are divided by the cloud's scale
    like the positions. Built with per_point=False (the baselines that use the global feature
    only) it has no feature-propagation levels and returns (None, global).
    """

    def __init__(
        self,
        in_feats: int,
        cfg: NetConfig,
        norm: str = "batch",
        vectors: slice | None = None,
        per_point: bool = True,
    ):
        super().__init__()
        self.cfg = cfg
        self.per_point = per_point  # False: global feature only, no propagation levels built
        # input channels that are displacements in metres (the goal flow; the goal and hand
        # offsets of goal_features, which follow the mask, the flow and the hand flag)
        self.vectors = vectors
        if cfg.goal_features and vectors is not None:
            first = in_feats + (1 if cfg.hand_feature else 0)
            flow = list(range(in_feats))[vectors]
            self.vectors = flow + list(range(first, first + 6))
        sa1, sa2 = cfg.sa
        # "cloud" normalises the local encoders only: below the global feature a per-cloud
        # normalisation would subtract what is common to the cloud, the global state itself
        top = "none" if norm == "cloud" else norm
        in_feats += (3 if cfg.pos_feature else 0) + (1 if cfg.hand_feature else 0)
        in_feats += GOAL_FEATS if cfg.goal_features else 0
        self.sa1 = mlp((in_feats + 3, *sa1.mlp), norm=norm)
        self.sa2 = mlp((sa1.mlp[-1] + 3, *sa2.mlp), norm=norm)
        self.glob = mlp((sa2.mlp[-1] + 3, *cfg.global_mlp), norm=top)
        g, c2, c1 = cfg.global_dim, sa2.mlp[-1], sa1.mlp[-1]
        if per_point:
            f3, f2, f1 = cfg.fp_mlps
            self.fp3 = mlp((g + c2, *f3), norm=top)
            self.fp2 = mlp((f3[-1] + c1, *f2), norm=top)
            self.fp1 = mlp((f2[-1] + in_feats, *f1), norm=top)

    @staticmethod
    def _spread(geom: Geometry, level: str, h: torch.Tensor, base: torch.Tensor) -> torch.Tensor:
        """h (B, S, C) interpolated to the finer level's points (`level` as in
        `interpolation_matrix`), plus base."""
        return _interpolate(h, geom["nn" + level], geom["w" + level], base, geom, level)

    def forward(self, pos: torch.Tensor, feats: torch.Tensor, geom: Geometry):
        pos, scale = normalise_cloud(pos)
        if self.vectors is not None:  # displacements scale with the cloud
            feats = feats.clone()
            feats[..., self.vectors] = feats[..., self.vectors] / scale
        if self.cfg.pos_feature:
            feats = torch.cat([feats, pos.to(feats.dtype)], -1)
        c1 = _gather(pos, geom["fps1"])  # (B, S1, 3)
        g1 = _gather(torch.cat([pos, feats], -1), geom["group1"])  # (B, S1, k, 3 + F)
        g1 = torch.cat([g1[..., :3] - c1[:, :, None], g1[..., 3:]], -1)
        f1 = self.sa1(g1).amax(dim=2)  # (B, S1, C1)
        c2 = _gather(c1, geom["fps2"])
        g2 = _gather(torch.cat([c1, f1], -1), geom["group2"])
        g2 = torch.cat([g2[..., :3] - c2[:, :, None], g2[..., 3:]], -1)
        f2 = self.sa2(g2).amax(dim=2)  # (B, S2, C2)
        glob = self.glob(torch.cat([c2, f2], -1)).amax(dim=1)  # (B, G)
        if not self.per_point:
            return None, glob
        up3 = _propagate(self.fp3, glob, f2, _broadcast)
        up2 = _propagate(self.fp2, up3, f1, partial(self._spread, geom, "21"))
        per_point = _propagate(self.fp1, up2, feats, partial(self._spread, geom, "10"))
        return per_point, glob
