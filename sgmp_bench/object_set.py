"""The procedural object set: 13 categories of parametric shapes and the paper's three splits.

Every instance is drawn from its category's parameter ranges by a seeded generator, built with
trimesh in relative units, then scaled so its largest bounding-box dimension is 10 cm and centred
on its bounding box. Its collision geometry is:

  * boxes for box, L- and T-shapes (exact in every engine);
  * its own hull (at most 64 vertices) for the convex categories: cylinder, capsule, wedge,
    cone, hex prism, ellipsoid;
  * CoACD hulls (`sgmp_bench.decomposition`, cached) for the non-convex ones: bowl, mug, ring,
    bottle.

Splits (as in the paper): `train`, 32 objects (4 of each of the 8 training categories);
`unseen_instance`, 7 new instances of 7 of those categories; `unseen_category`, one instance of
each of the 5 held-out categories. The held-out categories are fixed by design, so they cover
every kind of geometry above (convex, box union, CoACD). `generate_splits` reproduces the
committed `assets/object_splits.json` from SEED; the file is what `get_object` reads.

Graspability (instances failing it are redrawn): with e1 <= e2 <= e3 the bounding-box extents,
  1. not flat: e1 >= 2 cm, so pads and pokes have something to act on;
  2. fits the gripper (pads open 8 cm apart): e2 <= 7 cm. Then every resting pose aligned with
     the bounding box has a horizontal width <= 7 cm, as at most one horizontal axis is e3.
     Hollow shapes (bowl, mug, ring) may instead be gripped on their rim, one pad inside: they
     pass if the rim wall is <= 7 cm thick and the opening inside it is >= 2 cm wide (a finger
     and its pad are 1.6 cm thick).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from sgmp_bench.decomposition import DecompositionParams, convex_decomposition, simplify_hull
from sgmp_bench.spec import BoxSpec, ConvexPartSpec, ObjectSpec

SEED = 0
SPLITS_FILE = Path(__file__).parent / "assets" / "object_splits.json"
SPLITS = ("train", "unseen_instance", "unseen_category")

MAX_DIMENSION = 0.10  # metres, every object's largest extent
MIN_EXTENT = 0.02  # graspability rule 1
MAX_GRIP_WIDTH = 0.07  # graspability rule 2 (pads open 0.08 m apart)
MIN_RIM_OPENING = 0.02
MAX_HULL_VERTICES = 64
# Sides of round convex shapes (cylinder, cone, bottle). Without rolling resistance a finer
# polygon keeps rolling: with 32 sides 8 of 60 dropped cylinders were still rolling after 4 s in
# SAPIEN and PyBullet, with 16 sides 0 and 3.
ROUND_SIDES = 16
DENSITY_RANGE = (300.0, 600.0)  # kg/m^3
MASS_RANGE = (0.05, 0.4)  # kg
FRICTION = 1.0

TRAIN_CATEGORIES = ("box", "cylinder", "capsule", "wedge", "l_shape", "bowl", "mug", "ring")
HELD_OUT_CATEGORIES = ("cone", "hex_prism", "ellipsoid", "t_shape", "bottle")
TRAIN_PER_CATEGORY = 4
N_UNSEEN_INSTANCE = 7


@dataclass(frozen=True)
class Shape:
    """A generated shape in relative units, before scaling.

    Attributes:
        vertices, faces: a closed triangle mesh (its volume gives the mass; CoACD reads it).
        boxes: (lo, hi) corners of axis-aligned boxes when the shape is exactly their union.
        convex: True when the mesh is convex, so its own hull is the collision geometry.
        rim: (wall thickness, opening) of a hollow shape's rim, or None.
    """

    vertices: np.ndarray
    faces: np.ndarray
    boxes: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    convex: bool = False
    rim: tuple[float, float] | None = None

    def scaled(self, s: float, shift: np.ndarray) -> Shape:
        """(x + shift) * s for every coordinate."""
        return Shape(
            (self.vertices + shift) * s,
            self.faces,
            tuple(((lo + shift) * s, (hi + shift) * s) for lo, hi in self.boxes),
            self.convex,
            None if self.rim is None else (self.rim[0] * s, self.rim[1] * s),
        )


# ---- shape builders (relative units: the longest dimension is about 1) -----------------------


def _trimesh():
    import trimesh

    return trimesh


def _mesh(m) -> Shape:
    return Shape(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))


def _revolve(profile: np.ndarray, sections: int) -> Shape:
    """A solid of revolution about z from an (r, z) profile that starts and ends on the axis."""
    return _mesh(_trimesh().creation.revolve(np.asarray(profile, float), sections=sections))


def _hull(points: np.ndarray) -> Shape:
    """The convex hull of `points` as a closed mesh, marked convex."""
    h = _trimesh().convex.convex_hull(np.asarray(points, float))
    return Shape(np.asarray(h.vertices), np.asarray(h.faces, np.int64), convex=True)


def _box_union(boxes: list[tuple[list[float], list[float]]]) -> Shape:
    tm = _trimesh()
    meshes, corners = [], []
    for lo, hi in boxes:
        lo_, hi_ = np.asarray(lo, float), np.asarray(hi, float)
        t = np.eye(4)
        t[:3, 3] = (lo_ + hi_) / 2
        meshes.append(tm.creation.box(extents=hi_ - lo_, transform=t))
        corners.append((lo_, hi_))
    m = tm.util.concatenate(meshes)  # disjoint boxes: the volumes add up
    return Shape(np.asarray(m.vertices), np.asarray(m.faces, np.int64), tuple(corners))


def box(p: dict) -> Shape:
    return _box_union([([0, 0, 0], [1.0, p["width"], p["height"]])])


def cylinder(p: dict) -> Shape:
    r, h = p["diameter"] / 2, 1.0
    return _hull(_ring_points(r, 0.0, ROUND_SIDES) + _ring_points(r, h, ROUND_SIDES))


def capsule(p: dict) -> Shape:
    r = p["diameter"] / 2
    half = 0.5 - r  # the straight part, so the total length is 1
    a = np.linspace(0, np.pi / 2, 4)
    pts = [np.array([[0, 0, -0.5], [0, 0, 0.5]])]
    for ang in a[1:]:
        rr, dz = r * np.sin(ang), r * np.cos(ang)
        pts += [
            np.array(_ring_points(rr, -half - dz, 10)),
            np.array(_ring_points(rr, half + dz, 10)),
        ]
    return _hull(np.concatenate(pts))


def wedge(p: dict) -> Shape:
    b, h, d = p["base"], p["height"], p["depth"]
    apex = p["apex"] * b
    tri = [(0.0, 0.0), (b, 0.0), (apex, h)]
    return _hull(np.array([[x, y, z] for x, z in tri for y in (0.0, d)]))


def l_shape(p: dict) -> Shape:
    t, a, d = p["thickness"], p["arm"], p["depth"]
    return _box_union([([0, 0, 0], [1.0, t, d]), ([0, t, 0], [t, a, d])])


def t_shape(p: dict) -> Shape:
    t, s, w, d = p["thickness"], p["stem"], p["stem_width"], p["depth"]
    return _box_union([([0, 0, 0], [1.0, t, d]), ([0.5 - w / 2, t, 0], [0.5 + w / 2, t + s, d])])


def cone(p: dict) -> Shape:
    r = p["diameter"] / 2
    top = _ring_points(r * p["top"], 1.0, ROUND_SIDES)
    return _hull(_ring_points(r, 0.0, ROUND_SIDES) + top)


def hex_prism(p: dict) -> Shape:
    r = p["width"] / np.sqrt(3)  # circumradius from the width across flats
    ang = np.arange(6) * np.pi / 3
    return _hull(np.array([[x, r * np.cos(q), r * np.sin(q)] for q in ang for x in (0.0, 1.0)]))


def ellipsoid(p: dict) -> Shape:
    sphere = _trimesh().creation.icosphere(subdivisions=2)
    return _hull(np.asarray(sphere.vertices) * np.array([0.5, p["width"] / 2, p["height"] / 2]))


def bowl(p: dict) -> Shape:
    # a flat foot and a flaring, gently curved wall: CoACD's hulls of a strongly curved wall
    # would fill much of the cavity
    big_r, h, t, foot, bulge = 0.5, p["height"], p["wall"], p["foot"], p["bulge"]
    u = np.linspace(0, 1, 8)

    def wall(r_top: float, z0: float) -> np.ndarray:
        r0 = foot * r_top
        return np.c_[r0 + (r_top - r0) * (u + bulge * np.sin(np.pi * u)), z0 + (h - z0) * u]

    ri = big_r - t
    outer, inner = wall(big_r, 0.0), wall(ri, t)[::-1]
    profile = np.r_[[[0.0, 0.0]], outer, inner, [[0.0, t]]]
    s = _revolve(profile, 32)
    return Shape(s.vertices, s.faces, rim=(t, 2 * ri))


def mug(p: dict) -> Shape:
    big_r, h, t = 0.5, p["height"], p["wall"]
    cup = _revolve(
        np.array([[0, 0], [big_r, 0], [big_r, h], [big_r - t, h], [big_r - t, t], [0, t]]), 32
    )
    # the handle: a tube on a half ellipse in the x-z plane whose ends sit inside the wall
    span = p["handle_span"] * h
    theta = np.linspace(-np.pi / 2, np.pi / 2, 12)
    path = np.c_[
        big_r - t / 2 + (p["handle_reach"] + t / 2) * np.cos(theta),
        np.zeros_like(theta),
        h / 2 + span / 2 * np.sin(theta),
    ]
    hv, hf = _tube(path, p["handle_radius"], 8)
    verts = np.r_[cup.vertices, hv]
    faces = np.r_[cup.faces, hf + len(cup.vertices)]
    return Shape(verts, faces, rim=(t, 2 * (big_r - t)))


def ring(p: dict) -> Shape:
    minor = p["tube"] * 0.5  # the outer radius is 0.5
    m = _trimesh().creation.torus(0.5 - minor, minor, major_sections=24, minor_sections=12)
    v = np.asarray(m.vertices) * np.array([1.0, 1.0, p["squash"]])
    return Shape(v, np.asarray(m.faces, np.int64), rim=(2 * minor, 1.0 - 4 * minor))


def bottle(p: dict) -> Shape:
    rb, rn = p["diameter"] / 2, p["diameter"] / 2 * p["neck"]
    hb, hs = p["body"], p["body"] + p["shoulder"]
    a = np.linspace(0, np.pi / 2, 6)
    shoulder = np.c_[rn + (rb - rn) * np.cos(a), hb + (hs - hb) * np.sin(a)]
    profile = np.r_[[[0, 0], [rb, 0]], shoulder, [[rn, 1.0], [0, 1.0]]]
    return _revolve(profile, ROUND_SIDES)


def _ring_points(r: float, z: float, n: int) -> list[list[float]]:
    ang = np.arange(n) * 2 * np.pi / n
    return [[r * np.cos(q), r * np.sin(q), z] for q in ang]


def _tube(path: np.ndarray, radius: float, sides: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed tube of circular cross-section along a polyline (capped at both ends)."""
    n = len(path)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    side = np.array([0.0, 1.0, 0.0])  # the path lies in the x-z plane
    ang = np.arange(sides) * 2 * np.pi / sides
    rings = []
    for c, t in zip(path, tangents, strict=True):
        normal = np.cross(side, t)
        rings.append(c + radius * (np.outer(np.cos(ang), normal) + np.outer(np.sin(ang), side)))
    verts = np.r_[np.concatenate(rings), path[:1], path[-1:]]
    faces = []
    for i in range(n - 1):
        for j in range(sides):
            a, b = i * sides + j, i * sides + (j + 1) % sides
            faces += [[a, b, a + sides], [b, b + sides, a + sides]]
    start, end = n * sides, n * sides + 1
    for j in range(sides):
        faces.append([start, (j + 1) % sides, j])
        faces.append([end, (n - 1) * sides + j, (n - 1) * sides + (j + 1) % sides])
    import trimesh

    m = trimesh.Trimesh(verts, np.array(faces), process=True)
    trimesh.repair.fix_normals(m)
    return np.asarray(m.vertices), np.asarray(m.faces, np.int64)


