"""One trial collecting from N environments (train.envs): workers give the results of envs in
this process, an interrupted trial resumes to the uninterrupted one, every episode has a seed of
its own, and the option leaves the fingerprints of one-env trials as they were."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch

from sgmp_bench.experiments.training import TrainingInterrupted, train_agent
from sgmp_bench.seeds import episode_seed
from tests.test_faults import CFG, HYPER, ThreeStepToy, _assert_same_run, _episodes

CFG2 = dataclasses.replace(CFG, envs=2)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("envs2") / "run"
    train_agent("hacman_pp", ThreeStepToy, CFG2, run, HYPER, progress=False, env_processes=False)
    return run


def test_envs_in_worker_processes_give_the_results_of_envs_in_this_process(tmp_path, uninterrupted):
    run = tmp_path / "run"
    train_agent("hacman_pp", ThreeStepToy, CFG2, run, HYPER, progress=False, env_processes=True)
    _assert_same_run(run, uninterrupted)


def test_an_interrupted_two_env_trial_resumes_to_the_uninterrupted_one(tmp_path, uninterrupted):
    """Ctrl-C mid-episode in both envs: the checkpoint falls at the end of the round, with both
    episodes in progress, which the resumed trial replays from their seeds and actions."""
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted, match="at step 22"):
        train_agent(
            "hacman_pp",
            lambda: ThreeStepToy(11),
            CFG2,
            run,
            HYPER,
            progress=False,
            env_processes=False,
        )
    state = torch.load(
        run / "checkpoints" / (run / "checkpoints" / "latest").read_text().strip() / "state.pt",
        weights_only=True,
    )
    assert state["step"] == 22 and all(e is not None and e["actions"] for e in state["running"])
    train_agent(
        "hacman_pp",
        ThreeStepToy,
        CFG2,
        run,
        HYPER,
        resume=True,
        progress=False,
        env_processes=False,
    )
    _assert_same_run(run, uninterrupted)


def test_every_episode_of_the_envs_has_a_seed_of_its_own(uninterrupted):
    eps = _episodes(uninterrupted)
    assert [e["episode"] for e in sorted(eps, key=lambda e: e["episode"])] == list(range(len(eps)))
    assert {e["seed"] for e in eps} == {episode_seed("training", e["episode"]) for e in eps}
    assert all(e["steps"] == 3 for e in eps)  # each env's own steps, not the trial's
    done = json.loads((uninterrupted / "done.json").read_text())
    assert done["step"] == CFG.steps  # 45 steps: 22 rounds of two, then one env alone


def test_envs_enter_the_fingerprint_only_when_more_than_one(tmp_path):
    from sgmp_bench.experiments.pipeline import trial_config
    from sgmp_bench.experiments.suite import SuiteError, load_suite

    suite = tmp_path / "s.yaml"
    suite.write_text(
        "name: s\ntask: LiftCube-v0\nbackends: [mujoco]\npolicies: [hacman_pp]\n"
        "train: {steps: 10}\n"
    )
    one = trial_config(load_suite(suite), "hacman_pp", 0)
    assert "envs" not in one["train"]  # committed trials keep their fingerprints
    two = trial_config(load_suite(suite, ["train.envs=2"]), "hacman_pp", 0)
    assert two["train"]["envs"] == 2
    with pytest.raises(SuiteError, match="envs"):
        load_suite(suite, ["train.envs=0"])


def test_a_suite_trains_with_two_engine_envs_in_workers(tmp_path):
    """The pipeline's env factory reaches worker processes (MuJoCo DoubleBin, two envs)."""
    import sgmp_bench
    from sgmp_bench.experiments.rundir import read_json

    smoke = "suites/smoke-train.yaml"
    sets = ["train.envs=2", "train.workers=1", "train.steps=12", "train.eval_every=12"]
    a = sgmp_bench.train(smoke, agent="pdqn", out=tmp_path / "a", overrides=sets)
    folder = tmp_path / "a" / "train" / "pdqn" / "mujoco" / "suite" / "seed0"
    assert read_json(folder / "done.json", "done")["step"] == 12
    eps = _episodes(folder)
    assert len({e["seed"] for e in eps}) == len(eps) >= 4  # 3-step episodes from two envs
    assert a.card["steps"] == 12


class LiftEnv:
    """A small MuJoCo LiftCube env; with `at`, it sends this process SIGINT at its at-th step."""

    def __new__(cls, at: int | None = None):
        import os
        import signal

        from sgmp_bench.env import SgmpEnv

        env = SgmpEnv(
            "LiftCube-v0", "mujoco", camera_size=48, n_object_points=16, n_background_points=32
        )
        if at is not None:
            step, calls = env.step, [0]

            def interrupting(action):
                calls[0] += 1
                if calls[0] == at:
                    os.kill(os.getpid(), signal.SIGINT)
                return step(action)

            env.step = interrupting
        return env


def test_engine_episodes_in_progress_are_replayed_on_resume(tmp_path):
    """MuJoCo, two envs, Ctrl-C mid-episode: the resumed trial replays both engines' episodes
    from their seeds and actions and ends with the uninterrupted trial's weights and episodes."""
    cfg = dataclasses.replace(
        CFG, steps=12, random_steps=4, eval_every=12, eval_episodes=1, checkpoint_every=4, envs=2
    )
    ref = tmp_path / "ref"
    train_agent("pdqn", LiftEnv, cfg, ref, HYPER, progress=False, env_processes=False)
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted):
        train_agent(
            "pdqn", lambda: LiftEnv(4), cfg, run, HYPER, progress=False, env_processes=False
        )
    state = torch.load(
        run / "checkpoints" / (run / "checkpoints" / "latest").read_text().strip() / "state.pt",
        weights_only=True,
    )
    assert any(e is not None and e["actions"] for e in state["running"])
    train_agent("pdqn", LiftEnv, cfg, run, HYPER, resume=True, progress=False, env_processes=False)
    _assert_same_run(run, ref)
