"""A gymnasium.Env composing a backend, a task, the camera rig and the primitives.

Observation (a dict, N = n_object + n_background points, object points first):
  points (N, 3) float32      world-frame sampled points
  normals (N, 3) float32     unit normals (object normals point outwards)
  mask (N,) float32          1 for object points, 0 for background
  goal_flow (N, 3) float32   goal flow of object points, 0 for background
  hand_mask (N,) float32     1 for background points on the hand (`hand="points"`), else 0
  hand_pose (5,) float32     the hand's measured TCP: x, y, z (m), cos and sin of its yaw
  valid_primitives (K,) int8 1 where the primitive is allowed in the grasped state

The hand leaves the cameras' view after every primitive that ends with nothing grasped; while it
holds the object it stays where the primitive left it, in view. `hand="points"` (the default, as
the authors' DoubleBin configuration: their `exclude_gripper_pcd: false`) keeps its points in
the cloud, among the background points and flagged in `hand_mask`, so that how the object sits
in the hand -- and so what an absolute move_to yaw will do to it -- can be read from one
observation; `hand="hidden"` drops them.

Action (a dict, or a tuple in this order):
  primitive int in [0, K)    poke, grasp, move_to, move_delta, open_gripper
  point int in [0, N)        where the primitive is grounded
  params (5,) in [-1, 1]     the primitive's parameters (it reads the first `param_dim`)

Malformed actions (primitive or point index out of range, params of the wrong shape or not
finite) raise ValueError naming the problem. Well-formed but inadmissible actions -- a primitive
not valid in the current grasped state, or an object primitive on a background point (or the
reverse) -- are a documented no-op: nothing moves, the step counts, and the reward is lowered by
`invalid_penalty`; info["invalid"] says why. info["action_mask"] ((K, N) bool, after every reset
and step) holds the admissible pairs, and `sample_admissible()` draws a random action among
them. A simulation that blows up ends the episode
(terminated, info["sim_error"] set) instead of crashing the run; so does an object left more
than 5 mm inside the table, a bin or a fixture (`sgmp_bench.penetration`). An object pushed off
the table's edge ends the episode as a failure, not a fault (terminated, info["off_table"]
naming it).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sgmp_bench import penetration, registry
from sgmp_bench.backend import SimulationError
from sgmp_bench.camera import (
    PointCloud,
    PointCloudConfig,
    lit_frame,
    project,
    rig_point_cloud,
    shaded_frame,
)
from sgmp_bench.grasp import is_grasped
from sgmp_bench.primitives import (
    PARAM_DIM,
    PRIMITIVES,
    K,
    MotionConfig,
    PrimitiveExecutor,
    valid_primitives,
)
from sgmp_bench.randomization import RandomizeOptions, Randomizer
from sgmp_bench.spec import default_rig, viewer_camera
from sgmp_bench.tasks.base import Episode, PrivilegedView, goal_flow, object_pose


def observation_space(n: int) -> spaces.Dict:
    """The observation of N = n sampled points (see the module docstring)."""
    return spaces.Dict(
        {
            # points lie in the cropped workspace; flows are bounded by the world's size
            "points": spaces.Box(-1.0, 1.0, (n, 3), np.float32),
            "normals": spaces.Box(-1.0, 1.0, (n, 3), np.float32),
            "mask": spaces.Box(0.0, 1.0, (n,), np.float32),
            "goal_flow": spaces.Box(-4.0, 4.0, (n, 3), np.float32),
            "hand_mask": spaces.Box(0.0, 1.0, (n,), np.float32),
            "hand_pose": spaces.Box(-4.0, 4.0, (5,), np.float32),
            "valid_primitives": spaces.MultiBinary(K),
        }
    )


def action_space(n: int) -> spaces.Dict:
    """(primitive, point, parameters) over n points."""
    return spaces.Dict(
        {
            "primitive": spaces.Discrete(K),
            "point": spaces.Discrete(n),
            "params": spaces.Box(-1.0, 1.0, (PARAM_DIM,), np.float32),
        }
    )


class InvalidAction(ValueError):
    """A malformed action (wrong type, shape or range): the caller's fault, not the engine's."""


def _is_int(value) -> bool:
    """A Python or numpy integer, not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _index(value, name: str, n: int) -> int:
    """An action's primitive or point id: an integer (Python or numpy, not bool) in [0, n)."""
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    if not _is_int(value):
        raise InvalidAction(
            f"{name} must be an integer in [0, {n}), got {value!r} ({type(value).__name__})"
        )
    if not 0 <= int(value) < n:
        raise InvalidAction(f"{name} index {int(value)} out of range [0, {n})")
    return int(value)


