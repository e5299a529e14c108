"""Whether the hallucinated graph trusts a hop a → b, and what the hop costs: the reachability critic's verdict
against the thresholds of `ImaginedConfig` (`cigan.planning.imagined`), per batch of hops. The graph asks it about
every candidate hop between nodes, every link of a start or goal, and the hops of each found plan (the margin
check)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from cigan.model.critic import ReachabilityCritic
    from cigan.planning.imagined import ImaginedConfig

__all__ = ["HopJudge"]


class HopJudge:
    """The critic's verdicts under one config; reads nothing but the config and the critic."""

    def __init__(self, config: ImaginedConfig, critic: ReachabilityCritic) -> None:
        self.config, self.critic = config, critic

    def trust(self, a: np.ndarray, b: np.ndarray, from_real: bool | np.ndarray,
              to_real: bool | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """a, b with the `link_trust` part next to a real start (`from_real`) or goal (`to_real`) cut off (x, y
        only; a hop shorter than twice it keeps its middle point)."""
        trust = self.config.link_trust
        if trust <= 0:
            return a, b
        d = b[:, :2] - a[:, :2]
        length = np.linalg.norm(d, axis=1, keepdims=True)
        cut = np.minimum(trust, length / 2) / np.maximum(length, 1e-12) * d
        a, b = a.copy(), b.copy()
        a[:, :2] += cut * np.asarray(from_real, dtype=np.float64).reshape(-1, 1)
        b[:, :2] -= cut * np.asarray(to_real, dtype=np.float64).reshape(-1, 1)
        return a, b

    def changed(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each hop a → b changes a one-way dimension (picks up the key)."""
        flags = self.critic.one_way.numpy()
        return (np.abs(b[:, flags] - a[:, flags]) > 1e-6).any(1) if flags.any() else np.zeros(len(a), bool)

    def change_cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The extra cost of each hop a → b (`ImaginedConfig.change_cost`; 0 for a hop that changes no flag)."""
        extra = np.zeros(len(a))
        changed = np.flatnonzero(self.changed(a, b))
        if self.config.change_cost > 0 and len(changed):
            p = self.critic.probability(a[changed], b[changed], spacing=self.config.spacing,
                                        change_margin=self.config.change_margin)
            extra[changed] = self.config.change_cost * (1.0 - p)
        return extra

    def cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The search's cost of each hop a → b: its length in x, y (plus 1e-9, so that no hop is free) and its
        `change_cost`."""
        return np.linalg.norm(a[:, :2] - b[:, :2], axis=1) + 1e-9 + self.change_cost(a, b)

    def bar(self, a: np.ndarray, b: np.ndarray, link: bool | np.ndarray = False) -> np.ndarray:
        """The acceptance threshold of each hop a → b (a one-way change has its own; `link`: the hop links a start
        or goal)."""
        cfg = self.config
        changed = self.changed(a, b)
        move = np.where(link, cfg.threshold if cfg.link_threshold is None else cfg.link_threshold, cfg.threshold)
        return np.where(changed, cfg.change_threshold, move)

    def accept(self, a: np.ndarray, b: np.ndarray, link: bool | np.ndarray = False) -> np.ndarray:
        """Whether the critic accepts each straight hop a → b (`bar`)."""
        return self.critic.probability(a, b, spacing=self.config.spacing,
                                       change_margin=self.config.change_margin) > self.bar(a, b, link)

    def accept_margin(self, a: np.ndarray, b: np.ndarray, link: bool | np.ndarray = False) -> np.ndarray:
        """Whether the critic accepts each hop a → b bowed `ImaginedConfig.margin` out to either side (the margin
        check of a found plan's hops)."""
        return self.critic.probability(a, b, spacing=self.config.spacing, margin=self.config.margin,
                                       change_margin=self.config.change_margin) > self.bar(a, b, link)
