"""Convex decomposition of meshes with CoACD, cached on disk by content.

A non-convex mesh becomes a few convex hulls (vertex arrays, the mesh's frame and units). CoACD
takes seconds to a minute per mesh, so each result is stored once as `<key>.npz`, where the key
hashes the mesh (vertices rounded to a micron, faces) and every parameter that shapes the result.
The built-in object set's entries are committed in `sgmp_bench/assets/convex/`, so a fresh clone
never runs CoACD; set SGMP_CACHE_DIR to use another folder. An unreadable, malformed or mismatched
entry is rebuilt with a warning.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

DEFAULT_CACHE_DIR = Path(__file__).parent / "assets" / "convex"
CACHE_ENV = "SGMP_CACHE_DIR"
FORMAT_VERSION = 1  # bump when the stored layout or the post-processing below changes


@dataclass(frozen=True)
class DecompositionParams:
    """CoACD settings plus our post-processing caps.

    Physics cost grows with hulls x vertices, so both are capped: CoACD stops at
    `max_convex_hull` hulls, each hull is then cut to at most `max_hull_vertices` vertices, and
    hulls under `min_volume_fraction` of the total hull volume are dropped (slivers that only
    slow contacts down and that MuJoCo rejects when their volume is near zero).
    """

    threshold: float = 0.08  # CoACD concavity threshold (lower: more, tighter hulls)
    max_convex_hull: int = 12
    preprocess_mode: str = "off"  # the generated meshes are already closed manifolds
    resolution: int = 2000
    mcts_iterations: int = 150
    max_hull_vertices: int = 64
    min_volume_fraction: float = 0.005
    seed: int = 0


def cache_dir() -> Path:
    """The cache folder: $SGMP_CACHE_DIR if set, else the package's committed assets."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else DEFAULT_CACHE_DIR


def quantise(vertices: np.ndarray) -> np.ndarray:
    """Vertices rounded to a micron (metres in, metres out): the mesh that is hashed and
    decomposed, so last-bit float differences between machines do not change the key."""
    return np.round(np.asarray(vertices, dtype=np.float64), 6) + 0.0  # +0.0 folds -0.0 into 0.0


def mesh_key(vertices: np.ndarray, faces: np.ndarray, params: DecompositionParams) -> str:
    """Content hash (hex) of a quantised mesh and the decomposition parameters."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(quantise(vertices), dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(faces, dtype="<i8").tobytes())
    h.update(json.dumps({"v": FORMAT_VERSION, **asdict(params)}, sort_keys=True).encode())
    return h.hexdigest()[:24]


def convex_decomposition(
    vertices: np.ndarray,
    faces: np.ndarray,
    params: DecompositionParams | None = None,
    cache: Path | None = None,
) -> list[np.ndarray]:
    """Convex hulls (each an (n, 3) vertex array, n <= params.max_hull_vertices) covering the
    mesh, read from the cache or computed with CoACD and stored."""
    params = params or DecompositionParams()
    folder = cache if cache is not None else cache_dir()
    key = mesh_key(vertices, faces, params)
    path = folder / f"{key}.npz"
    if path.exists():
        try:
            return _load(path, key, params)
        except Exception as e:  # any damage means "rebuild", never a crash
            warnings.warn(f"convex cache entry {path} is unusable ({e}); rebuilding", stacklevel=2)
    hulls = _decompose(quantise(vertices), np.asarray(faces), params)
    try:
        _store(path, key, hulls)
    except OSError as e:
        warnings.warn(f"could not write convex cache entry {path} ({e})", stacklevel=2)
    return hulls


def simplify_hull(points: np.ndarray, max_vertices: int) -> np.ndarray:
    """The convex hull's vertices, cut to `max_vertices` by farthest-point sampling (which keeps
    the extreme points, so the hull shrinks little)."""
    pts = np.asarray(points, dtype=np.float64)
    verts = pts[ConvexHull(pts).vertices]
    if len(verts) <= max_vertices:
        return verts
    centre = verts.mean(axis=0)
    chosen = [int(np.argmax(np.linalg.norm(verts - centre, axis=1)))]
    dist = np.linalg.norm(verts - verts[chosen[0]], axis=1)
    while len(chosen) < max_vertices:
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(verts - verts[i], axis=1))
    kept = verts[np.sort(chosen)]
    return kept[np.sort(ConvexHull(kept).vertices)]


def _decompose(vertices: np.ndarray, faces: np.ndarray, params: DecompositionParams) -> list:
    try:
        import coacd
    except ImportError:
        raise ImportError(
            "convex decomposition needs coacd: pip install coacd==1.0.14 (or restore the "
            f"committed cache entries in {DEFAULT_CACHE_DIR})"
        ) from None
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(vertices, faces),
        threshold=params.threshold,
        max_convex_hull=params.max_convex_hull,
        preprocess_mode=params.preprocess_mode,
        resolution=params.resolution,
        mcts_iterations=params.mcts_iterations,
        decimate=True,
        max_ch_vertex=params.max_hull_vertices,
        seed=params.seed,
    )
    hulls = [simplify_hull(np.asarray(v), params.max_hull_vertices) for v, _ in parts]
    vols = np.array([ConvexHull(h).volume for h in hulls])
    keep = vols >= params.min_volume_fraction * vols.sum()
    return [h for h, k in zip(hulls, keep, strict=True) if k]


def _store(path: Path, key: str, hulls: list[np.ndarray]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp,
        key=np.array(key),
        vertices=np.concatenate(hulls).astype(np.float64),
        counts=np.array([len(h) for h in hulls], dtype=np.int64),
    )
    tmp.replace(path)  # atomic: a reader never sees half a file


def _load(path: Path, key: str, params: DecompositionParams) -> list[np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        stored_key, verts, counts = str(z["key"]), z["vertices"], z["counts"]
    if stored_key != key:
        raise ValueError(f"stored key {stored_key!r} does not match {key!r}")
    if verts.ndim != 2 or verts.shape[1] != 3 or not np.all(np.isfinite(verts)):
        raise ValueError(f"vertices have shape {verts.shape} or are not finite")
    if counts.ndim != 1 or counts.sum() != len(verts) or np.any(counts < 4):
        raise ValueError("hull vertex counts do not add up")
    if np.any(counts > params.max_hull_vertices):
        raise ValueError(f"a hull has more than {params.max_hull_vertices} vertices")
    return np.split(verts, np.cumsum(counts)[:-1])
