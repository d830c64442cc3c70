"""The observation's fast paths give the arrays of the straightforward code they replaced, bit
for bit: `rig_point_cloud` and `make_point_cloud` against fuse_rig + make_point_cloud as they
were (open3d's voxel_down_sample, np.unique in normals_at; kept below as the reference),
`lookup_labels` against its old form, and MuJoCo's single-sample render buffer against
a multisampled one. On random clouds, edge cases and the rendered frames of every engine."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import open3d as o3d
import pytest

from sgmp_bench import camera
from sgmp_bench import env as env_mod
from sgmp_bench.camera import PointCloudConfig, make_point_cloud, rig_point_cloud
from sgmp_bench.spec import SEG_BIN, SEG_HAND, SEG_OBJECT, SEG_TABLE, default_rig
from tests.conftest import BACKENDS


# ---- the reference: the code the fast paths replaced ------------------------------------------
def ref_lookup_labels(table, ids):
    ids = np.asarray(ids, np.int64)
    known = (ids >= 0) & (ids < len(table))
    return np.where(known, table[np.clip(ids, 0, len(table) - 1)], 0).astype(np.int32)


def ref_fuse_rig(frames):
    pts, labels, src = [], [], []
    for i, (cam, depth, seg) in enumerate(frames):
        flat = np.flatnonzero((depth > 0) & np.isfinite(depth))
        origin, rays = camera._pixel_rays(cam)
        d = depth.reshape(-1)[flat].astype(np.float64)
        pts.append(origin + rays[flat] * d[:, None])
        labels.append(seg.reshape(-1)[flat])
        src.append(np.full(len(flat), i, dtype=np.int32))
    return np.concatenate(pts), np.concatenate(labels).astype(np.int32), np.concatenate(src)


def ref_voxel_down(points, voxel):
    if len(points) == 0:
        return np.zeros((0, 3))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    return np.asarray(pcd.voxel_down_sample(voxel).points)


def ref_normals_at(cloud, at, radius, max_nn=16):
    from scipy.spatial import cKDTree

    uniq, back = np.unique(np.asarray(at, np.int64), return_inverse=True)
    out = np.tile([0.0, 0.0, 1.0], (len(uniq), 1))
    if len(uniq) == 0:
        return out
    k = min(max_nn, len(cloud))
    tree = cKDTree(cloud, balanced_tree=False, compact_nodes=False)
    dist, idx = tree.query(cloud[uniq], k=k, distance_upper_bound=radius)
    w = np.isfinite(dist.reshape(len(uniq), k))
    padded = np.vstack([cloud, np.zeros((1, 3))])
    nb = (padded[idx.reshape(len(uniq), k)] - cloud[uniq][:, None]) * w[..., None]
    n = w.sum(1)
    s1 = nb.sum(1)
    mean_outer = s1[:, :, None] * s1[:, None, :] / np.maximum(n, 1)[:, None, None]
    cov = nb.transpose(0, 2, 1) @ nb - mean_outer
    ok = n >= 3
    if ok.any():
        out[ok] = np.linalg.eigh(cov[ok])[1][:, :, 0]
    return out[back]


def ref_make_point_cloud(points, labels, object_label, cfg, rng):
    keep = camera.crop(points, cfg.workspace_lo, cfg.workspace_hi)
    obj = points[keep & (labels == object_label)]
    other = (labels >= SEG_OBJECT) & (labels != object_label)
    obj_p = ref_voxel_down(obj, cfg.object_voxel)
    bg_p = ref_voxel_down(
        points[keep & ((labels == SEG_TABLE) | (labels == SEG_BIN) | other)], cfg.background_voxel
    )
    parts = [(bg_p, 2 * cfg.normal_radius)]
    hand_flag = np.zeros(len(bg_p), bool)
    if cfg.keep_hand:
        hand_p = ref_voxel_down(points[keep & (labels == SEG_HAND)], cfg.background_voxel)
        parts.append((hand_p, cfg.normal_radius))
        bg_p = np.concatenate([bg_p, hand_p])
        hand_flag = np.r_[hand_flag, np.ones(len(hand_p), bool)]
    if len(obj_p):
        oi = camera._sample(len(obj_p), cfg.n_object, rng)
        obj_n = ref_normals_at(obj_p, oi, cfg.normal_radius)
        flip = np.einsum("ij,ij->i", obj_n, obj_p[oi] - obj_p.mean(axis=0)) < 0
        obj_n[flip] *= -1
        obj_p = obj_p[oi]
    else:
        obj_p = np.zeros((cfg.n_object, 3))
        obj_n = np.tile([0.0, 0.0, 1.0], (cfg.n_object, 1))
    if len(bg_p) == 0:
        raise RuntimeError("no background")
    bi = camera._sample(len(bg_p), cfg.n_background, rng)
    bg_n = np.empty((len(bi), 3))
    start = 0
    for cloud, radius in parts:
        sel = (bi >= start) & (bi < start + len(cloud))
        bg_n[sel] = ref_normals_at(cloud, bi[sel] - start, radius)
        start += len(cloud)
    bg_n[bg_n[:, 2] < 0] *= -1
    return camera.PointCloud(
        points=np.concatenate([obj_p, bg_p[bi]]).astype(np.float32),
        normals=np.concatenate([obj_n, bg_n]).astype(np.float32),
        is_object=np.concatenate([np.ones(cfg.n_object, bool), np.zeros(cfg.n_background, bool)]),
        n_object_observed=int(len(obj)),
        is_hand=np.r_[np.zeros(cfg.n_object, bool), hand_flag[bi]] if cfg.keep_hand else None,
    )


# ---- helpers -------------------------------------------------------------------------------
def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same_cloud(ours, ref):
    for field in ("points", "normals", "is_object"):
        assert same_bits(getattr(ours, field), getattr(ref, field)), field
    assert ours.n_object_observed == ref.n_object_observed
    assert (ours.is_hand is None) == (ref.is_hand is None)
    if ref.is_hand is not None:
        assert same_bits(ours.is_hand, ref.is_hand)


def twin_rngs(rng, n=2):
    """`n` generators in `rng`'s state."""
    return [copy.deepcopy(rng) for _ in range(n)]


