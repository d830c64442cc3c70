"""The Backend protocol: the only seam between the simulator-agnostic core and a physics engine.

A backend is built from a `SceneSpec` and answers a small set of physical questions. Everything
above it (camera maths, point clouds, primitives, grasped state, rewards) is written once.

Frames and units at this seam (see `sgmp_bench.spec`): world z up, table top at z = 0, metres,
radians, seconds, quaternions (w, x, y, z). Engines with other conventions convert inside their
module. Hand poses are TCP poses `(x, y, z, yaw)`; `width` is the opening of ONE finger in metres
(0 = closed, `HandSpec.finger_range` = fully open).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from sgmp_bench.spec import CameraSpec, SceneSpec


def unknown_group(name: str, groups) -> KeyError:
    """The error `in_contact` raises for a name that is no contact group."""
    return KeyError(f"no body group {name!r}; have {sorted(groups)}")


def headless_rendering(gl: str | None = None) -> None:
    """Environment for offscreen rendering without a display, set before the engine is imported:
    a private XDG_RUNTIME_DIR (silences Mesa's warning about a missing one) and, with `gl`
    ("egl"), MuJoCo's and PyOpenGL's platform unless the user chose one."""
    import os

    if gl is not None:
        os.environ.setdefault("MUJOCO_GL", gl)
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    if "XDG_RUNTIME_DIR" not in os.environ:
        rt = f"/tmp/sgmp-xdg-{os.getuid()}"
        os.makedirs(rt, mode=0o700, exist_ok=True)
        os.environ["XDG_RUNTIME_DIR"] = rt


class SimulationError(RuntimeError):
    """The engine produced an invalid state (NaN, explosion, object out of the world)."""


@runtime_checkable
class Backend(Protocol):
    """What every engine module implements. Construct with `Backend(scene: SceneSpec)`."""

    scene: SceneSpec
    name: str

    @property
    def timestep(self) -> float:
        """Physics timestep in seconds (from `scene.physics.timestep`)."""
        ...

    def step(self, n: int = 1) -> None:
        """Advance the physics by `n` timesteps with the current drive targets."""
        ...

    def set_hand_target(self, pose: np.ndarray, width: float) -> None:
        """Set the position-servo targets: TCP pose (4,) = (x, y, z, yaw) and finger opening."""
        ...

    def hand_state(self) -> tuple[np.ndarray, float]:
        """Measured TCP pose (4,) = (x, y, z, yaw) and the mean opening of the two fingers."""
        ...

    def teleport_hand(self, pose: np.ndarray, width: float) -> None:
        """Place the hand at `pose` with `width` at rest, and make that the drive target."""
        ...

    def get_object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position (3,) and orientation quaternion (4,) (w, x, y, z) of an object frame, or
        of an articulation link's frame (an articulation's name means its first link)."""
        ...

    def get_object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World-frame linear velocity (3,) of a free object's frame origin (m/s) and its
        angular velocity (3,) (rad/s)."""
        ...

    def joint_position(self, link: str) -> float:
        """Angle (radians) of the joint that moves articulation link `link`."""
        ...

    def set_joint_position(self, link: str, q: float) -> None:
        """Teleport that joint to angle `q` with zero velocity."""
        ...

    def set_object_pose(self, name: str, pos: np.ndarray, quat: np.ndarray) -> None:
        """Teleport an object to a world pose, with zero velocity."""
        ...

    def in_contact(self, a: str, b: str) -> bool:
        """Whether two named bodies touch now. Names: an object's name, an articulation's (any of
        its links) or a link's, 'left_pad', 'right_pad', 'hand' (any hand geometry), 'table',
        a bin's name."""
        ...

    def render(self, camera: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        """Depth (H, W) float32 metres along the optical axis (0 where nothing was hit) and
        segmentation (H, W) int32 with the labels of `sgmp_bench.spec` (SEG_*)."""
        ...

    def save_state(self) -> Any:
        """An opaque snapshot of the full physical state (poses, velocities, drive targets)."""
        ...

    def restore_state(self, state: Any) -> None:
        """Return to a snapshot taken by `save_state` on this same backend."""
        ...

    def close(self) -> None:
        """Release engine resources (renderers, contexts). The backend is unusable afterwards."""
        ...
