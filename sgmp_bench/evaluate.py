"""Running policies on backends: episodes.jsonl and summary.json for one suite.

Every finished episode is appended to episodes.jsonl (pushed to disk) with the fingerprint of its
evaluation job, and summary.json is rewritten atomically after every episode, so an interrupted
run leaves what it finished readable; `--resume` keeps those episodes and runs only the rest.
An episode whose simulation blows up, or whose engine raises during a step, is recorded as a
failure with its error, and the run goes on. What would fail every episode instead -- an env that
cannot be built, a reset or a policy that raises -- ends the run with a RunError (exit 2) naming
the task, backend, policy and seed.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import sys
import time
import traceback
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sgmp_bench import __version__, registry
from sgmp_bench.executor import run_jobs
from sgmp_bench.progress import bar as progress_bar
from sgmp_bench.progress import stage
from sgmp_bench.rundir import (
    RunError,
    append_jsonl,
    fingerprint,
    read_jsonl,
    without_execution_keys,
    write_json_atomic,
)
from sgmp_bench.stats import wilson_interval
from sgmp_bench.suite import Suite, TaskEntry

_VERSIONED = ("numpy", "mujoco", "pybullet", "sapien", "torch", "gymnasium", "open3d")


def machine_info() -> dict[str, Any]:
    versions = {}
    for pkg in _VERSIONED:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "packages": versions,
    }


def make_env(suite: Suite, backend: str, entry: TaskEntry | None = None, training=False):
    """The env of one of the suite's tasks (its only task by default) on `backend`. The suite's
    `randomize` block applies to training envs, and to evaluation only if it says so."""
    from sgmp_bench.env import SgmpEnv

    o = suite.observation
    entry = entry or suite.entries[0]
    return SgmpEnv(
        task=entry.task,
        backend=backend,
        task_options=dict(entry.task_options),
        camera_size=o.camera_size,
        n_object_points=o.n_object_points,
        n_background_points=o.n_background_points,
        randomize=suite.randomize if training or suite.randomize.evaluate else None,
        goal_flow=o.goal_flow,
    )


def run_episode(env, policy, seed: int) -> dict[str, Any]:
    """One episode. Returns its record (success, return, steps, primitives, ...). An exception
    raised by the engine during a step ends the episode as a failure (its error recorded); one
    raised by the reset or by the policy is a RunError: it would fail every episode."""
    from sgmp_bench.backend import SimulationError

    t0 = time.perf_counter()
    try:
        obs, info = env.reset(seed=seed)
    except SimulationError as exc:  # the engine blew up while settling the scene
        return _failed(seed, exc, t0)
    except Exception as exc:
        raise RunError(f"reset(seed={seed}) failed: {type(exc).__name__}: {exc}") from exc
    randomization = info.get("randomization")
    obj = {"object": info.get("object"), "category": info.get("category")}
    registrations = [info["registration"]] if "registration" in info else []
    policy.reset(seed)
    ret, prims, step_wall, error = 0.0, [], 0.0, None
    steps = 0
    done = False
    while not done:
        try:
            action = policy.act(obs, env)
        except Exception as exc:
            raise RunError(
                f"policy {getattr(policy, 'name', policy)!r} failed to act (episode seed {seed}, "
                f"step {steps}): {type(exc).__name__}: {exc}"
            ) from exc
        t_step = time.perf_counter()
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except Exception as exc:  # an engine fault fails the episode, not the run
            traceback.print_exc(file=sys.stderr)
            rec = _failed(seed, exc, t0)
            rec.update(steps=steps + 1, primitives=prims, **obj, **{"return": float(ret)})
            return rec
        step_wall += time.perf_counter() - t_step
        steps += 1
        ret += reward
        prims.append(info["primitive"] if info["invalid"] is None else f"{info['primitive']}!")
        error = info["sim_error"]
        if "registration" in info:
            registrations.append(info["registration"])
        done = terminated or truncated
    return {
        "seed": seed,
        **obj,
        "success": bool(info["success"]),
        "return": float(ret),
        # JSON has no NaN: an episode that blew up has no final distance
        "final_distance": float(info["distance"]) if np.isfinite(info["distance"]) else None,
        "steps": steps,
        "primitives": prims,
        "error": error,
        "step_wall_s": step_wall,
        "wall_s": time.perf_counter() - t0,
        **({"randomization": randomization} if randomization else {}),
        **({"registration": registrations} if registrations else {}),
    }


@dataclass
class Cell:
    """Accumulated results of one (task, backend, policy) combination."""

    task: str
    backend: str
    policy: str
    train_backend: str | None = None
    records: list[dict[str, Any]] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        n = len(self.records)
        s = sum(r["success"] for r in self.records)
        steps = sum(r["steps"] for r in self.records)
        wall = sum(r["step_wall_s"] for r in self.records)
        lo, hi = wilson_interval(s, n)
        return {
            "task": self.task,
            "backend": self.backend,
            "policy": self.policy,
            "train_backend": self.train_backend,
            "episodes": n,
            "success_rate": s / n if n else 0.0,
            "success_ci95": [lo, hi],
            "mean_return": float(np.mean([r["return"] for r in self.records])) if n else 0.0,
            "primitive_steps_per_s": steps / wall if wall > 0 else 0.0,
            "errors": sum(r["error"] is not None for r in self.records),
            "train_seeds": sorted({r["train_seed"] for r in self.records} - {None}),
        }


def default_out_dir(suite: Suite) -> Path:
    return Path("results") / suite.name / time.strftime("%Y%m%d-%H%M%S")


def _device(choice: str) -> str:
    if choice != "auto":
        return choice
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def _train_trial(
    suite: Suite,
    pname: str,
    seed: int,
    run_dir: Path,
    resume: bool,
    progress: bool | str,
    stage_of: tuple[int, int] | None = None,
) -> None:
    """One (agent, seed) trial; also the body of a worker process. `progress` as train_agent's;
    `stage_of` (i, n) prints the run's stage line when the trial starts."""
    import torch

    from sgmp_bench.train import train_agent

    t = suite.train
    if stage_of is not None:
        stage(*stage_of, f"train {pname} seed {seed} on {t.backend} ({t.steps} steps)")
    torch.set_num_threads(t.torch_threads)
    train_agent(
        pname,
        lambda: make_env(suite, t.backend, training=True),
        t,
        run_dir,
        dict(suite.agent_options.get(pname, {})),
        seed=seed,
        device=_device(t.device),
        resume=resume,
        progress=progress,
        config=trial_config(suite, pname, seed),
    )


