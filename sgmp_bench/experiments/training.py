"""The off-policy training loop shared by the four learning agents (readable top to bottom).

Per run folder: trial.json (the trial's resolved configuration and its fingerprint);
checkpoints/step-<n>/ (state.pt: networks, optimisers, counters, RNG states; buffer.npz: the
replay buffer) written as one unit at the first episode end after every `checkpoint_every` steps
and after SIGINT/SIGTERM, with checkpoints/latest naming the newest complete one (the previous one
is deleted only after that); curve.csv (success versus environment steps on held-out seeds;
`sgmp-bench report` plots it); train_episodes.jsonl (one line per training episode); tb/
(TensorBoard: losses, Q, success rate, primitive usage); agent.pt and done.json when finished.

`train_agent(..., resume=True)` continues from the last checkpoint: the episode log, the curve and
TensorBoard are cut back to it, and as checkpoints fall on episode ends and hold every random
state, an interrupted-then-resumed run gives the weights and curve of an uninterrupted one.
torch is imported here lazily: the core stays importable without it.
"""

from __future__ import annotations

import csv
import functools
import json
import os
import re
import signal
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from sgmp_bench import registry
from sgmp_bench.experiments.progress import bar as progress_bar
from sgmp_bench.experiments.rundir import (
    CURVE,
    CURVE_FIX,
    TRAIN_EPISODE,
    RunError,
    damaged,
    fingerprint,
    guarded_write,
    read_bytes,
    read_csv,
    read_jsonl,
    save_tensors,
    schema_problem,
    trains_further,
    write_json_atomic,
)
from sgmp_bench.experiments.stats import wilson_interval
from sgmp_bench.experiments.suite import TrainOptions
from sgmp_bench.primitives import PRIMITIVE_NAMES
from sgmp_bench.seeds import Purpose, episode_seed

CURVE_FIELDS = tuple(CURVE)


class TrainingInterrupted(KeyboardInterrupt):
    """Raised after the checkpoint is written when SIGINT or SIGTERM arrives."""


class AgentPolicy:
    """A trained agent behind the evaluation runner's Policy interface (greedy actions)."""

    def __init__(self, agent):
        self.agent = agent
        self.name = agent.name

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs, env=None):
        return self.agent.act(obs, explore=False)[0]


def make_agent(
    name: str,
    n_points: int,
    hyper: dict[str, Any],
    seed: int,
    device: str = "cpu",
    task_defaults: dict[str, Any] | None = None,
):
    """An agent whose options are, lowest first: Hyper's, the agent's `default_hyper`, the
    task's `agent_defaults()` (`task_defaults`), then `hyper` (the suite's agent_options)."""
    from sgmp_bench.hyper import Hyper

    cls = registry.resolve("policy", name)
    merged = {**getattr(cls, "default_hyper", {}), **(task_defaults or {}), **hyper}
    return cls(n_points, Hyper.from_dict(merged), seed=seed, device=device)


def evaluate_agent(
    agent,
    env,
    episodes: int,
    seed0: int,
    desc: str = "evaluate",
    progress: str = "off",
    purpose: Purpose = "evaluation",
) -> dict[str, float]:
    """Success (with its Wilson interval) and mean return over the held-out episodes seed0,
    seed0 + 1, ... of `purpose` (sgmp_bench.seeds: "evaluation", the final one, or "validation",
    the learning curve's); `progress` a mode of sgmp_bench.experiments.progress, the bar
    labelled `desc`."""
    from sgmp_bench.experiments.evaluation import run_episode

    pol = AgentPolicy(agent)
    bar = progress_bar(episodes, desc, progress, parts=1)  # as lines: one when done
    recs = []
    for j in range(episodes):
        recs.append(run_episode(env, pol, episode_seed(purpose, seed0 + j)))
        bar.update(1)
    bar.close()
    s = sum(r["success"] for r in recs)
    lo, hi = wilson_interval(s, episodes)
    return {
        "success_rate": s / episodes,
        "ci_lo": lo,
        "ci_hi": hi,
        "mean_return": float(np.mean([r["return"] for r in recs])),
    }


def _damaged(path: Path, exc: BaseException, run_dir: Path) -> RunError:
    why = (str(exc).splitlines() or [""])[0]  # torch's are paragraphs: the first sentences
    why = why if len(why) <= 160 else why[:157] + "..."
    return RunError(
        f"{path} is damaged ({type(exc).__name__}: {why}); delete {run_dir} to train that "
        "trial again"
    )


