"""Render every object of every split as its collision geometry, one tile each.

Boxes and convex hulls are drawn as shaded polygons (each hull its own colour), so what the
physics engines see is what the sheet shows. Writes results/objects/contact_sheet.png.
Usage: python scripts/contact_sheet.py [--out PATH] [--cols 8] [--dpi 60]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from sgmp_bench.objects import SPLITS, get_object, split_objects  # noqa: E402
from sgmp_bench.spec import ObjectSpec, quat_to_matrix  # noqa: E402

SPLIT_COLOURS = {"train": "tab:blue", "unseen_instance": "tab:orange"}
LIGHT = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])


def solids(obj: ObjectSpec) -> list[np.ndarray]:
    """Vertex arrays (object frame, metres) of every box and convex part."""
    out = []
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) / 2
    for b in obj.boxes:
        out.append((corners * np.asarray(b.size)) @ quat_to_matrix(b.quat).T + np.asarray(b.pos))
    out += [np.asarray(p.vertices, float) for p in obj.convex_parts]
    return out


def draw(ax, obj: ObjectSpec) -> int:
    """Draw `obj` into a 3D axis; returns its number of solids."""
    parts = solids(obj)
    cmap = plt.get_cmap("tab20")
    tris, colours = [], []
    for k, v in enumerate(parts):
        hull = ConvexHull(v)
        tris.append(v[hull.simplices])
        # outward normals (qhull's equations) for a simple Lambert shade per face
        shade = 0.45 + 0.55 * np.clip(hull.equations[:, :3] @ LIGHT, 0, 1)
        colours.append(np.clip(shade[:, None] * np.asarray(cmap(k % 20)[:3]), 0, 1))
    # one collection, so matplotlib depth-sorts the faces of all parts together
    ax.add_collection3d(
        Poly3DCollection(np.concatenate(tris), facecolors=np.concatenate(colours), linewidths=0)
    )
    lim = 0.045
    ax.set(xlim=(-lim, lim), ylim=(-lim, lim), zlim=(-lim, lim))
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=28, azim=-60)
    ax.set_axis_off()
    return len(parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/objects/contact_sheet.png"))
    ap.add_argument("--cols", type=int, default=8)
    ap.add_argument("--dpi", type=int, default=60)
    args = ap.parse_args()

    names = [(s, n) for s in SPLITS for n in split_objects(s)]
    rows = -(-len(names) // args.cols)
    fig = plt.figure(figsize=(2.2 * args.cols, 2.4 * rows))
    for i, (split, name) in enumerate(names):
        obj = get_object(name)
        ax = fig.add_subplot(rows, args.cols, i + 1, projection="3d")
        n = draw(ax, obj)
        ax.set_title(
            f"{name}\n{obj.category}, {split}\n{n} solids, {obj.mass * 1000:.0f} g",
            fontsize=8,
            color=SPLIT_COLOURS.get(split, "tab:red"),
        )
    fig.suptitle(
        "sgmp_bench object set: collision geometry, 10 cm largest dimension "
        "(blue train, orange unseen instance, red unseen category)",
        fontsize=11,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=args.dpi)
    print(f"{len(names)} objects -> {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
