"""Our tasks' success flags checked against the origin suites' own success code.

Each of our tasks is set up in final states -- the scripted solution's on MuJoCo, and probes
built from it that cross each threshold -- and the same state is written into the peer's env:
ManiSkill3's StackCube-v1, PickCube-v1 and PegInsertionSide-v1 (their `evaluate()`) and
robosuite's Lift, PickPlace and Door (their `_check_success()`). Where the two flags differ, the
difference must be one listed in `DIFFERENCES` (which the table of differences in
docs/reference.md shows); everywhere else they must agree. Each listed success difference is
shown by at least one probe, so a list that grows stale fails here.

How a state is carried over: object poses and velocities are copied (ManiSkill's table top is at
z = 0 like ours, robosuite's at its table's height); the peer robots stay where their reset left
them, so where a peer's rule reads the robot (ManiSkill's contact-based grasp test, robosuite
PickPlace's gripper distance) it gets ours: our grasp estimate, our TCP position written into the
site their code reads. PegInsertionSide-v1 draws its peg and hole sizes at random; ours are
written into the tensors its `has_peg_inserted` reads (peg half length, hole radius, hole offset),
its box centred in our box.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from policies.scripted import ScriptedPolicy
from sgmp_bench.env import SgmpEnv
from sgmp_bench.spec import yaw_quat
from sgmp_bench.tasks.base import Pose, object_pose

REFERENCE = Path(__file__).resolve().parents[1] / "docs" / "reference.md"
SMALL = dict(camera_size=64, n_object_points=64, n_background_points=128)

# (our task, peer, aspect) -> (ours, theirs). `probed`: a success-rule difference that a probe
# below must show; the rest are scene or measurement differences, listed for the reader.
DIFFERENCES: dict[tuple[str, str, str], tuple[str, str, bool]] = {
    ("LiftCube-v0", "ManiSkill PickCube-v1", "goal"): (
        "centre at least 0.2 m above the table, anywhere (the paper's LiftCube)",
        "centre within 2.5 cm of a goal point, robot static",
        True,
    ),
    ("LiftCube-v0", "robosuite Lift", "height"): (
        "centre at least 0.2 m above the table",
        "centre more than 4 cm above the table",
        True,
    ),
    ("StackCube-v0", "ManiSkill StackCube-v1", "release"): (
        "not grasped by our grasp estimate (fingers on opposite faces)",
        "not grasped by contact impulses on both fingers",
        False,
    ),
    ("PegInsertion-v0", "ManiSkill PegInsertionSide-v1", "tilt"): (
        "peg axis within 15 deg of the hole's",
        "not checked (the head's position only)",
        True,
    ),
    ("PegInsertion-v0", "ManiSkill PegInsertionSide-v1", "clearance"): (
        "hole side = peg side + 1 cm, fixed sizes and start (the paper's simplified variant)",
        "hole radius = peg radius + 3 mm, sizes and poses drawn per episode",
        False,
    ),
    ("PegInsertion-v0", "ManiSkill PegInsertionSide-v1", "depth"): (
        "head 2.5 cm past the entrance of an 8 cm box",
        "head within 1.5 cm of the box's centre, the box as deep as the peg "
        "(the same 2.5 cm for our box)",
        False,
    ),
    ("PickPlace-v0", "robosuite PickPlace", "container"): (
        "centre inside its own 10 x 10 cm container",
        "centre inside its quarter (19.5 x 24.5 cm) of the target bin",
        True,
    ),
    ("PickPlace-v0", "robosuite PickPlace", "height"): (
        "lowest point below the container's 5 cm rim",
        "centre less than 10 cm above the bin's base",
        True,
    ),
    ("PickPlace-v0", "robosuite PickPlace", "release"): (
        "not grasped (our grasp estimate)",
        "gripper more than 4.2 cm from the object's centre (reach term under 0.6)",
        True,
    ),
    ("Door-v0", "robosuite Door", "threshold"): (
        "hinge angle >= 0.3 rad",
        "hinge angle > 0.3 rad",
        False,
    ),
}


@dataclass
class Probe:
    label: str
    ours: bool
    peer: bool
    differs_by: str | None = None  # the DIFFERENCES aspect that explains a disagreement


def _check(task: str, peer: str, probes: list[Probe]) -> None:
    assert probes
    for p in probes:
        if p.differs_by is None:
            assert p.ours == p.peer, f"{task} vs {peer}, {p.label}: ours {p.ours}, {peer} {p.peer}"
        else:
            assert (task, peer, p.differs_by) in DIFFERENCES, p.differs_by
            assert p.ours != p.peer, (
                f"{task} vs {peer}, {p.label}: expected the listed '{p.differs_by}' difference "
                f"to show, both say {p.ours}"
            )
    shown = {p.differs_by for p in probes}
    for (t, pr, aspect), (_, _, probed) in DIFFERENCES.items():
        if t == task and pr == peer and probed:
            assert aspect in shown, f"no probe shows the listed '{aspect}' difference"
    assert any(p.ours and p.peer for p in probes) and any(
        not p.ours and not p.peer for p in probes
    ), "the probes must include agreed successes and agreed failures"


# ---- our side -----------------------------------------------------------------------------


@dataclass
class Final:
    """What an oracle episode on MuJoCo ended with."""

    env: SgmpEnv
    success: bool
    start: np.ndarray  # the object's start position


def _oracle_final(env: SgmpEnv, seed: int) -> Final:
    obs, _ = env.reset(seed=seed)
    start = object_pose(env.backend, env.episode.object.name).pos.copy()
    pol = ScriptedPolicy()
    pol.reset(seed)
    done, info = False, {}
    while not done:
        obs, _, term, trunc, info = env.step(pol.act(obs, env))
        done = term or trunc
    return Final(env, bool(info["success"]), start)


def _ours(env: SgmpEnv) -> bool:
    return env.task.evaluate(env.backend, env.episode, env.grasped).success


def _pose(env: SgmpEnv, name: str):
    return object_pose(env.backend, name)


def _place(env: SgmpEnv, name: str, pos, quat=None) -> None:
    if quat is None:
        quat = _pose(env, name).quat
    env.backend.set_object_pose(name, np.asarray(pos, float), np.asarray(quat, float))


# ---- the peers ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def maniskill():
    import gymnasium as gym
    import mani_skill.envs  # noqa: F401  (registers the envs)

    envs = {}

    def get(env_id: str):
        if env_id not in envs:
            # no render system: SAPIEN allows one render device per process, and the SAPIEN
            # backend's (kept alive for its compiled shaders) may already hold it
            env = gym.make(
                env_id, obs_mode="state", sim_backend="cpu", render_backend="none", render_mode=None
            )
            env.reset(seed=0)
            envs[env_id] = env
        return envs[env_id].unwrapped

    yield get
    for e in envs.values():
        e.close()


@pytest.fixture(scope="module")
def robosuite_env():
    with contextlib.redirect_stdout(io.StringIO()):
        import robosuite

    envs = {}

    def get(name: str, **kw):
        key = (name, tuple(sorted(kw.items())))
        if key not in envs:
            env = robosuite.make(
                name,
                robots="Panda",
                has_renderer=False,
                has_offscreen_renderer=False,
                use_camera_obs=False,
                **kw,
            )
            env.reset()
            envs[key] = env
        return envs[key]

    yield get
    for e in envs.values():
        e.close()


def _ms_pose(pos, quat):
    import torch
    from mani_skill.utils.structs import Pose

    return Pose.create_from_pq(
        p=torch.tensor(np.asarray(pos, np.float32))[None],
        q=torch.tensor(np.asarray(quat, np.float32))[None],
    )


def _ms_set(actor, pos, quat, lin=(0.0, 0.0, 0.0), ang=(0.0, 0.0, 0.0)) -> None:
    import torch

    actor.set_pose(_ms_pose(pos, quat))
    actor.set_linear_velocity(torch.tensor(np.asarray(lin, np.float32))[None])
    actor.set_angular_velocity(torch.tensor(np.asarray(ang, np.float32))[None])


def _flag(x) -> bool:
    return bool(np.asarray(x).reshape(-1)[0])


# ---- LiftCube ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lift():
    env = SgmpEnv(task="LiftCube-v0", backend="mujoco", **SMALL)
    yield env
    env.close()


def test_liftcube_success_against_maniskill_pickcube_and_robosuite_lift(
    lift, maniskill, robosuite_env
):
    pick = maniskill("PickCube-v1")
    rs = robosuite_env("Lift")
    name = "object"
    goal_height = lift.task.cfg.goal_height
    probes_ms, probes_rs = [], []
    for seed in (0, 1, 2):
        f = _oracle_final(lift, seed)
        assert f.success, f"the LiftCube oracle failed seed {seed}"
        final = _pose(lift, name)
        # the oracle's final state, then the cube moved: back to the table, half-way, to the
        # goal point (start xy at the goal height) and beside it
        states = [("oracle final", final.pos, final.quat, lift.grasped)]
        for label, pos in (
            ("on the table", np.r_[f.start[:2], f.start[2]]),
            ("10 cm up", np.r_[f.start[:2], 0.1]),
            ("at the goal point", np.r_[f.start[:2], goal_height + 0.01]),
            ("5 cm beside it", np.r_[f.start[:2] + [0.05, 0.0], goal_height + 0.01]),
            ("3 cm up", np.r_[f.start[:2], 0.03]),
            ("5 cm up", np.r_[f.start[:2], 0.05]),
        ):
            states.append((label, pos, yaw_quat(0.3), False))
        goal = np.r_[f.start[:2], goal_height]
        for label, pos, quat, grasped in states:
            if label != "oracle final":
                lift.backend.teleport_hand(np.array([0.3, 0.3, 0.4, 0.0]), 0.08)
                _place(lift, name, pos, quat)
                lift.grasped = grasped
            ours = _ours(lift)
            # ManiSkill PickCube-v1: goal point at the start xy and our goal height
            pick.goal_site.set_pose(_ms_pose(goal, (1.0, 0.0, 0.0, 0.0)))
            _ms_set(pick.cube, pos, quat)
            info = pick.evaluate()
            peer = _flag(info["success"])
            in_ball = np.linalg.norm(np.asarray(pos) - goal) <= 0.025
            assert peer == (in_ball and _flag(info["is_robot_static"]))
            diff = None if ours == peer else "goal"
            if diff:  # the disagreement is the listed one: above 0.2 m but off the point
                assert ours and not in_ball
            probes_ms.append(Probe(f"seed {seed} {label}", ours, peer, diff))
            # robosuite Lift: its table top is at table_offset z
            top = float(rs.model.mujoco_arena.table_offset[2])
            rs.sim.data.set_joint_qpos(rs.cube.joints[0], np.r_[pos + [0.0, 0.0, top], quat])
            rs.sim.forward()
            peer = bool(rs._check_success())
            diff = None if ours == peer else "height"
            if diff:
                assert peer and not ours and 0.04 < pos[2] < goal_height
            probes_rs.append(Probe(f"seed {seed} {label}", ours, peer, diff))
    _check("LiftCube-v0", "ManiSkill PickCube-v1", probes_ms)
    _check("LiftCube-v0", "robosuite Lift", probes_rs)


# ---- StackCube -----------------------------------------------------------------------------


def test_stackcube_success_against_maniskill_stackcube(maniskill):
    from sgmp_bench.tasks.stack_cube import StackCubeTask

    ms = maniskill("StackCube-v1")
    env = SgmpEnv(task="StackCube-v0", backend="mujoco", **SMALL)
    probes = []
    try:
        for seed in (0, 1, 2):
            f = _oracle_final(env, seed)
            assert f.success, f"the StackCube oracle failed seed {seed}"
            red, green = _pose(env, "object"), _pose(env, StackCubeTask.BASE_NAME)
            on = green.pos + [0.0, 0.0, env.task.cfg.cube_size]
            cases = [
                ("oracle final", None, False, 0),
                ("2.5 cm aside", on + [0.025, 0.0, 0.0], False, 0),
                ("2.4 cm aside on the diagonal", on + [0.017, 0.017, 0.0], False, 0),
                ("4 cm aside", on + [0.04, 0.0, 0.0], False, 0),
                ("3 mm high", on + [0.0, 0.0, 0.003], False, 0),
                ("8 mm high", on + [0.0, 0.0, 0.008], False, 0),
                ("on top, falling", on + [0.0, 0.0, 0.004], False, 2),
                ("on top, held", on, True, 0),
                ("beside it on the table", green.pos + [0.0, 0.08, 0.0], False, 0),
            ]
            for label, pos, grasped, steps in cases:
                if pos is not None:
                    env.backend.teleport_hand(np.array([0.3, 0.3, 0.4, 0.0]), 0.08)
                    _place(env, "object", pos, red.quat)
                    env.backend.step(steps)  # 2 physics steps: falling at ~8 cm/s
                    env.grasped = grasped
                ours = _ours(env)
                r, g = _pose(env, "object"), _pose(env, StackCubeTask.BASE_NAME)
                lin, ang = env.backend.get_object_velocity("object")
                _ms_set(ms.cubeA, r.pos, r.quat, lin, ang)
                _ms_set(ms.cubeB, g.pos, g.quat)
                info = ms.evaluate()
                # its grasp test reads contact impulses of its own robot: ours stands in
                peer = (
                    _flag(info["is_cubeA_on_cubeB"])
                    and _flag(info["is_cubeA_static"])
                    and not env.grasped
                )
                probes.append(Probe(f"seed {seed} {label}", ours, peer))
    finally:
        env.close()
    _check("StackCube-v0", "ManiSkill StackCube-v1", probes)
    moving = [p for p in probes if "falling" in p.label]
    assert moving and not any(p.ours for p in moving), "a falling cube is not stacked"


# ---- PegInsertion --------------------------------------------------------------------------


def test_peginsertion_success_against_maniskill_peginsertionside(maniskill):
    import torch
    from mani_skill.utils.structs import Pose as MsPose
    from scipy.spatial.transform import Rotation

    ms = maniskill("PegInsertionSide-v1")
    env = SgmpEnv(task="PegInsertion-v0", backend="mujoco", **SMALL)
    task, c = env.task, env.task.cfg
    # our peg and hole written into what has_peg_inserted reads; its box centred in ours
    ms.peg_head_offsets = MsPose.create_from_pq(p=torch.tensor([[c.peg_length / 2, 0.0, 0.0]]))
    ms.box_hole_offsets = MsPose.create_from_pq(p=torch.zeros((1, 3)))
    ms.box_hole_radii = torch.tensor([task.hole_side / 2])
    ms.box.set_pose(_ms_pose(task.entrance + [c.box_depth / 2, 0.0, 0.0], (1.0, 0.0, 0.0, 0.0)))

    def at(head, yaw=0.0, pitch=0.0):
        """The peg's pose with its head at `head`, its axis turned by yaw, then pitch."""
        rot = Rotation.from_euler("zy", [yaw, pitch])
        x, y, z, w = rot.as_quat()
        return np.asarray(head) - rot.apply([c.peg_length / 2, 0.0, 0.0]), np.array([w, x, y, z])

    probes = []
    try:
        for seed in (0, 1):
            f = _oracle_final(env, seed)
            assert f.success, f"the PegInsertion oracle failed seed {seed}"
            e = task.entrance
            cases = [
                ("oracle final", None),
                ("head 1.5 cm in", at(e + [0.015, 0.0, 0.0])),
                ("head 3 cm in", at(e + [0.03, 0.0, 0.0])),
                ("head 3 cm in, 1.5 cm aside", at(e + [0.03, 0.015, 0.0])),
                ("head 3 cm in, 2 cm aside", at(e + [0.03, 0.02, 0.0])),
                ("head 3 cm in, 2 cm low", at(e + [0.03, 0.0, -0.02])),
                ("head 3 cm in, turned 10 deg", at(e + [0.03, 0.0, 0.0], math.radians(10))),
                ("head 3 cm in, turned 20 deg", at(e + [0.03, 0.0, 0.0], math.radians(20))),
                ("head 3 cm in, pitched 25 deg", at(e + [0.03, 0.0, 0.0], 0.0, math.radians(25))),
                ("on the table at the start", at([c.peg_x + c.peg_length / 2, c.hole_y, 0.0125])),
            ]
            for label, pose in cases:
                if pose is not None:
                    env.backend.teleport_hand(np.array([0.0, 0.3, 0.4, 0.0]), 0.08)
                    _place(env, "object", *pose)
                    env.grasped = False
                ours = _ours(env)
                p = _pose(env, "object")
                _ms_set(ms.peg, p.pos, p.quat)
                peer = _flag(ms.evaluate()["success"])
                diff = None if ours == peer else "tilt"
                if diff:  # only the tilt rule may separate them: position inside, axis off
                    tilt = math.degrees(math.acos(abs(_rot_x(p.quat)[0])))
                    assert peer and not ours and tilt > c.max_tilt_deg, label
                probes.append(Probe(f"seed {seed} {label}", ours, peer, diff))
    finally:
        env.close()
    _check("PegInsertion-v0", "ManiSkill PegInsertionSide-v1", probes)


