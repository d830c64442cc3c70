"""The scripted solutions of the six tasks, each registered with its task
(`sgmp_bench.registry`, `oracle=`) and run by the `scripted` policy (`policies.scripted`).

An oracle reads privileged state -- a `PrivilegedView` of the episode, the goal, the true object
poses and the hand's commanded and measured poses, never the env or the engine -- to choose its
actions, but acts only through the primitive interface: a primitive index, a point of the
observation with the grounding that primitive needs (object points for poke and grasp,
background points for move_to) and five parameters. The grasp and place planners they share
are in `policies.planning`.
"""

from __future__ import annotations

import math

import numpy as np

from policies.planning import (
    GRASP,
    MOTION,
    MOVE_TO,
    POKE,
    carry_action,
    grasp_at,
    grasp_of,
    move_delta_action,
    move_to_action,
    open_action,
    place_action,
    relative_yaw,
    rotate_xy,
    top_grasp,
    yaw_params,
)
from sgmp_bench.spec import quat_to_matrix, wrap_angle
from sgmp_bench.tasks.base import PrivilegedView


def _same_pose(a, b, dist: float = 0.005, angle: float = math.radians(5)) -> bool:
    """Whether two poses agree to `dist` metres and `angle` radians."""
    dq = min(1.0, abs(float(np.dot(a.quat, b.quat))))
    return bool(np.linalg.norm(a.pos - b.pos) < dist and 2 * math.acos(dq) < angle)


class DoubleBinOracle:
    """Grasp the top of the object with the fingers across its narrower horizontal side (away
    from the bin walls); move_to the goal with the yaw difference; open; then, if the object is
    still off, a small poke when only the position is off, or grasp and place again."""

    def __init__(self, place_clearance: float = 0.004, poke_max_error: float = 0.03):
        self.place_clearance = place_clearance
        self.poke_max_error = poke_max_error
        self._last: int | None = None
        # grasps that missed from the object's present pose (a deterministic plan would repeat
        # them: a bowl's or a wall-side cube's one grasp, ten times): (pose, [(point, dir)]),
        # and the last grasp with the pose it was planned from
        self._missed: tuple[object, list] | None = None
        self._tried: tuple | None = None

    def reset(self) -> None:
        self._last = None
        self._missed = None
        self._tried = None

    def _avoid(self, pose) -> tuple:
        """The grasps that missed from (about) this pose (5 mm, 5 degrees): the last action if
        it was a grasp planned from here, and the misses before it while the object stayed."""
        if self._missed is not None and not _same_pose(self._missed[0], pose):
            self._missed = None
        if self._last == GRASP and self._tried is not None and _same_pose(self._tried[0], pose):
            if self._missed is None:
                self._missed = (pose, [])
            self._missed[1].append(self._tried[1])
        return tuple(self._missed[1]) if self._missed is not None else ()

    def act(self, obs, view: PrivilegedView) -> dict:
        mask = obs["mask"] > 0.5
        pts = obs["points"]
        pose, goal = view.object_pose, view.goal
        if view.grasped:
            if self._last == MOVE_TO:
                a = open_action()
            else:
                d_yaw = relative_yaw(quat_to_matrix(pose.quat), quat_to_matrix(goal.quat))
                centre = goal.pos + np.array([0.0, 0.0, self.place_clearance])
                a = place_action(view, pts, mask, centre, d_yaw)
        else:
            err = goal.pos[:2] - pose.pos[:2]
            d_yaw = relative_yaw(quat_to_matrix(pose.quat), quat_to_matrix(goal.quat))
            dist = float(np.linalg.norm(err))
            if 0.0 < dist < self.poke_max_error and abs(d_yaw) < math.radians(8):
                a = self._poke(pose, err, pts, mask)
            else:
                a = top_grasp(view, pts, mask, self._avoid(pose))
        self._tried = (pose, grasp_of(a, pts)) if a["primitive"] == GRASP else None
        self._last = a["primitive"]
        return a

    @staticmethod
    def _poke(pose, err, pts, mask) -> dict:
        """Push the object along `err` from its far side at mid height."""
        d = np.r_[err / np.linalg.norm(err), 0.0]
        obj_idx = np.flatnonzero(mask)
        rel = pts[obj_idx] - pose.pos
        # the point furthest against the push direction, near the centre's height
        score = -(rel @ d) - 2.0 * np.abs(rel[:, 2])
        i = obj_idx[np.argmax(score)]
        # the fingertip starts at the contact point: push the full error
        delta = d * np.linalg.norm(err) / MOTION.poke_delta_scale
        theta = math.atan2(d[0], d[1]) + math.pi / 2  # fingers' narrow side leads
        return {
            "primitive": POKE,
            "point": int(i),
            "params": np.r_[delta, yaw_params(theta)].astype(np.float32),
        }


