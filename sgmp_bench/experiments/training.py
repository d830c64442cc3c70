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
The loop itself is `_Trial`'s, one method per part: collection (N envs), learning (the agent on
its device), evaluation, checkpointing.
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
    MAX_TENSOR_FILE_BYTES,
    TRAIN_EPISODE,
    RunError,
    check_size,
    damaged,
    fingerprint,
    guarded_write,
    read_bytes,
    read_curve,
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


class _Valued(AgentPolicy):
    """AgentPolicy that also records the first critic's Q of each action it takes."""

    def __init__(self, agent):
        super().__init__(agent)
        self.q: list[list[float]] = []  # per episode

    def reset(self, seed: int | None = None) -> None:
        self.q.append([])

    def act(self, obs, env=None):
        from policies.common import obs_arrays

        arrays = obs_arrays(obs, self.agent.cfg)  # once, for acting and for the value
        action, cont = self.agent.act(obs, explore=False, arrays=arrays)
        self.q[-1].append(self.agent.action_value(obs, action, cont, arrays))
        return action


class _Rewarded:
    """An env seen through `run_episode` that records each episode's rewards."""

    def __init__(self, env):
        self.env, self.unwrapped = env, getattr(env, "unwrapped", env)
        self.rewards: list[list[float]] = []

    def reset(self, **kw):
        self.rewards.append([])
        return self.env.reset(**kw)

    def step(self, action):
        out = self.env.step(action)
        self.rewards[-1].append(float(out[1]))
        return out


def value_diagnostics(agent, q: list[list[float]], rewards: list[list[float]], successes):
    """What the learning curve's diagnostics say of the critic on the evaluation episodes:
    the correlation of Q with the realised return from each decision on (reward_scale x the
    discounted rewards, within the episode) and the mean first-decision Q of the episodes that
    succeeded and of those that failed."""
    hp = agent.hp
    qs, gs, first = [], [], {True: [], False: []}
    for qe, rs, ok in zip(q, rewards, successes, strict=True):
        n = min(len(qe), len(rs))
        g, ret = [], 0.0
        for r in reversed(rs[:n]):
            ret = hp.reward_scale * r + hp.gamma * ret
            g.append(ret)
        qs += qe[:n]
        gs += g[::-1]
        if n:
            first[bool(ok)].append(qe[0])
    ok = len(qs) > 2 and np.std(qs) > 0 and np.std(gs) > 0
    return {
        "q_return_corr": float(np.corrcoef(qs, gs)[0, 1]) if ok else float("nan"),
        "q_first_success": float(np.mean(first[True])) if first[True] else float("nan"),
        "q_first_failure": float(np.mean(first[False])) if first[False] else float("nan"),
    }


def evaluate_agent(
    agent,
    env,
    episodes: int,
    seed0: int,
    desc: str = "evaluate",
    progress: str = "off",
    purpose: Purpose = "evaluation",
    diagnose: bool = False,
) -> dict[str, float]:
    """Success (with its Wilson interval) and mean return over the held-out episodes seed0,
    seed0 + 1, ... of `purpose` (sgmp_bench.seeds: "evaluation", the final one, or "validation",
    the learning curve's); `progress` a mode of sgmp_bench.experiments.progress, the bar
    labelled `desc`. `diagnose`: `value_diagnostics` of the same episodes too."""
    from sgmp_bench.experiments.evaluation import run_episode

    pol = _Valued(agent) if diagnose else AgentPolicy(agent)
    seen = _Rewarded(env) if diagnose else env
    bar = progress_bar(episodes, desc, progress, parts=1)  # as lines: one when done
    recs = []
    for j in range(episodes):
        recs.append(run_episode(seen, pol, episode_seed(purpose, seed0 + j)))
        bar.update(1)
    bar.close()
    s = sum(r["success"] for r in recs)
    lo, hi = wilson_interval(s, episodes)
    out = {
        "success_rate": s / episodes,
        "ci_lo": lo,
        "ci_hi": hi,
        "mean_return": float(np.mean([r["return"] for r in recs])),
    }
    if diagnose:
        out.update(value_diagnostics(agent, pol.q, seen.rewards, [r["success"] for r in recs]))
    return out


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
    "samples?": dict,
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
        check_size(state_path, "trial's state", MAX_TENSOR_FILE_BYTES)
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
        buffer.load(buf_path)  # (its archive checked before it is read)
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
    rows = read_curve(path)
    return [r for r in rows if r["step"] <= upto]