def trial_config(suite: Suite, pname: str, seed: int) -> dict[str, Any]:
    """What a training trial's result depends on (its fingerprint's input): the agent, seed and
    options, the training block (without the worker count and the other seeds), the task,
    observation and randomisation."""
    train = dataclasses.asdict(suite.train)
    for key in ("workers", "seeds"):  # how many run at once; which others run (its own: seed)
        train.pop(key)
    return json.loads(
        json.dumps(
            {
                "agent": pname,
                "seed": seed,
                "hyper": dict(suite.agent_options.get(pname, {})),
                "train": train,
                "task": dataclasses.asdict(suite.entries[0]),
                "observation": dataclasses.asdict(suite.observation),
                "randomize": dataclasses.asdict(suite.randomize),
            },
            default=str,
        )
    )


def check_trained(suite: Suite, pname: str, seed: int, run_dir: Path) -> None:
    """Refuse a finished trial trained with another configuration than the suite's (a folder
    from elsewhere, or one changed by hand); folders of earlier versions carry no record."""
    from sgmp_bench.rundir import describe_difference, read_json

    path = run_dir / "trial.json"
    if not path.exists():
        return
    want = trial_config(suite, pname, seed)
    stored = read_json(path, "trial record")
    if stored.get("fingerprint") != fingerprint(want):
        raise RunError(
            f"{run_dir} was trained with another configuration than this suite's "
            f"({describe_difference(stored.get('config'), want)}); train it again in a new run "
            "folder, or point the suite at the folder it was trained for"
        )


def learning_trials(suite: Suite, out_dir: Path) -> list[tuple[str, int, Path]]:
    """(policy, seed, run folder) of every learning agent's training trial of the suite."""
    return [
        (pname, seed, out_dir / "train" / pname / f"seed{seed}")
        for pname in suite.policies
        if registry.is_learning(pname)
        for seed in suite.train.seeds
    ]


def pending_trials(suite: Suite, out_dir: Path) -> list[tuple[str, int, Path]]:
    """The learning trials not finished yet (no done.json in their run folder)."""
    return [tr for tr in learning_trials(suite, out_dir) if not (tr[2] / "done.json").exists()]


