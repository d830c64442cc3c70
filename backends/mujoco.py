"""MuJoCo backend: the SceneSpec built with MjSpec, rendered offscreen through EGL.

Conventions converted here: MuJoCo quaternions are already (w, x, y, z); MuJoCo cameras look down
their -z axis with y up (OpenGL), so the OpenCV pose from `camera.camera_to_world` is turned by
diag(1, -1, -1); MuJoCo's depth buffer is linearised to metres and its far-plane value becomes 0.
"""

from __future__ import annotations

import atexit
import dataclasses
import weakref

from sgmp_bench.backend import headless_rendering, unknown_group

headless_rendering("egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from sgmp_bench.camera import (  # noqa: E402
    camera_to_world,
    clear_invalid_depth,
    opencv_to_opengl_rotation,
)
from sgmp_bench.spec import (  # noqa: E402
    FINGER_SIDES,
    SEG_HAND,
    ArticulationSpec,
    BoxSpec,
    CameraSpec,
    SceneSpec,
    matrix_to_quat,
    quat_to_matrix,
)

_HAND_JOINTS = ("hand_x", "hand_y", "hand_z", "hand_yaw")
_FINGER_JOINTS = ("left_finger", "right_finger")


def _add_box(body, box: BoxSpec, friction: float, torsion: float = 0.005, **kw):
    if "margin" in kw:  # contacts are reported within the margin, but push only on touching
        kw.setdefault("gap", kw["margin"])
    g = body.add_geom(
        name=box.name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[s / 2 for s in box.size],
        pos=list(box.pos),
        quat=list(box.quat),
        friction=[friction, torsion, 0.0001],
        **kw,
    )
    return g


def _close_weak(ref) -> None:
    obj = ref()
    if obj is not None:
        obj.close()


# Contact softness (solref time constant, solimp impedance). MuJoCo's defaults (0.02 s, 0.9-0.95)
# let light objects pressed by the hand sink 10-17 mm into a bin floor (capsules, rings,
# ellipsoids; measured under the guarded approaches) and bowl_01's thin base stay 5.8 mm inside
# it after a drop. Impedance 0.95-0.99 everywhere and 0.016 s on the table and bins keep every
# object of the set within 5 mm when pressed (worst 4.4 mm) and every drop within 5 mm; 0.008 s
# (two steps, MuJoCo's minimum) sank them less but flung cubes out of the world in DoubleBin
# episodes (5 of 40 scripted), and a stiffer time constant on every geom did too.
CONTACT_TIMECONST = 0.02  # s: objects and the hand (MuJoCo's default)
STATIC_CONTACT_TIMECONST = 0.016  # s: the table and the bins
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)


