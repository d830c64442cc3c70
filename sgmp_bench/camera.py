"""Camera maths and point clouds, written once for every backend.

Convention: OpenCV. A camera frame has x right, y down, z forward (the optical axis). Pixel (u, v)
is column u, row v, with integer coordinates at pixel centres; the principal point is the image
centre ((W - 1) / 2, (H - 1) / 2). Depth is metric distance along the optical axis; 0 = no return.

Backends only render; `fuse_rig` and `make_point_cloud` turn their depth and segmentation images
into the observation's point clouds (`rig_point_cloud`: the two in one pass, camera by camera,
with the same result; the env's path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sgmp_bench.spec import (
    SEG_BIN,
    SEG_HAND,
    SEG_OBJECT,
    SEG_TABLE,
    BoxSpec,
    CameraSpec,
    quat_to_matrix,
)

# colours by segmentation label: none, table, bin/fixture, hand, object, second object / fixture
PALETTE = np.array(
    [[0, 0, 0], [150, 150, 150], [120, 90, 60], [60, 120, 220], [230, 60, 50], [60, 180, 75]],
    np.float32,
)


# ---- what every engine's render() does with its raw pictures ---------------------------------
def label_table(label_of: dict[int, int]) -> np.ndarray:
    """A lookup table from an engine's non-negative body / entity ids to segmentation labels
    (ids not in `label_of` map to 0, nothing). Built once per scene, used by `lookup_labels`."""
    table = np.zeros(max(label_of, default=0) + 1, dtype=np.int32)
    for k, label in label_of.items():
        table[k] = label
    return table


def lookup_labels(table: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Labels of an id picture; negative or unknown ids (nothing hit) are 0."""
    ids = np.asarray(ids)
    n = len(table)
    padded = np.append(table, 0).astype(np.int32, copy=False)  # index n: nothing
    if ids.dtype.kind == "u":  # SAPIEN's ids: no negatives, one pass
        return padded[np.minimum(ids, n)]
    ids = np.asarray(ids, np.int64)
    return padded[np.where((ids >= 0) & (ids < n), ids, n)]


def clear_invalid_depth(depth: np.ndarray, labels: np.ndarray, cam: CameraSpec) -> np.ndarray:
    """Depth set to 0 (no return) where nothing labelled was hit or the depth lies outside the
    camera's near and far planes, in place; returns it."""
    depth[(labels == 0) | (depth <= cam.near) | (depth >= cam.far * 0.999)] = 0.0
    return depth


