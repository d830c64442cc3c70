"""The world described once, as frozen dataclasses.

Conventions used everywhere in the core (backends convert at the seam):
  * World frame: z up, the table top is the plane z = 0, metres.
  * Quaternions are (w, x, y, z), unit norm.
  * Box sizes are full edge lengths (not half extents).
  * The hand frame is the tool-centre point (TCP): the centre of the two inner finger pads. The hand
    is always top-down; its pose is (x, y, z, yaw) of the TCP, yaw about world z. With yaw = 0 the
    fingers close along world y.

Nothing here has side effects; building a scene happens in a backend.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

IDENTITY_QUAT: Quat = (1.0, 0.0, 0.0, 0.0)

# Segmentation labels every backend must produce (0 = nothing rendered).
SEG_NONE = 0
SEG_TABLE = 1
SEG_BIN = 2
SEG_HAND = 3
SEG_OBJECT = 4  # the first object; object k has SEG_OBJECT + k


@dataclass(frozen=True)
class BoxSpec:
    """A static or object-attached box, placed in its parent's frame."""

    name: str
    size: Vec3
    pos: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = IDENTITY_QUAT


@dataclass(frozen=True)
class ConvexPartSpec:
    """A convex mesh collision part given by its vertices in the object frame (metres)."""

    name: str
    vertices: tuple[Vec3, ...]


@dataclass(frozen=True)
class ObjectSpec:
    """A free rigid object: a union of boxes and convex parts, in its own frame."""

    name: str = "object"
    boxes: tuple[BoxSpec, ...] = (BoxSpec("object_box", (0.05, 0.05, 0.05)),)
    convex_parts: tuple[ConvexPartSpec, ...] = ()
    mass: float = 0.1
    friction: float = 1.0
    category: str = "box"

    def local_vertices(self) -> np.ndarray:
        """All corner/hull vertices in the object frame, shape (M, 3): computed once per object
        (the env's penetration check reads them after every primitive), read-only."""
        cached = self.__dict__.get("_vertices")
        if cached is None:
            verts: list[np.ndarray] = []
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
            for b in self.boxes:
                h = np.asarray(b.size) / 2.0
                verts.append(quat_to_matrix(b.quat) @ (corners * h).T + np.asarray(b.pos)[:, None])
            for p in self.convex_parts:
                verts.append(np.asarray(p.vertices, dtype=float).T)
            cached = np.concatenate(verts, axis=1).T
            cached.flags.writeable = False
            object.__setattr__(self, "_vertices", cached)  # a cache, not a field
        return cached

    def part_volumes(self) -> tuple[float, ...]:
        """Volume of each box, then of each convex part (its hull), m^3."""
        from scipy.spatial import ConvexHull

        vols = [float(np.prod(b.size)) for b in self.boxes]
        vols += [float(ConvexHull(np.asarray(p.vertices, float)).volume) for p in self.convex_parts]
        return tuple(vols)

    @property
    def density(self) -> float:
        """The one uniform density every engine builds the object with (kg/m^3)."""
        return self.mass / sum(self.part_volumes())

    def part_masses(self) -> tuple[float, ...]:
        """Mass of each box, then of each convex part, at that density."""
        vols = self.part_volumes()  # one hull per part, computed once
        rho = self.mass / sum(vols)
        return tuple(rho * v for v in vols)

    @property
    def max_dimension(self) -> float:
        """Largest extent of the object's axis-aligned bounding box in its own frame (d4)."""
        v = self.local_vertices()
        return float(np.max(v.max(axis=0) - v.min(axis=0)))


