"""Suites: YAML files that say what to run. The dataclasses below are the schema.

Loading is strict and happens before any simulation starts: an unknown key, a wrong type, or an
unknown backend, task or policy is a `SuiteError` naming the file, the line, the key and what is
allowed. `--set a.b=value` overrides are checked the same way.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from sgmp_bench import registry
from sgmp_bench.randomization import RandomizeOptions


class SuiteWarning(UserWarning):
    """Something in a suite that is ignored rather than refused (the command line prints it as
    one line)."""


class SuiteError(ValueError):
    """A suite file or override that does not match the schema."""


@dataclass(frozen=True)
class TaskEntry:
    """One task of a multi-task suite. `task_options` are the task's options (the fields of its
    `Config`), checked against their types and ranges."""

    task: str
    task_options: dict[str, Any] = field(default_factory=dict)
    label: str = ""  # how results name it; defaults to the task id

    @property
    def name(self) -> str:
        return self.label or self.task


@dataclass(frozen=True)
class ObservationOptions:
    camera_size: int = 128
    n_object_points: int = 400
    n_background_points: int = 1000
    goal_flow: Literal["ground_truth", "registration"] = "ground_truth"
    # the hand's points in the cloud ("points", as the authors' DoubleBin) or dropped ("hidden")
    hand: Literal["points", "hidden"] = "points"


@dataclass(frozen=True)
class DemoOptions:
    """Demonstrations from the task's scripted oracle (`train.demos`), collected on the training
    engine before the first step (RLPD-style: a buffer of their own, a share of every batch).
    The agents' `bc_weight` and `margin_weight` options say what the demonstration rows teach
    besides the TD loss."""

    episodes: int = 0  # 0: no demonstrations
    ratio: float = 0.5  # the share of every batch drawn from the demonstrations
    seed: int = 0  # their stream of demonstration seeds (sgmp_bench.seeds)
    pretrain: int = 0  # updates on the demonstrations alone before the first environment step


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
    # environments one trial collects from, in lockstep (each in a worker process when > 1);
    # updates_per_step counts environment steps
    envs: int = 1
    # the learning curve's episodes: validation seeds eval_seed, eval_seed + 1, ... (a block of
    # their own, disjoint from training and the final evaluation: sgmp_bench.seeds)
    eval_seed: int = 0
    # the TD target at the episode-length limit: "bootstrap" from the next state (the limit is
    # not part of the MDP; SB3's timeout handling), "terminal" (a fixed-horizon task), or
    # "failure": a failed ending like a simulation error, at the agents' `failure_value` (the
    # task is scored on success within its horizon, and an unsolved episode is then as bad as
    # one that broke)
    truncation: Literal["bootstrap", "terminal", "failure"] = "bootstrap"
    demos: DemoOptions = field(default_factory=DemoOptions)
    # policy -> a finished training run of that agent (its folder, with agent.pt) whose
    # networks and optimisers start every seed's trial in place of `demos.pretrain`: the arms
    # of a comparison branch from one network. Paths relative to the working directory
    init: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class TransferOptions:
    """`python -m sgmp_bench transfer`: train on each of `train_backends` under each randomisation
    variant, evaluate on every backend of the suite."""

    train_backends: tuple[str, ...] = ("mujoco",)
    variants: dict[str, RandomizeOptions] = field(
        default_factory=lambda: {"plain": RandomizeOptions()}
    )
    episode_lengths: tuple[int, ...] = ()  # success within each length (default: the task's)
    object_splits: tuple[str, ...] = ()  # evaluate on each split (task option `object`)
    # "agent/train_backend/variant/seed<k>" -> a finished training run folder to load instead
    checkpoints: dict[str, str] = field(default_factory=dict)
    eval_workers: int = 1  # evaluation jobs (policy x backend x split) run in parallel


@dataclass(frozen=True)
class Suite:
    name: str
    description: str = ""
    task: str = "DoubleBin-v0"
    task_options: dict[str, Any] = field(default_factory=dict)
    tasks: tuple[TaskEntry, ...] = ()  # several tasks; replaces task / task_options
    observation: ObservationOptions = field(default_factory=ObservationOptions)
    backends: tuple[str, ...] = ("mujoco",)
    policies: tuple[str, ...] = ("scripted",)
    episodes: int = 10
    seed: int = 0
    train: TrainOptions = field(default_factory=TrainOptions)
    agent_options: dict[str, dict] = field(default_factory=dict)  # policy -> Hyper overrides
    randomize: RandomizeOptions = field(default_factory=RandomizeOptions)
    executor: Literal["local", "ray"] = "local"  # where independent trials run (train.workers)
    transfer: TransferOptions = field(default_factory=TransferOptions)

    @property
    def entries(self) -> tuple[TaskEntry, ...]:
        """The tasks this suite runs: `tasks`, or the single `task` with `task_options`."""
        return self.tasks or (TaskEntry(self.task, dict(self.task_options)),)

    def to_dict(self) -> dict[str, Any]:
        def plain(v):
            if isinstance(v, dict):
                return {k: plain(x) for k, x in v.items()}
            return list(v) if isinstance(v, tuple) else v

        out = plain(dataclasses.asdict(self))
        if self.tasks:  # `task` is then only a default that the loader refuses beside `tasks`
            del out["task"], out["task_options"]
        return out


# (lowest, highest) allowed for numeric keys, by key name wherever they appear; None: unbounded
_BOUNDS: dict[str, tuple[float | None, float | None]] = {
    "episodes": (1, 100_000),
    "camera_size": (16, 2048),
    "n_object_points": (1, 100_000),
    "n_background_points": (1, 100_000),
    "steps": (0, 100_000_000),  # 0: demonstrations alone (train.demos.pretrain)
    "random_steps": (0, 100_000_000),
    "updates_per_step": (1e-3, 1_000),
    "buffer_size": (1, 100_000_000),
    "eval_every": (1, None),
    "eval_episodes": (1, 100_000),
    "checkpoint_every": (1, None),
    "torch_threads": (1, 1024),
    "workers": (1, 1024),
    "envs": (1, 1024),
    "eval_workers": (1, 1024),
    "batch_size": (1, 1_000_000),
    "seed": (0, 2**32 - 1),  # numpy seeds are non-negative
    "seeds": (0, 2**32 - 1),
    "eval_seed": (0, 2**32 - 1),
    "ratio": (0.0, 1.0),
    "pretrain": (0, 100_000_000),
    "train.demos.episodes": (0, 2**32),  # 0: no demonstrations
}
# lists whose entries must be distinct
_DISTINCT = {"backends", "policies", "train.seeds", "transfer.train_backends"}
# names that become folder names in a run folder: plain, so that nothing is written outside it
PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
MAX_NODES = 100_000  # YAML nodes after alias expansion (a "billion laughs" file is refused)
MAX_SUITE_BYTES = 2**20  # a suite is a few kilobytes
TOO_DEEP = "lists or mappings nested too deeply; a suite nests a few levels"


def _bound_key(path: str) -> str:
    """The key a path's bounds are looked up by: its whole path where _BOUNDS names it
    ('train.demos.episodes'), else its last key ('train.seeds[1]' -> 'seeds')."""
    path = re.sub(r"\[\d+\]$", "", path)
    return path if path in _BOUNDS else path.split(".")[-1]


# ---- YAML with line numbers ------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    """YAML 1.1's safe loader, reading `1e-3` as the float YAML 1.2 and every user takes it for
    (1.1 wants a dot, `1.0e-3`, and makes `1e-3` a string)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _plain(
    node: yaml.Node,
    path: str,
    lines: dict[str, int],
    budget: list[int],
    scalars: yaml.constructor.SafeConstructor | None = None,
) -> Any:
    """The Python value of a composed node, recording each key path's line. Aliases are
    expanded, within `budget` nodes in all (a one-element list, counted down). Scalars are
    built by `scalars`, a safe constructor (the composer has already resolved their tags)."""
    if scalars is None:
        scalars = yaml.constructor.SafeConstructor()
    budget[0] -= 1
    if budget[0] < 0:
        raise SuiteError(
            f"more than {MAX_NODES} YAML nodes once aliases are expanded; a suite needs a few "
            "hundred: remove the nested aliases (&name / *name)"
        )
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for k, v in node.value:
            if not isinstance(k, yaml.ScalarNode):
                raise SuiteError(
                    f"line {k.start_mark.line + 1}: a key must be a plain name, got a "
                    f"{'list' if isinstance(k, yaml.SequenceNode) else 'mapping'}"
                )
            key = k.value
            sub = f"{path}.{key}" if path else key
            if key in out:
                raise SuiteError(f"line {k.start_mark.line + 1}: duplicate key {sub!r}")
            out[key] = _plain(v, sub, lines, budget, scalars)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_plain(v, f"{path}[{i}]", lines, budget, scalars) for i, v in enumerate(node.value)]
    try:
        return scalars.construct_object(node)
    except (ValueError, TypeError, OverflowError, yaml.YAMLError) as exc:
        what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SuiteError(
            f"line {node.start_mark.line + 1}: {path or 'the document'!r} is {node.value[:80]!r} "
            f"tagged {node.tag.rsplit(':', 1)[-1]!r}, which is not a value ({what}); write a "
            "plain number, string, list or mapping"
        ) from None


