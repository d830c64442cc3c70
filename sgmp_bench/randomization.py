"""Domain randomisation: per-episode perturbations of the scene and of the camera images.

Declared in a suite's `randomize:` block (`RandomizeOptions`); everything is off by default and
each entry turns one perturbation on with its range. Every value is drawn from the episode's RNG
at reset, so an episode is reproducible from its seed, and the draw is recorded (`Sample.record`,
stored in episodes.jsonl).

Scene perturbations change the SceneSpec the engine is built from (the env rebuilds it):
  object_friction, table_friction, finger_friction   uniform [lo, hi] (absolute coefficients)
  object_mass                                        multiplier, uniform [lo, hi]
  object_scale                                       multiplier on the object's size, for tasks
                                                     that support it (`Task.scalable`)
  gripper_gains                                      multiplier on every hand servo gain
  timestep                                           seconds, uniform [lo, hi] within SAFE_TIMESTEP
  camera_position                                    metres: each camera moves by a uniform offset
                                                     in a ball of this radius
  camera_rotation                                    degrees: the viewing direction tilts by up to
                                                     this angle about a random axis
The cameras move in the renderer only: point clouds are still made with the nominal rig, as a
real robot uses its calibration, so camera jitter is a calibration error.

Image perturbations act on each rendered frame, in the core:
  depth_noise        metres: Gaussian noise on every valid depth pixel (std)
  depth_dropout      fraction of each image lost in rectangular holes (no return), as on real
                     depth cameras at edges and dark or shiny surfaces
  seg_edge_error     probability that a pixel within `seg_edge_width` px of an object's mask
                     boundary takes the label of its neighbour across the boundary
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgmp_bench.spec import SEG_OBJECT, CameraSpec, SceneSpec

SAFE_TIMESTEP = (0.001, 0.006)
# the entries given as [lo, hi] ranges (the rest are scalars)
RANGES = (
    "object_friction",
    "table_friction",
    "finger_friction",
    "object_mass",
    "object_scale",
    "gripper_gains",
    "timestep",
)  # seconds: outside it the hand servos go unstable on some engine


@dataclass(frozen=True)
class RandomizeOptions:
    object_friction: tuple[float, ...] = ()
    table_friction: tuple[float, ...] = ()
    finger_friction: tuple[float, ...] = ()
    object_mass: tuple[float, ...] = ()
    object_scale: tuple[float, ...] = ()
    gripper_gains: tuple[float, ...] = ()
    timestep: tuple[float, ...] = ()
    camera_position: float = 0.0
    camera_rotation: float = 0.0
    depth_noise: float = 0.0
    depth_dropout: float = 0.0
    seg_edge_error: float = 0.0
    seg_edge_width: int = 2
    evaluate: bool = False  # also randomise the evaluation episodes (default: training only)

    @property
    def enabled(self) -> bool:
        return any(
            getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("seg_edge_width", "evaluate")
        )

    def problems(self) -> list[tuple[str, str]]:
        """(field, what is wrong) for every invalid entry; empty when all is well."""
        out = []
        for name in RANGES:
            r = getattr(self, name)
            if not r:
                continue
            if len(r) != 2 or not 0 < r[0] <= r[1]:
                out.append((name, f"must be [lo, hi] with 0 < lo <= hi, got {list(r)}"))
        if self.timestep and len(self.timestep) == 2:
            lo, hi = SAFE_TIMESTEP
            if self.timestep[0] < lo or self.timestep[1] > hi:
                got = list(self.timestep)
                out.append(("timestep", f"must lie within [{lo}, {hi}] s, got {got}"))
        for name in ("camera_position", "camera_rotation", "depth_noise"):
            if getattr(self, name) < 0:
                out.append((name, "must be >= 0"))
        for name in ("depth_dropout", "seg_edge_error"):
            if not 0 <= getattr(self, name) < 1:
                out.append((name, "must be in [0, 1)"))
        if self.seg_edge_width < 1:
            out.append(("seg_edge_width", "must be >= 1"))
        return out


@dataclass(frozen=True)
class Sample:
    """One episode's draw: scene parameters and the seeds of its image noise."""

    values: dict[str, Any]

    @property
    def record(self) -> dict[str, Any]:
        return self.values


