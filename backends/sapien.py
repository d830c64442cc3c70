"""SAPIEN 3 backend: PhysX on the CPU, rendering through Vulkan (Mesa 25 lavapipe here).

Conventions converted here: SAPIEN quaternions are already (w, x, y, z); a SAPIEN camera entity
has x forward, y left, z up, and its 'Position' picture holds points in the OpenGL camera frame
(depth = -z, 0 where nothing was hit); 'Segmentation'[..., 1] is the entity's per-scene id. PhysX
prismatic and revolute joints act along / about the x axis of their joint frame, so each hand
joint's frame is rotated to put x on the world axis it drives. The hand is an articulation with a
fixed root, gravity disabled on its links, PD drives from HandSpec; each pad is a link of its own
on a fixed joint, so contacts name the pad.
"""

from __future__ import annotations

import math

import numpy as np

from sgmp_bench.backend import headless_rendering, unknown_group

headless_rendering()

import sapien  # noqa: E402

from sgmp_bench.camera import (  # noqa: E402
    camera_to_world,
    clear_invalid_depth,
    label_table,
    lookup_labels,
)
from sgmp_bench.hull import outward_hull  # noqa: E402
from sgmp_bench.spec import (  # noqa: E402
    SEG_HAND,
    ArticulationSpec,
    BoxSpec,
    CameraSpec,
    SceneSpec,
    matrix_to_quat,
)

_ALONG_X = sapien.Pose()
_ALONG_Y = sapien.Pose(q=[math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])  # x -> y
_ALONG_MINUS_Y = sapien.Pose(q=[math.cos(math.pi / 4), 0, 0, -math.sin(math.pi / 4)])  # x -> -y
_ALONG_Z = sapien.Pose(q=[math.cos(math.pi / 4), 0, -math.sin(math.pi / 4), 0])  # x -> z
_HAND_JOINTS = ("hand_x", "hand_y", "hand_z", "hand_yaw")
_FINGERS = ("left_finger", "right_finger")


def _pose(pos, quat=(1.0, 0.0, 0.0, 0.0)) -> sapien.Pose:
    return sapien.Pose(p=np.asarray(pos, np.float32), q=np.asarray(quat, np.float32))


def _intrinsics(cam: CameraSpec) -> tuple:
    """What a SAPIEN camera is created with (its pose can change afterwards)."""
    return cam.width, cam.height, cam.fovy_deg, cam.near, cam.far


