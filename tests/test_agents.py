"""The four learning agents: shapes, masking, save/load, TD loss, and the toy task."""

import numpy as np
import pytest
import torch

from policies.common import ReplayBuffer, pair_mask_np
from sgmp_bench.primitives import PARAM_DIM, PRIMITIVES
from sgmp_bench.toy import ToyPointEnv
from sgmp_bench.train import make_agent
from tests.conftest import filled_buffer

AGENTS = ["hacman_pp", "pdqn", "raps", "hacman_logit"]


def _grasped_obs(obs):
    """The same observation as if the object were grasped (move_to, move_delta, open valid)."""
    o = dict(obs)
    o["valid_primitives"] = np.array([0, 0, 1, 1, 1], np.int8)
    return o


@pytest.fixture(params=AGENTS)
def agent_env(request):
    env = ToyPointEnv(24, 24)
    return make_agent(request.param, env.n_points, {"batch_size": 32}, seed=0), env


def test_actions_are_well_formed_and_admissible(agent_env):
    agent, env = agent_env
    obs, _ = env.reset(seed=1)
    for o in (obs, _grasped_obs(obs)):
        pairs = pair_mask_np(o)
        for explore in (True, False, True):
            for _ in range(5):
                action, cont = agent.act(o, explore=explore)
                k, i = action["primitive"], action["point"]
                assert o["valid_primitives"][k] == 1, "an invalid primitive was chosen"
                if PRIMITIVES[k].grounding != "none":
                    assert pairs[i, k], "the point does not suit the primitive"
                assert action["params"].shape == (PARAM_DIM,)
                assert np.all(np.abs(action["params"]) <= 1.0)
                assert cont.shape == (agent.cont_dim,) and np.all(np.isfinite(cont))
        action, cont = agent.random_action(o)
        assert o["valid_primitives"][action["primitive"]] == 1


def test_save_load_round_trip_gives_identical_actions(agent_env):
    agent, env = agent_env
    buf = filled_buffer(agent, env)
    for _ in range(3):
        agent.update(buf.sample(32, np.random.default_rng(0), agent.device))
    clone = make_agent(agent.name, env.n_points, {"batch_size": 32}, seed=123)
    clone.load_state_dict(agent.state_dict())
    obs, _ = env.reset(seed=5)
    a, _ = agent.act(obs, explore=False)
    b, _ = clone.act(obs, explore=False)
    assert a["primitive"] == b["primitive"] and a["point"] == b["point"]
    np.testing.assert_allclose(a["params"], b["params"], rtol=0, atol=1e-6)


def test_training_steps_lower_the_td_loss_on_a_fixed_batch(agent_env):
    agent, env = agent_env
    buf = filled_buffer(agent, env)
    batch = buf.sample(32, np.random.default_rng(1), agent.device)
    torch.manual_seed(0)
    with torch.no_grad():
        before = float(agent.td_loss(batch))
    for _ in range(25):
        agent.update(batch)
    torch.manual_seed(0)
    with torch.no_grad():
        after = float(agent.td_loss(batch))
    assert after < before, f"{agent.name}: TD loss {before:.4f} -> {after:.4f}"


def test_replay_buffer_save_load(tmp_path, agent_env):
    agent, env = agent_env
    buf = filled_buffer(agent, env, n=40)
    buf.save(tmp_path / "b.npz")
    other = ReplayBuffer(256, agent.cont_dim)
    other.load(tmp_path / "b.npz")
    assert other.size == 40 and other.pos == buf.pos
    for k in buf.store:
        np.testing.assert_array_equal(other.store[k][:40], buf.store[k][:40])


def test_a_zero_terminal_observation_does_not_poison_the_target(agent_env):
    """After a simulation error the env returns an all-zero observation (no valid primitive)."""
    agent, env = agent_env
    buf = filled_buffer(agent, env, n=40)
    buf.store["next_valid"][:40] = False
    buf.store["next_is_obj"][:20] = False  # the env's error observation has no object points
    buf.store["done"][:40] = 1.0
    batch = buf.sample(32, np.random.default_rng(0), agent.device)
    with torch.no_grad():
        assert np.isfinite(float(agent.td_loss(batch)))


def test_hacman_pp_admissible_q_equals_the_full_critic_map():
    env = ToyPointEnv(12, 20)
    agent = make_agent("hacman_pp", env.n_points, {}, seed=0)
    buf = filled_buffer(agent, env, n=8)
    ob = buf.sample(4, np.random.default_rng(0), agent.device).obs
    c = agent.critic
    with torch.no_grad():
        f, a = c.features(ob), agent.actor(ob)
        full = c.q_map(f, a, 1)
        fast = c.q_admissible(f, a, 1, 12)
    from policies.common import pair_mask

    m = pair_mask(ob)
    # the primitives grounded nowhere are evaluated at point 0 only; the rest on their points
    torch.testing.assert_close(fast[:, :12, :2], full[:, :12, :2])
    torch.testing.assert_close(fast[:, 12:, 2], full[:, 12:, 2])
    torch.testing.assert_close(fast[:, 0, 3:], full[:, 0, 3:])
    assert m.sum() > 0