def _where(source: str, lines: dict[str, int], path: str) -> str:
    line = lines.get(path, lines.get(re.sub(r"\[\d+\]$", "", path)))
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
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if len(args) == 2 and type(None) in args:  # an optional value: null or the other type
            if value is None:
                return None
            return _check(value, next(a for a in args if a is not type(None)), path, source, lines)
        raise SuiteError(f"{where}: unions are not supported in the schema ({path})")
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if tp is int and isinstance(value, bool):
        raise SuiteError(f"{where}: {path!r} must be an integer, got {value!r}")
    if not isinstance(value, tp):
        raise SuiteError(f"{where}: {path!r} must be {tp.__name__}, got {value!r}")
    if tp is float and not math.isfinite(value):
        raise SuiteError(f"{where}: {path!r} must be a finite number, got {value}")
    lo, hi = _BOUNDS.get(_bound_key(path), (None, None))
    if tp in (int, float) and lo is not None and value < lo:
        raise SuiteError(f"{where}: {path!r} must be >= {lo}, got {value}")
    if tp in (int, float) and hi is not None and value > hi:
        raise SuiteError(f"{where}: {path!r} must be <= {hi}, got {value}")
    return value


def _build(cls: type, data: dict[str, Any], prefix: str, source: str, lines: dict[str, int]):
    """`cls` from a mapping, every key checked: all the problems found are reported together
    (one per line), not only the first."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    problems: list[str] = []
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            problems.append(
                f"{_where(source, lines, path)}: unknown key {path!r}; allowed: {', '.join(fields)}"
            )
            continue
        try:
            kwargs[key] = _check(value, hints[key], path, source, lines)
        except SuiteError as exc:
            problems.extend(str(exc).splitlines())
    missing = [
        n
        for n, f in fields.items()
        if n not in data
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        problems.append(
            f"{source}: missing required key(s) {', '.join(missing)} in {prefix or 'suite'}"
        )
    if problems:
        raise SuiteError("\n".join(problems))
    try:
        return cls(**kwargs)
    except ValueError as exc:  # the type's own checks (ranges, allowed names)
        where = _where(source, lines, prefix or next(iter(data), ""))
        raise SuiteError(f"{where}: {prefix or 'suite'}: {exc}") from None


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
    try:
        root = yaml.compose(raw, Loader=_Loader)
        node[parts[-1]] = None if root is None else _plain(root, key.strip(), {}, [MAX_NODES])
    except SuiteError as exc:  # the value's own problem, as a suite file's would be
        raise SuiteError(f"--set {text[:200]!r}: {exc}") from None
    except RecursionError:
        raise SuiteError(f"--set {text[:200]!r}: {TOO_DEEP}") from None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or "not valid YAML"
        raise SuiteError(
            f"--set {text!r}: the value is not valid YAML ({problem}); quote a string, "
            "e.g. --set 'name=\"my run\"', or write a list as [a, b]"
        ) from None
    key = key.strip()
    for old in [k for k in lines if k.startswith((key + ".", key + "["))]:
        lines[old] = f"--set {text}"  # the file's entries under the key were replaced
    lines[key] = f"--set {text}"


def _check_task_options(entry: TaskEntry, prefix: str, source: str, lines: dict) -> None:
    """Options against the task's options dataclass (`Task.Config`): names, types and ranges
    from its fields, then its own checks of their relations."""
    from sgmp_bench.tasks.base import option_range

    cls = registry.resolve("task", entry.task)
    hints = typing.get_type_hints(cls.Config)
    fields = {f.name: f for f in dataclasses.fields(cls.Config)}
    for key, value in entry.task_options.items():
        path = f"{prefix}task_options.{key}"
        where = _where(source, lines, path)
        if key not in fields:
            raise SuiteError(
                f"{where}: unknown key {path!r} for {entry.task}; allowed: {', '.join(fields)}"
            )
        value = _check(value, hints[key], path, source, lines)
        lo, hi = option_range(fields[key])
        for v in value if isinstance(value, tuple) else (value,):
            if isinstance(v, int | float) and lo is not None and v < lo:
                raise SuiteError(f"{where}: {path!r} must be >= {lo}, got {v}")
            if isinstance(v, int | float) and hi is not None and v > hi:
                raise SuiteError(f"{where}: {path!r} must be <= {hi}, got {v}")
        entry.task_options[key] = value
    try:
        cls.Config(**entry.task_options)
    except (ValueError, KeyError, OSError) as exc:  # OSError: a mesh file that is not there
        where = _where(source, lines, f"{prefix}task_options")
        msg = exc.args[0] if exc.args else exc
        raise SuiteError(f"{where}: {entry.task}: {msg}") from None


def _check_transfer(suite: Suite, source: str, lines: dict[str, int]) -> None:
    tr = suite.transfer
    for i, b in enumerate(tr.train_backends):
        if b not in registry.names("backend"):
            raise SuiteError(
                f"{_where(source, lines, f'transfer.train_backends[{i}]')}: unknown backend "
                f"{b!r}; allowed: {', '.join(registry.names('backend'))}"
            )
    if not tr.train_backends:
        raise SuiteError(
            f"{_where(source, lines, 'transfer.train_backends')}: 'transfer.train_backends' is "
            "empty; name the engines to train on, e.g. [mujoco]"
        )
    if not tr.variants:
        raise SuiteError(f"{source}: 'transfer.variants' must name at least one variant")
    for name, opts in tr.variants.items():
        for key, problem in opts.problems():
            path = f"transfer.variants.{name}.{key}"
            raise SuiteError(f"{_where(source, lines, path)}: {path!r} {problem}")
    for i, n in enumerate(tr.episode_lengths):
        if n < 1:
            path = f"transfer.episode_lengths[{i}]"
            raise SuiteError(f"{_where(source, lines, path)}: must be >= 1, got {n}")
    for key in ("object_splits", "episode_lengths"):
        values = list(getattr(tr, key))
        dup = sorted({str(v) for v in values if values.count(v) > 1})
        if dup:
            raise SuiteError(
                f"{_where(source, lines, f'transfer.{key}')}: 'transfer.{key}' lists "
                f"{', '.join(dup)} more than once"
            )
    # each split and length must be an option value the suite's task accepts (checked here,
    # not after the training it would follow)
    option = {"object_splits": "object", "episode_lengths": "episode_length"}
    for entry in suite.entries:
        cls = registry.resolve("task", entry.task)
        for key, opt in option.items():
            for i, v in enumerate(getattr(tr, key)):
                try:
                    cls.Config(**{**entry.task_options, opt: v})
                except (ValueError, KeyError, TypeError) as exc:
                    path = f"transfer.{key}[{i}]"
                    msg = exc.args[0] if exc.args else exc
                    raise SuiteError(
                        f"{_where(source, lines, path)}: {entry.task} refuses {opt}={v!r}: {msg}"
                    ) from None
    if tr.eval_workers < 1:
        raise SuiteError(f"{_where(source, lines, 'transfer.eval_workers')}: must be >= 1")
    for key, folder in tr.checkpoints.items():
        path = f"transfer.checkpoints.{key}"
        parts = key.split("/")
        if len(parts) != 4 or not parts[3].startswith("seed"):
            raise SuiteError(
                f"{_where(source, lines, path)}: keys are 'agent/train_backend/variant/seed<k>', "
                f"got {key!r}"
            )
        if not (Path(folder) / "done.json").exists():
            raise SuiteError(
                f"{_where(source, lines, path)}: {folder} is not a finished training run "
                "(no done.json); train it first or remove the entry"
            )


def _check_names(suite: Suite, source: str, lines: dict[str, int]) -> None:
    checks = [("task", "task", [suite.task])]
    checks += [(f"tasks[{i}].task", "task", [e.task]) for i, e in enumerate(suite.tasks)]
    checks += [
        ("backends", "backend", list(suite.backends)),
        ("policies", "policy", list(suite.policies)),
    ]
    for key, kind, values in checks:
        for i, v in enumerate(values):
            if v not in registry.names(kind):
                path = key if key in ("task", "tasks") or "]." in key else f"{key}[{i}]"
                raise SuiteError(
                    f"{_where(source, lines, path)}: unknown {kind} {v!r}; "
                    f"allowed: {', '.join(registry.names(kind))}"
                )
    if not suite.backends or not suite.policies:
        raise SuiteError(f"{source}: 'backends' and 'policies' must not be empty")
    for key in sorted(_DISTINCT):
        obj: Any = suite
        for part in key.split("."):
            obj = getattr(obj, part)
        repeated = sorted({str(v) for v in obj if list(obj).count(v) > 1})
        if repeated:
            raise SuiteError(
                f"{_where(source, lines, key)}: {key!r} lists {', '.join(repeated)} more than "
                "once; list each once"
            )
    named = [("name", suite.name)] + [
        (f"transfer.variants.{v}", v) for v in suite.transfer.variants
    ]
    for key, value in named:
        if not PLAIN_NAME.fullmatch(value) or value in (".", ".."):
            raise SuiteError(
                f"{_where(source, lines, key)}: {key!r} is {value!r}; it names a folder of the "
                "run, so it must be a plain name (letters, digits, '.', '_', '-'; at most 100)"
            )
    if suite.tasks and ("task" in lines or "task_options" in lines):
        raise SuiteError(f"{source}: give either 'task' (+ 'task_options') or 'tasks', not both")
    names = [e.name for e in suite.entries]
    if len(set(names)) != len(names):
        raise SuiteError(f"{source}: task labels must be unique, got {names}; set 'label'")
    if len(suite.entries) > 1 and any(registry.is_learning(p) for p in suite.policies):
        raise SuiteError(
            f"{source}: learning agents train on one task; a suite with several 'tasks' may "
            "list only scripted policies (make one suite per task to train)"
        )
    if suite.train.backend not in registry.names("backend"):
        raise SuiteError(
            f"{_where(source, lines, 'train.backend')}: unknown backend {suite.train.backend!r}; "
            f"allowed: {', '.join(registry.names('backend'))}"
        )
    from sgmp_bench.hyper import Hyper

    for agent, opts in suite.agent_options.items():
        path = f"agent_options.{agent}"
        if agent in registry.names("policy") and registry.is_learning(agent):
            if agent not in suite.policies:  # e.g. --set policies=[...] narrowed the suite
                warnings.warn(
                    f"{_where(source, lines, path)}: {agent} is not among this suite's "
                    "policies; its options are ignored",
                    SuiteWarning,
                    stacklevel=2,
                )
                continue
        if agent not in suite.policies or not registry.is_learning(agent):
            raise SuiteError(
                f"{_where(source, lines, path)}: {agent!r} is not a learning agent "
                f"of this suite's policies {list(suite.policies)}"
            )
        _build(Hyper, opts, path, source, lines)
        if opts.get("choice_weight"):
            cls = registry.resolve("policy", agent)
            if not cls.has_choice_loss:
                raise SuiteError(
                    f"{_where(source, lines, path + '.choice_weight')}: {agent} has no choice "
                    "loss (choice_weight is a HACMan++ option); remove it"
                )
    learning = [p for p in suite.policies if registry.is_learning(p)]
    if learning and not suite.train.seeds:
        raise SuiteError(
            f"{_where(source, lines, 'train.seeds')}: 'train.seeds' is empty, so {learning} "
            "would not be trained or scored; list at least one seed, e.g. [0]"
        )
    if learning and suite.train.device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise SuiteError(
                f"{_where(source, lines, 'train.device')}: 'train.device' is cuda but this "
                "machine has no CUDA device; use auto (a GPU when there is one) or cpu"
            )
    for key, problem in suite.randomize.problems():
        path = f"randomize.{key}"
        raise SuiteError(f"{_where(source, lines, path)}: {path!r} {problem}")
    _check_transfer(suite, source, lines)
    _check_seeds(suite, source, lines)
    if suite.randomize.object_scale:
        for entry in suite.entries:
            cls = registry.resolve("task", entry.task)
            if not cls.scalable:
                raise SuiteError(
                    f"{_where(source, lines, 'randomize.object_scale')}: {entry.task} does not "
                    "support object_scale randomisation; remove it"
                )
    if suite.tasks:
        for i, entry in enumerate(suite.tasks):
            _check_task_options(entry, f"tasks[{i}].", source, lines)
    else:
        _check_task_options(TaskEntry(suite.task, suite.task_options), "", source, lines)


def _check_seeds(suite: Suite, source: str, lines: dict[str, int]) -> None:
    """Every episode seed the suite implies must exist (sgmp_bench.seeds: indices below 2**32);
    demonstrations need a task with an oracle and something to learn from."""
    from sgmp_bench.seeds import LIMIT

    t, d = suite.train, suite.train.demos
    spans = [
        ("seed", suite.seed, suite.episodes, "episodes"),
        ("train.eval_seed", t.eval_seed, t.eval_episodes, "train.eval_episodes"),
    ]
    for key, start, count, what in spans:
        if start + count > LIMIT:
            raise SuiteError(
                f"{_where(source, lines, key)}: {key!r} + {what} is {start + count}, past the "
                f"{LIMIT} episode seeds of one stream; lower {key!r}"
            )
    if d.episodes == 0 and (d.pretrain or d.ratio != DemoOptions.ratio):
        raise SuiteError(
            f"{_where(source, lines, 'train.demos')}: 'pretrain' and 'ratio' need "
            "demonstrations: set 'train.demos.episodes' (e.g. 200)"
        )
    if d.episodes and any(registry.is_learning(p) for p in suite.policies):
        for entry in suite.entries:
            if registry.TASKS[entry.task].oracle is None:
                raise SuiteError(
                    f"{_where(source, lines, 'train.demos')}: {entry.task} has no scripted "
                    "oracle to demonstrate it; remove 'train.demos'"
                )
    if t.truncation == "failure":
        for agent in (p for p in suite.policies if registry.is_learning(p)):
            if suite.agent_options.get(agent, {}).get("failure_value") is None:
                raise SuiteError(
                    f"{_where(source, lines, 'train.truncation')}: 'failure' ends unsolved "
                    f"episodes at the agents' failure_value, which {agent} does not set; give "
                    f"it one in agent_options.{agent} (e.g. the task's td_min)"
                )
    for name, folder in t.init.items():
        where = _where(source, lines, f"train.init.{name}")
        if name not in suite.policies or not registry.is_learning(name):
            raise SuiteError(f"{where}: {name} is not a learning agent of this suite's policies")
        if not (Path(folder) / "agent.pt").exists():
            raise SuiteError(
                f"{where}: {folder} holds no agent.pt (not a finished training run, seen from "
                f"{Path.cwd()}); train it first, or give its path from here"
            )
    if t.steps == 0 and not d.pretrain:
        raise SuiteError(
            f"{_where(source, lines, 'train.steps')}: 0 environment steps learn only from "
            "demonstrations: set 'train.demos.pretrain' (updates on them), or steps >= 1"
        )


def load_suite(path: str | Path, overrides: typing.Sequence[str] = ()) -> Suite:
    """Read, override and validate a suite file. Raises SuiteError on any problem."""
    path = Path(path)
    source = str(path)
    if path.exists() and not path.is_file():  # a folder, a FIFO or a device would block or fail
        raise SuiteError(f"{source} is not a regular file; a suite is a YAML text file")
    try:
        with open(path, "rb") as f:  # at most MAX_SUITE_BYTES: /dev/zero is refused, not read
            raw = f.read(MAX_SUITE_BYTES + 1)
    except OSError as exc:
        raise SuiteError(f"cannot read suite file {source}: {exc.strerror}") from exc
    if len(raw) > MAX_SUITE_BYTES:
        raise SuiteError(
            f"{source}: more than {MAX_SUITE_BYTES} bytes; a suite is a YAML text file of a few "
            "kilobytes"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SuiteError(
            f"{source}: not UTF-8 text (byte {exc.start}); a suite is a YAML text file"
        ) from None
    lines: dict[str, Any] = {}
    try:
        node = yaml.compose(text, Loader=_Loader)
        data = _plain(node, "", lines, [MAX_NODES]) if node is not None else {}
    except yaml.YAMLError as exc:
        raise SuiteError(f"{source}: not valid YAML: {exc}") from exc
    except RecursionError:
        raise SuiteError(f"{source}: {TOO_DEEP}") from None
    except SuiteError as exc:
        raise SuiteError(f"{source}: {exc}") from None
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


def suite_schema() -> dict[str, Any]:
    """A JSON Schema of suite files (for editors: `# yaml-language-server: $schema=...`), from
    the dataclasses above by pydantic, with the numeric bounds of `_BOUNDS` and no keys beyond
    the fields. The loader stays the authority (it also checks task and agent options, splits
    and the relations between keys)."""
    import pydantic

    schema = pydantic.TypeAdapter(Suite).json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "sgmp_bench suite"

    def tighten(node: dict[str, Any], path: str) -> None:
        if node.get("type") == "object" and "properties" in node:
            node["additionalProperties"] = False
            for key, sub in node["properties"].items():
                tighten(sub, f"{path}.{key}" if path else key)
            return
        target = node.get("items", node) if node.get("type") == "array" else node
        lo, hi = _BOUNDS.get(_bound_key(path), (None, None))
        if target.get("type") in ("integer", "number"):
            if lo is not None:
                target["minimum"] = lo
            if hi is not None:
                target["maximum"] = hi

    tighten(schema, "")
    prefixes = {
        "TrainOptions": "train",
        "DemoOptions": "train.demos",
        "ObservationOptions": "observation",
        "RandomizeOptions": "randomize",
        "TransferOptions": "transfer",
        "TaskEntry": "tasks",
    }
    for name, sub in schema.get("$defs", {}).items():
        tighten(sub, prefixes.get(name, ""))
    return schema
