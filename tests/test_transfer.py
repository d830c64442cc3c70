"""Cross-backend transfer: trials, the train x eval matrix, ranking agreement, executors."""

import json
import os
from pathlib import Path

import pytest

from sgmp_bench.cli import main
from sgmp_bench.experiments.aggregate import max_rank_violation
from sgmp_bench.experiments.executor import run_jobs
from sgmp_bench.experiments.suite import SuiteError, load_suite

SUITE = Path(__file__).resolve().parents[1] / "suites" / "transfer-smoke.yaml"


def _square(x):
    if x < 0:
        raise ValueError(f"negative job {x}")
    return x * x


def test_local_executor_keeps_order_and_reraises():
    assert run_jobs(_square, [(3,), (1,), (2,)], "local", workers=2) == [9, 1, 4]
    assert run_jobs(_square, [(3,), (1,)], "local", workers=1) == [9, 1]
    with pytest.raises(ValueError, match="negative job -1"):
        run_jobs(_square, [(2,), (-1,)], "local", workers=2)
    with pytest.raises(ValueError, match="executor must be"):
        run_jobs(_square, [(2,)], "slurm")


def test_ray_executor_on_a_local_instance():
    assert run_jobs(_square, [(3,), (1,), (2,)], "ray", workers=2) == [9, 1, 4]
    with pytest.raises(ValueError, match="negative job -1"):
        run_jobs(_square, [(-1,)], "ray", workers=1)


def test_max_rank_violation():
    ref = {"a": 0.9, "b": 0.5, "c": 0.1}
    assert max_rank_violation(ref, {"a": 0.8, "b": 0.4, "c": 0.0}) == 0.0
    assert max_rank_violation(ref, {"a": 0.2, "b": 0.6, "c": 0.3}) == pytest.approx(0.4)


def test_transfer_cli_matrix_ranking_and_reuse(tmp_path):
    out = tmp_path / "run"
    assert main(["transfer", str(SUITE), "--out", str(out), "--quiet"]) == 0
    t = json.loads((out / "transfer.json").read_text())
    assert set(t) >= {"cells", "matrix", "gap", "ranking", "budget", "machine"}
    # 1 learning agent x 2 variants + 2 scripted policies, on 2 eval backends
    assert len(t["cells"]) == (2 + 2) * 2
    m = t["matrix"]
    assert set(m) == {"hacman_pp", "scripted", "random"}
    assert set(m["hacman_pp"]) == {"plain", "dr"}
    for row in (m["hacman_pp"]["dr"]["mujoco"], m["scripted"]["plain"]["mujoco"]):
        assert set(row) == {"mujoco", "pybullet"}
        for cell in row.values():
            lo, hi = cell["success_ci95"]
            assert cell["episodes"] == 2 and 0 <= lo <= cell["success_rate"] <= hi <= 1
    assert m["scripted"]["plain"]["mujoco"]["pybullet"]["success_rate"] == 1.0
    cell = next(c for c in t["cells"] if c["policy"] == "scripted")
    assert set(cell["success_at"]) == {"1", "3"}
    # the oracle needs more than one step: success within 1 step is never more than within 3
    assert cell["success_at"]["1"]["success_rate"] <= cell["success_at"]["3"]["success_rate"]
    assert cell["success_at"]["1"]["success_rate"] == 0.0
    r = t["ranking"]["plain/mujoco"]
    assert r["order"]["mujoco"][0] == "scripted"
    assert "mujoco~pybullet" in r["kendall_tau"] and r["mean_max_rank_violation"] is not None
    assert t["gap"]["scripted"]["plain"]["mujoco"] == 0.0
    # the randomised variant trained on randomised episodes, and said so
    log = out / "train" / "hacman_pp" / "mujoco" / "dr" / "seed0" / "train_episodes.jsonl"
    first = json.loads(log.read_text().splitlines()[0])
    assert "object_friction" in first["randomization"]
    plain_log = log.parents[2] / "plain" / "seed0" / "train_episodes.jsonl"
    assert "randomization" not in json.loads(plain_log.read_text().splitlines()[0])
    assert (out / "learning_curves.csv").exists()  # the report plots it
    # the report: one self-contained page with every figure embedded, and its Markdown twin
    assert main(["report", str(out)]) == 0
    page = (out / "report" / "report.html").read_text()
    for title in (
        "Transfer matrix",
        "Aggregate over seeds and tasks",
        "Learning curves",
        "Critic maps",
        "The engines side by side",
        "Rollouts",
    ):
        assert f"<h2>{title}" in page
    assert page.count("data:image/png;base64,") >= 5 and page.count("data:image/gif") == 4
    assert "transfer_heatmaps.png" in (out / "report" / "report.md").read_text()
    assert main(["report", str(tmp_path)]) == 2  # not a run folder: a clear error
    # rerunning into the folder reuses finished trials
    agent = out / "train" / "hacman_pp" / "mujoco" / "plain" / "seed0" / "agent.pt"
    before = os.stat(agent).st_mtime_ns
    assert main(["transfer", str(SUITE), "--out", str(out), "--quiet", "--set", "episodes=1"]) == 0
    assert os.stat(agent).st_mtime_ns == before
    # a `run` of the suite into the same folder: the transfer matrix, which no longer describes
    # its summary, goes (the report would show both)
    assert main(["run", str(SUITE), "--out", str(out), "--quiet", "--set", "episodes=1"]) == 0
    assert (out / "summary.json").exists() and not (out / "transfer.json").exists()


