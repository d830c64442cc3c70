"""What every task shares: pose maths on model points, settling, and sanity checks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sgmp_bench.backend import Backend, SimulationError
from sgmp_bench.spec import quat_to_matrix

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
        dq = abs(float(np.dot(cur.quat, prev.quat)))
        if np.linalg.norm(cur.pos - prev.pos) < tol and 2 * np.arccos(min(dq, 1.0)) < 10 * tol:
            break
        prev = cur
    return steps