def save_checkpoint(run_dir: Path, step: int, state: dict[str, Any], buffer) -> None:
    """checkpoints/step-<n>/{state.pt, buffer.npz}, then checkpoints/latest -> it, then the
    older ones removed: whatever fails (a full disk, a kill), `latest` names a complete one."""
    import shutil

    root = run_dir / "checkpoints"
    root.mkdir(exist_ok=True)
    name = f"step-{step:09d}"
    final = root / name
    work = root / f".{name}.tmp"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    try:
        save_tensors(state, work / "state.pt")
        guarded_write(work / "buffer.npz", buffer.save)
        if final.exists():
            shutil.rmtree(final)
        os.replace(work, final)
        guarded_write(root / "latest", lambda tmp: tmp.write_text(name + "\n"))
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    for old in root.iterdir():
        if old.name != name and old.name.startswith("step-"):
            shutil.rmtree(old, ignore_errors=True)


def _checkpoint_named(latest: Path) -> Path:
    """The checkpoint folder that checkpoints/latest names, or a RunError saying how to go on."""
    steps = sorted(p.name for p in latest.parent.glob("step-*") if p.is_dir())
    fix = "delete it to train the trial from the start"
    if steps:
        fix = f"write {steps[-1]} into it to resume from that checkpoint, or {fix}"
    data = read_bytes(latest, "checkpoint pointer", fix, limit=64)
    name = data.decode("ascii", "replace").strip()
    if not re.fullmatch(r"step-[0-9]+", name):
        why = f"{data[:40]!r} is not the name of a checkpoint folder, step-<n>"
        raise damaged(latest, "checkpoint pointer", why, fix)
    return latest.parent / name


# what a checkpoint's state.pt holds (train_agent's `checkpoint`), checked when it is read
STATE = {
    "agent": dict,
    "step": int,
    "episodes": int,
    "wall_s": (int, float),
    "rng": dict,
    "running?": list,
    "usage?": dict,
}


def load_checkpoint(run_dir: Path, buffer, agent=None) -> dict[str, Any] | None:
    """The newest complete checkpoint's state (`buffer` filled from it, and `agent`'s weights
    when given); None when there is none. Run folders of earlier versions (checkpoint.pt +
    buffer.npz at the top) are read too."""
    import torch

    latest = run_dir / "checkpoints" / "latest"
    if latest.exists():
        folder = _checkpoint_named(latest)
        state_path, buf_path = folder / "state.pt", folder / "buffer.npz"
    elif (run_dir / "checkpoint.pt").exists():
        state_path, buf_path = run_dir / "checkpoint.pt", run_dir / "buffer.npz"
    else:
        return None
    for path in (state_path, buf_path):
        if not path.exists():
            raise _damaged(path, FileNotFoundError("missing"), run_dir)
    try:
        # tensors and plain containers only: a pickle that would run code is refused
        state = torch.load(state_path, weights_only=True)
    except Exception as exc:  # torch raises RuntimeError, EOFError, pickle errors, ...
        raise _damaged(state_path, exc, run_dir) from None
    why = schema_problem(state, {**STATE, "torch_rng": torch.Tensor})
    try:
        if why:
            raise ValueError(why)
        if agent is not None:
            agent.load_state_dict(state["agent"])
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:  # another agent's weights
        raise _damaged(state_path, exc, run_dir) from None
    try:
        buffer.load(buf_path)
    except Exception as exc:  # numpy raises BadZipFile, ValueError, EOFError, KeyError, ...
        raise _damaged(buf_path, exc, run_dir) from None
    return state


def check_trial(run_dir: Path, config: dict[str, Any] | None) -> None:
    """Refuse a run folder trained with another configuration than `config` (trial.json); write
    trial.json when there is none. None: nothing to check (direct calls without a suite)."""
    if config is None:
        return
    path = run_dir / "trial.json"
    fp = fingerprint(config)
    if path.exists():
        from sgmp_bench.experiments.rundir import TRIAL, describe_difference, read_json

        stored = read_json(path, "trial record", TRIAL)
        if stored.get("fingerprint") == fp:
            return
        config = json.loads(json.dumps(config))
        if trains_further(stored.get("config"), config):  # more steps: trained on from here
            write_json_atomic(path, {"fingerprint": fp, "config": config})
            (run_dir / "done.json").unlink(missing_ok=True)  # not done until the new end
            return
        diff = describe_difference(stored.get("config"), config)
        raise RunError(
            f"{run_dir} was trained with another configuration ({diff}); use a new run "
            "folder, or delete this trial to train it again"
        )
    write_json_atomic(path, {"fingerprint": fp, "config": config})


