"""Cross-backend parity measurements: the same scene, rig and primitives on every engine.

`measure(backend_name)` returns one row of numbers for a backend; `python -m sgmp_bench parity`
writes them for all backends as parity.json and parity.md. The parity tests hold the rows to
tolerances (tests/test_parity.py).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sgmp_bench import registry
from sgmp_bench.camera import fuse_rig, project
from sgmp_bench.grasp import pads_touch
from sgmp_bench.primitives import PRIMITIVE_NAMES, PrimitiveExecutor
from sgmp_bench.spec import (
    SEG_BIN,
    SEG_OBJECT,
    SEG_TABLE,
    BoxSpec,
    ObjectSpec,
    SceneSpec,
    default_rig,
    quat_to_matrix,
    yaw_quat,
)
from sgmp_bench.tasks.base import settle

GRASP, POKE = PRIMITIVE_NAMES.index("grasp"), PRIMITIVE_NAMES.index("poke")
STATIC_POSE = (np.array([0.04, -0.12, 0.036]), np.array(yaw_quat(0.5)))  # cube on bin0's floor


def box_surface_distance(points: np.ndarray, box: BoxSpec) -> np.ndarray:
    """Unsigned distance of world points (M, 3) to the surface of a world-frame box."""
    local = (points - np.asarray(box.pos)) @ quat_to_matrix(box.quat)
    q = np.abs(local) - np.asarray(box.size) / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return np.abs(outside + inside)


def scene_surface_distance(points: np.ndarray, scene: SceneSpec) -> np.ndarray:
    """Distance of points to the nearest static surface (table or bin walls and floors)."""
    return np.min([box_surface_distance(points, b) for b in scene.static_boxes()], axis=0)


def object_surface_distance(points: np.ndarray, obj: ObjectSpec, pos, quat) -> np.ndarray:
    r = quat_to_matrix(quat)
    world_boxes = [
        BoxSpec(b.name, b.size, tuple(r @ np.asarray(b.pos) + pos), tuple(quat)) for b in obj.boxes
    ]
    return np.min([box_surface_distance(points, b) for b in world_boxes], axis=0)


@dataclass
class ParityRow:
    backend: str
    object_cloud_error_mm: float  # mean distance of fused object points to the true surface
    background_cloud_error_mm: float
    object_points_per_camera: list[int]
    marker_pixel_error_px: float  # max over cameras and marker positions
    grasp_success: float
    grasp_tries: int
    poke_displacement: list[float]  # xy displacement of the cube by the reference poke (m)
    primitive_steps_per_s: float


def _make(name: str, scene: SceneSpec):
    return registry.resolve("backend", name)(scene)


def rig_errors(backend, scene: SceneSpec) -> tuple[float, float, list[int]]:
    """Mean object/background cloud error (m) and object pixels per camera, cube at STATIC_POSE."""
    pos, quat = STATIC_POSE
    backend.set_object_pose("object", pos, quat)
    frames = [(c, *backend.render(c)) for c in scene.cameras]
    pts, labels, src = fuse_rig(frames)
    obj = labels == SEG_OBJECT
    bg = (labels == SEG_TABLE) | (labels == SEG_BIN)
    e_obj = float(np.mean(object_surface_distance(pts[obj], scene.objects[0], pos, quat)))
    e_bg = float(np.mean(scene_surface_distance(pts[bg], scene)))
    per_cam = [int(np.sum(obj & (src == i))) for i in range(len(scene.cameras))]
    return e_obj, e_bg, per_cam


def marker_error(backend_name: str, n: int = 8, seed: int = 0) -> float:
    """Max pixel distance between a 1 cm marker's rendered centroid and its projected centre."""
    marker = ObjectSpec("object", (BoxSpec("marker", (0.01, 0.01, 0.01)),))
    scene = SceneSpec(objects=(marker,), cameras=default_rig())
    backend = _make(backend_name, scene)
    rng = np.random.default_rng(seed)
    worst = 0.0
    try:
        for _ in range(n):
            p = rng.uniform([-0.15, -0.2, 0.08], [0.15, 0.2, 0.25])
            backend.set_object_pose("object", p, np.array([1.0, 0, 0, 0]))
            for cam in scene.cameras:
                _, seg = backend.render(cam)
                ys, xs = np.nonzero(seg == SEG_OBJECT)
                if len(xs) == 0:
                    continue
                uv, _ = project(p[None], cam)
                worst = max(worst, float(np.hypot(xs.mean() - uv[0, 0], ys.mean() - uv[0, 1])))
    finally:
        backend.close()
    return worst


