"""sgmp_bench: a cross-simulator benchmark for spatially-grounded motion primitives (HACMan++).

Importing this package registers the gymnasium ids; it imports no simulator and no torch.
"""

from __future__ import annotations

import gymnasium

from sgmp_bench import registry  # plain dicts of names; imports nothing further

__version__ = "0.1.0"

TASK_IDS = tuple(registry.TASKS)  # the gymnasium ids are the task registry's names

for _task in TASK_IDS:  # sgmp/<task id>, e.g. gymnasium.make("sgmp/Door-v0", backend="sapien")
    if f"sgmp/{_task}" not in gymnasium.registry:
        gymnasium.register(
            id=f"sgmp/{_task}",
            entry_point="sgmp_bench.env:SgmpEnv",
            kwargs={"task": _task},
            max_episode_steps=registry.TASKS[_task].horizon,
            disable_env_checker=False,
        )
