"""A kinematic engine implementing the Backend protocol, for fast tests of everything above the
seam: the env, the primitives' sequencing, rewards, oracles and the experiment pipeline.

No dynamics: the hand is where it is commanded, instantly. Closing fingers stop on the object
between the pads and hold it (it then moves rigidly with the hand); opening them lets it go, and
a free object that nothing holds drops straight down onto whatever is under its centre (table,
bin floor or wall, fixture, another object), keeping its orientation. Nothing is pushed: a
poke moves the hand only. Depth and segmentation are ray-cast analytically against the scene's
boxes (an object's convex parts count as their bounding box in the object frame), so the
observation is exact. Articulations are not modelled (Door runs on the real engines).

Importing this module registers it as the backend "fake"; tests/conftest.py names it in
$SGMP_BENCH_PLUGINS, so that command-line runs and worker processes started by a test have it
too. The real engines keep the contract, parity and physics tests.
"""

from __future__ import annotations

import copy

import numpy as np

from sgmp_bench import registry
from sgmp_bench.camera import camera_to_world, intrinsics
from sgmp_bench.spec import (
    SEG_HAND,
    BoxSpec,
    CameraSpec,
    ObjectSpec,
    SceneSpec,
    matrix_to_quat,
    quat_to_matrix,
)

CONTACT_TOL = 1e-3  # metres: surfaces this close touch


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _object_boxes(obj: ObjectSpec) -> list[BoxSpec]:
    """The object's boxes, and each convex part as its bounding box (object frame)."""
    out = list(obj.boxes)
    for part in obj.convex_parts:
        v = np.asarray(part.vertices, float)
        lo, hi = v.min(0), v.max(0)
        out.append(BoxSpec(part.name, tuple(hi - lo), tuple((hi + lo) / 2)))
    return out


