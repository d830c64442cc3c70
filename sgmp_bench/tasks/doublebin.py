"""DoubleBin: move the object to a 6D goal pose in the other bin (the paper's main task).

Reset: the object is dropped with a random orientation above a random point of a random bin and
settles. Goal: a pose in the opposite bin, either `se2` (same face up, random position and yaw)
or `se3` (a stable pose found by dropping the object there with a random orientation).
Reward: minus the mean distance between the object's model points at its pose and at the goal;
success when that distance is under `success_threshold` (0.03 m).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from sgmp_bench.backend import Backend
from sgmp_bench.objects import get_object, surface_points
from sgmp_bench.spec import CameraSpec, ObjectSpec, SceneSpec, quat_mul, yaw_quat
from sgmp_bench.tasks.base import Outcome, Pose, TaskBase, mean_distance, object_pose, settle

GoalMode = Literal["se2", "se3"]


@dataclass(frozen=True)
class DoubleBinConfig:
    object: str = "cube5"
    goal_mode: GoalMode = "se2"
    episode_length: int = 10
    success_threshold: float = 0.03
    bin_margin: float = 0.06  # keep start and goal positions this far from the walls
    drop_height: float = 0.05  # above the floor, plus half the object's largest dimension
    n_model_points: int = 256


class DoubleBinTask(TaskBase):
    """Reset distribution, goal, reward and success of DoubleBin-v0."""

    id = "DoubleBin-v0"

    def __init__(
        self,
        object: str = "cube5",
        goal_mode: GoalMode = "se2",
        episode_length: int = 10,
        success_threshold: float = 0.03,
    ):
        if goal_mode not in ("se2", "se3"):
            raise ValueError(f"goal_mode must be 'se2' or 'se3', got {goal_mode!r}")
        if episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        self.cfg = DoubleBinConfig(object, goal_mode, episode_length, success_threshold)
        self.object: ObjectSpec = get_object(object)
        # fixed model points (their own seed): the metric must not depend on the episode RNG
        self.model_points = surface_points(
            self.object, self.cfg.n_model_points, np.random.default_rng(12345)
        )
        self.goal: Pose | None = None
        self.start_bin = 0

    @property
    def episode_length(self) -> int:
        return self.cfg.episode_length

    def scene(self, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        return SceneSpec(objects=(self.object,), cameras=cameras)

    # ---- reset -------------------------------------------------------------------------------
    def _drop(
        self,
        backend: Backend,
        scene: SceneSpec,
        bin_idx: int,
        rng: np.random.Generator,
        quat: np.ndarray,
    ) -> Pose:
        b = scene.bins[bin_idx]
        lo, hi = b.inner_bounds(self.cfg.bin_margin)
        xy = rng.uniform(lo, hi)
        z = b.floor_z + self.cfg.drop_height + self.object.max_dimension / 2
        backend.set_object_pose(self.object.name, np.r_[xy, z], quat)
        settle(backend, self.object.name)
        return object_pose(backend, self.object.name)

    def reset(self, backend: Backend, scene: SceneSpec, rng: np.random.Generator) -> Pose:
        """Place the object, settle it and sample the goal. Returns the start pose."""
        self.start_bin = int(rng.integers(len(scene.bins)))
        goal_bin = 1 - self.start_bin
        q0 = _random_quat(rng)
        start = self._drop(backend, scene, self.start_bin, rng, q0)
        if self.cfg.goal_mode == "se2":
            b = scene.bins[goal_bin]
            lo, hi = b.inner_bounds(self.cfg.bin_margin)
            xy = rng.uniform(lo, hi)
            yaw = rng.uniform(-np.pi, np.pi)
            quat = np.asarray(quat_mul(yaw_quat(yaw), start.quat))
            z = start.pos[2] - scene.bins[self.start_bin].floor_z + b.floor_z
            self.goal = Pose(np.r_[xy, z], quat / np.linalg.norm(quat))
        else:
            snapshot = backend.save_state()
            self.goal = self._drop(backend, scene, goal_bin, rng, _random_quat(rng))
            backend.restore_state(snapshot)
        return start

    # ---- reward and success ------------------------------------------------------------------
    def distance(self, pose: Pose) -> float:
        """Mean model-point distance to the goal (metres)."""
        assert self.goal is not None, "reset() first"
        return mean_distance(self.model_points, pose, self.goal)

    def reward(self, pose: Pose) -> float:
        return -self.distance(pose)

    def success(self, pose: Pose) -> bool:
        return self.distance(pose) < self.cfg.success_threshold

    def goal_pose(self, backend: Backend) -> Pose:
        assert self.goal is not None, "reset() first"
        return self.goal

    def evaluate(self, backend: Backend, grasped: bool) -> Outcome:
        d = self.distance(object_pose(backend, self.object.name))
        return Outcome(-d, d < self.cfg.success_threshold, d)


def _random_quat(rng: np.random.Generator) -> np.ndarray:
    x, y, z, w = Rotation.random(random_state=rng).as_quat()
    return np.array([w, x, y, z])
