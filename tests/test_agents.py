"""The four learning agents: shapes, masking, save/load, TD loss, and the toy task."""

import dataclasses

import numpy as np
import pytest
import torch

from policies.common import K, ReplayBuffer, obs_arrays, pair_mask_np
from sgmp_bench.experiments.training import make_agent
from sgmp_bench.primitives import PARAM_DIM, PRIMITIVES
from sgmp_bench.toy import ToyPointEnv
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


def test_acting_on_precomputed_arrays_is_acting_on_the_observation(agent_env, monkeypatch):
    """The training loop hands `act` the observation's stored arrays (computed once, for the
    buffer): the actions must be those `act` computes from the observation itself."""
    agent, env = agent_env
    obs, _ = env.reset(seed=3)
    for o in (obs, _grasped_obs(obs)):
        arrays = obs_arrays(o, agent.cfg)
        for explore in (True, False):
            agent.rng = np.random.default_rng(5)
            plain = agent.act(o, explore=explore)
            agent.rng = np.random.default_rng(5)
            given = agent.act(o, explore=explore, arrays=arrays)
            assert plain[0]["primitive"] == given[0]["primitive"]
            assert plain[0]["point"] == given[0]["point"]
            np.testing.assert_array_equal(plain[1], given[1])
    # and given arrays, the geometry is not computed again
    import policies.common  # noqa: PLC0415

    def refuse(*a, **k):
        raise AssertionError("obs_arrays computed again")

    monkeypatch.setattr(policies.common, "obs_arrays", refuse)
    agent.act(obs, explore=True, arrays=obs_arrays(obs, agent.cfg))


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
    for _ in range(40):  # BatchNorm's running statistics (used in eval mode) settle too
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


def test_hacman_pp_grounded_q_equals_the_full_critic_map():
    """Evaluating each primitive only on its grounded points, in the rows where it is valid,
    gives the full map's values there."""
    env = ToyPointEnv(12, 20)
    agent = make_agent("hacman_pp", env.n_points, {}, seed=0)
    buf = filled_buffer(agent, env, n=8)
    ob = buf.sample(4, np.random.default_rng(0), agent.device).obs
    ob = ob._replace(valid=torch.tensor([[1, 1, 0, 0, 0], [0, 0, 1, 1, 1]] * 2, dtype=torch.bool))
    c = agent.critic
    with torch.no_grad():
        full = c.q_map(c.features(ob), agent.actor(ob), 1)
        fast, params = agent.grounded_q(agent.actor, c, ob, False, (1,))
    free, held = [0, 2], [1, 3]
    torch.testing.assert_close(fast[free, :12, :2], full[free, :12, :2])
    torch.testing.assert_close(fast[held, 12:, 2], full[held, 12:, 2])
    torch.testing.assert_close(fast[held, 0, 3:], full[held, 0, 3:])
    torch.testing.assert_close(params[free, :12, :2], agent.actor(ob)[free, :12, :2])
    assert float(fast[free][..., 2:].abs().sum()) == 0.0  # not evaluated where invalid


def test_fused_twin_minimum_is_the_minimum_of_the_twins():
    """CriticMap.q_min (both twins' first layers as one matmul) gives min(q(0), q(1)) and the
    same gradients, for every primitive, and q(t) for one twin; so does HACMan-logit's."""
    agent = make_agent("hacman_pp", 48, {}, seed=0)
    c = agent.critic
    f = torch.randn(3, 7, agent.cfg.point_dim, requires_grad=True)
    a = torch.rand(3, 7, PARAM_DIM) * 2 - 1
    for k in range(K):
        fused = c.q_min(k, f, a)
        direct = torch.minimum(c.q(0, k, f, a), c.q(1, k, f, a))
        torch.testing.assert_close(fused, direct)
        (g,) = torch.autograd.grad(fused.sum(), f)
        (want,) = torch.autograd.grad(direct.sum(), f)
        torch.testing.assert_close(g, want)
        torch.testing.assert_close(c.q_min(k, f, a, (1,)), c.q(1, k, f, a))
    assert not torch.equal(c.q(0, 0, f, a), c.q(1, 0, f, a))  # the twins differ
    logit = make_agent("hacman_logit", 48, {}, seed=0).critic
    x = torch.rand(3, 7, logit.heads[0][0].in_features - agent.cfg.point_dim) * 2 - 1
    want = torch.minimum(logit.q(f, x, 0), logit.q(f, x, 1))
    torch.testing.assert_close(logit.q_min(f, x), want)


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


