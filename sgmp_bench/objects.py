"""Objects by name: the hand-made catalogue, the procedural set with its splits, and meshes.

Objects are data (`ObjectSpec`): boxes and convex parts in the object frame, mass, friction and a
category. `get_object` knows the catalogue (`cube5`, `block`, and what `register_object` added),
every object of the procedural set (`mug_03`, ...; see `sgmp_bench.object_set`) and mesh files
(`mesh_object`: anything trimesh loads); `split_objects` lists a split, `scaled` resizes an
object and `surface_points` gives the fixed model points that rewards and goal flow use.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from sgmp_bench.object_set import SPLITS, set_object, split_objects, split_table
from sgmp_bench.spec import BoxSpec, ConvexPartSpec, ObjectSpec, quat_to_matrix

__all__ = [
    "CATALOGUE",
    "MESH_SUFFIXES",
    "SPLITS",
    "get_object",
    "mesh_object",
    "object_names",
    "register_object",
    "scaled",
    "split_objects",
    "surface_points",
]

# file suffixes `get_object` reads as meshes (trimesh's common formats)
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf", ".dae")
MAX_MESH_EXTENT = 0.25  # metres: larger does not fit a bin (40 x 24 cm) or the hand's reach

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


def register_object(name: str, obj: ObjectSpec) -> None:
    """Make `obj` available by `name` to `get_object` and so to tasks (DoubleBin's `object`
    option). Its frame should be at its centre; tasks rename it as they need."""
    if name in split_table() or name in SPLITS:
        raise ValueError(f"{name!r} is a name of the object set; choose another")
    if name in CATALOGUE and CATALOGUE[name] != obj:
        raise ValueError(f"object {name!r} is already registered as another object")
    CATALOGUE[name] = obj


def get_object(name: str) -> ObjectSpec:
    """The catalogue entry, set object or mesh file `name`, with an error listing what
    exists."""
    if name in CATALOGUE:
        return CATALOGUE[name]
    if name in split_table():
        return set_object(name)
    if name.lower().endswith(MESH_SUFFIXES):
        return mesh_object(name)
    splits = ", ".join(f"{s}: {len(split_objects(s))}" for s in SPLITS)
    raise KeyError(
        f"unknown object {name!r}; available: {', '.join(sorted(CATALOGUE))}, the object set "
        f"({splits}; names like 'mug_03', listed by split_objects(split)), a mesh file "
        f"({', '.join(MESH_SUFFIXES)}) or a name given to register_object"
    )


_MESHES: dict[tuple, ObjectSpec] = {}


def mesh_object(
    path: str | Path,
    scale: float = 1.0,
    density: float = 500.0,
    category: str = "mesh",
    friction: float = 1.0,
) -> ObjectSpec:
    """An object from a mesh file (anything trimesh loads), in metres after `scale`, its frame
    at its bounding box's centre. A convex mesh is its own hull (at most 64 vertices); any other
    is decomposed into convex hulls with CoACD, cached by content (in $SGMP_CACHE_DIR, else
    ~/.cache/sgmp_bench/convex: the package's committed cache holds only the object set).
    Mass = `density` (kg/m^3) x the mesh's volume (of its hulls when it is not watertight)."""
    import trimesh

    from sgmp_bench.decomposition import CACHE_ENV, convex_decomposition
    from sgmp_bench.object_set import MAX_HULL_VERTICES, simplify_hull

    p = Path(path).expanduser()
    if not p.is_file():
        raise FileNotFoundError(f"mesh file {str(p)!r} does not exist")
    if not (scale > 0 and density > 0):
        raise ValueError(f"scale and density must be positive, got {scale} and {density}")
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size, scale, density, category, friction)
    if key in _MESHES:
        return _MESHES[key]
    try:
        mesh = trimesh.load(p, force="mesh")
    except Exception as exc:  # trimesh raises many kinds for an unreadable file
        raise ValueError(f"mesh file {str(p)!r} cannot be read by trimesh: {exc}") from None
    if mesh.is_empty or len(mesh.faces) == 0:
        raise ValueError(f"mesh file {str(p)!r} holds no triangles")
    v = np.asarray(mesh.vertices, float) * scale
    v -= (v.min(0) + v.max(0)) / 2
    extent = float(np.max(v.max(0) - v.min(0)))
    if not 0.01 <= extent <= MAX_MESH_EXTENT:
        raise ValueError(
            f"mesh {p.name!r} is {extent:.3f} m across after scale={scale}; objects must be "
            f"0.01-{MAX_MESH_EXTENT} m: give the scale that turns its units into metres"
        )
    faces = np.asarray(mesh.faces)
    centred = trimesh.Trimesh(v, faces)
    if centred.is_convex:
        parts = [simplify_hull(v, MAX_HULL_VERTICES)]
    else:
        cache = None if os.environ.get(CACHE_ENV) else _user_cache()
        parts = convex_decomposition(v, faces, cache=cache)
    if mesh.is_watertight:
        volume = abs(float(centred.volume))
    else:
        volume = sum(float(trimesh.convex.convex_hull(q).volume) for q in parts)
    obj = ObjectSpec(
        "object",
        (),
        tuple(
            ConvexPartSpec(f"object_hull{i:02d}", tuple(tuple(float(x) for x in r) for r in q))
            for i, q in enumerate(parts)
        ),
        mass=density * volume,
        friction=friction,
        category=category,
    )
    _MESHES[key] = obj
    return obj


def _user_cache() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    folder = base / "sgmp_bench" / "convex"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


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