def _plain(obj: Any) -> Any:
    """JSON's containers and scalars only: what a weights_only load reads back."""
    return json.loads(json.dumps(obj))


def _read_curve(path: Path, upto: int) -> list[dict]:
    if not path.exists():
        return []
    rows = read_csv(path, "learning curve", CURVE, CURVE_FIX)
    return [r for r in rows if r["step"] <= upto]


def _write_curve(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in CURVE_FIELDS})
    os.replace(tmp, path)


def train_agent(
    agent_name: str,
    make_env: Callable[[], Any],
    cfg: TrainOptions,
    run_dir: Path,
    hyper: dict[str, Any] | None = None,
    seed: int = 0,
    device: str = "cpu",
    resume: bool = False,
    progress: bool | str = True,
    config: dict[str, Any] | None = None,
    demo_cache: Path | None = None,
    env_processes: bool = True,
):
    """Train one agent with one seed on the env `make_env` builds; returns the trained agent.
    `cfg` is a suite's `train:` block (its backend, seeds, device, threads and workers are the
    caller's business). `progress`: True (a bar on a terminal, lines elsewhere), False, or a
    mode of sgmp_bench.experiments.progress ("lines" in parallel workers). `config`: the trial's
    resolved configuration; a run folder trained with another one is refused (RunError).
    `demo_cache`: a folder where the oracle's demonstration episodes are played once and shared
    with other trials (None: played for this one). `cfg.envs` > 1 collects from that many envs,
    each in a worker process (`env_processes`; False: all in this process, the same results)."""
    import torch
    from torch.utils.tensorboard import SummaryWriter

    from policies.common import ReplayBuffer, mixed_sample, obs_arrays

    run_dir.mkdir(parents=True, exist_ok=True)
    check_trial(run_dir, config)
    from sgmp_bench.experiments.envpool import EnvPool

    n_envs = cfg.envs
    pool = EnvPool(make_env, n_envs, processes=env_processes)
    agent = make_agent(agent_name, pool.n_points, hyper or {}, seed, device, pool.agent_defaults)
    # each observation's geometry for the buffer, computed where its env runs
    pool.set_post(functools.partial(obs_arrays, cfg=agent.cfg))
    buffer = ReplayBuffer(min(cfg.buffer_size, max(cfg.steps, 1)), agent.cont_dim)
    rng = np.random.default_rng(seed)
    step, episodes, wall0, pending_updates = 0, 0, 0.0, 0.0
    usage: Counter[str] = Counter()
    running: list[dict | None] = [None] * n_envs  # the episodes in progress at a checkpoint
    curve_path = run_dir / "curve.csv"
    state = load_checkpoint(run_dir, buffer, agent) if resume else None
    if state is not None:
        step, episodes, wall0 = state["step"], state["episodes"], state["wall_s"]
        pending_updates = state.get("pending_updates", 0.0)
        usage.update(state.get("usage", {}))
        running = state.get("running", [None] * n_envs)
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
    elif resume:
        buffer = ReplayBuffer(buffer.capacity, agent.cont_dim)  # nothing to resume: start over
    demos, demo_opts = None, cfg.demos
    if demo_opts.episodes:
        from sgmp_bench.experiments.demos import load_or_collect

        demos, _ = load_or_collect(
            run_dir, make_env, agent, demo_opts, cfg.truncation, shared=demo_cache
        )
    # what was written after the checkpoint is cut: it is done again from there
    read_jsonl(
        run_dir / "train_episodes.jsonl", TRAIN_EPISODE, keep=lambda r: r["episode"] < episodes
    )
    curve = _read_curve(curve_path, upto=step) if state is not None else []
    # on a resume, TensorBoard hides what the interrupted attempt logged after the checkpoint:
    # every step-`step` point was logged before the checkpoint was written, so events from
    # step + 1 on are redone (from 0 when no checkpoint was reached)
    purge = None
    if resume and (run_dir / "tb").exists():
        purge = step + 1 if state is not None else 0
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=purge)
    if not step:  # the resolved configuration, once per run
        config = {
            "agent": agent_name,
            "seed": seed,
            "hyper": asdict(agent.hp),
            "train": asdict(cfg),
        }
        writer.add_text("config", "```\n" + json.dumps(config, indent=2, default=str) + "\n```", 0)
    eval_env = None
    stop = {"signal": None}
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def on_signal(signum, frame):
        stop["signal"] = signum

    for s in previous:
        signal.signal(s, on_signal)

    def evaluate_row() -> None:
        """The learning curve's point at this step: held-out validation episodes."""
        nonlocal eval_env
        eval_env = eval_env or make_env()
        row = evaluate_agent(
            agent,
            eval_env,
            cfg.eval_episodes,
            cfg.eval_seed,
            desc=f"evaluate {agent_name} s{seed} at step {step}",
            progress=mode,
            purpose="validation",
        )
        row.update(step=step, episodes=episodes, wall_s=wall0 + time.perf_counter() - t_start)
        curve.append(row)
        _write_curve(curve_path, curve)
        writer.add_scalar("eval/success_rate", row["success_rate"], step)
        writer.add_scalar("eval/mean_return", row["mean_return"], step)
        total = sum(usage.values()) or 1
        for name in PRIMITIVE_NAMES:
            writer.add_scalar(f"usage/{name}", usage[name] / total, step)
        usage.clear()
        bar.set_postfix(held_out_success=f"{row['success_rate']:.2f}")

    def checkpoint() -> None:
        nonlocal saved_at
        state = {
            # each env's episode in progress (none with one env: its checkpoints fall on
            # episode ends), replayed from its seed and actions on resume
            "running": [None if e is None else _plain(e) for e in eps],
            "agent": agent.state_dict(),
            "step": step,
            "episodes": episodes,
            "wall_s": wall0 + time.perf_counter() - t_start,
            "rng": rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "pending_updates": pending_updates,
            "usage": dict(usage),
            "agent_name": agent_name,
        }
        save_checkpoint(run_dir, step, state, buffer)
        saved_at = step

    def sample():
        if demos is None:
            return buffer.sample(agent.hp.batch_size, rng, agent.device)
        return mixed_sample(buffer, demos, agent.hp.batch_size, demo_opts.ratio, rng, agent.device)

    def log_losses(losses: dict[str, float]) -> None:
        if agent.updates % 50 == 0:
            for k, v in losses.items():
                writer.add_scalar("q/mean_taken" if k == "q_mean" else f"loss/{k}", v, step)

    t_start = time.perf_counter()
    checkpoint_due = False
    saved_at = step
    mode = {True: "auto", False: "off"}.get(progress, progress)
    bar = progress_bar(cfg.steps, f"train {agent_name} s{seed}", mode, initial=step)
    obs: list[dict | None] = [None] * n_envs  # each env's observation (None: to reset)
    obs_a: list[dict | None] = [None] * n_envs
    eps: list[dict | None] = [None] * n_envs  # each env's episode record and its actions
    ep_log = open(run_dir / "train_episodes.jsonl", "a")  # one line per training episode

    def replay(i: int, e: dict) -> None:
        """Env i back where a checkpoint left it: its episode reset from its seed and stepped
        through the actions taken since (an engine's state cannot be saved; an episode depends
        only on its seed and its actions)."""
        o, _, arr = pool.reset(i, e["seed"])
        for a in e["actions"]:
            act = {"primitive": a[0], "point": a[1], "params": np.asarray(a[2], np.float32)}
            o, _, terminated, truncated, _, arr = pool.step({i: act})[i]
            if terminated or truncated:
                raise RunError(
                    f"{run_dir}: env {i}'s episode (seed {e['seed']}) ended while it was "
                    "replayed from the checkpoint: the engine is not deterministic here; "
                    "delete the trial to train it again"
                )
        obs[i], obs_a[i], eps[i] = o, arr, e

    try:
        for i, e in enumerate(running):
            if e is not None:
                replay(i, e)
        if demos is not None and state is None and demo_opts.pretrain:
            # updates on the demonstrations alone, before the first step (no checkpoint falls
            # inside: an interrupted pretraining starts again, from the same random state)
            pre = progress_bar(demo_opts.pretrain, f"pretrain {agent_name} s{seed}", mode)
            for _ in range(demo_opts.pretrain):
                log_losses(
                    agent.update(
                        mixed_sample(None, demos, agent.hp.batch_size, 1.0, rng, agent.device)
                    )
                )
                pre.update(1)
                if stop["signal"] is not None:
                    pre.close()
                    raise TrainingInterrupted(
                        f"stopped by signal {stop['signal']} while pretraining on the "
                        "demonstrations (it starts again); resume with --resume"
                    )
            pre.close()
            evaluate_row()
        while step < cfg.steps:
            # one round: every env (the first ones, at the very end) takes one step; all act
            # on their observations first, then step together (in parallel in workers)
            active = range(min(n_envs, cfg.steps - step))
            for i in active:
                if obs[i] is None:
                    started = episodes + sum(e is not None for e in eps)
                    ep_seed = episode_seed("training", started, stream=seed)
                    obs[i], reset_info, obs_a[i] = pool.reset(i, ep_seed)
                    eps[i] = {
                        "episode": started,
                        "seed": ep_seed,
                        "start_step": step,
                        "return": 0.0,
                    }
                    if "randomization" in reset_info:
                        eps[i]["randomization"] = reset_info["randomization"]
                    eps[i]["actions"] = []
            acts: dict[int, tuple[dict, np.ndarray]] = {}
            learned = []
            for j, i in enumerate(active):
                if step + j < cfg.random_steps:
                    acts[i] = agent.random_action(obs[i])
                else:
                    learned.append(i)
            if learned:
                batch = agent.act_batch(
                    [obs[i] for i in learned], explore=True, arrays=[obs_a[i] for i in learned]
                )
                acts.update(zip(learned, batch, strict=True))
            results = pool.step({i: acts[i][0] for i in active})
            for i in active:
                action, cont = acts[i]
                next_obs, reward, terminated, truncated, info, next_a = results[i]
                done = terminated or (truncated and cfg.truncation == "terminal")
                buffer.add(
                    obs_a[i], action["primitive"], action["point"], cont, reward, done, next_a
                )
                usage[PRIMITIVE_NAMES[action["primitive"]]] += 1
                step += 1
                bar.update(1)
                obs[i], obs_a[i] = next_obs, next_a
                e = eps[i]
                e["return"] += float(reward)
                e["actions"].append(
                    [
                        int(action["primitive"]),
                        int(action["point"]),
                        np.asarray(action["params"], np.float32).tolist(),
                    ]
                )
                if terminated or truncated:
                    rec = {k: v for k, v in e.items() if k != "actions"}
                    rec.update(steps=len(e["actions"]), success=bool(info["success"]))
                    ep_log.write(json.dumps(rec) + "\n")
                    ep_log.flush()
                    writer.add_scalar("train/episode_return", rec["return"], step)
                    writer.add_scalar("train/episode_success", float(rec["success"]), step)
                    obs[i], eps[i] = None, None
                    episodes += 1
                if step >= cfg.random_steps and buffer.size >= agent.hp.batch_size:
                    pending_updates += cfg.updates_per_step
                    while pending_updates >= 1.0:
                        pending_updates -= 1.0
                        log_losses(agent.update(sample()))
                if step % cfg.eval_every == 0 or step == cfg.steps:
                    evaluate_row()
                checkpoint_due = checkpoint_due or step % cfg.checkpoint_every == 0
            # with one env, checkpoints fall on episode ends: a resumed run starts the episode
            # an uninterrupted one would; with several, at the end of a round, the episodes in
            # progress replayed on resume
            at_rest = n_envs > 1 or obs[0] is None
            if at_rest and (checkpoint_due or stop["signal"] is not None):
                checkpoint()
                checkpoint_due = False
                if stop["signal"] is not None:
                    raise TrainingInterrupted(
                        f"stopped by signal {stop['signal']} at step {step}; resume with --resume"
                    )
        if saved_at != step:
            checkpoint()
        save_tensors(agent.state_dict(), run_dir / "agent.pt")
        write_json_atomic(run_dir / "done.json", {"step": step, "episodes": episodes})
    finally:
        ep_log.close()
        bar.close()
        writer.close()
        for s, h in previous.items():
            signal.signal(s, h)
        pool.close()
        if eval_env is not None:
            eval_env.close()
    return agent


def load_trained(
    agent_name: str,
    run_dir: Path,
    n_points: int,
    hyper: dict[str, Any],
    seed: int,
    device: str = "cpu",
):
    """The agent saved by a finished `train_agent` run, with the options it was trained with
    (saved with it: the task's defaults included); `hyper` is used for older saves without."""
    import torch

    path = run_dir / "agent.pt"
    try:  # tensors and plain containers only: a pickle that would run code is refused
        state = torch.load(path, weights_only=True)
    except FileNotFoundError:
        raise RunError(f"{path} is missing: {run_dir} is not a finished training run") from None
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError, ...
        raise _damaged(path, exc, run_dir) from None
    if not isinstance(state, dict) or not {"actor", "critic"} <= set(state):
        raise _damaged(path, ValueError("not an agent's state (actor, critic)"), run_dir)
    agent = make_agent(agent_name, n_points, state.get("hyper", hyper), seed, device)
    try:
        agent.load_state_dict(state)
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:  # another agent's weights
        raise RunError(
            f"{path} does not hold a {agent_name} agent for {n_points} points "
            f"({type(exc).__name__}: {str(exc)[:300]}); point the suite at that agent's run"
        ) from None
    return agent
