"""What every task shares: the task contract, its options, pose maths, settling, checks.

A task is one class per module under `sgmp_bench.tasks`, registered with a versioned id (the
same list is gymnasium's ids and names the task's scripted oracle, `sgmp_bench.registry`). It is
built from one frozen dataclass of options (`Task.Config`, a `TaskConfig`: each field's default,
type and range, checked on construction; the suite loader reads the same fields) and keeps no
episode state: the environment owns the episode, and every hook receives what it needs.

  sample(rng, cameras, object_scale) -> Episode   the episode's world: manipulated object,
                                scene (which object, its scale), observation crop
  reset(backend, episode, rng) -> Placement       place everything from the episode RNG; what
                                was placed (the object's start pose, the goal pose if fixed)
  goal_pose(backend, episode) -> Pose | None      the object's goal now (goal flow); None when
                                the task has none (the flow is then zero, as in the paper)
  evaluate(backend, episode, grasped) -> Outcome  reward (non-positive, 0 at success), success,
                                distance to success

`Episode.object` is the manipulated object: its points form the observation's object mask, and
the primitives' grasped state and move distances refer to it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np

from sgmp_bench.backend import Backend, SimulationError
from sgmp_bench.spec import CameraSpec, ObjectSpec, SceneSpec, quat_to_matrix

# metres from the origin; beyond it, above the table top, an object has left the world (below it,
# it fell through the table or off its edge: `sgmp_bench.penetration` tells which)
WORLD_LIMIT = 2.0

Workspace = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True)
class Pose:
    pos: np.ndarray  # (3,)
    quat: np.ndarray  # (4,) w, x, y, z

    def apply(self, local: np.ndarray) -> np.ndarray:
        """Object-frame points (M, 3) -> world."""
        return local @ quat_to_matrix(self.quat).T + self.pos

    def inverse_apply(self, world: np.ndarray) -> np.ndarray:
        """World points (M, 3) -> object frame."""
        return (world - self.pos) @ quat_to_matrix(self.quat)


@dataclass(frozen=True)
class Outcome:
    """What a task says about the state after a step."""

    reward: float  # non-positive; 0 at success
    success: bool
    distance: float  # task-specific distance to success (metres, radians...); 0 when solved


@dataclass(frozen=True, eq=False)  # compared by identity: it holds arrays
class Episode:
    """One episode's draw, held by the environment. `goal` is filled in from the reset's
    `Placement` (a goal that depends on the state, like StackCube's, stays None and comes from
    `goal_pose`); `data` holds what a task derived for this episode (e.g. DoubleBin's model
    points), read only by that task."""

    object: ObjectSpec  # the manipulated object
    scene: SceneSpec  # the world, cameras included
    object_key: str  # the object's name in the object set (or the task's name for it)
    workspace: Workspace | None = None  # the observation's crop (lo, hi); None: the whole table
    goal: Pose | None = None
    data: Mapping[str, Any] = field(default_factory=lambda: types.MappingProxyType({}))

    def with_placement(self, placed: Placement) -> Episode:
        return dataclasses.replace(self, goal=placed.goal)


@dataclass(frozen=True, eq=False)
class Placement:
    """What a reset placed: the manipulated object's pose after settling, the goal pose when the
    reset fixed one, and the other free objects' poses."""

    start: Pose
    goal: Pose | None = None
    others: Mapping[str, Pose] = field(default_factory=lambda: types.MappingProxyType({}))


@dataclass(frozen=True, eq=False)
class PrivilegedView:
    """What a scripted oracle sees besides the observation (`SgmpEnv.privileged`): the task
    (its options and geometry), the episode, the goal now, the true poses of the free objects
    (the manipulated one as `object_pose`), the hand's commanded pose (the servo target, which
    move_delta moves from) and measured pose (x, y, z, yaw), its finger opening and the grasped
    state."""

    task: Any
    episode: Episode
    goal: Pose | None
    object_pose: Pose
    poses: Mapping[str, Pose]
    hand_command: np.ndarray
    hand_measured: np.ndarray
    width: float
    grasped: bool

    @property
    def object(self) -> ObjectSpec:
        return self.episode.object

    @property
    def scene(self) -> SceneSpec:
        return self.episode.scene


# ---- options ---------------------------------------------------------------------------------
def option(default: Any, lo: float | None = None, hi: float | None = None, doc: str = ""):
    """A task option: a dataclass field with its range [lo, hi] (numbers, or each number of a
    tuple) and a one-line description, read by `TaskConfig` checks and the suite loader."""
    return field(default=default, metadata={"range": (lo, hi), "doc": doc})


def option_range(f: dataclasses.Field) -> tuple[float | None, float | None]:
    return f.metadata.get("range", (None, None))