@dataclass(frozen=True)
class LinkSpec:
    """One moving link of an articulation, on a revolute joint to its parent.

    The link frame is the joint frame: at q = 0 its origin is `joint_pos` in the parent's frame
    and its axes are the parent's (no rest rotation). `boxes` are in the link frame. The joint
    turns by q about `axis` (a unit vector, parent frame), within `limits` (radians)."""

    name: str
    parent: str | None  # None: the articulation's fixed base
    joint_pos: Vec3
    axis: Vec3
    boxes: tuple[BoxSpec, ...]
    mass: float = 0.5
    limits: tuple[float, float] = (-math.pi, math.pi)
    damping: float = 0.1  # N m s / rad
    friction: float = 1.0

    @property
    def density(self) -> float:
        """The one uniform density of the link's boxes (kg/m^3)."""
        return self.mass / sum(float(np.prod(b.size)) for b in self.boxes)

    def box_masses(self) -> tuple[float, ...]:
        """Mass of each box: `mass` shared by volume."""
        rho = self.density
        return tuple(rho * float(np.prod(b.size)) for b in self.boxes)


@dataclass(frozen=True)
class ArticulationSpec:
    """A fixed-base chain or tree of revolute links (a door and its handle). Its base frame is at
    `pos` with the world's orientation; links are listed parents first. All links share one
    segmentation label; an articulation's pose is its first link's."""

    name: str
    pos: Vec3
    links: tuple[LinkSpec, ...]

    def link(self, name: str) -> LinkSpec:
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(f"articulation {self.name!r} has no link {name!r}")


@dataclass(frozen=True)
class BinSpec:
    """An open box on the table: inner size (x, y, height), wall thickness, centre on the table."""

    name: str
    center_xy: tuple[float, float]
    inner_size: Vec3 = (0.40, 0.24, 0.06)
    wall: float = 0.01

    @property
    def floor_z(self) -> float:
        return self.wall

    def boxes(self) -> tuple[BoxSpec, ...]:
        """Floor and four walls as world-frame boxes."""
        lx, ly, h = self.inner_size
        t = self.wall
        cx, cy = self.center_xy
        return (
            BoxSpec(f"{self.name}_floor", (lx + 2 * t, ly + 2 * t, t), (cx, cy, t / 2)),
            BoxSpec(f"{self.name}_wall_x0", (t, ly + 2 * t, h), (cx - lx / 2 - t / 2, cy, h / 2)),
            BoxSpec(f"{self.name}_wall_x1", (t, ly + 2 * t, h), (cx + lx / 2 + t / 2, cy, h / 2)),
            BoxSpec(f"{self.name}_wall_y0", (lx, t, h), (cx, cy - ly / 2 - t / 2, h / 2)),
            BoxSpec(f"{self.name}_wall_y1", (lx, t, h), (cx, cy + ly / 2 + t / 2, h / 2)),
        )

    def inner_bounds(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) xy corners of the bin's floor, shrunk by `margin`."""
        lx, ly, _ = self.inner_size
        c = np.asarray(self.center_xy)
        half = np.array([lx / 2 - margin, ly / 2 - margin])
        return c - half, c + half


FINGER_SIDES = {"left": 1.0, "right": -1.0}  # the direction (along the hand's y) each opens