# ---- categories: parameter ranges and builders -----------------------------------------------

Ranges = dict[str, tuple[float, float]]
CATEGORIES: dict[str, tuple[Ranges, Callable[[dict], Shape]]] = {
    "box": ({"width": (0.3, 0.7), "height": (0.2, 0.7)}, box),
    "cylinder": ({"diameter": (0.3, 0.7)}, cylinder),
    "capsule": ({"diameter": (0.3, 0.65)}, capsule),
    "wedge": (
        {"base": (0.6, 1.0), "height": (0.3, 0.9), "apex": (0.0, 1.0), "depth": (0.3, 1.0)},
        wedge,
    ),
    "l_shape": ({"thickness": (0.2, 0.35), "arm": (0.4, 0.7), "depth": (0.2, 0.5)}, l_shape),
    "bowl": (
        {"height": (0.25, 0.5), "wall": (0.05, 0.09), "foot": (0.4, 0.7), "bulge": (0.0, 0.15)},
        bowl,
    ),
    "mug": (
        {
            "height": (0.7, 1.2),
            "wall": (0.05, 0.1),
            "handle_reach": (0.2, 0.35),
            "handle_radius": (0.04, 0.07),
            "handle_span": (0.45, 0.75),
        },
        mug,
    ),
    "ring": ({"tube": (0.22, 0.4), "squash": (0.8, 1.3)}, ring),
    "cone": ({"diameter": (0.4, 0.7), "top": (0.0, 0.4)}, cone),
    "hex_prism": ({"width": (0.3, 0.65)}, hex_prism),
    "ellipsoid": ({"width": (0.35, 0.7), "height": (0.3, 0.7)}, ellipsoid),
    "t_shape": (
        {
            "thickness": (0.2, 0.35),
            "stem": (0.3, 0.5),
            "stem_width": (0.2, 0.35),
            "depth": (0.2, 0.5),
        },
        t_shape,
    ),
    "bottle": (
        {"diameter": (0.3, 0.65), "neck": (0.3, 0.5), "body": (0.5, 0.7), "shoulder": (0.1, 0.2)},
        bottle,
    ),
}
assert set(CATEGORIES) == set(TRAIN_CATEGORIES) | set(HELD_OUT_CATEGORIES)


