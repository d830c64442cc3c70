"""StackCube: put the red cube on top of the green cube and let go (ManiSkill2 StackCube-v0).

Scene: the bare table (no bins), two 4 cm cubes: the red one is the manipulated object (named
"object"); the green one ("green") is a free object too, part of the observation's background.
Reset: both rest on a face at uniformly random xy in the +-0.1 m square, at least
`min_separation` (0.08 m) apart, with uniformly random yaws. The observation is cropped to that
square grown by 8 cm (`workspace`).
Goal pose (goal flow): the red cube resting centred on the green cube where that is now, in the
red cube's current orientation.
Success: the red cube rests on the green one -- horizontal offset of the centres at most
`xy_tolerance` (ManiSkill2's: half the cube's face diagonal + 5 mm, 0.033 m for 4 cm cubes),
height difference within `z_tolerance` (5 mm) of one cube edge -- is static (ManiSkill's
thresholds: under `static_speed` 1 cm/s and `static_spin` 0.5 rad/s) and is not grasped.
Reward: ManiSkill2's staged dense reward, shifted by its maximum (15), so it is non-positive and
0 at success. On top but still grasped: 10 + 2 * finger opening / full opening. Otherwise:
reach 1 - tanh(3 |tcp - red|), and while grasped + 1 + 2 (1 - tanh(5 |red - goal|)) - 3 * height
penalty (twice the amount the red cube is below its goal height or more than 2 cm above it).
Distance: |red centre - goal centre| (metres); 0 at success.
Episode length: 8 primitives by default; the scripted solution takes about 5 (grasp; a turn of
the hand so that the travel runs across the fingers' closing axis; move_to or move_delta to
just above the green cube; move_delta down; open_gripper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sgmp_bench.backend import Backend
from sgmp_bench.camera import PointCloudConfig
from sgmp_bench.spec import CameraSpec, ObjectSpec, SceneSpec
from sgmp_bench.tasks.base import (
    Episode,
    Outcome,
    Placement,
    Pose,
    TaskBase,
    TaskConfig,
    object_pose,
    option,
    settle,
)
from sgmp_bench.tasks.common import (
    EPISODE_LENGTH,
    cube,
    place_resting,
    positive,
    tanh_reward,
    tcp_distance,
)

# the crop narrows x and y to the spawn square; heights stay those of the default crop
_CLOUD_Z = (PointCloudConfig.workspace_lo[2], PointCloudConfig.workspace_hi[2])


def maniskill_xy_tolerance(cube_size: float) -> float:
    """ManiSkill2 StackCube-v0's horizontal success tolerance: |half_size[:2]| + 5 mm."""
    return cube_size / 2 * float(np.sqrt(2)) + 0.005


@dataclass(frozen=True)
class StackCubeConfig(TaskConfig):
    """The options of StackCube-v0 (metres)."""

    cube_size: float = option(0.04, 0.02, 0.07, "edge of both cubes (the hand opens 8 cm)")
    spawn_half: float = positive(0.1, 0.3, "start xy of both cubes in [-spawn_half, spawn_half]^2")
    min_separation: float = positive(0.08, doc="between the two start centres")
    # 0: ManiSkill2's tolerance for the cube size (half the face diagonal + 5 mm)
    xy_tolerance: float = option(0.0, 0.0, doc="success: red's horizontal offset from green")
    z_tolerance: float = positive(0.005, doc="success: |height difference - cube_size|")
    static_speed: float = positive(0.01, doc="success: red's speed under this (m/s)")
    static_spin: float = positive(0.5, doc="success: red's angular speed under this (rad/s)")
    episode_length: int = EPISODE_LENGTH(8)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.xy_tolerance == 0.0:
            object.__setattr__(self, "xy_tolerance", maniskill_xy_tolerance(self.cube_size))

    def check(self) -> None:
        if self.min_separation < self.cube_size * np.sqrt(2):
            raise ValueError(
                "min_separation must be at least cube_size * sqrt(2) = "
                f"{self.cube_size * np.sqrt(2):.3f} m so the cubes cannot overlap, got "
                f"{self.min_separation}"
            )
        if self.min_separation > self.spawn_half * 2:
            raise ValueError(
                f"min_separation {self.min_separation} cannot be met in a square of side "
                f"{2 * self.spawn_half}"
            )