def _concatenate_then_propagate(net, pos, feats, geom):
    """PointNet2's per-point features computed the direct way: each feature-propagation level's
    whole MLP on [interpolated (or broadcast) coarse features, skip features]."""
    from policies.networks import _gather, _interpolate, normalise_cloud

    pos, scale = normalise_cloud(pos)
    feats = feats.clone()
    feats[..., net.vectors] = feats[..., net.vectors] / scale
    if net.cfg.pos_feature:
        feats = torch.cat([feats, pos], -1)
    c1 = _gather(pos, geom["fps1"])
    g1 = _gather(torch.cat([pos, feats], -1), geom["group1"])
    f1 = net.sa1(torch.cat([g1[..., :3] - c1[:, :, None], g1[..., 3:]], -1)).amax(2)
    c2 = _gather(c1, geom["fps2"])
    g2 = _gather(torch.cat([c1, f1], -1), geom["group2"])
    f2 = net.sa2(torch.cat([g2[..., :3] - c2[:, :, None], g2[..., 3:]], -1)).amax(2)
    glob = net.glob(torch.cat([c2, f2], -1)).amax(1)
    up3 = net.fp3(torch.cat([glob[:, None].expand(-1, f2.shape[1], -1), f2], -1))
    up2 = net.fp2(torch.cat([_interpolate(up3, geom["nn21"], geom["w21"]), f1], -1))
    return net.fp1(torch.cat([_interpolate(up2, geom["nn10"], geom["w10"]), feats], -1))


@pytest.mark.parametrize(
    ("size", "points", "norm", "pos_feature"),
    [
        ("cpu", (64, 192), "batch", False),
        ("cpu", (64, 192), "cloud", True),
        ("small", (30, 90), "none", False),
        ("paper", (400, 1000), "batch", False),  # gathered, not dense, interpolation
    ],
)
def test_propagation_with_the_first_layer_moved_is_the_direct_one(size, points, norm, pos_feature):
    """PointNet2 applies each propagation level's first Linear to the coarse rows before
    interpolating (the same function, fewer rows): its features and gradients equal the direct
    computation's, in train mode (batch statistics) and eval mode, and at a size that takes the
    gathered interpolation."""
    from policies.common import FLOW, N_FEATS
    from policies.networks import NET_SIZES, PointNet2, compute_geometry

    cfg = dataclasses.replace(NET_SIZES[size], pos_feature=pos_feature)
    torch.manual_seed(0)
    # in float64: in float32 the two orders of summation can break a near-tie of a max-pool
    # the other way, which sends a gradient to another point (a 1.35 difference, seen at the
    # paper size when the file ran alone)
    net = PointNet2(N_FEATS, cfg, norm, FLOW).double()
    b, n = 3, sum(points)
    pos = torch.rand(b, n, 3, dtype=torch.float64) * 0.5
    feats = torch.randn(b, n, N_FEATS, dtype=torch.float64)
    is_obj = torch.zeros(b, n, dtype=torch.bool)
    is_obj[:, : points[0]] = True
    geom = compute_geometry(pos, cfg, is_obj)
    for mode in (True, False):
        net.train(mode)
        fast, _ = net(pos, feats, dict(geom))
        grads = torch.autograd.grad(fast.square().sum(), list(net.parameters()))
        direct = _concatenate_then_propagate(net, pos, feats, geom)
        want = torch.autograd.grad(direct.square().sum(), list(net.parameters()))
        top = float(direct.detach().abs().max())
        torch.testing.assert_close(fast, direct, rtol=1e-9, atol=1e-10 * top)
        scale = max(float(w.abs().max()) for w in want)
        for g, w in zip(grads, want, strict=True):  # (a bias before a BatchNorm: 0 up to rounding)
            torch.testing.assert_close(g, w, rtol=1e-8, atol=1e-10 * scale)
    assert float(fast.detach().std(1).mean()) > 1e-3  # not a degenerate (constant) output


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
    mean_agent = make_agent(
        "hacman_pp", env.n_points, {"batch_size": 32, "actor_weighting": "mean"}, seed=0
    )
    batch = filled_buffer(mean_agent, env).sample(32, np.random.default_rng(4), mean_agent.device)
    with torch.no_grad():
        mean_obj = mean_agent.actor_objective(batch)
        for beta, close in ((0.01, False), (1e6, True)):
            hp = {"batch_size": 32, "actor_weighting": "policy", "temperature": beta}
            agent = make_agent("hacman_pp", env.n_points, hp, seed=0)
            agent.load_state_dict(mean_agent.state_dict())
            obj = agent.actor_objective(batch)
            assert torch.all(obj >= mean_obj - 1e-5)
            assert torch.allclose(obj, mean_obj, atol=1e-5) == close
    with pytest.raises(ValueError, match="actor_weighting"):
        Hyper(actor_weighting="max")


