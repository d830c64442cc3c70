"""The experiment pipeline: training trials, then evaluation jobs, then the summaries.

`run` and `transfer` are one pipeline (`run_experiment`). A plan (`plan`) lists
- trials, `Trial(agent, train_backend, variant, seed)` for every learning agent: under `run` the
  suite's `train.backend` and one variant, "suite" (the suite's `randomize`); under `transfer`
  every `transfer.train_backends` x `transfer.variants`;
- evaluation jobs, `EvalJob(policy, trial, backend, task, split)`: every policy (a learning agent
  once per trial, a scripted one once) on every backend of the suite, for every task (`run`) or
  object split (`transfer`, at the longest of `transfer.episode_lengths`).
Evaluation is randomised when the suite's top-level `randomize.evaluate` says so, in both.

One run-folder layout:
  suite.yaml                 the resolved suite
  train/<agent>/<train backend>/<variant>/seed<k>/   a trial (sgmp_bench.experiments.training)
  demos/<fingerprint>/       the oracle's demonstration episodes, shared by the trials of one env
  eval/<job fingerprint>.jsonl                       a job's episodes, appended as they finish
  episodes.jsonl             every job's episodes, in plan order (rewritten at the end)
  summary.json               aggregate(records, by=(task, backend, policy, train backend))
  transfer.json              `transfer` only (sgmp_bench.experiments.aggregate.transfer_summary)
  learning_curves.csv        every trial's held-out curve (the report plots it)

Safe by construction: a trial is trained only when it has no done.json, resumed from its last
checkpoint when it has one, and refused when trained with another configuration (trial.json's
fingerprint); a job's episodes are kept across interruptions and reused only under its
fingerprint (a job that asks for something else writes another file). Jobs run through
`sgmp_bench.experiments.executor` (this process, local worker processes, or Ray).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import time
from pathlib import Path
from typing import Any

import yaml

from sgmp_bench import __version__, registry
from sgmp_bench.env import make_env
from sgmp_bench.experiments.aggregate import aggregate, transfer_summary
from sgmp_bench.experiments.evaluation import machine_info, run_episode
from sgmp_bench.experiments.executor import run_jobs
from sgmp_bench.experiments.progress import bar as progress_bar
from sgmp_bench.experiments.progress import stage
from sgmp_bench.experiments.rundir import (
    DONE,
    EPISODE,
    TRIAL,
    RunError,
    append_jsonl,
    describe_difference,
    fingerprint,
    guarded_write,
    read_curve,
    read_json,
    read_jsonl,
    without_execution_keys,
    write_json_atomic,
    write_text_atomic,
)
from sgmp_bench.experiments.suite import Suite, TaskEntry
from sgmp_bench.seeds import SCHEME as SEED_SCHEME
from sgmp_bench.seeds import episode_seed

RUN_VARIANT = "suite"  # the one variant of `run`: the suite's own `randomize`


@dataclasses.dataclass(frozen=True)
class Trial:
    agent: str
    train_backend: str
    variant: str
    seed: int

    @property
    def key(self) -> str:
        return f"{self.agent}/{self.train_backend}/{self.variant}/seed{self.seed}"


@dataclasses.dataclass(frozen=True)
class EvalJob:
    policy: str
    trial: Trial | None  # None: a scripted policy
    backend: str
    task: TaskEntry
    split: str | None = None

    @property
    def label(self) -> str:
        return self.policy if self.trial is None else f"{self.policy}/s{self.trial.seed}"


@dataclasses.dataclass(frozen=True)
class Plan:
    suite: Suite
    transfer: bool
    trials: tuple[Trial, ...]
    jobs: tuple[EvalJob, ...]


def _variants(suite: Suite, transfer: bool) -> dict[str, Any]:
    return dict(suite.transfer.variants) if transfer else {RUN_VARIANT: suite.randomize}


def plan(suite: Suite, transfer: bool = False) -> Plan:
    """The trials and evaluation jobs of `run` (transfer=False) or `transfer` on a suite."""
    learning = [p for p in suite.policies if registry.is_learning(p)]
    train_backends = suite.transfer.train_backends if transfer else (suite.train.backend,)
    trials = tuple(
        Trial(a, b, v, s)
        for a in learning
        for b in train_backends
        for v in _variants(suite, transfer)
        for s in suite.train.seeds
    )
    if transfer:
        splits = list(suite.transfer.object_splits) or [None]
        tasks = [(_transfer_entry(suite, sp), sp) for sp in splits]
    else:
        tasks = [(e, None) for e in suite.entries]
    jobs = []
    for entry, split in tasks:
        for backend in suite.backends:
            for pol in suite.policies:
                owners = [t for t in trials if t.agent == pol] if pol in learning else [None]
                jobs += [EvalJob(pol, t, backend, entry, split) for t in owners]
    return Plan(suite, transfer, trials, tuple(jobs))


def _transfer_entry(suite: Suite, split: str | None) -> TaskEntry:
    entry = suite.entries[0]
    opts = dict(entry.task_options)
    if suite.transfer.episode_lengths:
        opts["episode_length"] = max(suite.transfer.episode_lengths)
    if split is not None:
        opts["object"] = split
    return TaskEntry(entry.task, opts, entry.label)


def trial_suite(suite: Suite, t: Trial, transfer: bool) -> Suite:
    """The suite a trial trains with: its backend and its randomisation variant."""
    return dataclasses.replace(
        suite,
        train=dataclasses.replace(suite.train, backend=t.train_backend),
        randomize=_variants(suite, transfer)[t.variant],
    )


def evaluation_seeds(suite: Suite) -> list[int]:
    """The final evaluation's reset seeds: suite.seed, suite.seed + 1, ... (sgmp_bench.seeds)."""
    return [episode_seed("evaluation", suite.seed + ep) for ep in range(suite.episodes)]


