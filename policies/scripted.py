"""The `scripted` policies: each task's registered oracle (`policies.oracles`), fed the env's
privileged view.

`ScriptedPolicy` gives the oracle the task's own goal; `FlowScriptedPolicy` gives it the goal
that the observation's goal flow implies instead (the rigid transform that best explains the
flow, applied to the object's pose): with ground-truth flow it behaves as `scripted`, with
`goal_flow: registration` it shows what registration errors cost.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sgmp_bench import registry
from sgmp_bench.registration import kabsch
from sgmp_bench.spec import matrix_to_quat, quat_to_matrix
from sgmp_bench.tasks.base import Pose, PrivilegedView


class ScriptedPolicy:
    """The scripted solution of whichever task the env runs."""

    name = "scripted"

    def __init__(self, seed: int = 0):
        self._oracles: dict[str, object] = {}

    def reset(self, seed: int | None = None) -> None:
        for o in self._oracles.values():
            o.reset()

    def oracle(self, task_id: str):
        if task_id not in self._oracles:
            self._oracles[task_id] = registry.resolve_oracle(task_id)()
        return self._oracles[task_id]

    def act(self, obs, env):
        env = env.unwrapped
        return self.oracle(env.task.id).act(obs, self.view(obs, env.privileged()))

    def view(self, obs, view: PrivilegedView) -> PrivilegedView:
        return view


class FlowScriptedPolicy(ScriptedPolicy):
    """The oracle with the goal read from the observation's goal flow."""

    name = "scripted_flow"

    def view(self, obs, view: PrivilegedView) -> PrivilegedView:
        return dataclasses.replace(view, goal=flow_goal(obs, view.object_pose))


def flow_goal(obs, pose: Pose) -> Pose:
    """The goal pose the observation's goal flow implies for an object at `pose` (the pose
    itself when the flow is zero or too few object points are seen)."""
    mask = obs["mask"] > 0.5
    pts = obs["points"][mask].astype(np.float64)
    flow = obs["goal_flow"][mask].astype(np.float64)
    if len(pts) < 3 or not np.any(flow):
        return pose
    t = kabsch(pts, pts + flow)
    return Pose(
        t[:3, :3] @ pose.pos + t[:3, 3],
        np.asarray(matrix_to_quat(t[:3, :3] @ quat_to_matrix(pose.quat))),
    )
