"""The online recipe's learner pieces: n-step returns in the replay buffer, failure values in
the TD target, the online scales of the demonstration terms, TD3+BC's normalised actor loss and
trials started from a trained network (`train.init`)."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from policies.common import FAILED, GOES_ON, TERMINAL, ReplayBuffer, mixed_sample
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.suite import DemoOptions, TrainOptions
from sgmp_bench.experiments.training import make_agent, train_agent
from sgmp_bench.toy import ToyPointEnv
from tests.conftest import filled_buffer

GAMMA = 0.9


def _obs(t: int) -> dict[str, np.ndarray]:
    return {"x": np.array([t], np.float32)}


def _episodes():
    """Two envs' episodes, interleaved: env 0 runs 5 steps and terminates in failure, env 1
    runs 3 steps and is truncated, then 2 steps and terminates in success."""
    out = []  # (env, t, reward, done, ended, failed)
    a = [(0, t, -0.1 * (t + 1), t == 4, t == 4, t == 4) for t in range(5)]
    b = [(1, 100 + t, -0.01 * (t + 1), False, t == 2, False) for t in range(3)]
    b += [(1, 110 + t, -0.02 * (t + 1), t == 1, t == 1, False) for t in range(2)]
    for j in range(max(len(a), len(b))):
        out += [x[j] for x in (a, b) if j < len(x)]
    return out


def _fill(buf: ReplayBuffer, steps) -> None:
    for env, t, r, done, ended, failed in steps:
        buf.add(_obs(t), 0, 0, np.zeros(1), r, done, _obs(t + 1), env, ended, failed)


def _expected(steps, n: int):
    """Each row's (return, steps, end, bootstrap observation) by the plain definition."""
    rows = list(steps)
    out = []
    for j, (env, _, _, _, _, _) in enumerate(rows):
        later = [x for x in rows[j:] if x[0] == env]
        ep, m = [], 0
        for x in later:  # the same episode, up to its end or n steps
            ep.append(x)
            m += 1
            if x[4] or m == n:
                break
        ret = sum(GAMMA**q * x[2] for q, x in enumerate(ep))
        last = ep[-1]
        end = (FAILED if last[5] else TERMINAL) if last[3] else GOES_ON
        out.append((ret, len(ep), end, last[1] + 1))
    return out


@pytest.mark.parametrize("n", [1, 2, 3, 10])
def test_n_step_returns_are_the_discounted_sums_of_each_episode_s_next_rewards(n):
    steps = _episodes()
    buf = ReplayBuffer(64, 1, n_step=n, gamma=GAMMA)
    _fill(buf, steps)
    rows = buf.rows(10_000, np.random.default_rng(0))
    got = {
        int(x): (r, s, e, nx)
        for x, r, s, e, nx in zip(
            rows["obs_x"][:, 0],
            rows["ret"],
            rows["steps"],
            rows["end"],
            rows["next_x"][:, 0],
            strict=True,
        )
    }
    for (_, t, *_), (ret, m, end, nxt) in zip(steps, _expected(steps, n), strict=True):
        r, s, e, nx = got[t]
        assert r == pytest.approx(ret, abs=1e-6) and s == m and e == end, (n, t)
        assert nx == nxt, (n, t)  # the next observation is the one after the last step


