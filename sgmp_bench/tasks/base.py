"""What every task shares: the task contract, pose maths on model points, settling, checks.

A task is one object per module under `sgmp_bench.tasks`, registered with a versioned id. The
environment talks to it only through `Task` (below):

  sample(rng)                  draw episode-level variation that changes the scene itself
                               (which object, its scale) before the backend is (re)built
  scene(cameras) -> SceneSpec  the world of the current episode
  reset(backend, scene, rng)   place everything from the episode RNG and fix the goal
  goal_pose(backend) -> Pose   the object's goal (goal flow); the current pose when the task
                               has none (the paper's convention, e.g. for Door)
  evaluate(backend, grasped)   reward (non-positive, 0 at success), success, distance to success

`object` is the manipulated object: its points form the observation's object mask, and the
primitives' grasped state and move distances refer to it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from sgmp_bench.backend import Backend, SimulationError
from sgmp_bench.spec import CameraSpec, ObjectSpec, SceneSpec, quat_to_matrix

WORLD_LIMIT = 2.0  # metres from the origin; beyond it an object has left the world


@dataclass(frozen=True)
class Pose:
    pos: np.ndarray  # (3,)
    quat: np.ndarray  # (4,) w, x, y, z

    def apply(self, local: np.ndarray) -> np.ndarray:
        """Object-frame points (M, 3) -> world."""
        return local @ quat_to_matrix(self.quat).T + self.pos

    def inverse_apply(self, world: np.ndarray) -> np.ndarray:
        """World points (M, 3) -> object frame."""
        return (world - self.pos) @ quat_to_matrix(self.quat)


@dataclass(frozen=True)
class Outcome:
    """What a task says about the state after a step."""

    reward: float  # non-positive; 0 at success
    success: bool
    distance: float  # task-specific distance to success (metres, radians...); 0 when solved


@runtime_checkable
class Task(Protocol):
    id: str
    object: ObjectSpec

    @property
    def episode_length(self) -> int: ...

    def sample(self, rng: np.random.Generator) -> None: ...

    def scene(self, cameras: tuple[CameraSpec, ...]) -> SceneSpec: ...

    def reset(self, backend: Backend, scene: SceneSpec, rng: np.random.Generator) -> Pose: ...

    def goal_pose(self, backend: Backend) -> Pose: ...

    def evaluate(self, backend: Backend, grasped: bool) -> Outcome: ...


class TaskBase:
    """Defaults for the optional parts of the contract."""

    # the box (lo, hi) the observation's point cloud is cropped to; None: the camera module's
    # default (the whole table)
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def sample(self, rng: np.random.Generator) -> None:
        """Nothing in the scene varies per episode."""

    def agent_defaults(self) -> dict[str, float]:
        """Learning options this task sets for the agents, between the agents' own defaults and
        the suite's `agent_options`: `reward_scale`, the TD-target clamp `td_min`/`td_max` and the
        softmax `temperature`, from the authors' per-task configurations where they have one
        (see sgmp_bench.hyper). None here: the paper's defaults."""
        return {}

    def set_object_scale(self, factor: float) -> None:
        """Scale the manipulated object by `factor` from the next scene on (domain
        randomisation). Tasks whose geometry is fixed refuse anything but 1."""
        if factor != 1.0:
            raise ValueError(
                f"{type(self).__name__} does not support object_scale randomisation; "
                "remove randomize.object_scale from the suite"
            )

    def goal_pose(self, backend: Backend) -> Pose:
        """No goal pose: the goal is the current pose, so the goal flow is zero."""
        return object_pose(backend, self.object.name)  # type: ignore[attr-defined]


def object_pose(backend: Backend, name: str) -> Pose:
    """The object's pose, checked: a NaN or an object outside the world is a SimulationError."""
    pos, quat = backend.get_object_pose(name)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise SimulationError(f"object {name!r} pose is not finite: {pos}, {quat}")
    if np.linalg.norm(pos) > WORLD_LIMIT:
        raise SimulationError(f"object {name!r} left the world: position {pos}")
    return Pose(np.asarray(pos, float), np.asarray(quat, float))


def goal_flow(points: np.ndarray, current: Pose, goal: Pose) -> np.ndarray:
    """Per-point flow (M, 3): where each observed object point would be at the `goal` pose."""
    return goal.apply(current.inverse_apply(points)) - points


def mean_distance(model_points: np.ndarray, a: Pose, b: Pose) -> float:
    """Mean distance between corresponding model points at two poses (the DoubleBin metric)."""
    return float(np.mean(np.linalg.norm(a.apply(model_points) - b.apply(model_points), axis=1)))


def settle(
    backend: Backend, name: str, max_time: float = 4.0, chunk_time: float = 0.05, tol: float = 2e-5
) -> int:
    """Step until the object stops moving (displacement per `chunk_time` seconds under `tol`
    metres, rotation under 10 x tol radians) or `max_time` simulated seconds pass. Returns the
    physics steps taken."""
    chunk = max(1, round(chunk_time / backend.timestep))
    max_steps = round(max_time / backend.timestep)
    prev = object_pose(backend, name)
    steps = 0
    while steps < max_steps:
        backend.step(chunk)
        steps += chunk
        cur = object_pose(backend, name)
        # float32 engines return quaternions a hair off unit length: normalise before comparing
        dq = abs(float(np.dot(cur.quat, prev.quat)))
        dq /= float(np.linalg.norm(cur.quat) * np.linalg.norm(prev.quat))
        if np.linalg.norm(cur.pos - prev.pos) < tol and 2 * np.arccos(min(dq, 1.0)) < 10 * tol:
            break
        prev = cur
    return steps