def place_flat_cube(backend, scene: SceneSpec, rng: np.random.Generator):
    """A flat cube at a random pose in a random bin, settled. Returns (position, yaw)."""
    b = scene.bins[rng.integers(len(scene.bins))]
    lo, hi = b.inner_bounds(0.06)
    yaw = float(rng.uniform(-math.pi, math.pi))
    half = scene.objects[0].max_dimension / 2
    backend.set_object_pose(
        "object", np.r_[rng.uniform(lo, hi), b.floor_z + half + 0.001], np.array(yaw_quat(yaw))
    )
    settle(backend, "object")
    return backend.get_object_pose("object")[0], yaw


def top_grasp(ex: PrimitiveExecutor, scene: SceneSpec, pos, yaw: float):
    obj = scene.objects[0]
    top = np.asarray(pos) + [0.0, 0.0, obj.max_dimension / 2]
    params = np.array([math.sin(yaw), math.cos(yaw), 0.0, 0.0, 0.0])
    return ex.execute(GRASP, params, obj, top, np.array([0.0, 0.0, 1.0]))


def grasp_success(backend, scene: SceneSpec, tries: int, seed: int = 7) -> float:
    """Fraction of top grasps on a flat cube that hold it with both pads and lift it 10 cm."""
    ex = PrimitiveExecutor(backend, scene)
    rng = np.random.default_rng(seed)
    start = backend.save_state()
    ok = 0
    for _ in range(tries):
        backend.restore_state(start)
        ex.reset()
        pos, yaw = place_flat_cube(backend, scene, rng)
        res = top_grasp(ex, scene, pos, yaw)
        lifted = backend.get_object_pose("object")[0][2] - pos[2]
        ok += bool(res.grasped and pads_touch(backend, "object") and lifted > 0.10)
    backend.restore_state(start)
    return ok / tries


def grasp_hold(
    backend_name: str,
    yaws=(0, 10, 20, 30, 35, 40, 45),
    offsets=(0.0, 0.01),
    seeds=range(100, 104),
    turn: bool = False,
) -> list[tuple[int, float, int]]:
    """How firmly an engine holds a grasped LiftCube cube: for each grasp yaw (degrees off the
    cube's faces) and grasp point offset from its centre (metres), over resets `seeds`: grasp,
    then one move_delta -- straight up, or up with a sideways move and a 0.8 rad turn (`turn`)
    -- and count the resets that end with the cube lifted (LiftCube's success). Returns
    (yaw, offset, held) per cell."""
    from policies.planning import MOVE_DELTA, yaw_params
    from sgmp_bench.env import SgmpEnv
    from sgmp_bench.tasks.base import object_pose

    env = SgmpEnv(
        task="LiftCube-v0",
        backend=backend_name,
        camera_size=96,
        n_object_points=200,
        n_background_points=400,
    )
    delta = [0.6, -0.6, 1.0, np.sin(0.8), np.cos(0.8)] if turn else [0.0, 0.0, 1.0, 0.0, 1.0]
    out = []
    try:
        for deg in yaws:
            for off in offsets:
                held = 0
                for seed in seeds:
                    obs, _ = env.reset(seed=seed)
                    pose = object_pose(env.backend, "object")
                    r = quat_to_matrix(pose.quat)
                    face = np.arctan2(r[1, 0], r[0, 0])  # the cube's x axis
                    idx = np.flatnonzero(obs["mask"] > 0.5)
                    aside = off * np.array([np.cos(face + 1.2), np.sin(face + 1.2)])
                    target = np.r_[pose.pos[:2] + aside, obs["points"][idx, 2].max()]
                    i = idx[np.argmin(np.linalg.norm(obs["points"][idx] - target, axis=1))]
                    close = face + np.radians(deg)  # the fingers close along this direction
                    theta = np.arctan2(-np.cos(close), np.sin(close))
                    p = np.r_[yaw_params(theta), 0.0, 0.0, 0.0].astype(np.float32)
                    _, _, _, _, info = env.step({"primitive": GRASP, "point": int(i), "params": p})
                    if not info["grasped"]:
                        continue
                    a = {"primitive": MOVE_DELTA, "point": 0, "params": np.float32(delta)}
                    _, _, _, _, info = env.step(a)
                    held += bool(info["success"])
                out.append((deg, off, held))
    finally:
        env.close()
    return out


