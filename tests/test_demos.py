"""Demonstrations (`train.demos`): the oracle's episodes stored in each agent's own action
layout, the losses that learn from them, and the training loop that collects, pretrains on and
resumes with them."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from policies.common import PARAM_MASK, K, canonical_params, mixed_sample
from policies.scripted import ScriptedPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.demos import collect
from sgmp_bench.experiments.suite import DemoOptions, TrainOptions
from sgmp_bench.experiments.training import TrainingInterrupted, make_agent, train_agent
from sgmp_bench.primitives import PRIMITIVE_NAMES
from sgmp_bench.seeds import purpose_of

AGENTS = ["hacman_pp", "pdqn", "raps", "hacman_logit"]
POINTS = dict(camera_size=64, n_object_points=32, n_background_points=64)
SUITES = Path(__file__).resolve().parents[1] / "suites"
FAST = {"batch_size": 8, "net": "small"}
GRASP, MOVE_TO = PRIMITIVE_NAMES.index("grasp"), PRIMITIVE_NAMES.index("move_to")


def _yaw(p, at):
    return math.atan2(p[at], p[at + 1])


def test_a_symmetric_yaw_is_stored_as_the_one_the_executor_turns_to():
    # grasp at theta = 170 degrees: executed from home as -10 degrees (a parallel gripper)
    t = math.radians(170)
    g = canonical_params(GRASP, np.array([math.sin(t), math.cos(t), 0.7, 0.1, 0.3]))
    assert np.allclose(g[2:], 0)  # grasp reads two parameters
    assert math.isclose(math.degrees(_yaw(g, 0)), -10, abs_tol=1e-4)
    assert math.isclose(float(np.hypot(*g[:2])), 0.95, rel_tol=1e-6)
    # move_to's yaw turns a held object: 170 stays 170
    m = canonical_params(MOVE_TO, np.array([0.1, -0.2, 0.3, math.sin(t), math.cos(t)]))
    assert np.allclose(m[:3], [0.1, -0.2, 0.3])
    assert math.isclose(math.degrees(_yaw(m, 3)), 170, abs_tol=1e-4)


@pytest.fixture(scope="module")
def demo_steps():
    """Oracle (obs, action) pairs of three DoubleBin episodes on the fake engine."""
    env = SgmpEnv(backend="fake", **POINTS)
    out = []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        policy = ScriptedPolicy()
        policy.reset(seed)
        done = False
        while not done:
            action = policy.act(obs, env)
            out.append((obs, action))
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
    env.close()
    assert {a["primitive"] for _, a in out} >= {GRASP, MOVE_TO}
    return out


def _decoded(agent, obs, cont, k):
    """The primitive and env action an agent's stored continuous action stands for (its own
    decoder; P-DQN's primitive is its critic's choice, so the demonstrated one, k)."""
    name = agent.name
    if name == "pdqn":
        return k, agent._env_action(obs, k, cont)
    if name == "raps":
        valid = np.flatnonzero(obs["valid_primitives"])
        k = int(valid[np.argmax(cont[:K][valid])])
        return k, agent._env_action(obs, k, cont)
    if name == "hacman_logit":
        k = int(np.argmax(cont[-K:]))
        return k, None
    return None, None


@pytest.mark.parametrize("name", AGENTS)
def test_a_demonstration_is_stored_as_the_agent_would_have_acted(name, demo_steps):
    agent = make_agent(name, 96, FAST, seed=0)
    for obs, action in demo_steps:
        cont = agent.encode_action(obs, action)
        assert cont.shape == (agent.cont_dim,) and np.all(np.abs(cont) <= 1)
        k, i = action["primitive"], action["point"]
        want = canonical_params(k, action["params"])
        if name == "hacman_pp":
            got = cont
        else:
            decoded_k, env_action = _decoded(agent, obs, cont, k)
            assert decoded_k == k
            if name == "hacman_logit":
                got = agent._env_action(k, i, cont)["params"]
            else:
                got = env_action["params"]
                # the regressed location snaps back onto the demonstrated point's position
                if env_action["point"] != i:
                    assert np.allclose(obs["points"][env_action["point"]], obs["points"][i])
        assert np.allclose(got * PARAM_MASK[k], want, atol=1e-6)


def _demo_buffer(agent, demo_steps):
    from policies.common import ReplayBuffer, obs_arrays

    buf = ReplayBuffer(len(demo_steps), agent.cont_dim)
    for obs, action in demo_steps:
        a = obs_arrays(obs, agent.cfg)
        buf.add(
            a,
            action["primitive"],
            action["point"],
            agent.encode_action(obs, action),
            -0.1,
            False,
            a,
        )
    return buf


@pytest.mark.parametrize("name", AGENTS)
def test_behaviour_cloning_and_the_margin_fit_the_demonstrations(name, demo_steps):
    torch.manual_seed(0)
    hyper = {**FAST, "bc_weight": 1.0, "margin_weight": 1.0, "actor_update_interval": 1, "lr": 1e-3}
    agent = make_agent(name, 96, hyper, seed=0)
    buf = _demo_buffer(agent, demo_steps)
    rng = np.random.default_rng(0)
    history = [agent.update(mixed_sample(None, buf, 8, 1.0, rng, "cpu")) for _ in range(60)]
    first = {k: np.mean([h[k] for h in history[:5]]) for k in ("bc_loss", "margin_loss")}
    last = {k: np.mean([h[k] for h in history[-5:]]) for k in ("bc_loss", "margin_loss")}
    assert last["bc_loss"] < 0.5 * first["bc_loss"], (first, last)
    assert last["margin_loss"] < first["margin_loss"], (first, last)


def test_hacman_pp_demonstration_terms_reuse_the_update_s_forward_passes(demo_steps):
    """HACMan++'s margin and BC terms read the critic features and taken Q of the TD loss, and
    the actor output of the actor objective, of the same batch: they must equal the terms
    computed afresh from the whole batch (DQfD's margin over the full critic map)."""
    from policies.common import NOWHERE, far_from, margin_gap, masked_mse, pair_mask, take_rows

    torch.manual_seed(0)
    agent = make_agent("hacman_pp", 96, {**FAST, "bc_weight": 1.0, "margin_weight": 1.0}, seed=0)
    buf = _demo_buffer(agent, demo_steps)
    online = _demo_buffer(agent, demo_steps[::-1])
    b = mixed_sample(online, buf, 8, 0.5, np.random.default_rng(1), "cpu")
    n = int(b.demo.sum())
    assert 0 < n < len(b.k)
    agent._set_train(True)
    with torch.no_grad():
        fc = agent.critic.features(b.obs)
        fa = agent.actor.features(b.obs)
        # the actor's proposals, from the demonstration rows alone (what the margin ranks)
        _, params = agent.grounded_q(
            agent.actor, agent.critic, take_rows(b.obs, slice(0, n)), False
        )
        rows, k, i = torch.arange(n), b.k[:n], b.i[:n]
        same = (torch.arange(K)[None] == k[:, None])[:, None, :] & (
            ~far_from(b.obs.pos[:n], i, agent.hp.demo_radius)[..., None]
            | torch.as_tensor(NOWHERE)[None, None, :]
        )
        others = pair_mask(b.obs)[:n] & ~same
        want_margin = sum(
            margin_gap(
                agent.critic.q_map(fc[:n], params, t),
                others,
                agent.critic.q_all(t, fc[rows, i], b.cont[:n]).gather(1, k[:, None])[:, 0],
                agent.hp.demo_margin,
            )
            for t in (0, 1)
        )
        heads = torch.stack([agent.actor.head(kk, fa[rows, i]) for kk in range(K)], 1)
        want_bc = masked_mse(heads[rows, k], b.cont[:n], agent.param_mask[k])
    with torch.no_grad():
        fresh = agent.margin_loss(b, n), agent.bc_loss(b, n)  # nothing to reuse: computed here
        _, taken = agent.critic_taken(b)  # what the update hands on from its TD and actor passes
        _, acted = agent.actor_taken(b)
        reused = agent.margin_loss(b, n, taken), agent.bc_loss(b, n, acted)
    for margin, bc in (fresh, reused):
        assert float(margin) == pytest.approx(float(want_margin), rel=1e-5, abs=1e-6)
        assert float(bc) == pytest.approx(float(want_bc), rel=1e-5, abs=1e-7)
    assert float(want_margin) > 0 and float(want_bc) > 0


def test_mixed_batches_put_the_demonstrations_first(demo_steps):
    from policies.common import ReplayBuffer, obs_arrays

    agent = make_agent("hacman_pp", 96, FAST, seed=0)
    a = obs_arrays(demo_steps[0][0], agent.cfg)

    def buf(value, n):
        b = ReplayBuffer(n, agent.cont_dim)
        for _ in range(n):
            b.add(a, 0, 0, np.zeros(agent.cont_dim, np.float32), value, False, a)
        return b

    online, demos = buf(1.0, 5), buf(-1.0, 5)
    b = mixed_sample(online, demos, 8, 0.25, np.random.default_rng(0), "cpu")
    assert b.demo.tolist() == [True] * 2 + [False] * 6
    assert b.reward.tolist() == [-1.0] * 2 + [1.0] * 6
    # nothing online yet: every row is a demonstration
    empty = ReplayBuffer(5, agent.cont_dim)
    assert mixed_sample(empty, demos, 4, 0.25, np.random.default_rng(0), "cpu").demo.all()


class SeedLog(SgmpEnv):
    """The fake-engine DoubleBin env remembering its reset seeds (class-wide)."""

    seeds: list[int] = []

    def reset(self, *, seed=None, options=None):
        SeedLog.seeds.append(seed)
        return super().reset(seed=seed, options=options)


def _cfg(**kw):
    base = dict(
        steps=16,
        random_steps=4,
        eval_every=8,
        eval_episodes=2,
        checkpoint_every=8,
        demos=DemoOptions(episodes=3, ratio=0.5, seed=1, pretrain=6),
    )
    return TrainOptions(**{**base, **kw})


def test_collect_keeps_successful_oracle_episodes_from_the_demonstration_block():
    SeedLog.seeds = []
    env = SeedLog(backend="fake", **POINTS)
    agent = make_agent("hacman_pp", 96, FAST, seed=0)
    buffer, stats = collect(env, agent, DemoOptions(episodes=3, seed=1))
    env.close()
    assert [purpose_of(s) for s in SeedLog.seeds] == [("demonstration", 1, j) for j in range(3)]
    assert stats["successful"] == 3 and buffer.size == stats["transitions"] >= 6


def test_a_demonstration_run_pretrains_and_resumes_as_one(tmp_path):
    hyper = {**FAST, "bc_weight": 1.0, "margin_weight": 1.0}
    make = lambda: SeedLog(backend="fake", **POINTS)  # noqa: E731
    ref = train_agent("hacman_pp", make, _cfg(), tmp_path / "ref", hyper, progress=False)
    rows = [line.split(",")[0] for line in open(tmp_path / "ref" / "curve.csv")][1:]
    assert rows == ["0", "8", "16"]  # the first point: after pretraining, before any step
    stats = json.loads((tmp_path / "ref" / "demos.json").read_text())
    assert stats["episodes"] == 3 and stats["transitions"] > 0

    class Interrupting(SeedLog):
        def step(self, action):
            Interrupting.calls += 1
            if Interrupting.calls == 11:
                import os
                import signal

                os.kill(os.getpid(), signal.SIGINT)
            return super().step(action)

    Interrupting.calls = 0
    run = tmp_path / "run"
    with pytest.raises(TrainingInterrupted):
        train_agent(
            "hacman_pp",
            lambda: Interrupting(backend="fake", **POINTS),
            _cfg(),
            run,
            hyper,
            progress=False,
        )
    SeedLog.seeds = []
    resumed = train_agent("hacman_pp", make, _cfg(), run, hyper, resume=True, progress=False)
    # the demonstrations are read back, not collected again
    assert not any(purpose_of(s)[0] == "demonstration" for s in SeedLog.seeds)
    assert resumed.updates == ref.updates
    for a, b in zip(ref.actor.parameters(), resumed.actor.parameters(), strict=True):
        assert torch.equal(a, b)


def test_trials_share_one_play_of_the_demonstrations(tmp_path):
    """Two agents' trials given one demonstration folder: the oracle plays its episodes once,
    and each trial's buffer equals the one it would have collected alone."""
    from sgmp_bench.experiments.demos import encode, load_or_collect, play

    opts = DemoOptions(episodes=2, seed=3)
    shared = tmp_path / "demos" / "key"
    make = lambda: SeedLog(backend="fake", **POINTS)  # noqa: E731
    SeedLog.seeds = []
    for name in ("hacman_pp", "pdqn"):
        agent = make_agent(name, 96, FAST, seed=0)
        (tmp_path / name).mkdir()
        buf, stats = load_or_collect(tmp_path / name, make, agent, opts, "bootstrap", shared)
        env = make()
        alone, alone_stats = collect(env, agent, opts)
        env.close()
        assert stats == alone_stats
        for key, v in alone.store.items():
            np.testing.assert_array_equal(buf.store[key][: buf.size], v[: alone.size], key)
    # played once into the shared folder, then once more by each collect() above
    demo = [s for s in SeedLog.seeds if purpose_of(s)[0] == "demonstration"]
    assert len(demo) == 3 * opts.episodes
    assert (shared / "raw.npz").exists() and (shared / "raw.json").exists()
    env = make()
    arrays, _ = play(env, opts)
    env.close()
    agent = make_agent("hacman_pp", 96, FAST, seed=0)
    assert encode(arrays, agent).size == len(arrays["reward"])


def test_demonstrations_alone_train_an_agent_without_a_step(tmp_path):
    cfg = _cfg(steps=0, demos=DemoOptions(episodes=2, pretrain=5))
    agent = train_agent(
        "pdqn", lambda: SgmpEnv(backend="fake", **POINTS), cfg, tmp_path, FAST, progress=False
    )
    assert agent.updates == 5
    assert json.loads((tmp_path / "done.json").read_text())["step"] == 0
    assert [line.split(",")[0] for line in open(tmp_path / "curve.csv")][1:] == ["0"]


def test_a_run_plays_the_demonstrations_once_for_all_its_agents(tmp_path):
    from sgmp_bench.cli import main

    out = tmp_path / "run"
    sets = [
        "policies=[hacman_pp, pdqn]",
        "agent_options={hacman_pp: {batch_size: 8}, pdqn: {batch_size: 8}}",
        "train.demos.episodes=2",
        "train.demos.pretrain=2",
        "train.workers=1",
    ]
    args = ["run", str(SUITES / "smoke-train.yaml"), "--out", str(out), "--quiet"]
    assert main(args + [a for s in sets for a in ("--set", s)]) == 0
    played = list((out / "demos").iterdir())
    assert len(played) == 1 and (played[0] / "raw.npz").exists()
    raw = json.loads((played[0] / "raw.json").read_text())
    for agent in ("hacman_pp", "pdqn"):
        trial = out / "train" / agent / "mujoco" / "suite" / "seed0"
        assert json.loads((trial / "demos.json").read_text()) == raw
        assert (trial / "done.json").exists()


@pytest.mark.parametrize("name", AGENTS)
def test_encoded_demonstrations_hold_what_the_agent_reads_from_a_live_observation(name):
    """Whatever an agent's options read from an observation (here the hand flag, positions and
    the goal features, which need hand_pose), a played and encoded demonstration row must
    hold exactly what obs_arrays gives for the live observation it came from."""
    from policies.common import obs_arrays
    from sgmp_bench.experiments.demos import encode, play

    class Recording(SgmpEnv):
        seen: list = []

        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed, options=options)
            Recording.seen.append(obs)
            return obs, info

        def step(self, action):
            out = super().step(action)
            Recording.seen.append(out[0])
            return out

    env = Recording(backend="fake", **POINTS)
    try:
        arrays, _ = play(env, DemoOptions(episodes=2, seed=0))
    finally:
        env.close()
    hyper = {**FAST, "hand_feature": True, "pos_feature": True, "goal_features": True}
    agent = make_agent(name, 96, hyper, seed=0)
    buf = encode(arrays, agent)
    # every episode succeeded (the fake engine's oracle): rows are the live steps in order,
    # each episode's observations one longer than its steps
    live, rows = Recording.seen, []
    j = 0
    for t in range(buf.size):
        rows.append((live[j], live[j + 1]))
        j += 2 if arrays["terminated"][t] or arrays["truncated"][t] else 1
    for t, (obs, nxt) in enumerate(rows):
        for prefix, o in (("obs_", obs), ("next_", nxt)):
            want = obs_arrays(o, agent.cfg)
            for key, v in want.items():
                np.testing.assert_array_equal(buf.store[prefix + key][t], v, f"{prefix}{key}")
    assert np.abs(buf.store["obs_feats"][: buf.size, :, 8:11].astype(float)).max() > 0  # hand


