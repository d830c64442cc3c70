"""Demonstrations for the learning agents (`train.demos`): the task's scripted oracle plays
episodes on the training engine, and its successful ones are stored as transitions in the
agent's own action layout (`TD3Agent.encode_action`), in a replay buffer of their own.

The oracle acts through the same primitive interface as the agents (a primitive, a point of the
observation, five parameters), so a demonstration is a transition the agent could have made.
Episodes are seeded from the demonstration block of `sgmp_bench.seeds`, disjoint from training
and from both evaluations. They depend on the env and the demonstration options, not on the
agent: they are played once per run into a shared folder (`play`; raw.npz with raw.json; a
trial that needs them while another plays them waits for it) and encoded for each agent
(`encode`).
Each trial's encoded buffer is written to its folder (demos.npz, with demos.json saying what it
holds) and read back on resume: playing is deterministic, but not free.
"""

from __future__ import annotations

import fcntl
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from sgmp_bench import registry
from sgmp_bench.experiments.rundir import (
    DEMOS,
    RunError,
    check_npz,
    guarded_write,
    read_json,
    write_json_atomic,
)
from sgmp_bench.experiments.suite import DemoOptions
from sgmp_bench.primitives import PRIMITIVE_NAMES
from sgmp_bench.seeds import episode_seed


def play(env, opts: DemoOptions) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(transitions, stats): the successful episodes among `opts.episodes` oracle episodes on
    `env`, as flat arrays (obs_<key>, next_<key>, primitive, point, params, reward, terminated,
    truncated), one row a step."""
    policy = registry.resolve("policy", "scripted")(seed=opts.seed)
    rows: list[dict[str, Any]] = []
    usage: Counter[str] = Counter()
    successes, faults = 0, 0
    for j in range(opts.episodes):
        seed = episode_seed("demonstration", j, stream=opts.seed)
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        episode, done, info = [], False, {}
        while not done:
            action = policy.act(obs, env)
            next_obs, reward, terminated, truncated, info = env.step(action)
            # every entry of the observation: an agent reads what its options say (a subset
            # stored here once dropped hand_pose, and goal_features read zeros at demo rows)
            row = {f"obs_{k}": v for k, v in obs.items()}
            row.update({f"next_{k}": v for k, v in next_obs.items()})
            row.update(
                primitive=int(action["primitive"]),
                point=int(action["point"]),
                params=np.asarray(action["params"], np.float32),
                reward=float(reward),
                terminated=bool(terminated),
                truncated=bool(truncated),
            )
            episode.append(row)
            obs = next_obs
            done = terminated or truncated
        faults += info.get("sim_error") is not None
        if info.get("success"):
            successes += 1
            rows += episode
            usage.update(PRIMITIVE_NAMES[r["primitive"]] for r in episode)
    if not rows:
        raise RunError(
            f"the oracle solved none of {opts.episodes} demonstration episodes: nothing to "
            "learn from (raise train.demos.episodes, or check the task on this engine)"
        )
    arrays = {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]}
    stats = {
        "episodes": opts.episodes,
        "successful": successes,
        "transitions": len(rows),
        "sim_errors": faults,
        "primitives": dict(usage),
        "seed": opts.seed,
    }
    return arrays, stats


def encode(arrays: dict[str, np.ndarray], agent, truncation: str = "bootstrap"):
    """The played transitions as a replay buffer for `agent`, in its own action layout
    (`encode_action`). `truncation` as the training loop's (a time-limit end is stored as
    terminal only for "terminal")."""
    from policies.common import obs_arrays

    n = len(arrays["reward"])
    buffer = agent.new_buffer(n)
    for t in range(n):
        obs = {k[4:]: v[t] for k, v in arrays.items() if k.startswith("obs_")}
        nxt = {k[5:]: v[t] for k, v in arrays.items() if k.startswith("next_")}
        k, i = int(arrays["primitive"][t]), int(arrays["point"][t])
        action = {"primitive": k, "point": i, "params": arrays["params"][t]}
        done = bool(arrays["terminated"][t]) or (
            bool(arrays["truncated"][t]) and truncation in ("terminal", "failure")
        )
        cont = agent.encode_action(obs, action)
        buffer.add(
            obs_arrays(obs, agent.cfg),
            k,
            i,
            cont,
            float(arrays["reward"][t]),
            done,
            obs_arrays(nxt, agent.cfg),
            ended=bool(arrays["terminated"][t]) or bool(arrays["truncated"][t]),
            failed=bool(arrays["truncated"][t]) and truncation == "failure",
        )
    return buffer


def collect(env, agent, opts: DemoOptions, truncation: str = "bootstrap"):
    """(buffer, stats): `play` then `encode`, for one agent."""
    arrays, stats = play(env, opts)
    return encode(arrays, agent, truncation), stats


def _played(shared: Path, make_env, opts: DemoOptions) -> tuple[dict[str, np.ndarray], dict]:
    """The raw oracle episodes in `shared` (raw.npz, raw.json), played there first when no
    trial has: a lock file makes a second trial wait for the first rather than play again."""
    shared.mkdir(parents=True, exist_ok=True)
    path, meta = shared / "raw.npz", shared / "raw.json"
    with open(shared / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes (or the process dies)
        if not (path.exists() and meta.exists()):
            env = make_env()
            try:
                arrays, stats = play(env, opts)
            finally:
                env.close()

            def write(tmp: Path) -> None:
                with open(tmp, "wb") as f:
                    np.savez(f, **arrays)

            guarded_write(path, write)
            write_json_atomic(meta, stats)
    stats = read_json(meta, "demonstration record", DEMOS)
    try:
        check_npz(path, stats["transitions"])  # every array holds one row per transition
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # numpy raises BadZipFile, ValueError, KeyError, ...
        raise RunError(
            f"{path} is damaged ({type(exc).__name__}: {exc}); delete {shared} to play the "
            "demonstrations again"
        ) from None
    return arrays, stats


def load_or_collect(
    run_dir: Path, make_env, agent, opts: DemoOptions, truncation: str, shared: Path | None = None
):
    """The trial's demonstration buffer: read from run_dir/demos.npz when an earlier attempt
    wrote it, else encoded from the raw episodes in `shared` (played there once per run; None:
    played for this trial alone) and written there."""
    path, meta = run_dir / "demos.npz", run_dir / "demos.json"
    if path.exists() and meta.exists():
        stats: dict[str, Any] = read_json(meta, "demonstration record", DEMOS)
        buffer = agent.new_buffer(stats["transitions"])
        try:
            buffer.load(path)  # at most `transitions` rows, checked before it is read
        except Exception as exc:  # numpy raises BadZipFile, ValueError, KeyError, ...
            raise RunError(
                f"{path} is damaged ({type(exc).__name__}: {exc}); delete it (and demos.json) "
                "to collect the demonstrations again"
            ) from None
        return buffer, stats
    if shared is None:
        env = make_env()
        try:
            arrays, stats = play(env, opts)
        finally:
            env.close()
    else:
        arrays, stats = _played(shared, make_env, opts)
    buffer = encode(arrays, agent, truncation)
    guarded_write(path, buffer.save)
    write_json_atomic(meta, stats)
    return buffer, stats
