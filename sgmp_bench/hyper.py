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
    net: str = "cpu"  # a key of policies.networks.NET_SIZES: "cpu" or "paper"
    bf16: bool = False

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Hyper:
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown agent options {sorted(unknown)}; allowed: {sorted(names)}")
        return cls(**d)
