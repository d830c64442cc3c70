"""Registries of backends, tasks and policies: plain dicts of lazy "module:attr" strings.

Nothing is imported until it is asked for, so listing names never touches a simulator or torch.
Registering a task also registers its gymnasium id (`sgmp/<name>`): the task list is the id list.
"""

from __future__ import annotations

import importlib
import os
import sys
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
    oracle: str | None = None  # tasks: their scripted solution, "module:Class"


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
    oracle: str | None = None,
) -> None:
    """Add `name` -> `target` to the registry of `kind` ('backend', 'task' or 'policy'); a task
    names its default episode length (`horizon`, checked against the task by the tests) so that
    the gymnasium id carries it without importing the task, and its scripted oracle (`oracle`,
    "module:Class", what the `scripted` policy runs on it)."""
    table = _KINDS[kind]
    if name in table and table[name].target != target:
        raise RegistryError(f"{kind} {name!r} is already registered as {table[name].target}")
    table[name] = Entry(target, tuple(requires), tuple(tags), horizon, oracle)
    if kind == "task":
        _register_gym_id(name, horizon)


def _register_gym_id(task: str, horizon: int | None) -> None:
    """gymnasium id sgmp/<task>, e.g. gymnasium.make("sgmp/Door-v0", backend="sapien"), with
    the task's horizon as its time limit: a task registered here is a gymnasium env too."""
    import gymnasium

    gym_id = f"sgmp/{task}"
    if gym_id in gymnasium.registry:
        del gymnasium.registry[gym_id]  # re-registered (e.g. another horizon)
    gymnasium.register(
        id=gym_id,
        entry_point="sgmp_bench.env:SgmpEnv",
        kwargs={"task": task},
        max_episode_steps=horizon,
        disable_env_checker=False,
    )


def names(kind: str) -> list[str]:
    return sorted(_KINDS[kind])


def resolve(kind: str, name: str) -> Any:
    """Import and return the object registered as `name`, with errors that say what to do."""
    table = _KINDS[kind]
    if name not in table:
        raise RegistryError(f"unknown {kind} {name!r}; registered: {', '.join(sorted(table))}")
    entry = table[name]
    return _load(kind, name, entry.target, entry)


def make_task(name: str, options: dict[str, Any] | None = None) -> Any:
    """The task registered as `name`, built from its options (a ValueError names a bad one)."""
    return resolve("task", name).from_options(**(options or {}))


def resolve_oracle(task: str) -> Any:
    """The scripted oracle class registered with task `task`."""
    entry = TASKS.get(task)
    if entry is None:
        raise RegistryError(f"unknown task {task!r}; registered: {', '.join(sorted(TASKS))}")
    if entry.oracle is None:
        raise RegistryError(f"task {task!r} has no scripted oracle registered")
    return _load("oracle", task, entry.oracle, entry)


def _load(kind: str, name: str, target: str, entry: Entry) -> Any:
    module_name, _, attr = target.partition(":")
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
# The tasks: one list, which is also gymnasium's ids (sgmp/<name>) and names each task's
# scripted oracle. Name, task class, tags, horizon (the default episode length, gymnasium's time
# limit), oracle.
for _name, _module, _tags, _horizon in (
    ("DoubleBin-v0", "doublebin:DoubleBin", ("goal_pose",), 10),
    ("LiftCube-v0", "lift_cube:LiftCube", (), 3),
    ("StackCube-v0", "stack_cube:StackCube", ("goal_pose",), 8),
    ("PegInsertion-v0", "peg_insertion:PegInsertion", (), 6),
    ("PickPlace-v0", "pick_place:PickPlace", ("goal_pose",), 10),
    ("Door-v0", "door:Door", (), 5),
):
    _mod, _, _cls = _module.partition(":")
    register(
        "task",
        _name,
        f"sgmp_bench.tasks.{_mod}:{_cls}Task",
        tags=_tags,
        horizon=_horizon,
        oracle=f"policies.oracles:{_cls}Oracle",
    )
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


PLUGINS_ENV = "SGMP_BENCH_PLUGINS"


def load_plugins() -> None:
    """Import the modules named (comma-separated) in $SGMP_BENCH_PLUGINS: each registers its own
    backends, tasks or policies with `register` when imported. Run when sgmp_bench is imported,
    so the names exist in every process of a run (command line, workers) alike. A module is
    looked for in the working directory too, as `python -m sgmp_bench` does, so that the
    `sgmp-bench` script finds a plugin beside the suite alike."""
    modules = [m.strip() for m in os.environ.get(PLUGINS_ENV, "").split(",") if m.strip()]
    if modules and os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise RegistryError(
                f"{PLUGINS_ENV} names {module!r}, which cannot be imported ({exc}); fix the "
                f"module path or unset {PLUGINS_ENV}"
            ) from exc


def is_learning(policy: str) -> bool:
    """Whether a registered policy is trained (a learning agent) rather than scripted."""
    return "learning" in POLICIES[policy].tags
