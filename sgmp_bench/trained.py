"""A trained agent a user can hold: the card that says what it is, loading, acting, scoring.

A trained agent is a folder: `agent.pt` (its networks' tensors and plain containers, loaded with
`weights_only=True`, so a planted pickle is refused) and `card.json` (what it is: agent, task and
task options, observation, the engine it was trained on, its randomisation, steps, seed, the
package version, the suite that trained it and its held-out scores). A finished training trial
(trial.json + agent.pt + done.json) is one too: its card is written when the trial ends, and read
from trial.json where an older trial has none. The committed agents live in `results/agents/`
(`sgmp-bench list agents`).

    agent = sgmp_bench.load("results/agents/liftcube-hacman_pp-seed0")
    env = agent.make_env("pybullet")
    print(sgmp_bench.evaluate(agent, env, n_episodes=10))

torch is imported only when an agent is loaded.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from sgmp_bench.experiments.rundir import DONE, TRIAL, RunError, read_json, write_json_atomic

CARD = "card.json"
CARD_FORMAT = 1
AGENTS_DIR = Path(__file__).resolve().parents[1] / "results" / "agents"
# what an env must share with the agent's training env: the network's input depends on them
FITTED = ("n_object_points", "n_background_points", "hand")
_POINTS = {"n_object_points": int, "n_background_points": int}
# what is read of a card (the schema `read_json` checks; a key ending in "?" may be absent)
CARD_FIELDS = {
    "agent": str,
    "task": str,
    "task_options": dict,
    "observation": _POINTS,
    "train_backend": str,
    "seed": int,
    "steps": int,
    "randomize?": dict,
    "hyper?": dict,
    "heldout?": {"first?": int, "episodes?": int, "scores?": {str: {"success_rate": (int, float)}}},
}
# what `card_from_trial` reads of a trial.json configuration
TRIAL_CARD = {
    **TRIAL,
    "config": {
        "agent": str,
        "seed": int,
        "task": {"task": str, "task_options?": dict},
        "observation": _POINTS,
        "train": {"backend": str, "steps": int},
        "randomize?": dict,
        "hyper?": dict,
    },
}


def card_from_trial(config: dict[str, Any], steps: int | None = None) -> dict[str, Any]:
    """The card of a trial from its trial.json configuration (pipeline.trial_config)."""
    from sgmp_bench import __version__

    train = config["train"]
    return {
        "format": CARD_FORMAT,
        "agent": config["agent"],
        "seed": config["seed"],
        "task": config["task"]["task"],
        "task_options": dict(config["task"].get("task_options", {})),
        "observation": dict(config["observation"]),
        "train_backend": train["backend"],
        "randomize": dict(config.get("randomize", {})),
        "steps": train["steps"] if steps is None else steps,
        "demos": train.get("demos"),
        "hyper": dict(config.get("hyper", {})),
        "seeding": config.get("seeding"),
        "version": __version__,
        "heldout": {},
    }


def write_card(folder: Path, card: dict[str, Any]) -> Path:
    path = Path(folder) / CARD
    write_json_atomic(path, card)
    return path


def agent_folder(path: Path) -> Path:
    """`path` itself, or for a run folder of `sgmp-bench run` the one trained agent in it
    (train/<agent>/<engine>/<variant>/seed<k>/); a RunError listing them when it holds
    several."""
    if not path.is_dir() or (path / CARD).exists() or (path / "trial.json").exists():
        return path
    trials = sorted(p.parent for p in path.glob("train/*/*/*/seed*/agent.pt"))
    if len(trials) == 1:
        return trials[0]
    if trials:
        names = "\n  ".join(str(t) for t in trials)
        raise RunError(
            f"{path} is a run folder with {len(trials)} trained agents; name one:\n  {names}"
        )
    return path


def read_card(folder: Path) -> dict[str, Any]:
    """`folder`'s card: card.json, or one made from trial.json (+ done.json's step count);
    a RunError naming what is missing when the folder holds neither."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunError(
            f"{folder} is not a folder: point at a trained agent's folder (agent.pt "
            "and card.json), e.g. one that `sgmp-bench list agents` shows"
        )
    if (folder / CARD).exists():
        return read_json(folder / CARD, "agent card", CARD_FIELDS)
    if (folder / "trial.json").exists():
        config = read_json(folder / "trial.json", "trial record", TRIAL_CARD)["config"]
        done = folder / "done.json"
        steps = read_json(done, "done record", DONE)["step"] if done.exists() else None
        return card_from_trial(config, steps)
    raise RunError(
        f"{folder} has no {CARD} (nor a trial.json): nothing says which agent, task and "
        "observation its weights are for, so they are not loaded; use a folder written by "
        "`sgmp-bench run` or one of `sgmp-bench list agents`"
    )