def test_a_buffer_with_returns_survives_save_load_and_a_larger_ring(tmp_path):
    steps = _episodes()
    small = ReplayBuffer(6, 1, n_step=3, gamma=GAMMA)  # wraps: 10 rows into 6
    _fill(small, steps[:7])
    small.save(tmp_path / "b.npz")
    for cap in (6, 20):  # the same ring, and one trained further (the oldest row first)
        big = ReplayBuffer(cap, 1, n_step=3, gamma=GAMMA)
        big.load(tmp_path / "b.npz")
        ref = ReplayBuffer(6, 1, n_step=3, gamma=GAMMA)
        ref.load(tmp_path / "b.npz")
        _fill(big, steps[7:])
        _fill(ref, steps[7:])
        want = {
            int(o): (r, s, int(nx))
            for o, r, s, nx in zip(
                ref.store["obs_x"][:, 0],
                ref.store["ret"],
                ref.store["steps"],
                ref.store["next_x"][ref.store["nth"], 0],
                strict=True,
            )
        }
        have = {
            int(o): (r, s, int(nx))
            for o, r, s, nx in zip(
                big.store["obs_x"][: big.size, 0],
                big.store["ret"][: big.size],
                big.store["steps"][: big.size],
                big.store["next_x"][big.store["nth"][: big.size], 0],
                strict=True,
            )
        }
        for t, v in want.items():  # rows both still hold
            if t in have:
                assert have[t][0] == pytest.approx(v[0]) and have[t][1:] == v[1:], (cap, t)
    plain = ReplayBuffer(6, 1)
    with pytest.raises(ValueError, match="n-step"):
        plain.load(tmp_path / "b.npz")


def test_the_n_step_target_bootstraps_after_its_steps_and_failures_take_their_value():
    env = ToyPointEnv(12, 12)
    hyper = {"n_step": 3, "failure_value": -5.0, "gamma": GAMMA, "reward_scale": 2.0}
    agent = make_agent("hacman_pp", env.n_points, hyper, seed=0)
    buf = filled_buffer(agent, env, n=60)
    assert buf.n_step == 3
    # the toy's episodes are one step long: returns of other lengths and ends, as stored
    buf.store["end"][:10] = FAILED
    buf.store["end"][10:20] = TERMINAL
    buf.store["end"][20:40] = GOES_ON
    buf.store["steps"][20:40] = 3
    b = buf.sample(60, np.random.default_rng(0), "cpu")
    torch.manual_seed(0)
    y = agent.td_target(b)
    torch.manual_seed(0)  # the same smoothing noise
    with torch.no_grad():
        agent._set_train(False)
        v = agent.target_value(b.next_obs)
    v = torch.where(b.done > 0, 0.0, v)
    v = torch.where(b.failed, -5.0, v)
    want = 2.0 * b.reward + GAMMA ** b.steps.float() * v
    assert b.failed.any() and (b.steps > 1).any() and (b.done == 0).any()
    torch.testing.assert_close(y, want.clamp(max=0.0) if agent.hp.td_max == 0 else want)


def _agent(**extra):
    env = ToyPointEnv(12, 12)
    opts = {"batch_size": 16, "bc_weight": 2.0, "margin_weight": 1.0, "choice_weight": 0.5}
    agent = make_agent("hacman_pp", env.n_points, {**opts, **extra}, seed=0)
    demos = filled_buffer(agent, env, n=32, seed=1)
    online = filled_buffer(agent, env, n=32, seed=2)
    return agent, mixed_sample(online, demos, 16, 0.5, np.random.default_rng(0), "cpu")


def _weights(agent):
    return [p.detach().clone() for p in (*agent.actor.parameters(), *agent.critic.parameters())]


def test_the_online_scales_weigh_the_demonstration_terms_online_only():
    scaled, b = _agent(online_demo_scale=0.0, online_bc_scale=0.0, actor_update_interval=1)
    plain, _ = _agent(margin_weight=0.0, choice_weight=0.0, bc_weight=0.0, actor_update_interval=1)
    torch.manual_seed(0)
    scaled.update(b, online=True)
    torch.manual_seed(0)
    plain.update(b, online=True)
    for p, q in zip(_weights(scaled), _weights(plain), strict=True):
        torch.testing.assert_close(p, q)
    offline, _ = _agent(online_demo_scale=0.0, online_bc_scale=0.0, actor_update_interval=1)
    torch.manual_seed(0)
    offline.update(b, online=False)  # pretraining keeps the full weights
    assert any(
        not torch.equal(p, q) for p, q in zip(_weights(offline), _weights(plain), strict=True)
    )


