"""What the four learning agents share: observation tensors, the replay buffer, the TD3 core.

Batches are NamedTuples. The TD3 machinery (twin critics, target networks, target smoothing,
delayed actor updates, Polyak averaging) is written once in `TD3Agent.update`; each agent says only
how it scores the stored action (`q_taken`), what its target value is (`target_value`) and what
its actor maximises (`actor_objective`).

The twin critics share one point-cloud backbone and differ in their heads (as the twin Q heads of
DrQ and SAC-AE share their encoder): on two CPU cores a backbone pass is the expensive part.

Networks are in eval mode except inside `update`, where all of them, targets included, are in
train mode (BatchNorm: batch statistics for every network inside an update, so that online and
target critics normalise alike; running statistics, copied to the targets at every target
update, for acting).

Exploration is primitive-first: a random (or epsilon) action draws one of the admissible
primitives uniformly, then one of its admissible points uniformly. The softmax over a critic map
carries the same prior, softmax(Q / beta - log n_k) with n_k the admissible points of primitive
k, so that equal Q values give every primitive equal mass whether it is grounded on 64 object
points, 192 background points or none (move_delta and open_gripper have one entry each).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
from typing import Any, NamedTuple

import numpy as np
import torch

from policies.networks import GEOMETRY_KEYS, NET_SIZES, NetConfig, Squash, compute_geometry
from sgmp_bench.hyper import Hyper
from sgmp_bench.primitives import PARAM_DIM, PRIMITIVES

K = len(PRIMITIVES)
DIAGNOSE_EVERY = 50  # updates between the actor's gradient diagnostics (as losses are logged)
N_FEATS = 4  # mask + goal flow
FLOW = slice(1, 4)  # the goal-flow channels of the per-point features (metres)
GROUNDING = np.array([p.grounding for p in PRIMITIVES])
# (K, PARAM_DIM): 1 for the parameter dimensions each primitive reads (grasp 2, open_gripper 0)
PARAM_MASK = np.array([[float(d < p.param_dim) for d in range(PARAM_DIM)] for p in PRIMITIVES])


def yaw_indices(block: int, offset: int = 0, ks=range(K)) -> tuple[int, ...]:
    """Where each primitive's theta_x lies in an action vector that holds the primitives'
    parameters in blocks of `block` values starting at `offset` (for the radial yaw squash)."""
    return tuple(
        offset + n * block + PRIMITIVES[k].yaw_at
        for n, k in enumerate(ks)
        if PRIMITIVES[k].yaw_at is not None
    )


# the primitives whose yaw is a parallel gripper's (yaw and yaw + pi act alike: the executor
# takes the one closest to the hand's present joint angle, home's 0 for these); move_to's and
# move_delta's yaw turn a held object and are not symmetric
SYMMETRIC_YAW = frozenset({"poke", "grasp"})
YAW_RADIUS = 0.95  # demonstration yaws are stored inside the actors' squashed unit disk


def canonical_params(k: int, params: np.ndarray) -> np.ndarray:
    """A demonstrated primitive's parameters as an actor would output them: unused dimensions 0,
    the (theta_x, theta_y) pair scaled onto radius YAW_RADIUS (the actors' radial squash never
    reaches the unit circle; atan2 ignores the radius) and, for a symmetric yaw, turned by pi
    into theta in [-pi/2, pi/2] -- the yaw the executor runs from home -- so that one grasp is
    one target, not two opposite ones."""
    p = np.asarray(params, np.float64) * PARAM_MASK[k]
    at = PRIMITIVES[k].yaw_at
    if at is not None:
        v = p[at : at + 2]
        r = np.linalg.norm(v)
        v = np.array([0.0, YAW_RADIUS]) if r < 1e-9 else v * (YAW_RADIUS / r)
        if PRIMITIVES[k].name in SYMMETRIC_YAW and v[1] < 0:
            v = -v
        p[at : at + 2] = v
    return p.astype(np.float32)


def take_rows(ob: ObsBatch, rows) -> ObsBatch:
    """The rows `rows` (an index or a slice) of an observation batch."""
    return ObsBatch(
        pos=ob.pos[rows],
        feats=ob.feats[rows],
        is_obj=ob.is_obj[rows],
        valid=ob.valid[rows],
        geom={k: v[rows] for k, v in ob.geom.items()},
    )


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over rows of the mean squared error over each row's masked dimensions."""
    m = mask.to(pred.dtype)
    return ((((pred - target) ** 2) * m).sum(-1) / m.sum(-1).clamp(min=1)).mean()


def margin_gap(
    q: torch.Tensor, others: torch.Tensor, q_demo: torch.Tensor, margin: float
) -> torch.Tensor:
    """DQfD's large-margin term, averaged over rows: max over the `others` entries of q (B, ...)
    plus `margin`, minus q_demo (B,), floored at 0; 0 for a row with no other entry."""
    best = torch.where(others, q, torch.full_like(q, -torch.inf)).flatten(1).amax(1)
    gap = (best + margin - q_demo).clamp(min=0)
    return torch.where(others.flatten(1).any(1), gap, torch.zeros_like(gap)).mean()


def far_from(pos: torch.Tensor, i: torch.Tensor, radius: float) -> torch.Tensor:
    """(B, N) True where a point lies more than `radius` metres from row's point i (B,)."""
    here = pos[torch.arange(len(i)), i][:, None]
    return (pos - here).norm(dim=-1) > radius


class ObsBatch(NamedTuple):
    pos: torch.Tensor  # (B, N, 3)
    feats: torch.Tensor  # (B, N, 4 or 5): mask, goal flow (, hand flag: NetConfig.hand_feature)
    is_obj: torch.Tensor  # (B, N) bool
    valid: torch.Tensor  # (B, K) bool
    geom: dict[str, torch.Tensor]