def _x_to(axis) -> sapien.Pose:
    """A rotation taking the x axis onto the unit vector `axis`."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    x = np.array([1.0, 0.0, 0.0])
    c = float(x @ a)
    if c < -1 + 1e-9:
        return sapien.Pose(q=[0.0, 0.0, 0.0, 1.0])  # half turn about z
    v = np.cross(x, a)
    q = np.r_[1.0 + c, v]
    return sapien.Pose(q=(q / np.linalg.norm(q)).astype(np.float32))


# Vulkan's device and SAPIEN's compiled shaders live as long as some render system does: when the
# last one is released, the next scene's first render compiles them again (~6.5 s here, every
# time a process closes its SAPIEN env and opens another). One idle render system kept for the
# process makes that a one-off (measured: 6.6 s for the first backend, then 0.0 s for each new
# one, against 6.5 s for every one without it).
_KEEP_RENDERER: list = []

# The cameras render with SAPIEN's "trivial" shader pack: one G-buffer pass writing colour,
# camera-frame position and segmentation, which is all `render` reads. The default pack adds a
# shadow pass, deferred lighting and a composite pass whose outputs nothing here uses; on
# Mesa's CPU Vulkan (lavapipe) it took 2.4-3.3 ms per 128 x 128 camera against 1.3-1.4 ms, with
# depth within 2e-6 m and labels identical (measured on the default rig), and compiled its
# shaders in 4.5 s against 1.1 s.
CAMERA_SHADER = "trivial"


class SapienBackend:
    """The Backend protocol on SAPIEN 3.0.x (PhysX CPU)."""

    name = "sapien"

    def __init__(self, scene: SceneSpec):
        if not _KEEP_RENDERER:
            _KEEP_RENDERER.append(sapien.render.RenderSystem())
        self.scene = scene
        self._mat_cache: dict[float, sapien.physx.PhysxMaterial] = {}
        self._new_scene()

    def _new_scene(self) -> None:
        """A fresh PhysX scene holding `self.scene` (a few ms)."""
        sapien.physx.set_scene_config(
            gravity=np.asarray(self.scene.physics.gravity, np.float32),
            enable_enhanced_determinism=True,
        )
        self.s = sapien.Scene()
        self._cams: dict[str, tuple[CameraSpec, sapien.render.RenderCameraComponent]] = {}
        self._populate(self.scene)

    def _populate(self, scene: SceneSpec) -> None:
        self.scene = scene
        ph = scene.physics
        sapien.physx.set_body_config(  # applies to the bodies built below
            solver_position_iterations=ph.solver_iterations, solver_velocity_iterations=1
        )
        # PhysX generates contacts within contact_offset; 2 mm keeps fast fingers from tunnelling
        self._offset = max(ph.contact_margin, 0.002)
        sapien.physx.set_shape_config(contact_offset=self._offset, rest_offset=0.0)
        self.s.set_timestep(ph.timestep)
        self._label_of: dict[int, int] = {}  # entity per_scene_id -> segmentation label
        self._group: dict[str, set[str]] = {}  # contact group -> entity names
        # a contact's body -> its entity's name, filled as contacts appear (the bindings return
        # the same object for a body every time; reading `.entity.name` was most of a query)
        self._body_name: dict[object, str] = {}
        for box in scene.static_boxes():
            ent = self._build_static(box, ph.table_friction)
            self._label_of[ent.per_scene_id] = scene.static_label(box.name)
            self._group.setdefault(scene.static_group(box.name), set()).add(ent.name)
        self._objects: dict[str, sapien.physx.PhysxRigidDynamicComponent] = {}
        for o in scene.objects:
            ent, body = self._build_object(o)
            self._objects[o.name] = body
            self._label_of[ent.per_scene_id] = scene.object_label(o.name)
            self._group[o.name] = {ent.name}
        self._arts: dict[str, tuple[sapien.physx.PhysxArticulation, int]] = {}  # link -> (art, q)
        self._link_entity: dict[str, sapien.Entity] = {}
        for art in scene.articulations:
            self._build_articulation(art)
        self._build_hand(scene)
        self._labels = label_table(self._label_of)
        self._place_cameras(scene.cameras)
        self._targets = np.r_[scene.hand.home, scene.hand.finger_range]
        self.teleport_hand(np.asarray(scene.hand.home), scene.hand.finger_range)

    # ---- building ----------------------------------------------------------------------------
    def _material(self, friction: float) -> sapien.physx.PhysxMaterial:
        if friction not in self._mat_cache:
            self._mat_cache[friction] = sapien.physx.PhysxMaterial(friction, friction, 0.0)
        return self._mat_cache[friction]

    @staticmethod
    def _render_material() -> sapien.render.RenderMaterial:
        return sapien.render.RenderMaterial(base_color=[0.7, 0.7, 0.7, 1.0])

    def _attach_box(self, body, render, box: BoxSpec, friction: float, density: float | None):
        half = np.asarray(box.size, np.float32) / 2
        shape = sapien.physx.PhysxCollisionShapeBox(
            half_size=half, material=self._material(friction)
        )
        shape.local_pose = _pose(box.pos, box.quat)
        if density is not None:
            shape.set_density(density)
        body.attach(shape)
        vis = sapien.render.RenderShapeBox(half, self._render_material())
        vis.local_pose = _pose(box.pos, box.quat)
        render.attach(vis)

    def _build_static(self, box: BoxSpec, friction: float) -> sapien.Entity:
        ent = sapien.Entity()
        ent.name = box.name
        body = sapien.physx.PhysxRigidStaticComponent()
        render = sapien.render.RenderBodyComponent()
        self._attach_box(body, render, BoxSpec(box.name, box.size), friction, None)
        ent.add_component(body)
        ent.add_component(render)
        ent.set_pose(_pose(box.pos, box.quat))
        self.s.add_entity(ent)
        return ent

    def _build_object(self, o):
        ent = sapien.Entity()
        ent.name = o.name
        body = sapien.physx.PhysxRigidDynamicComponent()
        render = sapien.render.RenderBodyComponent()
        hulls = [outward_hull(p.vertices) for p in o.convex_parts]
        density = o.density
        for b in o.boxes:
            self._attach_box(body, render, b, o.friction, density)
        for part, hull in zip(o.convex_parts, hulls, strict=True):
            verts = np.asarray(part.vertices, np.float32)
            shape = sapien.physx.PhysxCollisionShapeConvexMesh(
                vertices=verts, scale=np.ones(3, np.float32), material=self._material(o.friction)
            )
            shape.set_density(density)
            body.attach(shape)
            tris = hull.triangles.astype(np.uint32)
            normals = np.zeros_like(verts)  # flat enough for depth and segmentation
            uvs = np.zeros((len(verts), 2), np.float32)
            render.attach(
                sapien.render.RenderShapeTriangleMesh(
                    verts, tris, normals, uvs, self._render_material()
                )
            )
        ent.add_component(body)
        ent.add_component(render)
        ent.set_pose(_pose([0, 0, 0.5]))
        self.s.add_entity(ent)
        return ent, body

    def _build_articulation(self, art: ArticulationSpec) -> None:
        ab = self.s.create_articulation_builder()
        root = ab.create_link_builder()
        root.set_name(art.name + "_base")
        builders = {}
        for link in art.links:
            lb = ab.create_link_builder(root if link.parent is None else builders[link.parent])
            lb.set_name(link.name)
            lb.set_joint_name(link.name + "_joint")
            frame = _x_to(link.axis)  # PhysX revolute joints turn about their frame's x axis
            lb.set_joint_properties(
                "revolute",
                [list(link.limits)],
                sapien.Pose(p=np.asarray(link.joint_pos, np.float32), q=frame.q),
                frame,
            )
            density = link.density
            for b in link.boxes:
                g = _pose(b.pos, b.quat)
                half = np.asarray(b.size) / 2
                lb.add_box_collision(
                    g, half, material=self._material(link.friction), density=float(density)
                )
                lb.add_box_visual(g, half)
            builders[link.name] = lb
        a = ab.build(fix_root_link=True)
        a.set_root_pose(_pose(art.pos))
        label = self.scene.object_label(art.name)
        order = [j.name for j in a.get_active_joints()]
        joints = {j.name: j for j in a.get_active_joints()}
        for link in art.links:
            self._arts[link.name] = (a, order.index(link.name + "_joint"))
            # a damper: a drive with no stiffness and a zero velocity target
            joints[link.name + "_joint"].set_drive_properties(0.0, link.damping, 1e4, "force")
        self._arts.setdefault(art.name, self._arts[art.links[0].name])
        names = set()
        for lk in a.get_links():
            self._label_of[lk.entity.per_scene_id] = label
            self._link_entity[lk.entity.name] = lk.entity
            if lk.entity.name != art.name + "_base":
                names.add(lk.entity.name)
                self._group[lk.entity.name] = {lk.entity.name}
        self._group[art.name] = names
        self._link_entity.setdefault(art.name, self._link_entity[art.links[0].name])

    def _build_hand(self, scene: SceneSpec) -> None:
        h = scene.hand
        ab = self.s.create_articulation_builder()
        root = ab.create_link_builder()
        root.set_name("hand_root")
        parent = root
        chain = (
            ("hand_x", _ALONG_X),
            ("hand_y", _ALONG_Y),
            ("hand_z", _ALONG_Z),
            ("hand_yaw", _ALONG_Z),
        )
        for jname, frame in chain:
            lb = ab.create_link_builder(parent)
            lb.set_name(jname + "_link")
            lb.set_joint_name(jname)
            if jname == "hand_yaw":
                lb.set_joint_properties("revolute_unwrapped", [[-1e4, 1e4]], frame, frame)
            else:
                lb.set_joint_properties("prismatic", [[-2.0, 2.0]], frame, frame)
            lb.set_mass_and_inertia(0.01, sapien.Pose(), [1e-5, 1e-5, 1e-5])
            parent = lb
        yaw_link = parent
        palm = h.palm_box()
        yaw_link.add_box_collision(
            _pose(palm.pos), np.asarray(palm.size) / 2, material=self._material(h.friction)
        )
        yaw_link.add_box_visual(_pose(palm.pos), np.asarray(palm.size) / 2)
        yaw_link.set_mass_and_inertia(h.mass, sapien.Pose(), [1e-3, 1e-3, 1e-3])
        for side, frame in (("left", _ALONG_Y), ("right", _ALONG_MINUS_Y)):
            fb, pbx = h.finger_parts(side)
            f = ab.create_link_builder(yaw_link)
            f.set_name(f"{side}_finger_link")
            f.set_joint_name(f"{side}_finger")
            # pose_in_parent = pose_in_child = the rotated joint frame, so at q = 0 the link frame
            # is the hand frame and its geometry is given in the hand frame
            f.set_joint_properties("prismatic", [[0.0, h.finger_range]], frame, frame)
            g = _pose(fb.pos)
            f.add_box_collision(g, np.asarray(fb.size) / 2, material=self._material(h.friction))
            f.add_box_visual(g, np.asarray(fb.size) / 2)
            f.set_mass_and_inertia(h.finger_mass, sapien.Pose(), [1e-5, 1e-5, 1e-5])
            pad = ab.create_link_builder(f)
            pad.set_name(f"{side}_pad")
            pad.set_joint_name(f"{side}_pad_fixed")
            pad.set_joint_properties("fixed", [], sapien.Pose(), sapien.Pose())
            g = _pose(pbx.pos)
            pad.add_box_collision(g, np.asarray(pbx.size) / 2, material=self._material(h.friction))
            pad.add_box_visual(g, np.asarray(pbx.size) / 2)
            pad.set_mass_and_inertia(0.01, sapien.Pose(), [1e-6, 1e-6, 1e-6])
        self.hand = ab.build(fix_root_link=True)
        self.hand.set_root_pose(sapien.Pose())
        joints = {j.name: j for j in self.hand.get_active_joints()}
        self._joints = [joints[n] for n in _HAND_JOINTS + _FINGERS]
        order = [j.name for j in self.hand.get_active_joints()]
        self._qidx = np.array([order.index(n) for n in _HAND_JOINTS + _FINGERS])
        for n in _HAND_JOINTS + _FINGERS:
            kp, kv, f = h.drive(n)
            joints[n].set_drive_properties(kp, kv, 1e4 if f is None else f, "force")
        for link in self.hand.get_links():
            link.disable_gravity = True
            self._label_of[link.entity.per_scene_id] = SEG_HAND
        names = {link.entity.name for link in self.hand.get_links()}
        self._group["hand"] = names
        self._group["left_pad"] = {"left_pad"}
        self._group["right_pad"] = {"right_pad"}

    def _place_cameras(self, cams: tuple[CameraSpec, ...]) -> None:
        """Reuse a camera of the same name and intrinsics (only its pose may change)."""
        for cam in cams:
            old = self._cams.get(cam.name)
            if old is None or _intrinsics(old[0]) != _intrinsics(cam):
                if old is not None:
                    self.s.remove_entity(old[1].entity)
                # a process-wide setting, read when a camera is made: set for ours and put back,
                # so that another SAPIEN user in the process (ManiSkill) keeps its own
                before = sapien.render.get_camera_shader_dir()
                sapien.render.set_camera_shader_dir(CAMERA_SHADER)
                try:
                    c = self.s.add_camera(
                        cam.name,
                        cam.width,
                        cam.height,
                        math.radians(cam.fovy_deg),
                        cam.near,
                        cam.far,
                    )
                finally:
                    sapien.render.set_camera_shader_dir(before)
            else:
                c = old[1]
            t = camera_to_world(cam)
            # SAPIEN camera entity axes: x forward, y left, z up = OpenCV (z, -x, -y)
            r = np.stack([t[:3, 2], -t[:3, 0], -t[:3, 1]], axis=1)
            c.entity.set_pose(_pose(t[:3, 3], matrix_to_quat(r)))
            self._cams[cam.name] = (cam, c)

    # ---- the protocol ------------------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return float(self.s.timestep)

    def step(self, n: int = 1) -> None:
        step = self.s.step
        for _ in range(int(n)):
            step()

    def set_hand_target(self, pose: np.ndarray, width: float) -> None:
        # plain floats (it runs every physics step of a servo: np.r_ was ~30 us of it)
        w = float(width)
        x, y, z, yaw = (float(v) for v in pose)
        targets = (x, y, z, yaw, w, w)
        self._targets = np.array(targets)
        for j, v in zip(self._joints, targets, strict=True):
            j.set_drive_target(v)

    def hand_state(self) -> tuple[np.ndarray, float]:
        q = self.hand.get_qpos()[self._qidx]
        return q[:4].astype(float), float(0.5 * (q[4] + q[5]))

    def teleport_hand(self, pose: np.ndarray, width: float) -> None:
        q = np.zeros(self.hand.dof, np.float32)
        q[self._qidx] = np.r_[np.asarray(pose, float), width, width]
        self.hand.set_qpos(q)
        self.hand.set_qvel(np.zeros_like(q))
        self.set_hand_target(pose, width)

    def get_object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        ent = self._link_entity[name] if name in self._link_entity else self._objects[name].entity
        p = ent.pose
        return np.asarray(p.p, float), np.asarray(p.q, float)

    def get_object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        # PhysX reports the centre of mass's velocity: carry it to the entity's origin
        body = self._objects[name]
        w = np.asarray(body.get_angular_velocity(), float)
        com = body.entity.pose * body.get_cmass_local_pose()
        origin = np.asarray(body.entity.pose.p, float) - np.asarray(com.p, float)
        return np.asarray(body.get_linear_velocity(), float) + np.cross(w, origin), w

    def joint_position(self, link: str) -> float:
        a, i = self._arts[link]
        return float(a.get_qpos()[i])

    def set_joint_position(self, link: str, q: float) -> None:
        a, i = self._arts[link]
        qpos, qvel = a.get_qpos(), a.get_qvel()
        qpos[i], qvel[i] = q, 0.0
        a.set_qpos(qpos)
        a.set_qvel(qvel)

    def set_object_pose(self, name: str, pos: np.ndarray, quat: np.ndarray) -> None:
        body = self._objects[name]
        q = np.asarray(quat, float)
        body.entity.set_pose(_pose(pos, q / np.linalg.norm(q)))
        body.set_linear_velocity(np.zeros(3, np.float32))
        body.set_angular_velocity(np.zeros(3, np.float32))
        body.wake_up()

    def in_contact(self, a: str, b: str) -> bool:
        try:
            ga, gb = self._group[a], self._group[b]
        except KeyError as exc:
            raise unknown_group(exc.args[0], self._group) from None
        names = self._body_name
        for c in self.s.get_contacts():
            b0, b1 = c.bodies
            n0, n1 = names.get(b0), names.get(b1)
            if n0 is None:
                n0 = names[b0] = b0.entity.name
            if n1 is None:
                n1 = names[b1] = b1.entity.name
            if (n0 in ga and n1 in gb) or (n0 in gb and n1 in ga):
                if any(pt.separation <= self.scene.physics.contact_margin for pt in c.points):
                    return True
        return False

    def render(self, camera: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        self.s.update_render()
        _, cam = self._cams[camera.name]
        cam.take_picture()
        pos = cam.get_picture("Position")
        seg = cam.get_picture("Segmentation")
        depth = (-pos[..., 2]).astype(np.float32)
        labels = lookup_labels(self._labels, seg[..., 1])
        return clear_invalid_depth(depth, labels, camera), labels

    def save_state(self):
        return (self.s.physx_system.pack(), self._targets.copy())

    def restore_state(self, state) -> None:
        """Into a fresh scene: PhysX keeps more than `pack` holds (contact and solver caches), and
        unpacked into the scene that ran, an episode repeated from the same state drifted from
        its first run by micrometres after a few primitives (DoubleBin seed 1)."""
        packed, targets = state
        self._new_scene()
        self.s.physx_system.unpack(packed)
        self.set_hand_target(targets[:4], float(targets[4]))

    def close(self) -> None:
        self._cams.clear()
        self.s = None