@pytest.mark.parametrize("name", AGENTS)
def test_exploration_is_uniform_over_the_admissible_primitives(name):
    """Random warm-up actions from grasped states choose move_to, move_delta and open_gripper
    equally often (within 5 points of 1/3 over 2000 draws), though move_to has 24 background
    points and the other two one entry each; from free states poke and grasp each get 1/2."""
    env = ToyPointEnv(24, 24)
    agent = make_agent(name, env.n_points, {}, seed=0)
    obs, _ = env.reset(seed=3)
    for o, allowed in ((_grasped_obs(obs), [2, 3, 4]), (obs, [0, 1])):
        counts = np.bincount(
            [agent.random_action(o)[0]["primitive"] for _ in range(2000)], minlength=len(PRIMITIVES)
        )
        freq = counts / counts.sum()
        assert set(np.flatnonzero(counts)) <= set(allowed)
        np.testing.assert_allclose(freq[allowed], 1 / len(allowed), atol=0.05, err_msg=name)


@pytest.mark.parametrize("name", ["hacman_pp", "hacman_logit"])
def test_the_epsilon_branch_is_primitive_first(name):
    """With epsilon 1 every exploring action is the epsilon branch: primitive-first as well."""
    env = ToyPointEnv(24, 24)
    agent = make_agent(name, env.n_points, {"epsilon": 1.0}, seed=0)
    o = _grasped_obs(env.reset(seed=4)[0])
    ks = [agent.act(o, explore=True)[0]["primitive"] for _ in range(600)]
    freq = np.bincount(ks, minlength=len(PRIMITIVES))[2:] / len(ks)
    np.testing.assert_allclose(freq, 1 / 3, atol=0.06, err_msg=name)


def test_the_critic_map_softmax_carries_the_count_prior():
    """Equal Q everywhere: softmax(Q / beta - log n_k) gives each admissible primitive equal mass,
    and the TD target's expectation uses the same weights."""
    from policies.common import count_prior, masked_softmax_expectation, pair_mask, sample_masked

    env = ToyPointEnv(24, 24)
    agent = make_agent("hacman_pp", env.n_points, {}, seed=0)
    buf = filled_buffer(agent, env, n=4)
    ob = buf.sample(1, np.random.default_rng(0), agent.device).obs
    ob = ob._replace(valid=torch.tensor([[False, False, True, True, True]]))
    mask = pair_mask(ob)
    prior = count_prior(mask)
    rng = np.random.default_rng(0)
    q = torch.zeros(mask.shape[1:])
    ks = [sample_masked(q, mask[0], 0.1, 0.0, rng, False, prior[0]) % K for _ in range(1500)]
    np.testing.assert_allclose(np.bincount(ks, minlength=K)[2:] / 1500, 1 / 3, atol=0.05)
    # a Q of 1 on move_delta's single entry, 0 elsewhere: its weight is exactly 1/3
    q = torch.zeros(mask.shape)
    q[0, 0, 3] = 1.0
    v = masked_softmax_expectation(q, mask, 1e6, prior=prior)
    assert float(v) == pytest.approx(1 / 3, abs=1e-4)