def test_dense_and_gathered_interpolation_agree():
    from policies import networks

    torch.manual_seed(0)
    coarse = torch.randn(3, 10, 6)
    fine = torch.rand(3, 40, 3)
    idx, w = networks.three_nn(fine, torch.rand(3, 10, 3))
    dense = networks._interpolate(coarse, idx, w)
    old = networks.DENSE_INTERP_MAX
    networks.DENSE_INTERP_MAX = 0
    try:
        gathered = networks._interpolate(coarse, idx, w)
    finally:
        networks.DENSE_INTERP_MAX = old
    torch.testing.assert_close(dense, gathered)


@pytest.mark.parametrize("name", AGENTS)
@pytest.mark.parametrize("penalty", ["action_l2", "preact_l2"])
def test_action_penalties_pull_the_actions_towards_zero(name, penalty):
    """With a dominant action_l2 (or preact_l2) the actor's updates shrink its mean squared
    action."""
    env = ToyPointEnv(24, 24)
    hyper = {"batch_size": 32, "actor_update_interval": 1, penalty: 100.0, "lr": 1e-3}
    agent = make_agent(name, env.n_points, hyper, seed=0)
    buf = filled_buffer(agent, env)
    batch = buf.sample(32, np.random.default_rng(2), agent.device)
    agent.update(batch)
    with torch.no_grad():
        before = float(agent.actor(batch.obs).pow(2).mean())
    for _ in range(30):
        agent.update(batch)
    with torch.no_grad():
        after = float(agent.actor(batch.obs).pow(2).mean())
    assert after < 0.5 * before, f"{name}: mean a^2 {before:.4f} -> {after:.4f}"


def test_reward_scale_scales_the_td_target():
    """With gamma 0 the TD target is reward_scale x reward exactly."""
    env = ToyPointEnv(24, 24)
    hyper = {"batch_size": 32, "gamma": 0.0, "reward_scale": 2.5}
    agent = make_agent("hacman_pp", env.n_points, hyper, seed=0)
    batch = filled_buffer(agent, env).sample(32, np.random.default_rng(3), agent.device)
    assert float(batch.reward.abs().sum()) > 0, "the toy batch has no reward to scale"
    with torch.no_grad():
        q1, q2 = agent.q_taken(batch.obs, batch.k, batch.i, batch.cont)
        y = 2.5 * batch.reward
        expected = float(((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean())
        assert float(agent.td_loss(batch)) == pytest.approx(expected, rel=1e-5)


def test_policy_weighted_actor_objective():
    """actor_weighting 'policy' weights each admissible pair's Q by softmax(Q / beta): never below
    the plain mean, equal to it at a huge temperature; unknown weightings are refused."""
    from sgmp_bench.hyper import Hyper

    env = ToyPointEnv(24, 24)
    mean_agent = make_agent("hacman_pp", env.n_points, {"batch_size": 32}, seed=0)
    batch = filled_buffer(mean_agent, env).sample(32, np.random.default_rng(4), mean_agent.device)
    with torch.no_grad():
        mean_obj = mean_agent.actor_objective(batch.obs)
        for beta, close in ((0.01, False), (1e6, True)):
            hp = {"batch_size": 32, "actor_weighting": "policy", "temperature": beta}
            agent = make_agent("hacman_pp", env.n_points, hp, seed=0)
            agent.load_state_dict(mean_agent.state_dict())
            obj = agent.actor_objective(batch.obs)
            assert torch.all(obj >= mean_obj - 1e-5)
            assert torch.allclose(obj, mean_obj, atol=1e-5) == close
    with pytest.raises(ValueError, match="actor_weighting"):
        Hyper(actor_weighting="max")


def test_critic_layernorm_normalises_the_per_point_features():
    env = ToyPointEnv(24, 24)
    agent = make_agent("hacman_pp", env.n_points, {"critic_layernorm": True}, seed=0)
    plain = make_agent("hacman_pp", env.n_points, {}, seed=0)
    batch = filled_buffer(agent, env).sample(16, np.random.default_rng(5), agent.device)
    with torch.no_grad():
        f = agent.critic.features(batch.obs)
        assert torch.allclose(f.mean(-1), torch.zeros(f.shape[:-1]), atol=1e-5)
        assert torch.allclose(f.var(-1, unbiased=False), torch.ones(f.shape[:-1]), atol=1e-2)
        assert not torch.allclose(plain.critic.features(batch.obs).mean(-1), f.mean(-1))
    agent.update(batch)  # trains with it
