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
    FLOW,
    GROUNDING,
    N_FEATS,
    NOWHERE,
    PARAM_MASK,
    K,
    TD3Agent,
    canonical_params,
    far_from,
    grounded_slices,
    logit_target,
    margin_gap,
    masked_mse,
    masked_softmax_expectation,
    n_object_points,
    pair_mask,
    pair_mask_np,
    sample_logits,
    sample_masked,
    single,
    take_rows,
    uniform_pair,
    yaw_indices,
)
from policies.networks import PointNet2, Squash, min_of_heads, mlp
from sgmp_bench.primitives import PARAM_DIM

A_DIM = K * PARAM_DIM + K  # all primitives' parameters, then K logits (all in (-1, 1))
A_MASK = np.concatenate([PARAM_MASK.reshape(-1), np.ones(K)])  # unused parameters held at 0
LOGIT_SCALE = 3.0
# (K, A_DIM): what a demonstration of primitive k teaches the actor at its point: k's
# parameters and the logits
BC_MASK = np.stack(
    [
        np.r_[PARAM_MASK.reshape(-1) * (np.arange(K * PARAM_DIM) // PARAM_DIM == k), np.ones(K)]
        for k in range(K)
    ]
).astype(np.float32)
# the primitives of each grounding (a mask over K) and the first of them, whose points they share
_GROUNDING_GROUPS = tuple(
    (torch.as_tensor(GROUNDING == g), int(np.flatnonzero(GROUNDING == g)[0]))
    for g in dict.fromkeys(GROUNDING)
)


class PointActor(nn.Module):
    def __init__(self, cfg, norm: str):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg, norm, FLOW)
        self.head = mlp((cfg.point_dim, *cfg.heads, A_DIM), last_act=False)
        self.squash = Squash(torch.tensor(A_MASK, dtype=torch.float32), yaw_indices(PARAM_DIM))

    def features(self, ob):
        return self.backbone(ob.pos, ob.feats, ob.geom)[0]

    def act(self, f):  # f (..., D) -> (..., A)
        return self.squash(self.head(f))

    def forward(self, ob):
        return self.act(self.features(ob))  # (B, N, A)


class PointCritic(nn.Module):
    def __init__(self, cfg, norm: str):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg, norm, FLOW)
        self.heads = nn.ModuleList(
            [mlp((cfg.point_dim + A_DIM, *cfg.heads, 1), last_act=False) for _ in range(2)]
        )

    def features(self, ob):
        return self.backbone(ob.pos, ob.feats, ob.geom)[0]

    def q(self, f, a, twin: int):  # f (..., D), a (..., A) -> (...)
        return self.heads[twin](torch.cat([f, a], -1))[..., 0]

    def q_min(self, f, a):  # min(q(f, a, 0), q(f, a, 1))
        return min_of_heads(list(self.heads), torch.cat([f, a], -1))


def _point_mask(ob) -> torch.Tensor:
    """A point is selectable when some admissible primitive can use it."""
    return pair_mask(ob).any(-1)


