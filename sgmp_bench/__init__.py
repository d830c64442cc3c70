"""sgmp_bench: a cross-simulator benchmark for spatially-grounded motion primitives (HACMan++).

Importing this package registers the gymnasium ids; it imports no simulator and no torch.
"""

from __future__ import annotations

import gymnasium

__version__ = "0.1.0"

if "sgmp/DoubleBin-v0" not in gymnasium.registry:
    gymnasium.register(
        id="sgmp/DoubleBin-v0",
        entry_point="sgmp_bench.env:SgmpEnv",
        kwargs={"task": "DoubleBin-v0"},
        disable_env_checker=False,
    )
