"""Objects inside the static world: the check that turns an engine's silent contact failure into
a simulation fault.

An engine can leave a free object inside the table, a bin or a fixture (a hull pressed through
the floor by the fingers, or one that tunnelled through it) and go on simulating as if nothing
happened; every later step of that episode is then invalid. After each reset and primitive the
env measures how deep the object's hull vertices lie inside each static box and how far below
the table top its centre is, and ends the episode as a simulation fault beyond `LIMIT`.
"""

from __future__ import annotations

import numpy as np

from sgmp_bench.backend import Backend, SimulationError
from sgmp_bench.spec import BoxSpec, ObjectSpec, SceneSpec, quat_to_matrix

LIMIT = 0.005  # metres: resting contact on every engine stays within ~1 mm


def penetration(
    obj: ObjectSpec, pos: np.ndarray, quat: np.ndarray, boxes: tuple[BoxSpec, ...]
) -> tuple[float, str | None]:
    """How far (metres) the object's collision vertices have gone past the face of a static box
    they entered by, the deepest over `boxes` (world frame), and that box's name (0 and None when
    none has). The entry face is the one the object's centre lies beyond (the side it came from),
    so a vertex that went through a thin floor still counts in full."""
    v = obj.local_vertices() @ quat_to_matrix(quat).T + np.asarray(pos, float)
    best, where = 0.0, None
    for b in boxes:
        rot, centre = quat_to_matrix(b.quat), np.asarray(b.pos, float)
        h = np.asarray(b.size, float) / 2
        local = (v - centre) @ rot
        c = (np.asarray(pos, float) - centre) @ rot
        axis = int(np.argmax(np.abs(c) - h))
        sign = 1.0 if c[axis] >= 0 else -1.0
        others = [a for a in range(3) if a != axis]
        within = np.all(np.abs(local[:, others]) <= h[others], axis=1)
        if not within.any():
            continue
        depth = float(np.max(h[axis] - sign * local[within, axis]))
        if depth > best:
            best, where = depth, b.name
    return best, where


def check(backend: Backend, scene: SceneSpec, limit: float = LIMIT) -> None:
    """SimulationError naming the object and the box when a free object is more than `limit`
    inside the static world, or its centre has sunk below the table top."""
    boxes = scene.static_boxes()
    for o in scene.objects:
        pos, quat = backend.get_object_pose(o.name)
        if pos[2] < -limit:
            raise SimulationError(
                f"object {o.name!r} fell through the table (centre at z = {pos[2]:.3f} m)"
            )
        depth, where = penetration(o, pos, quat, boxes)
        if depth > limit:
            raise SimulationError(
                f"object {o.name!r} is {depth * 1000:.1f} mm inside {where!r} (more than "
                f"{limit * 1000:.0f} mm: the engine let it through)"
            )
