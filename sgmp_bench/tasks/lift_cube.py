"""LiftCube: pick up a 4 cm cube and lift it to a goal height (ManiSkill2 LiftCube-v0).

Scene: the bare table (no bins), one 4 cm cube (ManiSkill2's size).
Reset: the cube rests on a face at a uniformly random xy in a `spawn_half`-sided square around
the table centre (+-0.1 m) with a uniformly random yaw.
Success: the cube's centre is at least `goal_height` (0.2 m, the paper's goal height) above the
table. It does not have to be released (as in ManiSkill2).
Reward: ManiSkill2's staged dense reward shifted by its maximum (2.25), so it is non-positive
and 0 at success: reach 1 - tanh(5 |tcp - cube|) + grasped 0.25 + (if grasped) lift
min((z - edge / 2) / (goal_height - edge / 2), 1), minus 2.25; 0 at success. (The hand is
parked out of view whenever it holds nothing, so the reaching term matters only while holding.)
Distance: how far the centre still is below the goal height (metres).
Episode length: 3 primitives by default. One grasp lifts the cube by the grasp primitive's d3 =
0.15 m, to a centre height of about 0.17 m, short of the goal: the scripted solution is grasp,
then move_delta straight up (+0.1 m), with one step to spare for a missed grasp. (The paper
trains LiftCube with one-step episodes; its grasp primitive reached the goal height.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sgmp_bench.backend import Backend
from sgmp_bench.spec import CameraSpec, ObjectSpec, SceneSpec
from sgmp_bench.tasks.base import (
    Episode,
    Outcome,
    Placement,
    TaskBase,
    TaskConfig,
    object_pose,
    option,
)
from sgmp_bench.tasks.common import (
    EPISODE_LENGTH,
    cube,
    place_resting,
    positive,
    return_range_clamp,
    tanh_reward,
    tcp_distance,
)


@dataclass(frozen=True)
class LiftCubeConfig(TaskConfig):
    """The options of LiftCube-v0 (metres)."""

    cube_size: float = option(0.04, 0.02, 0.07, "edge length (the hand opens 8 cm)")
    goal_height: float = positive(0.2, 0.45, "cube centre above the table for success")
    spawn_half: float = positive(0.1, 0.3, "start xy uniform in [-spawn_half, spawn_half]^2")
    episode_length: int = EPISODE_LENGTH(3)

    def check(self) -> None:
        if self.goal_height <= self.cube_size:
            raise ValueError(
                f"goal_height must exceed cube_size, got {self.goal_height} <= {self.cube_size}"
            )


class LiftCubeTask(TaskBase):
    """Reset distribution, reward and success of LiftCube-v0."""

    id = "LiftCube-v0"
    Config = LiftCubeConfig
    REWARD_MAX = 2.25  # reach 1 + grasp 0.25 + lift 1

    def setup(self) -> None:
        self.object: ObjectSpec = cube("object", self.cfg.cube_size)

    def agent_defaults(self) -> dict[str, float]:
        """Temperature 1.5 and the TD target clamped to the return's exact range, [-2.25 x
        episode_length, 0]. The authors' LiftCube is one step long and uses 5, which there only
        shapes exploration (a one-step target never bootstraps); here, three steps long, the
        target's softmax(Q / 5) over ~64 points is close to their mean and the critic sank to
        the value of a random grasp (measured). 1.5 is their StackCube temperature (2 for
        rewards of up to 3 per step after its 0.2 scale) for LiftCube's 2.25 per step."""
        return {"temperature": 1.5, **return_range_clamp(self.REWARD_MAX, self.episode_length)}

    def scene(self, obj: ObjectSpec, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        return SceneSpec(bins=(), objects=(obj,), cameras=cameras)

    def reset(self, backend: Backend, episode: Episode, rng: np.random.Generator) -> Placement:
        h = self.cfg.spawn_half
        xy = rng.uniform(-h, h, 2)
        yaw = float(rng.uniform(0.0, 2 * np.pi))
        return Placement(place_resting(backend, episode.object, xy, yaw))

    def evaluate(self, backend: Backend, episode: Episode, grasped: bool) -> Outcome:
        pose = object_pose(backend, episode.object.name)
        z = float(pose.pos[2])
        if z >= self.cfg.goal_height:
            return Outcome(0.0, True, 0.0)
        half = self.cfg.cube_size / 2
        r = tanh_reward(tcp_distance(backend, pose.pos), 5.0)
        if grasped:
            r += 0.25 + min(max(z - half, 0.0) / (self.cfg.goal_height - half), 1.0)
        return Outcome(min(r - self.REWARD_MAX, 0.0), False, self.cfg.goal_height - z)
