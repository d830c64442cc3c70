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
import signal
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
        from concurrent.futures.process import BrokenProcessPool

        ctx = mp.get_context("spawn")
        stop = ctx.Event()  # set on an interruption: queued jobs then do not start
        with ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=_init_worker, initargs=(stop,)
        ) as pool:
            futures = [pool.submit(_call, fn, *job) for job in jobs]
            try:
                _stop_on_interrupt(futures, stop)
            except KeyboardInterrupt:
                # this process was interrupted (SIGINT, or SIGTERM turned into one by the command
                # line): no new job starts, and the running ones are asked to stop (a training
                # trial checkpoints first); then their results are collected as usual
                stop.set()
                for f in futures:
                    f.cancel()
                for proc in list(getattr(pool, "_processes", {}).values()):
                    if proc.is_alive():
                        os.kill(proc.pid, signal.SIGTERM)
                _wait_all(futures)
                raise
            try:
                return _collect([f.result for f in futures])
            except BrokenProcessPool as exc:
                from sgmp_bench.experiments.rundir import RunError

                raise RunError(
                    f"a worker process died ({exc}): killed by a signal or by the "
                    "out-of-memory killer; what was finished and checkpointed is kept: "
                    "continue with --resume (fewer `workers` if memory ran out)"
                ) from None
    return [fn(*job) for job in jobs]


_STOP = None  # in a worker process: the pool's stop event


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _init_worker(stop) -> None:
    """A worker stops on SIGTERM as on Ctrl-C (a training trial checkpoints first: it installs
    its own handler while it runs), does not start a job once the run is interrupted, and dies
    with the process that started it (a SIGKILLed run leaves no worker behind, beside a later
    --resume and outside the run folder's lock)."""
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGTERM, _interrupt)
    _die_with_parent(os.getppid())


def _die_with_parent(parent: int) -> None:
    """Linux: the kernel sends SIGKILL when the parent dies (prctl PR_SET_PDEATHSIG); elsewhere
    a daemon thread polls the parent's pid once a second."""
    import sys

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(1, signal.SIGKILL, 0, 0, 0) == 0:  # 1: PR_SET_PDEATHSIG
                if os.getppid() != parent:  # the parent died before the call
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="die-with-parent").start()


def _call(fn: Callable[..., Any], *job: Any) -> Any:
    if _STOP is not None and _STOP.is_set():
        raise KeyboardInterrupt("not started: the run was interrupted")
    return fn(*job)


def _stop_on_interrupt(futures, stop) -> None:
    """Wait for the jobs; once one ends by an interruption (a worker's KeyboardInterrupt, e.g. a
    training trial stopped by SIGINT), no other job starts: those not started are cancelled."""
    from concurrent.futures import FIRST_EXCEPTION, wait

    pending = set(futures)
    while pending:
        done, pending = wait(pending, return_when=FIRST_EXCEPTION)
        if any(not f.cancelled() and isinstance(f.exception(), KeyboardInterrupt) for f in done):
            stop.set()
            for f in pending:
                f.cancel()
            _wait_all(futures)
            return


def _wait_all(futures) -> None:
    from concurrent.futures import wait

    wait([f for f in futures if not f.cancelled()])


def _collect(getters: list[Callable[[], Any]]) -> list[Any]:
    """Wait for every job, then re-raise the first failure (so no job is left running); an
    interruption comes before other failures, and cancelled jobs are interruptions too."""
    from concurrent.futures import CancelledError

    results, first_error = [], None
    for get in getters:
        try:
            results.append(get())
        except CancelledError:
            results.append(None)
            if not isinstance(first_error, KeyboardInterrupt):
                first_error = KeyboardInterrupt("cancelled after an interruption")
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