# ---- labels ------------------------------------------------------------------------------------
def test_lookup_labels_matches_reference(rng):
    for _ in range(50):
        ids = {int(k): int(rng.integers(0, 6)) for k in rng.integers(0, 40, rng.integers(0, 9))}
        table = camera.label_table(ids)
        for dtype in (np.int64, np.int32, np.int16, np.uint32, np.uint8, np.uint64):
            low = 0 if np.dtype(dtype).kind == "u" else -5
            pic = rng.integers(low, 60, (16, 16)).astype(dtype)
            assert same_bits(camera.lookup_labels(table, pic), ref_lookup_labels(table, pic))


# ---- whole clouds --------------------------------------------------------------------------
def _synthetic_frames(rng, object_visible=True):
    """Random depth and label pictures for the default rig: table, bins, hand, the object,
    another object, unlabelled pixels, no-return pixels and depths beyond the workspace."""
    frames = []
    for cam in default_rig(64, 48):
        depth = rng.uniform(0.3, 2.5, (cam.height, cam.width)).astype(np.float32)
        depth[rng.random(depth.shape) < 0.1] = 0.0
        labels = rng.choice(
            [0, SEG_TABLE, SEG_BIN, SEG_HAND, SEG_OBJECT, SEG_OBJECT + 1], depth.shape
        )
        if not object_visible:
            labels[labels == SEG_OBJECT] = SEG_TABLE
        frames.append((cam, depth, labels.astype(np.int32)))
    return frames


@pytest.mark.parametrize("keep_hand", [False, True])
@pytest.mark.parametrize("object_visible", [True, False])
def test_rig_and_make_point_cloud_match_reference_on_synthetic_frames(
    rng, keep_hand, object_visible
):
    cfg = PointCloudConfig(keep_hand=keep_hand, n_object=64, n_background=200)
    for _ in range(4):
        frames = _synthetic_frames(rng, object_visible)
        pts, labels, _ = ref_fuse_rig(frames)
        a, b, c = twin_rngs(rng, 3)
        ref = ref_make_point_cloud(pts, labels, SEG_OBJECT, cfg, a)
        rig, raw = rig_point_cloud(frames, SEG_OBJECT, cfg, b)
        assert_same_cloud(rig, ref)
        assert_same_cloud(make_point_cloud(pts, labels, SEG_OBJECT, cfg, c), ref)
        assert same_bits(raw, pts[labels == SEG_OBJECT])
        assert a.bit_generator.state == b.bit_generator.state == c.bit_generator.state
        assert same_bits(camera.fuse_rig(frames)[0], pts)


