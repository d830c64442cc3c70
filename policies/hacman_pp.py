"""HACMan++: the hybrid actor-critic map (the paper's method).

Actor map: a segmentation PointNet++ gives per-point actor features; one MLP per primitive maps
them to that primitive's parameters, a_m[i, k] in (-1, 1)^5 (the dimensions a primitive does not
read are 0). Critic map: a second PointNet++ gives per-point critic features f_i; per primitive,
an MLP on [f_i, a_m[i, k]] gives Q[i, k] (two critics, TD3). Each primitive is evaluated only on
the points it can be grounded on (object primitives on the object points, move_to on the
background, move_delta and open_gripper on one entry), so inadmissible pairs cost nothing.

Training samples (k, i) from softmax(Q / beta - log n_k) (primitive-first, see policies.common)
with epsilon-greedy exploration drawn primitive-first too, and Gaussian noise on the parameters;
evaluation takes the argmax. The TD target is the expectation of the target critics' minimum
under that softmax over the next observation's admissible pairs. The actor loss is -Q at the
replayed (point, primitive) (`actor_weighting: replayed`, the authors' code), or averaged over all
admissible pairs (`mean`), or weighted by the acting softmax (`policy`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from policies.common import (
    FLOW,
    N_FEATS,
    NOWHERE,
    PARAM_MASK,
    K,
    ObsBatch,
    TD3Agent,
    canonical_params,
    count_prior,
    far_from,
    grounded_slices,
    margin_gap,
    masked_mse,
    masked_softmax_expectation,
    n_object_points,
    obs_arrays,
    pair_mask,
    pair_mask_np,
    sample_masked,
    single,
    take_rows,
    to_obs_batch,
    uniform_pair,
    yaw_indices,
)
from policies.networks import PointNet2, Squash, min_of_heads, mlp
from sgmp_bench.primitives import PARAM_DIM


class ActorMap(nn.Module):
    def __init__(self, cfg, norm: str):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg, norm, FLOW)
        self.heads = nn.ModuleList(
            [mlp((cfg.point_dim, *cfg.heads, PARAM_DIM), last_act=False) for _ in range(K)]
        )
        self.squash = nn.ModuleList(
            [
                Squash(torch.tensor(PARAM_MASK[k], dtype=torch.float32), yaw_indices(0, 0, [k]))
                for k in range(K)
            ]
        )

    def features(self, ob: ObsBatch) -> torch.Tensor:
        return self.backbone(ob.pos, ob.feats, ob.geom)[0]

    def head(self, k: int, f: torch.Tensor) -> torch.Tensor:
        """Primitive k's parameters at features f (..., D) -> (..., 5)."""
        return self.squash[k](self.heads[k](f))

    def forward(self, ob: ObsBatch) -> torch.Tensor:
        """The full actor map (B, N, K, 5)."""
        f = self.features(ob)
        return torch.stack([self.head(k, f) for k in range(K)], -2)


