"""Progress on stderr: tqdm bars on a terminal, plain lines elsewhere.

Plain lines are for logs, CI and the worker processes of parallel training (several processes'
bars on one terminal garble each other). `mode` is "auto" (a bar on a terminal, else lines),
"lines" or "off".
"""

from __future__ import annotations

import sys
import time
from typing import Any

MODES = ("auto", "lines", "off")


def stage(i: int, n: int, text: str) -> None:
    """The overall stage counter of a run: "[3/6] train pdqn seed 0"."""
    print(f"[{i}/{n}] {text}", file=sys.stderr, flush=True)


def bar(total: int, desc: str, mode: str = "auto", initial: int = 0, parts: int = 10):
    """A progress object with update(n), set_postfix(**kw) and close(), for `total` units; as
    lines, one at every 1/parts of the way and one at the end."""
    if mode not in MODES:
        raise ValueError(f"progress mode must be one of {MODES}, got {mode!r}")
    if mode == "off":
        return _Silent()
    if mode == "auto" and sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, initial=initial, desc=desc, file=sys.stderr)
    return _Lines(total, desc, initial, parts)


class _Silent:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **kw: Any) -> None:
        pass

    def close(self) -> None:
        pass


class _Lines:
    """One line at every 1/parts of the way and at the end, with the latest postfix."""

    def __init__(self, total: int, desc: str, initial: int = 0, parts: int = 10):
        self.total, self.desc, self.n = max(1, total), desc, initial
        self.parts = parts
        self.postfix = ""
        self.t0 = time.perf_counter()
        self.shown = self._part()
        self.closed = False

    def _part(self) -> int:
        return self.n * self.parts // self.total

    def _line(self) -> None:
        dt = time.perf_counter() - self.t0
        post = f", {self.postfix}" if self.postfix else ""
        print(f"{self.desc}: {self.n}/{self.total} ({dt:.0f} s{post})", file=sys.stderr, flush=True)

    def update(self, n: int = 1) -> None:
        self.n += n
        if self._part() > self.shown:
            self.shown = self._part()
            if self.n < self.total:
                self._line()

    def set_postfix(self, **kw: Any) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in kw.items())

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._line()
