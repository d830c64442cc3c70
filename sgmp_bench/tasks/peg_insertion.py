"""PegInsertion: push a peg horizontally into the hole of a fixed box (the paper's simplified
ManiSkill2 PegInsertionSide-v0: no randomisation of the hole or of the peg's start pose, and
1 cm of extra clearance in the hole).

Scene: the bare table (no bins); a box with a square through-hole along world +x, built from four
static fixture boxes around the hole (its entrance face at x = `box_x`, the hole's axis at
y = `hole_y`, height `hole_height`); the peg, a `peg_length` x `peg_side` x `peg_side` box
(12 x 2.5 x 2.5 cm), lying on the table along x in line with the hole, its head (the +x end)
towards the box. The hole's side is `peg_side + clearance` (3.5 cm).
Reset: always the same start pose (`peg_x`, `hole_y`, resting on the table, yaw 0).
Goal pose: none (the paper's convention: the goal flow is zero).
Success: the peg's head is at least `insert_depth` (2.5 cm) past the hole's entrance, inside the
hole's cross-section, with the peg's axis within `max_tilt_deg` (15 degrees) of the hole's.
It need not be released (as in ManiSkill2).
Reward: ManiSkill2's staged dense reward (its grasp-orientation term dropped: the hand is always
top-down), shifted by its maximum (11), so non-positive and 0 at success: reach
1 - tanh(4 max(|tcp - grasp point| - 0.015, 0)) with the grasp point `grasp_offset` behind the
peg's centre; while grasped + 2, + pre-insertion 3 (1 - tanh(0.5 (dh + dc) + 4.5 max(dh, dc)))
where dh, dc are the distances of the head and of the centre from the hole's axis; when both
are under 1 cm + 3 and + insertion 2 (1 - tanh(5 |head - hole point at insert_depth|)).
Distance: how far the head is from the success depth plus its distance from the hole's axis.
Episode length: 6 primitives by default; the scripted solution takes 3 (grasp near the tail,
move_to in front of the hole with the head on its axis, move_delta along +x into it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sgmp_bench.backend import Backend
from sgmp_bench.spec import BoxSpec, CameraSpec, ObjectSpec, SceneSpec, quat_to_matrix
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
    place_resting,
    positive,
    return_range_clamp,
    tanh_reward,
    tcp_distance,
)


@dataclass(frozen=True)
class PegInsertionConfig(TaskConfig):
    """The options of PegInsertion-v0 (metres)."""

    peg_length: float = option(0.12, 0.04, 0.2)
    peg_side: float = option(0.025, 0.01, 0.06, "square cross-section (the hand opens 8 cm)")
    clearance: float = positive(0.01, 0.03, "hole side = peg_side + clearance")
    hole_height: float = positive(0.05, 0.3, "of the hole's axis above the table")
    hole_y: float = option(0.0, -0.2, 0.2)
    box_x: float = option(0.06, -0.1, 0.25, "the hole's entrance face")
    box_depth: float = positive(0.08, 0.2, "along the hole")
    wall: float = positive(0.025, 0.1, "of the box around the hole (sides and top)")
    peg_x: float = option(-0.16, -0.3, 0.2, "the peg's start centre")
    grasp_offset: float = option(0.03, 0.0, doc="the reward's grasp point behind the centre")
    insert_depth: float = positive(0.025, doc="success: head this far past the entrance")
    max_tilt_deg: float = option(15.0, 0.0, 89.9, "success: peg axis within this of the hole's")
    episode_length: int = EPISODE_LENGTH(6)

    def check(self) -> None:
        if self.insert_depth > self.box_depth:
            raise ValueError(
                f"insert_depth must be at most the box depth {self.box_depth} m, got "
                f"{self.insert_depth}"
            )
        if self.hole_height < (self.peg_side + self.clearance) / 2:
            raise ValueError(
                f"hole_height must be at least half the hole's side, got {self.hole_height}"
            )
        if self.grasp_offset > self.peg_length / 2:
            raise ValueError(
                f"grasp_offset must lie on the peg (at most {self.peg_length / 2}), got "
                f"{self.grasp_offset}"
            )
        if self.peg_x + self.peg_length / 2 >= self.box_x:
            raise ValueError(
                f"the peg must start in front of the box: peg_x + peg_length / 2 < box_x, got "
                f"{self.peg_x} + {self.peg_length / 2} >= {self.box_x}"
            )


class PegInsertionTask(TaskBase):
    """Fixed start, reward and success of PegInsertion-v0."""

    id = "PegInsertion-v0"
    Config = PegInsertionConfig
    REWARD_MAX = 11.0  # reach 1 + grasp 2 + pre-insertion 3 + aligned 3 + insertion 2

    def setup(self) -> None:
        c = self.cfg
        self.object: ObjectSpec = ObjectSpec(
            "object",
            (BoxSpec("peg_box", (c.peg_length, c.peg_side, c.peg_side)),),
            mass=0.08,
            category="peg",
        )
        self.hole_side = c.peg_side + c.clearance
        self.entrance = np.array([c.box_x, c.hole_y, c.hole_height])
        self.axis = np.array([1.0, 0.0, 0.0])

    def agent_defaults(self) -> dict[str, float]:
        """The authors' peg-insertion temperature (10); the TD target clamped to the return's
        range, [-11 x episode_length, 0]."""
        return {"temperature": 10.0, **return_range_clamp(self.REWARD_MAX, self.episode_length)}

    def fixtures(self) -> tuple[BoxSpec, ...]:
        """The box around the hole: below, above, and the two sides."""
        c, s = self.cfg, self.hole_side
        x = c.box_x + c.box_depth / 2
        width = s + 2 * c.wall
        below = c.hole_height - s / 2
        return (
            BoxSpec("hole_below", (c.box_depth, width, below), (x, c.hole_y, below / 2)),
            BoxSpec(
                "hole_above",
                (c.box_depth, width, c.wall),
                (x, c.hole_y, c.hole_height + s / 2 + c.wall / 2),
            ),
            BoxSpec(
                "hole_left",
                (c.box_depth, c.wall, s),
                (x, c.hole_y + s / 2 + c.wall / 2, c.hole_height),
            ),
            BoxSpec(
                "hole_right",
                (c.box_depth, c.wall, s),
                (x, c.hole_y - s / 2 - c.wall / 2, c.hole_height),
            ),
        )

    def scene(self, obj: ObjectSpec, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        return SceneSpec(bins=(), objects=(obj,), fixtures=self.fixtures(), cameras=cameras)

    def reset(self, backend: Backend, episode: Episode, rng: np.random.Generator) -> Placement:
        """The fixed start: the peg resting on the table in line with the hole (rng unused)."""
        xy = np.array([self.cfg.peg_x, self.cfg.hole_y])
        return Placement(place_resting(backend, episode.object, xy, 0.0))

    # ---- geometry ----------------------------------------------------------------------------
    def head(self, pose: Pose) -> np.ndarray:
        """World position of the peg's head (the centre of its +x end face)."""
        return pose.apply(np.array([[self.cfg.peg_length / 2, 0.0, 0.0]]))[0]

    def axis_offset(self, point: np.ndarray) -> float:
        """Distance of a world point from the hole's axis."""
        d = point - self.entrance
        return float(np.linalg.norm(d - (d @ self.axis) * self.axis))

    def depth(self, pose: Pose) -> float:
        """How far the head is past the entrance, along the hole's axis."""
        return float((self.head(pose) - self.entrance) @ self.axis)

    def inserted(self, pose: Pose) -> bool:
        head = self.head(pose)
        d = head - self.entrance
        lateral = np.abs(d[1:])  # the hole runs along x: y and z offsets within the hole
        tilt = math.degrees(math.acos(np.clip(quat_to_matrix(pose.quat)[:, 0] @ self.axis, -1, 1)))
        return bool(
            self.depth(pose) >= self.cfg.insert_depth
            and np.all(lateral <= self.hole_side / 2)
            and tilt <= self.cfg.max_tilt_deg
        )

    # ---- reward and success ------------------------------------------------------------------
    def evaluate(self, backend: Backend, episode: Episode, grasped: bool) -> Outcome:
        c = self.cfg
        pose = object_pose(backend, episode.object.name)
        head = self.head(pose)
        dh, dc = self.axis_offset(head), self.axis_offset(pose.pos)
        dist = max(c.insert_depth - self.depth(pose), 0.0) + dh
        if self.inserted(pose):
            return Outcome(0.0, True, 0.0)
        grasp_point = pose.apply(np.array([[-c.grasp_offset, 0.0, 0.0]]))[0]
        r = 1.0 - math.tanh(4.0 * max(tcp_distance(backend, grasp_point) - 0.015, 0.0))
        if grasped:
            r += 2.0
            r += 3.0 * (1.0 - math.tanh(0.5 * (dh + dc) + 4.5 * max(dh, dc)))
            if dh < 0.01 and dc < 0.01:
                goal_head = self.entrance + c.insert_depth * self.axis
                r += 3.0 + 2.0 * tanh_reward(float(np.linalg.norm(head - goal_head)), 5.0)
        return Outcome(min(r - self.REWARD_MAX, 0.0), False, dist)
