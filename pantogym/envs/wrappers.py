"""Wrappers for training on pantogym environments."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["SectionWeightedReward"]


class SectionWeightedReward(gym.RewardWrapper):
    """The env's reward times ``outside_weight`` while no controlled pantograph is inside the
    evaluation section (EN 50318's statistics cover only that section: on benchmark-2015 its 110 m
    are a fifth of the pass, the rest being run-in and run-out spans whose end effects a policy
    would otherwise spend its effort on). ``outside_weight=1`` leaves the reward as it is; 0 keeps
    only the section. Loss-of-contact and effort terms are weighted alike: with ``outside_weight``
    > 0 the policy still pays for leaving the wire anywhere."""

    def __init__(self, env: gym.Env, outside_weight: float) -> None:
        super().__init__(env)
        if not (0.0 <= outside_weight <= 1.0 and np.isfinite(outside_weight)):
            raise ValueError(f"outside_weight must be in [0, 1], got {outside_weight}")
        self.outside_weight = float(outside_weight)
        base = env.unwrapped
        self._controlled = np.asarray(base.controlled)

    def reward(self, reward: Any) -> float:
        base = self.env.unwrapped
        start, end = base.simulator.catenary.config.evaluation_range_m
        x = base.simulator.positions_m[self._controlled]
        inside = bool(np.any((x >= start) & (x <= end)))
        return float(reward) if inside else self.outside_weight * float(reward)