@pytest.mark.parametrize("net", ["cpu", "small"])
def test_actor_map_parameters_differ_between_points(net):
    """After 400 updates on a fixed buffer of random actions (half of them from grasped
    states, so every head is trained) the actor's move_to parameters vary across the object
    points of one observation (std > 0.02) and fewer than half of them are saturated: the
    per-point features are not one vector broadcast to every point (which gives 0)."""
    torch.manual_seed(0)
    env = ToyPointEnv(32, 64)
    agent = make_agent("hacman_pp", env.n_points, {"batch_size": 16, "net": net}, seed=0)
    buf = filled_buffer(agent, env, n=256, capacity=256)
    rng = np.random.default_rng(0)
    held = np.arange(0, 256, 2)
    buf.store["obs_valid"][held] = np.array([0, 0, 1, 1, 1], bool)
    for j in held:
        k = int(rng.integers(2, 5))
        buf.store["k"][j] = k
        buf.store["i"][j] = (
            int(rng.choice(np.flatnonzero(~buf.store["obs_is_obj"][j]))) if k == 2 else 0
        )
    for _ in range(400):
        agent.update(buf.sample(16, rng, agent.device))
    batch = buf.sample(32, rng, agent.device)
    with torch.no_grad():
        move_to = agent.actor(batch.obs)[..., 2, :]  # (B, N, 5)
    obj = batch.obs.is_obj
    spread = torch.stack([move_to[r][obj[r]].std(0).mean() for r in range(len(obj))]).mean()
    saturated = (move_to[obj].abs() > 0.99).float().mean()
    # measured (32 + 64 points, batch 16): 0.034 and 0.038 for the two networks after 400
    # updates (on other batches: 0.006-0.008 after 100, 0.052-0.053 after 1000), none saturated
    assert float(spread) > 0.02, f"move_to parameters barely differ across points: {spread:.4f}"
    assert float(saturated) < 0.5, f"{saturated:.0%} of the move_to parameters are saturated"


def test_hacman_logit_target_on_selectable_points_equals_the_full_computation():
    """The target evaluated only on each row's selectable points equals the one over all."""
    from policies.common import masked_softmax_expectation
    from policies.hacman_logit import _point_mask

    env = ToyPointEnv(12, 20)
    agent = make_agent("hacman_logit", env.n_points, {}, seed=0)
    ob = filled_buffer(agent, env, n=8).sample(4, np.random.default_rng(0), agent.device).obs
    ob = ob._replace(valid=torch.tensor([[1, 1, 0, 0, 0], [0, 0, 1, 1, 1]] * 2, dtype=torch.bool))
    # without smoothing noise the two computations must agree exactly
    agent.hp = agent.hp.__class__(**{**agent.hp.__dict__, "target_noise": 0.0})
    with torch.no_grad():
        fast = agent.target_value(ob)
        f = agent.critic_target.features(ob)
        a = agent.actor_target(ob)
        q = torch.minimum(agent.critic_target.q(f, a, 0), agent.critic_target.q(f, a, 1))
        full = masked_softmax_expectation(q, _point_mask(ob), agent.hp.temperature)
    torch.testing.assert_close(fast, full)


def test_yaw_pairs_are_squashed_radially():
    """(theta_x, theta_y) keep their direction and land inside the unit disk however large the
    pre-activation; the other outputs are tanh; masked dimensions are 0."""
    from policies.networks import Squash

    sq = Squash(torch.tensor([1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0]), yaw_at=(2, 5))
    x = torch.tensor([[0.5, -20.0, 30.0, -40.0, 3.0, 1e-9, 0.0]])
    y = sq(x)[0]
    torch.testing.assert_close(y[:2], torch.tanh(x[0, :2]))
    torch.testing.assert_close(torch.atan2(y[2], y[3]), torch.atan2(x[0, 2], x[0, 3]))
    assert float(y[2:4].norm()) == pytest.approx(1.0, abs=1e-6)
    assert float(y[4]) == 0.0 and torch.isfinite(y).all()
    assert float(y[5:7].norm()) < 1e-6


def test_task_defaults_sit_between_the_agent_defaults_and_the_suite_options():
    task = {"temperature": 1.5, "td_min": -3.0, "td_max": 0.0, "actor_update_interval": 7}
    agent = make_agent("pdqn", 48, {"temperature": 0.7}, seed=0, task_defaults=task)
    assert agent.hp.temperature == 0.7  # the suite's option wins
    assert (agent.hp.td_min, agent.hp.td_max) == (-3.0, 0.0)  # the task's default applies
    assert agent.hp.actor_update_interval == 7  # over the agent's own default (1)
    assert make_agent("pdqn", 48, {}, seed=0).hp.actor_update_interval == 1