def trial_folder(out: Path, suite: Suite, t: Trial) -> Path:
    given = suite.transfer.checkpoints.get(f"{t.agent}/{t.train_backend}/{t.variant}/seed{t.seed}")
    if given:
        return Path(given)
    return out / "train" / t.agent / t.train_backend / t.variant / f"seed{t.seed}"


def trial_config(suite: Suite, pname: str, seed: int) -> dict[str, Any]:
    """What a training trial's result depends on (its fingerprint's input): the agent, seed and
    options, the training block (without the worker count and the other seeds), the task,
    observation and randomisation."""
    train = dataclasses.asdict(suite.train)
    for key in ("workers", "seeds"):  # how many run at once; which others run (its own: seed)
        train.pop(key)
    # the fingerprints of trials from before these options stay as they were
    if train["envs"] == 1:
        train.pop("envs")
    if not train["init"]:
        train.pop("init")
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
                "seeding": SEED_SCHEME,
            },
            default=str,
        )
    )


def all_trial_configs(suite: Suite) -> dict[str, Any]:
    """Every trial `run` or `transfer` would train for this suite, by folder key, with its
    configuration (what `check_out_dir` compares between a run folder and a suite)."""
    out = {}
    for transfer in (False, True):
        for t in plan(suite, transfer).trials:
            out[t.key] = trial_config(trial_suite(suite, t, transfer), t.agent, t.seed)
    return out


def job_fingerprint(suite: Suite, job: EvalJob) -> str:
    """What an evaluation job's episodes depend on: the suite (execution keys aside), the
    policy, its trial, the backend, the task and the split."""
    return fingerprint(
        {
            "suite": without_execution_keys(suite.to_dict()),
            "policy": job.policy,
            "trial": None if job.trial is None else job.trial.key,
            "backend": job.backend,
            "task": dataclasses.asdict(job.task),
            "split": job.split,
        }
    )


def _device(choice: str) -> str:
    if choice != "auto":
        return choice
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def suite_env(
    suite: Suite,
    backend: str,
    entry: TaskEntry | None = None,
    training=False,
    render_mode: str | None = None,
):
    """The env of one of the suite's tasks (its only task by default) on `backend`: the
    suite's `randomize` applies to training envs, and to evaluation only if it says so."""
    randomize = suite.randomize if training or suite.randomize.evaluate else None
    return _env(suite, backend, entry or suite.entries[0], randomize, render_mode)


