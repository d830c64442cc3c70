"""How firmly each engine holds a grasped LiftCube cube (the probe behind README's note on the
transfer gap; `sgmp_bench.experiments.parity.grasp_hold`). For grasp yaws 0-45 degrees off the
cube's faces and grasp points 0 or 1 cm off its centre, 4 resets each (seeds 100-103): grasp,
then one move_delta -- straight up, or up with a sideways move and a 0.8 rad turn (`--turn`) --
and count successes (cube centre >= 0.2 m).

    python scripts/grasp_hold_probe.py [--turn]
"""

from __future__ import annotations

import argparse

from sgmp_bench.experiments.parity import grasp_hold


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turn", action="store_true", help="lift with a sideways move and a turn")
    args = ap.parse_args()
    for backend in ("mujoco", "pybullet", "sapien"):
        rows = grasp_hold(backend, turn=args.turn)
        total = sum(h for _, _, h in rows)
        cells = " ".join(f"{d}deg/{int(o * 100)}cm:{h}/4" for d, o, h in rows)
        print(f"{backend}: {total}/{4 * len(rows)}  {cells}", flush=True)


if __name__ == "__main__":
    main()
