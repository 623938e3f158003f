"""Actuator dynamics: first-order lag with force and rate limits and a transport delay.

Discretised at the physics time step: within each step the force moves towards the (delayed)
command with the exact first-order response, and the move is then clipped to the rate limit and
the force to the force limit.
"""

from __future__ import annotations

import math
import os
from collections import deque

import numpy as np

from .config import ActuatorConfig, load_actuator
from .kernels.signals import actuator_response

__all__ = ["Actuator"]


class Actuator:
    """One actuator per pantograph; ``forces_over(command_n, n_steps)`` gives the force at each step.

    Args:
        config: actuator config name, path or loaded :class:`ActuatorConfig`.
        n_pantographs: number of actuators.
        dt_s: physics time step in s.
        control_period_s: control period in s (the delay is a whole number of them).
    """

    def __init__(self, config: str | os.PathLike[str] | ActuatorConfig, n_pantographs: int, dt_s: float, control_period_s: float) -> None:
        self.config = load_actuator(config)
        self.n_pantographs = n_pantographs
        self.dt_s = dt_s
        self.delay_periods = int(round(self.config.delay_s / control_period_s))
        self._decay = math.exp(-dt_s / self.config.time_constant_s)
        self.reset()

    def reset(self) -> None:
        self.force_n = np.zeros(self.n_pantographs)
        self._queue: deque[np.ndarray] = deque(np.zeros(self.n_pantographs) for _ in range(self.delay_periods))

    def forces_over(self, command_n: np.ndarray, n_steps: int) -> np.ndarray:
        """Advance ``n_steps`` physics steps under a command (N, per pantograph, held over them).

        Returns the actuator force at the end of each step, (n_steps, n_pantographs) in N.
        """
        limit = self.config.force_limit_n
        self._queue.append(np.clip(np.asarray(command_n, dtype=float), -limit, limit))
        target = self._queue.popleft()
        out = np.empty((n_steps, self.n_pantographs))
        actuator_response(self.force_n, target, self._decay, self.config.rate_limit_n_per_s * self.dt_s, limit, out)
        return out
