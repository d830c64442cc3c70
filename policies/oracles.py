"""Scripted solutions of LiftCube, StackCube, PegInsertion, PickPlace and Door.

Like the DoubleBin oracle (`policies.scripted`), they read privileged state (object poses, the
hand's state, the task's configuration) to choose actions, but act only through the primitive
interface: a primitive index, a point of the observation with the grounding that primitive needs
(object points for poke and grasp, background points for move_to) and five parameters.
"""

from __future__ import annotations

import math

import numpy as np

from policies.scripted import ScriptedPolicy, _yaw_params
from sgmp_bench.primitives import PRIMITIVE_NAMES, MotionConfig
from sgmp_bench.spec import quat_to_matrix, wrap_angle
from sgmp_bench.tasks.base import object_pose

POKE, GRASP, MOVE_TO, MOVE_DELTA, OPEN = (
    PRIMITIVE_NAMES.index(n) for n in ("poke", "grasp", "move_to", "move_delta", "open_gripper")
)
MOTION = MotionConfig()


def _action(primitive: int, point: int, params) -> dict:
    p = np.zeros(5, np.float32)
    p[: len(params)] = params
    return {"primitive": int(primitive), "point": int(point), "params": p}


def grasp_action(env, pts, mask, target: np.ndarray, close_dir: np.ndarray) -> dict:
    """Grasp at the observed object point nearest `target` (world), the fingers closing along the
    horizontal direction `close_dir` (with yaw theta the hand's closing axis is (-sin, cos))."""
    obj = np.flatnonzero(mask)
    i = obj[np.argmin(np.linalg.norm(pts[obj] - target, axis=1))]
    theta = math.atan2(-close_dir[0], close_dir[1])
    return _action(GRASP, i, _yaw_params(theta))


def move_to_action(env, pts, mask, target_tcp: np.ndarray, theta: float) -> dict:
    """move_to with the TCP ending at `target_tcp` and the hand at yaw `theta`: grounded on the
    background point from which the target is reachable (|offset| <= d4 per axis) with the
    smallest offset, or, when none reaches, the one with the smallest clipped error."""
    bg = np.flatnonzero(~mask)
    d4 = env.object.max_dimension
    off = (np.asarray(target_tcp, float) - pts[bg]) / d4
    worst = np.max(np.abs(off), axis=1)
    if np.any(worst <= 1.0):
        j = int(np.argmin(worst))
    else:
        err = np.linalg.norm(off - np.clip(off, -1.0, 1.0), axis=1)
        j = int(np.argmin(err))
    return _action(MOVE_TO, bg[j], np.r_[np.clip(off[j], -1.0, 1.0), _yaw_params(theta)])


def move_delta_action(delta: np.ndarray, d_yaw: float = 0.0) -> dict:
    """Translate the TCP by `delta` metres, turn by d_yaw. A delta beyond move_delta_scale on
    some axis is shortened along its own direction (not clipped per axis)."""
    p = np.asarray(delta, float) / MOTION.move_delta_scale
    p = p / max(1.0, float(np.max(np.abs(p))))
    return _action(MOVE_DELTA, 0, np.r_[p, _yaw_params(d_yaw)])


def open_action() -> dict:
    return _action(OPEN, 0, ())


def tcp_offset(env) -> np.ndarray:
    """Object centre minus TCP while holding (world frame, metres)."""
    tcp, _ = env.backend.hand_state()
    return object_pose(env.backend, env.object.name).pos - np.asarray(tcp[:3])


class LiftCubeOracle:
    """Grasp the cube from the top, across a pair of faces, then move_delta straight up."""

    def __init__(self):
        self._db = ScriptedPolicy()

    def reset(self) -> None:
        pass

    def act(self, obs, env) -> dict:
        env = env.unwrapped
        mask = obs["mask"] > 0.5
        if not env.grasped:
            pose = object_pose(env.backend, env.object.name)
            return self._db._grasp(env, pose, obs["points"], mask)
        z = object_pose(env.backend, env.object.name).pos[2]
        rise = env.task.cfg.goal_height - z + 0.03
        return move_delta_action(np.array([0.0, 0.0, min(rise, MOTION.move_delta_scale)]))


def hand_yaw(env) -> float:
    """The hand's commanded yaw (privileged: the executor's servo target). The measured yaw lags
    it by several degrees at the end of a turn, and move_delta turns relative to the command."""
    target = getattr(env.executor, "_target", None)
    if target is not None:
        return float(target[3])
    tcp, _ = env.backend.hand_state()
    return float(tcp[3])


def _target_tcp(env, centre: np.ndarray) -> tuple[np.ndarray, float]:
    """TCP position and yaw that put the held object's centre at `centre` (same yaw as now)."""
    return np.asarray(centre, float) - tcp_offset(env), hand_yaw(env)