# ---- instances -------------------------------------------------------------------------------


def normalised(shape: Shape) -> Shape:
    """`shape` scaled to a largest extent of MAX_DIMENSION and centred on its bounding box."""
    lo, hi = shape.vertices.min(axis=0), shape.vertices.max(axis=0)
    return shape.scaled(MAX_DIMENSION / float(np.max(hi - lo)), -(lo + hi) / 2)


def grasp_failure(extents: np.ndarray, rim: tuple[float, float] | None) -> str | None:
    """Why an object of these bounding-box extents (and rim) fails the graspability rule (see
    the module docstring), or None when it passes."""
    e1, e2, _ = np.sort(np.asarray(extents, float))
    if e1 < MIN_EXTENT - 1e-9:
        return f"too flat: smallest extent {e1:.3f} m < {MIN_EXTENT} m"
    if e2 <= MAX_GRIP_WIDTH + 1e-9:
        return None
    if rim is not None and rim[0] <= MAX_GRIP_WIDTH and rim[1] >= MIN_RIM_OPENING:
        return None
    return f"too wide: middle extent {e2:.3f} m > {MAX_GRIP_WIDTH} m and no grippable rim"


def sample_params(category: str, rng: np.random.Generator, max_tries: int = 200) -> dict:
    """Parameters of one graspable instance (rounded to 4 decimals, as stored), drawn from the
    category's ranges by rejection; plus its density in kg/m^3."""
    ranges, build = CATEGORIES[category]
    for _ in range(max_tries):
        p = {k: round(float(rng.uniform(lo, hi)), 4) for k, (lo, hi) in ranges.items()}
        p["density"] = round(float(rng.uniform(*DENSITY_RANGE)), 1)
        s = normalised(build(p))
        if grasp_failure(np.ptp(s.vertices, axis=0), s.rim) is None:
            return p
    raise RuntimeError(f"no graspable {category} in {max_tries} draws; widen its ranges")


