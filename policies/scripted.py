"""A hand-written DoubleBin oracle that acts only through the primitive interface.

It reads privileged state (object pose, goal, hand pose) to choose its actions, but executes them
exactly as an agent would: a primitive, a point index of the observation and five parameters.
Plan: grasp the top of the object with the fingers across its narrower horizontal side; move_to
the goal with the yaw difference; open; then, if the object is still off, a small poke when only
the position is off, or grasp and place again.
"""

from __future__ import annotations

import math

import numpy as np

from sgmp_bench.primitives import PRIMITIVE_NAMES, MotionConfig
from sgmp_bench.registration import kabsch
from sgmp_bench.spec import matrix_to_quat, quat_to_matrix, wrap_angle
from sgmp_bench.tasks.base import Pose, object_pose

POKE, GRASP, MOVE_TO, OPEN = (
    PRIMITIVE_NAMES.index(n) for n in ("poke", "grasp", "move_to", "open_gripper")
)


def _yaw_params(theta: float) -> tuple[float, float]:
    """(tx, ty) with atan2(tx, ty) = theta."""
    return math.sin(theta), math.cos(theta)


def relative_yaw(r_from: np.ndarray, r_to: np.ndarray) -> float:
    """Rotation about world z taking orientation r_from to r_to (exact when the same face is up)."""
    r = r_to @ r_from.T
    return math.atan2(r[1, 0], r[0, 0])


# The other tasks' oracles, by task id (lazy "module:Class", like the registry).
TASK_ORACLES = {
    "LiftCube-v0": "policies.oracles:LiftCubeOracle",
    "StackCube-v0": "policies.oracles:StackCubeOracle",
    "PegInsertion-v0": "policies.oracles:PegInsertionOracle",
    "PickPlace-v0": "policies.oracles:PickPlaceOracle",
    "Door-v0": "policies.oracles:DoorOracle",
}


