"""Trained agents a user holds: the Python API (train, save, load, predict, evaluate), the card,
`sgmp-bench evaluate` and `list agents`, and the committed agents' held-out scores."""

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sgmp_bench
from sgmp_bench.cli import main
from sgmp_bench.experiments.rundir import RunError
from sgmp_bench.trained import AGENTS_DIR, heldout_seeds, list_agents, load, read_card

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "suites" / "smoke-train.yaml"
LIFT0 = AGENTS_DIR / "liftcube-hacman_pp-seed0"
DOUBLEBIN0 = AGENTS_DIR / "doublebin-hacman_pp-seed0"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A HACMan++ agent trained for 24 steps through the Python API."""
    out = tmp_path_factory.mktemp("api")
    agent = sgmp_bench.train(SMOKE, agent="hacman_pp", out=out, overrides=["train.workers=1"])
    return agent, out


def test_train_returns_a_loaded_agent_with_its_card(tiny):
    agent, out = tiny
    assert isinstance(agent, sgmp_bench.TrainedAgent)
    folder = out / "train" / "hacman_pp" / "mujoco" / "suite" / "seed0"
    card = json.loads((folder / "card.json").read_text())
    assert card["agent"] == "hacman_pp" and card["task"] == "DoubleBin-v0"
    assert card["steps"] == 24 and card["seed"] == 0 and card["train_backend"] == "mujoco"
    assert card["observation"]["n_object_points"] == 32
    assert card["version"] == sgmp_bench.__version__ and card["trained_by"] == "smoke-train"
    # training it again finds the finished trial and loads it as it is
    mtime = (folder / "agent.pt").stat().st_mtime_ns
    again = sgmp_bench.train(SMOKE, agent="hacman_pp", out=out, overrides=["train.workers=1"])
    assert (folder / "agent.pt").stat().st_mtime_ns == mtime
    assert again.card == agent.card


def test_saved_agent_acts_identically_in_a_fresh_process(tiny, tmp_path):
    agent, _ = tiny
    folder = agent.save(tmp_path / "held")
    env = agent.make_env("mujoco")
    try:
        obs, _ = env.reset(seed=123)
    finally:
        env.close()
    np.savez(tmp_path / "obs.npz", **obs)
    mine = agent.predict(obs)
    code = (
        "import json, sys, numpy as np, sgmp_bench\n"
        f"a = sgmp_bench.load({str(folder)!r})\n"
        f"obs = dict(np.load({str(tmp_path / 'obs.npz')!r}))\n"
        "act = a.predict(obs)\n"
        "print(json.dumps({k: np.asarray(v).tolist() for k, v in act.items()}))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr
    theirs = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(theirs) == set(mine)
    for k, v in mine.items():
        np.testing.assert_array_equal(np.asarray(theirs[k]), np.asarray(v))


def test_evaluate_scores_the_agent_on_its_held_out_episodes(tiny):
    agent, _ = tiny
    env = agent.make_env("mujoco")
    try:
        r = sgmp_bench.evaluate(agent, env, n_episodes=2)
    finally:
        env.close()
    assert r["episodes"] == 2 and len(r["per_episode"]) == 2
    assert [rec["seed"] for rec in r["records"]] == heldout_seeds(agent.card, 2)
    assert r["success_rate"] == r["per_episode"].count("1") / 2
    lo, hi = r["success_ci95"]
    assert 0 <= lo <= r["success_rate"] <= hi <= 1


def test_an_env_the_agent_does_not_fit_is_refused_with_the_difference(tiny):
    agent, _ = tiny
    from sgmp_bench.env import make_env

    class Obs:
        camera_size, n_object_points, n_background_points = 64, 48, 64

    class Fits(Obs):
        n_object_points = 32

    env = make_env("DoubleBin-v0", "mujoco", {"object": "cube5"}, Obs())
    try:
        with pytest.raises(RunError, match="n_object_points: trained with 32, this env has 48"):
            sgmp_bench.evaluate(agent, env, n_episodes=1)
    finally:
        env.close()
    lift = make_env("LiftCube-v0", "mujoco", {}, Fits())  # the card's points, another task
    try:
        with pytest.raises(RunError, match="task: trained with 'DoubleBin-v0'.*'LiftCube-v0'"):
            sgmp_bench.evaluate(agent, lift, n_episodes=1)
    finally:
        lift.close()


class _Planted:
    def __reduce__(self):
        return (Path.write_text, (Path(_Planted.target), "ran"))


def test_a_planted_pickle_is_refused(tmp_path):
    folder = tmp_path / "agent"
    folder.mkdir()
    (folder / "card.json").write_text((LIFT0 / "card.json").read_text())
    _Planted.target = str(tmp_path / "pwned")
    with open(folder / "agent.pt", "wb") as f:
        pickle.dump({"actor": _Planted(), "critic": {}}, f)
    with pytest.raises(RunError, match="damaged"):
        load(folder)
    assert not (tmp_path / "pwned").exists()
    assert main(["evaluate", str(folder)]) == 2
    assert not (tmp_path / "pwned").exists()


def test_weights_without_a_card_are_not_loaded(tmp_path):
    (tmp_path / "agent.pt").write_bytes((LIFT0 / "agent.pt").read_bytes())
    with pytest.raises(RunError, match="no card.json"):
        load(tmp_path)
    assert main(["evaluate", str(tmp_path / "nowhere")]) == 2


def test_committed_agents_are_listed_and_carry_complete_cards(capsys):
    found = list_agents()
    names = {f.name for f, _ in found}
    assert {"liftcube-hacman_pp-seed0", "doublebin-hacman_pp-seed0"} <= names
    for folder, card in found:
        for key in (
            "agent",
            "task",
            "task_options",
            "observation",
            "train_backend",
            "randomize",
            "steps",
            "seed",
            "version",
            "trained_by",
        ):
            assert key in card, f"{folder.name}: card lacks {key}"
        h = card["heldout"]
        for s in h["scores"].values():
            assert len(s["per_episode"]) == s["episodes"] == h["episodes"]
            assert s["success_rate"] == pytest.approx(s["per_episode"].count("1") / s["episodes"])
    assert main(["list", "agents"]) == 0
    shown = capsys.readouterr().out
    assert all(name in shown for name in names)


@pytest.mark.parametrize("folder, n", [(LIFT0, 8), (DOUBLEBIN0, 4)])
def test_evaluate_reproduces_the_committed_held_out_episodes(folder, n):
    """The first held-out episodes of a committed agent end as its card recorded them: the
    README's numbers are what `sgmp-bench evaluate` gives on this code."""
    agent = load(folder)
    env = agent.make_env("mujoco")
    try:
        r = sgmp_bench.evaluate(agent, env, n_episodes=n)
    finally:
        env.close()
    assert r["per_episode"] == agent.card["heldout"]["scores"]["mujoco"]["per_episode"][:n]


