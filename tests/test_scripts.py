"""The analysis scripts under scripts/ on a tiny folder: they find the agent the way a user's
folder holds it and report totals that agree with their own per-episode records."""

import json
import sys
from pathlib import Path

import pytest
import torch
import yaml

from sgmp_bench.experiments.training import make_agent

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))


def _results_folder(tmp_path: Path, task: str, options: dict) -> Path:
    suite = {
        "name": "behaviour-test",
        "task": task,
        "task_options": options,
        "observation": {"camera_size": 48, "n_object_points": 32, "n_background_points": 96},
        "backends": ["fake"],
        "policies": ["hacman_pp"],
        "episodes": 3,
        "seed": 5,
    }
    (tmp_path / "suite.yaml").write_text(yaml.safe_dump(suite))
    agent = make_agent("hacman_pp", 128, {"batch_size": 8}, seed=0)
    (tmp_path / "checkpoints").mkdir()
    torch.save(agent.state_dict(), tmp_path / "checkpoints" / "hacman_pp_seed0.pt")
    return tmp_path


def test_agent_behaviour_counts_agree_with_its_episodes(tmp_path):
    import agent_behaviour

    folder = _results_folder(tmp_path, "DoubleBin-v0", {"object": "cube5", "episode_length": 4})
    out = tmp_path / "b.json"
    r = agent_behaviour.main([str(folder), "--episodes", "3", "--out", str(out)])
    assert out.exists() and r["episodes"] == 3 and r["backend"] == "fake"
    assert [e["seed"] for e in r["per_episode"]] == [5, 6, 7]  # the suite's held-out seeds
    steps = [s for e in r["per_episode"] for s in e["steps"]]
    assert sum(r["primitive_use"].values()) == len(steps) <= 12
    n_grasp = sum(s["primitive"] == "grasp" for s in steps)
    assert r["grasps"] == n_grasp and 0 <= r["grasps_held"] <= n_grasp
    assert r["grasps_held_at"]["n"] == r["grasps_held"]
    assert r["grasps_held_at"]["n"] + r["grasps_missed_at"]["n"] == n_grasp
    assert r["success"] == sum(e["success"] for e in r["per_episode"])
    for s in steps:
        if "xy_error_m" in s:
            assert s["xy_error_m"] >= 0 and 0 <= s["rotation_error_deg"] <= 180.0 + 1e-6


def test_agent_behaviour_names_what_is_missing(tmp_path):
    import agent_behaviour

    folder = _results_folder(tmp_path, "DoubleBin-v0", {"object": "cube5", "episode_length": 4})
    with pytest.raises(SystemExit, match="no .*hacman_pp_seed3.pt"):
        agent_behaviour.main([str(folder), "--seed", "3"])


def test_imitation_check_finds_no_difference_between_the_oracle_and_itself():
    """compare() on the oracle against a second copy of the oracle: every primitive matches and
    every distance and yaw difference is 0 (the metric has no offset of its own)."""
    import imitation_check

    from policies.scripted import ScriptedPolicy
    from sgmp_bench.env import SgmpEnv
    from sgmp_bench.seeds import episode_seed

    class OracleAgent:  # the agent interface: act(obs, explore) -> (action, continuous)
        def __init__(self, env):
            self.env, self.policy = env, ScriptedPolicy(seed=0)

        def act(self, obs, explore=False):
            return self.policy.act(obs, self.env), None

    env = SgmpEnv(
        task="DoubleBin-v0",
        backend="fake",
        task_options={"object": "cube5"},
        camera_size=48,
        n_object_points=32,
        n_background_points=96,
    )
    seeds = [episode_seed("demonstration", j, stream=7) for j in range(2)]
    agent = OracleAgent(env)
    oracle = ScriptedPolicy(seed=0)

    class Both:  # both oracles must see every reset
        def reset(self, seed):
            oracle.reset(seed)
            agent.policy.reset(seed)

        def act(self, obs, e):
            return oracle.act(obs, e)

    out = imitation_check.compare(env, agent, Both(), seeds)
    env.close()
    assert out["primitive_match"] and all(m == 1.0 for m in out["primitive_match"])
    assert "grasp_point_cm" in out and "move_to_target_xy_cm" in out
    for key, values in out.items():
        if key != "primitive_match":
            assert max(values) < 1e-6, key