@dataclass(frozen=True)
class HandSpec:
    """A floating Panda hand: x, y, z, yaw joints under position control and two prismatic fingers.

    Collision geometry is boxes only, in the TCP frame with yaw = 0 (z up, fingers close along y).
    Each finger opens from 0 to `finger_range` metres; the gap between the pads is twice that.
    """

    finger_range: float = 0.04
    pad_size: Vec3 = (0.018, 0.004, 0.03)  # the inner pads that decide the grasped state
    finger_size: Vec3 = (0.02, 0.012, 0.054)
    palm_size: Vec3 = (0.06, 0.20, 0.06)
    mass: float = 0.7
    finger_mass: float = 0.1
    friction: float = 1.5
    # torsional (spinning) friction of the fingers and pads, metres (torque per unit normal
    # force), read by MuJoCo and PyBullet; PhysX (SAPIEN) resists twist through its contact
    # patch. At 0.01 MuJoCo let a cube grasped across its edges turn out of the pads in lifts
    # with a turn (52 of 56 held, against 56 on the other engines; scripts/grasp_hold_probe.py)
    pad_torsion: float = 0.02
    # position-servo gains (N/m, N s/m, N m/rad, ...) and the fingers' force limit
    kp_xyz: float = 4000.0
    kv_xyz: float = 120.0
    kp_yaw: float = 100.0
    # about three times critical for the hand's ~0.003 kg m^2 about z (time constant ~0.03 s);
    # 8 was eight times critical (0.08 s): turns settled until the 0.3 s cap, 10-17% more physics
    # steps per primitive on every engine. At 2 the Door's pokes failed 2 of 20 on SAPIEN.
    kv_yaw: float = 3.0
    kp_finger: float = 800.0
    kv_finger: float = 20.0
    finger_force: float = 30.0
    home: tuple[float, float, float, float] = (0.0, 0.0, 0.55, 0.0)

    def drive(self, joint: str) -> tuple[float, float, float | None]:
        """(stiffness, damping, force limit or None) of a hand joint's position servo. Joints:
        'hand_x', 'hand_y', 'hand_z', 'hand_yaw', 'left_finger', 'right_finger'."""
        if joint.endswith("finger"):
            return self.kp_finger, self.kv_finger, self.finger_force
        if joint == "hand_yaw":
            return self.kp_yaw, self.kv_yaw, None
        return self.kp_xyz, self.kv_xyz, None

    @property
    def finger_bottom(self) -> float:
        """Distance from the TCP down to the fingertips' lowest point."""
        return self.pad_size[2] / 2 + 0.004

    def finger_box(self) -> BoxSpec:
        """The left finger (at +y) box in its own finger frame (pad face at y = 0)."""
        fx, fy, fz = self.finger_size
        t = self.pad_size[1]
        return BoxSpec("finger", (fx, fy, fz), (0.0, t + fy / 2, fz / 2 - self.finger_bottom))

    def pad_box(self) -> BoxSpec:
        """The left pad box in the finger frame: its inner face lies on y = 0."""
        px, py, pz = self.pad_size
        return BoxSpec("pad", (px, py, pz), (0.0, py / 2, 0.0))

    def finger_parts(self, side: str) -> tuple[BoxSpec, BoxSpec]:
        """The finger and pad boxes of the "left" finger (at +y) or of the "right" one, its mirror
        image across y = 0, each in its finger frame; the finger opens along +y or -y."""
        if side not in FINGER_SIDES:
            raise ValueError(f"side must be one of {tuple(FINGER_SIDES)}, got {side!r}")
        sign = FINGER_SIDES[side]
        return tuple(
            BoxSpec(b.name, b.size, (b.pos[0], sign * b.pos[1], b.pos[2]))
            for b in (self.finger_box(), self.pad_box())
        )

    def palm_box(self) -> BoxSpec:
        fz = self.finger_size[2]
        z = fz - self.finger_bottom + self.palm_size[2] / 2
        return BoxSpec("palm", self.palm_size, (0.0, 0.0, z))


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole depth camera. The image's vertical field of view is `fovy_deg`."""

    name: str
    position: Vec3
    look_at: Vec3
    up: Vec3 = (0.0, 0.0, 1.0)
    width: int = 128
    height: int = 128
    fovy_deg: float = 45.0
    near: float = 0.05
    far: float = 3.0


@dataclass(frozen=True)
class PhysicsSpec:
    """Engine-independent physics settings; every backend reads these, not its own defaults."""

    timestep: float = 0.004
    gravity: Vec3 = (0.0, 0.0, -9.81)
    table_friction: float = 0.8
    solver_iterations: int = 20
    contact_margin: float = 0.001
    # rolling resistance of free objects (metres: torque per unit normal force), so round
    # objects come to rest; MuJoCo and PyBullet apply it, PhysX (SAPIEN) has no rolling friction.
    # 0.001 left a mug on its side rocking at 2-3 cm/s for good on PyBullet (dropped where
    # DoubleBin's reset drops it, tests/test_object_physics.py)
    rolling_friction: float = 0.003


