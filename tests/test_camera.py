import numpy as np
import pytest

from sgmp_bench.camera import (
    camera_to_world,
    composite,
    depth_to_world,
    fuse_rig,
    intrinsics,
    project,
    static_picture,
    unproject,
)
from sgmp_bench.spec import SEG_OBJECT, SEG_TABLE, BoxSpec, CameraSpec, quat_to_matrix, yaw_quat

CAM = CameraSpec("c", (0.6, 0.2, 0.5), (0.0, 0.0, 0.0), width=160, height=120, fovy_deg=50)


def test_intrinsics_follow_the_vertical_fov():
    k = intrinsics(CAM)
    assert k[1, 1] == pytest.approx(60 / np.tan(np.radians(25)))
    assert k[0, 0] == k[1, 1]
    assert (k[0, 2], k[1, 2]) == (79.5, 59.5)


def test_camera_frame_is_opencv():
    t = camera_to_world(CAM)
    r = t[:3, :3]
    assert np.allclose(r.T @ r, np.eye(3))
    assert np.linalg.det(r) == pytest.approx(1.0)
    forward = -np.asarray(CAM.position) / np.linalg.norm(CAM.position)
    assert np.allclose(r[:, 2], forward)  # z looks at the target
    assert r[:, 1] @ np.array([0, 0, 1]) < 0  # y points down in the world


def test_world_pixel_world_round_trip(rng):
    pts = rng.uniform(-0.2, 0.2, (500, 3))
    uv, depth = project(pts, CAM)
    assert np.all(depth > 0)
    assert np.allclose(unproject(uv, depth, CAM), pts, atol=1e-9)


def test_look_at_point_projects_to_the_principal_point():
    uv, _ = project(np.zeros((1, 3)), CAM)
    assert np.allclose(uv[0], [79.5, 59.5])


def test_depth_image_back_projection_skips_empty_pixels():
    depth = np.zeros((CAM.height, CAM.width), np.float32)
    depth[10, 20] = 0.7
    pts, flat = depth_to_world(depth, CAM)
    assert flat.tolist() == [10 * CAM.width + 20]
    uv, d = project(pts, CAM)
    assert np.allclose(uv[0], [20, 10]) and d[0] == pytest.approx(0.7)


def test_back_projection_is_unproject_of_every_valid_pixel_at_random_cameras(rng):
    # depth_to_world uses per-camera cached rays; unproject is the formula
    for _ in range(20):
        cam = CameraSpec(
            "c",
            tuple(rng.uniform(-1, 1, 3) + [0, 0, 1.5]),
            tuple(rng.uniform(-0.2, 0.2, 3)),
            width=int(rng.integers(8, 160)),
            height=int(rng.integers(8, 160)),
            fovy_deg=float(rng.uniform(30, 80)),
        )
        depth = rng.uniform(0.3, 2.0, (cam.height, cam.width)).astype(np.float32)
        depth[rng.random(depth.shape) < 0.3] = 0.0
        depth[0, 0] = np.nan
        pts, flat = depth_to_world(depth, cam)
        want = np.flatnonzero(np.isfinite(depth) & (depth > 0))
        assert flat.tolist() == want.tolist()
        v, u = np.divmod(flat, cam.width)
        ref = unproject(np.stack([u, v], 1), depth.reshape(-1)[flat], cam)
        assert np.abs(pts - ref).max() < 1e-12


def _box_surface_distance(p_local: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(p_local) - half
    outside = np.linalg.norm(np.maximum(q, 0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0)
    return np.abs(outside + inside)


def test_rendered_table_and_box_match_their_surfaces(sim, scene):
    backend, _ = sim
    pos, quat = np.array([0.05, 0.13, 0.2]), np.array(yaw_quat(0.4))
    backend.set_object_pose("object", pos, quat)  # floating: nothing moves before rendering
    frames = [(c, *backend.render(c)) for c in scene.cameras]
    pts, labels, _ = fuse_rig(frames)
    table = pts[labels == SEG_TABLE]
    assert len(table) > 1000
    # the table top outside the bins is the plane z = 0
    assert np.mean(np.abs(table[:, 2])) < 0.002
    obj = pts[labels == SEG_OBJECT]
    assert len(obj) > 100
    local = (obj - pos) @ quat_to_matrix(quat)
    half = np.asarray(scene.objects[0].boxes[0].size) / 2
    assert np.mean(_box_surface_distance(local, half)) < 0.002


def _unit(q):
    return q / np.linalg.norm(q)


def _inside(points, box, tol):
    """Whether world points lie within a BoxSpec grown by tol."""
    r = quat_to_matrix(box.quat)
    local = (points - np.asarray(box.pos)) @ r
    return np.all(np.abs(local) <= np.asarray(box.size) / 2 + tol, axis=1)


def test_static_picture_is_the_exact_ray_cast_of_its_boxes(rng):
    """Random cameras and turned boxes: every hit pixel back-projects onto the surface of the box
    its label names, and the ray through a pixel centre meets no box before the pixel's depth
    (dense samples along it stay outside all of them; out to 3 m for an empty pixel)."""
    for _ in range(6):
        boxes = [
            (
                BoxSpec(
                    f"b{i}",
                    tuple(rng.uniform(0.02, 0.3, 3)),
                    tuple(rng.uniform(-0.2, 0.2, 3)),
                    tuple(_unit(rng.normal(size=4))),
                ),  # any turn
                i + 1,
            )
            for i in range(3)
        ]
        eye = rng.uniform(0.5, 0.9, 3) * rng.choice([-1, 1], 3)
        cam = CameraSpec(
            "r",
            tuple(eye),
            tuple(rng.uniform(-0.05, 0.05, 3)),
            width=int(rng.integers(40, 90)),
            height=int(rng.integers(30, 70)),
            fovy_deg=float(rng.uniform(30, 70)),
        )
        depth, labels = static_picture(cam, boxes)
        assert depth.shape == labels.shape == (cam.height, cam.width)
        pts, flat = depth_to_world(depth, cam)
        lab = labels.reshape(-1)[flat]
        assert (lab > 0).all() and (labels.reshape(-1)[depth.reshape(-1) == 0] == 0).all()
        for box, label in boxes:
            mine = pts[lab == label]
            assert _inside(mine, box, 1e-6).all()  # on (not beyond) its box
            assert not _inside(mine, box, -1e-4).any()  # on the surface, not inside
        # each ray, sampled densely, meets no box before its depth (3 m where it is empty)
        ts = np.linspace(0.01, 3.0, 600)
        for i in rng.choice(depth.size, 300, replace=False):
            v, u = divmod(int(i), cam.width)
            d = depth[v, u] if depth[v, u] > 0 else 3.0
            t = ts[ts < d - 1e-4]
            ray = unproject(np.tile([u, v], (len(t), 1)).astype(float), t, cam)
            assert not any(_inside(ray, b, 0.0).any() for b, _ in boxes)


def test_composite_keeps_the_nearer_surface():
    depth = np.array([[0.5, 0.0, 0.9, 0.7]], np.float32)
    labels = np.array([[4, 0, 3, 4]], np.int32)
    static = (np.array([[0.8, 0.6, 0.4, 0.0]], np.float32), np.array([[1, 2, 1, 0]], np.int32))
    d, lab = composite(depth, labels, static)
    assert np.allclose(d, [[0.5, 0.6, 0.4, 0.7]])
    assert lab.tolist() == [[4, 2, 1, 4]]
