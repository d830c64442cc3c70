"""HACMan (logit): a per-point Q over locations only (the paper's extra baseline).

Per point the actor outputs every primitive's parameters and K logits; the critic scores the
point's whole continuous action, Q_i(s, a_i). The location is sampled from softmax(Q / beta)
(argmax at evaluation); the primitive is then drawn from the softmax of that point's logits over
the primitives admissible at that point (argmax at evaluation).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from policies.common import (
    N_FEATS,
    NOWHERE,
    K,
    TD3Agent,
    masked_softmax_expectation,
    pair_mask,
    pair_mask_np,
    sample_logits,
    sample_masked,
    single,
)
from policies.networks import PointNet2, Squash, mlp
from sgmp_bench.primitives import PARAM_DIM

A_DIM = K * PARAM_DIM + K  # all primitives' parameters, then K logits (all in (-1, 1))
LOGIT_SCALE = 3.0


class PointActor(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg)
        self.head = mlp((cfg.point_dim, cfg.head_hidden, A_DIM), last_act=False)
        self.squash = Squash()

    def forward(self, ob):
        return self.squash(self.head(self.backbone(ob.pos, ob.feats, ob.geom)[0]))  # (B, N, A)


class PointCritic(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg)
        h = cfg.head_hidden
        self.heads = nn.ModuleList(
            [mlp((cfg.point_dim + A_DIM, h, h, 1), last_act=False) for _ in range(2)]
        )

    def features(self, ob):
        return self.backbone(ob.pos, ob.feats, ob.geom)[0]

    def q(self, f, a, twin: int):  # f (..., D), a (..., A) -> (...)
        return self.heads[twin](torch.cat([f, a], -1))[..., 0]


def _point_mask(ob) -> torch.Tensor:
    """A point is selectable when some admissible primitive can use it."""
    return pair_mask(ob).any(-1)


class HacmanLogit(TD3Agent):
    name = "hacman_logit"
    default_hyper = {"actor_update_interval": 1, "target_update_interval": 1}
    cont_dim = A_DIM

    def build(self) -> None:
        self.actor = PointActor(self.cfg)
        self.critic = PointCritic(self.cfg)

    def q_taken(self, ob, k, i, cont):
        fi = self.critic.features(ob)[torch.arange(len(i)), i]
        return self.critic.q(fi, cont, 0), self.critic.q(fi, cont, 1)

    def target_value(self, ob):
        a = self.smoothed(self.actor_target(ob))
        f = self.critic_target.features(ob)
        q = torch.minimum(self.critic_target.q(f, a, 0), self.critic_target.q(f, a, 1))
        return masked_softmax_expectation(q, _point_mask(ob), self.hp.temperature)

    def actor_objective(self, ob):
        q = self.critic.q(self.critic.features(ob), self.actor(ob), 0)
        m = _point_mask(ob).float()
        return (q * m).sum(1) / m.sum(1).clamp(min=1)

    @torch.no_grad()
    def act(self, obs, explore: bool):
        ob = single(obs, self.cfg, self.device)
        a = self.actor(ob)
        q = self.critic.q(self.critic.features(ob), a, 0)[0]
        i = sample_masked(
            q,
            _point_mask(ob)[0],
            self.hp.temperature,
            self.hp.epsilon,
            self.rng,
            greedy=not explore,
        )
        ai = a[0, i].cpu().numpy()
        if explore:
            ai = np.clip(ai + self.rng.normal(0, self.hp.action_noise, A_DIM), -1, 1)
        pm = pair_mask_np(obs)
        allowed = pm[i] | (pm.any(0) & NOWHERE)
        # the primitive is drawn from the point's logits (no epsilon: that is the location's)
        k = sample_logits(
            ai[K * PARAM_DIM :], allowed, LOGIT_SCALE, 0.0, self.rng, greedy=not explore
        )
        params = ai[k * PARAM_DIM : (k + 1) * PARAM_DIM].astype(np.float32)
        return {"primitive": k, "point": int(i), "params": params}, ai.astype(np.float32)

    def random_action(self, obs):
        pm = pair_mask_np(obs)
        pts = np.flatnonzero(pm.any(1))
        i = int(self.rng.choice(pts))
        allowed = np.flatnonzero(pm[i] | (pm.any(0) & NOWHERE))
        k = int(self.rng.choice(allowed))
        ai = self.rng.uniform(-1, 1, A_DIM).astype(np.float32)
        return {"primitive": k, "point": i, "params": ai[k * PARAM_DIM : (k + 1) * PARAM_DIM]}, ai
