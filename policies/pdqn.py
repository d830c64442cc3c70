"""P-DQN baseline: global features, per-primitive parameters and a regressed location.

A classification PointNet++ gives a global actor feature; the actor outputs, per primitive, its
5 parameters and a location in (-1, 1)^3 that is mapped into the object's bounding box (object
primitives) or the workspace (background primitives) and snapped to the nearest observed point.
The critic scores all K primitives from a global critic feature and all primitives' parameters;
the agent takes the argmax of the K scores (softmax with epsilon-greedy while exploring).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from policies.common import (
    FLOW,
    GROUNDING,
    N_FEATS,
    PARAM_MASK,
    K,
    TD3Agent,
    canonical_params,
    margin_gap,
    masked_mse,
    sample_masked,
    single,
    snap_location,
    take_rows,
    unsnap_location,
    yaw_indices,
)
from policies.networks import PointNet2, Squash, mlp
from sgmp_bench.primitives import PARAM_DIM

X_DIM = PARAM_DIM + 3  # parameters + regressed location, per primitive
# (K * X_DIM,): the dimensions that matter (each primitive's parameters, the location of those
# grounded somewhere); the rest are held at 0
X_MASK = np.concatenate(
    [np.concatenate([PARAM_MASK[k], np.full(3, float(GROUNDING[k] != "none"))]) for k in range(K)]
)


# (K, K * X_DIM): per primitive, the dimensions of its own block that matter
BLOCK_MASK = np.stack([X_MASK * (np.arange(K * X_DIM) // X_DIM == k) for k in range(K)]).astype(
    np.float32
)


def demo_block(obs, action) -> np.ndarray:
    """A demonstration's (X_DIM,) block: its parameters and the location of its point."""
    k = int(action["primitive"])
    out = np.zeros(X_DIM, np.float32)
    out[:PARAM_DIM] = canonical_params(k, action["params"])
    if GROUNDING[k] != "none":
        out[PARAM_DIM:] = unsnap_location(int(action["point"]), k, obs)
    return out


class GlobalActor(nn.Module):
    def __init__(self, cfg, out_dim: int, mask: np.ndarray, norm: str, yaw_at: tuple[int, ...]):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg, norm, FLOW, per_point=False)
        self.head = mlp((cfg.global_dim, *cfg.heads, out_dim), last_act=False)
        self.squash = Squash(torch.tensor(mask, dtype=torch.float32), yaw_at)

    def forward(self, ob):
        g = self.backbone(ob.pos, ob.feats, ob.geom)[1]
        return self.squash(self.head(g))


class GlobalCritic(nn.Module):
    """Twin heads on one global critic feature: (B, G) and an action (B, A) -> (B, out) each."""

    def __init__(self, cfg, act_dim: int, out_dim: int, norm: str):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg, norm, FLOW, per_point=False)
        self.heads = nn.ModuleList(
            [mlp((cfg.global_dim + act_dim, *cfg.heads, out_dim), last_act=False) for _ in range(2)]
        )

    def features(self, ob):
        return self.backbone(ob.pos, ob.feats, ob.geom)[1]

    def q(self, g, a, twin: int):
        return self.heads[twin](torch.cat([g, a], -1))

    def forward(self, ob, a):
        g = self.features(ob)
        return self.q(g, a, 0), self.q(g, a, 1)


def _masked_max(q: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Max over the valid primitives; 0 for a row with none (zero observation after an error)."""
    m = torch.where(valid, q, torch.full_like(q, -torch.inf)).amax(-1)
    return torch.where(valid.any(-1), m, torch.zeros_like(m))


class PDQN(TD3Agent):
    name = "pdqn"
    default_hyper = {"actor_update_interval": 1, "target_update_interval": 1}
    cont_dim = K * X_DIM

    def build(self) -> None:
        self.actor = GlobalActor(self.cfg, K * X_DIM, X_MASK, self.hp.norm, yaw_indices(X_DIM))
        self.critic = GlobalCritic(self.cfg, K * X_DIM, K, self.hp.norm)
        self.mask = torch.tensor(X_MASK, dtype=torch.float32, device=self.device)
        self.block_mask = torch.tensor(BLOCK_MASK, dtype=torch.float32, device=self.device)

    def q_taken(self, ob, k, i, cont):
        return tuple(q.gather(1, k[:, None])[:, 0] for q in self.critic(ob, cont))

    def target_value(self, ob):
        a = self.smoothed(self.actor_target(ob), self.mask)
        return _masked_max(torch.minimum(*self.critic_target(ob, a)), ob.valid)

    def actor_objective(self, b):
        with torch.no_grad():
            g = self.critic.features(b.obs)
        q = self.critic.q(g, self.actor(b.obs), 0)
        return (q * b.obs.valid.float()).sum(1)

    @torch.no_grad()
    def act(self, obs, explore: bool, arrays=None):
        ob = single(obs, self.cfg, self.device, arrays)
        x = self.actor(ob)
        q = self.critic.q(self.critic.features(ob), x, 0)[0]
        x = x[0].cpu().numpy()
        if explore:
            x = self.explore_noise(x, X_MASK)
        k = sample_masked(
            q,
            ob.valid[0],
            self.hp.temperature,
            self.hp.epsilon,
            self.rng,
            greedy=not explore,
            shares=self.best_shares,
        )
        return self._env_action(obs, k, x), x.astype(np.float32)

    def _env_action(self, obs, k: int, x: np.ndarray) -> dict:
        xk = x.reshape(K, X_DIM)[k]
        i = snap_location(xk[PARAM_DIM:], k, obs)
        return {"primitive": int(k), "point": i, "params": xk[:PARAM_DIM].astype(np.float32)}

    # ---- demonstrations ----------------------------------------------------------------------
    @torch.no_grad()
    def encode_action(self, obs, action):
        """The actor's own output with the demonstrated primitive's block replaced: the critic
        scores all primitives' parameters together, so the other blocks are what it would see."""
        k = int(action["primitive"])
        x = self.actor(single(obs, self.cfg, self.device))[0].cpu().numpy().reshape(K, X_DIM)
        x[k] = demo_block(obs, action)
        return x.reshape(-1).astype(np.float32)

    def bc_loss(self, b, n_demo: int, acted=None):
        ob = take_rows(b.obs, slice(0, n_demo))
        return masked_mse(self.actor(ob), b.cont[:n_demo], self.block_mask[b.k[:n_demo]])

    def margin_loss(self, b, n_demo: int):
        ob = take_rows(b.obs, slice(0, n_demo))
        k = b.k[:n_demo]
        g = self.critic.features(ob)
        with torch.no_grad():
            x = self.actor(ob)
        others = ob.valid & (torch.arange(K, device=k.device)[None] != k[:, None])
        loss = g.new_zeros(())
        for twin in (0, 1):
            q_demo = self.critic.q(g, b.cont[:n_demo], twin).gather(1, k[:, None])[:, 0]
            q = self.critic.q(g, x, twin)
            loss = loss + margin_gap(q, others, q_demo, self.hp.demo_margin)
        return loss

    def random_action(self, obs):
        valid = np.flatnonzero(obs["valid_primitives"])
        k = int(self.rng.choice(valid))
        x = (self.rng.uniform(-1, 1, K * X_DIM) * X_MASK).astype(np.float32)
        return self._env_action(obs, k, x), x
