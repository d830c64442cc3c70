"""Episodes: one policy on one env, one record per episode.

`run_episode` is the one episode runner (training's held-out evaluation uses it too): an
exception raised by the engine during a step ends that episode as a failure with its error, and
the run goes on; what would fail every episode -- a reset or a policy that raises -- is a
RunError (exit 2) naming the seed. `machine_info` is what every summary records about the machine.
"""

from __future__ import annotations

import os
import platform
import sys
import time
import traceback
from importlib import metadata
from typing import Any

import numpy as np

from sgmp_bench.experiments.rundir import RunError

_VERSIONED = ("numpy", "mujoco", "pybullet", "sapien", "torch", "gymnasium", "open3d")


def machine_info() -> dict[str, Any]:
    versions = {}
    for pkg in _VERSIONED:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "packages": versions,
    }


def run_episode(env, policy, seed: int) -> dict[str, Any]:
    """One episode. Returns its record (success, return, steps, primitives, ...). An exception
    raised by the engine during a step ends the episode as a failure (its error recorded); one
    raised by the reset or by the policy is a RunError: it would fail every episode."""
    from sgmp_bench.backend import SimulationError
    from sgmp_bench.env import InvalidAction

    t0 = time.perf_counter()
    try:
        obs, info = env.reset(seed=seed)
    except SimulationError as exc:  # the engine blew up while settling the scene
        return _failed(seed, exc, t0)
    except Exception as exc:
        raise RunError(f"reset(seed={seed}) failed: {type(exc).__name__}: {exc}") from exc
    randomization = info.get("randomization")
    obj = {"object": info.get("object"), "category": info.get("category")}
    registrations = [info["registration"]] if "registration" in info else []
    policy.reset(seed)
    ret, prims, step_wall, error, off_table = 0.0, [], 0.0, None, None
    steps = 0
    done = False
    while not done:
        try:
            action = policy.act(obs, env)
        except SystemExit as exc:  # a policy's sys.exit would end the run without its summary
            raise RunError(
                f"policy {getattr(policy, 'name', policy)!r} called sys.exit({exc.code!r}) "
                f"while acting (episode seed {seed}, step {steps}); a policy returns actions"
            ) from None
        except Exception as exc:
            raise RunError(
                f"policy {getattr(policy, 'name', policy)!r} failed to act (episode seed {seed}, "
                f"step {steps}): {type(exc).__name__}: {exc}"
            ) from exc
        t_step = time.perf_counter()
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except InvalidAction as exc:  # the policy's fault: it would fail every episode
            base = getattr(env, "unwrapped", env)
            task = getattr(getattr(base, "task", None), "id", "?")
            where = f"{task}/{getattr(base, 'backend_name', '?')}"
            raise RunError(
                f"policy {getattr(policy, 'name', policy)!r} gave a malformed action on {where} "
                f"(episode seed {seed}, step {steps}): {exc}"
            ) from exc
        except Exception as exc:  # an engine fault fails the episode, not the run
            traceback.print_exc(file=sys.stderr)
            rec = _failed(seed, exc, t0)
            rec.update(steps=steps + 1, primitives=prims, **obj, **{"return": float(ret)})
            return rec
        step_wall += time.perf_counter() - t_step
        steps += 1
        ret += reward
        prims.append(info["primitive"] if info["invalid"] is None else f"{info['primitive']}!")
        error = info["sim_error"]
        off_table = info.get("off_table")
        if "registration" in info:
            registrations.append(info["registration"])
        done = terminated or truncated
    return {
        "seed": seed,
        **obj,
        "success": bool(info["success"]),
        "return": float(ret),
        # JSON has no NaN: an episode that blew up has no final distance
        "final_distance": float(info["distance"]) if np.isfinite(info["distance"]) else None,
        "steps": steps,
        "primitives": prims,
        "error": error,
        **({"off_table": off_table} if off_table else {}),
        "step_wall_s": step_wall,
        "wall_s": time.perf_counter() - t0,
        **({"randomization": randomization} if randomization else {}),
        **({"registration": registrations} if registrations else {}),
    }


def _failed(seed: int, exc: BaseException, t0: float) -> dict[str, Any]:
    """The record of an episode ended by an engine fault."""
    return {
        "seed": seed,
        "success": False,
        "return": 0.0,
        "final_distance": None,
        "steps": 0,
        "primitives": [],
        "error": f"{type(exc).__name__}: {exc}",
        "step_wall_s": 0.0,
        "wall_s": time.perf_counter() - t0,
    }