def train_learning_agents(
    suite: Suite, out_dir: Path, progress: bool, resume: bool, n_stages: int | None = None
):
    """Train (or, when finished before, load) every learning agent of the suite, per seed.

    Trials are independent: with `train.workers` > 1 they run in that many processes at once
    (each with `train.torch_threads` threads, showing plain progress lines). Each trial still to
    run is a stage of the run ([i/n_stages], numbered from 1; n_stages defaults to the trials).
    Returns {policy: [(seed, agent), ...]}; run folders are out_dir/train/<policy>/seed<k>/."""
    import torch

    from sgmp_bench.train import load_trained

    t = suite.train
    torch.set_num_threads(t.torch_threads)
    device = _device(t.device)
    trials = learning_trials(suite, out_dir)
    todo = pending_trials(suite, out_dir)
    parallel = suite.executor == "ray" or t.workers > 1
    mode = ("lines" if parallel else "auto") if progress else "off"
    n = n_stages or len(todo)
    jobs = [
        (suite, p, s, d, resume, mode, (j + 1, n) if progress else None)
        for j, (p, s, d) in enumerate(todo)
    ]
    run_jobs(_train_trial, jobs, suite.executor, t.workers)
    n = suite.observation.n_object_points + suite.observation.n_background_points
    trained: dict[str, list] = {}
    for pname, seed, run_dir in trials:
        hyper = dict(suite.agent_options.get(pname, {}))
        check_trained(suite, pname, seed, run_dir)
        agent = load_trained(pname, run_dir, n, hyper, seed, device)
        trained.setdefault(pname, []).append((seed, agent))
    if trained:
        write_learning_curves(
            out_dir, {p: [(s, d) for p2, s, d in trials if p2 == p] for p in trained}
        )
    return trained


