"""The five spatially-grounded motion primitives, executed once for every backend.

As the paper's Appendix A specifies them (d1 = 0.04 m, d2 = 0.10 m, d3 = 0.15 m, d4 = the object's
largest dimension; every yaw is theta = atan2(theta_x, theta_y) about world z):

  poke (object point; x, y, z, tx, ty): go to loc + d1 * surface normal, turn to theta, move to loc,
      move by (x, y, z) * poke_delta_scale; return to the reset (home) pose.
  grasp (object point; tx, ty): open, go d2 above loc with theta, descend, close, lift by d3.
  move_to (background point; x, y, z, tx, ty): go to loc + d4 * (x, y, z) with theta (travelling
      at the higher of the start and goal heights, then straight down or up).
  move_delta (x, y, z, tx, ty): translate by (x, y, z) * move_delta_scale, rotate by theta.
  open_gripper: open fully.

poke and grasp are valid only while nothing is grasped; the other three only while grasped.
Whenever a primitive ends with nothing grasped the hand opens and returns home, which is outside
every camera's view, so the next observation sees the scene unoccluded. The grasped state a
primitive reports is estimated when it has ended, after that return (an object that hangs on the
open hand and came home with it is grasped by the height rule of `sgmp_bench.grasp`).

Choices the paper leaves open, made here and kept in `MotionConfig`: the hand moves by linearly
interpolated servo targets (speed limits below); approaches come from above at `approach_z`; the
grasp's TCP goes `grasp_depth` below the chosen point; no TCP target goes below `min_tcp_z` over
the floor.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from sgmp_bench.backend import Backend
from sgmp_bench.grasp import is_grasped
from sgmp_bench.spec import ObjectSpec, SceneSpec, wrap_angle

Grounding = Literal["object", "background", "none"]
PARAM_DIM = 5  # every action carries five parameters; a primitive reads the first `param_dim`


@dataclass(frozen=True)
class Primitive:
    name: str
    grounding: Grounding
    param_dim: int
    requires_grasp: bool
    yaw_at: int | None  # index of theta_x in the parameters (theta_y follows); None: no yaw


PRIMITIVES: tuple[Primitive, ...] = (
    Primitive("poke", "object", 5, False, 3),
    Primitive("grasp", "object", 2, False, 0),
    Primitive("move_to", "background", 5, True, 3),
    Primitive("move_delta", "none", 5, True, 3),
    Primitive("open_gripper", "none", 0, True, None),
)
PRIMITIVE_NAMES = tuple(p.name for p in PRIMITIVES)
K = len(PRIMITIVES)


def valid_primitives(grasped: bool) -> np.ndarray:
    """Boolean mask (K,) of the primitives allowed in this grasped state."""
    return np.array([p.requires_grasp == grasped for p in PRIMITIVES])


def yaw_from_params(tx: float, ty: float) -> float:
    """theta = atan2(theta_x, theta_y), the paper's parametrisation of the gripper's yaw."""
    return math.atan2(tx, ty)


@dataclass(frozen=True)
class MotionConfig:
    """Primitive distances (paper) and the motion choices made here."""

    poke_pre: float = 0.04  # d1
    grasp_pre: float = 0.10  # d2
    lift: float = 0.15  # d3
    poke_delta_scale: float = 0.10  # metres per unit of (x, y, z)
    move_delta_scale: float = 0.10
    grasp_depth: float = 0.025
    approach_z: float = 0.16  # travel height above the table for approaches and retreats
    release_retreat: float = 0.05
    min_tcp_clearance: float = 0.003  # fingertips stay this far above the bin floor
    speed: float = 0.8  # m/s of the interpolated target near objects
    travel_speed: float = 1.6  # m/s to and from the home pose, above everything
    yaw_speed: float = 4.0  # rad/s
    # durations in seconds of simulated time, turned into steps of the backend's timestep
    control_period: float = 0.01  # between servo-target updates
    settle_time: float = 0.05  # at least this after a move that ends near an object
    # ... and then until the hand is still (speeds measured over one control period), at most
    # settle_max_time in all: a fixed wait left MuJoCo and SAPIEN still turning at ~1.9 rad/s
    settle_speed: float = 0.01  # m/s
    settle_yaw_speed: float = 0.05  # rad/s
    settle_max_time: float = 0.3
    # guarded approaches (grasp descent, poke): a segment heading into the table (its direction
    # at least 30 deg below horizontal) stops where the hand, touching the object, falls behind
    # its moving target by guard_lag more than when the touch began (it is blocked: pressing on
    # would push the object into the table). Sideways pushes are not guarded: an object that
    # resists them (a door on its hinge, a cube being accelerated) is what a poke is for.
    guard_lag: float = 0.004  # (16 N of the xyz servo: kp_xyz 4000 N/m)
    guard_below: float = -0.5  # z of the unit direction at or below which a segment is guarded
    guard_speed: float = 0.4  # m/s of the target on guarded segments
    # held moves (move_to, move_delta with the object grasped) are guarded in every direction,
    # at their own speed: a segment stops where the held object, touching the table, a bin, a
    # fixture or another object, makes the hand lag its target by guard_lag more than when that
    # touch began. Unguarded, the servo pressed a held cube into a bin's floor or wall with its
    # full force until the settle ended, and PyBullet let it sink 5-10 mm.
    gripper_time: float = 0.24  # for the fingers to close or open
    finger_ramp: float = 0.75  # the fraction of it over which their target moves
    workspace_lo: tuple[float, float, float] = (-0.35, -0.35, 0.0)
    workspace_hi: tuple[float, float, float] = (0.35, 0.35, 0.6)


@dataclass
class PrimitiveResult:
    name: str
    physics_steps: int = 0
    grasped: bool = False
    notes: list[str] = field(default_factory=list)


class PrimitiveExecutor:
    """Runs primitives on one backend through the servo targets of the Backend protocol."""

    def __init__(self, backend: Backend, scene: SceneSpec, cfg: MotionConfig | None = None):
        self.backend = backend
        self.scene = scene
        self.cfg = cfg or MotionConfig()
        self.hand = scene.hand
        floor = max((b.floor_z for b in scene.bins), default=0.0)
        self.min_tcp_z = floor + self.hand.finger_bottom + self.cfg.min_tcp_clearance
        self._target = np.asarray(self.hand.home, dtype=float)
        self._width = self.hand.finger_range
        self._steps = 0
        # called after every servo-target update while the hand moves (e.g. to film a rollout)
        self.frame_hook: Callable[[], None] | None = None
        dt = backend.timestep
        self._control_steps = max(1, round(self.cfg.control_period / dt))
        self._settle_steps = max(1, round(self.cfg.settle_time / dt))
        self._settle_max_steps = max(self._settle_steps, round(self.cfg.settle_max_time / dt))
        self._gripper_steps = max(1, round(self.cfg.gripper_time / dt))

    @property
    def commanded_pose(self) -> np.ndarray:
        """The TCP's servo target (x, y, z, yaw) (4,): where the hand was last commanded to be.
        The measured pose lags it at the end of a move, and move_delta moves relative to it."""
        return self._target.copy()

    # ---- low-level motion --------------------------------------------------------------------
    def reset(self) -> None:
        """Teleport the hand home, fingers open."""
        self._target = np.asarray(self.hand.home, dtype=float)
        self._width = self.hand.finger_range
        self.backend.teleport_hand(self._target, self._width)

    def _clamp(self, pose: np.ndarray) -> np.ndarray:
        p = pose.astype(float).copy()
        p[:3] = np.clip(p[:3], self.cfg.workspace_lo, self.cfg.workspace_hi)
        p[2] = max(p[2], self.min_tcp_z)
        return p

    def _run(self, n: int) -> None:
        self.backend.step(n)
        self._steps += n

    def move(
        self,
        pose: np.ndarray,
        width: float | None = None,
        settle: bool = True,
        speed: float | None = None,
        guard: ObjectSpec | None = None,
        held: ObjectSpec | None = None,
    ) -> bool:
        """Drive the TCP to `pose` (x, y, z, yaw; yaw is a joint angle, not wrapped) in a straight
        line at `speed` (default: the configured speed near objects); fingers go to `width` at
        the same time. With `guard` (an object) a segment heading into the table is guarded: it
        runs at guard_speed and stops early where the hand touches the object and is blocked
        (`MotionConfig.guard_lag`), holding where it is. With `held` (the object in the hand) a
        segment in any direction stops so where that object touches the world and is blocked.
        Returns False when stopped so."""
        goal = self._clamp(np.asarray(pose, dtype=float))
        start, w0 = self._target.copy(), self._width
        w1 = self._width if width is None else float(width)
        direction = goal[:3] - start[:3]
        direction = direction / max(float(np.linalg.norm(direction)), 1e-9)
        touching: Callable[[], bool] | None = None
        if held is not None:
            touching = self._touch_test(held)
        elif guard is not None and direction[2] <= self.cfg.guard_below:
            speed = self.cfg.guard_speed
            touching = self._touch_test(guard, hand=True)
        dt = self.backend.timestep * self._control_steps
        duration = max(
            np.linalg.norm(goal[:3] - start[:3]) / (speed or self.cfg.speed),
            abs(goal[3] - start[3]) / self.cfg.yaw_speed,
            dt,
        )
        n = int(math.ceil(duration / dt))
        completed, lag0 = True, None
        for i in range(1, n + 1):
            a = i / n
            self._target = start + a * (goal - start)
            self._width = w0 + a * (w1 - w0)
            self.backend.set_hand_target(self._target, self._width)
            self._run(self._control_steps)
            if self.frame_hook is not None:
                self.frame_hook()
            if touching is not None:
                lag0, blocked = self._blocked(direction, touching, lag0)
                if blocked:
                    completed = False
                    break
        if settle:
            self._settle()
        return completed

    def _touch_test(self, obj: ObjectSpec, hand: bool = False) -> Callable[[], bool]:
        """Whether the hand touches `obj` (`hand`), or else whether `obj` touches the table, a
        bin, a fixture or another object: what can block a guarded or a held move."""
        if hand:
            return lambda: self.backend.in_contact("hand", obj.name)
        others = [o.name for o in self.scene.objects if o.name != obj.name]
        others += [
            a.name
            for a in self.scene.articulations
            if obj.name != a.name and all(link.name != obj.name for link in a.links)
        ]
        groups = {self.scene.static_group(b.name) for b in self.scene.static_boxes()}
        names = sorted(groups) + others
        return lambda: any(self.backend.in_contact(obj.name, g) for g in names)

    def _blocked(
        self, direction: np.ndarray, touching: Callable[[], bool], lag0: float | None
    ) -> tuple[float | None, bool]:
        """Whether, `touching` the obstacle, the hand now lags its target along the move by
        guard_lag more than when the touch began (the servo's own tracking lag in free motion
        does not count): it is blocked, and the target is pulled back to where the hand is.
        Returns the lag at the touch (None before it) and that verdict."""
        if not touching():
            return None, False
        tcp, _ = self.backend.hand_state()
        lag = float((self._target[:3] - np.asarray(tcp[:3], float)) @ direction)
        if lag0 is None:
            return lag, False
        if lag - lag0 <= self.cfg.guard_lag:
            return lag0, False
        self._target = np.r_[np.asarray(tcp[:3], float), self._target[3]]
        self.backend.set_hand_target(self._target, self._width)
        return lag0, True

    def _settle(self) -> None:
        """Wait settle_time, then until the hand is still, at most settle_max_time in all."""
        self._run(self._settle_steps)
        waited = self._settle_steps
        period = self.backend.timestep * self._control_steps
        before, _ = self.backend.hand_state()
        while waited < self._settle_max_steps:
            self._run(self._control_steps)
            waited += self._control_steps
            now, _ = self.backend.hand_state()
            v = np.linalg.norm(np.asarray(now[:3]) - np.asarray(before[:3])) / period
            w = abs(float(now[3]) - float(before[3])) / period
            if v < self.cfg.settle_speed and w < self.cfg.settle_yaw_speed:
                break
            before = now

    def set_fingers(self, width: float) -> None:
        """Move the fingers to `width` and wait for them (no wait when they are already
        commanded so): the target ramps there over the first `finger_ramp` of gripper_time, then
        holds. A step target drove each finger at its force limit (0.7-0.9 m/s after 10 ms)
        into what it met, and MuJoCo's soft contacts let it 13 mm into a bowl's 6 mm wall,
        where it jammed."""
        w0, w1 = self._width, float(width)
        if abs(w1 - w0) < 1e-9:
            return
        n = max(1, round(self.cfg.finger_ramp * self._gripper_steps / self._control_steps))
        for i in range(1, n + 1):
            self._width = w0 + (w1 - w0) * i / n
            self.backend.set_hand_target(self._target, self._width)
            self._run(self._control_steps)
        self._run(max(0, self._gripper_steps - n * self._control_steps))

    def yaw_target(self, theta: float, symmetric: bool) -> float:
        """The joint angle closest to the current one that realises yaw `theta` (mod 2 pi, or mod
        pi when `symmetric`: a parallel gripper at yaw and yaw + pi is the same grasp)."""
        cur = float(self._target[3])
        d = wrap_angle(theta - cur)
        if symmetric and abs(d) > math.pi / 2:
            d = wrap_angle(d + math.pi)
        return cur + d

    def go_home(self, width: float | None = None) -> None:
        """Retreat straight up to the approach height, then travel home (fingers to `width`)."""
        here = self._target.copy()
        if here[2] < self.cfg.approach_z:
            self.move(np.r_[here[:2], self.cfg.approach_z, here[3]], settle=False)
        self.move(np.asarray(self.hand.home, dtype=float), width=width, speed=self.cfg.travel_speed)

    # ---- the five primitives -----------------------------------------------------------------
    def execute(
        self,
        k: int,
        params: np.ndarray,
        obj: ObjectSpec,
        loc: np.ndarray | None = None,
        normal: np.ndarray | None = None,
    ) -> PrimitiveResult:
        """Run primitive `k` with parameters (5,) in [-1, 1], at point `loc` (3,) with `normal`
        (3,) where the primitive is grounded. Returns what happened."""
        prim = PRIMITIVES[k]
        start = self._steps
        p = np.clip(np.asarray(params, dtype=float), -1.0, 1.0)
        res = PrimitiveResult(prim.name)
        getattr(self, "_" + prim.name)(p, obj, loc, normal, res)
        res.grasped = is_grasped(self.backend, obj)
        if not res.grasped and prim.name != "poke":  # poke already went home
            # open first: an object caught on a finger, no longer held between the pads, is
            # left where the grasp was lost instead of being carried home
            self.set_fingers(self.hand.finger_range)
            self.go_home()
            # ... unless it hangs on the open hand (a bowl on the finger that was inside it):
            # the grasped state is the one the next observation sees, estimated here
            res.grasped = is_grasped(self.backend, obj)
            if res.grasped:
                res.notes.append("object carried home on the open hand")
        res.physics_steps = self._steps - start
        return res

    def _poke(self, p, obj, loc, normal, res) -> None:
        c = self.cfg
        n = np.asarray(normal, dtype=float)
        n = n / max(np.linalg.norm(n), 1e-9)
        yaw = self.yaw_target(yaw_from_params(p[3], p[4]), symmetric=True)
        pre = np.asarray(loc, dtype=float) + c.poke_pre * n
        # close the fingers on the way to above the pre-contact point
        self.move(
            np.r_[pre[:2], max(pre[2], c.approach_z), yaw],
            width=0.0,
            settle=False,
            speed=c.travel_speed,
        )
        self.move(np.r_[pre, yaw])
        if not self.move(np.r_[loc, yaw], settle=False, guard=obj):
            res.notes.append("poke blocked on the way in")
        end = np.r_[np.asarray(loc) + c.poke_delta_scale * p[:3], yaw]
        if not self.move(end, guard=obj):
            res.notes.append("poke blocked")
        self.go_home(width=self.hand.finger_range)

    def _grasp(self, p, obj, loc, normal, res) -> None:
        c = self.cfg
        yaw = self.yaw_target(yaw_from_params(p[0], p[1]), symmetric=True)
        loc = np.asarray(loc, dtype=float)
        # open on the way to the pre-grasp pose (free space above everything)
        self.move(
            np.r_[loc[:2], loc[2] + c.grasp_pre, yaw],
            width=self.hand.finger_range,
            speed=c.travel_speed,
        )
        descent = np.r_[loc[:2], loc[2] - c.grasp_depth, yaw]
        if not self.move(descent, guard=obj):
            res.notes.append("grasp descent blocked")
        self.set_fingers(0.0)
        t = self._target
        self.move(np.r_[t[:2], t[2] + c.lift, t[3]])
        if not is_grasped(self.backend, obj):
            res.notes.append("grasp missed")
            self.set_fingers(self.hand.finger_range)

    def _move_to(self, p, obj, loc, normal, res) -> None:
        yaw = self.yaw_target(yaw_from_params(p[3], p[4]), symmetric=False)
        target = self._clamp(np.r_[np.asarray(loc, dtype=float) + obj.max_dimension * p[:3], yaw])
        held = obj if is_grasped(self.backend, obj) else None
        # travel at the higher of the start and goal heights, so a held object clears bin walls
        travel_z = max(self._target[2], target[2])
        legs = [np.r_[target[:2], travel_z, yaw], target]
        if self._target[2] < travel_z:
            legs.insert(0, np.r_[self._target[:2], travel_z, self._target[3]])
        for j, leg in enumerate(legs):
            last = j == len(legs) - 1
            if not self.move(leg, settle=last, held=held):
                res.notes.append("held object blocked")
                if not last:
                    self._settle()
                return

    def _move_delta(self, p, obj, loc, normal, res) -> None:
        t = self._target
        yaw = t[3] + yaw_from_params(p[3], p[4])
        held = obj if is_grasped(self.backend, obj) else None
        if not self.move(np.r_[t[:3] + self.cfg.move_delta_scale * p[:3], yaw], held=held):
            res.notes.append("held object blocked")

    def _open_gripper(self, p, obj, loc, normal, res) -> None:
        self.set_fingers(self.hand.finger_range)
        t = self._target
        self.move(np.r_[t[:2], t[2] + self.cfg.release_retreat, t[3]], settle=False)