class TrainedAgent:
    """A loaded agent and its card. `predict(obs)` returns an action of the env's action space
    (the greedy one by default, as every evaluation takes it)."""

    def __init__(self, agent, card: dict[str, Any], path: Path | None = None):
        self.agent = agent
        self.card = card
        self.path = path
        self.name = card["agent"]

    def __repr__(self) -> str:
        c = self.card
        return (
            f"TrainedAgent({c['agent']} on {c['task']}, trained on {c['train_backend']}, "
            f"seed {c['seed']}, {c['steps']} steps)"
        )

    # the evaluation runner's Policy interface
    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs, env=None) -> dict[str, Any]:
        return self.predict(obs)

    def predict(self, obs: dict, deterministic: bool = True) -> dict[str, Any]:
        return self.agent.act(obs, explore=not deterministic)[0]

    def save(self, folder: str | Path) -> Path:
        """agent.pt and card.json into `folder` (created); returns it."""
        from sgmp_bench.experiments.rundir import save_tensors

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        save_tensors(self.agent.state_dict(), folder / "agent.pt")
        write_card(folder, self.card)
        return folder

    def make_env(
        self,
        backend: str = "mujoco",
        task_options: dict[str, Any] | None = None,
        randomize: bool = False,
        render_mode: str | None = None,
        **observation: Any,
    ):
        """The env the agent was trained for on `backend`: the card's task, task options
        (updated by `task_options`, e.g. {"object": "unseen_instance"} for a split) and
        observation (updated by `observation`, e.g. goal_flow="registration"); `randomize`
        applies the card's training randomisation."""
        from sgmp_bench.env import make_env

        c = self.card
        obs = {**c["observation"], **observation}
        rand = self.randomization() if randomize else None
        env = make_env(
            c["task"],
            backend,
            {**c["task_options"], **(task_options or {})},
            _Obs(obs),
            rand,
            render_mode,
        )
        check_fits(self, env)
        return env

    def randomization(self):
        """The card's training randomisation (RandomizeOptions); a RunError if it has none."""
        from sgmp_bench.randomization import RandomizeOptions

        fields = {f.name for f in dataclasses.fields(RandomizeOptions)}
        r = {
            k: tuple(v) if isinstance(v, list) else v
            for k, v in self.card.get("randomize", {}).items()
            if k in fields
        }
        opts = RandomizeOptions(**r)
        if not opts.enabled:
            raise RunError(
                f"{self.name} (seed {self.card['seed']}) was trained without randomisation, so "
                "there is none to evaluate under; evaluate it plainly, or train an agent with a "
                "suite's `randomize:` block"
            )
        return opts


class _Obs:
    def __init__(self, d: dict[str, Any]):
        self.__dict__.update(d)


def check_fits(agent: TrainedAgent, env) -> None:
    """Refuse an env the agent cannot act in: another task, other point counts, another hand
    mode. Task options (object splits, horizons) and the goal flow may differ: that is what a
    generalisation test varies."""
    e = getattr(env, "unwrapped", env)
    c = agent.card
    have = {"task": getattr(e.task, "id", None), **getattr(e, "config", {})}
    want = {"task": c["task"], **{k: c["observation"].get(k) for k in FITTED}}
    diff = [
        f"{k}: trained with {want[k]!r}, this env has {have.get(k)!r}"
        for k in want
        if want[k] is not None and have.get(k) != want[k]
    ]
    if diff:
        raise RunError(
            f"{agent.name} (seed {c['seed']}) does not fit this env ({'; '.join(diff)}); build "
            "the env with agent.make_env(backend), or with the card's task and observation"
        )


def load(path: str | Path, device: str = "cpu") -> TrainedAgent:
    """The trained agent in `path` (a folder with agent.pt and card.json, or a finished trial)."""
    from sgmp_bench.experiments.training import load_trained

    path = agent_folder(Path(path))
    card = read_card(path)
    o = card["observation"]
    n_points = int(o["n_object_points"]) + int(o["n_background_points"])
    agent = load_trained(card["agent"], path, n_points, card.get("hyper", {}), card["seed"], device)
    return TrainedAgent(agent, card, path)