def _positive_int(value, name: str) -> int:
    if not _is_int(value):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return int(value)


class SgmpEnv(gym.Env):
    """One task on one backend. `backend` is a registry name: 'mujoco', ..."""

    # render() films the viewer camera (the same view on every engine): a lit picture
    # (rgb_array, sgmp_bench.camera.lit_frame), the frames of the motion since the last call
    # (rgb_array_list: every RENDER_EVERY servo updates during a primitive, then its end; what
    # RecordVideo films), flat label colours shaded by depth (segmentation) or metric depth
    # (depth_array)
    metadata = {
        "render_modes": ["rgb_array", "rgb_array_list", "segmentation", "depth_array"],
        "render_fps": 12,
    }
    RENDER_EVERY = 3  # servo updates (control periods) between two frames of rgb_array_list

    def __init__(
        self,
        task: str = "DoubleBin-v0",
        backend: str = "mujoco",
        task_options: dict[str, Any] | None = None,
        camera_size: int = 128,
        n_object_points: int = 400,
        n_background_points: int = 1000,
        invalid_penalty: float = 0.1,
        motion: MotionConfig | None = None,
        randomize: RandomizeOptions | None = None,
        goal_flow: str = "ground_truth",
        render_mode: str | None = None,
        hand: str = "points",
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self._frames: list[np.ndarray] = []  # rgb_array_list: filmed since the last render()
        self._film_calls = 0
        camera_size = _positive_int(camera_size, "camera_size")
        n_object_points = _positive_int(n_object_points, "n_object_points")
        n_background_points = _positive_int(n_background_points, "n_background_points")
        if not np.isfinite(invalid_penalty) or invalid_penalty < 0:
            raise ValueError(f"invalid_penalty must be finite and >= 0, got {invalid_penalty!r}")
        self.task = registry.make_task(task, task_options or {})
        self._horizon_option = (task_options or {}).get("episode_length")
        self.cameras = default_rig(camera_size, camera_size)
        # render() films through a camera of its own, built into the scene only when asked for
        self.viewer = viewer_camera() if render_mode is not None else None
        self._marker_model: np.ndarray | None = None
        self.backend_name = backend
        self._backend_cls = registry.resolve("backend", backend)
        self._n_points = (n_object_points, n_background_points)
        self.motion = motion
        self.invalid_penalty = float(invalid_penalty)
        self.n_points = n_object_points + n_background_points
        self.observation_space = observation_space(self.n_points)
        self.action_space = action_space(self.n_points)
        if goal_flow not in ("ground_truth", "registration"):
            raise ValueError(
                f"goal_flow must be 'ground_truth' or 'registration', got {goal_flow!r}"
            )
        self.goal_flow_mode = goal_flow
        if hand not in ("points", "hidden"):
            raise ValueError(f"hand must be 'points' or 'hidden', got {hand!r}")
        self.hand = hand
        # what a trained agent must share with this env (sgmp_bench.trained.check_fits)
        self.config = {
            "camera_size": camera_size,
            "n_object_points": n_object_points,
            "n_background_points": n_background_points,
            "goal_flow": goal_flow,
            "hand": hand,
        }
        self.last_registration: dict[str, float] | None = None
        self.randomizer = Randomizer(randomize) if randomize and randomize.enabled else None
        self.episode_randomization: dict[str, Any] | None = None  # this episode's draw
        self._noise_rng: np.random.Generator | None = None  # its frames' noise (image_noise)
        self.backend = None
        # the episode (the task's draw, its goal once reset); before the first reset, the nominal
        # one, whose scene the engine is first built with
        self.episode: Episode = self.task.sample(None, self._scene_cameras())
        self._build(self.episode.scene)
        self._cloud: PointCloud | None = None
        self._steps = 0
        self.grasped = False

    def _build(self, scene) -> None:
        """Build the engine for `scene`: at construction, and at a reset whose sampled episode
        changes the scene itself (another object or scale). Always a fresh backend, so that an
        episode never depends on what the process simulated before."""
        if self.backend is not None:
            self.backend.close()
        self.backend = self._backend_cls(scene)
        self.scene = scene
        self.executor = PrimitiveExecutor(self.backend, scene, self.motion)
        if self.render_mode == "rgb_array_list":
            self.executor.frame_hook = self._film
        crop = self.episode.workspace
        self.pc_cfg = PointCloudConfig(
            n_object=self._n_points[0],
            n_background=self._n_points[1],
            keep_hand=self.hand == "points",
            **({"workspace_lo": crop[0], "workspace_hi": crop[1]} if crop else {}),
        )
        self._marker_model = None  # the goal marker's points, of this object
        if self.goal_flow_mode == "registration":  # the goal "scan": the model at the goal pose
            from sgmp_bench.objects import surface_points

            self._goal_model = surface_points(self.object, 2048, np.random.default_rng(7))
        self.executor.reset()
        self._initial_state = self.backend.save_state()

    @property
    def object(self):
        """The manipulated object of the current episode."""
        return self.episode.object

    def _scene_cameras(self):
        return self.cameras + ((self.viewer,) if self.viewer is not None else ())

    # ---- observation -------------------------------------------------------------------------
    def _observe(self) -> dict[str, np.ndarray]:
        # render with the scene's cameras (jittered under randomisation), back-project with the
        # nominal rig: a camera that moved is a calibration error, as on a real robot
        frames = []
        rig = self.scene.cameras[: len(self.cameras)]  # the viewer, when built, comes last
        for nominal, cam in zip(self.cameras, rig, strict=True):
            depth, seg = self.backend.render(cam)
            if self._noise_rng is not None:
                depth, seg = self.randomizer.corrupt(depth, seg, self._noise_rng)
            frames.append((nominal, depth, seg))
        label = self.scene.object_label(self.object.name)
        # make_point_cloud(*fuse_rig(frames)[:2], ...), camera by camera; raw_obj: all the
        # object's fused points, for registration
        cloud, raw_obj = rig_point_cloud(frames, label, self.pc_cfg, self.np_random)
        self._cloud = cloud
        flow = np.zeros_like(cloud.points)
        obj = cloud.is_object
        self.last_registration = None
        if cloud.n_object_observed:
            pose = object_pose(self.backend, self.object.name)
            goal = self.task.goal_pose(self.backend, self.episode)
            goal = pose if goal is None else goal  # no goal: zero flow
            pts_obj = cloud.points[obj].astype(np.float64)
            if self.goal_flow_mode == "registration":
                flow[obj] = self._registered_flow(raw_obj, pts_obj, pose, goal)
            else:
                flow[obj] = goal_flow(pts_obj, pose, goal)
        return {
            "points": cloud.points,
            "normals": cloud.normals,
            "mask": obj.astype(np.float32),
            "goal_flow": flow.astype(np.float32),
            "hand_mask": (
                np.zeros(len(obj), np.float32)
                if cloud.is_hand is None
                else cloud.is_hand.astype(np.float32)
            ),
            "hand_pose": self._hand_pose(),
            "valid_primitives": valid_primitives(self.grasped).astype(np.int8),
        }

    def _hand_pose(self) -> np.ndarray:
        """Proprioception: the measured TCP position and the cos and sin of its yaw."""
        tcp, _ = self.backend.hand_state()
        tcp = np.asarray(tcp, np.float64)
        return np.array([*tcp[:3], np.cos(tcp[3]), np.sin(tcp[3])], np.float32)

    def _registered_flow(self, raw, pts_obj, pose, goal) -> np.ndarray:
        """Goal flow from registering the observed object (all its fused points) to the goal
        scan; the estimate's error against the truth goes to `last_registration`."""
        from sgmp_bench import registration as reg

        try:
            res = reg.register(raw, goal.apply(self._goal_model))
        except ValueError:  # too few points seen to register: no flow, like no object
            self.last_registration = {"failed": 1.0}
            return np.zeros_like(pts_obj)
        err = reg.error(res.transform, pose, goal, self._goal_model)
        self.last_registration = {**err.as_dict(), "fitness": res.fitness}
        return reg.registered_flow(pts_obj, res.transform)

    # ---- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self.backend is None:
            raise RuntimeError("reset() after close(): make a new env")
        self._under_time_limit()  # a conflicting horizon fails before anything is simulated
        super().reset(seed=seed)
        draw = None
        if self.randomizer is not None:
            draw = self.randomizer.sample(self.np_random, self.cameras)
        scale = 1.0 if draw is None else draw.values.get("object_scale", 1.0)
        episode = self.task.sample(self.np_random, self._scene_cameras(), object_scale=scale)
        if draw is not None:
            episode = dataclasses.replace(episode, scene=self.randomizer.apply(episode.scene, draw))
        self.episode_randomization = None if draw is None else draw.record
        noise = None if draw is None else draw.values.get("image_noise")
        self._noise_rng = None if noise is None else np.random.default_rng(noise["seed"])
        self.episode = episode
        if episode.scene != self.scene:
            self._build(episode.scene)
        else:
            self.backend.restore_state(self._initial_state)
            self.executor.reset()
        placed = self.task.reset(self.backend, episode, self.np_random)
        self.episode = episode.with_placement(placed)
        penetration.check(self.backend, self.scene)
        self._steps = 0
        self.grasped = is_grasped(self.backend, self.object)
        obs = self._observe()
        out = self.task.evaluate(self.backend, self.episode, self.grasped)
        info = {
            "distance": out.distance,
            "success": out.success,
            "object": self.episode.object_key,
            "category": self.object.category,
            "action_mask": self.action_mask(),
        }
        if self.last_registration is not None:
            info["registration"] = self.last_registration
        if draw is not None:
            info["randomization"] = draw.record
        if self.render_mode == "rgb_array_list":
            self._frames = [self._lit()]
        return obs, info

    def _parse(self, action) -> tuple[int, int, np.ndarray]:
        if self.backend is None:
            raise RuntimeError("step() after close(): make a new env")
        if self._cloud is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if isinstance(action, dict):
            missing = {"primitive", "point", "params"} - set(action)
            if missing:
                raise InvalidAction(f"action dict lacks keys {sorted(missing)}")
            k, i, p = action["primitive"], action["point"], action["params"]
        else:
            try:
                k, i, p = action
            except (TypeError, ValueError):
                raise InvalidAction(
                    "an action is a dict {primitive, point, params} or a (primitive, point, "
                    f"params) tuple, got {action!r}"
                ) from None
        k, i = _index(k, "primitive", K), _index(i, "point", self.n_points)
        try:
            p = np.asarray(p, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidAction(f"params must be {PARAM_DIM} numbers, got {p!r}") from None
        if p.shape != (PARAM_DIM,):
            raise InvalidAction(f"params must have shape ({PARAM_DIM},), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise InvalidAction(f"params must be finite, got {p}")
        return k, i, p

    def action_mask(self) -> np.ndarray:
        """(K, N) bool: the admissible (primitive, point) pairs of the current observation (a
        primitive valid in the grasped state, on a point its grounding allows); what
        `info["action_mask"]` holds after every reset and step. All False once the episode
        ended in a simulation error."""
        if self._cloud is None:
            raise RuntimeError("action_mask() before reset(): call reset() first")
        on_object = np.asarray(self._cloud.is_object, bool)
        valid = valid_primitives(self.grasped)
        mask = np.zeros((K, self.n_points), bool)
        for k, prim in enumerate(PRIMITIVES):
            if not valid[k]:
                continue
            if prim.grounding == "object":
                mask[k] = on_object if self._cloud.n_object_observed else False
            elif prim.grounding == "background":
                mask[k] = ~on_object
            else:
                mask[k] = True
        return mask

    def sample_admissible(self, rng: np.random.Generator | None = None) -> dict[str, Any]:
        """A random action that the env will execute: a primitive drawn uniformly among those
        with an admissible point, then one of its admissible points, parameters uniform in
        [-1, 1] (action_space.sample() is inadmissible most of the time: an object primitive
        on a background point, or one invalid in the grasped state). `rng` defaults to the
        env's np_random."""
        rng = self.np_random if rng is None else rng
        mask = self.action_mask()
        prims = np.flatnonzero(mask.any(axis=1))
        if len(prims) == 0:
            raise RuntimeError("no admissible action: the episode has ended")
        k = int(rng.choice(prims))
        i = int(rng.choice(np.flatnonzero(mask[k])))
        params = rng.uniform(-1.0, 1.0, PARAM_DIM).astype(np.float32)
        return {"primitive": k, "point": i, "params": params}

    def _inadmissible(self, k: int, i: int) -> str | None:
        prim = PRIMITIVES[k]
        if not valid_primitives(self.grasped)[k]:
            state = "grasped" if self.grasped else "not grasped"
            return f"{prim.name} is not valid while {state}"
        on_object = bool(self._cloud.is_object[i])
        if prim.grounding == "object" and not on_object:
            return f"{prim.name} needs an object point, point {i} is background"
        if prim.grounding == "background" and on_object:
            return f"{prim.name} needs a background point, point {i} is on the object"
        if prim.grounding == "object" and self._cloud.n_object_observed == 0:
            return "the object is not visible"
        return None

    def step(self, action):
        k, i, p = self._parse(action)
        self._steps += 1
        info: dict[str, Any] = {
            "primitive": PRIMITIVES[k].name,
            "invalid": None,
            "sim_error": None,
            "physics_steps": 0,
        }
        penalty = 0.0
        reason = self._inadmissible(k, i)
        try:
            if reason is not None:
                info["invalid"] = reason
                penalty = self.invalid_penalty
            else:
                loc = self._cloud.points[i].astype(np.float64)
                normal = self._cloud.normals[i].astype(np.float64)
                res = self.executor.execute(k, p, self.object, loc, normal)
                info["physics_steps"] = res.physics_steps
                info["notes"] = res.notes
                self.grasped = res.grasped
            object_pose(self.backend, self.object.name)  # raises if the engine blew up
            penetration.check(self.backend, self.scene)  # or let an object through the world
            lost = penetration.off_table(self.backend, self.scene)  # an outcome, not a fault
            obs = self._observe()
            out = self.task.evaluate(self.backend, self.episode, self.grasped)
        except SimulationError as exc:
            info.update(
                sim_error=str(exc),
                success=False,
                is_success=False,
                elapsed_steps=self._steps,
                distance=float("nan"),
                grasped=self.grasped,
                action_mask=np.zeros((K, self.n_points), bool),
            )
            obs = self._last_obs_or_zeros()
            return obs, -1.0, True, False, info
        success = out.success
        reward = out.reward - penalty
        if lost:  # fell off the table's edge: nothing more can happen in this episode
            info["off_table"] = lost
        # under gymnasium.make the TimeLimit wrapper truncates (max_episode_steps, the task's
        # horizon unless the caller gives another); built directly, the task's episode_length
        truncated = (
            not self._under_time_limit() and self._steps >= self.task.episode_length and not success
        )
        if self.last_registration is not None:
            info["registration"] = self.last_registration
        info.update(
            success=success,
            is_success=success,
            elapsed_steps=self._steps,
            distance=out.distance,
            grasped=self.grasped,
            object_visible=self._cloud.n_object_observed > 0,
            action_mask=self.action_mask(),
        )
        if self.render_mode == "rgb_array_list":
            self._frames.append(self._lit())  # where the primitive ended
        return obs, float(reward), bool(success or lost), bool(truncated and not lost), info

    def render(self):
        """The viewer camera's picture (`spec.viewer_camera`: the same view on every engine,
        never randomised), the goal marked (the object's surface at its goal pose, as magenta
        dots): (H, W, 3) uint8, lit, for "rgb_array"; the list of those filmed during the
        primitives since the last call for "rgb_array_list" (RecordVideo's mode for a clip of
        the motion); flat label colours shaded by depth for "segmentation"; (H, W) float32
        metres for "depth_array"; None (with gymnasium's warning) without a mode."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() without a render_mode: make the env with render_mode='rgb_array'"
            )
            return None
        if self.render_mode == "rgb_array_list":
            frames, self._frames = self._frames, []
            return frames
        if self.render_mode == "rgb_array":
            return self._lit()
        depth, seg = self.backend.render(self.viewer)
        if self.render_mode == "depth_array":
            return depth.astype(np.float32)
        return self._mark_goal(shaded_frame(depth, seg), depth)  # segmentation

    def _lit(self) -> np.ndarray:
        depth, seg = self.backend.render(self.viewer)
        return self._mark_goal(lit_frame(depth, seg, self.viewer), depth)

    def _film(self) -> None:
        """The executor's frame hook (rgb_array_list): a frame every RENDER_EVERY updates."""
        self._film_calls += 1
        if self._film_calls % self.RENDER_EVERY == 0:
            self._frames.append(self._lit())

    def _mark_goal(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Dots where the object's surface would be at the goal pose (behind the table or the
        object itself they are hidden, as the goal is)."""
        goal = self.task.goal_pose(self.backend, self.episode)
        if goal is None:
            return rgb  # a task without a goal pose (LiftCube, PegInsertion, Door)
        if self._marker_model is None or len(self._marker_model) == 0:
            from sgmp_bench.objects import surface_points

            self._marker_model = surface_points(self.object, 300, np.random.default_rng(0))
        uv, z = project(goal.apply(self._marker_model), self.viewer)
        h, w = depth.shape
        px = np.round(uv).astype(int)
        ok = (z > 0) & (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        px, z = px[ok], z[ok]
        seen = depth[px[:, 1], px[:, 0]]
        front = (seen <= 0) | (z <= seen + 0.01)
        out = rgb.copy()
        out[px[front, 1], px[front, 0]] = (255, 0, 255)  # a colour no label has
        return out

    def _under_time_limit(self) -> bool:
        """Made by gymnasium.make, whose TimeLimit wrapper then truncates (at max_episode_steps:
        the task's horizon registered with its id, or the caller's); built directly, the env
        truncates at the task's episode_length itself. Under gymnasium a task_options
        episode_length would be overridden silently by the time limit, so it is refused."""
        if self.spec is None:
            return False
        if self._horizon_option is not None:
            raise ValueError(
                f"task_options episode_length={self._horizon_option} under gymnasium.make: there "
                f"the horizon is the time limit; pass max_episode_steps={self._horizon_option} "
                "to gymnasium.make instead"
            )
        return True

    def _last_obs_or_zeros(self) -> dict[str, np.ndarray]:
        return {k: np.zeros(s.shape, s.dtype) for k, s in self.observation_space.spaces.items()}

    # ---- for oracles and tests (privileged state) --------------------------------------------
    @property
    def cloud(self) -> PointCloud | None:
        return self._cloud

    def privileged(self) -> PrivilegedView:
        """What a scripted oracle may read: the episode, the goal now, every free object's true
        pose, the hand's commanded and measured poses, the grasped state (never the engine)."""
        poses = {o.name: object_pose(self.backend, o.name) for o in self.scene.objects}
        pose = poses.get(self.object.name)
        if pose is None:  # an articulation (Door) is not a free object
            pose = object_pose(self.backend, self.object.name)
        tcp, width = self.backend.hand_state()
        return PrivilegedView(
            task=self.task,
            episode=self.episode,
            goal=self.task.goal_pose(self.backend, self.episode),
            object_pose=pose,
            poses=poses,
            hand_command=self.executor.commanded_pose,
            hand_measured=np.asarray(tcp, float),
            width=float(width),
            grasped=self.grasped,
        )

    def close(self) -> None:
        if self.backend is not None:
            self.backend.close()
            self.backend = None


def make_env(
    task: str,
    backend: str,
    task_options: dict[str, Any] | None = None,
    observation: Any = None,
    randomize: RandomizeOptions | None = None,
    render_mode: str | None = None,
) -> SgmpEnv:
    """The env of `task` on `backend` as an experiment describes it: `observation` any object
    with camera_size, n_object_points, n_background_points, goal_flow and hand (a suite's
    `observation:` block; the env's defaults without one, and for what it lacks), `randomize`
    the randomisation to apply (None: none)."""
    obs = {}
    if observation is not None:
        keys = ("camera_size", "n_object_points", "n_background_points", "goal_flow", "hand")
        obs = {k: getattr(observation, k) for k in keys if hasattr(observation, k)}
    return SgmpEnv(
        task=task,
        backend=backend,
        task_options=dict(task_options or {}),
        randomize=randomize,
        render_mode=render_mode,
        **obs,
    )