class FakeBackend:
    name = "fake"

    def __init__(self, scene: SceneSpec):
        if scene.articulations:
            raise NotImplementedError(
                "the fake engine has no articulations (Door-v0): test those on a real engine"
            )
        self.scene = scene
        self._objects = {o.name: o for o in scene.objects}
        self._local = {o.name: o.local_vertices() for o in scene.objects}
        self._state = {
            "poses": {
                o.name: (np.array([0.0, 0.0, -self._local[o.name][:, 2].min()]), np.eye(3))
                for o in scene.objects
            },
            "target": np.asarray(scene.hand.home, float),
            "width_target": scene.hand.finger_range,
            "width": scene.hand.finger_range,
            "held": None,  # name of the held object
            "grip": None,  # (position, rotation) of the held object in the hand frame
            "time": 0.0,
        }
        self._static = [(b, scene.static_label(b.name)) for b in scene.static_boxes()]
        ext = [np.abs(quat_to_matrix(b.quat)) @ (np.asarray(b.size) / 2) for b, _ in self._static]
        centres = np.array([b.pos for b, _ in self._static], float)
        self._static_names = [b.name for b, _ in self._static]
        self._static_lo, self._static_hi = centres - np.array(ext), centres + np.array(ext)
        self._bins = {b.name: b for b in scene.bins}

    # ---- the protocol --------------------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return self.scene.physics.timestep

    def step(self, n: int = 1) -> None:
        st = self._state
        st["time"] += n * self.timestep
        self._fingers()
        if st["held"] is not None:
            p, r = self._hand_frame()
            gp, gr = st["grip"]
            st["poses"][st["held"]] = (p + r @ gp, r @ gr)
        for name in self._objects:
            if name != st["held"]:
                self._drop(name)

    def set_hand_target(self, pose: np.ndarray, width: float) -> None:
        self._state["target"] = np.asarray(pose, float).copy()
        self._state["width_target"] = float(width)

    def hand_state(self) -> tuple[np.ndarray, float]:
        return self._state["target"].copy(), float(self._state["width"])

    def teleport_hand(self, pose: np.ndarray, width: float) -> None:
        st = self._state
        st["target"] = np.asarray(pose, float).copy()
        st["width_target"] = st["width"] = float(width)
        st["held"], st["grip"] = None, None

    def get_object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        if name not in self._objects:
            raise KeyError(f"no object named {name!r}; have {sorted(self._objects)}")
        pos, rot = self._state["poses"][name]
        return pos.copy(), np.asarray(matrix_to_quat(rot))

    def set_object_pose(self, name: str, pos: np.ndarray, quat: np.ndarray) -> None:
        self.get_object_pose(name)  # the name check
        q = np.asarray(quat, float)
        rot = quat_to_matrix(q / np.linalg.norm(q))
        self._state["poses"][name] = (np.asarray(pos, float).copy(), rot)
        if self._state["held"] == name:
            self._state["held"], self._state["grip"] = None, None

    def get_object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        self.get_object_pose(name)  # the name check
        return np.zeros(3), np.zeros(3)  # kinematic: everything is at rest after each call

    def joint_position(self, link: str) -> float:
        raise NotImplementedError("the fake engine has no articulations")

    def set_joint_position(self, link: str, q: float) -> None:
        raise NotImplementedError("the fake engine has no articulations")

    def in_contact(self, a: str, b: str) -> bool:
        pair = {a, b}
        held = self._state["held"]
        if pair & {"left_pad", "right_pad", "hand"}:
            return held is not None and held in pair
        objs = [n for n in (a, b) if n in self._objects]
        if len(objs) == 2:
            (lo1, hi1), (lo2, hi2) = self._aabb(objs[0]), self._aabb(objs[1])
            return bool(np.all(lo1 <= hi2 + CONTACT_TOL) and np.all(lo2 <= hi1 + CONTACT_TOL))
        if len(objs) == 1:
            other = (pair - {objs[0]}).pop()
            lo, _ = self._aabb(objs[0])
            return abs(lo[2] - self._support_below(objs[0], only=other)) < CONTACT_TOL
        return False

    def render(self, camera: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        centre, rot, half, label = self._world_boxes()
        k = intrinsics(camera)
        t = camera_to_world(camera)
        w, h = camera.width, camera.height
        v, u = np.mgrid[0:h, 0:w]
        d_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(u.shape)], -1)
        dirs = d_cam.reshape(-1, 3) @ t[:3, :3].T  # unit forward component: t = depth
        origin = t[:3, 3]
        depth = np.full(h * w, np.inf)
        seg = np.zeros(h * w, np.int32)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        for c, r, hb, lab in zip(centre, rot, half, label, strict=True):
            # only the pixels inside the box's projected corners (all of them when a corner is
            # behind the camera)
            corners = (signs * hb) @ r.T + c
            cam_pts = (corners - origin) @ t[:3, :3]
            if np.all(cam_pts[:, 2] <= camera.near):
                continue
            if np.all(cam_pts[:, 2] > camera.near):
                uv = (cam_pts @ k.T)[:, :2] / cam_pts[:, 2:3]
                u0, v0 = np.floor(uv.min(0)).astype(int)
                u1, v1 = np.ceil(uv.max(0)).astype(int)
                u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w - 1), min(v1, h - 1)
                if u0 > u1 or v0 > v1:
                    continue
                idx = (np.arange(v0, v1 + 1)[:, None] * w + np.arange(u0, u1 + 1)).ravel()
            else:
                idx = np.arange(h * w)
            o = r.T @ (origin - c)
            d = dirs[idx] @ r
            d = np.where(np.abs(d) < 1e-12, 1e-12, d)
            t1, t2 = (-hb - o) / d, (hb - o) / d
            lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
            near = np.maximum(np.maximum(lo[:, 0], lo[:, 1]), lo[:, 2])
            far = np.minimum(np.minimum(hi[:, 0], hi[:, 1]), hi[:, 2])
            hit = (far >= near) & (near > camera.near) & (near < depth[idx])
            depth[idx[hit]] = near[hit]
            seg[idx[hit]] = lab
        ok = np.isfinite(depth) & (depth <= camera.far)
        shape = (h, w)
        out = np.where(ok, depth, 0.0).reshape(shape).astype(np.float32)
        return out, np.where(ok, seg, 0).reshape(shape).astype(np.int32)

    def save_state(self):
        return copy.deepcopy(self._state)

    def restore_state(self, state) -> None:
        self._state = copy.deepcopy(state)

    def close(self) -> None:
        pass

    # ---- kinematics ----------------------------------------------------------------------------
    def _hand_frame(self) -> tuple[np.ndarray, np.ndarray]:
        t = self._state["target"]
        return t[:3].copy(), _yaw_matrix(float(t[3]))

    def _fingers(self) -> None:
        st = self._state
        target, width = st["width_target"], st["width"]
        if st["held"] is not None:
            if target > width + 1e-4:  # opening: let go
                st["held"], st["grip"] = None, None
                st["width"] = target
            return
        if target < width - 1e-9:  # closing: stop on the object between the pads
            name, half = self._between_pads(width)
            if name is not None and half > target:
                p, r = self._hand_frame()
                pos, rot = st["poses"][name]
                st["held"], st["grip"] = name, (r.T @ (pos - p), r.T @ rot)
                st["width"] = min(half, width)
                return
        st["width"] = target

    def _between_pads(self, width: float) -> tuple[str | None, float]:
        """The object whose vertices lie between the open pads (and overlap them in x and z),
        with its half extent along the closing axis."""
        h = self.scene.hand
        p, r = self._hand_frame()
        px, _, pz = h.pad_size
        for name in self._objects:
            pos, rot = self._state["poses"][name]
            v = (self._local[name] @ rot.T + pos - p) @ r  # hand frame
            lo, hi = v.min(0), v.max(0)
            overlaps = lo[0] < px / 2 and hi[0] > -px / 2 and lo[2] < pz / 2 and hi[2] > -pz / 2
            half = float(max(-lo[1], hi[1]))
            if overlaps and lo[1] < 0 < hi[1] and half <= width + 1e-9:
                return name, half
        return None, 0.0

    def _aabb(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        pos, rot = self._state["poses"][name]
        v = self._local[name] @ rot.T + pos
        return v.min(0), v.max(0)

    def _tops(self, exclude: str):
        """Names and world AABBs (lo, hi) (M, 3) of everything an object can rest on."""
        names, lo, hi = list(self._static_names), [self._static_lo], [self._static_hi]
        for other in self._objects:
            if other != exclude:
                olo, ohi = self._aabb(other)
                names.append(other)
                lo.append(olo[None])
                hi.append(ohi[None])
        return names, np.concatenate(lo), np.concatenate(hi)

    def _support_below(self, name: str, only: str | None = None) -> float:
        """Height of the highest surface under the object's centre, at or below its bottom."""
        lo, _ = self._aabb(name)
        xy = self._state["poses"][name][0][:2]
        names, blo, bhi = self._tops(name)
        ok = np.all(xy >= blo[:, :2], 1) & np.all(xy <= bhi[:, :2], 1)
        ok &= bhi[:, 2] <= lo[2] + CONTACT_TOL
        if only is not None:
            ok &= np.array([n == only or n.startswith(f"{only}_") for n in names])
        return float(bhi[ok, 2].max()) if ok.any() else -np.inf

    def _drop(self, name: str) -> None:
        lo, _ = self._aabb(name)
        support = self._support_below(name)
        if np.isfinite(support) and lo[2] > support:
            pos, rot = self._state["poses"][name]
            self._state["poses"][name] = (pos - [0.0, 0.0, lo[2] - support], rot)

    def _world_boxes(self):
        """Centres (B, 3), rotations (B, 3, 3), half sizes (B, 3) and labels (B,) of every box
        in the world."""
        boxes = []
        for b, label in self._static:
            boxes.append((np.asarray(b.pos, float), quat_to_matrix(b.quat), b.size, label))
        for name, obj in self._objects.items():
            pos, rot = self._state["poses"][name]
            label = self.scene.object_label(name)
            for b in _object_boxes(obj):
                r = rot @ quat_to_matrix(b.quat)
                boxes.append((pos + rot @ np.asarray(b.pos, float), r, b.size, label))
        h = self.scene.hand
        p, r = self._hand_frame()
        w = self._state["width"]
        hand = [h.palm_box()]
        for sign in (1.0, -1.0):
            for b in (h.finger_box(), h.pad_box()):
                hand.append(BoxSpec(b.name, b.size, (b.pos[0], sign * (w + b.pos[1]), b.pos[2])))
        for b in hand:
            boxes.append((p + r @ np.asarray(b.pos, float), r, b.size, SEG_HAND))
        centre, rot, size, label = zip(*boxes, strict=True)
        return np.array(centre), np.array(rot), np.array(size, float) / 2, np.array(label)


registry.register("backend", "fake", "tests.fake_backend:FakeBackend")