def test_td3_bc_normalises_the_actor_s_q_by_its_mean_magnitude(monkeypatch):
    agent, b = _agent(actor_q_alpha=2.5, actor_update_interval=1, bc_weight=0.0)
    q = torch.tensor([-1.0, -3.0, 2.0, -4.0], requires_grad=True)
    monkeypatch.setattr(agent, "actor_taken", lambda batch: (q * 1.0, None))
    monkeypatch.setattr(agent.actor_opt, "step", lambda: None)
    out = agent.update(b)
    want = -2.5 * float(q.detach().mean()) / float(q.detach().abs().mean())
    assert out["actor_loss"] == pytest.approx(want)
    torch.testing.assert_close(q.grad, torch.full((4,), -2.5 / 4 / 2.5))  # no grad via the scale


POINTS = dict(camera_size=64, n_object_points=32, n_background_points=64)


def test_a_trial_started_from_a_trained_network_skips_pretraining_and_starts_from_it(tmp_path):
    env = lambda: SgmpEnv(backend="fake", **POINTS)  # noqa: E731
    hyper = {"batch_size": 8, "net": "small", "bc_weight": 1.0}
    demos = DemoOptions(episodes=2, pretrain=6)
    base = TrainOptions(steps=0, eval_episodes=1, demos=demos)
    first = train_agent("hacman_pp", env, base, tmp_path / "a", hyper, progress=False)
    init = {"hacman_pp": str(tmp_path / "a")}
    arm = TrainOptions(steps=0, eval_episodes=1, demos=demos, init=init)
    second = train_agent(
        "hacman_pp", env, arm, tmp_path / "b", {**hyper, "n_step": 4, "lr": 1e-5}, progress=False
    )
    # the arm's own learning rate, with the optimiser's moments of the network it starts from
    assert {g["lr"] for o in (second.actor_opt, second.critic_opt) for g in o.param_groups} == {
        1e-5
    }
    for p, q in zip(first.critic.parameters(), second.critic.parameters(), strict=True):
        assert torch.equal(p, q)  # no pretraining update moved it
    assert second.updates == first.updates == 6
    assert [line.split(",")[0] for line in open(tmp_path / "b" / "curve.csv")][1:] == ["0"]
    # its demonstrations carry n-step returns: each episode's first row sums up to 4 rewards
    from sgmp_bench.experiments.demos import load_or_collect

    buf, _ = load_or_collect(tmp_path / "b", env, second, demos, "bootstrap")
    done = buf.store["done"][: buf.size] > 0
    ends = np.flatnonzero(done)  # each episode's last row (every demonstration succeeded)
    to_end = [int(ends[ends >= j][0]) - j + 1 for j in range(buf.size)]
    assert buf.n_step == 4 and len(ends) == 2
    assert buf.store["steps"][: buf.size].tolist() == [min(4, m) for m in to_end]
    assert (buf.store["end"][: buf.size][done] == TERMINAL).all()


def test_a_suite_s_init_must_name_a_finished_run_of_one_of_its_agents(tmp_path):
    from sgmp_bench.experiments.suite import SuiteError, load_suite

    def suite(init: str) -> Path:
        p = tmp_path / "s.yaml"
        p.write_text(
            f"name: s\npolicies: [hacman_pp, scripted]\ntrain: {{steps: 10, init: {{{init}}}}}\n"
        )
        return p

    with pytest.raises(SuiteError, match="holds no agent.pt"):
        load_suite(suite(f"hacman_pp: {tmp_path / 'nowhere'}"))
    with pytest.raises(SuiteError, match="not a learning agent"):
        load_suite(suite(f"scripted: {tmp_path}"))
    (tmp_path / "agent.pt").write_bytes(b"")
    assert load_suite(suite(f"hacman_pp: {tmp_path}")).train.init == {"hacman_pp": str(tmp_path)}


