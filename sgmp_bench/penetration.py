"""Objects inside the static world: the check that turns an engine's silent contact failure into
a simulation fault.

An engine can leave a free object inside the table, a bin or a fixture (a hull pressed through
the floor by the fingers, or one that tunnelled through it) and go on simulating as if nothing
happened; every later step of that episode is then invalid. After each reset and primitive the
env measures how deep the object's hull vertices lie inside each static box and how far below
the table top its centre is, and ends the episode as a simulation fault beyond `LIMIT`.
"""

from __future__ import annotations

import functools

import numpy as np

from sgmp_bench.backend import Backend, SimulationError
from sgmp_bench.spec import BoxSpec, ObjectSpec, SceneSpec, quat_to_matrix

LIMIT = 0.005  # metres: resting contact on every engine stays within ~1 mm


@functools.lru_cache(maxsize=64)
def _box_frames(boxes: tuple[BoxSpec, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The boxes' rotations (B, 3, 3), centres (B, 3) and half sizes (B, 3)."""
    rot = np.array([quat_to_matrix(b.quat) for b in boxes], float).reshape(-1, 3, 3)
    centre = np.array([b.pos for b in boxes], float).reshape(-1, 3)
    half = np.array([b.size for b in boxes], float).reshape(-1, 3) / 2
    return rot, centre, half


def penetration(
    obj: ObjectSpec, pos: np.ndarray, quat: np.ndarray, boxes: tuple[BoxSpec, ...]
) -> tuple[float, str | None]:
    """How far (metres) the object's collision vertices have gone past the face of a static box
    they entered by, the deepest over `boxes` (world frame), and that box's name (0 and None when
    none has). The entry face is one the object's centre lies beyond (the side it came from), so
    a vertex that went through a thin floor still counts in full; where the centre lies beyond
    two or three faces (an object at a box's edge, e.g. a cube's corner resting on a wall's top)
    the shallowest of them, the one an engine pushes it back out of: measured only sideways,
    a corner 1 mm into a wall's top read 12 mm into its side. All boxes at once: it runs after
    every primitive, and at every servo update in the contact tests."""
    boxes = tuple(boxes)
    if not boxes:
        return 0.0, None
    rot, centre, half = _box_frames(boxes)
    pos = np.asarray(pos, float)
    v = obj.local_vertices() @ quat_to_matrix(quat).T + pos
    local = (v[None] - centre[:, None]) @ rot  # (B, N, 3): the vertices in each box's frame
    c = ((pos[None] - centre)[:, None] @ rot)[:, 0]  # the object's centre, (B, 3)
    beyond = np.abs(c) - half  # (B, 3): how far the centre lies beyond each pair of faces
    inside = np.abs(local) <= half[:, None]  # (B, N, 3)
    sign = np.where(c >= 0, 1.0, -1.0)
    per_axis = np.empty((len(boxes), 3))
    for a in range(3):  # depth past the face on axis a of the vertices within the other two
        within = np.delete(inside, a, axis=2).all(axis=2)
        d = half[:, a, None] - sign[:, a, None] * local[:, :, a]
        per_axis[:, a] = np.where(within, d, -np.inf).max(axis=1)
    entry = beyond > 0
    deepest = np.argmax(beyond, axis=1)  # a centre inside the box: the face it is nearest
    none = ~entry.any(axis=1)
    entry[none, deepest[none]] = True
    depth = np.where(entry, per_axis, np.inf).min(axis=1)
    k = int(np.argmax(depth))
    if depth[k] > 0.0:
        return float(depth[k]), boxes[k].name
    return 0.0, None


def _fell_off(pos: np.ndarray, scene: SceneSpec, limit: float) -> bool:
    """Whether a centre is more than `limit` below the table top and outside its footprint (the
    table is centred at the world origin): the object fell off the table's edge."""
    tx, ty, _ = scene.table_size
    return bool(pos[2] < -limit and (abs(pos[0]) > tx / 2 or abs(pos[1]) > ty / 2))


def off_table(backend: Backend, scene: SceneSpec, limit: float = LIMIT) -> list[str]:
    """The free objects that fell off the table's edge."""
    return [
        o.name for o in scene.objects if _fell_off(backend.get_object_pose(o.name)[0], scene, limit)
    ]


def check(backend: Backend, scene: SceneSpec, limit: float = LIMIT) -> None:
    """SimulationError naming the object and the box when a free object is more than `limit`
    inside the static world, or its centre has sunk below the table top within the table's
    footprint (an object that fell off the edge is `off_table`'s, not a fault)."""
    boxes = scene.static_boxes()
    for o in scene.objects:
        pos, quat = backend.get_object_pose(o.name)
        if _fell_off(pos, scene, limit):
            continue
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
