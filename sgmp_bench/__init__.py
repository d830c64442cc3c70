"""sgmp_bench: a cross-simulator benchmark for spatially-grounded motion primitives (HACMan++).

Importing this package registers the gymnasium ids; it imports no simulator and no torch.
"""

from __future__ import annotations

import gymnasium

__version__ = "0.1.0"

TASK_IDS = (
    "DoubleBin-v0",
    "LiftCube-v0",
    "StackCube-v0",
    "PegInsertion-v0",
    "PickPlace-v0",
    "Door-v0",
)

for _task in TASK_IDS:  # sgmp/<task id>, e.g. gymnasium.make("sgmp/Door-v0", backend="sapien")
    if f"sgmp/{_task}" not in gymnasium.registry:
        gymnasium.register(
            id=f"sgmp/{_task}",
            entry_point="sgmp_bench.env:SgmpEnv",
            kwargs={"task": _task},
            disable_env_checker=False,
        )