def _uniform(rng: np.random.Generator, r: tuple[float, ...]) -> float:
    return float(rng.uniform(r[0], r[1]))


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of v about a unit axis."""
    return (
        v * math.cos(angle)
        + np.cross(axis, v) * math.sin(angle)
        + axis * float(axis @ v) * (1 - math.cos(angle))
    )


class Randomizer:
    """Draws per-episode samples and applies them to scenes and frames."""

    def __init__(self, opts: RandomizeOptions):
        bad = opts.problems()
        if bad:
            raise ValueError("; ".join(f"randomize.{k} {v}" for k, v in bad))
        self.opts = opts

    def sample(self, rng: np.random.Generator, cameras: tuple[CameraSpec, ...]) -> Sample:
        o = self.opts
        v: dict[str, Any] = {}
        for name in RANGES:
            r = getattr(o, name)
            if r:
                v[name] = _uniform(rng, r)
        if o.camera_position or o.camera_rotation:
            v["cameras"] = {c.name: self._jitter(c, rng) for c in cameras}
        if self.perturbs_images:
            # the frames' noise comes from a generator of its own, seeded here: the record then
            # reproduces every frame's noise, and nothing else draws from it
            v["image_noise"] = {
                "depth_noise": o.depth_noise,
                "depth_dropout": o.depth_dropout,
                "seg_edge_error": o.seg_edge_error,
                "seg_edge_width": o.seg_edge_width,
                "seed": int(rng.integers(2**32)),
            }
        return Sample(v)

    def _jitter(self, cam: CameraSpec, rng: np.random.Generator) -> dict[str, list[float]]:
        o = self.opts
        pos = np.asarray(cam.position, float)
        d = rng.normal(size=3)
        offset = d / np.linalg.norm(d) * o.camera_position * rng.random() ** (1 / 3)
        look = np.asarray(cam.look_at, float) - pos
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        look = _rotate(look, axis, math.radians(o.camera_rotation) * rng.random())
        return {"position": (pos + offset).tolist(), "look_at": (pos + offset + look).tolist()}

    # ---- scenes ------------------------------------------------------------------------------
    def apply(self, scene: SceneSpec, s: Sample) -> SceneSpec:
        """The scene with the sample's physical parameters (object scale is the task's job)."""
        v = s.values
        objects = scene.objects
        if "object_friction" in v or "object_mass" in v:
            objects = tuple(
                dataclasses.replace(
                    ob,
                    friction=v.get("object_friction", ob.friction),
                    mass=ob.mass * v.get("object_mass", 1.0),
                )
                for ob in objects
            )
        hand = scene.hand
        if "finger_friction" in v:
            hand = dataclasses.replace(hand, friction=v["finger_friction"])
        if "gripper_gains" in v:
            f = v["gripper_gains"]
            hand = dataclasses.replace(
                hand,
                kp_xyz=hand.kp_xyz * f,
                kv_xyz=hand.kv_xyz * f,
                kp_yaw=hand.kp_yaw * f,
                kv_yaw=hand.kv_yaw * f,
                kp_finger=hand.kp_finger * f,
                kv_finger=hand.kv_finger * f,
            )
        physics = scene.physics
        if "table_friction" in v:
            physics = dataclasses.replace(physics, table_friction=v["table_friction"])
        if "timestep" in v:
            physics = dataclasses.replace(physics, timestep=v["timestep"])
        cameras = scene.cameras
        if "cameras" in v:
            cameras = tuple(  # the rig's cameras; others (the viewer) stay where they are
                dataclasses.replace(
                    c,
                    position=tuple(v["cameras"][c.name]["position"]),
                    look_at=tuple(v["cameras"][c.name]["look_at"]),
                )
                if c.name in v["cameras"]
                else c
                for c in cameras
            )
        return dataclasses.replace(
            scene, objects=objects, hand=hand, physics=physics, cameras=cameras
        )

    # ---- images ------------------------------------------------------------------------------
    @property
    def perturbs_images(self) -> bool:
        o = self.opts
        return bool(o.depth_noise or o.depth_dropout or o.seg_edge_error)

    def corrupt(
        self, depth: np.ndarray, seg: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Depth noise, dropout holes and segmentation errors at object edges, on one frame."""
        o = self.opts
        depth = depth.copy()
        seg = seg.copy()
        valid = depth > 0
        if o.depth_noise:
            depth[valid] += rng.normal(0.0, o.depth_noise, int(valid.sum())).astype(depth.dtype)
        if o.depth_dropout:
            h, w = depth.shape
            lost = np.zeros_like(valid)
            target = o.depth_dropout * h * w
            while lost.sum() < target:
                ph = int(rng.integers(2, max(3, h // 8)))
                pw = int(rng.integers(2, max(3, w // 8)))
                r0, c0 = int(rng.integers(0, h - ph + 1)), int(rng.integers(0, w - pw + 1))
                lost[r0 : r0 + ph, c0 : c0 + pw] = True
            depth[lost] = 0.0
        if o.seg_edge_error:
            seg = self._edge_errors(seg, rng)
        return depth, seg

    def _edge_errors(self, seg: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        from scipy import ndimage

        obj = seg >= SEG_OBJECT
        k = self.opts.seg_edge_width
        band = ndimage.binary_dilation(obj, iterations=k) & ~ndimage.binary_erosion(
            obj, iterations=k
        )
        flip = band & (rng.random(seg.shape) < self.opts.seg_edge_error)
        # each flipped pixel takes the label of the nearest pixel of the other side
        out = seg.copy()
        for side in (obj, ~obj):
            _, (ri, ci) = ndimage.distance_transform_edt(~side, return_indices=True)
            take = flip & ~side  # pixels not on this side take this side's nearest label
            out[take] = seg[ri[take], ci[take]]
        return out