def generate_splits(seed: int = SEED) -> dict[str, Any]:
    """The split table: {"seed", "objects": [{"name", "category", "split", "params"}]}.

    Instance k of a category is drawn from its own generator, seeded by `seed` with spawn key
    (category index, k), so adding a category or an instance leaves the others unchanged."""
    cats = list(CATEGORIES)
    unseen = np.random.default_rng(seed).permutation(len(TRAIN_CATEGORIES))[:N_UNSEEN_INSTANCE]
    plan: list[tuple[str, int, str]] = []
    for ci, c in enumerate(TRAIN_CATEGORIES):
        plan += [(c, k, "train") for k in range(TRAIN_PER_CATEGORY)]
        if ci in unseen:
            plan.append((c, TRAIN_PER_CATEGORY, "unseen_instance"))
    plan += [(c, 0, "unseen_category") for c in HELD_OUT_CATEGORIES]
    objects = []
    for c, k, split in plan:
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(cats.index(c), k)))
        name = f"{c}_{k:02d}"
        objects.append(
            {"name": name, "category": c, "split": split, "params": sample_params(c, rng)}
        )
    return {"seed": seed, "objects": objects}


def write_splits(path: Path = SPLITS_FILE, seed: int = SEED) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(generate_splits(seed), indent=1) + "\n")


