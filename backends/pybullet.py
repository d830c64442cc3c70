"""PyBullet backend: DIRECT mode, TinyRenderer depth + segmentation, contacts by link.

Conventions converted here: PyBullet quaternions are (x, y, z, w); its cameras use OpenGL view and
projection matrices, its depth buffer is non-linear in [0, 1] and is linearised to metres; its
segmentation buffer packs (body id, link index + 1) into one integer. The hand is one multibody
whose links are x, y, z sliders, a yaw hinge carrying the palm, two prismatic fingers and a fixed
pad on each finger (a link of its own, so contacts name the pad).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import weakref

import numpy as np
import pybullet as pb
from pybullet_utils import bullet_client

from sgmp_bench.backend import unknown_group
from sgmp_bench.camera import (
    camera_to_world,
    clear_invalid_depth,
    composite,
    label_table,
    lookup_labels,
    static_picture,
)
from sgmp_bench.hull import outward_hull
from sgmp_bench.spec import (
    SEG_HAND,
    ArticulationSpec,
    BoxSpec,
    CameraSpec,
    SceneSpec,
    quat_to_matrix,
)

# link indices of the hand multibody (base = -1 is fixed at the world origin)
_X, _Y, _Z, _YAW, _LEFT, _LEFT_PAD, _RIGHT, _RIGHT_PAD = range(8)
_HAND_JOINTS = (_X, _Y, _Z, _YAW)

# pybullet 3.2.7's createCollisionShape and createVisualShape keep a reference to every element
# of the vertex and index lists they are given, so new lists for each scene grew the process
# ~73 KB per rebuild (tracemalloc: every float of them still alive). Each convex part's lists
# are made once and scaled to the part by `meshScale`, so the references pybullet keeps are to
# the same objects every time.
_PART_LISTS: dict[bytes, tuple[list, list, float, float]] = {}
_PART_LISTS_MAX = 4096  # distinct convex parts (the object set has 170); cleared when full


def _part_lists(verts: np.ndarray, hull) -> tuple[list, list, float]:
    """(vertex list, triangle index list, meshScale) for a convex part (M, 3) and its hull
    (`outward_hull(verts)`), shared by every uniformly scaled copy of it: the vertices of the
    first copy seen divided by a power of two, so that the same part at the same size gets its
    vertices back exactly (another size: to rounding, a scaled copy's hull has the same
    triangles)."""
    size = float(np.abs(verts).max())
    key = (np.round(verts / size, 9) + 0.0).tobytes()  # + 0.0: no negative zeros in the key
    if key not in _PART_LISTS:
        if len(_PART_LISTS) >= _PART_LISTS_MAX:
            _PART_LISTS.clear()
        unit = 2.0 ** math.ceil(math.log2(size))
        triangles = hull.triangles.reshape(-1).tolist()
        _PART_LISTS[key] = ((verts / unit).tolist(), triangles, unit, size)
    vlist, triangles, unit, first_size = _PART_LISTS[key]
    return vlist, triangles, unit * (size / first_size)


def _xyzw(q) -> list[float]:
    w, x, y, z = q
    return [x, y, z, w]


def _wxyz(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([w, x, y, z])


class _Snapshot:
    """A saved PyBullet state, freed in the engine when the snapshot is dropped."""

    def __init__(self, client, state_id: int, targets: tuple[float, ...]):
        self.state_id = state_id
        self.targets = targets
        self._finalizer = weakref.finalize(self, _remove_state, weakref.ref(client), state_id)


def _remove_state(client_ref, state_id: int) -> None:
    client = client_ref()
    if client is not None and client.isConnected():
        client.removeState(state_id)


@contextlib.contextmanager
def _quiet_stdout():
    """File descriptor 1 sent to /dev/null: PyBullet's C code prints an "argv[0]=" line on every
    connect, which Python's sys.stdout cannot catch."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class PybulletBackend:
    """The Backend protocol on PyBullet 3.2.x."""

    name = "pybullet"

    def __init__(self, scene: SceneSpec):
        self.scene = scene
        with _quiet_stdout():
            self.p = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        ph = scene.physics
        p = self.p
        p.setGravity(*ph.gravity)
        p.setPhysicsEngineParameter(
            fixedTimeStep=ph.timestep,
            numSubSteps=0,
            numSolverIterations=ph.solver_iterations,
            deterministicOverlappingPairs=1,
        )
        self._label_of: dict[int, int] = {}  # body id -> segmentation label
        self._group: dict[str, list[tuple[int, int | None]]] = {}  # name -> (body, link or None)
        for box in scene.static_boxes():
            bid = self._static_box(box, ph.table_friction, ph.contact_margin)
            self._group.setdefault(scene.static_group(box.name), []).append((bid, None))
        self._objects: dict[str, int] = {}
        self._com: dict[str, np.ndarray] = {}  # object frame -> base inertial frame offset
        for o in scene.objects:
            bid = self._object(o, ph.contact_margin)
            self._objects[o.name] = bid
            self._label_of[bid] = scene.object_label(o.name)
            self._group[o.name] = [(bid, None)]
        self._links: dict[str, tuple[int, int]] = {}  # link or articulation -> (body, link)
        for art in scene.articulations:
            bid = self._articulation(art, ph.contact_margin)
            self._label_of[bid] = scene.object_label(art.name)
            self._group[art.name] = [(bid, None)]
            for i, link in enumerate(art.links):
                self._links[link.name] = (bid, i)
                self._group[link.name] = [(bid, i)]
            self._links.setdefault(art.name, (bid, 0))
        self.hand_id = self._hand(scene)
        self._label_of[self.hand_id] = SEG_HAND
        self._group["hand"] = [(self.hand_id, None)]
        self._group["left_pad"] = [(self.hand_id, _LEFT_PAD)]
        self._group["right_pad"] = [(self.hand_id, _RIGHT_PAD)]
        self._labels = label_table(self._label_of)
        self._targets = tuple(float(v) for v in np.r_[scene.hand.home, scene.hand.finger_range])
        self._pd_joints = [*_HAND_JOINTS, _LEFT, _RIGHT]
        self._hand_drives()
        self._cams = {c.name: self._camera_matrices(c) for c in scene.cameras}
        # the static boxes are invisible to TinyRenderer: each camera's picture of them is
        # ray-cast once here and composited by `render`
        static = [(b, scene.static_label(b.name)) for b in scene.static_boxes()]
        self._static_pictures = {c.name: static_picture(c, static) for c in scene.cameras}
        self.teleport_hand(np.asarray(scene.hand.home), scene.hand.finger_range)

    # ---- building ----------------------------------------------------------------------------
    def _box_shapes(self, boxes: tuple[BoxSpec, ...]):
        p = self.p
        half = [[s / 2 for s in b.size] for b in boxes]
        col = p.createCollisionShapeArray(
            [pb.GEOM_BOX] * len(boxes),
            halfExtents=half,
            collisionFramePositions=[list(b.pos) for b in boxes],
            collisionFrameOrientations=[_xyzw(b.quat) for b in boxes],
        )
        vis = p.createVisualShapeArray(
            [pb.GEOM_BOX] * len(boxes),
            halfExtents=half,
            visualFramePositions=[list(b.pos) for b in boxes],
            visualFrameOrientations=[_xyzw(b.quat) for b in boxes],
        )
        return col, vis

    def _static_box(self, box: BoxSpec, friction: float, margin: float) -> int:
        p = self.p
        half = [s / 2 for s in box.size]
        col = p.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        # invisible (TinyRenderer skips alpha 0; a body without a visual shape would be drawn
        # from its collision shape): `render` ray-casts the static boxes instead
        vis = p.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[1, 1, 1, 0])
        bid = p.createMultiBody(0.0, col, vis, list(box.pos), _xyzw(box.quat))
        p.changeDynamics(bid, -1, lateralFriction=friction, restitution=0.0, collisionMargin=margin)
        return bid

    def _part_shapes(self, o) -> list[tuple[int, int, float, np.ndarray]]:
        """(collision, visual, volume, centroid) per part, each in the object frame."""
        p = self.p
        out = []
        for b in o.boxes:
            kw = dict(halfExtents=[s / 2 for s in b.size])
            frame = dict(
                collisionFramePosition=list(b.pos), collisionFrameOrientation=_xyzw(b.quat)
            )
            col = p.createCollisionShape(pb.GEOM_BOX, **kw, **frame)
            vis = p.createVisualShape(
                pb.GEOM_BOX,
                **kw,
                visualFramePosition=list(b.pos),
                visualFrameOrientation=_xyzw(b.quat),
            )
            out.append((col, vis, float(np.prod(b.size)), np.asarray(b.pos, float)))
        for part in o.convex_parts:
            verts = np.asarray(part.vertices, float)
            hull = outward_hull(verts)
            vlist, triangles, scale = _part_lists(verts, hull)
            col = p.createCollisionShape(pb.GEOM_MESH, vertices=vlist, meshScale=[scale] * 3)
            vis = p.createVisualShape(
                pb.GEOM_MESH, vertices=vlist, indices=triangles, meshScale=[scale] * 3
            )
            out.append((col, vis, hull.volume, hull.centroid))
        return out

    def _object(self, o, margin: float) -> int:
        """A free body whose base frame is the object frame: the first part on the base, any
        further parts on fixed links (PyBullet's compound arrays cannot hold convex meshes)."""
        p = self.p
        parts = self._part_shapes(o)
        # PyBullet's base frame IS its inertial frame (at the first part's centroid here): poses
        # are converted by this offset in get/set_object_pose
        self._com[o.name] = parts[0][3]
        masses = o.part_masses()  # boxes, then convex parts: the order of `parts`
        rest = parts[1:]
        bid = p.createMultiBody(
            baseMass=masses[0],
            baseCollisionShapeIndex=parts[0][0],
            baseVisualShapeIndex=parts[0][1],
            basePosition=[0, 0, 0.5],
            baseOrientation=[0, 0, 0, 1],
            baseInertialFramePosition=parts[0][3].tolist(),
            linkMasses=masses[1:],
            linkCollisionShapeIndices=[c for c, _, _, _ in rest],
            linkVisualShapeIndices=[v for _, v, _, _ in rest],
            linkPositions=[[0, 0, 0]] * len(rest),
            linkOrientations=[[0, 0, 0, 1]] * len(rest),
            linkInertialFramePositions=[c.tolist() for _, _, _, c in rest],
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(rest),
            linkParentIndices=[0] * len(rest),
            linkJointTypes=[pb.JOINT_FIXED] * len(rest),
            linkJointAxis=[[0, 0, 1]] * len(rest),
        )
        for link in range(-1, len(rest)):
            p.changeDynamics(
                bid,
                link,
                lateralFriction=o.friction,
                spinningFriction=0.005,
                rollingFriction=self.scene.physics.rolling_friction,
                restitution=0.0,
                collisionMargin=margin,
            )
        return bid

    def _articulation(self, art: ArticulationSpec, margin: float) -> int:
        """A fixed, shapeless base at `art.pos` and one revolute link per LinkSpec; the link
        frame is the joint frame, so link positions are the joint origins."""
        p = self.p
        index = {link.name: i for i, link in enumerate(art.links)}
        cols, viss, coms = [], [], []
        for link in art.links:
            col, vis = self._box_shapes(link.boxes)
            vols = np.array([np.prod(b.size) for b in link.boxes])
            centres = np.array([b.pos for b in link.boxes], float)
            cols.append(col)
            viss.append(vis)
            coms.append((vols @ centres / vols.sum()).tolist())
        n = len(art.links)
        bid = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=-1,
            basePosition=list(art.pos),
            baseOrientation=[0, 0, 0, 1],
            linkMasses=[link.mass for link in art.links],
            linkCollisionShapeIndices=cols,
            linkVisualShapeIndices=viss,
            linkPositions=[list(link.joint_pos) for link in art.links],
            linkOrientations=[[0, 0, 0, 1]] * n,
            linkInertialFramePositions=coms,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=[0 if k.parent is None else index[k.parent] + 1 for k in art.links],
            linkJointTypes=[pb.JOINT_REVOLUTE] * n,
            linkJointAxis=[list(link.axis) for link in art.links],
        )
        for i, link in enumerate(art.links):
            lo, hi = link.limits
            p.changeDynamics(
                bid,
                i,
                lateralFriction=link.friction,
                spinningFriction=0.005,
                restitution=0.0,
                collisionMargin=margin,
                jointLowerLimit=lo,
                jointUpperLimit=hi,
                jointDamping=link.damping,
                linearDamping=0.0,
                angularDamping=0.0,
            )
            # PyBullet drives every joint with a velocity motor by default; switch it off
            p.setJointMotorControl2(bid, i, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0)
        return bid

    def _hand(self, scene: SceneSpec) -> int:
        p, h = self.p, scene.hand
        palm = h.palm_box()
        col_palm, vis_palm = self._box_shapes((BoxSpec("palm", palm.size, palm.pos),))
        shapes = []
        for side in ("left", "right"):
            finger, pad = h.finger_parts(side)
            shapes.append(self._box_shapes((finger,)))
            shapes.append(self._box_shapes((pad,)))
        (cl, vl), (clp, vlp), (cr, vr), (crp, vrp) = shapes
        tiny = 0.01
        links = [  # (mass, col, vis, parent, type, axis)
            (tiny, -1, -1, 0, pb.JOINT_PRISMATIC, [1, 0, 0]),
            (tiny, -1, -1, 1, pb.JOINT_PRISMATIC, [0, 1, 0]),
            (tiny, -1, -1, 2, pb.JOINT_PRISMATIC, [0, 0, 1]),
            (h.mass, col_palm, vis_palm, 3, pb.JOINT_REVOLUTE, [0, 0, 1]),
            (h.finger_mass, cl, vl, 4, pb.JOINT_PRISMATIC, [0, 1, 0]),
            (tiny, clp, vlp, 5, pb.JOINT_FIXED, [0, 0, 1]),
            (h.finger_mass, cr, vr, 4, pb.JOINT_PRISMATIC, [0, -1, 0]),
            (tiny, crp, vrp, 7, pb.JOINT_FIXED, [0, 0, 1]),
        ]
        n = len(links)
        bid = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=-1,
            baseVisualShapeIndex=-1,
            basePosition=[0, 0, 0],
            baseOrientation=[0, 0, 0, 1],
            linkMasses=[lk[0] for lk in links],
            linkCollisionShapeIndices=[lk[1] for lk in links],
            linkVisualShapeIndices=[lk[2] for lk in links],
            linkPositions=[[0, 0, 0]] * n,
            linkOrientations=[[0, 0, 0, 1]] * n,
            linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n,
            linkParentIndices=[lk[3] for lk in links],
            linkJointTypes=[lk[4] for lk in links],
            linkJointAxis=[lk[5] for lk in links],
        )
        for link in (_YAW, _LEFT, _LEFT_PAD, _RIGHT, _RIGHT_PAD):
            p.changeDynamics(
                bid,
                link,
                lateralFriction=h.friction,
                spinningFriction=h.pad_torsion,
                restitution=0.0,
            )
        for link in (_LEFT, _RIGHT):
            p.changeDynamics(bid, link, jointLowerLimit=0.0, jointUpperLimit=h.finger_range)
        for link in range(n):
            p.changeDynamics(bid, link, linearDamping=0.0, angularDamping=0.0)
            # the default velocity motor would resist the PD forces (TORQUE_CONTROL adds them)
            p.setJointMotorControl2(bid, link, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0)
        # the two finger motors push with equal capped forces and nothing else ties them, so a
        # held object could slide along the closing direction (1 cm and more); a gear constraint
        # keeps the fingers symmetric about the TCP, as the other engines' equal drives do
        gear = p.createConstraint(
            bid, _LEFT, bid, _RIGHT, pb.JOINT_GEAR, [0, 1, 0], [0, 0, 0], [0, 0, 0]
        )
        p.changeConstraint(gear, gearRatio=-1, erp=0.2, maxForce=200)
        return bid

    # ---- cameras -----------------------------------------------------------------------------
    @staticmethod
    def _camera_matrices(cam: CameraSpec):
        t = camera_to_world(cam)
        eye = t[:3, 3]
        forward, down = t[:3, 2], t[:3, 1]
        view = pb.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), (-down).tolist())
        proj = list(
            pb.computeProjectionMatrixFOV(cam.fovy_deg, cam.width / cam.height, cam.near, cam.far)
        )
        # TinyRenderer samples half a pixel off the OpenCV pixel centres in both axes; shift the
        # image by half a pixel in NDC (measured without it: the table plane comes out 2.2 mm
        # high and a marker lands 0.46 px right of its projection)
        proj[8] += 1.0 / cam.width
        proj[9] += 1.0 / cam.height
        return view, proj

    # ---- the protocol ------------------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return self.scene.physics.timestep

    def _hand_drives(self) -> None:
        """Per hand joint (x, y, z, yaw, left, right finger), for `_pd_forces`: its effective
        inertia (the diagonal of the hand's joint-space mass matrix at home: constant for the
        slides, the yaw's changes by under 1% with the finger opening), HandSpec's stiffness,
        damping and force limit, and a feed-forward force: on the z slide the weight it
        carries (gravity compensation, which MuJoCo's gravcomp and SAPIEN's gravity-free hand
        links give too)."""
        h = self.scene.hand
        names = ("hand_x", "hand_y", "hand_z", "hand_yaw", "left_finger", "right_finger")
        q0 = [float(v) for v in (*h.home, h.finger_range, h.finger_range)]
        inertia = np.diag(np.asarray(self.p.calculateMassMatrix(self.hand_id, q0)))
        weight = float(inertia[2]) * -float(self.scene.physics.gravity[2])
        self._pd = []
        for j, name in enumerate(names):
            kp, kv, limit = h.drive(name)
            ff = weight if j == 2 else 0.0
            lim = math.inf if limit is None else float(limit)
            self._pd.append((float(inertia[j]), float(kp), float(kv), lim, ff))

    def _pd_forces(self) -> list[float]:
        """The joint forces of HandSpec's PD law, kp (target - q) - kv qdot, integrated
        implicitly over the coming step (as MuJoCo's implicit integrator and PhysX's drives
        do): with the joint's inertia m the force that brings the velocity to
        v' = (m qdot / dt + kp (target - q)) / (m / dt + kv + kp dt), clipped to the joint's
        force limit. An explicit PD force is unstable at these gains and the 4 ms step (the yaw's
        kv / m ~ 3200 1/s); PyBullet's POSITION_CONTROL motors take unitless gains, not a
        force law."""
        t = self._targets
        dt = self.timestep
        out = []
        # six joints in plain floats: half the time of numpy at this size (it runs every step)
        for (q, qd, *_), target, (m, kp, kv, lim, ff) in zip(
            pb.getJointStates(self.hand_id, self._pd_joints, physicsClientId=self.p._client),
            (t[0], t[1], t[2], t[3], t[4], t[4]),
            self._pd,
            strict=True,
        ):
            v_next = (m * qd / dt + kp * (target - q)) / (m / dt + kv + kp * dt)
            f = m * (v_next - qd) / dt
            out.append(min(max(f, -lim), lim) + ff)
        return out

    def step(self, n: int = 1) -> None:
        # pybullet's own functions with the client id: BulletClient wraps each call in a new
        # functools.partial, a few microseconds of the ~60 of a physics step
        cid, bid, joints = self.p._client, self.hand_id, self._pd_joints
        for _ in range(int(n)):
            forces = self._pd_forces()
            pb.setJointMotorControlArray(
                bid, joints, pb.TORQUE_CONTROL, forces=forces, physicsClientId=cid
            )
            pb.stepSimulation(physicsClientId=cid)

    def set_hand_target(self, pose: np.ndarray, width: float) -> None:
        x, y, z, yaw = (float(v) for v in pose)  # plain floats: it runs every physics step
        self._targets = (x, y, z, yaw, float(width))

    def hand_state(self) -> tuple[np.ndarray, float]:
        states = self.p.getJointStates(self.hand_id, self._pd_joints)
        q = np.array([s[0] for s in states])
        return q[:4], float(0.5 * (q[4] + q[5]))

    def teleport_hand(self, pose: np.ndarray, width: float) -> None:
        for j, v in zip(_HAND_JOINTS, pose, strict=True):
            self.p.resetJointState(self.hand_id, j, float(v), 0.0)
        for j in (_LEFT, _RIGHT):
            self.p.resetJointState(self.hand_id, j, float(width), 0.0)
        self.set_hand_target(pose, width)

    def get_object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        if name in self._links:
            state = self.p.getLinkState(*self._links[name], computeForwardKinematics=True)
            return np.array(state[4]), _wxyz(state[5])
        pos, orn = self.p.getBasePositionAndOrientation(self._objects[name])
        q = _wxyz(orn)
        return np.array(pos) - quat_to_matrix(q) @ self._com[name], q

    def get_object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        # PyBullet's base frame is the centre of mass: carry its velocity to the object origin
        lin, ang = self.p.getBaseVelocity(self._objects[name])
        _, orn = self.p.getBasePositionAndOrientation(self._objects[name])
        w = np.array(ang)
        origin = -(quat_to_matrix(_wxyz(orn)) @ self._com[name])
        return np.array(lin) + np.cross(w, origin), w

    def joint_position(self, link: str) -> float:
        return float(self.p.getJointState(*self._links[link])[0])

    def set_joint_position(self, link: str, q: float) -> None:
        self.p.resetJointState(*self._links[link], float(q), 0.0)

    def set_object_pose(self, name: str, pos: np.ndarray, quat: np.ndarray) -> None:
        q = np.asarray(quat, float)
        q = q / np.linalg.norm(q)
        bid = self._objects[name]
        com = np.asarray(pos, float) + quat_to_matrix(q) @ self._com[name]
        self.p.resetBasePositionAndOrientation(bid, com.tolist(), _xyzw(q))
        self.p.resetBaseVelocity(bid, [0, 0, 0], [0, 0, 0])

    def in_contact(self, a: str, b: str) -> bool:
        try:
            ga, gb = self._group[a], self._group[b]
        except KeyError as exc:
            raise unknown_group(exc.args[0], self._group) from None
        for body_a, link_a in ga:
            for body_b, link_b in gb:
                kw = {}
                if link_a is not None:
                    kw["linkIndexA"] = link_a
                if link_b is not None:
                    kw["linkIndexB"] = link_b
                if self.p.getContactPoints(bodyA=body_a, bodyB=body_b, **kw):
                    return True
        return False

    def render(self, camera: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        """The moving bodies drawn by TinyRenderer, composited by depth with the static boxes'
        ray-cast picture (`camera.static_picture`, made once per camera)."""
        view, proj = self._cams[camera.name]
        _, _, _, zbuf, seg = self.p.getCameraImage(
            camera.width,
            camera.height,
            view,
            proj,
            renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        )
        zbuf = np.asarray(zbuf, np.float64).reshape(camera.height, camera.width)
        seg = np.asarray(seg, np.int64).reshape(camera.height, camera.width)
        near, far = camera.near, camera.far
        depth = (far * near / (far - (far - near) * zbuf)).astype(np.float32)
        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        labels = lookup_labels(self._labels, body)
        depth, labels = composite(depth, labels, self._static_pictures[camera.name])
        return clear_invalid_depth(depth, labels, camera), labels

    def save_state(self):
        return _Snapshot(self.p, self.p.saveState(), tuple(self._targets))

    def restore_state(self, state) -> None:
        self.p.restoreState(stateId=state.state_id)
        self._targets = tuple(state.targets)

    def close(self) -> None:
        if self.p.isConnected():
            self.p.disconnect()
