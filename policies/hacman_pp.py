"""HACMan++: the hybrid actor-critic map (the paper's method).

Actor map: a segmentation PointNet++ gives per-point actor features; one MLP per primitive maps
them to that primitive's parameters, a_m[i, k] in (-1, 1)^5. Critic map: a second PointNet++
gives per-point critic features f_i; per primitive, an MLP on [f_i, a_m[i, k]] gives Q[i, k]
(two critics, TD3). Inadmissible (point, primitive) pairs are masked. Training samples (k, i) from
softmax(Q / beta) with epsilon-greedy exploration and Gaussian noise on the parameters;
evaluation takes the argmax. The TD target is the expectation of the target critics' minimum
under that softmax over the next observation's admissible pairs.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from policies.common import (
    GROUNDING,
    N_FEATS,
    K,
    ObsBatch,
    TD3Agent,
    masked_softmax_expectation,
    pair_mask,
    pair_mask_np,
    sample_masked,
    single,
)
from policies.networks import GroupedMLP, PointNet2, Squash
from sgmp_bench.primitives import PARAM_DIM


class ActorMap(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg)
        d, h = cfg.point_dim, cfg.head_hidden
        # one MLP per primitive: their first layers as one matmul, then per-primitive outputs
        self.hidden = nn.Linear(d, K * h)
        self.out = GroupedMLP(K, (h, PARAM_DIM))
        self.squash = Squash()
        self.h = h

    def forward(self, ob: ObsBatch) -> torch.Tensor:
        f, _ = self.backbone(ob.pos, ob.feats, ob.geom)
        hid = torch.relu(self.hidden(f).unflatten(-1, (K, self.h)))
        return self.squash(self.out(hid))  # (B, N, K, 5)


class QHeads(nn.Module):
    """One MLP per primitive on [f_i, a_m[i, k]] with one hidden layer, its first layer split
    into a feature part (one matmul for all K primitives) and a parameter part: the same
    function as concatenating, without materialising K copies of the features."""

    def __init__(self, d: int, h: int):
        super().__init__()
        self.w_f = nn.Linear(d, K * h)
        self.w_a = GroupedMLP(K, (PARAM_DIM, h))
        self.out = GroupedMLP(K, (h, 1))
        self.h = h

    def forward(self, f: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """f (..., D), params (..., K, 5) -> (..., K)."""
        hf = self.w_f(f).unflatten(-1, (K, self.h))
        return self.out(torch.relu(hf + self.w_a(params)))[..., 0]

    def one(self, k: int, f: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Primitive k's head alone: f (..., D), a (..., 5) -> (...); equal to forward()[..., k]."""
        sl = slice(k * self.h, (k + 1) * self.h)
        hf = nn.functional.linear(f, self.w_f.weight[sl], self.w_f.bias[sl])
        ha = a @ self.w_a.weights[0][k] + self.w_a.biases[0][k]
        return (torch.relu(hf + ha) @ self.out.weights[0][k])[..., 0] + self.out.biases[0][k, 0]


class CriticMap(nn.Module):
    """Per-point critic features and, per critic of the twin, one MLP per primitive."""

    def __init__(self, cfg, layernorm: bool = False):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg)
        self.heads = nn.ModuleList([QHeads(cfg.point_dim, cfg.head_hidden) for _ in range(2)])
        # optional LayerNorm on the per-point critic features (Hyper.critic_layernorm)
        self.norm = nn.LayerNorm(cfg.point_dim) if layernorm else nn.Identity()

    def features(self, ob: ObsBatch) -> torch.Tensor:
        return self.norm(self.backbone(ob.pos, ob.feats, ob.geom)[0])

    def q_map(self, f: torch.Tensor, params: torch.Tensor, twin: int) -> torch.Tensor:
        """f (..., D), params (..., K, 5) -> Q (..., K) of critic `twin` (0 or 1)."""
        return self.heads[twin](f, params)

    def q_admissible(
        self, f: torch.Tensor, params: torch.Tensor, twin: int, n_obj: int
    ) -> torch.Tensor:
        """Q (B, N, K) computed only where a primitive can be grounded: object primitives on the
        object points (the first n_obj), background ones on the rest, the others on point 0;
        zero elsewhere (those entries are masked by every caller). 3-4x fewer head evaluations
        than `q_map` on DoubleBin observations."""
        b, n, _ = f.shape
        q = f.new_zeros(b, n, K)
        for k, g in enumerate(GROUNDING):
            sl = {"object": slice(0, n_obj), "background": slice(n_obj, n)}.get(g, slice(0, 1))
            q[:, sl, k] = self.heads[twin].one(k, f[:, sl], params[:, sl, k])
        return q