def test_checkpoints_must_be_finished_runs(tmp_path):
    bad = tmp_path / "not-a-run"
    bad.mkdir()
    with pytest.raises(SuiteError, match="not a finished training run"):
        load_suite(SUITE, [f"transfer.checkpoints={{hacman_pp/mujoco/plain/seed0: {bad}}}"])
    with pytest.raises(SuiteError, match="keys are 'agent/train_backend/variant/seed<k>'"):
        load_suite(SUITE, [f"transfer.checkpoints={{hacman_pp: {bad}}}"])


def test_summary_per_split_and_length_from_records():
    """transfer.json from synthetic records: splits stay apart, success within L steps."""
    from sgmp_bench.experiments.aggregate import transfer_summary as summarise

    suite = load_suite(
        SUITE,
        [
            "transfer.object_splits=[train, unseen_category]",
            "transfer.episode_lengths=[2, 5]",
            "backends=[mujoco, pybullet]",
        ],
    )

    def rec(policy, backend, split, success, steps):
        tb, var = ("mujoco", "plain") if policy == "hacman_pp" else (None, None)
        return dict(
            policy=policy,
            train_backend=tb,
            variant=var,
            train_seed=0 if tb else None,
            backend=backend,
            split=split,
            success=success,
            steps=steps,
            error=None,
            **{"return": -1.0},
        )

    records = [
        rec("scripted", "mujoco", "train", True, 2),
        rec("scripted", "mujoco", "train", True, 4),
        rec("scripted", "pybullet", "train", False, 5),
        rec("scripted", "pybullet", "train", True, 1),
        rec("scripted", "mujoco", "unseen_category", False, 5),
        rec("scripted", "pybullet", "unseen_category", False, 5),
        rec("hacman_pp", "mujoco", "train", True, 3),
        rec("hacman_pp", "pybullet", "train", False, 5),
    ]
    t = summarise(suite, records)
    cell = next(
        c
        for c in t["cells"]
        if c["policy"] == "scripted" and c["eval_backend"] == "mujoco" and c["split"] == "train"
    )
    assert cell["success_rate"] == 1.0 and cell["episodes"] == 2
    assert cell["success_at"]["2"]["success_rate"] == 0.5  # one success came at step 4
    assert {c["split"] for c in t["cells"]} == {"train", "unseen_category"}
    # the matrix and gap use the first split; scripted policies appear under every variant
    row = t["matrix"]["hacman_pp"]["plain"]["mujoco"]
    assert row["mujoco"]["success_rate"] == 1.0 and row["pybullet"]["success_rate"] == 0.0
    assert t["gap"]["hacman_pp"]["plain"]["mujoco"] == 1.0
    assert t["gap"]["scripted"]["plain"]["mujoco"] == 0.5
    r = t["ranking"]["plain/mujoco"]
    assert (
        r["order"]["mujoco"] == ["scripted", "hacman_pp"] or r["order"]["mujoco"][0] == "scripted"
    )
    assert r["mean_max_rank_violation"] == 0.0  # scripted stays ahead of hacman_pp on pybullet


def test_transfer_per_object_split_end_to_end(tmp_path):
    out = tmp_path / "splits"
    args = [
        "transfer", str(SUITE), "--out", str(out), "--quiet",
        "--set", "policies=[scripted]", "--set", "agent_options={}",
        "--set", "backends=[mujoco]", "--set", "episodes=2",
        "--set", "transfer.object_splits=[unseen_category, unseen_instance]",
    ]  # fmt: skip
    assert main(args) == 0
    t = json.loads((out / "transfer.json").read_text())
    assert {c["split"] for c in t["cells"]} == {"unseen_category", "unseen_instance"}
    recs = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    from sgmp_bench.objects import split_objects

    for r in recs:
        assert r["object"] in split_objects(r["split"])  # each split's episodes used its objects
