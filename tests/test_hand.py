"""The hand in the observation (`hand="points"`, the default): while it holds the object its
points are in the cloud, flagged in `hand_mask`, so that how the object sits in the hand can be
read from one observation; out of view (home) it changes nothing."""

import numpy as np
import pytest

from policies.scripted import ScriptedPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.tasks.base import object_pose
from tests.conftest import BACKENDS

SMALL = dict(camera_size=96, n_object_points=64, n_background_points=192)


def _closing_yaw(points: np.ndarray) -> float:
    """The hand's yaw (mod pi) from its points: the fingers close along the long horizontal
    axis of the hand, (-sin yaw, cos yaw) at yaw."""
    d = points[:, :2] - points[:, :2].mean(0)
    axis = np.linalg.eigh(d.T @ d)[1][:, -1]
    return float(np.arctan2(-axis[0], axis[1]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_grasp_offset_can_be_read_from_one_observation(backend):
    env = SgmpEnv(backend=backend, **SMALL)
    hidden = SgmpEnv(backend=backend, hand="hidden", **SMALL)
    try:
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            obs_hidden, _ = hidden.reset(seed=seed)
            # at home the hand is out of view: the same observation as without it
            assert not obs["hand_mask"].any()
            for key in ("points", "mask", "goal_flow"):
                assert np.array_equal(obs[key], obs_hidden[key])
            policy = ScriptedPolicy()
            policy.reset(seed)
            action = policy.act(obs, env)
            assert action["primitive"] == 1  # the oracle grasps first
            obs, *_ = env.step(action)
            obs_hidden, *_ = hidden.step(action)
            assert env.grasped and hidden.grasped
            assert not obs_hidden["hand_mask"].any()
            hand = obs["hand_mask"] > 0.5
            assert hand.sum() >= 8 and not (hand & (obs["mask"] > 0.5)).any()
            tcp, _ = env.backend.hand_state()
            pose = object_pose(env.backend, env.object.name)
            # the yaw the object is held at (mod pi: the hand looks alike turned by pi, and a
            # grasp from home turns it by less than pi / 2), measured 1.7-10.4 degrees off
            err = (_closing_yaw(obs["points"][hand]) - tcp[3] + np.pi / 2) % np.pi - np.pi / 2
            assert abs(np.degrees(err)) < 15, (seed, np.degrees(err))
            # where the object sits in the hand: observed object centre minus observed hand
            # centre against the truth (measured within 3.6 cm: ~14 hand points at 2 cm voxels)
            seen = obs["points"][obs["mask"] > 0.5].mean(0)[:2] - obs["points"][hand].mean(0)[:2]
            true = pose.pos[:2] - np.asarray(tcp[:2])
            assert np.linalg.norm(seen - true) < 0.045, (seed, seen, true)
    finally:
        env.close()
        hidden.close()


def test_hand_option_is_checked():
    with pytest.raises(ValueError, match="hand must be 'points' or 'hidden'"):
        SgmpEnv(backend="fake", hand="visible")


def test_goal_rotation_recovers_a_planar_rotation():
    from policies.common import goal_rotation

    rng = np.random.default_rng(0)
    p = rng.normal(size=(40, 3)) * 0.02
    for yaw in (-3.0, -1.2, 0.0, 0.7, 2.9):
        c, s = np.cos(yaw), np.sin(yaw)
        q = p @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0.3, -0.1, 0.02]
        assert abs(np.angle(np.exp(1j * (goal_rotation(p, q) - yaw)))) < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_goal_features_read_the_goal_and_the_hand_from_one_observation(backend):
    """On a grasped cube, the goal features say where the goal centroid and the hand are from
    every point, the goal's yaw relative to the object's, and the hand yaw that takes the
    object there (the hand's yaw plus that difference)."""
    from policies.common import goal_channels
    from sgmp_bench.spec import quat_to_matrix

    def relative_yaw(goal, now):  # the yaw of the world-frame rotation taking now to goal
        m = quat_to_matrix(goal) @ quat_to_matrix(now).T
        return np.arctan2(m[1, 0], m[0, 0])

    def off(a, b):
        return abs(np.angle(np.exp(1j * (a - b))))

    env = SgmpEnv(backend=backend, **SMALL)
    try:
        for seed in range(2):
            obs, _ = env.reset(seed=seed)
            policy = ScriptedPolicy()
            policy.reset(seed)
            obs, *_ = env.step(policy.act(obs, env))
            assert env.grasped
            view = env.privileged()
            g = goal_channels(obs)
            pts, obj = obs["points"], obs["mask"] > 0.5
            goal_centroid = (pts[obj] + obs["goal_flow"][obj]).mean(0)
            np.testing.assert_allclose(
                g[:, :3] + pts, np.broadcast_to(goal_centroid, pts.shape), atol=1e-5
            )
            tcp = view.hand_measured
            np.testing.assert_allclose(
                g[:, 3:6] + pts, np.broadcast_to(tcp[:3], pts.shape), atol=1e-5
            )
            d = relative_yaw(view.goal.quat, view.object_pose.quat)
            assert off(np.arctan2(g[0, 7], g[0, 6]), d) < np.radians(2), seed
            assert off(np.arctan2(g[0, 9], g[0, 8]), tcp[3] + d) < np.radians(2), seed
            np.testing.assert_allclose(obs["hand_pose"][:3], tcp[:3], atol=1e-6)
    finally:
        env.close()


@pytest.mark.parametrize("name", ["hacman_pp", "pdqn", "raps", "hacman_logit"])
def test_agents_take_the_goal_features_and_scale_their_offsets_with_the_cloud(name):
    from policies.common import obs_arrays
    from sgmp_bench.experiments.training import make_agent

    env = SgmpEnv(backend="fake", **SMALL)
    try:
        obs, _ = env.reset(seed=0)
        hyper = {"batch_size": 4, "goal_features": True, "hand_feature": True, "net": "small"}
        agent = make_agent(name, env.n_points, hyper, seed=0)
        arrays = obs_arrays(obs, agent.cfg)
        assert arrays["feats"].shape[1] == 4 + 1 + 10
        backbone = agent.actor.backbone
        # the flow's three channels and the goal and hand offsets' six (after the hand flag)
        assert backbone.vectors == [1, 2, 3, 5, 6, 7, 8, 9, 10]
        action, _ = agent.act(obs, explore=True, arrays=arrays)
        assert obs["valid_primitives"][action["primitive"]] and 0 <= action["point"] < env.n_points
        env.step(action)
    finally:
        env.close()