def test_fuse_rig_matches_reference(rng):
    frames = _synthetic_frames(rng)
    for ours, ref in zip(camera.fuse_rig(frames), ref_fuse_rig(frames), strict=True):
        assert same_bits(ours, ref)


# ---- rendered frames of every engine -------------------------------------------------------
@pytest.mark.parametrize("task", ["DoubleBin-v0", "LiftCube-v0"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_observation_clouds_match_reference_on_rendered_frames(backend, task, monkeypatch):
    """Every observation the env makes in a few random-policy steps of seeds 0-2: its cloud,
    from the frames the engine rendered, is the reference's, bit for bit."""
    from policies.random import RandomPolicy

    fast = env_mod.rig_point_cloud
    seen = []

    def checked(frames, object_label, cfg, rng):
        ref_rng = copy.deepcopy(rng)
        cloud, raw = fast(frames, object_label, cfg, rng)
        pts, labels, _ = ref_fuse_rig(frames)
        for keep_hand in (cfg.keep_hand, not cfg.keep_hand):  # both hand settings
            c = dataclasses.replace(cfg, keep_hand=keep_hand)
            r1, r2 = copy.deepcopy(ref_rng), copy.deepcopy(ref_rng)
            ref = ref_make_point_cloud(pts, labels, object_label, c, r1)
            assert_same_cloud(fast(frames, object_label, c, r2)[0], ref)
        assert_same_cloud(cloud, ref_make_point_cloud(pts, labels, object_label, cfg, ref_rng))
        assert ref_rng.bit_generator.state == rng.bit_generator.state
        assert same_bits(raw, pts[labels == object_label])
        seen.append((len(pts), cloud.n_object_observed))
        return cloud, raw

    monkeypatch.setattr(env_mod, "rig_point_cloud", checked)
    env = env_mod.SgmpEnv(task=task, backend=backend)
    try:
        for seed in range(3):
            policy = RandomPolicy(seed)
            obs, _ = env.reset(seed=seed)
            for _ in range(2):
                obs, _, terminated, truncated, _ = env.step(policy.act(obs, env))
                if terminated or truncated:
                    break
    finally:
        env.close()
    assert len(seen) >= 6
    assert all(n > 10_000 for n, _ in seen), "the rig saw a real scene"
    assert any(k > 0 for _, k in seen), "and the object in it"


def test_mujoco_pictures_without_multisampling_are_the_multisampled_ones():
    """MuJoCo's render() draws its segmentation pass, which disables GL_MULTISAMPLE, into a
    single-sample buffer: the same depth and labels as the model's multisampled one."""
    import mujoco

    from policies.random import RandomPolicy

    env = env_mod.SgmpEnv(task="DoubleBin-v0", backend="mujoco")
    b = env.backend
    assert b.model.vis.quality.offsamples > 0, "the model asks for multisampling"
    try:
        policy = RandomPolicy(0)
        obs, _ = env.reset(seed=0)
        cams = env.scene.cameras[: len(env.cameras)]
        for step in range(4):
            fast = [b.render(c) for c in cams]
            single = dict(b._renderers)
            assert all(r._mjr_context.offSamples == 0 for r in single.values())
            b._renderers = {  # the renderers MuJoCo makes from the model as it is
                k: mujoco.Renderer(b.model, *k) for k in single
            }
            try:
                assert all(r._mjr_context.offSamples > 0 for r in b._renderers.values())
                multi = [b.render(c) for c in cams]
            finally:
                for r in b._renderers.values():
                    r.close()
                b._renderers = single
            for (d1, l1), (d2, l2) in zip(fast, multi, strict=True):
                assert same_bits(d1, d2) and same_bits(l1, l2), step
            assert sum(int((d > 0).sum()) for d, _ in fast) > 10_000
            obs, _, terminated, truncated, _ = env.step(policy.act(obs, env))
            if terminated or truncated:
                obs, _ = env.reset(seed=step + 1)
    finally:
        env.close()