def heldout_seeds(
    card: dict[str, Any], episodes: int | None = None, first: int | None = None
) -> list[int]:
    """The reset seeds of `episodes` held-out episodes from index `first` of the final
    evaluation's block (sgmp_bench.seeds); by default the card's own held-out episodes."""
    from sgmp_bench.seeds import episode_seed

    h = card.get("heldout", {})
    first = int(h.get("first", 0)) if first is None else first
    episodes = int(h.get("episodes", 50)) if episodes is None else episodes
    return [episode_seed("evaluation", first + j) for j in range(episodes)]


def evaluate(
    policy,
    env,
    n_episodes: int | None = None,
    first: int | None = None,
    seeds: list[int] | None = None,
) -> dict[str, Any]:
    """Score `policy` (a TrainedAgent, or anything with act(obs, env)) on `env`: success rate
    with its 95% Wilson interval, mean return, the episodes that failed in the engine, each
    episode's success as a string of 0 and 1 (`per_episode`, in seed order) and its record.
    Episodes are the held-out ones of the final evaluation (the card's, for a TrainedAgent),
    or `seeds`."""
    from sgmp_bench.experiments.evaluation import run_episode

    if isinstance(policy, TrainedAgent):
        check_fits(policy, env)
        card = policy.card
    else:
        card = {}
    if seeds is None:
        seeds = heldout_seeds(card, n_episodes, first)
    if not seeds:
        raise ValueError("evaluate needs at least one episode")
    records = [run_episode(env, policy, s) for s in seeds]
    return {**score(records), "records": records}


def score(records: list[dict[str, Any]]) -> dict[str, Any]:
    """What a card records of some episodes (in the order given): success rate and its 95%
    Wilson interval, mean return, engine faults, each episode's success as 0 and 1."""
    from sgmp_bench.experiments.stats import wilson_interval

    wins = sum(r["success"] for r in records)
    lo, hi = wilson_interval(wins, len(records))
    return {
        "episodes": len(records),
        "success_rate": wins / len(records),
        "success_ci95": [lo, hi],
        "mean_return": sum(r["return"] for r in records) / len(records),
        "sim_errors": sum(1 for r in records if r.get("error")),
        "per_episode": "".join("1" if r["success"] else "0" for r in records),
    }


def heldout_block(records: list[dict[str, Any]], first: int) -> dict[str, Any]:
    """A card's "heldout": the final episodes of one trained agent (the run's records of it),
    scored per engine in seed order, with the evaluation block's first index."""
    scores = {
        be: score(sorted((r for r in records if r["backend"] == be), key=lambda r: r["seed"]))
        for be in sorted({r["backend"] for r in records})
    }
    n = {s["episodes"] for s in scores.values()}
    return {"first": first, "episodes": max(n, default=0), "scores": scores}


def list_agents(root: Path = AGENTS_DIR) -> list[tuple[Path, dict[str, Any]]]:
    """(folder, card) of every trained agent under `root`, by name."""
    if not root.is_dir():
        return []
    out = []
    for folder in sorted(p for p in root.iterdir() if (p / "agent.pt").exists()):
        out.append((folder, read_card(folder)))
    return out


def train(
    suite: str | Path,
    agent: str | None = None,
    seed: int | None = None,
    out: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    progress: bool = False,
) -> TrainedAgent:
    """Train one agent of a suite (its first learning policy by default) at one of its seeds
    (the first by default) into `out` (default results/<suite>/api/), as `sgmp-bench run` would
    train that trial, and return it loaded; `overrides` are `--set` strings ("train.steps=500").
    A folder trained before is resumed; finished, it is loaded as it is, or trained further
    from its last checkpoint when `train.steps` asks for more."""
    from sgmp_bench import registry
    from sgmp_bench.experiments.pipeline import RUN_VARIANT, Trial, _trained, train_trial
    from sgmp_bench.experiments.suite import load_suite

    s = load_suite(str(suite), list(overrides))
    learning = [p for p in s.policies if registry.is_learning(p)]
    if agent is None:
        if not learning:
            raise RunError(f"suite {s.name!r} has no learning policy to train")
        agent = learning[0]
    if agent not in learning:
        raise RunError(f"{agent!r} is not a learning policy of suite {s.name!r}: {learning}")
    seed = s.train.seeds[0] if seed is None else int(seed)
    root = Path(out) if out is not None else Path("results") / s.name / "api"
    t = Trial(agent, s.train.backend, RUN_VARIANT, seed)
    folder = root / "train" / t.agent / t.train_backend / t.variant / f"seed{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    if not _trained(folder, s):  # new, interrupted, or asked for more steps than it has
        train_trial(s, t, folder, False, "auto" if progress else "off", out=root)
    return load(folder)
