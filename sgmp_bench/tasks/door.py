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
from sgmp_bench.tasks.base import (
    Episode,
    Outcome,
    Placement,
    TaskBase,
    TaskConfig,
    object_pose,
    option,
)
from sgmp_bench.tasks.common import EPISODE_LENGTH, ROBOSUITE_TD_CLAMP, positive


@dataclass(frozen=True)
class DoorConfig(TaskConfig):
    """The options of Door-v0 (metres, radians, kg)."""

    episode_length: int = EPISODE_LENGTH(5)
    open_angle: float = positive(0.3, 1.49, "success: door angle at least this")
    start_angle_max: float = option(0.05, 0.0, 1.0, "start angle uniform in [0, this]")
    width: float = option(0.19, 0.08, 0.3, "panel, along y")
    height: float = option(0.075, 0.04, 0.09, "panel (the palm passes over the door)")
    thickness: float = option(0.015, 0.005, 0.04)
    hinge_xy: tuple[float, float] = option((0.0, -0.10), -0.3, 0.3)
    mass: float = positive(0.4, 5.0)
    damping: float = option(0.05, 0.0, 5.0, "of the hinge")

    def check(self) -> None:
        if self.start_angle_max >= self.open_angle:
            raise ValueError(
                f"start_angle_max must be under open_angle ({self.open_angle}), got "
                f"{self.start_angle_max}"
            )


class DoorTask(TaskBase):
    """Reset distribution, reward and success of Door-v0."""

    id = "Door-v0"
    Config = DoorConfig

    def setup(self) -> None:
        self.articulation = self._articulation()
        door = self.articulation.links[0]
        # the manipulated "object": the door's geometry; the env's object name means the whole
        # articulation (panel and handle) in segmentation, contacts and pose
        self.object = ObjectSpec(
            "door", boxes=door.boxes + self.articulation.links[1].boxes, category="door"
        )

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

    def scene(self, obj: ObjectSpec, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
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

    def reset(self, backend: Backend, episode: Episode, rng: np.random.Generator) -> Placement:
        lo, hi = self.articulation.link("door_handle").limits
        backend.set_joint_position("door", float(rng.uniform(0.0, self.cfg.start_angle_max)))
        backend.set_joint_position("door_handle", float(rng.uniform(lo, hi)))
        backend.step(max(1, round(0.1 / backend.timestep)))
        return Placement(object_pose(backend, "door"))

    def angle(self, backend: Backend) -> float:
        return backend.joint_position("door")

    def evaluate(self, backend: Backend, episode: Episode, grasped: bool) -> Outcome:
        object_pose(backend, "door")  # a blown-up articulation raises here
        remaining = max(0.0, self.cfg.open_angle - self.angle(backend))
        return Outcome(-remaining / self.cfg.open_angle, remaining == 0.0, remaining)