def move_to_reaches(env, pts, mask, target_tcp: np.ndarray, tol: float = 1e-3) -> bool:
    """Whether some background point has `target_tcp` within d4 on every axis."""
    bg = np.flatnonzero(~mask)
    off = np.abs(np.asarray(target_tcp, float) - pts[bg])
    return bool(np.any(np.all(off <= env.object.max_dimension - tol, axis=1)))


def _travel_along_closing(env, centre: np.ndarray, yaw: float, d: np.ndarray) -> np.ndarray:
    """For candidate turns `d` (K,): the component (metres) along the hand's closing axis of the
    horizontal travel that would bring the held object to `centre` after turning by d (the
    object's offset from the TCP turns with the hand)."""
    tcp, _ = env.backend.hand_state()
    rel = tcp_offset(env)
    c, s = np.cos(d), np.sin(d)
    rel_d = np.stack([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]], axis=1)
    v = np.asarray(centre[:2], float) - rel_d - np.asarray(tcp[:2])
    axis = np.stack([-np.sin(yaw + d), np.cos(yaw + d)], axis=1)
    return np.abs(np.sum(v * axis, axis=1))


def _aligning_turn(env, centre: np.ndarray, yaw: float) -> tuple[float, float]:
    """The yaw change in [-90, 90] degrees (1-degree grid, the smallest among near-equals)
    after which the travel to `centre` runs across the hand's closing axis, and the travel's
    remaining component along that axis (metres)."""
    d = np.radians(np.arange(-90, 91))
    along = _travel_along_closing(env, centre, yaw, d) + 1e-4 * np.abs(d)
    k = int(np.argmin(along))
    return float(d[k]), float(along[k] - 1e-4 * abs(d[k]))


def carry_action(
    env,
    pts,
    mask,
    centre: np.ndarray,
    approach: float,
    done_xy: float = 0.01,
    down_xy: float | None = None,
    max_along: float = 0.003,
) -> dict | None:
    """The next move that brings the held object's centre to `centre`, ending straight down
    from a hover pose `approach` above the target. Returns None when the object is there
    (within `done_xy` horizontally, 6 mm vertically); it goes down from the hover pose once
    within `down_xy` (default `done_xy`) of the target.

    The fingers hold an object by friction across the closing axis only: along it a held
    object can slide between the fingers when the hand accelerates (PyBullet: the two finger
    motors push with equal saturated forces, so nothing centres it). So before a horizontal
    travel whose component along the closing axis exceeds `max_along` the hand first turns
    (move_delta, yaw only) so that the travel runs across that axis, then travels to the hover
    pose (move_to when a background point reaches it, else move_delta), then goes straight
    down; the object's offset in the hand is measured anew before every move."""
    target, yaw = _target_tcp(env, centre)
    tcp, _ = env.backend.hand_state()
    err = target - np.asarray(tcp[:3])
    exy = float(np.linalg.norm(err[:2]))
    if exy < done_xy and abs(err[2]) < 0.006:
        return None
    if exy < (done_xy if down_xy is None else down_xy) and err[2] <= 0.0:  # straight down
        return move_delta_action(np.r_[0.0, 0.0, err[2]])
    along = float(_travel_along_closing(env, centre, yaw, np.zeros(1))[0])
    if along > max_along:
        d, after = _aligning_turn(env, centre, yaw)
        if abs(d) > math.radians(3) and after < along / 2:
            return move_delta_action(np.zeros(3), d)
    hover = target + [0.0, 0.0, approach]
    if move_to_reaches(env, pts, mask, hover):
        return move_to_action(env, pts, mask, hover, wrap_angle(yaw))
    return move_delta_action(hover - np.asarray(tcp[:3]))


def cube_grasp(env, pts, mask, avoid: np.ndarray | None = None) -> dict:
    """Grasp a box-shaped object at the top of its centre, closing along the horizontal body
    axis that is narrowest or, between equal ones, most perpendicular to the direction towards
    `avoid` (a world xy the fingers should stay away from)."""
    pose = object_pose(env.backend, env.object.name)
    r = quat_to_matrix(pose.quat)
    size = np.asarray(env.object.boxes[0].size)
    up = int(np.argmax(np.abs(r[2])))
    horiz = [a for a in range(3) if a != up]
    narrow = min(size[a] for a in horiz)
    cands = [a for a in horiz if size[a] <= narrow + 1e-6]
    if avoid is not None and len(cands) > 1:
        d = np.asarray(avoid, float)[:2] - pose.pos[:2]
        d /= max(np.linalg.norm(d), 1e-9)
        cands.sort(key=lambda a: abs(float(r[:2, a] @ d)))
    obj = np.flatnonzero(mask)
    top = np.r_[pose.pos[:2], pts[obj, 2].max()]
    return grasp_action(env, pts, mask, top, r[:, cands[0]])


