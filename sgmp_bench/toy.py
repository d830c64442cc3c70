"""A known-optimum toy task with the benchmark's observation and action format (no simulator).

Each one-step episode scatters object and background points; a target location is marked
through the object points' goal flow (the vector from each point to the target). The optimum is
to choose the object point nearest the target with the right primitive: `grasp` when the target
lies in the upper half of the object layer (z > 2.5 cm above the background plane), `poke`
otherwise. (A rule of local geometry: the networks see positions relative to their neighbours,
not absolute positions, as in the authors' code.) Reward 1 for that, 0 otherwise. It is what
Stable-Baselines3's IdentityEnv is for a learner: proof that an agent can learn the mapping from
per-point features to a grounded discrete-continuous action.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from sgmp_bench.env import action_space, observation_space
from sgmp_bench.primitives import PARAM_DIM, PRIMITIVE_NAMES

POKE, GRASP = PRIMITIVE_NAMES.index("poke"), PRIMITIVE_NAMES.index("grasp")
Z_SPLIT = 0.025  # grasp above, poke below (object points lie 0-5 cm above the background)


class ToyPointEnv(gym.Env):
    def __init__(
        self, n_object_points: int = 48, n_background_points: int = 48, radius: float = 0.03
    ):
        self.n_obj, self.n_bg = n_object_points, n_background_points
        n = self.n_obj + self.n_bg
        self.radius = radius
        self.n_points = n
        self.observation_space = observation_space(n)
        self.action_space = action_space(n)
        self.task = None

    def _obs(self):
        obj = self.np_random.uniform([-0.1, -0.1, 0.0], [0.1, 0.1, 0.05], (self.n_obj, 3))
        bg = self.np_random.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.0], (self.n_bg, 3))
        self.target = obj[self.np_random.integers(self.n_obj)]
        pts = np.concatenate([obj, bg]).astype(np.float32)
        flow = np.zeros_like(pts)
        flow[: self.n_obj] = self.target - obj
        mask = np.r_[np.ones(self.n_obj), np.zeros(self.n_bg)].astype(np.float32)
        normals = np.tile(np.float32([0, 0, 1]), (len(pts), 1))
        self._pts = pts
        return {
            "points": pts,
            "normals": normals,
            "mask": mask,
            "goal_flow": flow,
            "valid_primitives": np.array([1, 1, 0, 0, 0], np.int8),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {"success": False}

    def optimal_action(self) -> dict:
        i = int(np.argmin(np.linalg.norm(self._pts[: self.n_obj] - self.target, axis=1)))
        k = GRASP if self.target[2] > Z_SPLIT else POKE
        return {"primitive": k, "point": i, "params": np.zeros(PARAM_DIM, np.float32)}

    def step(self, action):
        k, i = int(action["primitive"]), int(action["point"])
        right = GRASP if self.target[2] > Z_SPLIT else POKE
        near = i < self.n_obj and np.linalg.norm(self._pts[i] - self.target) <= self.radius
        success = bool(near and k == right)
        obs = self._obs()
        return (
            obs,
            float(success),
            True,
            False,
            {
                "success": success,
                "distance": 0.0,
                "invalid": None,
                "primitive": PRIMITIVE_NAMES[k],
                "sim_error": None,
            },
        )