def test_collect_run_copies_trials_a_suite_can_score(tmp_path, monkeypatch):
    """--trials copies finished trials (trained in the run, or loaded through its suite's
    transfer.checkpoints) as folders another suite can name in transfer.checkpoints."""
    import collect_run

    run, other = tmp_path / "run", tmp_path / "elsewhere" / "seed1"
    mine = run / "train" / "hacman_pp" / "mujoco" / "suite" / "seed0"
    for folder in (mine, other):
        folder.mkdir(parents=True)
        for f in ("agent.pt", "done.json", "trial.json"):
            (folder / f).write_text(f"{folder.name} {f}")
        (folder / "curve.csv").write_text(
            "step,episodes,success_rate,ci_lo,ci_hi,mean_return,wall_s\n0,0,0.5,0.3,0.7,-1,1\n"
        )
    (run / "train" / "hacman_pp" / "mujoco" / "suite" / "seed2").mkdir()  # unfinished: skipped
    suite = {"name": "x", "transfer": {"checkpoints": {"hacman_pp/mujoco/suite/seed1": str(other)}}}
    (run / "suite.yaml").write_text(yaml.safe_dump(suite))
    dest = tmp_path / "results"
    monkeypatch.setattr(sys, "argv", ["collect_run", str(run), str(dest), "--trials", "hacman_pp"])
    collect_run.main()
    for k in (0, 1):
        got = dest / "train" / "hacman_pp" / "mujoco" / "suite" / f"seed{k}"
        assert (got / "agent.pt").read_text() == f"seed{k} agent.pt"
        assert {p.name for p in got.iterdir()} == {
            "agent.pt",
            "done.json",
            "trial.json",
            "curve.csv",
        }
    assert not (dest / "train" / "hacman_pp" / "mujoco" / "suite" / "seed2").exists()
    assert (dest / "curves" / "hacman_pp_seed1.png").exists()


def test_collect_run_keeps_finished_trials_as_trained_agents_with_cards(tmp_path, monkeypatch):
    """--agents: a finished trial becomes a trained agent (results/agents/<task>-<agent>-seed<k>)
    whose card holds the run's held-out episodes of that trial, as `evaluate` reproduces them."""
    import collect_run

    from sgmp_bench.cli import main
    from sgmp_bench.trained import load

    root = Path(__file__).resolve().parents[1]
    suite = yaml.safe_load((root / "suites" / "smoke-train.yaml").read_text())
    suite.update(policies=["hacman_pp"], agent_options={"hacman_pp": {"batch_size": 8}})
    suite["train"]["workers"] = 1
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(suite))
    run = tmp_path / "run"
    assert main(["run", str(tmp_path / "s.yaml"), "--out", str(run), "--quiet"]) == 0
    agents = tmp_path / "agents"
    argv = [
        "collect_run",
        str(run),
        str(tmp_path / "res"),
        "--agents",
        "hacman_pp",
        "--agents-dir",
        str(agents),
    ]
    monkeypatch.setattr(sys, "argv", argv)
    collect_run.main()
    (folder,) = agents.iterdir()
    assert folder.name == "doublebin-hacman_pp-seed0"
    agent = load(folder)
    h = agent.card["heldout"]
    assert agent.card["trained_by"] == "smoke-train" and h["episodes"] == suite["episodes"]
    summary = json.loads((run / "summary.json").read_text())["results"][0]
    assert h["scores"]["mujoco"]["success_rate"] == summary["success_rate"]
    assert len(h["scores"]["mujoco"]["per_episode"]) == suite["episodes"]