def test_hacman_pp_choice_loss_is_the_policy_s_cross_entropy_and_fits(demo_steps):
    """choice_weight: -log of the probability HACMan++'s sampling policy (softmax of critic 0's
    map / temperature, primitive-first) gives the demonstrated primitive near the demonstrated
    point; training on it alone puts the greedy choice of demonstration states there."""
    from policies.common import NOWHERE, count_prior, far_from, pair_mask, take_rows

    torch.manual_seed(0)
    hyper = {**FAST, "choice_weight": 1.0, "actor_update_interval": 1, "lr": 1e-3}
    agent = make_agent("hacman_pp", 96, hyper, seed=0)
    buf = _demo_buffer(agent, demo_steps)
    b = mixed_sample(None, buf, 8, 1.0, np.random.default_rng(1), "cpu")
    n = len(b.k)

    def same_set(b):
        k, i = b.k, b.i
        near = ~far_from(b.obs.pos, i, agent.hp.demo_radius)[..., None]
        same = (torch.arange(K)[None] == k[:, None])[:, None, :] & (
            near | torch.as_tensor(NOWHERE)[None, None, :]
        )
        return same & pair_mask(b.obs)

    agent._set_train(True)
    with torch.no_grad():
        q, _ = agent.grounded_q(agent.actor, agent.critic, take_rows(b.obs, slice(0, n)), False)
        mask = pair_mask(b.obs)
        logp = torch.log_softmax(
            torch.where(mask, q / agent.hp.temperature + count_prior(mask), -torch.inf).flatten(1),
            1,
        )
        want = -torch.logsumexp(torch.where(same_set(b).flatten(1), logp, -torch.inf), 1).mean()
        got = agent.demo_critic_losses(b, n, choice=True)["choice"]
    assert float(got) == pytest.approx(float(want), rel=1e-4)
    agent._set_train(False)

    def greedy_hits():
        with torch.no_grad():
            q, _ = agent.grounded_q(agent.actor, agent.critic, buf_all.obs, False)
            mask = pair_mask(buf_all.obs)
            best = torch.where(mask, q, -torch.inf).flatten(1).argmax(1)
            return float(same_set(buf_all).flatten(1)[torch.arange(len(best)), best].float().mean())

    buf_all = mixed_sample(None, buf, buf.size, 1.0, np.random.default_rng(2), "cpu")
    rng = np.random.default_rng(0)
    before = greedy_hits()
    history = [agent.update(mixed_sample(None, buf, 8, 1.0, rng, "cpu")) for _ in range(200)]
    first = np.mean([h["choice_loss"] for h in history[:5]])
    last = np.mean([h["choice_loss"] for h in history[-5:]])
    assert last < 0.5 * first, (first, last)
    after = greedy_hits()
    assert after > before and after >= 0.8, (before, after, first, last)