def test_evaluate_cli_prints_the_table_and_refuses_what_it_cannot_do(tmp_path, capsys):
    out = tmp_path / "scores.json"
    assert main(["evaluate", str(LIFT0), "--episodes", "2", "--json", str(out)]) == 0
    assert "mujoco    success" in capsys.readouterr().out
    s = json.loads(out.read_text())["mujoco"]
    assert s["episodes"] == 2 and "records" not in s
    # the card recorded no randomisation to evaluate under: refused before any episode
    assert main(["evaluate", str(LIFT0), "--randomize"]) == 2
    assert "without randomisation" in capsys.readouterr().err
    assert main(["evaluate", str(LIFT0), "--episodes", "0"]) == 2
    # an unknown split or object: named, with what exists, before any episode
    assert main(["evaluate", str(LIFT0), "--split", "nonexistent_split", "--episodes", "1"]) == 2
    assert "--split 'nonexistent_split': unknown" in capsys.readouterr().err


def test_a_card_is_read_from_trial_json_where_a_trial_has_no_card(tiny, tmp_path):
    _, out = tiny
    folder = out / "train" / "hacman_pp" / "mujoco" / "suite" / "seed0"
    copy = tmp_path / "trial"
    copy.mkdir()
    for name in ("trial.json", "done.json"):
        (copy / name).write_text((folder / name).read_text())
    card = read_card(copy)
    written = json.loads((folder / "card.json").read_text())
    assert {k: v for k, v in card.items() if k != "trained_by"} == {
        k: v for k, v in written.items() if k != "trained_by"
    }


def test_a_finished_trial_is_trained_further_when_asked_for_more_steps(tmp_path, capsys):
    """`train.steps` may grow on a finished run (the API or run --resume --set): the trials go
    on from their last checkpoint, and keep the rest of their fingerprint; fewer is refused."""
    import yaml

    suite = yaml.safe_load(SMOKE.read_text())
    suite.update(policies=["hacman_pp"], agent_options={"hacman_pp": {"batch_size": 8}})
    suite["train"]["workers"] = 1
    path = tmp_path / "one.yaml"
    path.write_text(yaml.safe_dump(suite))
    out = tmp_path / "api"
    agent = sgmp_bench.train(path, out=out)
    folder = out / "train" / "hacman_pp" / "mujoco" / "suite" / "seed0"
    n_eps = len((folder / "train_episodes.jsonl").read_text().splitlines())
    longer = sgmp_bench.train(path, out=out, overrides=["train.steps=36"])
    assert json.loads((folder / "done.json").read_text())["step"] == 36
    assert longer.card["steps"] == 36 and agent.card["steps"] == 24
    trial = json.loads((folder / "trial.json").read_text())
    assert trial["config"]["train"]["steps"] == 36
    assert len((folder / "train_episodes.jsonl").read_text().splitlines()) > n_eps
    # the command line: a run, then --resume with more steps, then with fewer
    run = tmp_path / "run"
    assert main(["run", str(path), "--out", str(run), "--quiet"]) == 0
    assert main(["run", "--resume", str(run), "--quiet", "--set", "train.steps=36"]) == 0
    trial_dir = run / "train" / "hacman_pp" / "mujoco" / "suite" / "seed0"
    assert json.loads((trial_dir / "done.json").read_text())["step"] == 36
    capsys.readouterr()
    assert main(["run", "--resume", str(run), "--quiet", "--set", "train.steps=12"]) == 2
    assert "trained with another configuration" in capsys.readouterr().err


def test_a_run_folder_names_its_one_trained_agent_or_lists_them(tiny, tmp_path):
    import shutil

    from sgmp_bench.trained import load

    agent, out = tiny
    assert load(out).card == agent.card  # the run folder itself: its one agent
    run = tmp_path / "run"
    trial = Path("train") / "hacman_pp" / "mujoco" / "suite"
    shutil.copytree(out / trial / "seed0", run / trial / "seed0")
    shutil.copytree(out / trial / "seed0", run / trial / "seed1")
    with pytest.raises(RunError, match="2 trained agents; name one") as e:
        load(run)
    assert str(run / trial / "seed1") in str(e.value)
