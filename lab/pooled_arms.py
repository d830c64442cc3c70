"""Per training seed and pooled over seeds: an arm's final held-out success against its own
BC initialisation on the same episodes (McNemar's exact test on the discordant episodes,
pooled as one test over every seed's pairs).

    PYTHONPATH=. python lab/pooled_arms.py ARM SEED:BC_RUN:ARM_RUN [SEED:BC_RUN:ARM_RUN ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

from lab.arms_table import finals
from sgmp_bench.experiments.stats import mcnemar


def main() -> None:
    name, specs = sys.argv[1], sys.argv[2:]
    a_all, b_all = [], []
    print(f"| {name} | seed | BC | arm | lost / gained | arm - BC [95%] | McNemar p |")
    print("|---|---|---|---|---|---|---|")
    for spec in specs:
        seed, bc_run, arm_run = spec.split(":")
        bc, arm = finals(Path(bc_run), int(seed)), finals(Path(arm_run), int(seed))
        keys = sorted(set(bc) & set(arm))
        a, b = [bc[k] for k in keys], [arm[k] for k in keys]
        a_all += a
        b_all += b
        m = mcnemar(a, b)
        print(
            f"| | {seed} | {sum(a) / len(a):.2f} | {sum(b) / len(b):.2f} | {m['a_only']} / "
            f"{m['b_only']} | {m['difference']:+.2f} [{m['ci'][0]:+.2f}, {m['ci'][1]:+.2f}] | "
            f"{m['p_value']:.3f} |"
        )
    m = mcnemar(a_all, b_all)
    print(
        f"| | pooled | {sum(a_all) / len(a_all):.3f} | {sum(b_all) / len(b_all):.3f} | "
        f"{m['a_only']} / {m['b_only']} | {m['difference']:+.3f} [{m['ci'][0]:+.3f}, "
        f"{m['ci'][1]:+.3f}] | {m['p_value']:.3f} |"
    )


if __name__ == "__main__":
    main()
