"""Agent hyperparameters: plain data, importable without torch (suites validate against it).

Precedence, lowest first: these defaults (the paper's), an agent's `default_hyper` (the baselines'
update intervals), the task's `agent_defaults()` (reward scale, TD-target clamp and temperature per
task, the authors' values), then the suite's `agent_options`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

# policies.networks.NET_SIZES's keys (a test holds the two equal; this module imports no torch)
NET_NAMES = ("cpu", "small", "paper")


@dataclass(frozen=True)
class Hyper:
    """The paper's hyperparameters (Appendix table) by default; suites override them."""

    lr: float = 1e-4
    batch_size: int = 64
    tau: float = 0.005
    gamma: float = 0.99
    actor_update_interval: int = 4  # HACMan++ 4; the baselines use 1
    target_update_interval: int = 4
    epsilon: float = 0.1
    temperature: float = 0.1  # beta of softmax(Q / beta)
    action_noise: float = 0.1
    target_noise: float = 0.2
    target_noise_clip: float = 0.5
    reward_scale: float = 1.0  # the critic learns the return of reward_scale x reward
    # the TD target is clamped to [td_min, td_max] (the authors' clamp_critic_min/max); None: open
    td_min: float | None = None
    td_max: float | None = None
    action_l2: float = 0.0  # actor loss + action_l2 * mean(a^2) (HER's DDPG); the paper has none
    preact_l2: float = 0.0  # actor loss + preact_l2 * mean(pre-tanh^2) (rlkit's TD3); none either
    # where HACMan++'s actor loss is taken: "replayed": at the stored (point, primitive) of each
    # transition (the authors' code); "mean" over every admissible pair; "policy": over every
    # admissible pair weighted by the acting policy's softmax
    actor_weighting: str = "replayed"
    # backbone normalisation: "batch" (the authors' BatchNorm), "cloud" (per cloud, in the
    # set-abstraction levels only) or "none"
    norm: str = "batch"
    net: str = "cpu"  # a key of policies.networks.NET_SIZES: "cpu", "small" or "paper"
    # each point's (normalised) position as an input feature of the backbones; off, as in the
    # authors' configurations (their pos_in_feature). Without it a point's feature is a
    # function of its neighbourhood's shape and the global feature, so points of a flat bin
    # floor look alike wherever they are
    pos_feature: bool = False
    # the observation's hand_mask as one more input feature (the hand a third class); off by
    # default: the authors' clouds hold the hand's points as plain background points
    hand_feature: bool = False
    # ten more input features per point, derived from the observation (beyond the paper): its
    # offset to the object's goal centroid and to the hand (metres, scaled with the cloud), the
    # goal's yaw relative to the object's (a 2D Procrustes fit of the goal flow) and the hand yaw
    # that turns the held object to it, each as cos and sin (policies.common.goal_channels)
    goal_features: bool = False
    bf16: bool = False
    # demonstrations (train.demos): behaviour cloning on the actor at demonstration rows, and
    # DQfD's large-margin loss on the critic there (Hester et al. 2018): alternatives to the
    # demonstrated action must score at least demo_margin below it; a primitive grounded within
    # demo_radius metres of the demonstrated point counts as the same choice
    bc_weight: float = 0.0
    margin_weight: float = 0.0
    demo_margin: float = 0.2
    demo_radius: float = 0.02
    # HACMan++ only: cross-entropy of its sampling policy over the critic map (softmax of Q /
    # temperature, primitive-first) toward the demonstrated choice at demonstration rows --
    # behaviour cloning of where to act, where the margin moves only the best alternative
    choice_weight: float = 0.0
    # the online phase (environment steps after any pretraining on demonstrations): the
    # critic's demonstration terms (margin, choice) and behaviour cloning are weighted by these
    # factors there, so that the environment's returns, not the demonstrations, rank the actions
    online_demo_scale: float = 1.0
    online_bc_scale: float = 1.0
    # TD3+BC's actor loss (Fujimoto and Gu 2021): -alpha Q / mean|Q| + BC, so that the BC weight
    # means the same whatever the scale of Q; 0: the plain -Q
    actor_q_alpha: float = 0.0
    # TD targets over n steps of an episode (DQfD's n-step return; 1: the one-step target), and
    # the value of the state after an episode that terminated in failure (a simulation error,
    # the object off the table): None, 0 as at any terminal; the task's floor (td_min) makes
    # ending an episode early no cheaper than failing on
    n_step: int = 1
    failure_value: float | None = None
    # IBRL (Hu et al. 2023): at the start of the online phase a frozen copy of the networks (the
    # BC initialisation) becomes a reference policy; each step its greedy action is proposed
    # beside the agent's own, and the one the online critic values higher is taken; the TD
    # target is the larger of the two proposals' target values. HACMan++ only
    ibrl: bool = False
    # BatchNorm frozen once the online phase starts: every network normalises with the running
    # statistics pretraining left (what acting normalises with), in updates too, and they no
    # longer move; otherwise batches that mix online transitions into the demonstrations shift
    # the statistics the policy acts with (alone, with no weight moving, that cost DoubleBin's
    # BC networks 0.14, 0.01 and 0.03 of held-out success at three seeds:
    # results/learning-doublebin-rl-probes/)
    freeze_norm_online: bool = False

    def __post_init__(self) -> None:
        self._check_ranges()
        if self.actor_weighting not in ("replayed", "mean", "policy"):
            raise ValueError(
                "actor_weighting must be 'replayed', 'mean' or 'policy', "
                f"got {self.actor_weighting!r}"
            )
        if self.norm not in ("batch", "cloud", "none"):
            raise ValueError(f"norm must be 'batch', 'cloud' or 'none', got {self.norm!r}")
        if self.td_min is not None and self.td_max is not None and self.td_min >= self.td_max:
            raise ValueError(f"td_min ({self.td_min}) must be below td_max ({self.td_max})")
        if not 1 <= self.n_step <= 127:
            raise ValueError(f"n_step must be in 1..127, got {self.n_step}")

    def _check_ranges(self) -> None:
        """ValueError naming the first option outside its range (a suite's typo would
        otherwise train, or crash mid-run)."""
        positive = ("lr", "batch_size", "tau", "reward_scale", "temperature")
        positive += ("actor_update_interval", "target_update_interval")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("tau", "gamma", "epsilon"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        non_negative = ("action_noise", "target_noise", "target_noise_clip", "action_l2")
        non_negative += ("preact_l2", "bc_weight", "margin_weight", "demo_margin", "demo_radius")
        non_negative += ("choice_weight", "online_demo_scale", "online_bc_scale", "actor_q_alpha")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.net not in NET_NAMES:
            raise ValueError(f"net must be one of {', '.join(NET_NAMES)}, got {self.net!r}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Hyper:
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown agent options {sorted(unknown)}; allowed: {sorted(names)}")
        return cls(**d)