@pytest.mark.parametrize("name", ["pdqn", "raps", "hacman_logit"])
def test_choice_weight_is_refused_by_agents_without_a_critic_map_policy(name):
    with pytest.raises(ValueError, match="choice_weight is a HACMan\\+\\+ option"):
        make_agent(name, 96, {**FAST, "choice_weight": 1.0}, seed=0)


def _npz_claiming(path, rows: int) -> None:
    """An .npz whose one member's header promises `rows` int16 rows and holds none."""
    import io
    import zipfile

    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        head, {"descr": "<i2", "fortran_order": False, "shape": (rows,)}
    )
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("reward.npy", head.getvalue())  # (the header starts with the magic)


@pytest.mark.parametrize(
    "victim, damage, message",
    [
        ("raw.json", lambda p: p.write_text('{"episodes": 2}'), r"raw\.json.*no 'successful'"),
        ("raw.npz", lambda p: _npz_claiming(p, 10**9), r"raw\.npz is damaged .*10+ rows, more"),
        (
            "raw.npz",
            lambda p: np.savez(p.open("wb"), reward=np.array([{}, {}], object)),
            r"raw\.npz is damaged .*holds Python objects",
        ),
        ("demos.npz", lambda p: _npz_claiming(p, 10**9), r"demos\.npz is damaged .*rows, more"),
        ("demos.json", lambda p: p.write_text('{"episodes": 2, "successful": 1}'), "transitions"),
    ],
    ids=["record", "rows", "objects", "trial-rows", "trial-record"],
)
def test_damaged_demonstration_files_are_named_before_they_are_read(
    tmp_path, victim, damage, message
):
    """The played episodes (the run's raw.npz and raw.json) and a trial's encoded buffer
    (demos.npz, demos.json) are checked before numpy reads them: a record without its counts,
    an array of more rows than the record's transitions (a zip whose header claims 10^9 rows
    would otherwise be allocated), pickled objects: a RunError naming the file."""
    from sgmp_bench.experiments.demos import load_or_collect
    from sgmp_bench.experiments.rundir import RunError

    opts = DemoOptions(episodes=2, seed=3)
    shared, trial = tmp_path / "demos", tmp_path / "trial"
    trial.mkdir()
    make = lambda: SgmpEnv(backend="fake", **POINTS)  # noqa: E731
    agent = make_agent("pdqn", 96, FAST, seed=0)
    load_or_collect(trial, make, agent, opts, "bootstrap", shared)  # writes all four files
    path = (shared if victim.startswith("raw") else trial) / victim
    damage(path)
    if victim.startswith("raw"):  # the trial's copy is gone: it is encoded from raw again
        (trial / "demos.npz").unlink()
    with pytest.raises(RunError, match=message) as err:
        load_or_collect(trial, make, agent, opts, "bootstrap", shared)
    assert str(path) in str(err.value)
