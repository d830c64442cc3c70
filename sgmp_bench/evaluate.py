"""Running policies on backends: episodes.jsonl and summary.json for one suite.

Every finished episode is appended (and flushed) to episodes.jsonl, and summary.json is rewritten
atomically after every episode, so an interrupted run leaves what it finished readable. An
episode whose simulation blows up, or whose engine raises, is recorded as a failure with its
error, and the run goes on.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
import traceback
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sgmp_bench import __version__, registry
from sgmp_bench.stats import wilson_interval
from sgmp_bench.suite import Suite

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


def write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    os.replace(tmp, path)


def make_env(suite: Suite, backend: str):
    from sgmp_bench.env import SgmpEnv

    o = suite.observation
    return SgmpEnv(
        task=suite.task,
        backend=backend,
        task_options=dict(vars(suite.task_options)),
        camera_size=o.camera_size,
        n_object_points=o.n_object_points,
        n_background_points=o.n_background_points,
    )


def run_episode(env, policy, seed: int) -> dict[str, Any]:
    """One episode. Returns its record (success, return, steps, primitives, ...)."""
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    policy.reset(seed)
    ret, prims, step_wall, error = 0.0, [], 0.0, None
    steps = 0
    done = False
    while not done:
        action = policy.act(obs, env)
        t_step = time.perf_counter()
        obs, reward, terminated, truncated, info = env.step(action)
        step_wall += time.perf_counter() - t_step
        steps += 1
        ret += reward
        prims.append(info["primitive"] if info["invalid"] is None else f"{info['primitive']}!")
        error = info["sim_error"]
        done = terminated or truncated
    return {
        "seed": seed,
        "success": bool(info["success"]),
        "return": float(ret),
        # JSON has no NaN: an episode that blew up has no final distance
        "final_distance": float(info["distance"]) if np.isfinite(info["distance"]) else None,
        "steps": steps,
        "primitives": prims,
        "error": error,
        "step_wall_s": step_wall,
        "wall_s": time.perf_counter() - t0,
    }


@dataclass
class Cell:
    """Accumulated results of one (task, backend, policy) combination."""

    task: str
    backend: str
    policy: str
    train_backend: str | None = None
    records: list[dict[str, Any]] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        n = len(self.records)
        s = sum(r["success"] for r in self.records)
        steps = sum(r["steps"] for r in self.records)
        wall = sum(r["step_wall_s"] for r in self.records)
        lo, hi = wilson_interval(s, n)
        return {
            "task": self.task,
            "backend": self.backend,
            "policy": self.policy,
            "train_backend": self.train_backend,
            "episodes": n,
            "success_rate": s / n if n else 0.0,
            "success_ci95": [lo, hi],
            "mean_return": float(np.mean([r["return"] for r in self.records])) if n else 0.0,
            "primitive_steps_per_s": steps / wall if wall > 0 else 0.0,
            "errors": sum(r["error"] is not None for r in self.records),
        }


def default_out_dir(suite: Suite) -> Path:
    return Path("results") / suite.name / time.strftime("%Y%m%d-%H%M%S")


def run_suite(suite: Suite, out_dir: Path, progress: bool = True) -> dict[str, Any]:
    """Run every (backend, policy) of the suite; write the run folder; return the summary."""
    from tqdm import tqdm

    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "suite.yaml").write_text(yaml.safe_dump(suite.to_dict(), sort_keys=False))
    summary: dict[str, Any] = {
        "suite": suite.name,
        "version": __version__,
        "machine": machine_info(),
        "results": [],
    }
    cells: list[Cell] = []
    with open(out_dir / "episodes.jsonl", "w") as log:
        for backend in suite.backends:
            env = make_env(suite, backend)
            try:
                for pname in suite.policies:
                    policy = registry.resolve("policy", pname)(seed=suite.seed)
                    cell = Cell(suite.task, backend, pname)
                    cells.append(cell)
                    bar = tqdm(
                        range(suite.episodes),
                        desc=f"{backend}/{pname}",
                        disable=not progress,
                        file=sys.stderr,
                    )
                    for ep in bar:
                        seed = suite.seed + ep
                        try:
                            rec = run_episode(env, policy, seed)
                        except Exception as exc:  # an engine fault fails the episode, not the run
                            rec = {
                                "seed": seed,
                                "success": False,
                                "return": 0.0,
                                "final_distance": None,
                                "steps": 0,
                                "primitives": [],
                                "error": f"{type(exc).__name__}: {exc}",
                                "step_wall_s": 0.0,
                                "wall_s": 0.0,
                            }
                            traceback.print_exc(file=sys.stderr)
                        rec = {
                            "task": suite.task,
                            "backend": backend,
                            "policy": pname,
                            "train_backend": None,
                            **rec,
                        }
                        cell.records.append(rec)
                        log.write(json.dumps(rec) + "\n")
                        log.flush()
                        summary["results"] = [c.row() for c in cells]
                        write_json_atomic(out_dir / "summary.json", summary)
                        done = cell.row()
                        bar.set_postfix(success=f"{done['success_rate']:.2f}")
            finally:
                env.close()
    return summary