class HacmanLogit(TD3Agent):
    name = "hacman_logit"
    default_hyper = {"actor_update_interval": 1, "target_update_interval": 1}
    cont_dim = A_DIM

    def build(self) -> None:
        self.actor = PointActor(self.cfg, self.hp.norm)
        self.critic = PointCritic(self.cfg, self.hp.norm)
        self.mask = torch.tensor(A_MASK, dtype=torch.float32, device=self.device)
        self.bc_mask = torch.tensor(BC_MASK, dtype=torch.float32, device=self.device)

    def q_taken(self, ob, k, i, cont):
        fi = self.critic.features(ob)[torch.arange(len(i)), i]
        return self.critic.q(fi, cont, 0), self.critic.q(fi, cont, 1)

    def target_value(self, ob):
        actor, critic = self.actor_target, self.critic_target
        fa, fc = actor.features(ob), critic.features(ob)
        b, n, _ = fa.shape
        q = fa.new_zeros(b, n)
        # only the selectable points of each row (object points when nothing is held, the
        # background and point 0 when something is): the rest is masked below
        slices = grounded_slices(n_object_points(ob), n)
        for ks, first in _GROUNDING_GROUPS:
            rows = torch.nonzero(ob.valid[:, ks].any(1)).flatten()
            if len(rows):
                sl = slices[first]
                a = self.smoothed(actor.act(fa[rows, sl]), self.mask)
                f = fc[rows, sl]
                q[rows, sl] = critic.q_min(f, a)
        return masked_softmax_expectation(q, _point_mask(ob), self.hp.temperature)

    def actor_objective(self, b):
        """-Q at the replayed point (as HACMan++'s default: the authors' per-point actor loss)."""
        rows = torch.arange(len(b.i))
        with torch.no_grad():
            fi = self.critic.features(b.obs)[rows, b.i]
        # the actor's head at the replayed points only (its loss reads nothing else)
        return self.critic.q(fi, self.actor.act(self.actor.features(b.obs)[rows, b.i]), 0)

    @torch.no_grad()
    def act(self, obs, explore: bool, arrays=None):
        ob = single(obs, self.cfg, self.device, arrays)
        a = self.actor(ob)
        if explore and self.rng.random() < self.hp.epsilon:  # primitive-first, as random_action
            i, k = uniform_pair(pair_mask_np(obs), self.rng)
            ai = self.explore_noise(a[0, i].cpu().numpy(), A_MASK)
            return self._env_action(k, i, ai), ai
        q = self.critic.q(self.critic.features(ob), a, 0)[0]
        i = sample_masked(
            q,
            _point_mask(ob)[0],
            self.hp.temperature,
            self.hp.epsilon,
            self.rng,
            greedy=not explore,
            shares=self.best_shares,
        )
        ai = a[0, i].cpu().numpy()
        if explore:
            ai = self.explore_noise(ai, A_MASK)
        pm = pair_mask_np(obs)
        allowed = pm[i] | (pm.any(0) & NOWHERE)
        # the primitive is drawn from the point's logits (no epsilon: that is the location's)
        k = sample_logits(
            ai[K * PARAM_DIM :], allowed, LOGIT_SCALE, 0.0, self.rng, greedy=not explore
        )
        return self._env_action(k, i, ai), ai.astype(np.float32)

    @staticmethod
    def _env_action(k: int, i: int, ai: np.ndarray) -> dict:
        params = ai[k * PARAM_DIM : (k + 1) * PARAM_DIM].astype(np.float32)
        return {"primitive": int(k), "point": int(i), "params": params}

    # ---- demonstrations ----------------------------------------------------------------------
    @torch.no_grad()
    def encode_action(self, obs, action):
        """The actor's own output at the demonstrated point with the demonstrated primitive's
        parameters and the logits replaced (the critic scores the point's whole vector)."""
        k, i = int(action["primitive"]), int(action["point"])
        a = self.actor(single(obs, self.cfg, self.device))[0, i].cpu().numpy()
        a[k * PARAM_DIM : (k + 1) * PARAM_DIM] = canonical_params(k, action["params"])
        a[K * PARAM_DIM :] = logit_target(k)
        return a.astype(np.float32)

    def bc_loss(self, b, n_demo: int, acted=None):
        ob = take_rows(b.obs, slice(0, n_demo))
        rows = torch.arange(n_demo)
        a = self.actor.act(self.actor.features(ob)[rows, b.i[:n_demo]])
        return masked_mse(a, b.cont[:n_demo], self.bc_mask[b.k[:n_demo]])

    def margin_loss(self, b, n_demo: int):
        ob = take_rows(b.obs, slice(0, n_demo))
        i = b.i[:n_demo]
        rows = torch.arange(n_demo)
        fc = self.critic.features(ob)
        with torch.no_grad():
            a = self.actor(ob)  # (B, N, A)
        others = _point_mask(ob) & far_from(ob.pos, i, self.hp.demo_radius)
        loss = fc.new_zeros(())
        for twin in (0, 1):
            q_demo = self.critic.q(fc[rows, i], b.cont[:n_demo], twin)
            q = self.critic.q(fc, a, twin)
            loss = loss + margin_gap(q, others, q_demo, self.hp.demo_margin)
        return loss

    def random_action(self, obs):
        """Primitive-first: an admissible primitive uniformly, then one of its points."""
        i, k = uniform_pair(pair_mask_np(obs), self.rng)
        ai = (self.rng.uniform(-1, 1, A_DIM) * A_MASK).astype(np.float32)
        return self._env_action(k, i, ai), ai
