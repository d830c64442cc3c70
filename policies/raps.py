"""RAPS baseline: one global actor emits K logits and every primitive's parameters and
regressed location; a TD3 critic scores the whole vector. Execution takes the argmax of the
admissible logits (a softmax draw with epsilon-greedy while exploring)."""

from __future__ import annotations

import numpy as np
import torch

from policies.common import (
    K,
    TD3Agent,
    logit_target,
    masked_mse,
    sample_logits,
    single,
    snap_location,
    take_rows,
    yaw_indices,
)
from policies.pdqn import BLOCK_MASK, X_DIM, X_MASK, GlobalActor, GlobalCritic, demo_block
from sgmp_bench.primitives import PARAM_DIM

A_DIM = K + K * X_DIM
A_MASK = np.concatenate([np.ones(K), X_MASK])  # logits, then P-DQN's parameter layout
LOGIT_SCALE = 3.0
# (K, A_DIM): what a demonstration of primitive k teaches the actor: the logits, and k's block
BC_MASK = np.stack([np.r_[np.ones(K), BLOCK_MASK[k]] for k in range(K)]).astype(np.float32)


class RAPS(TD3Agent):
    name = "raps"
    default_hyper = {"actor_update_interval": 1, "target_update_interval": 1}
    cont_dim = A_DIM

    def build(self) -> None:
        self.actor = GlobalActor(self.cfg, A_DIM, A_MASK, self.hp.norm, yaw_indices(X_DIM, K))
        self.critic = GlobalCritic(self.cfg, A_DIM, 1, self.hp.norm)
        self.mask = torch.tensor(A_MASK, dtype=torch.float32, device=self.device)
        self.bc_mask = torch.tensor(BC_MASK, dtype=torch.float32, device=self.device)

    def q_taken(self, ob, k, i, cont):
        return tuple(q[:, 0] for q in self.critic(ob, cont))

    def target_value(self, ob):
        a = self.smoothed(self.actor_target(ob), self.mask)
        return torch.minimum(*self.critic_target(ob, a))[:, 0]

    def actor_objective(self, b):
        with torch.no_grad():
            g = self.critic.features(b.obs)
        return self.critic.q(g, self.actor(b.obs), 0)[:, 0]

    def _primitive(self, logits: np.ndarray, valid: np.ndarray, explore: bool) -> int:
        return sample_logits(
            logits, valid, LOGIT_SCALE, self.hp.epsilon, self.rng, greedy=not explore
        )

    @torch.no_grad()
    def act(self, obs, explore: bool, arrays=None):
        a = self.actor(single(obs, self.cfg, self.device, arrays))[0].cpu().numpy()
        if explore:
            a = self.explore_noise(a, A_MASK)
        k = self._primitive(a[:K], obs["valid_primitives"].astype(bool), explore)
        return self._env_action(obs, k, a), a.astype(np.float32)

    def _env_action(self, obs, k: int, a: np.ndarray) -> dict:
        xk = a[K:].reshape(K, X_DIM)[k]
        i = snap_location(xk[PARAM_DIM:], k, obs)
        return {"primitive": int(k), "point": i, "params": xk[:PARAM_DIM].astype(np.float32)}

    # ---- demonstrations ----------------------------------------------------------------------
    @torch.no_grad()
    def encode_action(self, obs, action):
        """The actor's own output with the logits set to the demonstrated primitive and its
        parameter block replaced (the critic scores the whole vector)."""
        k = int(action["primitive"])
        a = self.actor(single(obs, self.cfg, self.device))[0].cpu().numpy()
        a[:K] = logit_target(k)
        a[K + k * X_DIM : K + (k + 1) * X_DIM] = demo_block(obs, action)
        return a.astype(np.float32)

    def bc_loss(self, b, n_demo: int, acted=None):
        ob = take_rows(b.obs, slice(0, n_demo))
        return masked_mse(self.actor(ob), b.cont[:n_demo], self.bc_mask[b.k[:n_demo]])

    def margin_loss(self, b, n_demo: int):
        """One Q for the whole action: the actor's own action must score below the
        demonstrated one, by demo_margin where it picks another primitive."""
        ob = take_rows(b.obs, slice(0, n_demo))
        k = b.k[:n_demo]
        g = self.critic.features(ob)
        with torch.no_grad():
            a = self.actor(ob)
            logits = torch.where(ob.valid, a[:, :K], torch.full_like(a[:, :K], -torch.inf))
            other = logits.argmax(1) != k
        loss = g.new_zeros(())
        for twin in (0, 1):
            q_demo = self.critic.q(g, b.cont[:n_demo], twin)[:, 0]
            q = self.critic.q(g, a, twin)[:, 0]
            loss = loss + (q + self.hp.demo_margin * other - q_demo).clamp(min=0).mean()
        return loss

    def random_action(self, obs):
        a = (self.rng.uniform(-1, 1, A_DIM) * A_MASK).astype(np.float32)
        k = self._primitive(a[:K], obs["valid_primitives"].astype(bool), explore=True)
        return self._env_action(obs, k, a), a