def _env(suite: Suite, backend: str, entry: TaskEntry, randomize, render_mode=None):
    try:
        return make_env(
            entry.task, backend, entry.task_options, suite.observation, randomize, render_mode
        )
    except Exception as exc:
        raise RunError(
            f"cannot build {entry.name} on {backend}: {type(exc).__name__}: {exc}; every "
            "episode would fail (check the suite's observation and task options)"
        ) from exc


# ---- training --------------------------------------------------------------------------------
def train_trial(
    suite: Suite,
    t: Trial,
    folder: Path,
    transfer: bool,
    progress: bool | str,
    stage_of: tuple[int, int] | None = None,
    out: Path | None = None,
) -> None:
    """One trial, resumed from its checkpoint when it has one; the body of a worker process.
    `stage_of` (i, n) prints the run's stage line when it starts; `out`, the run folder (its
    demos/ holds the oracle's episodes that the trials share)."""
    import torch

    from sgmp_bench.experiments.training import train_agent

    ts = trial_suite(suite, t, transfer)
    if stage_of is not None:
        stage(
            *stage_of,
            f"train {t.agent} seed {t.seed} on {t.train_backend} ({ts.train.steps} steps)",
        )
    from sgmp_bench.trained import card_from_trial, write_card

    torch.set_num_threads(ts.train.torch_threads)
    entry = ts.entries[0]
    config = trial_config(ts, t.agent, t.seed)
    train_agent(
        t.agent,
        functools.partial(_env, ts, t.train_backend, entry, ts.randomize),  # for env workers
        ts.train,
        folder,
        dict(ts.agent_options.get(t.agent, {})),
        seed=t.seed,
        device=_device(ts.train.device),
        resume=True,
        progress=progress,
        config=config,
        demo_cache=None if out is None else demo_folder(out, ts, t),
    )
    card = card_from_trial(config, read_json(folder / "done.json", "done record", DONE)["step"])
    write_card(folder, {**card, "trained_by": suite.name})


def demo_folder(out: Path, suite: Suite, t: Trial) -> Path | None:
    """Where a run keeps the oracle's demonstration episodes of a trial (None: it has none):
    one folder per env and demonstration stream, so trials of other agents share them."""
    d = suite.train.demos
    if not d.episodes:
        return None
    key = {
        "task": dataclasses.asdict(suite.entries[0]),
        "observation": dataclasses.asdict(suite.observation),
        "randomize": dataclasses.asdict(suite.randomize),
        "backend": t.train_backend,
        "episodes": d.episodes,
        "seed": d.seed,
        "seeding": SEED_SCHEME,
    }
    return out / "demos" / fingerprint(json.loads(json.dumps(key, default=str)))


def check_trained(suite: Suite, t: Trial, folder: Path, transfer: bool) -> None:
    """Refuse a finished trial trained with another configuration than the suite's (a folder
    named in transfer.checkpoints, or one changed by hand); earlier versions wrote no record."""
    path = folder / "trial.json"
    if not path.exists():
        return
    want = trial_config(trial_suite(suite, t, transfer), t.agent, t.seed)
    stored = read_json(path, "trial record", TRIAL)
    if stored.get("fingerprint") != fingerprint(want):
        raise RunError(
            f"{folder} was trained with another configuration than this suite's "
            f"({describe_difference(stored.get('config'), want)}); train it again in a new run "
            "folder, or point the suite at the folder it was trained for"
        )


def load_agent(suite: Suite, t: Trial, folder: Path, transfer: bool, device: str = "cpu"):
    """The one agent loader: a finished trial's agent, after checking its fingerprint."""
    from sgmp_bench.experiments.training import load_trained

    check_trained(suite, t, folder, transfer)
    o = suite.observation
    hyper = dict(suite.agent_options.get(t.agent, {}))
    return load_trained(
        t.agent, folder, o.n_object_points + o.n_background_points, hyper, t.seed, device
    )