def _write_curve(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in CURVE_FIELDS})
    os.replace(tmp, path)


# the learning curve's diagnostics (diagnostics.csv beside curve.csv, and TensorBoard): the
# critic on the validation episodes (`value_diagnostics`) and the exploring sampler's mean mass
# on its best action since the previous point (NaN for agents that sample no critic map)
# and, with IBRL, the share of steps where the agent's own proposal beat the reference's
DIAGNOSTICS = ("q_return_corr", "q_first_success", "q_first_failure", "best_share", "own_wins")


def _write_diagnostics(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=("step", *DIAGNOSTICS))
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, float("nan")) for k in ("step", *DIAGNOSTICS)})
    os.replace(tmp, path)


def _merge_diagnostics(path: Path, rows: list[dict]) -> None:
    """The diagnostics of diagnostics.csv back into the curve's rows (by step), on resume."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        saved = {int(float(r["step"])): r for r in csv.DictReader(f)}
    for row in rows:
        for k in DIAGNOSTICS:
            row[k] = float(saved.get(int(row["step"]), {}).get(k, "nan") or "nan")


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
    run_dir.mkdir(parents=True, exist_ok=True)
    check_trial(run_dir, config)
    trial = _Trial(agent_name, make_env, cfg, run_dir, hyper, seed, device, env_processes)
    try:
        trial.restore(resume, demo_cache, progress)
        trial.pretrain()
        trial.agent.start_online()
        while trial.step < cfg.steps:
            trial.collect_round()
        trial.finish()
    finally:
        trial.close()
    return trial.agent


def _after_event_files(tb: Path) -> None:
    """Wait, if need be, into the second after the newest TensorBoard event file's. TensorBoard
    reads a run's event files in name order, and a name is its creation time in whole seconds,
    then host and process id: a resume started within the same second as the attempt it
    continues, by a process of lower id (a killed worker's run resumed by its parent), was read
    first, and its purge then hid the wrong events."""
    stamps = [
        int(m.group(1))
        for f in tb.glob("events.out.tfevents.*")
        if (m := re.match(r"events\.out\.tfevents\.(\d+)\.", f.name))
    ]
    if stamps:
        wait = max(stamps) + 1 - time.time()
        if 0 < wait <= 2:  # a clock set back further is not waited out
            time.sleep(wait)


class _Trial:
    """One trial of `train_agent`, in its parts: collection (`collect_round`: every env acts and
    steps once, each transition stored and learned from), learning (`learn`), evaluation
    (`evaluate`: a point of the learning curve), checkpointing (`checkpoint`; `restore` and
    `replay` on resume). The envs are `pool`'s (one, or N in worker processes); the learner is
    `agent`, on the device it was made for."""

    def __init__(self, agent_name, make_env, cfg, run_dir, hyper, seed, device, env_processes):
        from policies.common import obs_arrays
        from sgmp_bench.experiments.envpool import EnvPool

        self.agent_name, self.make_env, self.cfg, self.run_dir = agent_name, make_env, cfg, run_dir
        self.seed, self.n_envs = seed, cfg.envs
        self.writer = self.bar = self.ep_log = self.eval_env = None
        self.signals: dict = {}  # the handlers this trial replaced
        self.pool = EnvPool(make_env, self.n_envs, processes=env_processes)
        self.agent = make_agent(
            agent_name, self.pool.n_points, hyper or {}, seed, device, self.pool.agent_defaults
        )
        # each observation's geometry for the buffer, computed where its env runs
        self.pool.set_post(functools.partial(obs_arrays, cfg=self.agent.cfg))
        self.buffer = self.agent.new_buffer(min(cfg.buffer_size, max(cfg.steps, 1)))
        self.rng = np.random.default_rng(seed)
        self.step, self.episodes, self.wall0, self.pending_updates = 0, 0, 0.0, 0.0
        self.usage: Counter[str] = Counter()
        self.curve: list[dict] = []
        self.demos = None
        self.resumed = False
        self.stop: int | None = None  # the signal that asked the trial to stop
        self.checkpoint_due, self.saved_at = False, 0
        self.obs: list[dict | None] = [None] * self.n_envs  # each env's observation (None: reset)
        self.obs_a: list[dict | None] = [None] * self.n_envs  # and its geometry
        self.eps: list[dict | None] = [None] * self.n_envs  # each env's episode and its actions

    # ---- checkpointing -----------------------------------------------------------------------
    def restore(self, resume: bool, demo_cache: Path | None, progress: bool | str) -> None:
        """The trial where its last checkpoint left it (or from the start), its logs cut back to
        that point, the demonstrations loaded and the episodes in progress replayed."""
        import torch
        from torch.utils.tensorboard import SummaryWriter

        cfg, run_dir = self.cfg, self.run_dir
        running: list[dict | None] = [None] * self.n_envs  # the episodes in progress
        state = load_checkpoint(run_dir, self.buffer, self.agent) if resume else None
        if state is not None:
            self.step, self.episodes, self.wall0 = state["step"], state["episodes"], state["wall_s"]
            self.pending_updates = state.get("pending_updates", 0.0)
            self.usage.update(state.get("usage", {}))
            running = state.get("running", running)
            samples = state.get("samples", {})
            self.agent.best_shares = [float(x) for x in samples.get("best_shares", [])]
            self.agent.own_wins = [bool(x) for x in samples.get("own_wins", [])]
            self.rng.bit_generator.state = state["rng"]
            torch.set_rng_state(state["torch_rng"])
            self.resumed = True
        elif resume:  # nothing to resume: start over
            self.buffer = self.buffer.like()
        if cfg.demos.episodes:
            from sgmp_bench.experiments.demos import load_or_collect

            self.demos, _ = load_or_collect(
                run_dir, self.make_env, self.agent, cfg.demos, cfg.truncation, shared=demo_cache
            )
        self.init = cfg.init.get(self.agent_name)
        if self.init and not self.resumed:  # the arms of a comparison: one starting network
            folder = Path(self.init)
            load_agent_state(self.agent, read_agent_state(folder), folder)
        # what was written after the checkpoint is cut: it is done again from there
        read_jsonl(
            run_dir / "train_episodes.jsonl",
            TRAIN_EPISODE,
            keep=lambda r: r["episode"] < self.episodes,
        )
        if self.resumed:
            self.curve = _read_curve(run_dir / "curve.csv", upto=self.step)
            _merge_diagnostics(run_dir / "diagnostics.csv", self.curve)
        # on a resume, TensorBoard hides what the interrupted attempt logged after the
        # checkpoint: every step-`step` point was logged before the checkpoint was written, so
        # events from step + 1 on are redone (from 0 when no checkpoint was reached)
        purge = None
        if resume and (run_dir / "tb").exists():
            purge = self.step + 1 if self.resumed else 0
            _after_event_files(run_dir / "tb")
        self.writer = SummaryWriter(str(run_dir / "tb"), purge_step=purge)
        if not self.step:  # the resolved configuration, once per run
            config = {
                "agent": self.agent_name,
                "seed": self.seed,
                "hyper": asdict(self.agent.hp),
                "train": asdict(cfg),
            }
            text = "```\n" + json.dumps(config, indent=2, default=str) + "\n```"
            self.writer.add_text("config", text, 0)

        def on_signal(signum, frame):
            self.stop = signum

        for s in (signal.SIGINT, signal.SIGTERM):
            self.signals[s] = signal.getsignal(s)
            signal.signal(s, on_signal)
        self.t_start = time.perf_counter()
        self.saved_at = self.step
        self.mode = {True: "auto", False: "off"}.get(progress, progress)
        self.bar = progress_bar(
            cfg.steps, f"train {self.agent_name} s{self.seed}", self.mode, initial=self.step
        )
        self.ep_log = open(run_dir / "train_episodes.jsonl", "a")  # a line per training episode
        for i, e in enumerate(running):
            if e is not None:
                self.replay(i, e)

    def replay(self, i: int, e: dict) -> None:
        """Env i back where a checkpoint left it: its episode reset from its seed and stepped
        through the actions taken since (an engine's state cannot be saved; an episode depends
        only on its seed and its actions)."""
        o, _, arr = self.pool.reset(i, e["seed"])
        for a in e["actions"]:
            act = {"primitive": a[0], "point": a[1], "params": np.asarray(a[2], np.float32)}
            o, _, terminated, truncated, _, arr = self.pool.step({i: act})[i]
            if terminated or truncated:
                raise RunError(
                    f"{self.run_dir}: env {i}'s episode (seed {e['seed']}) ended while it was "
                    "replayed from the checkpoint: the engine is not deterministic here; "
                    "delete the trial to train it again"
                )
        self.obs[i], self.obs_a[i], self.eps[i] = o, arr, e

    def checkpoint(self) -> None:
        import torch

        state = {
            # each env's episode in progress (none with one env: its checkpoints fall on
            # episode ends), replayed from its seed and actions on resume
            "running": [None if e is None else _plain(e) for e in self.eps],
            "agent": self.agent.state_dict(),
            "step": self.step,
            "episodes": self.episodes,
            "wall_s": self._wall(),
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "pending_updates": self.pending_updates,
            "usage": dict(self.usage),
            # the diagnostics' samples since the last curve point (their mean is logged there)
            "samples": {
                "best_shares": list(self.agent.best_shares),
                "own_wins": [bool(w) for w in self.agent.own_wins],
            },
            "agent_name": self.agent_name,
        }
        save_checkpoint(self.run_dir, self.step, state, self.buffer)
        self.saved_at = self.step

    def finish(self) -> None:
        """The last checkpoint, the trained weights and done.json."""
        if self.saved_at != self.step:
            self.checkpoint()
        save_tensors(self.agent.state_dict(), self.run_dir / "agent.pt")
        write_json_atomic(
            self.run_dir / "done.json", {"step": self.step, "episodes": self.episodes}
        )

    def close(self) -> None:
        for f in (self.ep_log, self.bar, self.writer):
            if f is not None:
                f.close()
        for s, h in self.signals.items():
            signal.signal(s, h)
        self.pool.close()
        if self.eval_env is not None:
            self.eval_env.close()

    def _wall(self) -> float:
        return self.wall0 + time.perf_counter() - self.t_start

    def _interrupted(self, where: str) -> TrainingInterrupted:
        return TrainingInterrupted(f"stopped by signal {self.stop} {where}")

    # ---- learning ----------------------------------------------------------------------------
    def _sample(self):
        from policies.common import mixed_sample

        a = self.agent
        if self.demos is None:
            return self.buffer.sample(a.hp.batch_size, self.rng, a.device)
        ratio = self.cfg.demos.ratio
        return mixed_sample(self.buffer, self.demos, a.hp.batch_size, ratio, self.rng, a.device)

    def _log_losses(self, losses: dict[str, float]) -> None:
        if self.agent.updates % 50 == 0:
            for k, v in losses.items():
                tag = "q/mean_taken" if k == "q_mean" else f"loss/{k}"
                self.writer.add_scalar(tag, v, self.step)

    def pretrain(self) -> None:
        """Updates on the demonstrations alone, before the first step (no checkpoint falls
        inside: an interrupted pretraining starts again, from the same random state); none for
        a trial started from a trained network (`train.init`)."""
        from policies.common import mixed_sample

        n, a = self.cfg.demos.pretrain, self.agent
        if self.init and not self.resumed:  # started from a trained network: its curve point
            self.evaluate()
            return
        if self.demos is None or self.resumed or not n:
            return
        pre = progress_bar(n, f"pretrain {self.agent_name} s{self.seed}", self.mode)
        try:
            for _ in range(n):
                batch = mixed_sample(None, self.demos, a.hp.batch_size, 1.0, self.rng, a.device)
                self._log_losses(a.update(batch))
                pre.update(1)
                if self.stop is not None:
                    raise self._interrupted(
                        "while pretraining on the demonstrations (it starts again); resume "
                        "with --resume"
                    )
        finally:
            pre.close()
        self.evaluate()

    def learn(self) -> None:
        """`updates_per_step` updates per environment step once the random phase is over and
        the buffer holds a batch (fractions carried over to the next step)."""
        if self.step < self.cfg.random_steps or self.buffer.size < self.agent.hp.batch_size:
            return
        self.pending_updates += self.cfg.updates_per_step
        while self.pending_updates >= 1.0:
            self.pending_updates -= 1.0
            self._log_losses(self.agent.update(self._sample(), online=True))

    # ---- evaluation --------------------------------------------------------------------------
    def evaluate(self) -> None:
        """The learning curve's point at this step: held-out validation episodes."""
        self.eval_env = self.eval_env or self.make_env()
        row = evaluate_agent(
            self.agent,
            self.eval_env,
            self.cfg.eval_episodes,
            self.cfg.eval_seed,
            desc=f"evaluate {self.agent_name} s{self.seed} at step {self.step}",
            progress=self.mode,
            purpose="validation",
            diagnose=True,
        )
        row.update(step=self.step, episodes=self.episodes, wall_s=self._wall())
        shares, self.agent.best_shares = self.agent.best_shares, []
        row["best_share"] = float(np.mean(shares)) if shares else float("nan")
        wins, self.agent.own_wins = self.agent.own_wins, []
        row["own_wins"] = float(np.mean(wins)) if wins else float("nan")
        self.curve.append(row)
        _write_curve(self.run_dir / "curve.csv", self.curve)
        _write_diagnostics(self.run_dir / "diagnostics.csv", self.curve)
        self.writer.add_scalar("eval/success_rate", row["success_rate"], self.step)
        self.writer.add_scalar("eval/mean_return", row["mean_return"], self.step)
        for key in DIAGNOSTICS:
            if np.isfinite(row[key]):
                self.writer.add_scalar(f"diagnostics/{key}", row[key], self.step)
        total = sum(self.usage.values()) or 1
        for name in PRIMITIVE_NAMES:
            self.writer.add_scalar(f"usage/{name}", self.usage[name] / total, self.step)
        self.usage.clear()
        self.bar.set_postfix(held_out_success=f"{row['success_rate']:.2f}")

    # ---- collection --------------------------------------------------------------------------
    def collect_round(self) -> None:
        """Every env (the first ones, at the very end) takes one step: all act on their
        observations first (the learned ones in one batched pass), then step together (in
        parallel in workers); each transition is stored, learned from and counted in turn."""
        cfg = self.cfg
        active = range(min(self.n_envs, cfg.steps - self.step))
        for i in active:
            if self.obs[i] is None:
                self._start_episode(i)
        acts: dict[int, tuple[dict, np.ndarray]] = {}
        learned = []
        for j, i in enumerate(active):
            if self.step + j < cfg.random_steps:
                acts[i] = self.agent.random_action(self.obs[i])
            else:
                learned.append(i)
        if learned:
            batch = self.agent.act_batch(
                [self.obs[i] for i in learned],
                explore=True,
                arrays=[self.obs_a[i] for i in learned],
            )
            acts.update(zip(learned, batch, strict=True))
        results = self.pool.step({i: acts[i][0] for i in active})
        for i in active:
            self._store(i, *acts[i], results[i])
            self.learn()
            if self.step % cfg.eval_every == 0 or self.step == cfg.steps:
                self.evaluate()
            self.checkpoint_due = self.checkpoint_due or self.step % cfg.checkpoint_every == 0
        # with one env, checkpoints fall on episode ends: a resumed run starts the episode an
        # uninterrupted one would; with several, at the end of a round, the episodes in progress
        # replayed on resume
        at_rest = self.n_envs > 1 or self.obs[0] is None
        if at_rest and (self.checkpoint_due or self.stop is not None):
            self.checkpoint()
            self.checkpoint_due = False
            if self.stop is not None:
                raise self._interrupted(f"at step {self.step}; resume with --resume")

    def _start_episode(self, i: int) -> None:
        started = self.episodes + sum(e is not None for e in self.eps)
        ep_seed = episode_seed("training", started, stream=self.seed)
        self.obs[i], reset_info, self.obs_a[i] = self.pool.reset(i, ep_seed)
        e = {"episode": started, "seed": ep_seed, "start_step": self.step, "return": 0.0}
        if "randomization" in reset_info:
            e["randomization"] = reset_info["randomization"]
        e["actions"] = []
        self.eps[i] = e

    def _store(self, i: int, action: dict, cont: np.ndarray, result: tuple) -> None:
        """Env i's transition into the buffer and its episode; a finished episode logged."""
        next_obs, reward, terminated, truncated, info, next_a = result
        limit = truncated and not terminated  # the episode-length limit
        done = terminated or (limit and self.cfg.truncation in ("terminal", "failure"))
        unsolved = limit and self.cfg.truncation == "failure"
        self.buffer.add(
            self.obs_a[i],
            action["primitive"],
            action["point"],
            cont,
            reward,
            done,
            next_a,
            env=i,
            ended=terminated or truncated,
            failed=(terminated and not info.get("success", False)) or unsolved,
        )
        self.usage[PRIMITIVE_NAMES[action["primitive"]]] += 1
        self.step += 1
        self.bar.update(1)
        self.obs[i], self.obs_a[i] = next_obs, next_a
        e = self.eps[i]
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
            self.ep_log.write(json.dumps(rec) + "\n")
            self.ep_log.flush()
            self.writer.add_scalar("train/episode_return", rec["return"], self.step)
            self.writer.add_scalar("train/episode_success", float(rec["success"]), self.step)
            self.obs[i], self.eps[i] = None, None
            self.episodes += 1


def read_agent_state(run_dir: Path) -> dict[str, Any]:
    """The agent state a finished `train_agent` run saved (agent.pt), read safely."""
    import torch

    path = run_dir / "agent.pt"
    try:  # tensors and plain containers only: a pickle that would run code is refused
        check_size(path, "trained agent", MAX_TENSOR_FILE_BYTES)
        state = torch.load(path, weights_only=True)
    except FileNotFoundError:
        raise RunError(f"{path} is missing: {run_dir} is not a finished training run") from None
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError, EOFError, ...
        raise _damaged(path, exc, run_dir) from None
    if not isinstance(state, dict) or not {"actor", "critic"} <= set(state):
        raise _damaged(path, ValueError("not an agent's state (actor, critic)"), run_dir)
    return state


def load_agent_state(agent, state: dict[str, Any], run_dir: Path) -> None:
    """`state` (`read_agent_state`'s) into `agent`, or a RunError saying whose it is."""
    try:
        agent.load_state_dict(state)
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:  # another agent's weights
        raise RunError(
            f"{run_dir / 'agent.pt'} does not hold a {agent.name} agent for {agent.n_points} "
            f"points with these network options ({type(exc).__name__}: {str(exc)[:300]}); "
            "point the suite at that agent's run"
        ) from None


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
    state = read_agent_state(run_dir)
    agent = make_agent(agent_name, n_points, state.get("hyper", hyper), seed, device)
    load_agent_state(agent, state, run_dir)
    return agent
