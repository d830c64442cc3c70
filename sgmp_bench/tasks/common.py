"""Helpers shared by the tabletop tasks (LiftCube, StackCube, PegInsertion, PickPlace).

Placing objects resting on a surface with a yaw, the tanh shaping terms of ManiSkill2 and
robosuite, and the hand's distance to a point (its reaching term).
"""

from __future__ import annotations

import math

import numpy as np

from sgmp_bench.backend import Backend
from sgmp_bench.spec import BoxSpec, ObjectSpec, quat_to_matrix, yaw_quat
from sgmp_bench.tasks.base import Pose, object_pose, option, settle

DROP_GAP = 0.002  # objects are placed this far above their support and settle onto it


def cube(name: str, size: float, mass: float = 0.1, friction: float = 1.0) -> ObjectSpec:
    """A cube of edge `size` metres, its frame at its centre."""
    return ObjectSpec(
        name, (BoxSpec(f"{name}_box", (size, size, size)),), mass=mass, friction=friction
    )


def EPISODE_LENGTH(default: int):  # noqa: N802 (reads as a constant in a Config)
    """The `episode_length` option: primitives per episode (gymnasium's time limit)."""
    return option(default, 1, 10_000, "primitives per episode")


def positive(default: float, hi: float | None = None, doc: str = ""):
    """An option that must be a positive number (at most `hi`)."""
    return option(default, 1e-9, hi, doc)


# the authors' TD-target clamp for their robosuite tasks (PickPlace, Door): [-50, 0]
ROBOSUITE_TD_CLAMP = {"td_min": -50.0, "td_max": 0.0}


def return_range_clamp(reward_max: float, episode_length: int) -> dict[str, float]:
    """The TD-target clamp at a return's exact range, [-reward_max x episode_length, 0], for a
    task whose reward per step lies in [-reward_max, 0]."""
    return {"td_min": -reward_max * episode_length, "td_max": 0.0}


def half_height(obj: ObjectSpec) -> float:
    """Half the object's extent along its own z axis (its rest height on a face, frame centred)."""
    v = obj.local_vertices()
    return float(-v[:, 2].min())


def place_resting(
    backend: Backend,
    obj: ObjectSpec,
    xy: np.ndarray,
    yaw: float,
    support_z: float = 0.0,
    settle_after: bool = True,
) -> Pose:
    """Put `obj` upright (its own z up) at `xy` with `yaw`, just above `support_z`, and let it
    settle. Returns its pose afterwards."""
    z = support_z + half_height(obj) + DROP_GAP
    backend.set_object_pose(obj.name, np.r_[np.asarray(xy, float), z], np.asarray(yaw_quat(yaw)))
    if settle_after:
        settle(backend, obj.name)
    return object_pose(backend, obj.name)


def tanh_reward(distance: float, scale: float) -> float:
    """1 - tanh(scale * distance): 1 at zero distance, towards 0 far away (ManiSkill2 shaping)."""
    return 1.0 - math.tanh(scale * max(float(distance), 0.0))


def tcp_distance(backend: Backend, point: np.ndarray) -> float:
    """Distance from the hand's TCP to a world point (the reaching terms)."""
    tcp, _ = backend.hand_state()
    return float(np.linalg.norm(np.asarray(tcp[:3], float) - np.asarray(point, float)))


def body_axis(pose: Pose, axis: int) -> np.ndarray:
    """The object's body axis `axis` (0, 1, 2) in the world frame."""
    return quat_to_matrix(pose.quat)[:, axis]
