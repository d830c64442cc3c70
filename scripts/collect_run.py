"""Copy the small artefacts of a finished run folder into results/<name>/ and print a Markdown
table of the final success per agent and training seed (for README).

Copies suite.yaml, summary.json, episodes.jsonl and learning_curves.csv, plots
learning_curves.png, and copies each trial's curve.csv with its plot and its diagnostics.csv
(as curves/<agent>_seed<k>.*; the plots are the report's); with --agents AGENT[,AGENT] those
agents' finished trials as trained agents in results/agents/<task>-<agent>-seed<k>/ (agent.pt
~2-4 MB at the `cpu` size, trial.json, done.json, curve.csv and card.json with the run's
held-out scores of that trial; `sgmp-bench list agents`, and a suite can name them in
`transfer.checkpoints`); with --trials AGENT[,AGENT] the same folders under
results/NAME/train/<agent>/<engine>/<variant>/seed<k>/ instead, without cards. Trials are those
under the run's train/ and those its suite loaded through transfer.checkpoints. Replay buffers
and TensorBoard logs stay in the run folder.
Usage: python scripts/collect_run.py RUN_DIR results/NAME [--agents hacman_pp]
           [--trials hacman_pp,pdqn] [--agents-dir results/agents]
"""

from __future__ import annotations

import argparse
import json
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np

FILES = (
    "suite.yaml",
    "summary.json",
    "episodes.jsonl",
    "learning_curves.csv",
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("dest", type=Path)
    ap.add_argument(
        "--agents", default="", help="agents whose trials to keep as trained agents, comma-sep."
    )
    ap.add_argument("--agents-dir", type=Path, default=None, help="default: results/agents")
    ap.add_argument("--trials", default="", help="agents whose trial folders to copy")
    args = ap.parse_args()
    keep = {a for a in args.agents.split(",") if a}
    keep_trials = {a for a in args.trials.split(",") if a}
    args.dest.mkdir(parents=True, exist_ok=True)
    for f in FILES:
        if (args.run / f).exists():
            shutil.copy(args.run / f, args.dest / f)
    from sgmp_bench.experiments.report import learning_curves, trial_curve

    learning_curves(args.run, args.dest)
    # train/<agent>/<train backend>/<variant>/seed<k>/ (and train/<agent>/seed<k>/ of earlier
    # versions); the agent is the first part
    for key, trial in trial_folders(args.run):
        agent = key.split("/")[0]
        name = f"{agent}_{trial.name}"
        if agent in keep_trials and (trial / "done.json").exists():
            to = args.dest / "train" / key
            to.mkdir(parents=True, exist_ok=True)
            for f in ("agent.pt", "done.json", "trial.json", "curve.csv"):
                shutil.copy(trial / f, to / f)
        (args.dest / "curves").mkdir(exist_ok=True)
        if (trial / "curve.csv").exists():
            shutil.copy(trial / "curve.csv", args.dest / "curves" / f"{name}.csv")
            trial_curve(trial / "curve.csv", args.dest / "curves" / f"{name}.png", name)
        if (trial / "diagnostics.csv").exists():  # the critic's diagnostics at each point
            shutil.copy(trial / "diagnostics.csv", args.dest / "curves" / f"{name}_diagnostics.csv")
        if agent in keep and (trial / "done.json").exists():
            keep_agent(args.run, trial, agent, args.agents_dir)
    per: dict[tuple, dict] = defaultdict(lambda: defaultdict(list))
    path = args.run / "episodes.jsonl"
    for line in path.read_text().splitlines() if path.exists() else []:
        e = json.loads(line)
        per[(e["policy"], e["backend"])][e.get("train_seed")].append(float(e["success"]))
    print("| agent | engine | final success per seed | mean over seeds |")
    print("|---|---|---|---|")
    for (pol, be), by in per.items():
        rates = [float(np.mean(v)) for _, v in sorted(by.items(), key=lambda kv: str(kv[0]))]
        n = {len(v) for v in by.values()}
        cells = ", ".join(f"{r:.2f}" for r in rates) + f" ({'/'.join(map(str, n))} episodes each)"
        print(f"| {pol} | {be} | {cells} | {np.mean(rates):.3f} |")


def keep_agent(run: Path, trial: Path, agent: str, root: Path | None) -> Path:
    """A finished trial as a trained agent: its files and a card with the run's held-out
    scores of that trial (per engine: success, interval, return, each episode in seed order)."""
    from sgmp_bench.trained import AGENTS_DIR, heldout_block, read_card, write_card

    card = read_card(trial)
    seed = card["seed"]
    slug = card["task"].lower().split("-v")[0]
    to = (root or AGENTS_DIR) / f"{slug}-{agent}-seed{seed}"
    to.mkdir(parents=True, exist_ok=True)
    for f in ("agent.pt", "done.json", "trial.json", "curve.csv"):
        if (trial / f).exists():
            shutil.copy(trial / f, to / f)
    recs = [json.loads(x) for x in (run / "episodes.jsonl").read_text().splitlines()]
    mine = [r for r in recs if r["policy"] == agent and r.get("train_seed") == seed]
    import yaml

    suite = yaml.safe_load((run / "suite.yaml").read_text())
    card["trained_by"] = suite.get("name")
    card["heldout"] = heldout_block(mine, suite.get("seed", 0))
    write_card(to, card)
    print(f"kept {agent} seed {seed} in {to}")
    return to


def trial_folders(run: Path) -> list[tuple[str, Path]]:
    """(key 'agent/engine/variant/seed<k>', folder) of the run's trials: under train/ (and
    train/<agent>/seed<k>/ of earlier versions), then those its suite named in
    transfer.checkpoints."""
    import yaml

    out = [
        ("/".join(t.relative_to(run / "train").parts), t)
        for t in sorted((run / "train").glob("**/seed*"))
        if t.is_dir()
    ]
    path = run / "suite.yaml"
    suite = (yaml.safe_load(path.read_text()) if path.exists() else None) or {}
    named = (suite.get("transfer") or {}).get("checkpoints") or {}
    return out + [(k, Path(v)) for k, v in sorted(named.items())]


if __name__ == "__main__":
    main()
