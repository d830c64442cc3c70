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
