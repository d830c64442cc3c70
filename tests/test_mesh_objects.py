"""Objects from outside the set: mesh files (anything trimesh loads) and registered objects, from
Python and from a suite, on every engine; geometry names that do not collide between objects."""

import dataclasses

import numpy as np
import pytest
import trimesh

from sgmp_bench import objects
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.suite import SuiteError, load_suite
from sgmp_bench.objects import get_object, mesh_object, register_object
from sgmp_bench.spec import SceneSpec, default_rig
from sgmp_bench.tasks.base import settle
from tests.conftest import BACKENDS, make_backend

SMALL = dict(camera_size=64, n_object_points=32, n_background_points=96)


@pytest.fixture
def meshes(tmp_path, monkeypatch):
    """A 40 mm cube in millimetres (STL) and a non-convex bottle in metres (OBJ; the set's
    bottle_00, the quickest CoACD run of the set), with the convex cache in the test's folder."""
    from sgmp_bench.object_set import shape_of

    monkeypatch.setenv("SGMP_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "cache").mkdir()
    cube = tmp_path / "cube_mm.stl"
    trimesh.creation.box(extents=(40, 40, 40)).export(cube)
    shape = shape_of("bottle_00")
    bottle = tmp_path / "bottle.obj"
    trimesh.Trimesh(shape.vertices, shape.faces).export(bottle)
    return cube, bottle


def test_a_convex_mesh_becomes_one_hull_with_mass_from_density(meshes):
    cube, _ = meshes
    obj = mesh_object(cube, scale=0.001, density=400.0)
    assert len(obj.convex_parts) == 1 and not obj.boxes
    assert obj.max_dimension == pytest.approx(0.04)
    assert obj.mass == pytest.approx(400.0 * 0.04**3)
    v = obj.local_vertices()
    np.testing.assert_allclose((v.min(0) + v.max(0)) / 2, 0.0, atol=1e-9)  # frame at its centre
    assert mesh_object(cube, scale=0.001, density=400.0) is obj  # read once


def test_a_non_convex_mesh_is_decomposed_once_into_the_cache(meshes, tmp_path):
    _, bottle = meshes
    obj = mesh_object(bottle, density=500.0)
    assert len(obj.convex_parts) >= 2
    names = [p.name for p in obj.convex_parts]
    assert len(set(names)) == len(names)
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1  # CoACD's result stored
    volume = trimesh.load(bottle, force="mesh").volume
    assert obj.mass == pytest.approx(500.0 * volume, rel=1e-6)
    assert obj.max_dimension == pytest.approx(0.1, abs=0.002)


def test_bad_meshes_are_named_with_the_fix(meshes, tmp_path):
    cube, _ = meshes
    with pytest.raises(FileNotFoundError, match="nope.stl"):
        mesh_object(tmp_path / "nope.stl")
    with pytest.raises(ValueError, match="give the scale"):
        mesh_object(cube)  # 40 m across in metres
    junk = tmp_path / "junk.obj"
    junk.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match="junk.obj"):
        mesh_object(junk)


def test_register_object_makes_a_name_usable_by_tasks(meshes):
    cube, _ = meshes
    obj = mesh_object(cube, scale=0.001)
    register_object("my_cube", obj)
    try:
        assert get_object("my_cube") is obj
        with pytest.raises(ValueError, match="object set"):
            register_object("mug_03", obj)
        env = SgmpEnv(backend="fake", task_options={"object": "my_cube"}, **SMALL)
        try:
            _, info = env.reset(seed=0)
            assert info["object"] == "my_cube" and env.object.max_dimension == pytest.approx(0.04)
        finally:
            env.close()
    finally:
        objects.CATALOGUE.pop("my_cube")


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_mesh_file_is_a_doublebin_object_on_every_engine(meshes, backend):
    _, bottle = meshes
    env = SgmpEnv(backend=backend, task_options={"object": str(bottle)}, **SMALL)
    try:
        obs, info = env.reset(seed=1)
        assert info["object"] == str(bottle) and env.cloud.n_object_observed > 0
        pos, _ = env.backend.get_object_pose("object")
        floor = env.scene.bins[0].floor_z
        assert floor < pos[2] < 0.1  # it came to rest in a bin
    finally:
        env.close()


def test_a_suite_names_a_mesh_file_and_a_missing_one_fails_before_simulation(meshes, tmp_path):
    _, bottle = meshes
    text = "name: m\ntask: DoubleBin-v0\ntask_options: {{object: {}}}\n"
    good = tmp_path / "good.yaml"
    good.write_text(text.format(bottle))
    assert load_suite(good).task_options["object"] == str(bottle)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.format(tmp_path / "missing.obj"))
    with pytest.raises(SuiteError, match=r"bad.yaml:3: DoubleBin-v0: mesh file .*missing.obj"):
        load_suite(bad)


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_objects_of_the_set_share_a_scene(backend):
    """Both have parts named object_hull00: each engine keeps them apart (MuJoCo refused)."""
    a = dataclasses.replace(get_object("mug_00"), name="a")
    b = dataclasses.replace(get_object("bowl_00"), name="b")
    assert a.convex_parts[0].name == b.convex_parts[0].name
    scene = SceneSpec(objects=(a, b), cameras=default_rig(32, 32))
    sim = make_backend(backend, scene)
    try:
        sim.set_object_pose("a", np.array([0.0, -0.135, 0.08]), np.array([1.0, 0, 0, 0]))
        sim.set_object_pose("b", np.array([0.0, 0.135, 0.08]), np.array([1.0, 0, 0, 0]))
        settle(sim, "a")
        _, seg = sim.render(scene.cameras[0])
        assert {scene.object_label("a"), scene.object_label("b")} <= set(np.unique(seg))
    finally:
        sim.close()
