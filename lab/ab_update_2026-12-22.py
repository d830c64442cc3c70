"""In-process interleaved A/B of one update at the `cpu` size, batch 64, 64 + 192 points: the
code before the 2026-12-22 change (a309f94's PointNet2.forward, the twin critics' heads one by one,
HACMan-logit's actor head on every point) against the current code, alternating every round.
Run from the repository root on one core:
  OMP_NUM_THREADS=1 taskset -c 1 .venv/bin/python lab/ab_update_2026-12-22.py \
      hacman_pp,pdqn,hacman_logit 16
Prints the median milliseconds per update (process time) of each arm and their ratio."""
import importlib.util, subprocess, sys, tempfile, time, json, numpy as np, torch
torch.set_num_threads(1)
sys.path.insert(0, ".")
from policies import networks, hacman_pp, hacman_logit
from policies.common import K
from sgmp_bench.experiments.training import make_agent
from sgmp_bench.toy import ToyPointEnv
from tests.conftest import filled_buffer
OLD_FILE = tempfile.NamedTemporaryFile("w", suffix=".py", delete=False)
OLD_FILE.write(subprocess.run(["git", "show", "a309f94:policies/networks.py"], check=True,
                              capture_output=True, text=True).stdout)
OLD_FILE.close()
spec = importlib.util.spec_from_file_location("old_networks", OLD_FILE.name)
old = importlib.util.module_from_spec(spec); sys.modules["old_networks"] = old; spec.loader.exec_module(old)
NEW = {"fwd": networks.PointNet2.forward, "qmin": hacman_pp.CriticMap.q_min,
       "lqmin": hacman_logit.PointCritic.q_min, "lobj": hacman_logit.HacmanLogit.actor_objective}
def old_qmin(self, k, f, a, twins=(0, 1)):
    q = self.q(twins[0], k, f, a)
    for t in twins[1:]:
        q = torch.minimum(q, self.q(t, k, f, a))
    return q
def old_lqmin(self, f, a):
    return torch.minimum(self.q(f, a, 0), self.q(f, a, 1))
def old_lobj(self, b):
    rows = torch.arange(len(b.i))
    with torch.no_grad():
        fi = self.critic.features(b.obs)[rows, b.i]
    return self.critic.q(fi, self.actor(b.obs)[rows, b.i], 0)
OLD = {"fwd": old.PointNet2.forward, "qmin": old_qmin, "lqmin": old_lqmin, "lobj": old_lobj}
def use(d):
    networks.PointNet2.forward = d["fwd"]; hacman_pp.CriticMap.q_min = d["qmin"]
    hacman_logit.PointCritic.q_min = d["lqmin"]; hacman_logit.HacmanLogit.actor_objective = d["lobj"]
out = {}
for name in sys.argv[1].split(","):
    env = ToyPointEnv(64, 192)
    agent = make_agent(name, env.n_points, {"net": "cpu", "batch_size": 64}, seed=0)
    buf = filled_buffer(agent, env, n=70, capacity=128)
    buf.store["obs_valid"][: buf.size : 2] = np.array([0, 0, 1, 1, 1], bool)
    buf.store["next_valid"][1 : buf.size : 2] = np.array([0, 0, 1, 1, 1], bool)
    batches = [buf.sample(64, np.random.default_rng(i), agent.device) for i in range(4)]
    n = agent.hp.actor_update_interval
    t = {"before": [], "after": []}
    for r in range(int(sys.argv[2]) if len(sys.argv) > 2 else 12):
        for label, d in (("before", OLD), ("after", NEW)) if r % 2 == 0 else (("after", NEW), ("before", OLD)):
            use(d)
            for g in batches:  # fresh batches: no cached interpolation matrices from the other arm
                for ob in (g.obs, g.next_obs):
                    for key in [k for k in ob.geom if k.startswith("m")]:
                        del ob.geom[key]
            s = time.process_time()
            for j in range(n):
                agent.update(batches[j % len(batches)])
            t[label].append((time.process_time() - s) / n * 1e3)
    out[name] = {k: round(float(np.median(v)), 1) for k, v in t.items()}
    out[name]["ratio"] = round(out[name]["after"] / out[name]["before"], 3)
print(json.dumps(out))