def n_object_points(ob: ObsBatch) -> int:
    """Observations list their object points first, the same count in every row; a row with no
    object point at all (the zero observation after a simulation error) is allowed."""
    counts = ob.is_obj.sum(1)
    n_obj = int(counts.max())
    layout = ob.is_obj[:, :n_obj].all(1) & ~ob.is_obj[:, n_obj:].any(1)
    if not bool((layout | (counts == 0)).all()):
        raise ValueError("HACMan++ expects object points first, the same count in every row")
    return n_obj


class HacmanPP(TD3Agent):
    name = "hacman_pp"
    cont_dim = PARAM_DIM

    def build(self) -> None:
        self.actor = ActorMap(self.cfg)
        self.critic = CriticMap(self.cfg, layernorm=self.hp.critic_layernorm)

    def q_taken(self, ob, k, i, cont):
        fi = self.critic.features(ob)[torch.arange(len(k)), i]  # (B, D)
        a = cont[:, None].expand(-1, K, -1)
        return tuple(self.critic.q_map(fi, a, t).gather(1, k[:, None])[:, 0] for t in (0, 1))

    def target_value(self, ob) -> torch.Tensor:
        a = self.smoothed(self.actor_target(ob))
        c, n_obj = self.critic_target, n_object_points(ob)
        f = c.features(ob)
        q = torch.minimum(c.q_admissible(f, a, 0, n_obj), c.q_admissible(f, a, 1, n_obj))
        return masked_softmax_expectation(q, pair_mask(ob), self.hp.temperature)

    def actor_objective(self, ob) -> torch.Tensor:
        """Q of every admissible (point, primitive) pair at the actor's parameters, averaged
        (`actor_weighting: mean`) or weighted by the acting policy's softmax(Q / beta)
        (`policy`: the parameters that get used are the ones that get tuned)."""
        f = self.critic.features(ob)
        q = self.critic.q_admissible(f, self.actor(ob), 0, n_object_points(ob))
        mask = pair_mask(ob)
        if self.hp.actor_weighting == "policy":
            return masked_softmax_expectation(q, mask, self.hp.temperature, q.detach())
        m = mask.float()
        return (q * m).flatten(1).sum(1) / m.flatten(1).sum(1).clamp(min=1)

    @torch.no_grad()
    def critic_map(self, obs: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor, ObsBatch]:
        """Q (N, K), parameters (N, K, 5) and the batch of one observation."""
        ob = single(obs, self.cfg, self.device)
        a = self.actor(ob)
        q = self.critic.q_admissible(self.critic.features(ob), a, 0, n_object_points(ob))
        return q[0], a[0], ob

    def act(self, obs, explore: bool):
        q, a, ob = self.critic_map(obs)
        mask = pair_mask(ob)[0]
        flat = sample_masked(
            q, mask, self.hp.temperature, self.hp.epsilon, self.rng, greedy=not explore
        )
        i, k = divmod(flat, K)
        params = a[i, k].cpu().numpy()
        if explore:
            params = np.clip(params + self.rng.normal(0, self.hp.action_noise, PARAM_DIM), -1, 1)
        params = params.astype(np.float32)
        return {"primitive": k, "point": i, "params": params}, params

    def random_action(self, obs):
        pairs = np.argwhere(pair_mask_np(obs))
        i, k = pairs[self.rng.integers(len(pairs))]
        params = self.rng.uniform(-1, 1, PARAM_DIM).astype(np.float32)
        return {"primitive": int(k), "point": int(i), "params": params}, params
