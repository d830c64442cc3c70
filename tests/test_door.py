"""Door-v0 and the articulation under it, on every backend: one ArticulationSpec, three engines."""

import numpy as np
import pytest

from policies.scripted import ScriptedPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.experiments.evaluation import run_episode
from sgmp_bench.spec import SEG_OBJECT, quat_to_matrix
from tests.conftest import BACKENDS


@pytest.fixture(scope="module", params=BACKENDS)
def env(request):
    e = SgmpEnv("Door-v0", request.param, n_object_points=100, n_background_points=300)
    yield e
    e.close()


def test_joint_moves_the_link_about_its_axis(env):
    env.reset(seed=0)
    b = env.backend
    b.set_joint_position("door", 0.4)
    assert b.joint_position("door") == pytest.approx(0.4, abs=1e-6)
    pos, quat = b.get_object_pose("door")
    hinge = env.task.articulation
    assert np.allclose(pos[:2], np.asarray(hinge.pos[:2]), atol=1e-4)  # the link frame is the hinge
    r = quat_to_matrix(quat)
    assert np.arctan2(r[1, 0], r[0, 0]) == pytest.approx(0.4, abs=1e-4)  # a turn about world z
    # the handle rides on the door: its hub turns with the panel
    hpos, _ = b.get_object_pose("door_handle")
    hub = np.asarray(hinge.link("door_handle").joint_pos)
    expected = pos + r @ hub
    assert np.allclose(hpos, expected, atol=1e-4)


def test_joint_limit_holds_the_door_closed(env):
    env.reset(seed=0)
    b = env.backend
    b.set_joint_position("door", 0.0)
    b.step(round(0.5 / b.timestep))
    assert -0.01 < b.joint_position("door") < 0.01
    lo, hi = env.task.articulation.link("door_handle").limits
    b.set_joint_position("door_handle", 0.3)
    b.step(round(0.5 / b.timestep))
    assert lo - 0.02 <= b.joint_position("door_handle") <= hi + 0.02


def test_door_is_the_observed_object(env):
    obs, info = env.reset(seed=1)
    pts = obs["points"][obs["mask"] > 0.5]
    assert len(pts) == 100 and env.cloud.n_object_observed > 200
    cfg = env.task.cfg
    # the door's points lie on the panel or handle, around the hinge line x = 0
    assert pts[:, 0].min() > -0.03 and pts[:, 0].max() < 0.05
    assert pts[:, 2].max() < 0.006 + cfg.height + 0.01
    assert np.abs(obs["goal_flow"]).max() < 1e-6  # no goal pose: the goal is the current pose
    assert env.scene.object_label("door_handle") == SEG_OBJECT  # one label for all links
    assert not info["success"] and info["distance"] > 0.2


def test_scripted_opens_the_door_and_doing_nothing_does_not(env):
    pol = ScriptedPolicy()
    recs = [run_episode(env, pol, seed) for seed in range(5)]
    assert sum(r["success"] for r in recs) >= 4, [r["final_distance"] for r in recs]
    assert env.task.angle(env.backend) >= env.task.cfg.open_angle
    # doing nothing: the door stays shut however long the world runs
    env.reset(seed=7)
    env.backend.step(round(1.0 / env.backend.timestep))
    out = env.task.evaluate(env.backend, env.episode, grasped=False)
    assert not out.success and out.reward < -0.8


def test_state_snapshot_includes_the_joints(env):
    env.reset(seed=2)
    b = env.backend
    b.set_joint_position("door", 0.2)
    snap = b.save_state()
    b.set_joint_position("door", 0.9)
    b.restore_state(snap)
    assert b.joint_position("door") == pytest.approx(0.2, abs=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_oracle_pokes_the_face_and_opens_the_door_at_once(backend):
    """The oracle's poke point lies on the panel's face (normal along +x), so its approach is
    horizontal and the door opens at the first poke. With points whose normal was only 0.7 along
    x, SAPIEN's seed 5 chose one on the top edge (normal 42 deg up): the approach came down onto
    the door, the hand stayed caught on it, and every later poke was invalid while grasped."""
    env = SgmpEnv("Door-v0", backend)  # the tasks suite's observation: 400 + 1000 points
    pol = ScriptedPolicy()
    try:
        for seed in range(8):
            obs, _ = env.reset(seed=seed)
            pol.reset(seed)
            a = pol.act(obs, env)
            assert obs["normals"][a["point"]][0] > 0.95, seed
            _, _, _, _, info = env.step(a)
            assert "poke blocked on the way in" not in info["notes"], seed
            assert info["success"], f"seed {seed}: the door did not open at the first poke"
    finally:
        env.close()