def test_value_diagnostics_compare_q_with_the_realised_discounted_return():
    from sgmp_bench.experiments.training import value_diagnostics

    agent, _ = _agent(gamma=0.5, reward_scale=2.0)
    rewards = [[-1.0, -1.0], [-0.5]]
    # the returns from each decision: 2(-1) + 0.5 x 2(-1) = -3, then -2; and -1
    q = [[-3.0, -2.0], [-1.0]]
    d = value_diagnostics(agent, q, rewards, [False, True])
    assert d["q_return_corr"] == pytest.approx(1.0)
    assert d["q_first_failure"] == -3.0 and d["q_first_success"] == -1.0
    flipped = value_diagnostics(agent, [[-1.0, -2.0], [-3.0]], rewards, [False, True])
    assert flipped["q_return_corr"] < 0


def test_the_sampler_reports_its_mass_on_the_best_entry():
    from policies.common import sample_masked

    scores = torch.tensor([[0.0, 0.1, -0.2, 5.0]])
    mask = torch.tensor([[True, True, True, False]])  # the 5.0 is not admissible
    shares: list[float] = []
    for _ in range(20):
        sample_masked(scores, mask, 0.1, 0.0, np.random.default_rng(0), False, shares=shares)
    p = torch.softmax(torch.tensor([0.0, 1.0, -2.0]), 0)
    assert shares == pytest.approx([float(p[1])] * 20)


def test_the_actor_s_gradient_norms_are_logged_at_diagnostic_updates():
    from policies.common import DIAGNOSE_EVERY

    agent, b = _agent(actor_update_interval=1)
    outs = [agent.update(b) for _ in range(DIAGNOSE_EVERY)]
    assert all("actor_q_grad" not in o for o in outs[:-1])
    assert outs[-1]["actor_q_grad"] > 0 and outs[-1]["actor_bc_grad"] > 0


def test_a_trial_writes_its_diagnostics_beside_its_curve(tmp_path):
    env = lambda: SgmpEnv(backend="fake", **POINTS)  # noqa: E731
    cfg = TrainOptions(steps=6, random_steps=2, eval_episodes=2, eval_every=3)
    train_agent("hacman_pp", env, cfg, tmp_path, {"batch_size": 2, "net": "small"}, progress=False)
    import csv

    rows = list(csv.DictReader(open(tmp_path / "diagnostics.csv")))
    assert [int(r["step"]) for r in rows] == [3, 6]
    assert all(
        np.isfinite(float(r["q_first_failure"])) or np.isfinite(float(r["q_first_success"]))
        for r in rows
    )
    assert 0 < float(rows[-1]["best_share"]) <= 1  # explored with the critic map after step 2


def test_ibrl_acts_with_the_reference_s_proposal_where_the_critic_prefers_it(monkeypatch):
    env = ToyPointEnv(12, 12)
    agent = make_agent("hacman_pp", env.n_points, {"ibrl": True}, seed=0)
    assert agent.reference is None
    agent.start_online()
    ref_actor, ref_critic = agent.reference
    assert not any(p.requires_grad for p in ref_critic.parameters())
    obs, _ = env.reset(seed=1)
    own, _ = agent.act(obs, explore=False)
    k, i, a = agent.reference_proposal(agent_batch(agent, obs))
    # the reference is the network itself at first: the same greedy action, and it is its own
    assert (own["primitive"], own["point"]) == (int(k[0]), int(i[0]))
    for q_ref, expect_own in ((torch.inf, False), (-torch.inf, True)):
        fake = (
            torch.tensor([3]),
            torch.tensor([5]),
            torch.full((1, 5), 0.25),
            torch.tensor([q_ref]),
        )
        monkeypatch.setattr(agent, "_reference_values", lambda ob, fc, fake=fake: fake)
        action, cont = agent.act(obs, explore=True)
        taken = (action["primitive"], action["point"]) == (3, 5)
        assert taken != expect_own and agent.own_wins[-1] == expect_own
    # the reference survives a save and load; another agent refuses the option
    clone = make_agent("hacman_pp", env.n_points, {"ibrl": True}, seed=9)
    clone.load_state_dict(agent.state_dict())
    for p, q in zip(clone.reference[1].parameters(), ref_critic.parameters(), strict=True):
        assert torch.equal(p, q)
    with pytest.raises(ValueError, match="ibrl is a HACMan"):
        make_agent("pdqn", env.n_points, {"ibrl": True}, seed=0)


