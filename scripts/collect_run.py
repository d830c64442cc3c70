"""Copy the small artefacts of a finished run folder into results/<name>/ and print a Markdown
table of the final success per agent and training seed (for README).

Copies suite.yaml, summary.json, episodes.jsonl, learning_curves.csv/.png and each trial's
curve.csv/.png (as curves/<agent>_seed<k>.*); with --checkpoints AGENT[,AGENT] also those
agents' agent.pt (as checkpoints/<agent>_seed<k>.pt, ~4 MB each at the `cpu` size). Replay
buffers and TensorBoard logs stay in the run folder.
Usage: python scripts/collect_run.py RUN_DIR results/NAME [--checkpoints hacman_pp]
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
    "learning_curves.png",
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("dest", type=Path)
    ap.add_argument(
        "--checkpoints", default="", help="agents whose agent.pt to copy, comma-separated"
    )
    args = ap.parse_args()
    keep = {a for a in args.checkpoints.split(",") if a}
    args.dest.mkdir(parents=True, exist_ok=True)
    for f in FILES:
        if (args.run / f).exists():
            shutil.copy(args.run / f, args.dest / f)
    for trial in sorted((args.run / "train").glob("*/seed*")):
        name = f"{trial.parent.name}_{trial.name}"
        (args.dest / "curves").mkdir(exist_ok=True)
        for ext in ("csv", "png"):
            if (trial / f"curve.{ext}").exists():
                shutil.copy(trial / f"curve.{ext}", args.dest / "curves" / f"{name}.{ext}")
        if trial.parent.name in keep and (trial / "agent.pt").exists():
            (args.dest / "checkpoints").mkdir(exist_ok=True)
            shutil.copy(trial / "agent.pt", args.dest / "checkpoints" / f"{name}.pt")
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


if __name__ == "__main__":
    main()
