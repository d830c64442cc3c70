"""The object set: splits, geometry, graspability, mass, scaling and the convex cache.

Pure geometry (no physics engine); CoACD runs only on the smallest mesh, for the cache tests.
"""

import json
import re
import shutil
import warnings

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from sgmp_bench import decomposition, object_set
from sgmp_bench.objects import CATALOGUE, SPLITS, get_object, scaled, split_objects, surface_points

ALL = [n for s in SPLITS for n in split_objects(s)]


def categories(split: str) -> set[str]:
    return {get_object(n).category for n in split_objects(split)}


def test_split_sizes_and_categories():
    assert [len(split_objects(s)) for s in SPLITS] == [32, 7, 5]
    assert len(categories("train")) == 8
    assert categories("unseen_instance") <= categories("train")
    assert not categories("unseen_category") & categories("train")
    assert len(set(ALL)) == len(ALL)
    for name in ALL:
        assert re.fullmatch(rf"{get_object(name).category}_\d\d", name)


def test_generator_reproduces_committed_splits():
    committed = json.loads(object_set.SPLITS_FILE.read_text())
    assert object_set.generate_splits(committed["seed"]) == committed


def test_catalogue_unchanged():
    assert CATALOGUE["cube5"].boxes[0].size == (0.05, 0.05, 0.05)
    assert CATALOGUE["block"].boxes[0].size == (0.08, 0.05, 0.04)
    assert get_object("cube5") is CATALOGUE["cube5"]
    with pytest.raises(KeyError, match="split_objects"):
        get_object("teapot_00")
    with pytest.raises(KeyError, match="unseen_category"):
        split_objects("test")


@pytest.mark.parametrize("name", ALL)
def test_object_geometry(name):
    obj = get_object(name)
    assert obj.name == "object" and obj.category == object_set.split_table()[name]["category"]
    assert obj.max_dimension == pytest.approx(object_set.MAX_DIMENSION, rel=0.01)
    v = obj.local_vertices()
    assert np.allclose((v.min(axis=0) + v.max(axis=0)) / 2, 0, atol=1e-3)  # centred
    extents = np.ptp(v, axis=0)
    assert object_set.grasp_failure(extents, object_set.shape_of(name).rim) is None
    lo, hi = object_set.MASS_RANGE
    assert lo <= obj.mass <= hi
    assert obj.boxes or obj.convex_parts
    assert len(obj.convex_parts) <= decomposition.DecompositionParams().max_convex_hull
    for part in obj.convex_parts:
        pts = np.asarray(part.vertices)
        hull = ConvexHull(pts)
        assert 4 <= len(pts) <= object_set.MAX_HULL_VERTICES
        assert len(hull.vertices) == len(pts), "every vertex is a hull vertex: the part is convex"
        assert hull.volume > 1e-8, "no degenerate slivers (MuJoCo rejects near-zero volumes)"


def test_graspability_rule():
    ok, flat, wide = (0.1, 0.05, 0.03), (0.1, 0.05, 0.015), (0.1, 0.09, 0.03)
    assert object_set.grasp_failure(np.array(ok), None) is None
    assert "flat" in object_set.grasp_failure(np.array(flat), None)
    assert "wide" in object_set.grasp_failure(np.array(wide), None)
    assert object_set.grasp_failure(np.array(wide), rim=(0.005, 0.08)) is None
    assert object_set.grasp_failure(np.array(wide), rim=(0.005, 0.01)) is not None


def test_surface_points_on_set_objects():
    rng = np.random.default_rng(0)
    for name in ("mug_00", "l_shape_00", "capsule_00"):
        obj = get_object(name)
        pts = surface_points(obj, 200, rng)
        assert pts.shape == (200, 3)
        v = obj.local_vertices()
        assert np.all(pts >= v.min(axis=0) - 1e-9) and np.all(pts <= v.max(axis=0) + 1e-9)


@pytest.mark.parametrize("name", ["cube5", "l_shape_01", "bowl_00"])
def test_scaled(name):
    obj = get_object(name)
    big = scaled(obj, 1.2)
    assert big.max_dimension == pytest.approx(1.2 * obj.max_dimension)
    assert big.mass == pytest.approx(1.2**3 * obj.mass)
    assert np.allclose(big.local_vertices(), 1.2 * obj.local_vertices())
    assert (big.name, big.category, big.friction) == (obj.name, obj.category, obj.friction)
    with pytest.raises(ValueError):
        scaled(obj, 0.0)


def coacd_objects() -> list[str]:
    return [n for n in ALL if not get_object(n).boxes and len(get_object(n).convex_parts) > 1]