class StackCubeOracle:
    """Grasp the red cube (fingers away from the green one), move_to centred above the green
    cube, open."""

    clearance = 0.004  # release the red cube this far above its resting height

    def __init__(self):
        self._last: int | None = None

    def reset(self) -> None:
        self._last = None

    def act(self, obs, env) -> dict:
        env = env.unwrapped
        mask = obs["mask"] > 0.5
        pts = obs["points"]
        if env.grasped:
            goal = env.task.goal_pose(env.backend)
            centre = goal.pos + [0.0, 0.0, self.clearance]
            a = carry_action(env, pts, mask, centre, 0.015, done_xy=0.015, down_xy=0.008)
            a = a or open_action()
        else:
            green = object_pose(env.backend, env.task.base.name)
            a = cube_grasp(env, pts, mask, avoid=green.pos)
        self._last = a["primitive"]
        return a


class PegInsertionOracle:
    """Grasp the peg from above near its tail (fingers across it), move_to with its head just in
    front of the hole and on the hole's axis (the hand turned so that the peg is parallel to
    it), then move_delta along the axis into the hole."""

    grasp_back = 0.015  # grasp this far behind the peg's centre, towards its tail
    pre_gap = 0.01  # the head stops this far in front of the entrance
    overshoot = 0.015  # push the head this far beyond the success depth

    def reset(self) -> None:
        pass

    def act(self, obs, env) -> dict:
        env = env.unwrapped
        task = env.task
        mask = obs["mask"] > 0.5
        pts = obs["points"]
        pose = object_pose(env.backend, env.object.name)
        r = quat_to_matrix(pose.quat)
        if not env.grasped:
            top = pose.apply(np.array([[-self.grasp_back, 0.0, task.cfg.peg_side / 2]]))[0]
            return grasp_action(env, pts, mask, top, r[:, 1])
        tcp, _ = env.backend.hand_state()
        head = task.head(pose)
        depth = task.depth(pose)
        yaw_err = math.atan2(r[1, 0], r[0, 0])
        if task.axis_offset(head) > 0.004 or abs(yaw_err) > math.radians(3):
            if depth > -self.pre_gap / 2:  # at or in the hole but off its axis: back out first
                return move_delta_action(-(depth + self.pre_gap) * task.axis)
            d_yaw = -yaw_err  # turn the peg's axis onto +x
            rel = head - np.asarray(tcp[:3])
            c, s = math.cos(d_yaw), math.sin(d_yaw)
            rel_rot = np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], rel[2]])
            target = task.entrance - self.pre_gap * task.axis - rel_rot
            return move_to_action(env, pts, mask, target, wrap_angle(float(tcp[3]) + d_yaw))
        goal_head = task.entrance + (task.cfg.insert_depth + self.overshoot) * task.axis
        return move_delta_action(goal_head - head)


class PickPlaceOracle:
    """Grasp the object from the top (the DoubleBin oracle's grasp: across its narrower side, the
    fingers away from the bin walls), carry it until its bottom is `release_gap` above the rim
    at its container's centre, open."""

    release_gap = 0.01

    def __init__(self):
        self._db = ScriptedPolicy()

    def reset(self) -> None:
        pass

    def act(self, obs, env) -> dict:
        env = env.unwrapped
        task = env.task
        mask = obs["mask"] > 0.5
        pts = obs["points"]
        pose = object_pose(env.backend, env.object.name)
        if not env.grasped:
            return self._db._grasp(env, pose, pts, mask)
        c = task.container
        z = c.inner_size[2] + self.release_gap + task.lowest_offset(pose)
        centre = np.array([*c.center_xy, z])
        return carry_action(env, pts, mask, centre, approach=0.0, done_xy=0.015) or open_action()


class DoorOracle:
    """Poke the door's face near its free edge, away from the cameras: among the observed door
    points whose normal faces the cameras (+x), the one nearest a spot low on the panel close to
    the free edge, pushed 10 cm towards -x with the hand turned so its long palm lies along x and
    passes over the low door; it pokes again if the door did not open."""

    def __init__(self, push: float = 1.0, spot_offset: tuple[float, float] = (0.16, 0.055)):
        self.push = push  # units of MotionConfig.poke_delta_scale (0.1 m)
        self.spot_offset = spot_offset  # (along the panel from the hinge, height) in metres

    def reset(self) -> None:
        pass

    def act(self, obs, env):
        env = env.unwrapped
        pts, normals = obs["points"], obs["normals"]
        on_door = obs["mask"] > 0.5
        face = on_door & (normals[:, 0] > 0.7)
        if not face.any():
            face = on_door
        hinge_x, hinge_y = env.task.cfg.hinge_xy
        along, height = self.spot_offset
        spot = np.array([hinge_x, hinge_y + along, height])
        idx = np.flatnonzero(face)
        i = idx[np.argmin(np.linalg.norm(pts[idx] - spot, axis=1))]
        # yaw pi/2: atan2(tx, ty) with (tx, ty) = (1, 0)
        params = np.array([-self.push, 0.0, 0.0, 1.0, 0.0], np.float32)
        return {"primitive": POKE, "point": int(i), "params": params}
