"""The policy interface every agent and oracle follows."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class Policy(Protocol):
    name: str

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (seeds the policy's own RNG)."""
        ...

    def act(self, obs: dict[str, np.ndarray], env: Any) -> dict[str, Any]:
        """An action dict {primitive, point, params} for `obs`. `env` is the unwrapped SgmpEnv;
        only oracles may read its privileged state."""
        ...


def points_for(grounding: str, mask: np.ndarray) -> np.ndarray:
    """Indices of the points a primitive with this grounding may use."""
    if grounding == "object":
        return np.flatnonzero(mask > 0.5)
    if grounding == "background":
        return np.flatnonzero(mask < 0.5)
    return np.arange(len(mask))
