"""Convex hulls of object parts as the engines need them: triangles wound outward.

scipy's `ConvexHull.simplices` lists each facet's vertices in no particular order, so about half
the triangles face inward; an engine that culls back faces then draws the part partly
see-through (measured: 10 of 20 triangles of hex_prism_00, 313 of 626 of mug_00; a hex prism
seen from above covered 59 pixels on PyBullet and SAPIEN against MuJoCo's 69). Each triangle here
is wound counter-clockwise seen from outside, i.e. its right-hand normal agrees with the facet's
outward normal (`ConvexHull.equations`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull


@dataclass(frozen=True)
class Hull:
    triangles: np.ndarray  # (M, 3) int indices into the given vertices, wound outward
    volume: float
    centroid: np.ndarray  # (3,) mean of the hull's vertices


def outward_hull(vertices) -> Hull:
    v = np.asarray(vertices, dtype=float)
    hull = ConvexHull(v)
    tris = hull.simplices.copy()
    a, b, c = v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
    tris[inward] = tris[inward][:, ::-1]
    return Hull(tris, float(hull.volume), v[hull.vertices].mean(axis=0))