def static_picture(
    cam: CameraSpec, boxes: list[tuple[BoxSpec, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """The depth (H, W) float32 and labels (H, W) int32 of static world-frame boxes alone, each
    ray through a pixel centre intersected exactly with every box (0 and 0 where it meets none
    in front of the camera): what a rasteriser draws of them, computed once per camera.

    For PyBullet, whose CPU renderer (TinyRenderer) pays ~0.2 us per covered pixel: the table
    and the bins cover ~85% of each default camera's pixels and took 2.4 of its 3.6 ms per
    128 x 128 picture. The static boxes are ray-cast here once and composited with the moving
    bodies' picture by depth (`composite`)."""
    k = intrinsics(cam)
    t = camera_to_world(cam)
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    rays = np.stack(
        [(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(u.shape)], -1
    ).reshape(-1, 3)  # camera frame, z = 1: a ray's parameter is the pixel's depth
    rays_w, origin = rays @ t[:3, :3].T, t[:3, 3]
    depth = np.full(len(rays), np.inf)
    labels = np.zeros(len(rays), np.int32)
    for box, label in boxes:
        r = quat_to_matrix(box.quat)
        half = np.asarray(box.size, float) / 2
        o = r.T @ (origin - np.asarray(box.pos, float))  # camera centre in the box frame
        d = rays_w @ r  # ray directions in the box frame
        with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to a face
            t1, t2 = (-half - o) / d, (half - o) / d
            near = np.nanmax(np.minimum(t1, t2), axis=1)
            far = np.nanmin(np.maximum(t1, t2), axis=1)
        closer = (near <= far) & (near > 0) & (near < depth)
        depth[closer] = near[closer]
        labels[closer] = label
    depth[~np.isfinite(depth)] = 0.0
    shape = (cam.height, cam.width)
    return depth.astype(np.float32).reshape(shape), labels.reshape(shape)


def composite(
    depth: np.ndarray, labels: np.ndarray, static: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """A picture of the moving bodies (depth, labels; depth 0 or beyond everything where nothing
    was hit) merged with a `static_picture` by depth: the nearer surface at every pixel."""
    s_depth, s_labels = static
    nearer = (s_labels > 0) & ((labels == 0) | (depth <= 0) | (s_depth < depth))
    return np.where(nearer, s_depth, depth), np.where(nearer, s_labels, labels)


def shaded_frame(depth: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """An RGB picture (H, W, 3) uint8 from a depth and segmentation render: one flat colour per
    label, darkened with distance. Built from what every engine renders alike, so the same
    scene looks the same on MuJoCo, PyBullet and SAPIEN (the env's rgb_array and the report)."""
    lab = np.clip(seg, 0, len(PALETTE) - 1)
    rgb = PALETTE[lab]
    valid = depth > 0
    if valid.any():
        d = depth[valid]
        shade = np.ones_like(depth)
        shade[valid] = 1.0 - 0.5 * (d - d.min()) / max(float(np.ptp(d)), 1e-6)
        rgb = rgb * shade[..., None]
    return rgb.clip(0, 255).astype(np.uint8)


SKY = np.array([232.0, 234.0, 238.0], np.float32)  # where the camera sees nothing
LIGHT = np.array([-0.35, -0.5, 1.0]) / np.linalg.norm([-0.35, -0.5, 1.0])  # world, from above


def lit_frame(depth: np.ndarray, seg: np.ndarray, cam: CameraSpec) -> np.ndarray:
    """A lit RGB picture (H, W, 3) uint8 of what `cam` sees: each label's colour (PALETTE: the
    table grey, the bins brown, the hand blue, the object red, other objects green) under one
    light from above and an ambient term, with the surface normals taken from the engine's depth
    picture (a deferred shading pass). Built from what every engine renders alike, so a scene
    looks the same on MuJoCo, PyBullet and SAPIEN."""
    h, w = depth.shape
    valid = (depth > 0) & np.isfinite(depth)
    z = np.where(valid, depth, depth[valid].max() if valid.any() else 1.0).astype(np.float64)
    k = intrinsics(cam)
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z], axis=-1)
    du, dv = np.gradient(pts, axis=1), np.gradient(pts, axis=0)
    n = np.cross(du, dv)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    n[np.einsum("hwc,hwc->hw", n, pts) > 0] *= -1  # facing the camera
    n_world = n @ camera_to_world(cam)[:3, :3].T
    shade = 0.35 + 0.65 * np.clip(n_world @ LIGHT, 0.0, 1.0)
    lab = np.clip(seg, 0, len(PALETTE) - 1)
    rgb = PALETTE[lab] * shade[..., None]
    rgb[~valid | (seg <= 0)] = SKY
    return rgb.clip(0, 255).astype(np.uint8)


def intrinsics(cam: CameraSpec) -> np.ndarray:
    """3x3 pinhole matrix K of a camera (square pixels, principal point at the image centre)."""
    fy = (cam.height / 2.0) / math.tan(math.radians(cam.fovy_deg) / 2.0)
    return np.array(
        [[fy, 0.0, (cam.width - 1) / 2.0], [0.0, fy, (cam.height - 1) / 2.0], [0.0, 0.0, 1.0]]
    )


def camera_to_world(cam: CameraSpec) -> np.ndarray:
    """4x4 transform from the OpenCV camera frame to the world frame."""
    pos = np.asarray(cam.position, dtype=float)
    forward = np.asarray(cam.look_at, dtype=float) - pos
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(cam.up, dtype=float))
    if np.linalg.norm(right) < 1e-9:
        raise ValueError(f"camera {cam.name!r}: 'up' is parallel to the viewing direction")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = right, down, forward, pos
    return t


def opencv_to_opengl_rotation() -> np.ndarray:
    """Rotation from OpenCV camera axes (x right, y down, z fwd) to OpenGL (y up, z back)."""
    return np.diag([1.0, -1.0, -1.0])


def project(points: np.ndarray, cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """World points (M, 3) -> pixel coordinates (M, 2) as (u, v) and depth (M,)."""
    t = np.linalg.inv(camera_to_world(cam))
    pc = points @ t[:3, :3].T + t[:3, 3]
    uvw = pc @ intrinsics(cam).T
    return uvw[:, :2] / uvw[:, 2:3], pc[:, 2]


def unproject(uv: np.ndarray, depth: np.ndarray, cam: CameraSpec) -> np.ndarray:
    """Pixel coordinates (M, 2) as (u, v) with depths (M,) -> world points (M, 3)."""
    k = intrinsics(cam)
    d = np.asarray(depth, dtype=np.float64)
    pc = np.stack([(uv[:, 0] - k[0, 2]) / k[0, 0] * d, (uv[:, 1] - k[1, 2]) / k[1, 1] * d, d], 1)
    t = camera_to_world(cam)
    return pc @ t[:3, :3].T + t[:3, 3]


def depth_to_world(depth: np.ndarray, cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image (H, W). Returns world points (M, 3) of the valid pixels and their
    flat pixel indices (M,) into the image. (`unproject` of every valid pixel, as the camera's
    origin plus depth times each pixel's ray, the rays computed once per camera.)"""
    flat = np.flatnonzero((depth > 0) & np.isfinite(depth))
    origin, rays = _pixel_rays(cam)
    d = depth.reshape(-1)[flat].astype(np.float64)
    return origin + rays[flat] * d[:, None], flat


_RAYS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _pixel_rays(cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """The camera's position (3,) and, per pixel in row-major order, the world-frame offset of
    the point at depth 1 along the optical axis (H x W, 3)."""
    origin, rays, _ = _camera_rays(cam)
    return origin, rays


def _camera_rays(cam: CameraSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_pixel_rays` and the same rays as three contiguous columns (3, H x W), computed once
    per camera: a column gathered by pixel index is a cheap 1-D take."""
    key = (
        tuple(cam.position),
        tuple(cam.look_at),
        tuple(cam.up),
        cam.width,
        cam.height,
        cam.fovy_deg,
    )
    if key not in _RAYS:
        if len(_RAYS) > 64:  # cameras jittered per episode: keep the cache small
            _RAYS.clear()
        k = intrinsics(cam)
        v, u = np.divmod(np.arange(cam.width * cam.height), cam.width)
        dirs = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(len(u))], 1)
        t = camera_to_world(cam)
        rays = dirs @ t[:3, :3].T
        _RAYS[key] = (t[:3, 3].copy(), rays, np.ascontiguousarray(rays.T))
    return _RAYS[key]


def fuse_rig(
    frames: list[tuple[CameraSpec, np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fuse (camera, depth, segmentation) frames into world points (M, 3), labels (M,) and the
    index of the camera each point came from (M,)."""
    pts, labels, src = [], [], []
    for i, (cam, depth, seg) in enumerate(frames):
        p, flat = depth_to_world(depth, cam)
        pts.append(p)
        labels.append(seg.reshape(-1)[flat])
        src.append(np.full(len(flat), i, dtype=np.int32))
    return np.concatenate(pts), np.concatenate(labels).astype(np.int32), np.concatenate(src)


@dataclass(frozen=True)
class PointCloudConfig:
    """How the observation's point cloud is made (the paper's defaults)."""

    object_voxel: float = 0.01
    background_voxel: float = 0.02
    n_object: int = 400
    n_background: int = 1000
    workspace_lo: tuple[float, float, float] = (-0.4, -0.4, -0.01)
    workspace_hi: tuple[float, float, float] = (0.4, 0.4, 0.45)
    normal_radius: float = 0.025
    # the hand's points: dropped, or kept among the background points (and flagged in
    # PointCloud.is_hand), as the authors' DoubleBin configuration keeps the gripper's points
    keep_hand: bool = False


@dataclass(frozen=True)
class PointCloud:
    """Sampled object points first, then background points. All arrays float32 except labels."""

    points: np.ndarray  # (N, 3) world frame
    normals: np.ndarray  # (N, 3) unit; object normals point outwards
    is_object: np.ndarray  # (N,) bool
    n_object_observed: int  # object points before sampling (0 = object not visible)
    is_hand: np.ndarray | None = None  # (N,) bool, background points on the hand; None: dropped


def crop(points: np.ndarray, lo, hi) -> np.ndarray:
    """Boolean mask of the points inside the axis-aligned box [lo, hi]."""
    keep = np.ones(len(points), bool)
    for j in range(points.shape[1]):  # column by column: no (M, 3) temporaries
        c = points[:, j]
        keep &= (c >= lo[j]) & (c <= hi[j])
    return keep


def voxel_down(points: np.ndarray, voxel: float) -> np.ndarray:
    """open3d voxel downsampling: the centroid of each occupied voxel, in open3d's order (which
    the observation samples from by index). A numpy version is ~1 ms cheaper per step on the
    background cloud, but reproducing open3d's order means reproducing its hash map's: left."""
    import open3d as o3d

    if len(points) == 0:
        return np.zeros((0, 3))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    return np.asarray(pcd.voxel_down_sample(voxel).points)


def normals_at(cloud: np.ndarray, at: np.ndarray, radius: float, max_nn: int = 16) -> np.ndarray:
    """Unit normals of `cloud` (M, 3) at its points `at` (indices (S,)): the direction of least
    variance of each point's `max_nn` nearest neighbours within `radius` (the point itself
    included), open3d's hybrid-search estimate, computed only where the observation samples
    (a few hundred of the downsampled cloud's thousands of points). Unoriented; (0, 0, 1)
    where fewer than three neighbours lie within the radius. Where neighbours tie in distance
    (a voxel grid on a flat surface) the two may keep different ones of them: 0.06% of the
    normals of DoubleBin observations differ from open3d's by more than 1 degree."""
    from scipy.spatial import cKDTree

    at = np.asarray(at, np.int64)
    if len(at) and 0 <= at.min() and at.max() < len(cloud):  # np.unique's answer, sort-free
        seen = np.bincount(at, minlength=len(cloud)) > 0
        uniq = np.flatnonzero(seen)
        back = (np.cumsum(seen) - 1)[at]
    else:
        uniq, back = np.unique(at, return_inverse=True)
    out = np.tile([0.0, 0.0, 1.0], (len(uniq), 1))
    if len(uniq) == 0:
        return out
    k = min(max_nn, len(cloud))
    tree = cKDTree(cloud, balanced_tree=False, compact_nodes=False)  # half the build time
    query = cloud[uniq]
    dist, idx = tree.query(query, k=k, distance_upper_bound=radius)
    w = np.isfinite(dist.reshape(len(uniq), k))  # a missing neighbour has index len(cloud)
    padded = np.vstack([cloud, np.zeros((1, 3))])
    # neighbours in the query point's frame (well-conditioned), zeroed where missing
    nb = padded[idx.reshape(len(uniq), k)]
    nb -= query[:, None]
    nb *= w[..., None]
    n = w.sum(1)
    s1 = nb.sum(1)
    mean_outer = s1[:, :, None] * s1[:, None, :] / np.maximum(n, 1)[:, None, None]
    cov = nb.transpose(0, 2, 1) @ nb  # n x the covariance: the same eigenvectors
    cov -= mean_outer
    ok = n >= 3
    if ok.all():
        out = np.linalg.eigh(cov)[1][:, :, 0]  # eigenvalues ascend
    elif ok.any():
        out[ok] = np.linalg.eigh(cov[ok])[1][:, :, 0]
    return out[back]


def _sample(n_have: int, n_want: int, rng: np.random.Generator) -> np.ndarray:
    return rng.choice(n_have, size=n_want, replace=n_have < n_want)


def make_point_cloud(
    points: np.ndarray,
    labels: np.ndarray,
    object_label: int,
    cfg: PointCloudConfig,
    rng: np.random.Generator,
) -> PointCloud:
    """Segment, crop, downsample and sample the fused cloud into the fixed-size observation.

    Object = points labelled `object_label`; background = table, bins, fixtures and every other
    object or articulation (SEG_OBJECT + k for another k, e.g. StackCube's green cube), and the
    hand when `cfg.keep_hand` (downsampled on its own, so no voxel mixes hand and bin; flagged
    in `is_hand`). Anything unlabelled, and otherwise the hand, is dropped. Object normals are
    oriented away from the object's centroid; background normals upwards (z >= 0).
    """
    keep = crop(points, cfg.workspace_lo, cfg.workspace_hi)
    is_obj, is_bg, is_hand = _label_masks(labels, object_label, cfg.keep_hand)
    obj, bg = keep & is_obj, keep & is_bg
    hand = None if is_hand is None else keep & is_hand

    def columns(mask):
        return np.compress(mask, points, axis=0).T

    return _sampled_cloud(
        columns(obj),
        columns(bg),
        None if hand is None else columns(hand),
        int(np.count_nonzero(obj)),
        cfg,
        rng,
    )


def _label_masks(
    labels: np.ndarray, object_label: int, keep_hand: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Which labels are the object, the background (table, bins and every other object or
    articulation) and, with `keep_hand`, the hand (else None)."""
    is_obj = labels == object_label
    is_bg = (labels == SEG_TABLE) | (labels == SEG_BIN) | ((labels >= SEG_OBJECT) & ~is_obj)
    return is_obj, is_bg, (labels == SEG_HAND) if keep_hand else None


def rig_point_cloud(
    frames: list[tuple[CameraSpec, np.ndarray, np.ndarray]],
    object_label: int,
    cfg: PointCloudConfig,
    rng: np.random.Generator,
) -> tuple[PointCloud, np.ndarray]:
    """`make_point_cloud` of `fuse_rig(frames)`, the same arrays bit for bit, made camera by
    camera: only the pixels of the labels the cloud keeps are back-projected, as columns
    (x, y, z) of the same float64 sums, cropped and split by label before the cameras are
    joined in `fuse_rig`'s order. Returns the cloud and the object's fused points (M, 3), all
    of them (`pts[labels == object_label]` of `fuse_rig`, uncropped)."""
    parts: dict[str, list[np.ndarray]] = {"obj": [], "bg": [], "hand": [], "raw": []}
    for cam, depth, seg in frames:
        d = depth.reshape(-1)
        lab = seg.reshape(-1).astype(np.int32, copy=False)  # fuse_rig's labels are int32
        is_obj, is_bg, is_hand = _label_masks(lab, object_label, cfg.keep_hand)
        use = is_obj | is_bg if is_hand is None else is_obj | is_bg | is_hand
        flat = np.flatnonzero(use & (d > 0) & np.isfinite(d))
        origin, _, rays = _camera_rays(cam)
        dist = d[flat].astype(np.float64)
        # origin + ray * depth per coordinate: depth_to_world's sums, one column at a time
        xyz = np.empty((3, len(flat)))
        for j in range(3):
            np.multiply(rays[j][flat], dist, out=xyz[j])
            xyz[j] += origin[j]
        keep = crop(xyz.T, cfg.workspace_lo, cfg.workspace_hi)
        o = is_obj[flat]
        # np.compress: contiguous rows, unlike xyz[:, mask] (and several times faster)
        parts["raw"].append(np.compress(o, xyz, axis=1))
        parts["obj"].append(np.compress(keep & o, xyz, axis=1))
        parts["bg"].append(np.compress(keep & is_bg[flat], xyz, axis=1))
        if is_hand is not None:
            parts["hand"].append(np.compress(keep & is_hand[flat], xyz, axis=1))
    joined = {k: np.concatenate(v, axis=1) if v else np.zeros((3, 0)) for k, v in parts.items()}
    cloud = _sampled_cloud(
        joined["obj"],
        joined["bg"],
        joined["hand"] if cfg.keep_hand else None,
        joined["obj"].shape[1],
        cfg,
        rng,
    )
    return cloud, np.ascontiguousarray(joined["raw"].T)


def _sampled_cloud(
    obj: np.ndarray,
    bg: np.ndarray,
    hand: np.ndarray | None,
    n_object_observed: int,
    cfg: PointCloudConfig,
    rng: np.random.Generator,
) -> PointCloud:
    """The observation from the cropped object, background and (`cfg.keep_hand`) hand points,
    each as coordinates (3, N) in fused order: downsampled, sampled, with normals."""
    obj_p = voxel_down(obj.T, cfg.object_voxel)
    bg_p = voxel_down(bg.T, cfg.background_voxel)
    # (cloud, normal radius) of each background part, in the order they are concatenated
    parts = [(bg_p, 2 * cfg.normal_radius)]
    hand_flag = np.zeros(len(bg_p), bool)
    if hand is not None:
        hand_p = voxel_down(hand.T, cfg.background_voxel)
        parts.append((hand_p, cfg.normal_radius))
        bg_p = np.concatenate([bg_p, hand_p])
        hand_flag = np.r_[hand_flag, np.ones(len(hand_p), bool)]
    if len(obj_p):
        oi = _sample(len(obj_p), cfg.n_object, rng)
        obj_n = normals_at(obj_p, oi, cfg.normal_radius)
        flip = np.einsum("ij,ij->i", obj_n, obj_p[oi] - obj_p.mean(axis=0)) < 0
        obj_n[flip] *= -1
        obj_p = obj_p[oi]
    else:  # object out of view: zeros, flagged by n_object_observed = 0
        obj_p = np.zeros((cfg.n_object, 3))
        obj_n = np.tile([0.0, 0.0, 1.0], (cfg.n_object, 1))
    if len(bg_p) == 0:
        raise RuntimeError(
            "the rig saw no table or bin points: check the cameras and the workspace"
        )
    bi = _sample(len(bg_p), cfg.n_background, rng)
    bg_n = np.empty((len(bi), 3))
    start = 0
    for cloud, radius in parts:  # each part's normals from its own points only
        sel = (bi >= start) & (bi < start + len(cloud))
        bg_n[sel] = normals_at(cloud, bi[sel] - start, radius)
        start += len(cloud)
    bg_n[bg_n[:, 2] < 0] *= -1
    return PointCloud(
        points=np.concatenate([obj_p, bg_p[bi]]).astype(np.float32),
        normals=np.concatenate([obj_n, bg_n]).astype(np.float32),
        is_object=np.concatenate([np.ones(cfg.n_object, bool), np.zeros(cfg.n_background, bool)]),
        n_object_observed=int(n_object_observed),
        is_hand=np.r_[np.zeros(cfg.n_object, bool), hand_flag[bi]] if hand is not None else None,
    )