def _rot_x(quat) -> np.ndarray:
    from sgmp_bench.spec import quat_to_matrix

    return quat_to_matrix(quat)[:, 0]


# ---- PickPlace -----------------------------------------------------------------------------

# our four objects and the robosuite object that stands in for each (its container = its bin)
ROBOSUITE_OBJECT = {"cube": "bread", "box": "cereal", "can": "can", "milk": "milk"}


@pytest.mark.parametrize("obj", sorted(ROBOSUITE_OBJECT))
def test_pickplace_success_against_robosuite_pickplace(obj, robosuite_env):
    # one env for the four objects: its success code counts every object in its own bin, so
    # all but the one under test are parked far away (where its single-object mode keeps them)
    rs = robosuite_env("PickPlace", single_object_mode=2, object_type="can")
    ids = [o.name.lower() for o in rs.objects].index(ROBOSUITE_OBJECT[obj])
    body = rs.obj_body_id[rs.objects[ids].name]
    joint = rs.objects[ids].joints[0]
    for k, o in enumerate(rs.objects):
        if k != ids:
            rs.sim.data.set_joint_qpos(o.joints[0], np.r_[10.0 + k, 10.0, 10.0, 1.0, 0.0, 0.0, 0.0])
    sites = [rs.robots[0].eef_site_id[arm] for arm in rs.robots[0].arms]
    # the centre of this object's quarter of robosuite's target bin (its not_in_bin bounds)
    bx, by, bz = rs.bin2_pos
    sx, sy = rs.bin_size[0] / 2, rs.bin_size[1] / 2
    quarter = np.array(
        [
            bx - (sx if ids in (0, 2) else 0.0) + sx / 2,
            by - (sy if ids < 2 else 0.0) + sy / 2,
        ]
    )
    env = SgmpEnv(task="PickPlace-v0", backend="mujoco", task_options={"object": obj}, **SMALL)
    probes = []
    try:
        for seed in (0, 1):
            _oracle_final(env, seed)  # its final state, success or not
            c = env.task.container(env.episode)
            centre = np.asarray(c.center_xy)
            tcp_final = env.backend.hand_state()[0][:3]
            up = (1.0, 0.0, 0.0, 0.0)
            rest = c.floor_z + env.task.lowest_offset(  # upright on the container's floor
                env.episode.object, Pose(np.zeros(3), np.asarray(up))
            )
            side = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)  # lying on its side
            far = np.r_[centre, 0.4]
            # lying on its side, its lowest point 1 cm above the rim
            above_rim = (
                c.inner_size[2]
                + 0.01
                + env.task.lowest_offset(env.episode.object, Pose(np.zeros(3), np.asarray(side)))
            )
            near = np.r_[centre, rest + 0.02]
            cases = [  # (label, object position, orientation, our TCP, grasped)
                ("oracle final", None, None, tcp_final, False),
                ("released, hand away", np.r_[centre, rest], up, far, False),
                ("held in the container", np.r_[centre, rest], up, near, True),
                ("released, fingers still around it", np.r_[centre, rest], up, near, False),
                ("7 cm off its centre", np.r_[centre + [0.07, 0.0], rest], up, far, False),
                ("lying 1 cm above the rim", np.r_[centre, above_rim], side, far, False),
                ("centre 12 cm up", np.r_[centre, 0.12], up, far, False),
                ("in the large bin", np.r_[env.task.big_bin.center_xy, rest], up, far, False),
            ]
            for label, pos, quat, tcp, grasped in cases:
                if pos is not None:
                    _place(env, "object", pos, quat)
                    env.backend.teleport_hand(np.r_[tcp, 0.0], 0.08)
                    env.grasped = grasped
                ours = _ours(env)
                p = _pose(env, "object")
                tcp_now = env.backend.hand_state()[0][:3]

                def carry(x, centre=centre):  # ours -> robosuite's: container -> its quarter
                    return np.r_[quarter + (np.asarray(x[:2]) - centre), bz + x[2]]

                rs.sim.data.set_joint_qpos(joint, np.r_[carry(p.pos), p.quat])
                rs.sim.forward()
                for s in sites:  # its gripper where our TCP is: the site its rule reads
                    rs.sim.data.site_xpos[s] = carry(tcp_now)
                assert np.allclose(rs.sim.data.body_xpos[body], carry(p.pos), atol=1e-6)
                peer = bool(rs._check_success())
                lo, hi = c.inner_bounds()
                inside = bool(np.all(p.pos[:2] > lo) and np.all(p.pos[:2] < hi))
                low = p.pos[2] - env.task.lowest_offset(env.episode.object, p)
                gap = float(np.linalg.norm(tcp_now - p.pos))
                diff = None
                if ours != peer:  # name the rule that separates them
                    if not inside:
                        diff = "container"
                    elif low >= c.inner_size[2]:
                        diff = "height"
                    else:
                        diff = "release"
                        assert (gap > 0.0424) == env.grasped, label
                probes.append(Probe(f"seed {seed} {label}", ours, peer, diff))
    finally:
        env.close()
    _check("PickPlace-v0", "robosuite PickPlace", probes)