def write_learning_curves(out_dir: Path, runs: dict[str, list[tuple[int, Path]]]) -> None:
    """learning_curves.csv (agent, seed, step, success, return) and a plot of the mean over seeds
    with a 95% bootstrap interval, for the success rate and the mean return. `runs` maps a curve's
    label to its (seed, training run folder) pairs."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sgmp_bench.stats import bootstrap_ci

    rows = []
    for pname, seed_dirs in runs.items():
        for seed, run_dir in seed_dirs:
            with open(Path(run_dir) / "curve.csv") as f:
                for r in csv.DictReader(f):
                    rows.append(
                        {
                            "agent": pname,
                            "seed": seed,
                            "step": int(float(r["step"])),
                            "success_rate": float(r["success_rate"]),
                            "mean_return": float(r["mean_return"]),
                        }
                    )
    with open(out_dir / "learning_curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["agent", "seed", "step", "success_rate", "mean_return"])
        w.writeheader()
        w.writerows(rows)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, key, label in (
        (axes[0], "success_rate", "success rate"),
        (axes[1], "mean_return", "mean return"),
    ):
        for pname in runs:
            steps = sorted({r["step"] for r in rows if r["agent"] == pname})
            vals = [
                [r[key] for r in rows if r["agent"] == pname and r["step"] == st] for st in steps
            ]
            ci = [bootstrap_ci(v) for v in vals]
            ax.plot(steps, [float(np.mean(v)) for v in vals], marker="o", label=pname)
            ax.fill_between(steps, [c[0] for c in ci], [c[1] for c in ci], alpha=0.2)
        ax.set(xlabel="environment steps", ylabel=f"{label} (held-out seeds)")
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.02, 1.02)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(out_dir / "learning_curves.png", dpi=120)
    plt.close(fig)


def run_suite(
    suite: Suite, out_dir: Path, progress: bool = True, resume: bool = False
) -> dict[str, Any]:
    """Train the suite's learning agents, then run every (task, backend, policy); write the run
    folder; return the summary. Finished trials (same fingerprint) and finished episodes (same
    evaluation job) already in `out_dir` are kept and not run again: a rerun, or `--resume`
    after an interruption, does only what is missing. Interrupted trials continue from their
    last checkpoint (`resume` is accepted for the callers that say so; it is always the case)."""
    from sgmp_bench.rundir import write_text_atomic

    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "suite.yaml", yaml.safe_dump(suite.to_dict(), sort_keys=False))
    n_train = len(pending_trials(suite, out_dir))
    n_stages = n_train + len(suite.entries) * len(suite.backends) * len(suite.policies)
    trained = train_learning_agents(suite, out_dir, progress, True, n_stages)
    stage_no = n_train
    summary: dict[str, Any] = {
        "suite": suite.name,
        "version": __version__,
        "machine": machine_info(),
        "results": [],
    }
    cells: list[Cell] = []
    log_path = out_dir / "episodes.jsonl"
    wanted = {
        job_fingerprint(suite, e.name, b, p, s)
        for e in suite.entries
        for b in suite.backends
        for p in suite.policies
        for s in (suite.train.seeds if p in trained else (None,))
    }
    # episodes of an earlier, interrupted attempt at the same jobs are kept (a torn last line
    # dropped); anything else in the log is not this suite's and is dropped with the rest
    kept = read_jsonl(log_path, keep=lambda r: r.get("job") in wanted)

    def flush() -> None:
        summary["results"] = [c.row() for c in cells]
        write_json_atomic(out_dir / "summary.json", summary)

    with open(log_path, "a") as log:
        for entry in suite.entries:
            for backend in suite.backends:
                try:
                    env = make_env(suite, backend, entry)
                except Exception as exc:
                    raise RunError(
                        f"cannot build {entry.name} on {backend}: {type(exc).__name__}: {exc}; "
                        "every episode would fail (check the suite's observation and task "
                        "options)"
                    ) from exc
                try:
                    for pname in suite.policies:
                        stage_no += 1
                        if progress:
                            stage(stage_no, n_stages, f"evaluate {pname} on {entry.name}/{backend}")
                        _run_cell(
                            suite,
                            entry,
                            env,
                            backend,
                            pname,
                            trained,
                            log,
                            cells,
                            flush,
                            kept,
                            progress,
                        )
                finally:
                    env.close()
    flush()
    return summary


def job_fingerprint(suite: Suite, task: str, backend: str, policy: str, train_seed) -> str:
    """The fingerprint of one evaluation job (what its episodes depend on)."""
    return fingerprint(
        {
            "suite": without_execution_keys(suite.to_dict()),
            "task": task,
            "backend": backend,
            "policy": policy,
            "train_seed": train_seed,
        }
    )


def _run_cell(
    suite, entry, env, backend, pname, trained, log, cells, flush, kept=(), progress=True
):
    """All episodes of one (task, backend, policy): every trained seed, or the scripted one.
    Each episode is appended to `log` and `flush()` rewrites the summary after it; episodes in
    `kept` (earlier records of the same job) are taken as they are."""
    from sgmp_bench.train import AgentPolicy

    if pname in trained:
        runs = [(s, AgentPolicy(a)) for s, a in trained[pname]]
        train_backend = suite.train.backend
    else:
        runs = [(None, registry.resolve("policy", pname)(seed=suite.seed))]
        train_backend = None
    cell = Cell(entry.name, backend, pname, train_backend)
    cells.append(cell)
    for train_seed, policy in runs:
        job = job_fingerprint(suite, entry.name, backend, pname, train_seed)
        done = {r["seed"]: r for r in kept if r.get("job") == job}
        label = pname if train_seed is None else f"{pname}/s{train_seed}"
        bar = progress_bar(
            suite.episodes, f"{entry.name}/{backend}/{label}", "auto" if progress else "off"
        )
        for ep in range(suite.episodes):
            seed = suite.seed + ep
            if seed in done:
                cell.records.append(done[seed])
                bar.update(1)
                continue
            try:
                rec = run_episode(env, policy, seed)
            except RunError as exc:
                raise RunError(
                    f"{entry.name}/{backend}/{label}: {exc}; the episodes finished so far are "
                    f"kept in {Path(log.name)}: fix the cause and continue with --resume"
                ) from exc
            rec = {
                "task": entry.name,
                "backend": backend,
                "policy": pname,
                "train_backend": train_backend,
                "train_seed": train_seed,
                "job": job,
                **rec,
            }
            cell.records.append(rec)
            append_jsonl(log, [rec])
            flush()
            bar.set_postfix(success=f"{cell.row()['success_rate']:.2f}")
            bar.update(1)
        bar.close()


def _failed(seed: int, exc: BaseException, t0: float) -> dict[str, Any]:
    """The record of an episode ended by an engine fault."""
    return {
        "seed": seed,
        "success": False,
        "return": 0.0,
        "final_distance": None,
        "steps": 0,
        "primitives": [],
        "error": f"{type(exc).__name__}: {exc}",
        "step_wall_s": 0.0,
        "wall_s": time.perf_counter() - t0,
    }