@cache
def split_table() -> dict[str, dict]:
    """name -> entry of the committed split file."""
    data = json.loads(SPLITS_FILE.read_text())
    return {o["name"]: o for o in data["objects"]}


def split_objects(split: str) -> list[str]:
    """Names of the objects of `split` (train, unseen_instance, unseen_category), sorted."""
    if split not in SPLITS:
        raise KeyError(f"unknown split {split!r}; available: {', '.join(SPLITS)}")
    return sorted(n for n, o in split_table().items() if o["split"] == split)


# ---- ObjectSpec ------------------------------------------------------------------------------


def shape_of(name: str) -> Shape:
    """The normalised shape (metres) of set object `name`."""
    entry = split_table()[name]
    return normalised(CATEGORIES[entry["category"]][1](entry["params"]))


def build_object(category: str, params: dict, decomposition: DecompositionParams | None = None):
    """The ObjectSpec (named "object", as tasks expect) of one instance."""
    shape = normalised(CATEGORIES[category][1](params))
    boxes: tuple[BoxSpec, ...] = ()
    parts: list[np.ndarray] = []
    if shape.boxes:
        boxes = tuple(
            BoxSpec(f"object_box{i:02d}", _vec(hi - lo), _vec((lo + hi) / 2))
            for i, (lo, hi) in enumerate(shape.boxes)
        )
    elif shape.convex:
        parts = [simplify_hull(shape.vertices, MAX_HULL_VERTICES)]
    else:
        parts = convex_decomposition(shape.vertices, shape.faces, decomposition)
    volume = _volume(shape.vertices, shape.faces)
    return assemble(category, boxes, parts, params["density"] * volume)


def assemble(
    category: str, boxes: tuple[BoxSpec, ...], parts: list[np.ndarray], mass: float
) -> ObjectSpec:
    """An ObjectSpec from its boxes and hulls; the hulls are rescaled (by about 1 %: vertex
    capping shrinks them) so the collision geometry's largest extent is exactly MAX_DIMENSION."""
    if parts and not boxes:
        allv = np.concatenate(parts)
        lo, hi = allv.min(axis=0), allv.max(axis=0)
        s, c = MAX_DIMENSION / float(np.max(hi - lo)), (lo + hi) / 2
        parts = [(p - c) * s for p in parts]
    convex = tuple(
        ConvexPartSpec(f"object_hull{i:02d}", tuple(_vec(v) for v in p))
        for i, p in enumerate(parts)
    )
    m = float(np.clip(mass, *MASS_RANGE))
    return ObjectSpec("object", boxes, convex, mass=m, friction=FRICTION, category=category)


@cache
def set_object(name: str) -> ObjectSpec:
    """The ObjectSpec of set object `name` (KeyError if it is not in the split file)."""
    entry = split_table()[name]
    return build_object(entry["category"], entry["params"])


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed-tetrahedra volume of a closed mesh (a union of disjoint closed meshes adds up)."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0)