def test_committed_cache_covers_the_set():
    """A fresh clone never runs CoACD: every decomposed object's entry is committed."""
    names = coacd_objects()
    assert {n.rsplit("_", 1)[0] for n in names} == {"bowl", "mug", "ring", "bottle"}
    for name in names:
        s = object_set.shape_of(name)
        key = decomposition.mesh_key(s.vertices, s.faces, decomposition.DecompositionParams())
        assert (decomposition.DEFAULT_CACHE_DIR / f"{key}.npz").is_file(), name


def _entry(name: str):
    s = object_set.shape_of(name)
    params = decomposition.DecompositionParams()
    key = decomposition.mesh_key(s.vertices, s.faces, params)
    return s, params, f"{key}.npz"


def _same(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(np.allclose(x, y, atol=1e-9) for x, y in zip(a, b, strict=True))


def test_cache_rebuilds_corrupt_and_missing_entries(tmp_path, monkeypatch):
    name = "bottle_00"  # the quickest CoACD run of the set (about a second)
    s, params, fname = _entry(name)
    committed = decomposition.convex_decomposition(s.vertices, s.faces, params)
    monkeypatch.setenv(decomposition.CACHE_ENV, str(tmp_path))

    # missing: computed and stored, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rebuilt = decomposition.convex_decomposition(s.vertices, s.faces, params)
    assert (tmp_path / fname).is_file() and _same(rebuilt, committed)

    # garbage bytes: rebuilt with a warning, same hulls
    (tmp_path / fname).write_bytes(b"not an npz file")
    with pytest.warns(UserWarning, match="rebuilding"):
        rebuilt = decomposition.convex_decomposition(s.vertices, s.faces, params)
    assert _same(rebuilt, committed)
    assert _same(decomposition.convex_decomposition(s.vertices, s.faces, params), committed)


@pytest.mark.parametrize("damage", ["wrong_key", "wrong_shape", "bad_counts"])
def test_cache_rejects_malformed_entries(tmp_path, damage):
    s, params, fname = _entry("bottle_00")
    shutil.copy(decomposition.DEFAULT_CACHE_DIR / fname, tmp_path / fname)
    committed = decomposition.convex_decomposition(s.vertices, s.faces, params, cache=tmp_path)
    with np.load(tmp_path / fname) as z:
        entry = {k: z[k] for k in z.files}
    if damage == "wrong_key":
        entry["key"] = np.array("0" * 24)
    elif damage == "wrong_shape":
        entry["vertices"] = entry["vertices"][:, :2]
    else:
        entry["counts"] = entry["counts"] + 1
    np.savez(tmp_path / fname, **entry)
    with pytest.warns(UserWarning, match="unusable"):
        rebuilt = decomposition.convex_decomposition(s.vertices, s.faces, params, cache=tmp_path)
    assert _same(rebuilt, committed)


def test_mesh_key_depends_on_mesh_and_params():
    s = object_set.shape_of("ring_00")
    p = decomposition.DecompositionParams()
    k = decomposition.mesh_key(s.vertices, s.faces, p)
    assert k == decomposition.mesh_key(s.vertices.copy(), s.faces.copy(), p)
    assert k != decomposition.mesh_key(s.vertices * 1.01, s.faces, p)
    assert k != decomposition.mesh_key(
        s.vertices, s.faces, decomposition.DecompositionParams(threshold=0.05)
    )


def test_simplify_hull_caps_vertices():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    out = decomposition.simplify_hull(pts, 64)
    assert len(out) <= 64 and len(ConvexHull(out).vertices) == len(out)
    assert ConvexHull(out).volume > 0.8 * ConvexHull(pts).volume


def _check_outward(vertices):
    from sgmp_bench.hull import outward_hull

    v = np.asarray(vertices, float)
    h = outward_hull(v)
    a, b, c = v[h.triangles[:, 0]], v[h.triangles[:, 1]], v[h.triangles[:, 2]]
    normals = np.cross(b - a, c - a)
    # each triangle's right-hand normal points away from the hull's interior
    away = np.einsum("ij,ij->i", normals, (a + b + c) / 3 - v.mean(axis=0))
    assert (away > 0).all()
    assert h.volume == pytest.approx(ConvexHull(v).volume)
    return h


def test_hull_triangles_face_outward_on_every_object_part_and_random_clouds():
    """scipy's simplices are unordered: half faced inward and were culled on PyBullet and SAPIEN
    (see-through hulls). Every part of every object, and random clouds, wind outward here."""
    raw_inward = 0
    for name in ALL:
        for part in get_object(name).convex_parts:
            _check_outward(part.vertices)
            v = np.asarray(part.vertices, float)
            hull = ConvexHull(v)
            a, b, c = (v[hull.simplices[:, j]] for j in range(3))
            raw_inward += int(
                (np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0).sum()
            )
    assert raw_inward > 0  # the defect this guards against is real in scipy's output
    rng = np.random.default_rng(0)
    for _ in range(20):
        _check_outward(rng.normal(size=(int(rng.integers(4, 60)), 3)) * rng.uniform(0.01, 1, 3))
