"""N training environments of one trial: in this process, or one worker process each.

`EnvPool(make_env, n, processes)` holds n envs built by `make_env` (in worker processes, a
picklable callable: a class, or functools.partial of a module-level function). `reset(i, seed)`
resets env i and returns (obs, info, post(obs)); `step(actions)` steps the envs named in
`actions` ({i: action}) at once -- in parallel when they live in worker processes -- and
returns their (obs, reward, terminated, truncated, info, post(obs)) by index. `post`
(`set_post`, picklable; None: nothing) runs where the env runs: the training loop's geometry of
each observation, so that N envs compute it on N cores. The envs are independent and each
episode depends only on its reset seed and its actions, so which process an env runs in changes
nothing in its results (tested). Workers run one torch thread and die with their parent.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from typing import Any


def _meta(env) -> tuple[int, dict[str, Any]]:
    """What the trial needs of its envs to build the agent: point count, the task's defaults."""
    task = getattr(env, "task", None)
    return env.n_points, task.agent_defaults() if task is not None else {}


def _run(env, cmd: str, arg: Any, post: Callable[[Any], Any] | None) -> tuple:
    out = env.reset(seed=arg) if cmd == "reset" else env.step(arg)
    return (*out, None if post is None else post(out[0]))


def _worker(conn, make_env: Callable[[], Any]) -> None:
    import os
    import signal

    from sgmp_bench.experiments.executor import _die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the trial's process handles Ctrl-C
    _die_with_parent(os.getppid())
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    env, post = None, None
    try:
        env = make_env()
        conn.send(("ok", _meta(env)))
        while True:
            cmd, arg = conn.recv()
            if cmd == "close":
                break
            if cmd == "post":
                post = arg
                conn.send(("ok", None))
                continue
            try:
                out = _run(env, cmd, arg, post)
            except Exception as exc:  # noqa: BLE001 - re-raised in the trial's process
                conn.send(("error", exc))
                continue
            conn.send(("ok", out))
    except (EOFError, KeyboardInterrupt):
        pass
    except Exception as exc:  # noqa: BLE001 - the env could not be built
        conn.send(("error", exc))
    finally:
        if env is not None:
            env.close()


class EnvPool:
    def __init__(self, make_env: Callable[[], Any], n: int, processes: bool = True):
        if n < 1:
            raise ValueError(f"a pool needs at least one env, got {n}")
        self.n = n
        self.processes = processes and n > 1
        self.post: Callable[[Any], Any] | None = None
        self._envs: list[Any] = []
        self._conns: list[Any] = []
        self._procs: list[Any] = []
        if not self.processes:
            self._envs = [make_env() for _ in range(n)]
            self.n_points, self.agent_defaults = _meta(self._envs[0])
            return
        try:
            pickle.dumps(make_env)
        except Exception as exc:
            raise ValueError(
                f"train.envs > 1 builds its envs in worker processes, and this env factory "
                f"cannot be sent to one ({type(exc).__name__}: {exc}); pass a class or a "
                "functools.partial of a module-level function"
            ) from None
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        for _ in range(n):
            here, there = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(there, make_env), daemon=True)
            proc.start()
            there.close()
            self._conns.append(here)
            self._procs.append(proc)
        metas = [self._receive(i) for i in range(n)]
        self.n_points, self.agent_defaults = metas[0]

    def _receive(self, i: int) -> Any:
        try:
            status, value = self._conns[i].recv()
        except EOFError:
            raise RuntimeError(
                f"training env {i}'s worker process died (exit code "
                f"{self._procs[i].exitcode}); resume the run with --resume"
            ) from None
        if status == "error":
            raise value
        return value

    def set_post(self, post: Callable[[Any], Any] | None) -> None:
        """What runs on each observation where its env runs, from now on."""
        if self.processes:
            pickle.dumps(post)
            for conn in self._conns:
                conn.send(("post", post))
            for i in range(self.n):
                self._receive(i)
        self.post = post

    def reset(self, i: int, seed: int):
        if not self.processes:
            return _run(self._envs[i], "reset", seed, self.post)
        self._conns[i].send(("reset", seed))
        return self._receive(i)

    def step(self, actions: dict[int, Any]) -> dict[int, Any]:
        if not self.processes:
            return {i: _run(self._envs[i], "step", a, self.post) for i, a in actions.items()}
        for i, a in actions.items():
            self._conns[i].send(("step", a))
        return {i: self._receive(i) for i in actions}

    def close(self) -> None:
        for env in self._envs:
            env.close()
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()
        self._envs, self._conns, self._procs = [], [], []
