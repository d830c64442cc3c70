"""Demonstrations for the learning agents (`train.demos`): the task's scripted oracle plays
episodes on the training engine, and its successful ones are stored as transitions in the
agent's own action layout (`TD3Agent.encode_action`), in a replay buffer of their own.

The oracle acts through the same primitive interface as the agents (a primitive, a point of the
observation, five parameters), so a demonstration is a transition the agent could have made.
Episodes are seeded from the demonstration block of `sgmp_bench.seeds`, disjoint from training
and from both evaluations. The buffer is written to the trial's folder once (demos.npz, with
demos.json saying what it holds) and read back on resume: collecting is deterministic, but not
free.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from sgmp_bench import registry
from sgmp_bench.experiments.rundir import RunError, guarded_write, read_json, write_json_atomic
from sgmp_bench.experiments.suite import DemoOptions
from sgmp_bench.primitives import PRIMITIVE_NAMES
from sgmp_bench.seeds import episode_seed


def collect(env, agent, opts: DemoOptions, truncation: str = "bootstrap"):
    """(buffer, stats): the successful episodes among `opts.episodes` oracle episodes on `env`,
    as transitions for `agent`. `truncation` as the training loop's (a time-limit end stored as
    terminal only for "terminal")."""
    from policies.common import ReplayBuffer, obs_arrays

    policy = registry.resolve("policy", "scripted")(seed=opts.seed)
    kept: list[tuple] = []
    usage: Counter[str] = Counter()
    successes, faults = 0, 0
    for j in range(opts.episodes):
        seed = episode_seed("demonstration", j, stream=opts.seed)
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        episode, done, info = [], False, {}
        obs_a = obs_arrays(obs, agent.cfg)
        while not done:
            action = policy.act(obs, env)
            cont = agent.encode_action(obs, action)
            next_obs, reward, terminated, truncated, info = env.step(action)
            next_a = obs_arrays(next_obs, agent.cfg)
            stored_done = terminated or (truncated and truncation == "terminal")
            k, i = int(action["primitive"]), int(action["point"])
            episode.append((obs_a, k, i, cont, float(reward), stored_done, next_a))
            obs, obs_a = next_obs, next_a
            done = terminated or truncated
        faults += info.get("sim_error") is not None
        if info.get("success"):
            successes += 1
            kept += episode
            usage.update(PRIMITIVE_NAMES[t[1]] for t in episode)
    if not kept:
        raise RunError(
            f"the oracle solved none of {opts.episodes} demonstration episodes: nothing to "
            "learn from (raise train.demos.episodes, or check the task on this engine)"
        )
    buffer = ReplayBuffer(len(kept), agent.cont_dim)
    for t in kept:
        buffer.add(*t)
    stats = {
        "episodes": opts.episodes,
        "successful": successes,
        "transitions": len(kept),
        "sim_errors": faults,
        "primitives": dict(usage),
        "seed": opts.seed,
    }
    return buffer, stats


def load_or_collect(run_dir: Path, make_env, agent, opts: DemoOptions, truncation: str):
    """The trial's demonstration buffer: read from run_dir/demos.npz when an earlier attempt
    wrote it, else collected (`collect`) and written there."""
    from policies.common import ReplayBuffer

    path, meta = run_dir / "demos.npz", run_dir / "demos.json"
    if path.exists() and meta.exists():
        stats: dict[str, Any] = read_json(meta, "demonstration record")
        buffer = ReplayBuffer(int(stats.get("transitions", 0)), agent.cont_dim)
        try:
            buffer.load(path)
        except Exception as exc:  # numpy raises BadZipFile, ValueError, KeyError, ...
            raise RunError(
                f"{path} is damaged ({type(exc).__name__}: {exc}); delete it (and demos.json) "
                "to collect the demonstrations again"
            ) from None
        return buffer, stats
    env = make_env()
    try:
        buffer, stats = collect(env, agent, opts, truncation)
    finally:
        env.close()
    guarded_write(path, buffer.save)
    write_json_atomic(meta, stats)
    return buffer, stats
