"""Door: open a hinged door that has a turning handle (the paper's Door Opening task, rebuilt).

The door is an articulation described once (`ArticulationSpec`) and built by every engine: a
panel on a vertical hinge at its -y edge and a lever handle on its +x face (the side the front
camera sees), turning about the door's normal. The door is low (8 cm), so the hand's palm passes
over it and only the fingers meet it; it opens away from the cameras (towards -x), and a joint
limit at 0 is the closed stop. Two posts stand beside the door edges.

Reset: door angle uniform in [0, `start_angle_max`], handle angle uniform in its limits.
Goal: none (the goal pose is the current pose, so the goal flow is zero, as in the paper).
Reward: -(remaining angle to the threshold) / threshold, in [-1, 0]; 0 once open.
Success: door angle >= `open_angle` (0.3 rad, robosuite's threshold).
Episode length 5. There is no latch: the handle turns but does not hold the door shut.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sgmp_bench.backend import Backend
from sgmp_bench.spec import (
    ArticulationSpec,
    BoxSpec,
    CameraSpec,
    LinkSpec,
    ObjectSpec,
    SceneSpec,
)
from sgmp_bench.tasks.base import Outcome, Pose, TaskBase, object_pose
from sgmp_bench.tasks.common import ROBOSUITE_TD_CLAMP, check_episode_length


@dataclass(frozen=True)
class DoorConfig:
    episode_length: int = 5
    open_angle: float = 0.3  # radians
    start_angle_max: float = 0.05
    width: float = 0.19  # panel, along y
    height: float = 0.075
    thickness: float = 0.015
    hinge_xy: tuple[float, float] = (0.0, -0.10)
    mass: float = 0.4
    damping: float = 0.05


class DoorTask(TaskBase):
    """Reset distribution, reward and success of Door-v0."""

    id = "Door-v0"

    def __init__(self, episode_length: int = 5, open_angle: float = 0.3):
        check_episode_length(episode_length)
        if not 0.0 < open_angle < 1.5:
            raise ValueError(f"open_angle must be in (0, 1.5) radians, got {open_angle}")
        self.cfg = DoorConfig(episode_length=episode_length, open_angle=open_angle)
        self.articulation = self._articulation()
        door = self.articulation.links[0]
        # the manipulated "object": the door's geometry; the env's object name means the whole
        # articulation (panel and handle) in segmentation, contacts and pose
        self.object = ObjectSpec(
            "door", boxes=door.boxes + self.articulation.links[1].boxes, category="door"
        )

    @property
    def episode_length(self) -> int:
        return self.cfg.episode_length

    def agent_defaults(self) -> dict[str, float]:
        """The authors' robosuite TD-target clamp, [-50, 0]."""
        return dict(ROBOSUITE_TD_CLAMP)

    def _articulation(self) -> ArticulationSpec:
        c = self.cfg
        t = c.thickness
        panel = BoxSpec("door_panel", (t, c.width, c.height), (0.0, c.width / 2 + 0.005, 0.0))
        # the handle's hub sits on the +x face near the free edge, half way up
        hub = (t / 2 + 0.025, c.width - 0.035, 0.0)
        handle = LinkSpec(
            "door_handle",
            parent="door",
            joint_pos=hub,
            axis=(1.0, 0.0, 0.0),
            boxes=(
                BoxSpec("door_handle_lever", (0.012, 0.07, 0.014)),  # centred: no gravity torque
                BoxSpec("door_handle_stem", (0.025, 0.012, 0.012), (-0.0125, 0.0, 0.0)),
            ),
            mass=0.05,
            limits=(-0.8, 0.8),
            damping=0.01,
        )
        door = LinkSpec(
            "door",
            parent=None,
            joint_pos=(0.0, 0.0, 0.0),
            axis=(0.0, 0.0, 1.0),
            boxes=(panel,),
            mass=c.mass,
            limits=(0.0, 1.5),
            damping=c.damping,
        )
        x, y = c.hinge_xy
        return ArticulationSpec("door", (x, y, 0.006 + c.height / 2), (door, handle))

    def scene(self, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        c = self.cfg
        x, y = c.hinge_xy
        post = (0.02, 0.02, c.height + 0.03)
        z = post[2] / 2
        fixtures = (
            BoxSpec("doorframe_hinge", post, (x - 0.02, y - 0.012, z)),
            BoxSpec("doorframe_stop", post, (x - 0.02, y + c.width + 0.027, z)),
        )
        return SceneSpec(
            bins=(),
            objects=(),
            articulations=(self.articulation,),
            fixtures=fixtures,
            cameras=cameras,
        )

    def reset(self, backend: Backend, scene: SceneSpec, rng: np.random.Generator) -> Pose:
        lo, hi = self.articulation.link("door_handle").limits
        backend.set_joint_position("door", float(rng.uniform(0.0, self.cfg.start_angle_max)))
        backend.set_joint_position("door_handle", float(rng.uniform(lo, hi)))
        backend.step(max(1, round(0.1 / backend.timestep)))
        return object_pose(backend, "door")

    def angle(self, backend: Backend) -> float:
        return backend.joint_position("door")

    def evaluate(self, backend: Backend, grasped: bool) -> Outcome:
        object_pose(backend, "door")  # a blown-up articulation raises here
        remaining = max(0.0, self.cfg.open_angle - self.angle(backend))
        return Outcome(-remaining / self.cfg.open_angle, remaining == 0.0, remaining)
