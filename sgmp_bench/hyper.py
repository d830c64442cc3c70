"""Agent hyperparameters: plain data, importable without torch (suites validate against it)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any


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
    action_l2: float = 0.0  # actor loss + action_l2 * mean(a^2) (HER's DDPG); the paper has none
    preact_l2: float = 0.0  # actor loss + preact_l2 * mean(pre-tanh^2) (rlkit's TD3); none either
    # how HACMan++ aggregates its per-(point, primitive) actor loss: "mean" over the admissible
    # pairs, or "policy": weighted by softmax(Q / temperature), the pairs the agent would pick
    actor_weighting: str = "mean"
    critic_layernorm: bool = False  # HACMan++: LayerNorm on the per-point critic features
    net: str = "cpu"  # a key of policies.networks.NET_SIZES: "cpu" or "paper"
    bf16: bool = False

    def __post_init__(self) -> None:
        if self.actor_weighting not in ("mean", "policy"):
            raise ValueError(
                f"actor_weighting must be 'mean' or 'policy', got {self.actor_weighting!r}"
            )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Hyper:
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown agent options {sorted(unknown)}; allowed: {sorted(names)}")
        return cls(**d)