class LiftCubeOracle:
    """Grasp the cube from the top, across a pair of faces, then move_delta straight up."""

    def reset(self) -> None:
        pass

    def act(self, obs, view: PrivilegedView) -> dict:
        mask = obs["mask"] > 0.5
        if not view.grasped:
            return top_grasp(view, obs["points"], mask)
        rise = view.task.cfg.goal_height - view.object_pose.pos[2] + 0.03
        return move_delta_action(np.array([0.0, 0.0, min(rise, MOTION.move_delta_scale)]))


class StackCubeOracle:
    """Grasp the red cube (fingers away from the green one), move_to centred above the green
    cube, open."""

    clearance = 0.004  # release the red cube this far above its resting height

    def reset(self) -> None:
        pass

    def act(self, obs, view: PrivilegedView) -> dict:
        mask = obs["mask"] > 0.5
        pts = obs["points"]
        if view.grasped:
            centre = view.goal.pos + [0.0, 0.0, self.clearance]
            a = carry_action(view, pts, mask, centre, 0.015, done_xy=0.015, down_xy=0.008)
            return a or open_action()
        return top_grasp(view, pts, mask)


class PegInsertionOracle:
    """Grasp the peg from above near its tail (fingers across it), move_to with its head just in
    front of the hole and on the hole's axis (the hand turned so that the peg is parallel to
    it), then move_delta along the axis into the hole."""

    grasp_back = 0.015  # grasp this far behind the peg's centre, towards its tail
    pre_gap = 0.01  # the head stops this far in front of the entrance
    overshoot = 0.015  # push the head this far beyond the success depth

    def reset(self) -> None:
        pass

    def act(self, obs, view: PrivilegedView) -> dict:
        task = view.task
        mask = obs["mask"] > 0.5
        pts = obs["points"]
        pose = view.object_pose
        r = quat_to_matrix(pose.quat)
        if not view.grasped:
            top = pose.apply(np.array([[-self.grasp_back, 0.0, task.cfg.peg_side / 2]]))[0]
            return grasp_at(pts, mask, top, r[:, 1])
        tcp = view.hand_measured
        head = task.head(pose)
        depth = task.depth(pose)
        yaw_err = math.atan2(r[1, 0], r[0, 0])
        if task.axis_offset(head) > 0.004 or abs(yaw_err) > math.radians(3):
            if depth > -self.pre_gap / 2:  # at or in the hole but off its axis: back out first
                return move_delta_action(-(depth + self.pre_gap) * task.axis)
            d_yaw = -yaw_err  # turn the peg's axis onto +x
            rel_rot = rotate_xy(head - np.asarray(tcp[:3]), d_yaw)
            target = task.entrance - self.pre_gap * task.axis - rel_rot
            return move_to_action(view, pts, mask, target, wrap_angle(float(tcp[3]) + d_yaw))
        goal_head = task.entrance + (task.cfg.insert_depth + self.overshoot) * task.axis
        return move_delta_action(goal_head - head)


class PickPlaceOracle:
    """Grasp the object from the top (across its narrower side, the fingers away from the bin
    walls), carry it until its bottom is `release_gap` above the rim at its container's centre,
    open."""

    release_gap = 0.01

    def reset(self) -> None:
        pass

    def act(self, obs, view: PrivilegedView) -> dict:
        task = view.task
        mask = obs["mask"] > 0.5
        pts = obs["points"]
        pose = view.object_pose
        if not view.grasped:
            return top_grasp(view, pts, mask)
        c = task.container(view.episode)
        z = c.inner_size[2] + self.release_gap + task.lowest_offset(view.object, pose)
        centre = np.array([*c.center_xy, z])
        return carry_action(view, pts, mask, centre, approach=0.0, done_xy=0.015) or open_action()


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

    def act(self, obs, view: PrivilegedView) -> dict:
        pts, normals = obs["points"], obs["normals"]
        on_door = obs["mask"] > 0.5
        # the face itself: a point of the top edge or the handle (normal 40-45 deg up, SAPIEN
        # seed 5) puts the poke's pre-contact point above it, the approach lands on the door's
        # top and the hand stays caught there, every later poke invalid while "grasped"
        face = on_door & (normals[:, 0] > 0.95)
        if not face.any():
            face = on_door
        hinge_x, hinge_y = view.task.cfg.hinge_xy
        along, height = self.spot_offset
        spot = np.array([hinge_x, hinge_y + along, height])
        idx = np.flatnonzero(face)
        i = idx[np.argmin(np.linalg.norm(pts[idx] - spot, axis=1))]
        # yaw pi/2: atan2(tx, ty) with (tx, ty) = (1, 0)
        params = np.array([-self.push, 0.0, 0.0, 1.0, 0.0], np.float32)
        return {"primitive": POKE, "point": int(i), "params": params}
