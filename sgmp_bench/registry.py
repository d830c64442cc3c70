"""Registries of backends, tasks and policies: plain dicts of lazy "module:attr" strings.

Nothing is imported until it is asked for, so listing names never touches a simulator or torch.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any


class RegistryError(LookupError):
    """An unknown name, or a registered entry whose module cannot be imported."""


@dataclass(frozen=True)
class Entry:
    target: str  # "package.module:Attr"
    requires: tuple[str, ...] = ()  # pip distributions the entry needs, named in errors
    tags: tuple[str, ...] = ()
    horizon: int | None = None  # tasks: the default episode length (gymnasium's time limit)


BACKENDS: dict[str, Entry] = {}
TASKS: dict[str, Entry] = {}
POLICIES: dict[str, Entry] = {}

_KINDS = {"backend": BACKENDS, "task": TASKS, "policy": POLICIES}


def register(
    kind: str,
    name: str,
    target: str,
    requires: tuple[str, ...] = (),
    tags=(),
    horizon: int | None = None,
) -> None:
    """Add `name` -> `target` to the registry of `kind` ('backend', 'task' or 'policy'); a task
    names its default episode length (`horizon`, checked against the task by the tests) so that
    the gymnasium id carries it without importing the task."""
    table = _KINDS[kind]
    if name in table and table[name].target != target:
        raise RegistryError(f"{kind} {name!r} is already registered as {table[name].target}")
    table[name] = Entry(target, tuple(requires), tuple(tags), horizon)


def names(kind: str) -> list[str]:
    return sorted(_KINDS[kind])


def resolve(kind: str, name: str) -> Any:
    """Import and return the object registered as `name`, with errors that say what to do."""
    table = _KINDS[kind]
    if name not in table:
        raise RegistryError(f"unknown {kind} {name!r}; registered: {', '.join(sorted(table))}")
    entry = table[name]
    module_name, _, attr = entry.target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        missing = getattr(exc, "name", None) or str(exc)
        pkgs = " ".join(entry.requires) or module_name
        raise RegistryError(
            f"{kind} {name!r} needs the package(s) {pkgs}, which could not be imported "
            f"({missing}). Install with: pip install {pkgs}  (or `make venv` for everything)"
        ) from exc
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise RegistryError(f"{kind} {name!r}: {module_name} has no attribute {attr!r}") from exc


# The built-in entries. Backends name the pip distribution of their engine.
register("backend", "mujoco", "backends.mujoco:MujocoBackend", requires=("mujoco==3.3.7",))
register("backend", "pybullet", "backends.pybullet:PybulletBackend", requires=("pybullet==3.2.7",))
register("backend", "sapien", "backends.sapien:SapienBackend", requires=("sapien==3.0.3",))
# tasks: name, target, tags, horizon (the default episode length, gymnasium's time limit)
for _name, _target, _tags, _horizon in (
    ("DoubleBin-v0", "sgmp_bench.tasks.doublebin:DoubleBinTask", ("goal_pose",), 10),
    ("LiftCube-v0", "sgmp_bench.tasks.lift_cube:LiftCubeTask", (), 3),
    ("StackCube-v0", "sgmp_bench.tasks.stack_cube:StackCubeTask", ("goal_pose",), 8),
    ("PegInsertion-v0", "sgmp_bench.tasks.peg_insertion:PegInsertionTask", (), 6),
    ("PickPlace-v0", "sgmp_bench.tasks.pick_place:PickPlaceTask", ("goal_pose",), 10),
    ("Door-v0", "sgmp_bench.tasks.door:DoorTask", (), 5),
):
    register("task", _name, _target, tags=_tags, horizon=_horizon)
register("policy", "random", "policies.random:RandomPolicy")
register("policy", "scripted", "policies.scripted:ScriptedPolicy")
register("policy", "scripted_flow", "policies.scripted:FlowScriptedPolicy")
for _name, _target in (
    ("hacman_pp", "policies.hacman_pp:HacmanPP"),
    ("pdqn", "policies.pdqn:PDQN"),
    ("raps", "policies.raps:RAPS"),
    ("hacman_logit", "policies.hacman_logit:HacmanLogit"),
):
    register("policy", _name, _target, requires=("torch==2.13.0",), tags=("learning",))


def is_learning(policy: str) -> bool:
    """Whether a registered policy is trained (a learning agent) rather than scripted."""
    return "learning" in POLICIES[policy].tags