# ---- Door ----------------------------------------------------------------------------------


def test_door_success_against_robosuite_door(robosuite_env):
    rs = robosuite_env("Door")
    env = SgmpEnv(task="Door-v0", backend="mujoco", **SMALL)
    probes = []
    try:
        for seed in (0, 1):
            f = _oracle_final(env, seed)
            assert f.success, f"the Door oracle failed seed {seed}"
            for label, q in [
                ("oracle final", None),
                *[(f"at {a} rad", a) for a in (0.0, 0.2, 0.29, 0.31, 0.6, 1.2)],
            ]:
                if q is not None:
                    env.backend.set_joint_position("door", q)
                angle = env.task.angle(env.backend)
                ours = _ours(env)
                rs.sim.data.qpos[rs.hinge_qpos_addr] = angle
                rs.sim.forward()
                probes.append(Probe(f"seed {seed} {label}", ours, bool(rs._check_success())))
    finally:
        env.close()
    _check("Door-v0", "robosuite Door", probes)


def test_the_reference_lists_every_difference():
    text = REFERENCE.read_text()
    for (task, peer, aspect), (ours, theirs, _) in DIFFERENCES.items():
        row = re.compile(
            rf"^\|\s*`{re.escape(task)}`\s*\|\s*{re.escape(peer)}\s*\|\s*{re.escape(aspect)}\s*\|"
            rf"\s*{re.escape(ours)}\s*\|\s*{re.escape(theirs)}\s*\|\s*$",
            re.M,
        )
        assert row.search(text), f"docs/reference.md's table lacks {task} / {peer} / {aspect}"
