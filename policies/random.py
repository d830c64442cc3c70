"""Uniform over valid primitives, admissible points and parameters."""

from __future__ import annotations

import numpy as np

from policies.base import points_for
from sgmp_bench.primitives import PARAM_DIM, PRIMITIVES


class RandomPolicy:
    name = "random"

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, obs, env=None):
        valid = np.flatnonzero(obs["valid_primitives"])
        k = int(self.rng.choice(valid))
        pts = points_for(PRIMITIVES[k].grounding, obs["mask"])
        return {
            "primitive": k,
            "point": int(self.rng.choice(pts)),
            "params": self.rng.uniform(-1.0, 1.0, PARAM_DIM).astype(np.float32),
        }
