"""Objects by name: the hand-made catalogue and the procedural set with its splits.

Objects are data (`ObjectSpec`): boxes and convex parts in the object frame, mass, friction and a
category. `get_object` knows the catalogue (`cube5`, `block`) and every object of the procedural
set (`mug_03`, ...; see `sgmp_bench.object_set`), `split_objects` lists a split, `scaled` resizes
an object and `surface_points` gives the fixed model points that rewards and goal flow use.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sgmp_bench.object_set import SPLITS, set_object, split_objects, split_table
from sgmp_bench.spec import BoxSpec, ConvexPartSpec, ObjectSpec, quat_to_matrix

__all__ = [
    "CATALOGUE",
    "SPLITS",
    "get_object",
    "object_names",
    "scaled",
    "split_objects",
    "surface_points",
]

CATALOGUE: dict[str, ObjectSpec] = {
    "cube5": ObjectSpec(
        "object", (BoxSpec("object_box", (0.05, 0.05, 0.05)),), mass=0.1, category="box"
    ),
    "block": ObjectSpec(
        "object", (BoxSpec("object_box", (0.08, 0.05, 0.04)),), mass=0.12, category="box"
    ),
}


def object_names() -> list[str]:
    """Every name `get_object` accepts: the catalogue, then the set's objects."""
    return sorted(CATALOGUE) + sorted(split_table())


def get_object(name: str) -> ObjectSpec:
    """The catalogue entry or set object `name`, with an error listing what exists."""
    if name in CATALOGUE:
        return CATALOGUE[name]
    if name in split_table():
        return set_object(name)
    splits = ", ".join(f"{s}: {len(split_objects(s))}" for s in SPLITS)
    raise KeyError(
        f"unknown object {name!r}; available: {', '.join(sorted(CATALOGUE))} and the object "
        f"set ({splits}; names like 'mug_03', listed by split_objects(split))"
    )


def scaled(obj: ObjectSpec, factor: float) -> ObjectSpec:
    """`obj` uniformly scaled about its frame's origin by `factor` (mass by factor**3)."""
    if factor <= 0:
        raise ValueError(f"scale factor must be positive, got {factor}")
    boxes = tuple(
        replace(b, size=tuple(factor * x for x in b.size), pos=tuple(factor * x for x in b.pos))
        for b in obj.boxes
    )
    parts = tuple(
        ConvexPartSpec(p.name, tuple(tuple(factor * x for x in v) for v in p.vertices))
        for p in obj.convex_parts
    )
    return replace(obj, boxes=boxes, convex_parts=parts, mass=obj.mass * factor**3)


def surface_points(obj: ObjectSpec, n: int, rng: np.random.Generator) -> np.ndarray:
    """`n` points sampled uniformly (by area) on the object's collision surface, object frame."""
    import trimesh

    meshes = []
    for b in obj.boxes:
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(b.quat)
        t[:3, 3] = b.pos
        meshes.append(trimesh.creation.box(extents=b.size, transform=t))
    for p in obj.convex_parts:
        meshes.append(trimesh.convex.convex_hull(np.asarray(p.vertices)))
    mesh = trimesh.util.concatenate(meshes)
    areas = mesh.area_faces
    face = rng.choice(len(areas), size=n, p=areas / areas.sum())
    tri = mesh.triangles[face]
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("nk,nkd->nd", w, tri)