class Batch(NamedTuple):
    obs: ObsBatch
    k: torch.Tensor  # (B,) long
    i: torch.Tensor  # (B,) long
    cont: torch.Tensor  # (B, D) the agent's continuous action as stored
    reward: torch.Tensor  # (B,)
    done: torch.Tensor  # (B,) 1 where the episode terminated (not truncated)
    next_obs: ObsBatch
    demo: torch.Tensor | None = None  # (B,) bool, True at demonstration rows; None: none
    # with n-step returns (`ReplayBuffer(n_step=...)`): `reward` is the discounted return of the
    # `steps` rewards from the stored action on, `next_obs` the observation after them, `done`
    # whether the episode terminated within them and `failed` whether it terminated in failure
    steps: torch.Tensor | None = None  # (B,) long
    failed: torch.Tensor | None = None  # (B,) bool


def goal_rotation(p: np.ndarray, q: np.ndarray) -> float:
    """The yaw (radians) of the 2D rotation that best takes points p (M, >=2) onto q about
    their centroids (least squares: Procrustes in the plane)."""
    a = p[:, :2] - p[:, :2].mean(0)
    b = q[:, :2] - q[:, :2].mean(0)
    return float(np.arctan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum()))


def goal_channels(obs: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 10) per-point features derived from one observation (`Hyper.goal_features`): the
    offset to the object's goal centroid (the mean of its points plus their goal flow), the
    offset to the hand's TCP, cos and sin of the goal's yaw relative to the object's, and cos
    and sin of the hand yaw that turns the object, held rigidly, to its goal yaw. Zero where
    the observation has no object point."""
    pts = obs["points"].astype(np.float64)
    obj = obs["mask"] > 0.5
    out = np.zeros((len(pts), 10), np.float64)
    hand = np.asarray(obs.get("hand_pose", np.array([0, 0, 0, 1, 0])), np.float64)
    if "hand_pose" in obs:
        out[:, 3:6] = hand[:3] - pts
    if obj.any():
        p = pts[obj]
        q = p + obs["goal_flow"][obj]
        out[:, 0:3] = q.mean(0) - pts
        d = goal_rotation(p, q) if obj.sum() >= 2 else 0.0
        psi = np.arctan2(hand[4], hand[3]) + d
        out[:, 6:10] = [np.cos(d), np.sin(d), np.cos(psi), np.sin(psi)]
    return out.astype(np.float32)


def obs_arrays(obs: dict[str, np.ndarray], cfg: NetConfig) -> dict[str, np.ndarray]:
    """The compact stored form of one observation, geometry included."""
    pos = torch.as_tensor(obs["points"], dtype=torch.float32)[None]
    geom = compute_geometry(pos, cfg, torch.as_tensor(obs["mask"] > 0.5)[None])
    channels = [obs["mask"][:, None], obs["goal_flow"]]
    if cfg.hand_feature:
        channels.append(obs["hand_mask"][:, None])
    if cfg.goal_features:
        channels.append(goal_channels(obs))
    out = {
        "pos": obs["points"].astype(np.float16),
        "feats": np.concatenate(channels, 1).astype(np.float16),
        "is_obj": obs["mask"] > 0.5,
        "valid": obs["valid_primitives"].astype(bool),
    }
    for key in GEOMETRY_KEYS:
        g = geom[key][0].numpy()
        out[key] = g.astype(np.float16) if key.startswith("w") else g.astype(np.int16)
    return out


def to_obs_batch(arrs: dict[str, np.ndarray], device: torch.device) -> ObsBatch:
    """Stacked stored observations (leading batch dim) -> tensors."""
    t = {k: torch.as_tensor(np.asarray(v)) for k, v in arrs.items()}
    geom = {
        k: (t[k].float() if k.startswith("w") else t[k].long()).to(device) for k in GEOMETRY_KEYS
    }
    return ObsBatch(
        pos=t["pos"].float().to(device),
        feats=t["feats"].float().to(device),
        is_obj=t["is_obj"].bool().to(device),
        valid=t["valid"].bool().to(device),
        geom=geom,
    )


def single(obs: dict[str, np.ndarray], cfg: NetConfig, device, arrays=None) -> ObsBatch:
    """One observation as a batch of one; `arrays`, its `obs_arrays` where the caller has them
    already (the training loop computes them once per observation, for the buffer)."""
    a = obs_arrays(obs, cfg) if arrays is None else arrays
    return to_obs_batch({k: v[None] for k, v in a.items()}, device)


NOWHERE = GROUNDING == "none"  # (K,) the primitives whose location is ignored


def _pair_mask(is_obj, valid, xp):
    """is_obj (..., N), valid (..., K) -> (..., N, K), for xp = numpy or torch."""
    point0 = xp.zeros_like(is_obj)
    point0[..., 0] = True
    column = {"object": is_obj, "background": ~is_obj, "none": point0}
    return xp.stack([column[g] for g in GROUNDING], -1) & valid[..., None, :]


def n_object_points(ob: ObsBatch) -> int:
    """Observations list their object points first, the same count in every row; a row with no
    object point at all (the zero observation after a simulation error) is allowed."""
    counts = ob.is_obj.sum(1)
    n_obj = int(counts.max())
    layout = ob.is_obj[:, :n_obj].all(1) & ~ob.is_obj[:, n_obj:].any(1)
    if not bool((layout | (counts == 0)).all()):
        raise ValueError("the point agents expect object points first, the same count in every row")
    return n_obj


def grounded_slices(n_obj: int, n: int) -> list[slice]:
    """Per primitive, the points it is evaluated on: the first n_obj (object), the rest
    (background), or point 0 (grounded nowhere)."""
    where = {"object": slice(0, n_obj), "background": slice(n_obj, n), "none": slice(0, 1)}
    return [where[g] for g in GROUNDING]


def pair_mask(ob: ObsBatch) -> torch.Tensor:
    """(B, N, K) admissible (point, primitive) pairs: valid primitive, matching grounding; the
    primitives grounded nowhere get one entry (point 0) so that they are not counted N times."""
    return _pair_mask(ob.is_obj, ob.valid, torch)


def pair_mask_np(obs: dict[str, np.ndarray]) -> np.ndarray:
    """`pair_mask` of one raw observation, in numpy (N, K)."""
    return _pair_mask(obs["mask"] > 0.5, obs["valid_primitives"].astype(bool), np)


def count_prior(mask: torch.Tensor) -> torch.Tensor:
    """-log n_k for every entry of a pair mask (B, N, K), n_k = admissible points of primitive k
    in that row: the log-prior that makes a softmax over pairs primitive-first."""
    n = mask.sum(-2, keepdim=True).clamp(min=1)
    return -torch.log(n.to(torch.float32)).expand(mask.shape)


def uniform_pair(mask: np.ndarray, rng: np.random.Generator) -> tuple[int, int]:
    """(point, primitive) of a pair mask (N, K): an admissible primitive uniformly, then one of
    its admissible points uniformly."""
    ks = np.flatnonzero(mask.any(0))
    if len(ks) == 0:
        raise RuntimeError("no admissible action in this observation")
    k = int(rng.choice(ks))
    return int(rng.choice(np.flatnonzero(mask[:, k]))), k


def masked_softmax_expectation(
    q: torch.Tensor,
    mask: torch.Tensor,
    beta: float,
    weights_from: torch.Tensor | None = None,
    prior: torch.Tensor | None = None,
) -> torch.Tensor:
    """sum over admissible entries of softmax(s / beta + prior) * q, per batch row (q, mask,
    prior: (B, ...)), with s = q, or `weights_from` when given (e.g. q detached: gradients through
    q only). A row with no admissible entry (the zero observation after a simulation error)
    gives 0."""
    flat_q, flat_m = q.flatten(1), mask.flatten(1)
    flat_s = (flat_q if weights_from is None else weights_from.flatten(1)) / beta
    if prior is not None:
        flat_s = flat_s + prior.flatten(1)
    any_ok = flat_m.any(1, keepdim=True)
    flat_m = flat_m | ~any_ok  # keep softmax finite; the row is zeroed below
    logits = torch.where(flat_m, flat_s, torch.full_like(flat_s, -torch.inf))
    p = torch.softmax(logits, dim=1)
    v = (p * torch.where(flat_m, flat_q, torch.zeros_like(flat_q))).sum(1)
    return torch.where(any_ok[:, 0], v, torch.zeros_like(v))


def sample_masked(
    scores: torch.Tensor,
    mask: torch.Tensor,
    beta: float,
    epsilon: float,
    rng: np.random.Generator,
    greedy: bool,
    prior: torch.Tensor | None = None,
    shares: list[float] | None = None,
) -> int:
    """One flat index into scores (1, ...): argmax when greedy; else with probability epsilon a
    draw from softmax(prior) over the admissible entries (uniform without a prior; primitive-first
    with `count_prior`), otherwise a draw from softmax(scores / beta + prior), whose mass on the
    best-scoring entry is appended to `shares` when given (a diagnostic of the temperature)."""
    s = scores.flatten().double()
    m = mask.flatten()
    allowed = torch.nonzero(m).flatten().cpu().numpy()
    if len(allowed) == 0:
        raise RuntimeError("no admissible action in this observation")
    if not torch.isfinite(s[m]).all():
        raise FloatingPointError("non-finite action scores: training diverged (lower the lr?)")
    if greedy:
        return int(torch.where(m, s, torch.full_like(s, -torch.inf)).argmax())
    lp = np.zeros(len(allowed)) if prior is None else prior.flatten()[m].double().cpu().numpy()
    explore = rng.random() < epsilon
    logits = lp if explore else (s[m] / beta).cpu().numpy() + lp
    p = np.exp(logits - logits.max())
    p /= p.sum()
    if shares is not None and not explore:  # the softmax's mass on the best-scoring entry
        shares.append(float(p[int(torch.argmax(s[m]))]))
    return int(allowed[rng.choice(len(allowed), p=p)])


def sample_logits(
    logits: np.ndarray,
    allowed: np.ndarray,
    scale: float,
    epsilon: float,
    rng: np.random.Generator,
    greedy: bool,
) -> int:
    """A primitive from logits (K,) over the `allowed` ones: argmax when greedy; else
    epsilon-uniform, otherwise a draw from softmax(scale * logits)."""
    idx = np.flatnonzero(allowed)
    if greedy:
        return int(idx[np.argmax(logits[idx])])
    if epsilon > 0 and rng.random() < epsilon:
        return int(rng.choice(idx))
    z = scale * logits[idx]
    p = np.exp(z - z.max())
    return int(idx[rng.choice(len(idx), p=p / p.sum())])


def snap_location(loc: np.ndarray, k: int, obs: dict[str, np.ndarray]) -> int:
    """Map a regressed location in (-1, 1)^3 into the object's bounding box (object primitives)
    or the workspace (background primitives) and return the nearest observed point of that
    kind (the P-DQN / RAPS baselines). Primitives grounded nowhere get point 0."""
    mask = obs["mask"] > 0.5
    pts = obs["points"]
    g = GROUNDING[k]
    if g == "none":
        return 0
    pool = np.flatnonzero(mask if g == "object" else ~mask)
    lo, hi = pts[pool].min(0), pts[pool].max(0)
    target = lo + (np.clip(loc, -1, 1) + 1) / 2 * (hi - lo)
    return int(pool[np.argmin(np.linalg.norm(pts[pool] - target, axis=1))])


def unsnap_location(point: int, k: int, obs: dict[str, np.ndarray]) -> np.ndarray:
    """The location in (-1, 1)^3 that `snap_location` maps onto observed point `point` (a
    demonstration's, for the baselines that regress locations), kept inside [-0.95, 0.95] as a
    tanh output is."""
    mask = obs["mask"] > 0.5
    pts = obs["points"]
    pool = np.flatnonzero(mask if GROUNDING[k] == "object" else ~mask)
    lo, hi = pts[pool].min(0), pts[pool].max(0)
    loc = 2 * (pts[point] - lo) / np.maximum(hi - lo, 1e-9) - 1
    return np.clip(loc, -0.95, 0.95).astype(np.float32)


def logit_target(k: int) -> np.ndarray:
    """The logits (K,) that a demonstration of primitive k teaches: high for k, low elsewhere."""
    out = np.full(K, -0.95, np.float32)
    out[k] = 0.95
    return out


class TD3Agent:
    """Twin critics, targets, target smoothing and delayed actor updates for any agent.

    Subclasses build `self.actor` and `self.critic` (twin heads on one backbone) in `build()` and
    implement `q_taken` (both critics' values of the stored action), `target_value`,
    `actor_objective`, `act` and `random_action`.
    """

    name = "td3"
    cont_dim = 0

    def __init__(
        self,
        n_points: int,
        hyper: Hyper | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ):
        self.hp = hyper or Hyper()
        if self.hp.ibrl and not self.has_reference_proposals:
            raise ValueError(f"{self.name} has no reference proposals: ibrl is a HACMan++ option")
        if self.hp.choice_weight and not self.has_choice_loss:
            raise ValueError(
                f"{self.name} has no choice loss: choice_weight is a HACMan++ option; "
                "remove it from this agent's options"
            )
        if self.hp.net not in NET_SIZES:
            raise ValueError(f"unknown net size {self.hp.net!r}; have {sorted(NET_SIZES)}")
        self.cfg = dataclasses.replace(
            NET_SIZES[self.hp.net],
            pos_feature=self.hp.pos_feature,
            hand_feature=self.hp.hand_feature,
            goal_features=self.hp.goal_features,
        )
        self.n_points = n_points
        self.device = torch.device(device)
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.build()
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        for p in list(self.actor_target.parameters()) + list(self.critic_target.parameters()):
            p.requires_grad_(False)
        # every module of the four networks, for switching train/eval mode without recursing
        self._modules = [
            m
            for net in (self.actor, self.critic, self.actor_target, self.critic_target)
            for m in net.modules()
        ]
        self._frozen_norms: list[torch.nn.Module] = []  # BatchNorm kept in eval mode
        self._set_train(False)
        # fused: one kernel per step for all parameters (the default on CPU is a Python loop
        # over them, ~4 ms per step for these networks; foreach, a few calls, ~1 ms more)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=self.hp.lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=self.hp.lr, fused=True)
        # Polyak averaging and the copy of BatchNorm statistics, as flat lists
        self._polyak_pairs = [
            (*(list(n.parameters()) for n in (tgt, net)), *(list(n.buffers()) for n in (tgt, net)))
            for net, tgt in ((self.actor, self.actor_target), (self.critic, self.critic_target))
        ]
        self.updates = 0
        # the sampler's mass on its best action at each exploring step (`sample_masked`), for
        # the training loop's diagnostics, which empties it
        self.best_shares: list[float] = []
        # IBRL's frozen reference networks (actor, critic), from `start_online`; and whether the
        # agent's own proposal won at each step that had a reference proposal beside it
        self.reference: tuple[Any, Any] | None = None
        self.own_wins: list[bool] = []

    # ---- to implement ------------------------------------------------------------------------
    def build(self) -> None:
        raise NotImplementedError

    def q_taken(self, ob: ObsBatch, k, i, cont) -> tuple[torch.Tensor, torch.Tensor]:
        """Both critics' values (B,) of the stored actions."""
        raise NotImplementedError

    def critic_taken(self, b: Batch) -> tuple[tuple[torch.Tensor, torch.Tensor], Any]:
        """`q_taken` at a batch's stored actions, and what the demonstration terms of the same
        update may reuse of that pass (`demo_critic_losses`'s `taken`; None by default)."""
        return self.q_taken(b.obs, b.k, b.i, b.cont), None

    def target_value(self, ob: ObsBatch) -> torch.Tensor:
        raise NotImplementedError

    def actor_objective(self, b: Batch) -> torch.Tensor:
        """(B,) what the actor maximises on a replayed batch (the critic's features without
        gradients: the actor's loss does not train the critic)."""
        raise NotImplementedError

    def actor_taken(self, b: Batch) -> tuple[torch.Tensor, Any]:
        """`actor_objective`, and what `bc_loss` of the same update may reuse of that pass
        (its `acted`; None by default)."""
        return self.actor_objective(b), None

    def act(
        self, obs: dict[str, np.ndarray], explore: bool, arrays=None
    ) -> tuple[dict, np.ndarray]:
        """(env action, stored continuous action) for `obs`; `arrays` its `obs_arrays` when
        already computed (they are then not computed again)."""
        raise NotImplementedError

    def random_action(self, obs: dict[str, np.ndarray]) -> tuple[dict, np.ndarray]:
        raise NotImplementedError

    def act_batch(
        self, obs: list[dict[str, np.ndarray]], explore: bool, arrays: list | None = None
    ) -> list[tuple[dict, np.ndarray]]:
        """`act` on several observations (one per training env), in order; agents whose act
        is one network pass override it with a single batched pass."""
        arrays = arrays or [None] * len(obs)
        return [self.act(o, explore, a) for o, a in zip(obs, arrays, strict=True)]

    # ---- learning from demonstrations (train.demos) ------------------------------------------
    def encode_action(self, obs: dict[str, np.ndarray], action: dict) -> np.ndarray:
        """The continuous action this agent would have stored for the env action `action` (a
        demonstration's), in its own layout (`cont_dim`)."""
        raise NotImplementedError

    def bc_loss(self, b: Batch, n_demo: int, acted: Any = None) -> torch.Tensor:
        """Behaviour cloning at the first n_demo rows of `b` (the demonstrations): the actor's
        output for the demonstrated primitive (and point) against the stored one; `acted`,
        what `actor_taken` returned for the same batch (None: computed here)."""
        raise NotImplementedError

    def margin_loss(self, b: Batch, n_demo: int) -> torch.Tensor:
        """DQfD's large-margin loss at the first n_demo rows of `b`: max over the agent's other
        choices of Q + demo_margin, minus Q of the demonstrated action, floored at 0 (both
        critics of the twin)."""
        raise NotImplementedError

    has_choice_loss = False  # whether demo_critic_losses gives "choice" (choice_weight)
    has_reference_proposals = False  # whether acting and targets use `reference` (ibrl)

    def start_online(self) -> None:
        """Called before the first environment step (and again on resume): with `ibrl`, the
        networks as they are now (the BC initialisation) are frozen as the reference policy;
        with `freeze_norm_online`, BatchNorm stays in eval mode from here on (its running
        statistics normalise every pass, updates included, and stop moving)."""
        if self.hp.ibrl and self.reference is None:
            self.reference = self._frozen_copy(self.actor, self.critic)
        if self.hp.freeze_norm_online:
            self._frozen_norms = [
                m for m in self._modules if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)
            ]

    @staticmethod
    def _frozen_copy(*nets):
        out = tuple(copy.deepcopy(n) for n in nets)
        for n in out:
            n.eval()
            for p in n.parameters():
                p.requires_grad_(False)
        return out

    def demo_critic_losses(
        self, b: Batch, n_demo: int, taken: Any = None, choice: bool = False
    ) -> dict[str, torch.Tensor]:
        """The critic's terms at the first n_demo rows of `b`: "margin" (`margin_loss`) and,
        with `choice`, "choice": the cross-entropy of the agent's policy over its discrete
        choices toward the demonstrated one (only agents that sample from a critic map have
        one: `has_choice_loss`). `taken`: what `critic_taken` returned for the same batch."""
        if choice:
            raise TypeError(f"{self.name} has no choice loss")
        return {"margin": self.margin_loss(b, n_demo)}

    # ---- shared ------------------------------------------------------------------------------
    def _autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.hp.bf16)

    def _set_train(self, mode: bool) -> None:
        """All networks in train mode inside an update, eval mode otherwise (acting). The
        targets, too, normalise with their own batch's statistics inside an update: with
        running statistics in the targets and batch statistics in the online critic, the two
        disagree and the critic drifts pessimistic (measured here on LiftCube; CrossQ, Bhatt et
        al. 2024, makes the same point). Their running statistics are copied from the online
        networks at every target update, for evaluation-mode use."""
        # what Module.train(mode) sets, without its recursion and Module.__setattr__'s checks
        # (`training` is a plain instance attribute): 3-5 ms per update otherwise
        for m in self._modules:
            m.__dict__["training"] = mode
        for m in self._frozen_norms:  # freeze_norm_online, after start_online
            m.__dict__["training"] = False

    def smoothed(self, a: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Target policy smoothing: clipped Gaussian noise, then back into (-1, 1); times `mask`
        (the unused parameter dimensions stay 0)."""
        noise = (torch.randn_like(a) * self.hp.target_noise).clamp(
            -self.hp.target_noise_clip, self.hp.target_noise_clip
        )
        out = (a + noise).clamp(-1.0, 1.0)
        return out if mask is None else out * mask

    def explore_noise(self, a: np.ndarray, mask: np.ndarray | float = 1.0) -> np.ndarray:
        """Gaussian exploration noise on an action, clipped into [-1, 1], times `mask`."""
        noisy = np.clip(a + self.rng.normal(0, self.hp.action_noise, a.shape), -1, 1) * mask
        return noisy.astype(np.float32)

    def td_target(self, b: Batch) -> torch.Tensor:
        """reward_scale x r + gamma x V(s'), clamped to [td_min, td_max]; for a batch of n-step
        returns (`Batch.steps`), reward_scale x return + gamma^steps x V(s after them), with
        V = failure_value after a failed ending when that is set."""
        hp = self.hp
        with torch.no_grad(), self._autocast():
            v = self.target_value(b.next_obs).float()
            # where instead of a product: a terminal next state's value may be undefined
            v = torch.where(b.done > 0, torch.zeros_like(v), v)
            if b.steps is None:
                y = hp.reward_scale * b.reward + hp.gamma * v
            else:
                if hp.failure_value is not None:
                    v = torch.where(b.failed, torch.full_like(v, hp.failure_value), v)
                y = hp.reward_scale * b.reward + hp.gamma ** b.steps.float() * v
            if hp.td_min is not None or hp.td_max is not None:
                y = y.clamp(min=hp.td_min, max=hp.td_max)
        return y

    def new_buffer(self, capacity: int) -> ReplayBuffer:
        """A replay buffer for this agent: with n-step returns and episode ends when its
        options need them (`n_step` > 1 or a `failure_value`)."""
        hp = self.hp
        returns = hp.n_step > 1 or hp.failure_value is not None
        return ReplayBuffer(capacity, self.cont_dim, hp.n_step if returns else None, hp.gamma)

    def _td(self, b: Batch) -> tuple[torch.Tensor, torch.Tensor, Any]:
        """The twin critics' squared TD error at the stored actions, the first critic's
        values, and what the demonstration terms may reuse (`critic_taken`)."""
        y = self.td_target(b)
        with self._autocast():
            (q1, q2), taken = self.critic_taken(b)
        return ((q1.float() - y) ** 2).mean() + ((q2.float() - y) ** 2).mean(), q1, taken

    def td_loss(self, b: Batch) -> torch.Tensor:
        return self._td(b)[0]

    def update(self, b: Batch, online: bool = False) -> dict[str, float]:
        """One TD3 update on batch `b`: the critics towards the TD target (plus, at
        demonstration rows, DQfD's margin and HACMan++'s choice term), then every
        `actor_update_interval` updates the actor towards higher Q (plus behaviour cloning at
        demonstration rows), then every `target_update_interval` the targets. `online`: an
        update of the online phase (the demonstration terms take their online scales). Returns
        the losses and the mean Q of the taken actions."""
        hp = self.hp
        n_demo = 0 if b.demo is None else int(b.demo.sum())
        demo_scale = hp.online_demo_scale if online else 1.0
        bc_weight = hp.bc_weight * (hp.online_bc_scale if online else 1.0)
        with self._training():
            critic_loss, q1, taken = self._td(b)
            if not torch.isfinite(critic_loss):
                why = f"{self.name}: non-finite TD loss at update {self.updates}"
                raise FloatingPointError(why)
            q_mean = float(q1.detach().float().mean())
            out = {"critic_loss": float(critic_loss.detach()), "q_mean": q_mean}
            if n_demo and (hp.margin_weight or hp.choice_weight):
                with self._autocast():
                    demo = self.demo_critic_losses(b, n_demo, taken, bool(hp.choice_weight))
                for name, weight in (("margin", hp.margin_weight), ("choice", hp.choice_weight)):
                    if name in demo:
                        term = demo[name].float()
                        out[f"{name}_loss"] = float(term.detach())
                        critic_loss = critic_loss + weight * demo_scale * term
            self.critic_opt.zero_grad(set_to_none=True)
            critic_loss.backward()
            self.critic_opt.step()
            self.updates += 1

            if self.updates % hp.actor_update_interval == 0:
                with self._autocast():
                    objective, acted = self.actor_taken(b)
                    objective = objective.float()
                    if hp.actor_q_alpha:  # TD3+BC's normalisation, no gradient through it
                        scale = hp.actor_q_alpha / objective.detach().abs().mean().clamp(min=1e-6)
                        actor_loss = -scale * objective.mean()
                    else:
                        actor_loss = -objective.mean()
                    if hp.action_l2 or hp.preact_l2:
                        actor_loss = actor_loss + self._action_penalty()
                    if n_demo and bc_weight:
                        bc = self.bc_loss(b, n_demo, acted).float()
                        out["bc_loss"] = float(bc.detach())
                        if self.updates % DIAGNOSE_EVERY == 0:
                            out.update(self._gradient_norms(actor_loss, bc_weight * bc))
                        actor_loss = actor_loss + bc_weight * bc
                self.actor_opt.zero_grad(set_to_none=True)
                actor_loss.backward()
                self.actor_opt.step()
                out["actor_loss"] = float(actor_loss.detach())

            if self.updates % hp.target_update_interval == 0:
                self._polyak()
        return out

    def _gradient_norms(self, q_part: torch.Tensor, bc_part: torch.Tensor) -> dict[str, float]:
        """The norms of the actor loss's gradients from its Q part and its weighted BC part:
        which of the two moves the actor (graphs kept for the update's own backward)."""
        params = [p for p in self.actor.parameters() if p.requires_grad]
        out = {}
        for name, part in (("actor_q_grad", q_part), ("actor_bc_grad", bc_part)):
            g = torch.autograd.grad(part, params, retain_graph=True, allow_unused=True)
            out[name] = float(torch.sqrt(sum((x.float() ** 2).sum() for x in g if x is not None)))
        return out

    @contextlib.contextmanager
    def _training(self):
        """Train mode for the span of an update (`_set_train`), eval mode after it."""
        self._set_train(True)
        try:
            yield
        finally:
            self._set_train(False)

    def _action_penalty(self) -> torch.Tensor:
        """action_l2 x mean(a^2) + preact_l2 x mean(pre-tanh^2) over the actor's last forward
        pass, summed over its Squash output layers."""
        pre = [m.last_input for m in self.actor.modules() if isinstance(m, Squash)]
        if not pre:
            raise TypeError(f"{self.name}: the penalties need an actor with a Squash output layer")
        hp = self.hp
        terms = [
            hp.action_l2 * torch.tanh(x).pow(2).mean() + hp.preact_l2 * x.pow(2).mean() for x in pre
        ]
        return torch.stack(terms).sum().float()

    @torch.no_grad()
    def _polyak(self) -> None:
        for tgt_params, params, tgt_bufs, bufs in self._polyak_pairs:
            torch._foreach_lerp_(tgt_params, params, self.hp.tau)  # pt + tau (p - pt)
            if bufs:  # BatchNorm running statistics: copied, not averaged
                torch._foreach_copy_(tgt_bufs, bufs)

    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "updates": self.updates,
            "rng": self.rng.bit_generator.state,
            "hyper": dict(self.hp.__dict__),
            **(
                {}
                if self.reference is None
                else {
                    "reference": {
                        "actor": self.reference[0].state_dict(),
                        "critic": self.reference[1].state_dict(),
                    }
                }
            ),
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self.actor.load_state_dict(d["actor"])
        self.critic.load_state_dict(d["critic"])
        self.actor_target.load_state_dict(d["actor_target"])
        self.critic_target.load_state_dict(d["critic_target"])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.critic_opt.load_state_dict(d["critic_opt"])
        for opt in (self.actor_opt, self.critic_opt):
            for group in opt.param_groups:
                group["foreach"] = True  # checkpoints written before foreach
                # this agent's own lr: a trial started from another's network (train.init)
                # keeps the optimiser's moments, not its learning rate
                group["lr"] = self.hp.lr
        self.updates = int(d["updates"])
        self.rng.bit_generator.state = d["rng"]
        if "reference" in d:  # IBRL's frozen reference policy
            self.reference = self._frozen_copy(self.actor, self.critic)
            self.reference[0].load_state_dict(d["reference"]["actor"])
            self.reference[1].load_state_dict(d["reference"]["critic"])

    @torch.no_grad()
    def action_value(
        self, obs: dict[str, np.ndarray], action: dict, cont: np.ndarray, arrays=None
    ) -> float:
        """The first critic's Q of an env action (with its stored continuous form) in `obs`,
        in eval mode: what the learning curve's diagnostics compare with the realised return;
        `arrays` its `obs_arrays` when already computed."""
        ob = single(obs, self.cfg, self.device, arrays)
        k = torch.tensor([int(action["primitive"])], device=self.device)
        i = torch.tensor([int(action["point"])], device=self.device)
        c = torch.as_tensor(np.asarray(cont, np.float32)[None], device=self.device)
        return float(self.q_taken(ob, k, i, c)[0][0])

    # the Policy interface used by the evaluation runner
    def reset(self, seed: int | None = None) -> None:
        pass

    def policy_action(self, obs, env=None):
        return self.act(obs, explore=False)[0]


def batch_of(rows: dict[str, np.ndarray], device, demo: np.ndarray | None = None) -> Batch:
    """A Batch of stored transitions (`ReplayBuffer.rows`); `demo` flags demonstration rows.
    Rows with n-step returns give the return as the reward (`Batch.steps`)."""
    obs = {k[4:]: v for k, v in rows.items() if k.startswith("obs_")}
    nxt = {k[5:]: v for k, v in rows.items() if k.startswith("next_")}
    t = lambda a, dt=torch.float32: torch.as_tensor(a, dtype=dt, device=device)  # noqa: E731
    nstep = "ret" in rows
    return Batch(
        obs=to_obs_batch(obs, device),
        k=t(rows["k"], torch.long),
        i=t(rows["i"], torch.long),
        cont=t(rows["cont"]),
        reward=t(rows["ret"] if nstep else rows["reward"]),
        done=t(rows["end"] > 0 if nstep else rows["done"]),
        next_obs=to_obs_batch(nxt, device),
        demo=None if demo is None else t(demo, torch.bool),
        steps=t(rows["steps"], torch.long) if nstep else None,
        failed=t(rows["end"] == FAILED, torch.bool) if nstep else None,
    )


def mixed_sample(
    online: ReplayBuffer | None,
    demos: ReplayBuffer,
    n: int,
    ratio: float,
    rng: np.random.Generator,
    device,
) -> Batch:
    """A batch of n rows, round(n x ratio) of them from the demonstrations (RLPD's symmetric
    sampling at ratio 0.5), the rest from `online`; all from the demonstrations when `online`
    is None or empty. Demonstration rows come first, flagged in `Batch.demo`."""
    n_demo = n if online is None or online.size == 0 else int(round(n * ratio))
    parts = [demos.rows(n_demo, rng)] if n_demo else []
    if n - n_demo:
        parts.append(online.rows(n - n_demo, rng))
    rows = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return batch_of(rows, device, np.arange(n) < n_demo)


GOES_ON, TERMINAL, FAILED = 0, 1, 2  # how an n-step return ends (ReplayBuffer's "end")


class ReplayBuffer:
    """Fixed-capacity ring buffer of transitions in their compact stored form (float16 points,
    int16 geometry indices). Saved and loaded with numpy (`save`/`load`).

    With `n_step` (an int >= 1) each row also holds its n-step return: "ret", the discounted sum
    of up to n_step rewards of its episode from that row on; "steps", how many; "nth", the row
    whose next observation the return bootstraps from; "end", whether the episode went on
    after them (GOES_ON), terminated (TERMINAL) or terminated in failure (FAILED). Rows are
    completed as their episode's later steps arrive (`add` with the env's index), so a row of
    an episode in progress holds the return of the steps seen so far: a shorter but valid
    target. A row points only to a newer row, which the ring overwrites after it."""

    def __init__(self, capacity: int, cont_dim: int, n_step: int | None = None, gamma=0.99):
        if n_step is not None and not 1 <= n_step <= 127:
            raise ValueError(f"n_step must be in 1..127, got {n_step}")
        self.capacity = int(capacity)
        self.cont_dim = cont_dim
        self.n_step, self.gamma = n_step, float(gamma)
        self.size = 0
        self.pos = 0
        self.store: dict[str, np.ndarray] = {}
        self.pending: dict[int, list[int]] = {}  # env -> its episode's rows still collecting

    def like(self, capacity: int | None = None) -> ReplayBuffer:
        """An empty buffer of the same kind (`capacity`: this one's by default)."""
        cap = self.capacity if capacity is None else capacity
        return ReplayBuffer(cap, self.cont_dim, self.n_step, self.gamma)

    def _alloc(self, example: dict[str, np.ndarray]) -> None:
        for prefix in ("obs_", "next_"):
            for k, v in example.items():
                self.store[prefix + k] = np.zeros((self.capacity, *v.shape), v.dtype)
        self.store["k"] = np.zeros(self.capacity, np.int16)
        self.store["i"] = np.zeros(self.capacity, np.int16)
        self.store["cont"] = np.zeros((self.capacity, self.cont_dim), np.float32)
        self.store["reward"] = np.zeros(self.capacity, np.float32)
        self.store["done"] = np.zeros(self.capacity, np.float32)
        if self.n_step is not None:
            self.store["ret"] = np.zeros(self.capacity, np.float32)
            self.store["steps"] = np.zeros(self.capacity, np.int8)
            self.store["end"] = np.zeros(self.capacity, np.int8)
            self.store["nth"] = np.zeros(self.capacity, np.int32)

    def add(
        self,
        obs_a,
        k: int,
        i: int,
        cont: np.ndarray,
        reward: float,
        done: bool,
        next_a,
        env: int = 0,
        ended: bool | None = None,
        failed: bool = False,
    ):
        """One transition of env `env`. `done`: terminal for the TD target; `ended`: the
        episode ended here (terminal or truncated; default `done`); `failed`: it terminated in
        failure (a simulation error, the object off the table)."""
        if not self.store:
            self._alloc(obs_a)
        j = self.pos
        for key, v in obs_a.items():
            self.store["obs_" + key][j] = v
        for key, v in next_a.items():
            self.store["next_" + key][j] = v
        self.store["k"][j], self.store["i"][j] = k, i
        self.store["cont"][j] = cont
        self.store["reward"][j], self.store["done"][j] = reward, float(done)
        if self.n_step is not None:
            self._extend_returns(j, reward, done, env, done if ended is None else ended, failed)
        self.pos = (j + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def _extend_returns(self, j: int, reward: float, done: bool, env: int, ended, failed):
        """Row j starts its return; the earlier rows of its episode take its reward in."""
        s = self.store
        end = FAILED if (done and failed) else TERMINAL if done else GOES_ON
        s["ret"][j], s["steps"][j], s["end"][j], s["nth"][j] = reward, 1, end, j
        rows = self.pending.get(env, [])
        for p in rows:  # oldest first; each has fewer than n_step steps
            m = int(s["steps"][p])
            s["ret"][p] += np.float32(self.gamma**m * reward)
            s["steps"][p], s["end"][p], s["nth"][p] = m + 1, end, j
        self.pending[env] = [] if ended else [p for p in [*rows, j] if s["steps"][p] < self.n_step]

    def rows(self, n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """n transitions drawn uniformly with replacement, as stored arrays; with n-step
        returns, each one's next observation is the one its return bootstraps from."""
        idx = rng.integers(0, self.size, size=n)
        if self.n_step is None:
            return {k: v[idx] for k, v in self.store.items()}
        nth = self.store["nth"][idx]
        return {k: v[nth if k.startswith("next_") else idx] for k, v in self.store.items()}

    def sample(self, n: int, rng: np.random.Generator, device) -> Batch:
        return batch_of(self.rows(n, rng), device)

    def save(self, path) -> None:
        extra = {}
        if self.n_step is not None:  # the rows of episodes in progress, (env, row) pairs
            extra["pending"] = np.array(
                [(e, r) for e, rows in sorted(self.pending.items()) for r in rows], np.int64
            ).reshape(-1, 2)
        with open(path, "wb") as f:  # a file object: np.savez would append ".npz" to a name
            np.savez(
                f,
                size=self.size,
                pos=self.pos,
                **{k: v[: self.size] for k, v in self.store.items()},
                **extra,
            )

    def load(self, path) -> None:
        """The buffer saved at `path`; its archive is checked first from the members' headers
        (at most `capacity` rows of plain arrays: `rundir.check_npz`), a ValueError if not,
        and so is a buffer of another kind (with or without n-step returns)."""
        from sgmp_bench.experiments.rundir import check_npz

        check_npz(path, self.capacity)
        with np.load(path) as d:
            if ("ret" in d.files) != (self.n_step is not None):
                have = "with" if "ret" in d.files else "without"
                raise ValueError(
                    f"a buffer {have} n-step returns, where this trial needs the other"
                )
            self.size, self.pos = int(d["size"]), int(d["pos"])
            example = {k[4:]: d[k][0] for k in d.files if k.startswith("obs_")}
            self._alloc(example)
            for k in self.store:
                self.store[k][: self.size] = d[k]
            self.pending = {}
            for e, r in d["pending"] if "pending" in d.files else ():
                self.pending.setdefault(int(e), []).append(int(r))
        if self.size < self.capacity and self.pos != self.size:
            # a full ring loaded into a larger one (a trial trained further): oldest row first
            shift = self.pos
            for v in self.store.values():
                v[: self.size] = np.roll(v[: self.size], -shift, axis=0)
            if self.n_step is not None:  # row pointers move with their rows
                self.store["nth"][: self.size] = (
                    self.store["nth"][: self.size] - shift
                ) % self.size
                self.pending = {
                    e: [(r - shift) % self.size for r in rows] for e, rows in self.pending.items()
                }
            self.pos = self.size