def test_every_task_gives_valid_agent_defaults():
    from sgmp_bench import registry
    from sgmp_bench.hyper import Hyper

    for name in registry.names("task"):
        defaults = registry.make_task(name).agent_defaults()
        Hyper.from_dict(defaults)  # known options, consistent values
        if "td_min" in defaults:
            assert defaults["td_min"] < 0 <= defaults.get("td_max", 0), name


def test_the_td_target_is_clamped():
    """With gamma 0 the target is reward_scale x reward, clamped to [td_min, td_max]."""
    env = ToyPointEnv(24, 24)
    hyper = {"batch_size": 32, "gamma": 0.0, "reward_scale": 3.0, "td_min": 0.5, "td_max": 2.0}
    agent = make_agent("hacman_pp", env.n_points, hyper, seed=0)
    batch = filled_buffer(agent, env).sample(32, np.random.default_rng(3), agent.device)
    assert {0.0, 1.0} <= set(batch.reward.tolist())
    y = agent.td_target(batch)
    torch.testing.assert_close(y, (3.0 * batch.reward).clamp(0.5, 2.0))


def test_batchnorm_statistics_reach_the_targets_and_acting_uses_eval_mode(agent_env):
    from policies.networks import PointBatchNorm

    agent, env = agent_env
    buf = filled_buffer(agent, env)
    for _ in range(4):
        agent.update(buf.sample(32, np.random.default_rng(0), agent.device))
    pairs = [
        (m, mt)
        for net, tgt in ((agent.critic, agent.critic_target), (agent.actor, agent.actor_target))
        for m, mt in zip(net.modules(), tgt.modules(), strict=True)
        if isinstance(m, PointBatchNorm)
    ]
    assert pairs, "the default backbone has BatchNorm layers"
    for m, mt in pairs:
        assert not m.training and not mt.training  # eval mode outside an update
        torch.testing.assert_close(m.running_mean, mt.running_mean)
    # the statistics did move (the baselines leave their unused propagation levels untouched)
    assert any(float(m.running_var.sub(1).abs().max()) > 0 for m, _ in pairs)


def test_a_trained_agent_is_loaded_with_the_options_it_was_trained_with(tmp_path):
    from sgmp_bench.experiments.training import load_trained

    agent = make_agent("hacman_pp", 48, {"temperature": 0.7, "td_min": -2.0}, seed=0)
    torch.save(agent.state_dict(), tmp_path / "agent.pt")
    loaded = load_trained("hacman_pp", tmp_path, 48, {}, seed=0)
    assert (loaded.hp.temperature, loaded.hp.td_min) == (0.7, -2.0)


def test_cloud_norm_depends_on_its_own_cloud_only():
    """`norm: cloud` normalises each channel over one cloud's points: zero mean, unit variance,
    and the same output for a cloud whatever else is in the batch (no batch statistics)."""
    from policies.networks import CloudNorm

    torch.manual_seed(0)
    norm = CloudNorm(6)
    x = torch.randn(3, 40, 8, 6) * 5 + 2
    y = norm(x)
    torch.testing.assert_close(y.mean((1, 2)), torch.zeros(3, 6), atol=1e-5, rtol=0)
    torch.testing.assert_close(y.var((1, 2), unbiased=False), torch.ones(3, 6), atol=1e-3, rtol=0)
    torch.testing.assert_close(norm(x[:1]), y[:1])
    agent = make_agent("hacman_pp", 48, {"norm": "cloud"}, seed=0)
    assert any(isinstance(m, CloudNorm) for m in agent.critic.modules())


