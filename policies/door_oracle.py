"""The Door-v0 oracle: poke the door's face near its free edge, away from the cameras.

It chooses, among the observed door points whose normal faces the cameras (+x), the one nearest a
spot low on the panel close to the free edge, and pokes it 10 cm towards -x with the hand turned so
its long palm lies along x and passes over the low door; it pokes again if the door did not open.
"""

from __future__ import annotations

import numpy as np

from sgmp_bench.primitives import PRIMITIVE_NAMES

POKE = PRIMITIVE_NAMES.index("poke")


class DoorOracle:
    def __init__(self, push: float = 1.0, spot_offset: tuple[float, float] = (0.16, 0.055)):
        self.push = push  # units of MotionConfig.poke_delta_scale (0.1 m)
        self.spot_offset = spot_offset  # (along the panel from the hinge, height) in metres

    def reset(self) -> None:
        pass

    def act(self, obs, env):
        env = env.unwrapped
        pts, normals = obs["points"], obs["normals"]
        on_door = obs["mask"] > 0.5
        face = on_door & (normals[:, 0] > 0.7)
        if not face.any():
            face = on_door
        hinge_x, hinge_y = env.task.cfg.hinge_xy
        along, height = self.spot_offset
        spot = np.array([hinge_x, hinge_y + along, height])
        idx = np.flatnonzero(face)
        i = idx[np.argmin(np.linalg.norm(pts[idx] - spot, axis=1))]
        # yaw pi/2: atan2(tx, ty) with (tx, ty) = (1, 0)
        params = np.array([-self.push, 0.0, 0.0, 1.0, 0.0], np.float32)
        return {"primitive": POKE, "point": int(i), "params": params}