def agent_batch(agent, obs):
    from policies.common import single

    return single(obs, agent.cfg, agent.device)


def test_ibrl_s_target_is_the_larger_of_the_map_s_value_and_the_reference_proposal_s():
    agent, b = _agent(ibrl=True)
    agent.start_online()
    with torch.no_grad():  # the online networks move away from the reference
        for p in agent.critic_target.parameters():
            p.add_(0.05 * torch.randn_like(p))
    agent._set_train(True)
    with torch.no_grad():
        torch.manual_seed(0)
        got = agent.target_value(b.next_obs)
        reference, agent.reference = agent.reference, None
        torch.manual_seed(0)
        plain = agent.target_value(b.next_obs)
        agent.reference = reference
        k, i, a = agent.reference_proposal(b.next_obs)
        fi = agent.critic_target.features(b.next_obs)[torch.arange(len(k)), i]
        q_ref = torch.minimum(
            *(agent.critic_target.q_all(t, fi, a).gather(1, k[:, None])[:, 0] for t in (0, 1))
        )
    agent._set_train(False)
    torch.testing.assert_close(got, torch.maximum(plain, q_ref))
    assert (q_ref > plain).any() or (q_ref < plain).any()


def test_frozen_norm_normalises_with_pretraining_s_statistics_in_updates_too():
    agent, b = _agent(freeze_norm_online=True)
    bn = [m for m in agent.critic.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    modes: list[bool] = []
    bn[0].register_forward_pre_hook(lambda m, args: modes.append(m.training))
    agent.update(b)
    assert modes and all(modes)  # pretraining: batch statistics, and they move
    before = [m.running_mean.clone() for m in bn]
    assert not all(torch.equal(x, torch.zeros_like(x)) for x in before)
    agent.start_online()
    modes.clear()
    for _ in range(3):
        agent.update(b, online=True)
    assert modes and not any(modes)  # online: running statistics, in every pass
    for m, x in zip(bn, before, strict=True):
        assert torch.equal(m.running_mean, x)


def test_truncation_failure_stores_unsolved_episodes_as_failed_endings(tmp_path):
    env = lambda: SgmpEnv(backend="fake", **POINTS)  # noqa: E731
    hyper = {"batch_size": 4, "net": "small", "n_step": 10, "failure_value": -20.0}
    cfg = TrainOptions(
        steps=12,
        random_steps=12,
        eval_episodes=1,
        eval_every=100,
        checkpoint_every=100,
        truncation="failure",
    )
    train_agent("hacman_pp", env, cfg, tmp_path, hyper, progress=False)
    latest = (tmp_path / "checkpoints" / "latest").read_text().strip()
    with np.load(tmp_path / "checkpoints" / latest / "buffer.npz") as d:
        end, steps, done = d["end"], d["steps"], d["done"]
    episodes = [json.loads(x) for x in (tmp_path / "train_episodes.jsonl").read_text().splitlines()]
    first = episodes[0]
    assert not first["success"] and first["steps"] == 10  # random actions: the limit
    assert done[9] == 1 and (end[:10] == FAILED).all()  # every row of it ends in the failure
    assert steps[:10].tolist() == list(range(10, 0, -1))


def test_truncation_failure_needs_every_agent_s_failure_value(tmp_path):
    from sgmp_bench.experiments.suite import SuiteError, load_suite

    p = tmp_path / "s.yaml"
    p.write_text("name: s\npolicies: [hacman_pp]\ntrain: {steps: 10, truncation: failure}\n")
    with pytest.raises(SuiteError, match="hacman_pp does not set"):
        load_suite(p)
    p.write_text(
        "name: s\npolicies: [hacman_pp]\ntrain: {steps: 10, truncation: failure}\n"
        "agent_options: {hacman_pp: {failure_value: -20}}\n"
    )
    assert load_suite(p).train.truncation == "failure"
