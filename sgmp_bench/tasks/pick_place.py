"""PickPlace: move one object from a large bin into its own small container (robosuite
PickPlace, single-object mode with a random object).

Scene: a large bin (inner 0.36 x 0.20 x 0.06 m, centred at y = -0.12) and four small containers
(inner 0.10 x 0.10 x 0.05 m) in a row at y = +0.17, x = -0.18, -0.06, 0.06, 0.18; one object,
drawn per episode in `sample` (the default, `object: random`; the env rebuilds the engine
when the drawn object changes) or fixed with the option `object`: a 5 cm `cube`, a 7 x 4 x 4
cm `box`, a `can` (a 16-sided prism, radius 2.75 cm, 7 cm tall) or a 5.5 x 5.5 x 9 cm `milk`
carton. Container i is the goal of object i in that order.
Reset: the object stands upright with a uniformly random yaw at a uniformly random xy of the
large bin's floor, `bin_margin` (0.06 m) from its walls, and settles.
Goal pose (goal flow): the container's centre at the object's resting height, in the object's
current orientation (robosuite's task has no goal orientation; the paper keeps the start's).
Success: the object's centre is inside the container's inner bounds (xy), its lowest point is
below the container's rim, and it is not grasped.
Reward: robosuite's staged dense reward, max(reach, grasp, lift, hover), minus its maximum (1)
so it is non-positive and 0 at success: reach 0.1 (1 - tanh(10 |tcp - object|)); grasp 0.35
while grasped; lift (while grasped) 0.35 + 0.15 (1 - tanh(15 max(z_lift - z, 0))) with z_lift
0.1 m above the rims; hover 0.5 + 0.2 (1 - tanh(10 d)) when the object is within a quarter of
the container's size of its centre (d = horizontal distance), lift + 0.2 (1 - tanh(10 d))
otherwise. Success scores 1.
Distance: the object's horizontal distance from its container's centre (metres); 0 at success.
Episode length: 10 primitives by default; the scripted solution takes about 4 (grasp; a turn
so that the travel runs across the fingers' closing axis; move_to, or a few move_deltas, until
the object's bottom is 1 cm above the rim at its container's centre; open_gripper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sgmp_bench.backend import Backend
from sgmp_bench.spec import (
    BinSpec,
    BoxSpec,
    CameraSpec,
    ConvexPartSpec,
    ObjectSpec,
    SceneSpec,
    quat_to_matrix,
)
from sgmp_bench.tasks.base import Outcome, Pose, TaskBase, object_pose
from sgmp_bench.tasks.common import (
    ROBOSUITE_TD_CLAMP,
    check_episode_length,
    check_positive,
    place_resting,
    tanh_reward,
    tcp_distance,
)


def _can(radius: float = 0.0275, height: float = 0.07, sides: int = 16) -> ConvexPartSpec:
    a = np.arange(sides) * 2 * np.pi / sides
    ring = [(radius * math.cos(t), radius * math.sin(t)) for t in a]
    verts = tuple((x, y, z) for z in (-height / 2, height / 2) for x, y in ring)
    return ConvexPartSpec("can_hull", verts)


OBJECTS: dict[str, ObjectSpec] = {
    "cube": ObjectSpec(
        "object", (BoxSpec("cube_box", (0.05, 0.05, 0.05)),), mass=0.1, category="cube"
    ),
    "box": ObjectSpec(
        "object", (BoxSpec("box_box", (0.07, 0.04, 0.04)),), mass=0.1, category="box"
    ),
    "can": ObjectSpec("object", (), (_can(),), mass=0.1, category="can"),
    "milk": ObjectSpec(
        "object", (BoxSpec("milk_box", (0.055, 0.055, 0.09)),), mass=0.1, category="milk"
    ),
}
OBJECT_NAMES = tuple(OBJECTS)  # container i is the goal of OBJECT_NAMES[i]


@dataclass(frozen=True)
class PickPlaceConfig:
    """Defaults of PickPlace-v0 (metres)."""

    object: str = "random"  # drawn per episode; or one of OBJECT_NAMES
    bin_center: tuple[float, float] = (0.0, -0.12)
    bin_inner: tuple[float, float, float] = (0.36, 0.20, 0.06)
    container_y: float = 0.17
    container_xs: tuple[float, ...] = (-0.18, -0.06, 0.06, 0.18)
    container_inner: tuple[float, float, float] = (0.10, 0.10, 0.05)
    bin_margin: float = 0.06  # start positions this far from the large bin's walls
    lift_clearance: float = 0.1  # the lift stage's target: this far above the rims
    episode_length: int = 10


class PickPlaceTask(TaskBase):
    """Object draw, reset distribution, goal, reward and success of PickPlace-v0."""

    id = "PickPlace-v0"
    REWARD_MAX = 1.0

    def __init__(
        self,
        object: str = "random",
        episode_length: int = PickPlaceConfig.episode_length,
        bin_margin: float = PickPlaceConfig.bin_margin,
    ):
        if object != "random" and object not in OBJECTS:
            raise ValueError(
                f"object must be one of {', '.join(OBJECT_NAMES)} or 'random' (drawn per "
                f"episode), got {object!r}"
            )
        check_episode_length(episode_length)
        check_positive(bin_margin=bin_margin)
        c = PickPlaceConfig(object=object, episode_length=episode_length, bin_margin=bin_margin)
        if 2 * bin_margin >= min(c.bin_inner[:2]):
            raise ValueError(
                f"bin_margin must leave room in the bin (under {min(c.bin_inner[:2]) / 2} m), "
                f"got {bin_margin}"
            )
        self.cfg = c
        self.big_bin = BinSpec("bin", c.bin_center, c.bin_inner)
        self.containers = tuple(
            BinSpec(f"container{i}", (x, c.container_y), c.container_inner)
            for i, x in enumerate(c.container_xs)
        )
        self.object_name = OBJECT_NAMES[0] if object == "random" else object
        self.object: ObjectSpec = OBJECTS[self.object_name]

    @property
    def episode_length(self) -> int:
        return self.cfg.episode_length

    def agent_defaults(self) -> dict[str, float]:
        """The authors' robosuite TD-target clamp, [-50, 0]."""
        return dict(ROBOSUITE_TD_CLAMP)

    @property
    def target(self) -> int:
        """Index of the current object's container."""
        return OBJECT_NAMES.index(self.object_name)

    @property
    def container(self) -> BinSpec:
        return self.containers[self.target]

    def sample(self, rng: np.random.Generator) -> None:
        """Draw the episode's object (unless fixed by the `object` option)."""
        if self.cfg.object == "random":
            self.object_name = OBJECT_NAMES[int(rng.integers(len(OBJECT_NAMES)))]
            self.object = OBJECTS[self.object_name]

    def scene(self, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        return SceneSpec(
            bins=(self.big_bin, *self.containers), objects=(self.object,), cameras=cameras
        )

    def reset(self, backend: Backend, scene: SceneSpec, rng: np.random.Generator) -> Pose:
        lo, hi = self.big_bin.inner_bounds(self.cfg.bin_margin)
        xy = rng.uniform(lo, hi)
        yaw = float(rng.uniform(0.0, 2 * np.pi))
        return place_resting(backend, self.object, xy, yaw, support_z=self.big_bin.floor_z)

    # ---- goal, reward and success ------------------------------------------------------------
    def lowest_offset(self, pose: Pose) -> float:
        """Height of the object's centre above its lowest point, in its current orientation."""
        z = self.object.local_vertices() @ quat_to_matrix(pose.quat)[2]
        return float(-z.min())

    def goal_pose(self, backend: Backend) -> Pose:
        """The container's centre, the object resting on its floor in its current orientation."""
        pose = object_pose(backend, self.object.name)
        c = self.container
        z = c.floor_z + self.lowest_offset(pose)
        return Pose(np.array([*c.center_xy, z]), pose.quat)

    def inside(self, pose: Pose) -> bool:
        """Centre within the container's inner bounds and lowest point below its rim."""
        c = self.container
        lo, hi = c.inner_bounds()
        rim = c.inner_size[2]
        low = pose.pos[2] - self.lowest_offset(pose)
        return bool(np.all(pose.pos[:2] > lo) and np.all(pose.pos[:2] < hi) and low < rim)

    def evaluate(self, backend: Backend, grasped: bool) -> Outcome:
        pose = object_pose(backend, self.object.name)
        c = self.container
        d = float(np.linalg.norm(pose.pos[:2] - np.asarray(c.center_xy)))
        if self.inside(pose) and not grasped:
            return Outcome(0.0, True, 0.0)
        reach = 0.1 * tanh_reward(tcp_distance(backend, pose.pos), 10.0)
        grasp = 0.35 if grasped else 0.0
        lift = 0.0
        if grasped:
            rims = max(b.inner_size[2] for b in (self.big_bin, *self.containers))
            z_lift = rims + self.cfg.lift_clearance
            lift = 0.35 + 0.15 * tanh_reward(z_lift - pose.pos[2], 15.0)
        near = np.all(
            np.abs(pose.pos[:2] - np.asarray(c.center_xy)) < np.asarray(c.inner_size[:2]) / 4
        )
        hover = (0.5 if near else lift) + 0.2 * tanh_reward(d, 10.0)
        r = max(reach, grasp, lift, hover)
        return Outcome(min(r - self.REWARD_MAX, 0.0), False, d)
