"""Suites: YAML files that say what to run. The dataclasses below are the schema.

Loading is strict and happens before any simulation starts: an unknown key, a wrong type, or an
unknown backend, task or policy is a `SuiteError` naming the file, the line, the key and what is
allowed. `--set a.b=value` overrides are checked the same way.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from sgmp_bench import registry


class SuiteError(ValueError):
    """A suite file or override that does not match the schema."""


@dataclass(frozen=True)
class TaskOptions:
    object: str = "cube5"
    goal_mode: Literal["se2", "se3"] = "se2"
    episode_length: int = 10


@dataclass(frozen=True)
class ObservationOptions:
    camera_size: int = 128
    n_object_points: int = 400
    n_background_points: int = 1000


@dataclass(frozen=True)
class TrainOptions:
    """How the learning agents listed in `policies` are trained (scripted ones are not)."""

    backend: str = "mujoco"
    steps: int = 2000
    random_steps: int = 500
    updates_per_step: float = 1.0
    buffer_size: int = 100_000
    eval_every: int = 500
    eval_episodes: int = 10
    checkpoint_every: int = 500
    seeds: tuple[int, ...] = (0,)
    device: Literal["auto", "cpu", "cuda"] = "auto"
    torch_threads: int = 1
    workers: int = 1  # trials (agent x seed) trained in parallel processes
    eval_seed: int = 1_000_000  # held-out evaluation seeds: eval_seed, eval_seed + 1, ...


@dataclass(frozen=True)
class Suite:
    name: str
    description: str = ""
    task: str = "DoubleBin-v0"
    task_options: TaskOptions = field(default_factory=TaskOptions)
    observation: ObservationOptions = field(default_factory=ObservationOptions)
    backends: tuple[str, ...] = ("mujoco",)
    policies: tuple[str, ...] = ("scripted",)
    episodes: int = 10
    seed: int = 0
    train: TrainOptions = field(default_factory=TrainOptions)
    agent_options: dict[str, dict] = field(default_factory=dict)  # policy -> Hyper overrides

    def to_dict(self) -> dict[str, Any]:
        def plain(v):
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            return list(v) if isinstance(v, tuple) else v

        return plain(dataclasses.asdict(self))


_POSITIVE = {
    "episodes",
    "episode_length",
    "camera_size",
    "n_object_points",
    "n_background_points",
    "steps",
    "buffer_size",
    "eval_every",
    "eval_episodes",
    "checkpoint_every",
    "torch_threads",
    "batch_size",
}


# ---- YAML with line numbers ------------------------------------------------------------------
def _plain(node: yaml.Node, path: str, lines: dict[str, int]) -> Any:
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for k, v in node.value:
            key = k.value
            sub = f"{path}.{key}" if path else key
            if key in out:
                raise SuiteError(f"line {k.start_mark.line + 1}: duplicate key {sub!r}")
            out[key] = _plain(v, sub, lines)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_plain(v, f"{path}[{i}]", lines) for i, v in enumerate(node.value)]
    return yaml.safe_load(yaml.serialize(node))


def _where(source: str, lines: dict[str, int], path: str) -> str:
    line = lines.get(path)
    return f"{source}:{line}" if isinstance(line, int) else f"{source} ({line or 'default'})"


def _check(value: Any, tp: Any, path: str, source: str, lines: dict[str, int]) -> Any:
    """Convert `value` to type `tp` or raise SuiteError naming `path`."""
    where = _where(source, lines, path)
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise SuiteError(f"{where}: {path!r} must be a mapping, got {type(value).__name__}")
        return _build(tp, value, path, source, lines)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise SuiteError(
                f"{where}: {path!r} is {value!r}; allowed: {', '.join(map(str, allowed))}"
            )
        return value
    if origin is tuple:
        if isinstance(value, str) or not isinstance(value, list):
            raise SuiteError(f"{where}: {path!r} must be a list, got {value!r}")
        item = typing.get_args(tp)[0]
        return tuple(_check(v, item, f"{path}[{i}]", source, lines) for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise SuiteError(f"{where}: {path!r} must be a mapping, got {value!r}")
        vt = typing.get_args(tp)[1]
        return {k: _check(v, vt, f"{path}.{k}", source, lines) for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        raise SuiteError(f"{where}: unions are not supported in the schema ({path})")
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if tp is int and isinstance(value, bool):
        raise SuiteError(f"{where}: {path!r} must be an integer, got {value!r}")
    if not isinstance(value, tp):
        raise SuiteError(f"{where}: {path!r} must be {tp.__name__}, got {value!r}")
    if path.split(".")[-1] in _POSITIVE and value < 1:
        raise SuiteError(f"{where}: {path!r} must be >= 1, got {value}")
    return value


def _build(cls: type, data: dict[str, Any], prefix: str, source: str, lines: dict[str, int]):
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            raise SuiteError(
                f"{_where(source, lines, path)}: unknown key {path!r}; allowed: {', '.join(fields)}"
            )
        kwargs[key] = _check(value, hints[key], path, source, lines)
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise SuiteError(
            f"{source}: missing required key(s) {', '.join(missing)} in {prefix or 'suite'}"
        )
    return cls(**kwargs)


def _apply_override(data: dict[str, Any], lines: dict[str, Any], text: str) -> None:
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise SuiteError(f"--set {text!r}: expected key=value, e.g. --set episodes=5")
    parts = key.strip().split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise SuiteError(f"--set {text!r}: {p!r} is not a mapping")
    node[parts[-1]] = yaml.safe_load(raw)
    lines[key.strip()] = f"--set {text}"


def _check_names(suite: Suite, source: str, lines: dict[str, int]) -> None:
    checks = [("task", "task", [suite.task])]
    checks += [
        ("backends", "backend", list(suite.backends)),
        ("policies", "policy", list(suite.policies)),
    ]
    for key, kind, values in checks:
        for i, v in enumerate(values):
            if v not in registry.names(kind):
                path = key if key == "task" else f"{key}[{i}]"
                raise SuiteError(
                    f"{_where(source, lines, path)}: unknown {kind} {v!r}; "
                    f"allowed: {', '.join(registry.names(kind))}"
                )
    if not suite.backends or not suite.policies:
        raise SuiteError(f"{source}: 'backends' and 'policies' must not be empty")
    from sgmp_bench.objects import CATALOGUE

    if suite.train.backend not in registry.names("backend"):
        raise SuiteError(
            f"{_where(source, lines, 'train.backend')}: unknown backend {suite.train.backend!r}; "
            f"allowed: {', '.join(registry.names('backend'))}"
        )
    from sgmp_bench.hyper import Hyper

    for agent, opts in suite.agent_options.items():
        path = f"agent_options.{agent}"
        if agent not in suite.policies or not registry.is_learning(agent):
            raise SuiteError(
                f"{_where(source, lines, path)}: {agent!r} is not a learning agent "
                f"of this suite's policies {list(suite.policies)}"
            )
        _build(Hyper, opts, path, source, lines)
    if suite.task_options.object not in CATALOGUE:
        raise SuiteError(
            f"{_where(source, lines, 'task_options.object')}: unknown object "
            f"{suite.task_options.object!r}; allowed: {', '.join(sorted(CATALOGUE))}"
        )


def load_suite(path: str | Path, overrides: typing.Sequence[str] = ()) -> Suite:
    """Read, override and validate a suite file. Raises SuiteError on any problem."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SuiteError(f"cannot read suite file {source}: {exc.strerror}") from exc
    try:
        node = yaml.compose(text)
    except yaml.YAMLError as exc:
        raise SuiteError(f"{source}: not valid YAML: {exc}") from exc
    lines: dict[str, Any] = {}
    data = _plain(node, "", lines) if node is not None else {}
    if not isinstance(data, dict):
        raise SuiteError(f"{source}: a suite must be a mapping of keys, got {type(data).__name__}")
    for text_override in overrides:
        _apply_override(data, lines, text_override)
    try:
        suite = _build(Suite, data, "", source, lines)
    except SuiteError as exc:
        if str(exc).startswith("line "):
            raise SuiteError(f"{source}:{exc}") from None
        raise
    _check_names(suite, source, lines)
    return suite
