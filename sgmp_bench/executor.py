"""Running independent jobs (training trials, evaluation cells): in this process, in local
worker processes, or on Ray.

`run_jobs(fn, jobs, executor, workers)` calls `fn(*job)` for every job and returns the results in
job order. 'local' uses a spawn-context process pool when `workers` > 1 (each job then owns a
process: engines and torch threads do not share state), and runs in this process otherwise.
'ray' submits each job as a Ray task needing one CPU; it joins a running cluster when
RAY_ADDRESS is set (or `ray.init` was called before) and otherwise starts a local Ray instance
with `workers` CPUs. A job's exception is re-raised here, after the other jobs were collected.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any


def run_jobs(
    fn: Callable[..., Any], jobs: Sequence[tuple], executor: str = "local", workers: int = 1
) -> list[Any]:
    if executor not in ("local", "ray"):
        raise ValueError(f"executor must be 'local' or 'ray', got {executor!r}")
    if not jobs:
        return []
    if executor == "ray":
        return _ray(fn, jobs, workers)
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(fn, *job) for job in jobs]
            return _collect([f.result for f in futures])
    return [fn(*job) for job in jobs]


def _collect(getters: list[Callable[[], Any]]) -> list[Any]:
    """Wait for every job, then re-raise the first failure (so no job is left running)."""
    results, first_error = [], None
    for get in getters:
        try:
            results.append(get())
        except BaseException as exc:  # noqa: BLE001 - re-raised below
            results.append(None)
            first_error = first_error or exc
    if first_error is not None:
        raise first_error
    return results


def _ray(fn: Callable[..., Any], jobs: Sequence[tuple], workers: int) -> list[Any]:
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError(
            "executor: ray needs the ray package: pip install 'ray==2.60.0' "
            "(or `make venv`, which installs the dev extra)"
        ) from exc
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if not os.environ.get("RAY_ADDRESS"):
            kw["num_cpus"] = max(1, workers)
        os.environ.setdefault("RAY_AUTH_MODE", "disabled")  # a local instance needs no token
        ray.init(**kw)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        refs = [task.remote(*job) for job in jobs]
        return _collect([lambda r=r: ray.get(r) for r in refs])
    finally:
        if started:
            ray.shutdown()
