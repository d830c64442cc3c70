"""Reset seeds, owned in one place: every episode the harness runs draws its seed here.

Four purposes, four disjoint blocks of the non-negative integers (numpy and gymnasium take seeds
of any size):

  evaluation     the final, held-out evaluation: seeds suite.seed, suite.seed + 1, ... (block 0,
                 so a suite's `seed: 0` means episodes 0, 1, 2, ... as it always has)
  training       a trial's training episodes, one stream per training seed
  validation     the in-training evaluation (the learning curve), train.eval_seed + j
  demonstration  the oracle's demonstration episodes, one stream per `train.demos.seed`

A seed is block << 64 | stream << 32 | index, with stream and index below 2**32: two purposes
never share a seed, nor two streams of one purpose, whatever the suite says. Change `SCHEME`
whenever the mapping changes: it is part of every trial's fingerprint, so a run folder trained
on other seeds is refused rather than resumed on these.
"""

from __future__ import annotations

from typing import Literal

Purpose = Literal["evaluation", "training", "validation", "demonstration"]
PURPOSES: tuple[Purpose, ...] = ("evaluation", "training", "validation", "demonstration")
SCHEME = "block<<64|stream<<32|index"
LIMIT = 2**32  # streams and indices lie in [0, LIMIT)


def episode_seed(purpose: Purpose, index: int, stream: int = 0) -> int:
    """The reset seed of episode `index` of `stream` (a training or demonstration seed; 0 for
    the evaluations) of `purpose`."""
    if purpose not in PURPOSES:
        raise ValueError(f"unknown seed purpose {purpose!r}; have {list(PURPOSES)}")
    for name, v in (("index", index), ("stream", stream)):
        if not 0 <= int(v) < LIMIT:
            raise ValueError(f"episode seed {name} {v} outside [0, 2**32)")
    if purpose == "evaluation" and stream:
        raise ValueError("the final evaluation has one stream (0); offset it with suite.seed")
    return PURPOSES.index(purpose) << 64 | int(stream) << 32 | int(index)


def purpose_of(seed: int) -> tuple[Purpose, int, int]:
    """(purpose, stream, index) of a seed `episode_seed` made (the inverse)."""
    block, rest = divmod(int(seed), 2**64)
    if not 0 <= block < len(PURPOSES):
        raise ValueError(f"{seed} is no episode seed of this scheme")
    stream, index = divmod(rest, LIMIT)
    return PURPOSES[block], stream, index
