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
from typing import Literal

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
from sgmp_bench.tasks.base import (
    Episode,
    Outcome,
    Placement,
    Pose,
    TaskBase,
    TaskConfig,
    object_pose,
    option,
)
from sgmp_bench.tasks.common import (
    EPISODE_LENGTH,
    ROBOSUITE_TD_CLAMP,
    place_resting,
    positive,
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
class PickPlaceConfig(TaskConfig):
    """The options of PickPlace-v0 (metres)."""

    object: Literal["random", "cube", "box", "can", "milk"] = option(
        "random", doc="drawn per episode, or one of the four"
    )
    bin_center: tuple[float, float] = option((0.0, -0.12), -0.3, 0.3)
    bin_inner: tuple[float, float, float] = positive((0.36, 0.20, 0.06), 0.6)
    container_y: float = option(0.17, -0.3, 0.3)
    # container i is the goal of the i-th object (cube, box, can, milk)
    container_xs: tuple[float, ...] = option((-0.18, -0.06, 0.06, 0.18), -0.3, 0.3)
    container_inner: tuple[float, float, float] = positive((0.10, 0.10, 0.05), 0.3)
    bin_margin: float = positive(0.06, doc="start positions this far from the large bin's walls")
    lift_clearance: float = positive(0.1, doc="the lift stage's target above the rims")
    episode_length: int = EPISODE_LENGTH(10)

    def check(self) -> None:
        if len(self.container_xs) != len(OBJECT_NAMES):
            raise ValueError(
                f"container_xs must give {len(OBJECT_NAMES)} positions (one per object: "
                f"{', '.join(OBJECT_NAMES)}), got {self.container_xs}"
            )
        if 2 * self.bin_margin >= min(self.bin_inner[:2]):
            raise ValueError(
                f"bin_margin must leave room in the bin (under {min(self.bin_inner[:2]) / 2} m), "
                f"got {self.bin_margin}"
            )


class PickPlaceTask(TaskBase):
    """Object draw, reset distribution, goal, reward and success of PickPlace-v0."""

    id = "PickPlace-v0"
    Config = PickPlaceConfig
    REWARD_MAX = 1.0

    def setup(self) -> None:
        c = self.cfg
        self.big_bin = BinSpec("bin", c.bin_center, c.bin_inner)
        self.containers = tuple(
            BinSpec(f"container{i}", (x, c.container_y), c.container_inner)
            for i, x in enumerate(c.container_xs)
        )

    def agent_defaults(self) -> dict[str, float]:
        """The authors' robosuite TD-target clamp, [-50, 0]."""
        return dict(ROBOSUITE_TD_CLAMP)

    def container(self, episode: Episode) -> BinSpec:
        """The episode's object's container."""
        return self.containers[OBJECT_NAMES.index(episode.object_key)]

    def draw(self, rng: np.random.Generator | None, object_scale: float):
        """The episode's object (unless fixed by the `object` option; without an `rng`, the
        first)."""
        name = self.cfg.object
        if name == "random":
            i = 0 if rng is None else int(rng.integers(len(OBJECT_NAMES)))
            name = OBJECT_NAMES[i]
        return name, OBJECTS[name], {}

    def scene(self, obj: ObjectSpec, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        return SceneSpec(bins=(self.big_bin, *self.containers), objects=(obj,), cameras=cameras)

    def reset(self, backend: Backend, episode: Episode, rng: np.random.Generator) -> Placement:
        lo, hi = self.big_bin.inner_bounds(self.cfg.bin_margin)
        xy = rng.uniform(lo, hi)
        yaw = float(rng.uniform(0.0, 2 * np.pi))
        return Placement(
            place_resting(backend, episode.object, xy, yaw, support_z=self.big_bin.floor_z)
        )

    # ---- goal, reward and success ------------------------------------------------------------
    @staticmethod
    def lowest_offset(obj: ObjectSpec, pose: Pose) -> float:
        """Height of the object's centre above its lowest point, in its current orientation."""
        z = obj.local_vertices() @ quat_to_matrix(pose.quat)[2]
        return float(-z.min())

    def goal_pose(self, backend: Backend, episode: Episode) -> Pose:
        """The container's centre, the object resting on its floor in its current orientation."""
        pose = object_pose(backend, episode.object.name)
        c = self.container(episode)
        z = c.floor_z + self.lowest_offset(episode.object, pose)
        return Pose(np.array([*c.center_xy, z]), pose.quat)

    def inside(self, episode: Episode, pose: Pose) -> bool:
        """Centre within the container's inner bounds and lowest point below its rim."""
        c = self.container(episode)
        lo, hi = c.inner_bounds()
        rim = c.inner_size[2]
        low = pose.pos[2] - self.lowest_offset(episode.object, pose)
        return bool(np.all(pose.pos[:2] > lo) and np.all(pose.pos[:2] < hi) and low < rim)

    def evaluate(self, backend: Backend, episode: Episode, grasped: bool) -> Outcome:
        pose = object_pose(backend, episode.object.name)
        c = self.container(episode)
        d = float(np.linalg.norm(pose.pos[:2] - np.asarray(c.center_xy)))
        if self.inside(episode, pose) and not grasped:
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
