"""Convex hulls of object parts as the engines need them: triangles wound outward.

trimesh's convex hull (qhull through scipy, then faces wound so that each triangle's
right-hand normal points out of the solid). scipy's `ConvexHull.simplices` alone lists each
facet's vertices in no particular order, so about half the triangles face inward; an engine
that culls back faces then draws the part partly see-through (measured: 10 of 20 triangles of
hex_prism_00, 313 of 626 of mug_00; a hex prism seen from above covered 59 pixels on PyBullet
and SAPIEN against MuJoCo's 69). The triangles index the given vertices, as the engines' mesh
calls take them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Hull:
    triangles: np.ndarray  # (M, 3) int indices into the given vertices, wound outward
    volume: float
    centroid: np.ndarray  # (3,) mean of the hull's vertices


def outward_hull(vertices) -> Hull:
    import trimesh

    v = np.asarray(vertices, dtype=float)
    mesh = trimesh.convex.convex_hull(v)
    # the hull's vertices are rows of `v` (qhull keeps the input coordinates): index those
    row = {tuple(p): i for i, p in enumerate(v)}
    try:
        remap = np.array([row[tuple(p)] for p in np.asarray(mesh.vertices, dtype=float)])
    except KeyError:  # a vertex trimesh moved: match each to the nearest input point instead
        d = np.linalg.norm(np.asarray(mesh.vertices)[:, None] - v[None], axis=-1)
        remap = d.argmin(axis=1)
    tris = remap[np.asarray(mesh.faces)]
    return Hull(tris, float(mesh.volume), v[np.unique(tris)].mean(axis=0))