def test_set_abstraction_samples_a_small_object_as_finely_as_its_points():
    """A 4 cm cube among a 0.8 m table (LiftCube's 64 + 192 points): one metric farthest-point
    sampling gave the cube 1 of 64 centroids, so every cube point interpolated the same features.
    With the mask, object and background are sampled apart at the same ratio."""
    from policies.networks import NET_SIZES, compute_geometry

    rng = np.random.default_rng(0)
    for _ in range(5):
        n_obj = int(rng.integers(20, 100))
        cube = rng.uniform(-0.02, 0.02, (n_obj, 3)) + [rng.uniform(-0.3, 0.3), 0.0, 0.02]
        table = np.c_[rng.uniform(-0.4, 0.4, (256 - n_obj, 2)), np.zeros(256 - n_obj)]
        pos = torch.tensor(np.r_[cube, table], dtype=torch.float32)[None]
        is_obj = torch.zeros(1, 256, dtype=torch.bool)
        is_obj[0, :n_obj] = True
        cfg = NET_SIZES["cpu"]
        plain = compute_geometry(pos, cfg)
        split = compute_geometry(pos, cfg, is_obj)
        n1 = split["fps1"].shape[1]
        assert plain["fps1"].shape == split["fps1"].shape
        assert int(is_obj[0, plain["fps1"][0]].sum()) <= 3  # the defect
        on_obj = is_obj[0, split["fps1"][0]]
        assert abs(int(on_obj.sum()) - round(n1 * n_obj / 256)) <= 1
        assert len(set(split["fps1"][0].tolist())) == n1  # no centroid twice
        assert int(on_obj[split["fps2"][0]].sum()) >= 1
        # cube points interpolate mostly from cube centroids, and not all from the same three
        nn = split["nn10"][0, :n_obj]
        assert float(on_obj[nn].float().mean()) > 0.8
        assert len({tuple(sorted(r)) for r in nn.tolist()}) >= n1 * n_obj // 256


def test_pos_feature_tells_apart_points_of_a_flat_floor():
    """Without positions as features, a regular floor grid's interior points all have the same
    neighbourhood shape, so a freshly built backbone gives them (nearly) the same features
    wherever they are; with `pos_feature` their features depend on where they are. The option
    reaches every agent's backbones."""
    from policies.networks import NET_SIZES, PointNet2, compute_geometry

    g = np.linspace(-0.3, 0.3, 16)
    floor = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    pos = torch.tensor(np.c_[floor, np.zeros(len(floor))], dtype=torch.float32)[None]
    feats = torch.zeros(1, len(floor), 4)
    interior = torch.tensor((np.abs(floor) < 0.2).all(1))
    spread = {}
    for flag in (False, True):
        cfg = dataclasses.replace(NET_SIZES["cpu"], pos_feature=flag)
        torch.manual_seed(0)
        net = PointNet2(4, cfg, norm="none").eval()
        with torch.no_grad():
            f, _ = net(pos, feats, compute_geometry(pos, cfg))
        f = f[0, interior]
        spread[flag] = float((f - f.mean(0)).norm(dim=1).mean() / f.norm(dim=1).mean())
    assert spread[False] < 0.02 and spread[True] > 0.1, spread
    for name in AGENTS:
        agent = make_agent(name, 48, {"pos_feature": True}, seed=0)
        assert agent.cfg.pos_feature
        assert agent.critic.backbone.sa1[0].in_features == 4 + 3 + 3


def test_farthest_point_sampling_picks_the_farthest_point_each_time():
    """Each pick is the (first) point farthest from the picks so far, the first the farthest
    from the (member) mean; non-members never picked while members remain; duplicated points
    (ties) break to the lowest index. Checked against the definition, written out per pick."""
    from policies.networks import farthest_point_sample

    rng = np.random.default_rng(0)
    for t in range(20):
        b, n_pts, n = (1, 256, 64) if t % 2 else (3, 100, 30)
        pos = rng.normal(size=(b, n_pts, 3)).astype(np.float32)
        pos[:, 10] = pos[:, 3]  # a duplicate: a tie
        member = rng.random((b, n_pts)) < 0.5 if t % 4 < 2 else None
        if member is not None:
            member[:, 0] = True
        got = farthest_point_sample(
            torch.from_numpy(pos), n, None if member is None else torch.from_numpy(member)
        )
        assert got.dtype == torch.long and got.shape == (b, n)
        for r in range(b):
            ok = np.ones(n_pts, bool) if member is None else member[r]
            p = pos[r]
            mean = p[ok].mean(0)
            dist = np.where(ok, np.inf, -np.inf).astype(np.float32)
            want = [int(np.argmax(np.minimum(((p - mean) ** 2).sum(-1), dist)))]
            for _ in range(n - 1):
                dist = np.minimum(dist, ((p - p[want[-1]]) ** 2).sum(-1))
                want.append(int(np.argmax(dist)))
            assert got[r].tolist() == want
            if ok.sum() >= n:
                assert ok[got[r].numpy()].all() and len(set(want)) == n