def reference_poke(backend, scene: SceneSpec, direction=(1.0, 0.3)) -> np.ndarray:
    """Poke a flat cube at bin0's centre from the side opposite `direction`; xy displacement."""
    ex = PrimitiveExecutor(backend, scene)
    ex.reset()
    d = np.r_[np.asarray(direction) / np.linalg.norm(direction), 0.0]
    backend.set_object_pose("object", np.array([0.0, -0.135, 0.036]), np.array([1.0, 0, 0, 0]))
    settle(backend, "object")
    pos, _ = backend.get_object_pose("object")
    loc = pos - 0.025 * d / max(abs(d[0]), abs(d[1]))  # on the face the push enters
    ex.execute(POKE, np.r_[0.6 * d[:2], 0.0, d[1], -d[0]], scene.objects[0], loc, -d)
    settle(backend, "object")
    return (backend.get_object_pose("object")[0] - pos)[:2]


def step_rate(backend_name: str, steps: int = 30, seed: int = 0) -> float:
    """Primitive steps per second of the random policy, observation included."""
    from policies.random import RandomPolicy
    from sgmp_bench.env import SgmpEnv

    env = SgmpEnv(backend=backend_name)
    pol = RandomPolicy(seed)
    try:
        obs, _ = env.reset(seed=seed)
        env.step(pol.act(obs, env))  # warm-up (first renders compile shaders on some engines)
        obs, _ = env.reset(seed=seed)
        wall, n, ep = 0.0, 0, 0
        while n < steps:
            t = time.perf_counter()
            obs, _, term, trunc, _ = env.step(pol.act(obs, env))
            wall += time.perf_counter() - t
            n += 1
            if term or trunc:
                ep += 1
                obs, _ = env.reset(seed=seed + ep)
        return n / wall
    finally:
        env.close()


def measure(backend_name: str, grasp_tries: int = 40, rate_steps: int = 30) -> ParityRow:
    scene = SceneSpec(cameras=default_rig())
    backend = _make(backend_name, scene)
    try:
        e_obj, e_bg, per_cam = rig_errors(backend, scene)
        g = grasp_success(backend, scene, grasp_tries)
        poke = reference_poke(backend, scene)
    finally:
        backend.close()
    return ParityRow(
        backend=backend_name,
        object_cloud_error_mm=1000 * e_obj,
        background_cloud_error_mm=1000 * e_bg,
        object_points_per_camera=per_cam,
        marker_pixel_error_px=marker_error(backend_name),
        grasp_success=g,
        grasp_tries=grasp_tries,
        poke_displacement=[float(v) for v in poke],
        primitive_steps_per_s=step_rate(backend_name, rate_steps) if rate_steps else 0.0,
    )


def poke_agreement(rows: list[ParityRow]) -> dict[str, float]:
    """Worst pairwise cosine and magnitude ratio of the reference poke across backends."""
    disp = [np.asarray(r.poke_displacement) for r in rows]
    cos, ratio = 1.0, 1.0
    for i in range(len(disp)):
        for j in range(i + 1, len(disp)):
            a, b = disp[i], disp[j]
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            cos = min(cos, float(a @ b / max(na * nb, 1e-12)))
            ratio = max(ratio, float(max(na, nb) / max(min(na, nb), 1e-12)))
    return {"min_cosine": cos, "max_magnitude_ratio": ratio}


def write_report(rows: list[ParityRow], out: Path, machine: dict) -> None:
    import json

    out.mkdir(parents=True, exist_ok=True)
    agree = poke_agreement(rows)
    (out / "parity.json").write_text(
        json.dumps(
            {"machine": machine, "rows": [asdict(r) for r in rows], "poke_agreement": agree},
            indent=2,
        )
        + "\n"
    )
    lines = [
        "# Backend parity",
        "",
        "| backend | object cloud error (mm) | background cloud error (mm) | object points per "
        "camera | marker error (px) | top-grasp success | poke displacement (cm) | primitive "
        "steps/s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        dx, dy = (100 * v for v in r.poke_displacement)
        lines.append(
            f"| {r.backend} | {r.object_cloud_error_mm:.4f} | {r.background_cloud_error_mm:.4f} | "
            f"{', '.join(map(str, r.object_points_per_camera))} | {r.marker_pixel_error_px:.2f} | "
            f"{r.grasp_success:.2f} ({r.grasp_tries} tries) | ({dx:.1f}, {dy:.1f}) | "
            f"{r.primitive_steps_per_s:.1f} |"
        )
    lines += [
        "",
        f"Reference poke across backends: worst cosine {agree['min_cosine']:.3f}, "
        f"worst magnitude ratio {agree['max_magnitude_ratio']:.2f}.",
        "",
    ]
    (out / "parity.md").write_text("\n".join(lines))