class CriticMap(nn.Module):
    """Per-point critic features and, per critic of the twin, one MLP per primitive."""

    def __init__(self, cfg, norm: str):
        super().__init__()
        self.backbone = PointNet2(N_FEATS, cfg, norm, FLOW)
        d = cfg.point_dim + PARAM_DIM
        self.heads = nn.ModuleList(
            [
                nn.ModuleList([mlp((d, *cfg.heads, 1), last_act=False) for _ in range(K)])
                for _ in range(2)
            ]
        )

    def features(self, ob: ObsBatch) -> torch.Tensor:
        return self.backbone(ob.pos, ob.feats, ob.geom)[0]

    def q(self, twin: int, k: int, f: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Q of primitive k, critic `twin`: f (..., D), a (..., 5) -> (...)."""
        return self.heads[twin][k](torch.cat([f, a], -1))[..., 0]

    def q_min(self, k: int, f: torch.Tensor, a: torch.Tensor, twins=(0, 1)) -> torch.Tensor:
        """The minimum over `twins` of primitive k's Q: f (..., D), a (..., 5) -> (...)."""
        return min_of_heads([self.heads[t][k] for t in twins], torch.cat([f, a], -1))

    def q_all(self, twin: int, f: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """Every primitive's Q at one action per row: f (..., D), a (..., 5) -> (..., K)."""
        x = torch.cat([f, a], -1)
        return torch.cat([h(x) for h in self.heads[twin]], -1)

    def q_map(self, f: torch.Tensor, params: torch.Tensor, twin: int) -> torch.Tensor:
        """The full critic map: f (B, N, D), params (B, N, K, 5) -> Q (B, N, K)."""
        return torch.stack([self.q(twin, k, f, params[..., k, :]) for k in range(K)], -1)


class HacmanPP(TD3Agent):
    name = "hacman_pp"
    cont_dim = PARAM_DIM

    def build(self) -> None:
        self.actor = ActorMap(self.cfg, self.hp.norm)
        self.critic = CriticMap(self.cfg, self.hp.norm)
        self.param_mask = torch.tensor(PARAM_MASK, dtype=torch.float32, device=self.device)

    # ---- the grounded critic map -------------------------------------------------------------
    def grounded_q(
        self, actor: ActorMap, critic: CriticMap, ob: ObsBatch, smooth: bool, twins=(0,)
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Q (B, N, K) (the minimum over `twins`) and the actor's parameters (B, N, K, 5), both
        computed only on each primitive's grounded points; zero elsewhere (every caller masks
        those entries). `smooth` adds target-policy smoothing noise to the parameters."""
        return self._grounded(
            actor, critic, ob, actor.features(ob), critic.features(ob), smooth, twins
        )

    def _grounded(self, actor, critic, ob, fa, fc, smooth: bool, twins):
        """`grounded_q` from given actor and critic features (B, N, D); with critic None, the
        parameters alone (Q stays zero)."""
        b, n, _ = fa.shape
        q = fa.new_zeros(b, n, K)
        params = fa.new_zeros(b, n, K, PARAM_DIM)
        for k, sl in enumerate(grounded_slices(n_object_points(ob), n)):
            # only the rows where primitive k is valid (a row is either grasped or not, so this
            # halves the head evaluations)
            rows = torch.nonzero(ob.valid[:, k]).flatten()
            if len(rows) == 0:
                continue
            a = actor.head(k, fa[rows, sl])
            if smooth:
                a = self.smoothed(a, self.param_mask[k])
            if critic is not None:
                q[rows, sl, k] = critic.q_min(k, fc[rows, sl], a, twins).to(q.dtype)
            params[rows, sl, k] = a.to(params.dtype)
        return q, params

    def _grounded_map(self, fc, params, ob, twin: int) -> torch.Tensor:
        """Critic `twin`'s Q (B, N, K) of given parameters (B, N, K, 5), on each primitive's
        grounded points and valid rows only (zero elsewhere: `pair_mask` excludes those)."""
        b, n, _ = fc.shape
        q = fc.new_zeros(b, n, K)
        for k, sl in enumerate(grounded_slices(n_object_points(ob), n)):
            rows = torch.nonzero(ob.valid[:, k]).flatten()
            if len(rows):
                q[rows, sl, k] = self.critic.q(twin, k, fc[rows, sl], params[rows, sl, k]).to(
                    q.dtype
                )
        return q

    def q_taken(self, ob, k, i, cont):
        return self._q_at(self.critic.features(ob), k, i, cont)

    def _q_at(self, fc, k, i, cont, critic=None, twins=(0, 1)) -> tuple[torch.Tensor, ...]:
        """Each of `twins`' Q (B,) of primitive k at point i with parameters `cont`, from
        critic features fc (B, N, D) of `critic` (the online one by default)."""
        critic = self.critic if critic is None else critic
        fi = fc[torch.arange(len(k)), i]  # (B, D)
        return tuple(critic.q_all(t, fi, cont).gather(1, k[:, None])[:, 0] for t in twins)

    def critic_taken(self, b):
        """The critic features of the TD pass, with their graph, go on to the margin."""
        fc = self.critic.features(b.obs)
        q = self._q_at(fc, b.k, b.i, b.cont)
        return q, (fc, q)

    def target_value(self, ob) -> torch.Tensor:
        """The target map's softmax expectation; with IBRL, the larger of that and the target
        critics' value (their minimum) of the reference policy's greedy action."""
        fa, fc = self.actor_target.features(ob), self.critic_target.features(ob)
        q, _ = self._grounded(self.actor_target, self.critic_target, ob, fa, fc, True, (0, 1))
        mask = pair_mask(ob)
        v = masked_softmax_expectation(q, mask, self.hp.temperature, prior=count_prior(mask))
        if self.reference is None:
            return v
        k, i, a = self.reference_proposal(ob)
        q_ref = torch.minimum(*self._q_at(fc, k, i, a, self.critic_target))
        return torch.where(mask.flatten(1).any(1), torch.maximum(v, q_ref.to(v.dtype)), v)

    @torch.no_grad()
    def reference_proposal(self, ob) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The frozen reference policy's greedy (primitive, point) per row and its parameters
        there: (B,), (B,), (B, 5). Rows with no admissible pair give entry 0."""
        actor, critic = self.reference
        q, params = self.grounded_q(actor, critic, ob, False)
        mask = pair_mask(ob)
        flat = torch.where(mask, q, torch.full_like(q, -torch.inf)).flatten(1).argmax(1)
        i, k = flat // K, flat % K
        return k, i, params[torch.arange(len(k)), i, k]

    def actor_objective(self, b) -> torch.Tensor:
        return self.actor_taken(b)[0]

    def actor_taken(self, b):
        """With `actor_weighting: replayed`, the actor's parameters at the replayed pairs go on
        to behaviour cloning (with their graph)."""
        ob = b.obs
        if self.hp.actor_weighting == "replayed":
            rows = torch.arange(len(b.k))
            with torch.no_grad():
                fc = self.critic.features(ob)[rows, b.i]
            fa = self.actor.features(ob)[rows, b.i]  # (B, D)
            a = torch.stack([self.actor.head(k, fa) for k in range(K)], 1)[rows, b.k]
            return self.critic.q_all(0, fc, a).gather(1, b.k[:, None])[:, 0], a
        return self._spread_objective(b), None

    def _spread_objective(self, b) -> torch.Tensor:
        """The actor objective over every admissible pair (`mean` or `policy` weighting)."""
        ob = b.obs
        with torch.no_grad():
            fc = self.critic.features(ob)
        q, _ = self._grounded(self.actor, self.critic, ob, self.actor.features(ob), fc, False, (0,))
        mask = pair_mask(ob)
        if self.hp.actor_weighting == "policy":
            return masked_softmax_expectation(
                q, mask, self.hp.temperature, q.detach(), prior=count_prior(mask)
            )
        m = mask.float()
        return (q * m).flatten(1).sum(1) / m.flatten(1).sum(1).clamp(min=1)

    # ---- acting ------------------------------------------------------------------------------
    @torch.no_grad()
    def critic_map(
        self, obs: dict[str, np.ndarray], arrays=None
    ) -> tuple[torch.Tensor, torch.Tensor, ObsBatch]:
        """Q (N, K), parameters (N, K, 5) and the batch of one observation (zero where a
        primitive cannot be grounded)."""
        ob = single(obs, self.cfg, self.device, arrays)
        q, a = self.grounded_q(self.actor, self.critic, ob, False)
        return q[0], a[0], ob

    def act(self, obs, explore: bool, arrays=None):
        return self.act_batch([obs], explore, [arrays])[0]

    def act_batch(self, obs, explore: bool, arrays=None):
        """One critic-map pass over all observations, then each one's choice, in order."""
        arrays = [
            obs_arrays(o, self.cfg) if a is None else a
            for o, a in zip(obs, arrays or [None] * len(obs), strict=True)
        ]
        ob = to_obs_batch(
            {key: np.stack([a[key] for a in arrays]) for key in arrays[0]}, self.device
        )
        with torch.no_grad():
            fa, fc = self.actor.features(ob), self.critic.features(ob)
            q, a = self._grounded(self.actor, self.critic, ob, fa, fc, False, (0,))
            ref = None if self.reference is None else self._reference_values(ob, fc)
        mask = pair_mask(ob)
        prior = count_prior(mask)
        out = []
        for r in range(len(obs)):
            flat = sample_masked(
                q[r],
                mask[r],
                self.hp.temperature,
                self.hp.epsilon,
                self.rng,
                greedy=not explore,
                prior=prior[r],
                shares=self.best_shares,
            )
            i, k = divmod(flat, K)
            params = a[r, i, k].cpu().numpy()
            if ref is not None:  # IBRL: the reference's proposal where the critic prefers it
                k_ref, i_ref, a_ref, q_ref = (v[r] for v in ref)
                own = bool(q[r, i, k] >= q_ref)
                if explore:  # a training step's choice (the diagnostic's)
                    self.own_wins.append(own)
                if not own:
                    i, k, params = int(i_ref), int(k_ref), a_ref.cpu().numpy()
            if explore:
                params = self.explore_noise(params, PARAM_MASK[k])
            params = params.astype(np.float32)
            out.append(({"primitive": k, "point": i, "params": params}, params))
        return out

    def _reference_values(self, ob, fc):
        """The reference's proposals (k, i, params) and the online critic 0's Q of them, from
        the online critic's features fc of the same batch."""
        k, i, a = self.reference_proposal(ob)
        return k, i, a, self._q_at(fc, k, i, a, twins=(0,))[0]

    has_reference_proposals = True

    # ---- demonstrations ----------------------------------------------------------------------
    def encode_action(self, obs, action):
        return canonical_params(int(action["primitive"]), action["params"])

    def bc_loss(self, b, n_demo: int, acted=None):
        k = b.k[:n_demo]
        if acted is not None:  # actor_taken's parameters at the replayed pairs
            a = acted[:n_demo]
        else:
            rows = torch.arange(n_demo)  # features of the whole batch, as actor_taken's
            fa = self.actor.features(b.obs)[rows, b.i[:n_demo]]
            a = torch.stack([self.actor.head(kk, fa) for kk in range(K)], 1)[rows, k]
        return masked_mse(a, b.cont[:n_demo], self.param_mask[k])

    has_choice_loss = True

    def margin_loss(self, b, n_demo: int, taken=None):
        return self.demo_critic_losses(b, n_demo, taken)["margin"]

    def demo_critic_losses(self, b, n_demo: int, taken=None, choice: bool = False):
        """ "margin": DQfD's margin on both critics' maps at the actor's parameters; "choice"
        (with `choice`): -log of the probability the sampling policy (softmax of Q /
        temperature over the admissible pairs, primitive-first) puts on the demonstrated choice
        (the demonstrated primitive within demo_radius of the demonstrated point), on critic
        0's map. `taken`: `critic_taken`'s (features, values) of the same batch, with their
        graph (None: computed here)."""
        ob = take_rows(b.obs, slice(0, n_demo))
        k, i = b.k[:n_demo], b.i[:n_demo]
        fc, q_taken = taken if taken is not None else self.critic_taken(b)[1]
        fc, q_demo = fc[:n_demo], [v[:n_demo] for v in q_taken]
        with torch.no_grad():  # the actor's parameters at every pair: what the critic ranks
            _, params = self._grounded(
                self.actor, None, ob, self.actor.features(ob), None, False, ()
            )
        # the same choice: the demonstrated primitive near the demonstrated point (anywhere for
        # the primitives grounded nowhere)
        same_k = torch.arange(K, device=k.device)[None] == k[:, None]  # (B, K)
        near = ~far_from(ob.pos, i, self.hp.demo_radius)
        nowhere = torch.as_tensor(NOWHERE, device=k.device)[None]
        same = same_k[:, None, :] & (near[..., None] | nowhere[:, None, :])
        admissible = pair_mask(ob)
        others = admissible & ~same
        margin = fc.new_zeros(())
        maps = []
        for twin in (0, 1):
            q = self._grounded_map(fc, params, ob, twin)
            margin = margin + margin_gap(q, others, q_demo[twin], self.hp.demo_margin)
            maps.append(q)
        out = {"margin": margin}
        if choice:  # on the map the agent acts on
            out["choice"] = self._choice_loss(maps[0], same, admissible)
        return out

    def _choice_loss(self, q, same, mask) -> torch.Tensor:
        logits = (q.float() / self.hp.temperature + count_prior(mask)).flatten(1)
        ninf = torch.full_like(logits, -torch.inf)
        allowed = mask.flatten(1)
        hit = (same & mask).flatten(1)
        ok = hit.any(1)  # a demonstrated choice the mask admits (always, for recorded demos)
        if not ok.any():
            return logits.new_zeros(())
        all_ = torch.logsumexp(torch.where(allowed, logits, ninf), 1)
        demo = torch.logsumexp(torch.where(hit, logits, ninf), 1)
        return (all_ - demo)[ok].mean()

    def random_action(self, obs):
        i, k = uniform_pair(pair_mask_np(obs), self.rng)
        params = (self.rng.uniform(-1, 1, PARAM_DIM) * PARAM_MASK[k]).astype(np.float32)
        return {"primitive": k, "point": i, "params": params}, params
