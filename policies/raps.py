"""RAPS baseline: one global actor emits K logits and every primitive's parameters and
regressed location; a TD3 critic scores the whole vector. Execution takes the argmax of the
admissible logits (a softmax draw with epsilon-greedy while exploring)."""

from __future__ import annotations

import numpy as np
import torch

from policies.common import K, TD3Agent, sample_logits, single, snap_location, yaw_indices
from policies.pdqn import X_DIM, X_MASK, GlobalActor, GlobalCritic
from sgmp_bench.primitives import PARAM_DIM

A_DIM = K + K * X_DIM
A_MASK = np.concatenate([np.ones(K), X_MASK])  # logits, then P-DQN's parameter layout
LOGIT_SCALE = 3.0


class RAPS(TD3Agent):
    name = "raps"
    default_hyper = {"actor_update_interval": 1, "target_update_interval": 1}
    cont_dim = A_DIM

    def build(self) -> None:
        self.actor = GlobalActor(self.cfg, A_DIM, A_MASK, self.hp.norm, yaw_indices(X_DIM, K))
        self.critic = GlobalCritic(self.cfg, A_DIM, 1, self.hp.norm)
        self.mask = torch.tensor(A_MASK, dtype=torch.float32, device=self.device)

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
    def act(self, obs, explore: bool):
        a = self.actor(single(obs, self.cfg, self.device))[0].cpu().numpy()
        if explore:
            a = self.explore_noise(a, A_MASK)
        k = self._primitive(a[:K], obs["valid_primitives"].astype(bool), explore)
        return self._env_action(obs, k, a), a.astype(np.float32)

    def _env_action(self, obs, k: int, a: np.ndarray) -> dict:
        xk = a[K:].reshape(K, X_DIM)[k]
        i = snap_location(xk[PARAM_DIM:], k, obs)
        return {"primitive": int(k), "point": i, "params": xk[:PARAM_DIM].astype(np.float32)}

    def random_action(self, obs):
        a = (self.rng.uniform(-1, 1, A_DIM) * A_MASK).astype(np.float32)
        k = self._primitive(a[:K], obs["valid_primitives"].astype(bool), explore=True)
        return self._env_action(obs, k, a), a
