"""A whole training step of each agent on DoubleBin at the learning suites' recipe (pytest-
benchmark timings, not correctness; `make bench` pins them to one core).

One round = what `train_agent` does per environment step after the random phase: the agent acts
on the observation (exploring), the env steps (MuJoCo, 5 cm cube, se2 goals, 64 + 192 points,
the hand's points), the next observation's geometry is computed for the buffer and stored, and
half an update runs (an update every second round, batch 32: `updates_per_step: 0.5`). The
options are learning-doublebin-demos' (positions, hand flag and goal features, the `cpu` net).
`extra_info["env_steps_per_s"]` is 1 / mean round time.
"""

import numpy as np
import pytest

from policies.common import ReplayBuffer, obs_arrays
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.training import make_agent

AGENTS = ["hacman_pp", "pdqn", "raps", "hacman_logit"]
OPTIONS = {"batch_size": 32, "pos_feature": True, "hand_feature": True, "goal_features": True}


@pytest.fixture(scope="module")
def doublebin():
    env = SgmpEnv(
        "DoubleBin-v0",
        "mujoco",
        task_options={"object": "cube5", "goal_mode": "se2"},
        camera_size=128,
        n_object_points=64,
        n_background_points=192,
        hand="points",
    )
    yield env
    env.close()


@pytest.mark.parametrize("agent_name", AGENTS)
def test_training_step(benchmark, doublebin, agent_name):
    env = doublebin
    agent = make_agent(
        agent_name, env.n_points, OPTIONS, seed=0, task_defaults=env.task.agent_defaults()
    )
    buf = ReplayBuffer(512, agent.cont_dim)
    rng = np.random.default_rng(0)
    state = {"episode": 0, "round": 0}
    obs, _ = env.reset(seed=0)
    state["obs"], state["arrays"] = obs, obs_arrays(obs, agent.cfg)
    for _ in range(40):  # a buffer to sample from: random transitions, untimed
        action, cont = agent.random_action(state["obs"])
        nxt, r, term, trunc, _ = env.step(action)
        nxt_a = obs_arrays(nxt, agent.cfg)
        buf.add(state["arrays"], action["primitive"], action["point"], cont, r, term, nxt_a)
        if term or trunc:
            state["episode"] += 1
            nxt, _ = env.reset(seed=state["episode"])
            nxt_a = obs_arrays(nxt, agent.cfg)
        state["obs"], state["arrays"] = nxt, nxt_a

    def setup():  # episode ends reset outside the timed part, as the primitive-step bench does
        if state.get("done"):
            state["episode"] += 1
            obs, _ = env.reset(seed=state["episode"])
            state.update(obs=obs, arrays=obs_arrays(obs, agent.cfg), done=False)
        return (), {}

    def step():
        action, cont = agent.act(state["obs"], explore=True, arrays=state["arrays"])
        nxt, r, term, trunc, _ = env.step(action)
        nxt_a = obs_arrays(nxt, agent.cfg)
        buf.add(state["arrays"], action["primitive"], action["point"], cont, r, term, nxt_a)
        state["round"] += 1
        if state["round"] % 2 == 0:
            agent.update(buf.sample(agent.hp.batch_size, rng, agent.device))
        state.update(obs=nxt, arrays=nxt_a, done=term or trunc)

    benchmark.pedantic(step, setup=setup, rounds=40, warmup_rounds=2)
    if benchmark.stats is not None:
        benchmark.extra_info["env_steps_per_s"] = round(1.0 / benchmark.stats.stats.mean, 2)
    assert buf.size > 40
