"""DoubleBin: move the object to a 6D goal pose in the other bin (the paper's main task).

Object: one named object (`cube5`, `block`, or any object of the set, e.g. `mug_03`), or an
object split (`train`, `unseen_instance`, `unseen_category`), from which every episode draws one
object uniformly and scales it by a factor drawn from `scale_range` (default [0.8, 1.2] for
splits, as the paper does; 1 for a named object).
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
from sgmp_bench.objects import SPLITS, get_object, scaled, split_objects, surface_points
from sgmp_bench.spec import CameraSpec, ObjectSpec, SceneSpec, quat_mul, yaw_quat
from sgmp_bench.tasks.base import Outcome, Pose, TaskBase, mean_distance, object_pose, settle
from sgmp_bench.tasks.common import check_episode_length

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
        scale_range: tuple[float, ...] = (),
    ):
        if goal_mode not in ("se2", "se3"):
            raise ValueError(f"goal_mode must be 'se2' or 'se3', got {goal_mode!r}")
        check_episode_length(episode_length)
        self.cfg = DoubleBinConfig(object, goal_mode, episode_length, success_threshold)
        self.pool = split_objects(object) if object in SPLITS else [object]
        for name in self.pool:
            get_object(name)  # an unknown name fails here, listing what exists
        if not scale_range:
            scale_range = (0.8, 1.2) if object in SPLITS else (1.0, 1.0)
        if len(scale_range) != 2 or not 0 < scale_range[0] <= scale_range[1]:
            raise ValueError(f"scale_range must be [lo, hi] with 0 < lo <= hi, got {scale_range}")
        self.scale_range = tuple(float(x) for x in scale_range)
        self._model: dict[str, np.ndarray] = {}
        self._extra_scale = 1.0
        self._use(self.pool[0], 1.0)
        self.goal: Pose | None = None
        self.start_bin = 0

    def _use(self, name: str, scale: float) -> None:
        """Make `name` at `scale` the episode's object (and its model points)."""
        if name not in self._model:
            # fixed model points (their own seed): the metric must not depend on the episode RNG
            self._model[name] = surface_points(
                get_object(name), self.cfg.n_model_points, np.random.default_rng(12345)
            )
        self.object_key = name
        self.scale = scale
        base = get_object(name)
        self.object: ObjectSpec = base if scale == 1.0 else scaled(base, scale)
        self.model_points = self._model[name] * scale

    @property
    def _fixed(self) -> bool:
        """One object at its own scale: `sample` draws nothing (no engine rebuild)."""
        return len(self.pool) == 1 and self.scale_range == (1.0, 1.0)

    def set_object_scale(self, factor: float) -> None:
        """A domain-randomisation factor on top of the task's own scale draw."""
        self._extra_scale = float(factor)
        if self._fixed:
            self._use(self.pool[0], self._extra_scale)

    def sample(self, rng: np.random.Generator) -> None:
        """Draw the episode's object (from the split) and scale."""
        if self._fixed:
            return
        name = self.pool[int(rng.integers(len(self.pool)))]
        lo, hi = self.scale_range
        self._use(name, float(rng.uniform(lo, hi)) * self._extra_scale)

    @property
    def episode_length(self) -> int:
        return self.cfg.episode_length

    def agent_defaults(self) -> dict[str, float]:
        """The authors' DoubleBin values: TD target in [-20, 0], temperature 0.1."""
        return {"td_min": -20.0, "td_max": 0.0, "temperature": 0.1}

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
