import numpy as np
import open3d as o3d
import pytest

from sgmp_bench.camera import PointCloudConfig, make_point_cloud, normals_at
from sgmp_bench.spec import SEG_BIN, SEG_HAND, SEG_OBJECT, SEG_TABLE


def _scene_cloud(rng):
    table = np.c_[rng.uniform(-0.3, 0.3, (4000, 2)), np.zeros(4000)]
    # a sphere of radius 4 cm at (0.1, 0, 0.05): outward normals are known
    d = rng.normal(size=(3000, 3))
    sphere = 0.04 * d / np.linalg.norm(d, axis=1, keepdims=True) + [0.1, 0.0, 0.05]
    hand = rng.uniform(-0.05, 0.05, (500, 3)) + [0.0, 0.0, 0.3]
    far = np.array([[2.0, 2.0, 0.0]] * 50)
    pts = np.concatenate([table, sphere, hand, far])
    labels = np.concatenate(
        [
            np.full(4000, SEG_TABLE),
            np.full(3000, SEG_OBJECT),
            np.full(500, SEG_HAND),
            np.full(50, SEG_BIN),
        ]
    )
    return pts, labels


def test_sizes_order_and_segmentation(rng):
    pts, labels = _scene_cloud(rng)
    cfg = PointCloudConfig(n_object=100, n_background=300)
    pc = make_point_cloud(pts, labels, SEG_OBJECT, cfg, rng)
    assert pc.points.shape == (400, 3) and pc.normals.shape == (400, 3)
    assert pc.is_object[:100].all() and not pc.is_object[100:].any()
    obj = pc.points[:100]
    assert np.allclose(np.linalg.norm(obj - [0.1, 0, 0.05], axis=1), 0.04, atol=0.006)
    bg = pc.points[100:]
    assert np.all(bg[:, 2] < 0.01), "hand points must not reach the background"
    assert np.all(np.abs(bg[:, :2]) <= 0.4), "points outside the workspace are cropped"


def test_object_normals_point_outwards_and_background_up(rng):
    pts, labels = _scene_cloud(rng)
    pc = make_point_cloud(pts, labels, SEG_OBJECT, PointCloudConfig(), rng)
    radial = pc.points[pc.is_object] - np.array([0.1, 0, 0.05])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.mean(np.einsum("ij,ij->i", radial, pc.normals[pc.is_object])) > 0.9
    assert np.all(pc.normals[~pc.is_object][:, 2] >= 0)
    assert np.allclose(np.linalg.norm(pc.normals, axis=1), 1.0, atol=1e-5)


def test_voxel_sizes_bound_the_point_density(rng):
    pts, labels = _scene_cloud(rng)
    cfg = PointCloudConfig(n_object=5000, n_background=5000)
    pc = make_point_cloud(pts, labels, SEG_OBJECT, cfg, rng)
    # with replacement: unique points are at most the occupied voxels
    n_obj_unique = len(np.unique(pc.points[pc.is_object], axis=0))
    assert n_obj_unique < 0.5 * 3000  # 1 cm voxels on a 4 cm sphere
    n_bg_unique = len(np.unique(pc.points[~pc.is_object], axis=0))
    assert n_bg_unique <= (0.6 / 0.02 + 1) ** 2


def test_invisible_object_is_flagged(rng):
    pts, labels = _scene_cloud(rng)
    keep = labels != SEG_OBJECT
    pc = make_point_cloud(pts[keep], labels[keep], SEG_OBJECT, PointCloudConfig(), rng)
    assert pc.n_object_observed == 0
    assert pc.points.shape == (1400, 3)


@pytest.mark.parametrize("radius", [0.02, 0.05])
def test_normals_at_the_sampled_points_are_open3d_estimate(rng, radius):
    # open3d's hybrid-search estimate on the whole cloud, then the sampled rows: the same
    # normals up to sign (positions at random, so no two neighbours tie in distance)
    for _ in range(5):
        plane = np.c_[rng.uniform(-0.2, 0.2, (600, 2)), rng.normal(0, 0.003, 600)]
        d = rng.normal(size=(400, 3))
        ball = 0.04 * d / np.linalg.norm(d, axis=1, keepdims=True) + [0.1, 0.0, 0.1]
        far = rng.uniform(2, 3, (3, 3))  # isolated: fewer than three neighbours
        cloud = np.concatenate([plane, ball, far])
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=16))
        at = np.r_[rng.choice(1000, 200), 1000, 1001, 1002]
        ours = normals_at(cloud, at, radius)
        ref = np.asarray(pcd.normals)[at]
        assert np.allclose(np.linalg.norm(ours, axis=1), 1.0)
        cos = np.abs(np.einsum("ij,ij->i", ours, ref))
        assert cos.min() > 1 - 1e-6, cos.min()