# ---- evaluation ------------------------------------------------------------------------------
def evaluate_job(
    suite: Suite,
    job: EvalJob,
    out: Path,
    transfer: bool,
    progress: bool | str = "off",
    stage_of: tuple[int, int] | None = None,
) -> list[dict[str, Any]]:
    """One evaluation job: `suite.episodes` episodes (seeds suite.seed, suite.seed + 1, ...),
    each appended to eval/<job fingerprint>.jsonl as it finishes; episodes already there (an
    interrupted attempt) are kept and not run again. Returns the job's records in seed order."""
    import torch

    from sgmp_bench.experiments.training import AgentPolicy

    torch.set_num_threads(suite.train.torch_threads)
    fp = job_fingerprint(suite, job)
    path = out / "eval" / f"{fp}.jsonl"
    path.parent.mkdir(exist_ok=True)
    done = {r["seed"]: r for r in read_jsonl(path, EPISODE)}
    seeds = evaluation_seeds(suite)
    if all(s in done for s in seeds):
        return [done[s] for s in seeds]
    if stage_of is not None:
        stage(*stage_of, f"evaluate {job.label} on {job.task.name}/{job.backend}")
    if job.trial is None:
        policy = registry.resolve("policy", job.policy)(seed=suite.seed)
    else:
        folder = trial_folder(out, suite, job.trial)
        policy = AgentPolicy(load_agent(suite, job.trial, folder, transfer))
    env = suite_env(suite, job.backend, job.task)
    where = f"{job.task.name}/{job.backend}/{job.label}"
    bar = progress_bar(len(seeds), where, progress, initial=sum(s in done for s in seeds))
    t = job.trial
    meta = {
        "task": job.task.name,
        "backend": job.backend,
        "policy": job.policy,
        "train_backend": None if t is None else t.train_backend,
        "variant": None if t is None else t.variant,
        "train_seed": None if t is None else t.seed,
        "split": job.split,
        "job": fp,
    }
    try:
        with open(path, "a") as log:
            for seed in seeds:
                if seed in done:
                    continue
                try:
                    rec = {**meta, **run_episode(env, policy, seed)}
                except RunError as exc:
                    raise RunError(
                        f"{where}: {exc}; the episodes finished so far are kept in {path}: fix "
                        "the cause and continue with --resume"
                    ) from exc
                append_jsonl(log, [rec])
                done[seed] = rec
                rate = sum(done[s]["success"] for s in done) / len(done)
                bar.set_postfix(success=f"{rate:.2f}")
                bar.update(1)
    finally:
        bar.close()
        env.close()
    return [done[s] for s in seeds]