class TaskConfig:
    """Base of every task's options (a frozen dataclass). On construction every field is checked
    against its type and range, lists become tuples, then `check` tests relations between
    fields. Errors are ValueErrors that name the option and what it may be."""

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = _coerce(f.name, getattr(self, f.name), hints[f.name], option_range(f))
            object.__setattr__(self, f.name, value)
        self.check()

    def check(self) -> None:
        """Relations between options (ValueError); none by default."""

    def options(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore


def _coerce(name: str, value: Any, tp: Any, bounds: tuple[float | None, float | None]) -> Any:
    origin = typing.get_origin(tp)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            names = ", ".join(map(repr, allowed))
            raise ValueError(f"{name} must be one of {names}, got {value!r}")
        return value
    if origin is tuple:
        if isinstance(value, str) or not isinstance(value, tuple | list):
            raise ValueError(f"{name} must be a list, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            items = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise ValueError(f"{name} must have {len(args)} entries, got {value!r}")
            items = list(args)
        return tuple(
            _coerce(f"{name}[{i}]", v, t, bounds)
            for i, (v, t) in enumerate(zip(value, items, strict=True))
        )
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if tp in (int, float, str, bool) and (
        not isinstance(value, tp) or (tp is not bool and isinstance(value, bool))
    ):
        raise ValueError(f"{name} must be {tp.__name__}, got {value!r}")
    if tp in (int, float):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value}")
        lo, hi = bounds
        if lo is not None and value < lo:
            raise ValueError(f"{name} must be >= {lo}, got {value}")
        if hi is not None and value > hi:
            raise ValueError(f"{name} must be <= {hi}, got {value}")
    return value


# ---- the contract ----------------------------------------------------------------------------
@runtime_checkable
class Task(Protocol):
    id: str
    cfg: TaskConfig

    @property
    def episode_length(self) -> int: ...

    def sample(
        self,
        rng: np.random.Generator | None,
        cameras: tuple[CameraSpec, ...],
        object_scale: float = 1.0,
    ) -> Episode: ...

    def reset(self, backend: Backend, episode: Episode, rng: np.random.Generator) -> Placement: ...

    def goal_pose(self, backend: Backend, episode: Episode) -> Pose | None: ...

    def evaluate(self, backend: Backend, episode: Episode, grasped: bool) -> Outcome: ...

    def agent_defaults(self) -> dict[str, float]: ...


class TaskBase:
    """Defaults for the optional parts of the contract. A subclass sets `Config` (its options)
    and builds from one: `LiftCubeTask(LiftCubeConfig(goal_height=0.25))`, or
    `LiftCubeTask.from_options(goal_height=0.25)`."""

    id: ClassVar[str]
    Config: ClassVar[type]
    # the box (lo, hi) the observation's point cloud is cropped to; None: the whole table
    workspace: Workspace | None = None
    # whether the manipulated object may be scaled per episode (domain randomisation)
    scalable: ClassVar[bool] = False

    def __init__(self, cfg: TaskConfig | None = None):
        cfg = self.Config() if cfg is None else cfg
        if not isinstance(cfg, self.Config):
            raise TypeError(f"{type(self).__name__} takes a {self.Config.__name__}, got {cfg!r}")
        self.cfg = cfg
        self.setup()

    @classmethod
    def from_options(cls, **options: Any):
        """The task with these options (unknown names: a ValueError listing the known ones)."""
        known = [f.name for f in dataclasses.fields(cls.Config)]
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise ValueError(
                f"unknown option(s) {', '.join(unknown)} for {cls.id}; known: {', '.join(known)}"
            )
        return cls(cls.Config(**options))

    def setup(self) -> None:
        """Derived constants (fixed objects, fixtures) from `self.cfg`."""

    @property
    def episode_length(self) -> int:
        return self.cfg.episode_length  # type: ignore[attr-defined]

    def agent_defaults(self) -> dict[str, float]:
        """Learning options this task sets for the agents, between the agents' own defaults and
        the suite's `agent_options`: `reward_scale`, the TD-target clamp `td_min`/`td_max` and the
        softmax `temperature`, from the authors' per-task configurations where they have one
        (see sgmp_bench.hyper). None here: the paper's defaults."""
        return {}

    # ---- the episode -------------------------------------------------------------------------
    def scene(self, obj: ObjectSpec, cameras: tuple[CameraSpec, ...]) -> SceneSpec:
        """The world with `obj` as the manipulated object."""
        raise NotImplementedError

    def sample(
        self,
        rng: np.random.Generator | None,
        cameras: tuple[CameraSpec, ...],
        object_scale: float = 1.0,
    ) -> Episode:
        """The episode: the object `draw` gives, in `self.scene`, with the task's crop. Without
        an `rng`, the nominal episode (nothing drawn)."""
        self._check_scale(object_scale)
        key, obj, data = self.draw(rng, object_scale)
        scene = self.scene(obj, cameras)
        return Episode(obj, scene, key, self.workspace, data=types.MappingProxyType(dict(data)))

    def draw(
        self, rng: np.random.Generator | None, object_scale: float
    ) -> tuple[str, ObjectSpec, Mapping[str, Any]]:
        """The episode's manipulated object: its key, the object, and what the task derives
        from it for the episode (`Episode.data`). Here the task's one object (`self.object`);
        tasks that draw one per episode override this, drawing nothing when `rng` is None."""
        obj = self.object  # type: ignore[attr-defined]
        return obj.name, obj, {}

    def _check_scale(self, factor: float) -> None:
        if factor != 1.0 and not self.scalable:
            raise ValueError(
                f"{type(self).__name__} does not support object_scale randomisation; "
                "remove randomize.object_scale from the suite"
            )

    def goal_pose(self, backend: Backend, episode: Episode) -> Pose | None:
        """The goal the reset fixed (None: no goal pose; the goal flow is then zero)."""
        return episode.goal


def object_pose(backend: Backend, name: str) -> Pose:
    """The object's pose, checked: a NaN, or an object flung out of the world above the table
    top, is a SimulationError."""
    pos, quat = backend.get_object_pose(name)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise SimulationError(f"object {name!r} pose is not finite: {pos}, {quat}")
    if np.linalg.norm(pos) > WORLD_LIMIT and pos[2] >= 0.0:
        raise SimulationError(f"object {name!r} left the world: position {pos}")
    return Pose(np.asarray(pos, float), np.asarray(quat, float))


def goal_flow(points: np.ndarray, current: Pose, goal: Pose) -> np.ndarray:
    """Per-point flow (M, 3): where each observed object point would be at the `goal` pose."""
    return goal.apply(current.inverse_apply(points)) - points


def mean_distance(model_points: np.ndarray, a: Pose, b: Pose) -> float:
    """Mean distance between corresponding model points at two poses (the DoubleBin metric)."""
    return float(np.mean(np.linalg.norm(a.apply(model_points) - b.apply(model_points), axis=1)))


def settle(
    backend: Backend, name: str, max_time: float = 4.0, chunk_time: float = 0.05, tol: float = 2e-5
) -> int:
    """Step until the object stops moving (displacement per `chunk_time` seconds under `tol`
    metres, rotation under 10 x tol radians) or `max_time` simulated seconds pass. Returns the
    physics steps taken."""
    chunk = max(1, round(chunk_time / backend.timestep))
    max_steps = round(max_time / backend.timestep)
    steps = 0
    for _ in range(1 + UNSINK_TRIES):
        prev = object_pose(backend, name)
        taken = 0
        while taken < max_steps:
            backend.step(chunk)
            taken += chunk
            cur = object_pose(backend, name)
            # float32 engines return quaternions a hair off unit length: normalise first
            dq = abs(float(np.dot(cur.quat, prev.quat)))
            dq /= float(np.linalg.norm(cur.quat) * np.linalg.norm(prev.quat))
            if np.linalg.norm(cur.pos - prev.pos) < tol and 2 * np.arccos(min(dq, 1.0)) < 10 * tol:
                break
            prev = cur
        steps += taken
        if not _unsink(backend, name):
            break
    return steps


# A drop's impact can leave an object deep in a floor where an engine keeps it: MuJoCo's convex
# contact of a flat-lying wedge 9 mm inside a bin floor came out as one corner point, in balance
# with gravity (DoubleBin train split, seed 80; PyBullet and SAPIEN rest it on top). `settle`
# then lifts the object out by that depth and lets it settle again, at most this many times.
UNSINK_TRIES = 2


def _unsink(backend: Backend, name: str) -> bool:
    """Lift a settled object that rests more than penetration.LIMIT inside the static world out
    by its depth (+ 1 mm); whether it did (objects of a scene without `objects`: never)."""
    from sgmp_bench import penetration

    scene = getattr(backend, "scene", None)
    obj = next((o for o in getattr(scene, "objects", ()) if o.name == name), None)
    if obj is None:
        return False
    pose = object_pose(backend, name)
    depth, _ = penetration.penetration(obj, pose.pos, pose.quat, scene.static_boxes())
    if depth <= penetration.LIMIT:
        return False
    backend.set_object_pose(name, pose.pos + np.array([0.0, 0.0, depth + 0.001]), pose.quat)
    return True
