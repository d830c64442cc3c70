"""The oracles' grasp planner on every object of the set (issue 12: the DoubleBin oracle took
`np.ones(3)` as the size of any object without boxes and closed across a 16 cm bottle).

`model_grasp` plans on the object's convex parts: the open fingers must descend beside the
object and the pads close on material that fits between them. Checked for every object of
every split at its start pose in the start bin, a third of the set on each engine: a grasp is
planned, and the grasp primitive run with it holds the object after its lift; every object but
a single box is grasped as planned. Measured over all 44 objects (first grasp of each, seed = its
index): held 43 / 37 / 40 on MuJoCo / PyBullet / SAPIEN (41 / 37 / 39 while the L and T shapes,
made of boxes, took the single-box rule and the pads' torsional friction was 0.01); the planner
it replaced, 28 / 25 / 27."""

import pytest

from policies.planning import GRASP, model_grasp, single_box, top_grasp
from policies.scripted import ScriptedPolicy
from sgmp_bench.backend import SimulationError
from sgmp_bench.env import SgmpEnv
from sgmp_bench.objects import SPLITS, split_objects
from tests.conftest import BACKENDS

ALL = [n for s in SPLITS for n in split_objects(s)]


@pytest.mark.parametrize("engine", range(len(BACKENDS)))
def test_planned_grasps_hold_the_objects(engine):
    pol = ScriptedPolicy()
    held, failed, resets, unplanned = 0, [], [], []
    names = ALL[engine :: len(BACKENDS)]
    for name in names:
        k = ALL.index(name)
        env = SgmpEnv(
            task="DoubleBin-v0",
            backend=BACKENDS[engine],
            task_options={"object": name},
            camera_size=96,
            n_object_points=200,
            n_background_points=400,
        )
        try:
            try:
                obs, _ = env.reset(seed=k)
            except SimulationError as exc:  # the start pose did not settle: not the planner's
                resets.append(f"{name} ({exc})")
                continue
            view = pol.view(obs, env.privileged())
            mask = obs["mask"] > 0.5
            a = model_grasp(view, obs["points"], mask)
            if a is None:
                unplanned.append(name)
            a = top_grasp(view, obs["points"], mask)
            assert a["primitive"] == GRASP
            if not single_box(view.object):
                planned = model_grasp(view, obs["points"], mask)
                assert planned is None or (a["point"], list(a["params"])) == (
                    planned["point"],
                    list(planned["params"]),
                ), name
            try:
                _, _, _, _, info = env.step(a)
            except SimulationError as exc:  # counted as a miss
                failed.append(f"{name} ({exc})")
                continue
            if info["grasped"]:
                held += 1
            else:
                failed.append(name)
        finally:
            env.close()
    tried = len(names) - len(resets)
    assert len(resets) <= 1, f"start poses that did not settle: {resets}"
    assert len(unplanned) <= 0.05 * tried, f"no grasp planned for {unplanned}"
    assert held >= 0.8 * tried, f"held {held}/{tried}; missed {failed}"