class StackCubeTask(TaskBase):
    """Reset distribution, goal, reward and success of StackCube-v0."""

    id = "StackCube-v0"
    Config = StackCubeConfig
    REWARD_MAX = 15.0
    BASE_NAME = "green"
    WORKSPACE_MARGIN = 0.08  # the point cloud is cropped to the spawn square grown by this

    def setup(self) -> None:
        # the observation sees the table around the spawn square, not all of it: the green
        # cube's top is then ~5% of the background points instead of ~1%
        h, (z_lo, z_hi) = self.cfg.spawn_half + self.WORKSPACE_MARGIN, _CLOUD_Z
        self.workspace = ((-h, -h, z_lo), (h, h, z_hi))
        self.object: ObjectSpec = cube("object", self.cfg.cube_size)
        self.base: ObjectSpec = cube(self.BASE_NAME, self.cfg.cube_size)

    def agent_defaults(self) -> dict[str, float]:
        """The authors' StackCube values: reward x 0.2, TD target in [-20, 0], temperature 2."""
        return {"reward_scale": 0.2, "td_min": -20.0, "td_max": 0.0, "temperature": 2.0}

    def scene(self, obj: ObjectSpec, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        return SceneSpec(bins=(), objects=(obj, self.base), cameras=cameras)

    def reset(self, backend: Backend, episode: Episode, rng: np.random.Generator) -> Placement:
        h = self.cfg.spawn_half
        while True:
            red, green = rng.uniform(-h, h, (2, 2))
            if np.linalg.norm(red - green) >= self.cfg.min_separation:
                break
        yaws = rng.uniform(0.0, 2 * np.pi, 2)
        place_resting(backend, self.base, green, float(yaws[1]), settle_after=False)
        place_resting(backend, episode.object, red, float(yaws[0]))
        settle(backend, self.base.name)
        return Placement(
            object_pose(backend, episode.object.name),
            others={self.base.name: object_pose(backend, self.base.name)},
        )

    # ---- goal, reward and success ------------------------------------------------------------
    def goal_pose(self, backend: Backend, episode: Episode) -> Pose:
        """The red cube centred on the green one, in its current orientation."""
        red = object_pose(backend, episode.object.name)
        green = object_pose(backend, self.base.name)
        return Pose(green.pos + np.array([0.0, 0.0, self.cfg.cube_size]), red.quat)

    def on_top(self, red: Pose, green: Pose) -> bool:
        d = red.pos - green.pos
        return bool(
            np.linalg.norm(d[:2]) <= self.cfg.xy_tolerance
            and abs(d[2] - self.cfg.cube_size) <= self.cfg.z_tolerance
        )

    def static(self, backend: Backend, name: str) -> bool:
        lin, ang = backend.get_object_velocity(name)
        return bool(
            np.linalg.norm(lin) <= self.cfg.static_speed
            and np.linalg.norm(ang) <= self.cfg.static_spin
        )

    def evaluate(self, backend: Backend, episode: Episode, grasped: bool) -> Outcome:
        red = object_pose(backend, episode.object.name)
        green = object_pose(backend, self.base.name)
        goal = green.pos + np.array([0.0, 0.0, self.cfg.cube_size])
        dist = float(np.linalg.norm(red.pos - goal))
        if self.on_top(red, green):
            if not grasped and self.static(backend, episode.object.name):
                return Outcome(0.0, True, 0.0)
            _, width = backend.hand_state()
            r = 10.0 + 2.0 * float(np.clip(width / backend.scene.hand.finger_range, 0.0, 1.0))
            return Outcome(r - self.REWARD_MAX, False, dist)
        r = tanh_reward(tcp_distance(backend, red.pos), 3.0)
        if grasped:
            dz = goal[2] - red.pos[2]  # positive: below the goal height
            penalty = max(2.0 * dz, 0.0, 2.0 * (-0.02 - dz))
            r += 1.0 + 2.0 * tanh_reward(dist, 5.0) - 3.0 * penalty
        return Outcome(min(r - self.REWARD_MAX, 0.0), False, dist)