# ---- the whole run ---------------------------------------------------------------------------
def run_experiment(
    suite: Suite, out: Path, transfer: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Train what is not trained, evaluate what is not evaluated, write the summaries; return
    summary.json's content (and, for `transfer`, transfer.json's under "transfer")."""
    p = plan(suite, transfer)
    old = sorted((out / "train").glob("*/seed*"))
    if old:  # train/<agent>/seed<k>/: run folders of versions before the one layout
        raise RunError(
            f"{out} was written by an earlier version ({old[0].relative_to(out)}); move each "
            f"trial to train/<agent>/{suite.train.backend}/{RUN_VARIANT}/seed<k>/ to reuse it, "
            "or start a new run"
        )
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "suite.yaml", yaml.safe_dump(suite.to_dict(), sort_keys=False))
    folders = {t: trial_folder(out, suite, t) for t in p.trials}
    todo = [t for t in p.trials if not _trained(folders[t], trial_suite(suite, t, transfer))]
    pending = [i for i, j in enumerate(p.jobs) if not _finished(suite, j, out)]
    n_stages = len(todo) + len(pending)
    t = suite.train
    parallel = suite.executor == "ray" or t.workers > 1
    mode = ("lines" if parallel else "auto") if progress else "off"
    run_jobs(
        train_trial,
        [
            (suite, tr, folders[tr], transfer, mode, (i + 1, n_stages) if progress else None, out)
            for i, tr in enumerate(todo)
        ],
        suite.executor,
        t.workers,
    )
    for tr in p.trials:
        check_trained(suite, tr, folders[tr], transfer)
    eval_workers = suite.transfer.eval_workers if transfer else 1
    eval_mode = ("lines" if eval_workers > 1 else "auto") if progress else "off"
    stages = {k: (len(todo) + n + 1, n_stages) for n, k in enumerate(pending)} if progress else {}
    jobs = [(suite, j, out, transfer, eval_mode, stages.get(k)) for k, j in enumerate(p.jobs)]
    results = run_jobs(evaluate_job, jobs, suite.executor, eval_workers)
    records = [r for recs in results for r in recs]
    write_text_atomic(out / "episodes.jsonl", "".join(json.dumps(r) + "\n" for r in records))
    _card_scores(suite, p.trials, folders, out, records)
    if p.trials:
        write_learning_curves(out, p.trials, folders, transfer)
    summary: dict[str, Any] = {
        "suite": suite.name,
        "version": __version__,
        "machine": machine_info(),
        "results": aggregate(records, ("task", "backend", "policy", "train_backend")),
    }
    write_json_atomic(out / "summary.json", summary)
    if transfer:
        summary["transfer"] = transfer_summary(suite, records)
        write_json_atomic(out / "transfer.json", summary["transfer"])
    else:  # a `transfer` into this folder before: its matrix no longer describes summary.json
        (out / "transfer.json").unlink(missing_ok=True)
    return summary


def _card_scores(suite: Suite, trials, folders: dict, out: Path, records) -> None:
    """Each trial trained in this run folder gets its final episodes in its card's "heldout"
    (agents loaded from elsewhere keep theirs)."""
    from sgmp_bench.trained import heldout_block, read_card, write_card

    for t in trials:
        folder = folders[t]
        if out not in folder.parents or not (folder / "card.json").exists():
            continue
        mine = [
            r
            for r in records
            if r["policy"] == t.agent
            and r.get("train_seed") == t.seed
            and r.get("train_backend") == t.train_backend
            and r.get("variant", t.variant) == t.variant
        ]
        if mine:
            write_card(folder, {**read_card(folder), "heldout": heldout_block(mine, suite.seed)})


def _trained(folder: Path, ts: Suite) -> bool:
    """A trial trained to the suite's steps (fewer: it is trained further from its checkpoint,
    `training.check_trial`)."""
    done = folder / "done.json"
    return done.exists() and read_json(done, "done record", DONE)["step"] >= ts.train.steps


def _finished(suite: Suite, job: EvalJob, out: Path) -> bool:
    path = out / "eval" / f"{job_fingerprint(suite, job)}.jsonl"
    if not path.exists():
        return False
    have = {r["seed"] for r in read_jsonl(path, EPISODE)}
    return all(s in have for s in evaluation_seeds(suite))


def write_learning_curves(
    out: Path, trials: tuple[Trial, ...], folders: dict[Trial, Path], transfer: bool
) -> None:
    """learning_curves.csv: every trial's held-out curve (agent label, seed, step, success,
    return); the label names the training backend and variant under `transfer`."""
    rows = []
    for t in trials:
        label = f"{t.agent} ({t.train_backend}, {t.variant})" if transfer else t.agent
        path = folders[t] / "curve.csv"
        if not path.exists():
            continue
        for r in read_curve(path):
            rows.append(
                {
                    "agent": label,
                    "seed": t.seed,
                    "step": r["step"],
                    "success_rate": r["success_rate"],
                    "mean_return": r["mean_return"],
                }
            )
    fields = ["agent", "seed", "step", "success_rate", "mean_return"]

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(rows)

    guarded_write(out / "learning_curves.csv", write)


def default_out_dir(suite: Suite) -> Path:
    return Path("results") / suite.name / time.strftime("%Y%m%d-%H%M%S")


def print_summary(summary: dict[str, Any], file=None) -> None:
    for row in summary["results"]:
        lo, hi = row["success_ci95"]
        print(
            f"{row['task']:14s} {row['backend']:9s} {row['policy']:10s} "
            f"success {row['success_rate']:.3f} [{lo:.3f}, {hi:.3f}] over {row['episodes']} "
            f"episodes, mean return {row['mean_return']:.2f}, "
            f"{row['primitive_steps_per_s']:.1f} primitive steps/s",
            file=file,
        )
        failed = row.get("error_episodes", [])
        for e in failed[:3]:  # the engine's own failures: those episodes count as failed
            print(f"    simulation error, episode seed {e['seed']}: {e['error'][:160]}", file=file)
        if len(failed) > 3:
            print(f"    ... {len(failed) - 3} more in summary.json (error_episodes)", file=file)
