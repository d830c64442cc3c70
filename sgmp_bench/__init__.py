"""sgmp_bench: a cross-simulator benchmark for spatially-grounded motion primitives (HACMan++).

Importing this package registers the gymnasium ids and imports the plugin modules named in
$SGMP_BENCH_PLUGINS (see `registry.load_plugins`); it imports no simulator and no torch.
"""

from __future__ import annotations

from sgmp_bench import registry  # plain dicts of names (and the gymnasium ids of the tasks)

__version__ = "0.1.0"

TASK_IDS = tuple(registry.TASKS)  # sgmp/<task id>, e.g. gymnasium.make("sgmp/Door-v0")

registry.load_plugins()
