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
from sgmp_bench.spec import (
    BinSpec,
    CameraSpec,
    ObjectSpec,
    SceneSpec,
    quat_mul,
    quat_to_matrix,
    yaw_quat,
)
from sgmp_bench.tasks.base import (
    Episode,
    Outcome,
    Placement,
    Pose,
    TaskBase,
    TaskConfig,
    mean_distance,
    object_pose,
    option,
    settle,
)
from sgmp_bench.tasks.common import EPISODE_LENGTH, positive

GoalMode = Literal["se2", "se3"]


DROP_CLEARANCE = 0.005  # metres between a dropped object and the walls and floor at its start


@dataclass(frozen=True)
class DoubleBinConfig(TaskConfig):
    """The options of DoubleBin-v0 (metres)."""

    object: str = option("cube5", doc="an object of the set, or a split drawn from per episode")
    goal_mode: GoalMode = option("se2", doc="se2: same face up; se3: a stable pose dropped to")
    episode_length: int = EPISODE_LENGTH(10)
    success_threshold: float = positive(0.03, 0.5, "mean model-point distance for success")
    # [lo, hi] of the per-episode scale draw; empty: [0.8, 1.2] for a split, 1 for one object
    scale_range: tuple[float, ...] = option((), 0.05, 5.0)
    bin_margin: float = option(0.06, 0.0, 0.1, "start and goal positions this far from walls")
    drop_height: float = option(0.05, 0.0, 0.3, "above the floor, + half the largest dimension")
    n_model_points: int = option(256, 16, 100_000, "model points of the distance metric")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.scale_range:
            default = (0.8, 1.2) if self.object in SPLITS else (1.0, 1.0)
            object.__setattr__(self, "scale_range", default)

    def check(self) -> None:
        lo_hi = self.scale_range
        if lo_hi and (len(lo_hi) != 2 or not lo_hi[0] <= lo_hi[1]):
            raise ValueError(f"scale_range must be [lo, hi] with 0 < lo <= hi, got {list(lo_hi)}")
        for name in split_objects(self.object) if self.object in SPLITS else [self.object]:
            get_object(name)  # an unknown name fails here, listing what exists


class DoubleBinTask(TaskBase):
    """Reset distribution, goal, reward and success of DoubleBin-v0."""

    id = "DoubleBin-v0"
    Config = DoubleBinConfig
    scalable = True

    def setup(self) -> None:
        c = self.cfg
        self.pool = split_objects(c.object) if c.object in SPLITS else [c.object]
        self._model: dict[str, np.ndarray] = {}  # unit-scale model points, by object name

    def model_points(self, name: str) -> np.ndarray:
        """The object's fixed model points at unit scale (their own seed: the metric must not
        depend on the episode RNG)."""
        if name not in self._model:
            rng = np.random.default_rng(12345)
            self._model[name] = surface_points(get_object(name), self.cfg.n_model_points, rng)
        return self._model[name]

    def agent_defaults(self) -> dict[str, float]:
        """The authors' DoubleBin values: TD target in [-20, 0], temperature 0.1."""
        return {"td_min": -20.0, "td_max": 0.0, "temperature": 0.1}

    def draw(self, rng: np.random.Generator | None, object_scale: float):
        """The episode's object (from the split) and scale (times `object_scale`, a domain
        randomisation factor), with its model points. One object at its own scale draws
        nothing; without an `rng`, the nominal episode: the pool's first object at unit
        scale."""
        lo, hi = self.cfg.scale_range
        if rng is None or (len(self.pool) == 1 and (lo, hi) == (1.0, 1.0)):
            name, scale = self.pool[0], float(object_scale)
        else:
            name = self.pool[int(rng.integers(len(self.pool)))]
            scale = float(rng.uniform(lo, hi)) * float(object_scale)
        base = get_object(name)
        obj: ObjectSpec = base if scale == 1.0 else scaled(base, scale)
        return name, obj, {"model_points": self.model_points(name) * scale, "scale": scale}

    def scene(self, obj: ObjectSpec, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        return SceneSpec(objects=(obj,), cameras=cameras)

    # ---- reset -------------------------------------------------------------------------------
    def _drop(
        self,
        backend: Backend,
        episode: Episode,
        bin_idx: int,
        rng: np.random.Generator,
        quat: np.ndarray,
    ) -> Pose:
        obj, c = episode.object, self.cfg
        b = episode.scene.bins[bin_idx]
        pos = drop_position(obj, b, quat, rng, c.bin_margin, c.drop_height)
        backend.set_object_pose(obj.name, pos, quat)
        settle(backend, obj.name)
        return object_pose(backend, obj.name)

    def reset(self, backend: Backend, episode: Episode, rng: np.random.Generator) -> Placement:
        """Place the object in a random bin, settle it and draw the goal in the other one."""
        bins = episode.scene.bins
        start_bin = int(rng.integers(len(bins)))
        goal_bin = 1 - start_bin
        q0 = _random_quat(rng)
        start = self._drop(backend, episode, start_bin, rng, q0)
        if self.cfg.goal_mode == "se2":
            lo, hi = bins[goal_bin].inner_bounds(self.cfg.bin_margin)
            xy = rng.uniform(lo, hi)
            yaw = rng.uniform(-np.pi, np.pi)
            quat = np.asarray(quat_mul(yaw_quat(yaw), start.quat))
            z = start.pos[2] - bins[start_bin].floor_z + bins[goal_bin].floor_z
            goal = Pose(np.r_[xy, z], quat / np.linalg.norm(quat))
        else:
            snapshot = backend.save_state()
            goal = self._drop(backend, episode, goal_bin, rng, _random_quat(rng))
            backend.restore_state(snapshot)
        return Placement(start, goal)

    # ---- reward and success ------------------------------------------------------------------
    def distance(self, episode: Episode, pose: Pose) -> float:
        """Mean model-point distance to the episode's goal (metres)."""
        if episode.goal is None:
            raise ValueError("the episode has no goal yet: reset it first")
        return mean_distance(episode.data["model_points"], pose, episode.goal)

    def evaluate(self, backend: Backend, episode: Episode, grasped: bool) -> Outcome:
        d = self.distance(episode, object_pose(backend, episode.object.name))
        return Outcome(-d, d < self.cfg.success_threshold, d)


def drop_position(
    obj: ObjectSpec,
    b: BinSpec,
    quat: np.ndarray,
    rng: np.random.Generator,
    margin: float,
    drop_height: float,
) -> np.ndarray:
    """Where a reset drops `obj`, turned by `quat`, into bin `b`: xy uniform at least `margin`
    from the walls (the centre's), and the object's own extent clear of them; `drop_height` +
    half its largest dimension above the floor, its lowest point at least clear of it."""
    lo, hi = b.inner_bounds(margin)
    v = obj.local_vertices() @ quat_to_matrix(quat).T
    wall_lo, wall_hi = b.inner_bounds(0.0)
    lo = np.maximum(lo, wall_lo - v[:, :2].min(0) + DROP_CLEARANCE)
    hi = np.minimum(hi, wall_hi - v[:, :2].max(0) - DROP_CLEARANCE)
    wide = lo > hi  # wider than the bin allows: centred between the walls on that axis
    lo[wide] = hi[wide] = ((lo + hi) / 2)[wide]
    z = b.floor_z + max(drop_height + obj.max_dimension / 2, -v[:, 2].min() + DROP_CLEARANCE)
    return np.r_[rng.uniform(lo, hi), z]


def _random_quat(rng: np.random.Generator) -> np.ndarray:
    x, y, z, w = Rotation.random(random_state=rng).as_quat()
    return np.array([w, x, y, z])
