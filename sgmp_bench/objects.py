"""The object catalogue (a seed: the procedural set and its splits grow here).

Objects are data (`ObjectSpec`): boxes and convex parts in the object frame, mass, friction and a
category. `surface_points` gives the fixed model points that rewards and goal flow use.
"""

from __future__ import annotations

import numpy as np

from sgmp_bench.spec import BoxSpec, ObjectSpec, quat_to_matrix

CATALOGUE: dict[str, ObjectSpec] = {
    "cube5": ObjectSpec(
        "object", (BoxSpec("object_box", (0.05, 0.05, 0.05)),), mass=0.1, category="box"
    ),
    "block": ObjectSpec(
        "object", (BoxSpec("object_box", (0.08, 0.05, 0.04)),), mass=0.12, category="box"
    ),
}


def get_object(name: str) -> ObjectSpec:
    """The catalogue entry `name`, with an error listing what exists."""
    try:
        return CATALOGUE[name]
    except KeyError:
        raise KeyError(
            f"unknown object {name!r}; available: {', '.join(sorted(CATALOGUE))}"
        ) from None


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