class MujocoBackend:
    """The Backend protocol on MuJoCo 3.3.x."""

    name = "mujoco"

    def __init__(self, scene: SceneSpec):
        self.scene = scene
        self._groups: dict[str, list[int]] = {}
        spec = self._build_spec(scene)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qadr = {j: m.jnt_qposadr[m.joint(j).id] for j in _HAND_JOINTS + _FINGER_JOINTS}
        self._dadr = {j: m.jnt_dofadr[m.joint(j).id] for j in _HAND_JOINTS + _FINGER_JOINTS}
        self._act = {j: m.actuator(j).id for j in _HAND_JOINTS + _FINGER_JOINTS}
        # the hand's four actuators and the fingers' two, as one slice where they are in order
        # (the model is built so): set at every servo update, ~130 times a primitive step
        hand = [self._act[j] for j in _HAND_JOINTS]
        fingers = [self._act[j] for j in _FINGER_JOINTS]
        in_order = hand + fingers == list(range(hand[0], hand[0] + 6))
        self._hand_ctrl = slice(hand[0], hand[0] + 4) if in_order else np.array(hand)
        self._finger_ctrl = slice(hand[0] + 4, hand[0] + 6) if in_order else np.array(fingers)
        self._obj_q = {}
        self._obj_d = {}
        for o in scene.objects:
            jid = m.joint(o.name + "_free").id
            self._obj_q[o.name] = m.jnt_qposadr[jid]
            self._obj_d[o.name] = m.jnt_dofadr[jid]
        self._link_body = {}
        self._link_joint = {}
        for art in scene.articulations:
            for link in art.links:
                self._link_body[link.name] = m.body(link.name).id
                self._link_joint[link.name] = m.joint(link.name + "_joint").id
            self._link_body.setdefault(art.name, self._link_body[art.links[0].name])
        self._group_masks = {}
        for gname, ids in self._collect_groups().items():
            mask = np.zeros(m.ngeom, dtype=bool)
            mask[ids] = True
            self._group_masks[gname] = mask
        for art in scene.articulations:  # an articulation's name means all its links
            self._group_masks[art.name] = np.any(
                [self._group_masks[link.name] for link in art.links], axis=0
            )
        # the same groups as sets of geom ids, for in_contact's few contacts at a time
        self._group_geoms = {
            name: frozenset(np.flatnonzero(mask).tolist())
            for name, mask in self._group_masks.items()
        }
        self._seg_lut = self._segmentation_lut()
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._scene_opt = mujoco.MjvOption()
        self.teleport_hand(np.asarray(scene.hand.home), scene.hand.finger_range)

    # ---- building ----------------------------------------------------------------------------
    def _build_spec(self, scene: SceneSpec) -> mujoco.MjSpec:
        ph = scene.physics
        spec = mujoco.MjSpec()
        spec.modelname = "sgmp_scene"
        spec.compiler.degree = False  # joint ranges are radians, as everywhere in the core
        spec.option.timestep = ph.timestep
        spec.option.gravity = list(ph.gravity)
        spec.option.iterations = ph.solver_iterations
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        # stiff position servos on light fingers need implicit damping to stay stable
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_MULTICCD
        # MuJoCo 3.3's native convex collider (the default). libccd, used here before the
        # stiffer contacts below, flung large meshes out of the bins on landing: 8 of 88 DoubleBin
        # resets over the object set (mugs, rings, wedges at 2.5 m/s into a wall); the native
        # one, 0 of 264 (`tests/test_object_physics.py` drops every object on every engine).
        # soft contacts let resting round polyhedra (bottles, ellipsoids) creep and rock for
        # seconds; two no-slip iterations stop it. They cost ~30% of a primitive step, so scenes
        # of boxes only (which rest still without them) go without.
        spec.option.noslip_iterations = 2 if any(o.convex_parts for o in scene.objects) else 0
        # contact softness: see CONTACT_TIMECONST
        spec.default.geom.solref = [CONTACT_TIMECONST, 1.0]
        spec.default.geom.solimp = list(CONTACT_SOLIMP)
        spec.stat.extent = 1.0  # so znear/zfar below are in metres
        if scene.cameras:
            spec.visual.map.znear = min(c.near for c in scene.cameras)
            spec.visual.map.zfar = max(c.far for c in scene.cameras)
            spec.visual.global_.offwidth = max(c.width for c in scene.cameras)
            spec.visual.global_.offheight = max(c.height for c in scene.cameras)
            # no shadow map: the segmentation pass never draws shadows, and the default 4096^2
            # map made each renderer's context cost 73 ms of CPU (10 ms without), once per scene
            # built (every reset of a split that changes the object); the pictures are identical
            spec.visual.quality.shadowsize = 0
        world = spec.worldbody
        # the table and bins: a stiffer contact time constant, which their solmix makes the one
        # of every contact with them (friction is still the larger of the two geoms')
        stiff = {"solref": [STATIC_CONTACT_TIMECONST, 1.0], "solmix": 1000.0}
        for box in scene.static_boxes():
            _add_box(world, box, ph.table_friction, margin=ph.contact_margin, **stiff)
        self._add_hand(spec, scene)
        for o in scene.objects:
            body = world.add_body(name=o.name, pos=[0.0, 0.0, 0.5])
            body.add_freejoint(name=o.name + "_free")
            masses = o.part_masses()  # boxes, then convex parts
            # geometry names are qualified by the object's: two objects of the set both have
            # parts named object_hull00, and MuJoCo refuses repeated names
            for b, mass in zip(o.boxes, masses, strict=False):
                g = _add_box(
                    body,
                    dataclasses.replace(b, name=f"{o.name}/{b.name}"),
                    o.friction,
                    mass=mass,
                    condim=6,
                    margin=ph.contact_margin,
                )
                g.friction = [o.friction, 0.005, ph.rolling_friction]
            for part, mass in zip(o.convex_parts, masses[len(o.boxes) :], strict=True):
                mesh = f"{o.name}/{part.name}_mesh"
                spec.add_mesh(name=mesh, uservert=np.ravel(part.vertices).tolist())
                body.add_geom(
                    name=f"{o.name}/{part.name}",
                    type=mujoco.mjtGeom.mjGEOM_MESH,
                    meshname=mesh,
                    mass=mass,
                    friction=[o.friction, 0.005, ph.rolling_friction],
                    condim=6,
                    margin=ph.contact_margin,
                    gap=ph.contact_margin,
                )
        for art in scene.articulations:
            self._add_articulation(world, art, ph.contact_margin)
        for cam in scene.cameras:
            t = camera_to_world(cam)
            r_gl = t[:3, :3] @ opencv_to_opengl_rotation()
            world.add_camera(
                name=cam.name,
                pos=list(t[:3, 3]),
                quat=list(matrix_to_quat(r_gl)),
                fovy=cam.fovy_deg,
            )
        return spec

    @staticmethod
    def _add_articulation(world, art: ArticulationSpec, margin: float) -> None:
        bodies = {}
        for link in art.links:
            parent = world if link.parent is None else bodies[link.parent]
            pos = np.asarray(link.joint_pos, float)
            if link.parent is None:
                pos = pos + np.asarray(art.pos, float)
            body = parent.add_body(name=link.name, pos=list(pos))
            body.add_joint(
                name=link.name + "_joint",
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=list(link.axis),
                range=list(link.limits),
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                damping=link.damping,
            )
            for b, mass in zip(link.boxes, link.box_masses(), strict=True):
                _add_box(body, b, link.friction, mass=mass, condim=4, margin=margin)
            bodies[link.name] = body

    def _add_hand(self, spec: mujoco.MjSpec, scene: SceneSpec) -> None:
        h = scene.hand
        hand = spec.worldbody.add_body(name="hand", pos=[0, 0, 0], gravcomp=1.0)
        for jname, axis in zip(_HAND_JOINTS[:3], np.eye(3), strict=True):
            hand.add_joint(name=jname, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(axis))
        hand.add_joint(name="hand_yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
        palm = h.palm_box()
        _add_box(hand, BoxSpec("palm", palm.size, palm.pos), h.friction, mass=h.mass)
        for side, sign in FINGER_SIDES.items():
            f = hand.add_body(name=f"{side}_finger_body", gravcomp=1.0)
            f.add_joint(
                name=f"{side}_finger",
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[0, sign, 0],
                range=[0.0, h.finger_range],
            )
            finger, pad = h.finger_parts(side)
            for b, nm in ((finger, f"{side}_finger_geom"), (pad, f"{side}_pad")):
                _add_box(
                    f,
                    dataclasses.replace(b, name=nm),
                    h.friction,
                    torsion=h.pad_torsion,
                    mass=h.finger_mass / 2,
                    condim=4,
                )
        for jname in _HAND_JOINTS + _FINGER_JOINTS:
            kp, kv, frc = h.drive(jname)
            a = spec.add_actuator(name=jname, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=kp, kv=kv)
            if frc:
                a.forcelimited = True
                a.forcerange = [-frc, frc]

    def _collect_groups(self) -> dict[str, list[int]]:
        m = self.model
        groups: dict[str, list[int]] = {"hand": [], "left_pad": [], "right_pad": []}
        hand_bodies = {m.body(n).id for n in ("hand", "left_finger_body", "right_finger_body")}
        for gid in range(m.ngeom):
            gname = m.geom(gid).name
            body = int(m.geom_bodyid[gid])
            if body in hand_bodies:
                groups["hand"].append(gid)
                if gname in ("left_pad", "right_pad"):
                    groups[gname].append(gid)
            elif body != 0:
                groups.setdefault(m.body(body).name, []).append(gid)
            elif gname == "table":
                groups.setdefault("table", []).append(gid)
            else:
                groups.setdefault(gname.split("_")[0], []).append(gid)
        return groups

    def _segmentation_lut(self) -> np.ndarray:
        lut = np.zeros(self.model.ngeom + 1, dtype=np.int32)  # index -1 -> last entry = 0
        lut[: self.model.ngeom][self._group_masks["hand"]] = SEG_HAND
        for box in self.scene.static_boxes():
            lut[self.model.geom(box.name).id] = self.scene.static_label(box.name)
        for o in self.scene.objects + self.scene.articulations:
            lut[: self.model.ngeom][self._group_masks[o.name]] = self.scene.object_label(o.name)
        return lut

    # ---- the protocol ------------------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    def set_hand_target(self, pose: np.ndarray, width: float) -> None:
        ctrl = self.data.ctrl
        ctrl[self._hand_ctrl] = pose
        ctrl[self._finger_ctrl] = width

    def hand_state(self) -> tuple[np.ndarray, float]:
        q = self.data.qpos
        pose = np.array([q[self._qadr[j]] for j in _HAND_JOINTS])
        width = 0.5 * (q[self._qadr["left_finger"]] + q[self._qadr["right_finger"]])
        return pose, float(width)

    def teleport_hand(self, pose: np.ndarray, width: float) -> None:
        for j, v in zip(_HAND_JOINTS, pose, strict=True):
            self.data.qpos[self._qadr[j]] = v
            self.data.qvel[self._dadr[j]] = 0.0
        for j in _FINGER_JOINTS:
            self.data.qpos[self._qadr[j]] = width
            self.data.qvel[self._dadr[j]] = 0.0
        self.set_hand_target(pose, width)
        mujoco.mj_forward(self.model, self.data)

    def get_object_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        if name in self._link_body:
            b = self._link_body[name]
            return self.data.xpos[b].copy(), self.data.xquat[b].copy()
        a = self._obj_q[name]
        q = self.data.qpos
        return q[a : a + 3].copy(), q[a + 3 : a + 7].copy()

    def get_object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        # a free joint's velocity: the body origin's linear velocity (world), angular (body)
        d = self._obj_d[name]
        v = self.data.qvel[d : d + 6]
        a = self._obj_q[name]
        rot = quat_to_matrix(self.data.qpos[a + 3 : a + 7])
        return v[:3].copy(), rot @ v[3:]

    def joint_position(self, link: str) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self._link_joint[link]]])

    def set_joint_position(self, link: str, q: float) -> None:
        j = self._link_joint[link]
        self.data.qpos[self.model.jnt_qposadr[j]] = q
        self.data.qvel[self.model.jnt_dofadr[j]] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def set_object_pose(self, name: str, pos: np.ndarray, quat: np.ndarray) -> None:
        a, d = self._obj_q[name], self._obj_d[name]
        quat = np.asarray(quat, dtype=float)
        self.data.qpos[a : a + 3] = pos
        self.data.qpos[a + 3 : a + 7] = quat / np.linalg.norm(quat)
        self.data.qvel[d : d + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def in_contact(self, a: str, b: str) -> bool:
        """Whether any active contact joins a geom of group a with one of group b. A loop over
        the (few) contacts' geom pairs with set lookups: the numpy masks' eight small-array ops
        cost ~30 us a query, and the held-move guard asks several queries per servo update."""
        try:
            ga, gb = self._group_geoms[a], self._group_geoms[b]
        except KeyError as exc:
            raise unknown_group(exc.args[0], self._group_masks) from None
        n = self.data.ncon
        if n == 0:
            return False
        for g1, g2 in self.data.contact.geom[:n].tolist():
            if (g1 in ga and g2 in gb) or (g1 in gb and g2 in ga):
                return True
        return False

    def _renderer(self, cam: CameraSpec) -> mujoco.Renderer:
        key = (cam.height, cam.width)
        if key not in self._renderers:
            first = not self._renderers
            # no multisampled buffer: the segmentation pass that render() draws disables
            # GL_MULTISAMPLE, so its 4 samples per pixel all held the same colour and depth
            # and only cost clearing and resolving 4x the pixels (a third of the render time
            # on llvmpipe); tests/test_cloud_speed_equivalence.py checks the pictures are equal
            samples = self.model.vis.quality.offsamples
            self.model.vis.quality.offsamples = 0
            try:
                self._renderers[key] = mujoco.Renderer(self.model, cam.height, cam.width)
            finally:
                self.model.vis.quality.offsamples = samples
            if first:
                # registered after MuJoCo's own EGL atexit hook, so it runs first: contexts are
                # freed while the display still exists (otherwise EGL raises from __del__)
                atexit.register(_close_weak, weakref.ref(self))
        return self._renderers[key]

    def render(self, camera: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        # One segmentation pass read back as colour (segment ids) and depth together: half the
        # GPU round trips of mujoco.Renderer's separate depth and segmentation renders. Uses the
        # Renderer's context and scene (mujoco 3.3.x layout; the version is pinned).
        r = self._renderer(camera)
        r.update_scene(self.data, camera=camera.name, scene_option=self._scene_opt)
        scn = r._scene
        flags = scn.flags.copy()
        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        r._gl_context.make_current()
        rgb = np.empty((camera.height, camera.width, 3), np.uint8)
        zbuf = np.empty((camera.height, camera.width), np.float32)
        mujoco.mjr_render(r._rect, scn, r._mjr_context)
        mujoco.mjr_readPixels(rgb, zbuf, r._rect, r._mjr_context)
        np.copyto(scn.flags, flags)
        rgb, zbuf = rgb[::-1], zbuf[::-1]  # GL rows run bottom-up
        # reversed-Z depth buffer -> metric depth along the optical axis
        near = np.float64(self.model.vis.map.znear * self.model.stat.extent)
        far = np.float64(self.model.vis.map.zfar * self.model.stat.extent)
        c = -0.5 * (-(far + near) / (far - near)) - 0.5
        d = -0.5 * (-(2.0 * far * near) / (far - near))
        depth = (d / (zbuf.astype(np.float64) + c)).astype(np.float32)
        segid = (
            rgb[..., 0].astype(np.int32)
            + (rgb[..., 1].astype(np.int32) << 8)
            + (rgb[..., 2].astype(np.int32) << 16)
        )
        lut = np.zeros(scn.ngeom + 1, dtype=np.int32)  # segid 0 = nothing
        for g in scn.geoms[: scn.ngeom]:
            if g.segid >= 0 and g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM):
                lut[g.segid + 1] = self._seg_lut[g.objid]
        labels = lut[np.clip(segid, 0, scn.ngeom)]
        return clear_invalid_depth(depth, labels, camera), labels

    def save_state(self):
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        size = mujoco.mj_stateSize(self.model, spec)
        state = np.empty(size)
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def restore_state(self, state) -> None:
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