@dataclass(frozen=True)
class SceneSpec:
    """Everything a backend needs to build the world."""

    table_size: Vec3 = (1.2, 1.0, 0.05)  # its top surface is z = 0
    bins: tuple[BinSpec, ...] = (
        BinSpec("bin0", (0.0, -0.135)),
        BinSpec("bin1", (0.0, 0.135)),
    )
    objects: tuple[ObjectSpec, ...] = (ObjectSpec(),)
    hand: HandSpec = field(default_factory=HandSpec)
    cameras: tuple[CameraSpec, ...] = ()
    physics: PhysicsSpec = field(default_factory=PhysicsSpec)
    fixtures: tuple[BoxSpec, ...] = ()  # further static world-frame boxes (a door frame, ...)
    articulations: tuple[ArticulationSpec, ...] = ()

    def static_boxes(self) -> tuple[BoxSpec, ...]:
        """Table, bins and fixtures as world-frame boxes."""
        tx, ty, tz = self.table_size
        table = BoxSpec("table", (tx, ty, tz), (0.0, 0.0, -tz / 2))
        return (table,) + tuple(b for bn in self.bins for b in bn.boxes()) + self.fixtures

    @staticmethod
    def static_group(box_name: str) -> str:
        """The contact group of a static box: "table", a bin's name ("bin0" for "bin0_wall_x1",
        ...) or a fixture's name prefix."""
        return "table" if box_name == "table" else box_name.split("_")[0]

    def static_label(self, box_name: str) -> int:
        return SEG_TABLE if box_name == "table" else SEG_BIN

    def object_label(self, name: str) -> int:
        """Segmentation label of an object, an articulation or one of its links."""
        for k, o in enumerate(self.objects):
            if o.name == name:
                return SEG_OBJECT + k
        for j, a in enumerate(self.articulations):
            if a.name == name or any(link.name == name for link in a.links):
                return SEG_OBJECT + len(self.objects) + j
        have = [o.name for o in self.objects] + [a.name for a in self.articulations]
        raise KeyError(f"no object named {name!r} in the scene; have {have}")

    def articulation_of(self, link_name: str) -> ArticulationSpec | None:
        """The articulation that has a link named `link_name`, or None."""
        for a in self.articulations:
            if any(link.name == link_name for link in a.links):
                return a
        return None

    def camera(self, name: str) -> CameraSpec:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"no camera named {name!r}; have {[c.name for c in self.cameras]}")


def default_rig(width: int = 128, height: int = 128) -> tuple[CameraSpec, ...]:
    """The three-camera rig around the two bins (front, left, right), all looking at the bins."""
    target = (0.0, 0.0, 0.0)
    return (
        CameraSpec("front", (0.75, 0.0, 0.65), target, width=width, height=height, fovy_deg=42.0),
        CameraSpec("left", (-0.35, 0.75, 0.7), target, width=width, height=height, fovy_deg=42.0),
        CameraSpec("right", (-0.35, -0.75, 0.7), target, width=width, height=height, fovy_deg=42.0),
    )


VIEWER = "viewer"  # the name of the camera behind env.render()


def viewer_camera(size: int = 192) -> CameraSpec:
    """The camera behind `env.render()`: in front of and above the table, looking at the
    workspace, the same on every engine and never moved by camera randomisation (it is not part
    of the observation's rig)."""
    return CameraSpec(
        VIEWER, (0.95, 0.0, 0.85), (0.0, 0.0, 0.02), width=size, height=size, fovy_deg=45.0
    )


# ---------------------------------------------------------------------------------------------
# Small rotation helpers (wxyz quaternions) shared by the core and the backends.


def quat_to_matrix(q: Quat | np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(m: np.ndarray) -> Quat:
    """Unit quaternion (w, x, y, z) with w >= 0 from a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(m, dtype=float)).as_quat()
    q = np.array([w, x, y, z])
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)  # type: ignore[return-value]


def yaw_quat(yaw: float) -> Quat:
    """Quaternion (w, x, y, z) of a rotation by `yaw` radians about world z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def quat_mul(a: Quat | np.ndarray, b: Quat | np.ndarray) -> Quat:
    """Hamilton product a * b of (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    )


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
