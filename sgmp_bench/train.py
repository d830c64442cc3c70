"""The off-policy training loop shared by the four learning agents (readable top to bottom).

Per run folder: checkpoint.pt (networks, optimisers, counters, RNG states) and buffer.npz (the
replay buffer) at every `checkpoint_every` steps and on SIGINT/SIGTERM; curve.csv (success versus
environment steps on held-out seeds) and curve.png; tb/ (TensorBoard: losses, Q, success rate,
primitive usage); agent.pt and done.json when finished. `train_agent(..., resume=True)`
continues from the last checkpoint on the same curve. torch is imported here lazily: the core
stays importable without it.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from sgmp_bench import registry
from sgmp_bench.primitives import PRIMITIVE_NAMES
from sgmp_bench.progress import bar as progress_bar
from sgmp_bench.stats import wilson_interval
from sgmp_bench.suite import TrainOptions

CURVE_FIELDS = ("step", "episodes", "success_rate", "ci_lo", "ci_hi", "mean_return", "wall_s")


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
    agent, env, episodes: int, seed0: int, desc: str = "evaluate", progress: str = "off"
) -> dict[str, float]:
    """Success (with its Wilson interval) and mean return over held-out seeds seed0, seed0+1, ...;
    `progress` a mode of sgmp_bench.progress, the bar labelled `desc`."""
    from sgmp_bench.evaluate import run_episode

    pol = AgentPolicy(agent)
    bar = progress_bar(episodes, desc, progress, parts=1)  # as lines: one when done
    recs = []
    for j in range(episodes):
        recs.append(run_episode(env, pol, seed0 + j))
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


def _save_atomic(obj: Any, path: Path) -> None:
    import torch

    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def plot_curve(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    x = [r["step"] for r in rows]
    ax.plot(x, [r["success_rate"] for r in rows], marker="o")
    ax.fill_between(x, [r["ci_lo"] for r in rows], [r["ci_hi"] for r in rows], alpha=0.25)
    ax.set(xlabel="environment steps", ylabel="success rate", ylim=(-0.02, 1.02), title=title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _read_curve(path: Path, upto: int) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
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
):
    """Train one agent with one seed on the env `make_env` builds; returns the trained agent.
    `cfg` is a suite's `train:` block (its backend, seeds, device, threads and workers are the
    caller's business). `progress`: True (a bar on a terminal, lines elsewhere), False, or a
    mode of sgmp_bench.progress ("lines" in parallel workers)."""
    import torch
    from torch.utils.tensorboard import SummaryWriter

    from policies.common import ReplayBuffer, obs_arrays

    run_dir.mkdir(parents=True, exist_ok=True)
    env = make_env()
    task_defaults = env.task.agent_defaults() if env.task is not None else {}  # toy env: none
    agent = make_agent(agent_name, env.n_points, hyper or {}, seed, device, task_defaults)
    buffer = ReplayBuffer(min(cfg.buffer_size, max(cfg.steps, 1)), agent.cont_dim)
    rng = np.random.default_rng(seed)
    step, episodes, wall0 = 0, 0, 0.0
    ckpt, buf_path, curve_path = (
        run_dir / "checkpoint.pt",
        run_dir / "buffer.npz",
        run_dir / "curve.csv",
    )
    if resume and ckpt.exists():
        state = torch.load(ckpt, weights_only=False)
        agent.load_state_dict(state["agent"])
        step, episodes, wall0 = state["step"], state["episodes"], state["wall_s"]
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        buffer.load(buf_path)
    curve = _read_curve(curve_path, upto=step)
    writer = SummaryWriter(str(run_dir / "tb"), purge_step=step if step else None)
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

    def checkpoint() -> None:
        buffer.save(buf_path)
        _save_atomic(
            {
                "agent": agent.state_dict(),
                "step": step,
                "episodes": episodes,
                "wall_s": wall0 + time.perf_counter() - t_start,
                "rng": rng.bit_generator.state,
                "torch_rng": torch.get_rng_state(),
                "agent_name": agent_name,
            },
            ckpt,
        )

    t_start = time.perf_counter()
    usage: Counter[str] = Counter()
    pending_updates = 0.0
    mode = {True: "auto", False: "off"}.get(progress, progress)
    bar = progress_bar(cfg.steps, f"train {agent_name} s{seed}", mode, initial=step)
    obs = None
    ep_log = open(run_dir / "train_episodes.jsonl", "a")  # one line per training episode
    try:
        while step < cfg.steps:
            if obs is None:
                ep_seed = seed * 1_000_003 + episodes
                obs, reset_info = env.reset(seed=ep_seed)
                obs_a = obs_arrays(obs, agent.cfg)
                ep = {"episode": episodes, "seed": ep_seed, "start_step": step, "return": 0.0}
                if "randomization" in reset_info:
                    ep["randomization"] = reset_info["randomization"]
            if step < cfg.random_steps:
                action, cont = agent.random_action(obs)
            else:
                action, cont = agent.act(obs, explore=True)
            next_obs, reward, terminated, truncated, info = env.step(action)
            next_a = obs_arrays(next_obs, agent.cfg)
            done = terminated or (truncated and cfg.truncation == "terminal")
            buffer.add(obs_a, action["primitive"], action["point"], cont, reward, done, next_a)
            usage[PRIMITIVE_NAMES[action["primitive"]]] += 1
            step += 1
            bar.update(1)
            obs, obs_a = next_obs, next_a
            ep["return"] += float(reward)
            if terminated or truncated:
                ep.update(steps=step - ep["start_step"], success=bool(info["success"]))
                ep_log.write(json.dumps(ep) + "\n")
                ep_log.flush()
                writer.add_scalar("train/episode_return", ep["return"], step)
                writer.add_scalar("train/episode_success", float(ep["success"]), step)
                obs = None
                episodes += 1
            if step >= cfg.random_steps and buffer.size >= agent.hp.batch_size:
                pending_updates += cfg.updates_per_step
                while pending_updates >= 1.0:
                    pending_updates -= 1.0
                    losses = agent.update(buffer.sample(agent.hp.batch_size, rng, agent.device))
                    if agent.updates % 50 == 0:
                        for k, v in losses.items():
                            tag = "q/mean_taken" if k == "q_mean" else f"loss/{k}"
                            writer.add_scalar(tag, v, step)
            if step % cfg.eval_every == 0 or step == cfg.steps:
                eval_env = eval_env or make_env()
                row = evaluate_agent(
                    agent,
                    eval_env,
                    cfg.eval_episodes,
                    cfg.eval_seed,
                    desc=f"evaluate {agent_name} s{seed} at step {step}",
                    progress=mode,
                )
                row.update(
                    step=step, episodes=episodes, wall_s=wall0 + time.perf_counter() - t_start
                )
                curve.append(row)
                _write_curve(curve_path, curve)
                plot_curve(curve, run_dir / "curve.png", f"{agent_name} seed {seed}")
                writer.add_scalar("eval/success_rate", row["success_rate"], step)
                writer.add_scalar("eval/mean_return", row["mean_return"], step)
                total = sum(usage.values()) or 1
                for name in PRIMITIVE_NAMES:
                    writer.add_scalar(f"usage/{name}", usage[name] / total, step)
                usage.clear()
                bar.set_postfix(held_out_success=f"{row['success_rate']:.2f}")
            if step % cfg.checkpoint_every == 0:
                checkpoint()
            if stop["signal"] is not None:
                checkpoint()
                raise TrainingInterrupted(
                    f"stopped by signal {stop['signal']} at step {step}; resume with --resume"
                )
        checkpoint()
        _save_atomic(agent.state_dict(), run_dir / "agent.pt")
        (run_dir / "done.json").write_text(json.dumps({"step": step, "episodes": episodes}))
    finally:
        ep_log.close()
        bar.close()
        writer.close()
        for s, h in previous.items():
            signal.signal(s, h)
        env.close()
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

    state = torch.load(run_dir / "agent.pt", weights_only=False)
    agent = make_agent(agent_name, n_points, state.get("hyper", hyper), seed, device)
    agent.load_state_dict(state)
    return agent