class ScriptedPolicy:
    """The scripted solution of whichever task the env runs (DoubleBin here, the rest in
    `policies.oracles`)."""

    name = "scripted"

    def __init__(self, seed: int = 0, place_clearance: float = 0.004, poke_max_error: float = 0.03):
        self.place_clearance = place_clearance
        self.poke_max_error = poke_max_error
        self.motion = MotionConfig()
        self._last = None
        self._oracles: dict[str, object] = {}

    def reset(self, seed: int | None = None) -> None:
        self._last = None
        for o in self._oracles.values():
            o.reset()

    def _oracle(self, task_id: str):
        if task_id not in self._oracles:
            import importlib

            if task_id not in TASK_ORACLES:
                raise KeyError(f"no scripted solution for task {task_id!r}")
            module, _, cls = TASK_ORACLES[task_id].partition(":")
            self._oracles[task_id] = getattr(importlib.import_module(module), cls)()
        return self._oracles[task_id]

    def act(self, obs, env):
        env = env.unwrapped
        if env.task.id != "DoubleBin-v0":
            return self._oracle(env.task.id).act(obs, env)
        pose = object_pose(env.backend, env.object.name)
        mask = obs["mask"] > 0.5
        goal = self._goal(obs, env, pose, mask)
        pts = obs["points"]
        if env.grasped:
            placed = self._last == MOVE_TO
            action = self._open() if placed else self._place(env, pose, goal, pts, mask)
        else:
            action = self._correct_or_grasp(env, pose, goal, pts, mask)
        self._last = action["primitive"]
        return action

    def _goal(self, obs, env, pose, mask) -> Pose:
        """The goal pose: the task's (privileged) here; read from the goal flow in
        FlowScriptedPolicy."""
        return env.task.goal

    # ---- the actions -------------------------------------------------------------------------
    def _open(self):
        return {"primitive": OPEN, "point": 0, "params": np.zeros(5, np.float32)}

    def _grasp(self, env, pose, pts, mask):
        obj_idx = np.flatnonzero(mask)
        top = pts[obj_idx, 2].max()
        target = np.r_[pose.pos[:2], top]
        i = obj_idx[np.argmin(np.linalg.norm(pts[obj_idx] - target, axis=1))]
        r = quat_to_matrix(pose.quat)
        size = np.asarray(env.object.boxes[0].size) if env.object.boxes else np.ones(3)
        up = int(np.argmax(np.abs(r[2])))  # the body axis closest to world z
        horiz = [a for a in range(3) if a != up]
        # close the fingers along the narrower horizontal body axis; between equal sides, the
        # one that keeps the fingers further from the bin walls
        narrow = min(size[a] for a in horiz)
        cands = [a for a in horiz if size[a] <= narrow + 1e-6]
        close_axis = max(cands, key=lambda a: self._wall_clearance(env, pose.pos, r[:, a]))
        c = r[:, close_axis]
        # hand y (closing direction) at yaw theta is (-sin theta, cos theta)
        theta = math.atan2(-c[0], c[1])
        tx, ty = _yaw_params(theta)
        return {
            "primitive": GRASP,
            "point": int(i),
            "params": np.array([tx, ty, 0, 0, 0], np.float32),
        }

    @staticmethod
    def _wall_clearance(env, centre, axis) -> float:
        """Smallest distance from the open fingers' outer faces to a bin wall (xy)."""
        h = env.scene.hand
        reach = h.finger_range + h.pad_size[1] + h.finger_size[1]
        best = np.inf
        for b in env.scene.bins:
            lo, hi = b.inner_bounds()
            for sgn in (-1.0, 1.0):
                tip = centre[:2] + sgn * reach * axis[:2]
                if np.all(tip >= lo - 0.05) and np.all(tip <= hi + 0.05):
                    best = min(best, np.min(np.r_[tip - lo, hi - tip]))
        return float(best)

    def _place(self, env, pose, goal, pts, mask):
        tcp, _ = env.backend.hand_state()
        d_yaw = relative_yaw(quat_to_matrix(pose.quat), quat_to_matrix(goal.quat))
        rel = pose.pos - tcp[:3]
        c, s = math.cos(d_yaw), math.sin(d_yaw)
        rel_rot = np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], rel[2]])
        target = goal.pos + np.array([0.0, 0.0, self.place_clearance]) - rel_rot
        bg = np.flatnonzero(~mask)
        i = bg[np.argmin(np.linalg.norm(pts[bg] - target, axis=1))]
        d4 = env.object.max_dimension
        offset = np.clip((target - pts[i]) / d4, -1.0, 1.0)
        tx, ty = _yaw_params(wrap_angle(tcp[3] + d_yaw))
        return {
            "primitive": MOVE_TO,
            "point": int(i),
            "params": np.r_[offset, tx, ty].astype(np.float32),
        }

    def _correct_or_grasp(self, env, pose, goal, pts, mask):
        err = goal.pos[:2] - pose.pos[:2]
        d_yaw = relative_yaw(quat_to_matrix(pose.quat), quat_to_matrix(goal.quat))
        dist = float(np.linalg.norm(err))
        if 0.0 < dist < self.poke_max_error and abs(d_yaw) < math.radians(8):
            return self._poke(pose, err, pts, mask)
        return self._grasp(env, pose, pts, mask)

    def _poke(self, pose, err, pts, mask):
        """Push the object along `err` from its far side at mid height."""
        d = np.r_[err / np.linalg.norm(err), 0.0]
        obj_idx = np.flatnonzero(mask)
        rel = pts[obj_idx] - pose.pos
        # the point furthest against the push direction, near the centre's height
        score = -(rel @ d) - 2.0 * np.abs(rel[:, 2])
        i = obj_idx[np.argmax(score)]
        # the fingertip starts at the contact point: push the full error
        delta = d * (np.linalg.norm(err)) / self.motion.poke_delta_scale
        theta = math.atan2(d[0], d[1]) + math.pi / 2  # fingers' narrow side leads
        tx, ty = _yaw_params(theta)
        return {
            "primitive": POKE,
            "point": int(i),
            "params": np.r_[delta, tx, ty].astype(np.float32),
        }


class FlowScriptedPolicy(ScriptedPolicy):
    """The DoubleBin oracle, but it takes the goal from the observation's goal flow (the rigid
    transform that best explains it, applied to the object's pose) instead of the task's goal.
    With ground-truth flow it behaves as ScriptedPolicy; with `goal_flow: registration` it shows
    what registration errors cost."""

    name = "scripted_flow"

    def _goal(self, obs, env, pose, mask) -> Pose:
        pts = obs["points"][mask].astype(np.float64)
        flow = obs["goal_flow"][mask].astype(np.float64)
        if len(pts) < 3 or not np.any(flow):
            return pose
        t = kabsch(pts, pts + flow)
        return Pose(
            t[:3, :3] @ pose.pos + t[:3, 3],
            np.asarray(matrix_to_quat(t[:3, :3] @ quat_to_matrix(pose.quat))),
        )
