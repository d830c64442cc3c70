"""Rendering parity on every object: each object of the set (all splits: box unions,
single hulls, CoACD hulls) and each task's objects, seen by cameras drawn at random (pose, field
of view, image size), covers the same pixels on MuJoCo, PyBullet and SAPIEN (within 2% + 2 px
per camera), and its fused clouds agree (Chamfer p95 < 3 mm). The suites' fixed cameras hid
see-through hulls before."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sgmp_bench import registry
from sgmp_bench.camera import depth_to_world
from sgmp_bench.objects import get_object, object_names
from sgmp_bench.spec import CameraSpec, SceneSpec
from tests.conftest import BACKENDS, make_backend


def _objects():
    out = {name: get_object(name) for name in object_names()}
    for task in registry.names("task"):
        ep = registry.make_task(task).sample(None, ())
        out[f"{task}:{ep.object_key}"] = ep.object
    return out


OBJECTS = _objects()


def _cameras(rng, n=3):
    cams = []
    for i in range(n):
        az, el, r = rng.uniform(0, 2 * np.pi), rng.uniform(-0.3, 1.3), rng.uniform(0.25, 0.5)
        pos = r * np.array([np.cos(az) * np.cos(el), np.sin(az) * np.cos(el), np.sin(el)])
        size = int(rng.integers(64, 129))
        cams.append(
            CameraSpec(
                f"cam{i}",
                tuple(pos + [0, 0, 0.25]),
                (0.0, 0.0, 0.25),
                width=size,
                height=size,
                fovy_deg=float(rng.uniform(30, 60)),
            )
        )
    return tuple(cams)


def _random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_every_object_renders_alike_on_every_engine(name):
    rng = np.random.default_rng(sum(map(ord, name)))
    obj = dataclasses.replace(OBJECTS[name], name="object")
    scene = SceneSpec(bins=(), objects=(obj,), cameras=_cameras(rng))
    pose = (np.array([0.0, 0.0, 0.25]), _random_quat(rng))  # in the air, seen from all around
    pixels, clouds = {}, {}
    for backend in BACKENDS:
        b = make_backend(backend, scene)
        try:
            b.set_object_pose("object", *pose)
            b.teleport_hand(np.array([0.3, 0.3, 0.9, 0.0]), 0.04)  # out of every view
            label = scene.object_label("object")
            pixels[backend], pts = [], []
            for cam in scene.cameras:
                depth, seg = b.render(cam)
                mask = seg == label
                pixels[backend].append(int(mask.sum()))
                world, flat = depth_to_world(np.where(mask, depth, 0.0), cam)
                pts.append(world)
            clouds[backend] = np.concatenate(pts)
        finally:
            b.close()
    ref = np.asarray(pixels["mujoco"])
    assert np.all(ref > 20), f"the object is barely in view: {ref}"
    for backend in BACKENDS[1:]:
        got = np.asarray(pixels[backend])
        assert np.all(np.abs(got - ref) <= 0.02 * ref + 2), f"{backend}: {got} vs mujoco {ref}"
        d1 = cKDTree(clouds["mujoco"]).query(clouds[backend])[0]
        d2 = cKDTree(clouds[backend]).query(clouds["mujoco"])[0]
        p95 = float(np.percentile(np.r_[d1, d2], 95))
        assert p95 < 0.003, f"{backend}: Chamfer p95 {p95 * 1000:.1f} mm"


def test_sapien_cameras_leave_the_process_wide_shader_setting_as_it_was():
    """SAPIEN's camera shader pack is one setting per process, read when a camera is made: the
    backend makes its cameras with the `trivial` pack and puts the setting back, so another SAPIEN
    user in the process (ManiSkill's cameras, the peer-success tests) keeps its own."""
    import sapien

    from backends.sapien import CAMERA_SHADER

    before = sapien.render.get_camera_shader_dir()
    b = make_backend("sapien", SceneSpec(cameras=(CameraSpec("c", (0.6, 0.0, 0.5), (0, 0, 0)),)))
    try:
        assert sapien.render.get_camera_shader_dir() == before
        assert not before.endswith(CAMERA_SHADER)
        depth, labels = b.render(b.scene.cameras[0])
        assert (depth > 0).mean() > 0.5 and (labels > 0).any()  # the table, drawn
    finally:
        b.close()
