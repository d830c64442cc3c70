"""Can a critic tell good LiftCube grasp points from bad ones? A supervised probe.

Collects `--grasps` random grasps on MuJoCo LiftCube-v0 (a uniformly drawn object point, random
yaw; 64 + 192 points), labels each by whether the cube is held afterwards, fits HACMan++'s critic
(backbone + grasp head, `--norm`) to the label by regression for `--updates` steps of batch 32,
and reports the held-out AUC (last 300 grasps), next to a two-layer MLP on four object-centred
features of the chosen point (its offset from the object points' centroid and its height).
A scripted control (the top-face point nearest the centre, then move_delta up) succeeds in
every episode, a random object point in about half, so the label is a function of the point.
Usage: python scripts/grasp_point_probe.py [--grasps 1800] [--norm batch] [--updates 2000]
       [--cache grasps.npz]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from lift_diagnostic import good_points  # scripts/ is on the path when run as a script


def auc(score: np.ndarray, label: np.ndarray) -> float:
    pos, neg = score[label > 0.5], score[label < 0.5]
    return float((pos[:, None] > neg[None]).mean())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--grasps", type=int, default=1800)
    ap.add_argument("--norm", default="batch")
    ap.add_argument("--updates", type=int, default=2000)
    ap.add_argument(
        "--n-background", type=int, default=None, help="keep only this many background points"
    )
    ap.add_argument("--cache", help="npz of collected grasps: read if it exists, else written")
    args = ap.parse_args()
    import torch

    from policies.common import obs_arrays, to_obs_batch
    from policies.networks import NET_SIZES
    from sgmp_bench.env import SgmpEnv
    from sgmp_bench.experiments.training import make_agent

    torch.set_num_threads(1)
    rng = np.random.default_rng(1)
    keys = ("points", "mask", "goal_flow", "valid_primitives")
    if args.cache and Path(args.cache).exists():
        with np.load(args.cache) as f:  # each f[k] decompresses the whole array: once
            z = {k: f[k] for k in f.files}
        raw = [
            ({k: z[k][j] for k in keys}, int(z["point"][j]), z["params"][j], float(z["held"][j]))
            for j in range(len(z["held"]))
        ]
    else:
        env = SgmpEnv(
            "LiftCube-v0", "mujoco", camera_size=128, n_object_points=64, n_background_points=192
        )
        raw = []
        for j in range(args.grasps):
            obs, _ = env.reset(seed=500_000 + j)
            i = int(rng.choice(np.flatnonzero(obs["mask"] > 0.5)))
            p = np.zeros(5, np.float32)
            p[:2] = rng.uniform(-1, 1, 2)
            nxt, *_ = env.step({"primitive": 1, "point": i, "params": p})
            raw.append(({k: obs[k] for k in keys}, i, p, float(nxt["valid_primitives"][2])))
        env.close()
        if args.cache:
            np.savez_compressed(
                args.cache,
                **{k: np.stack([r[0][k] for r in raw]) for k in keys},
                point=np.array([r[1] for r in raw]),
                params=np.stack([r[2] for r in raw]),
                held=np.array([r[3] for r in raw]),
            )
    if args.n_background is not None:  # points are object first, then background
        for r in raw:
            n_obj = int((r[0]["mask"] > 0.5).sum())
            assert r[1] < n_obj and (r[0]["mask"][:n_obj] > 0.5).all()
            keep = n_obj + args.n_background
            for k in ("points", "mask", "goal_flow"):
                r[0][k] = r[0][k][:keep]
    rows = [(obs_arrays(o, NET_SIZES["cpu"]), i, p, y) for o, i, p, y in raw]
    n_test = min(300, len(rows) // 4)
    train, test = rows[:-n_test], rows[-n_test:]
    print(f"{len(rows)} grasps, held {np.mean([r[3] for r in rows]):.2f}")

    agent = make_agent("hacman_pp", 256, {"norm": args.norm}, seed=0)

    def batch(rs):
        ob = to_obs_batch({k: np.stack([r[0][k] for r in rs]) for k in rs[0][0]}, agent.device)
        k = torch.ones(len(rs), dtype=torch.long)
        i = torch.tensor([r[1] for r in rs])
        cont = torch.tensor(np.stack([r[2] for r in rs]))
        return ob, k, i, cont, torch.tensor([r[3] for r in rs])

    opt = torch.optim.Adam(agent.critic.parameters(), lr=3e-4)
    agent.critic.train()
    for _ in range(args.updates):
        ob, k, i, cont, y = batch([train[j] for j in rng.integers(0, len(train), 32)])
        q1, q2 = agent.q_taken(ob, k, i, cont)
        loss = ((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    agent.critic.eval()
    with torch.no_grad():
        scores = {}
        for name, rs in (("train", train[:300]), ("test", test)):
            ob, k, i, cont, y = batch(rs)
            scores[name] = auc(agent.q_taken(ob, k, i, cont)[0].numpy(), y.numpy())
        # the policy's question: is the critic's best object point a good one?
        good, chance = [], []
        for r in test:
            pts, m = r[0]["pos"].astype(np.float32), r[0]["is_obj"]
            obj = np.flatnonzero(m)
            ob = to_obs_batch({key: v[None] for key, v in r[0].items()}, agent.device)
            f = agent.critic.features(ob)[0, torch.tensor(obj)]  # one backbone pass per cloud
            params = torch.tensor(np.repeat(r[2][None], len(obj), 0))
            q = agent.critic.q(0, 1, f, params).numpy()  # critic 0, grasp, as q_taken's first
            ok = good_points(pts, m)
            good.append(bool(ok[obj[int(q.argmax())]]))
            chance.append(ok[obj].mean())
    print(
        f"critic (norm {args.norm}): train AUC {scores['train']:.3f}, test AUC {scores['test']:.3f}"
        f", best point good in {np.mean(good):.2f} of test clouds (a random object point"
        f" {np.mean(chance):.2f})"
    )

    def feats(r):
        pts, m = r[0]["pos"].astype(np.float32), r[0]["is_obj"]
        return np.r_[pts[r[1]] - pts[m].mean(0), pts[r[1]][2]] * 10

    x = torch.tensor(np.array([feats(r) for r in rows]))
    y = torch.tensor([r[3] for r in rows], dtype=torch.float32)
    net = torch.nn.Sequential(
        torch.nn.Linear(4, 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, 1),
    )
    mopt = torch.optim.Adam(net.parameters(), 1e-3)
    for _ in range(3000):
        j = rng.integers(0, len(train), 64)
        loss = ((net(x[j])[:, 0] - y[j]) ** 2).mean()
        mopt.zero_grad()
        loss.backward()
        mopt.step()
    with torch.no_grad():
        s = net(x[-n_test:])[:, 0].numpy()
    print(f"object-centred 4-feature MLP: test AUC {auc(s, y[-n_test:].numpy()):.3f}")


if __name__ == "__main__":
    main()
