"""sgmp_bench: a cross-simulator benchmark for spatially-grounded motion primitives (HACMan++).

Importing this package registers the gymnasium ids and imports the plugin modules named in
$SGMP_BENCH_PLUGINS (see `registry.load_plugins`); it imports no simulator and no torch.

The Python API (sgmp_bench.trained; torch is imported when it is first used):
    agent = sgmp_bench.train("suites/learning-lift.yaml", seed=0)   # or sgmp_bench.load(folder)
    action = agent.predict(obs)
    sgmp_bench.evaluate(agent, agent.make_env("sapien"), n_episodes=10)
"""

from __future__ import annotations

from sgmp_bench import registry  # plain dicts of names (and the gymnasium ids of the tasks)

__version__ = "0.1.0"

TASK_IDS = tuple(registry.TASKS)  # sgmp/<task id>, e.g. gymnasium.make("sgmp/Door-v0")

registry.load_plugins()


_API = ("train", "load", "evaluate", "list_agents", "TrainedAgent")


def __getattr__(name: str):
    if name in _API:
        from sgmp_bench import trained

        return getattr(trained, name)
    raise AttributeError(f"module 'sgmp_bench' has no attribute {name!r}")
