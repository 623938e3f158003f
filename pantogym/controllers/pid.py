"""PID on the contact-force error, discretised with Tustin, filtered derivative, anti-windup."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .base import Controller, Measurements, PlantInfo

__all__ = ["PIDGains", "PIDController", "DiscreteFilter"]


class DiscreteFilter:
    """A SISO discrete transfer function run sample by sample (direct form II transposed), one
    channel per controlled pantograph."""

    def __init__(self, transfer_function: control.TransferFunction, channels: int) -> None:
        num = np.atleast_1d(np.squeeze(transfer_function.num[0][0])).astype(float)
        den = np.atleast_1d(np.squeeze(transfer_function.den[0][0])).astype(float)
        order = max(len(num), len(den))
        self.num = np.concatenate([np.zeros(order - len(num)), num]) / den[0]
        self.den = np.concatenate([np.zeros(order - len(den)), den]) / den[0]
        self.state = np.zeros((channels, order - 1))

    def reset(self) -> None:
        self.state[:] = 0.0

    def output(self, x: np.ndarray) -> np.ndarray:
        """The output for input ``x`` without moving the state on (for anti-windup decisions)."""
        return self.num[0] * x + (self.state[:, 0] if self.state.shape[1] else 0.0)

    def advance(self, x: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Move the state on with input ``x`` (only the channels where ``mask``)."""
        y = self.output(x)
        new = self.state.copy()
        order = self.state.shape[1]
        for i in range(order):
            carry = self.state[:, i + 1] if i + 1 < order else 0.0
            new[:, i] = self.num[i + 1] * x - self.den[i + 1] * y + carry
        self.state = new if mask is None else np.where(mask[:, None], new, self.state)


@dataclass(frozen=True)
class PIDGains:
    """u = kp e + ki integral(e) + kd de/dt through a first-order filter of time constant ``tf_s``;
    e = F_ref - F_measured in N, u in N."""

    kp: float
    ki_per_s: float
    kd_s: float
    tf_s: float = 0.01


class PIDController(Controller):
    """PID on the measured contact force, each part discretised with Tustin (python-control ``c2d``).

    Anti-windup by clamping: the integral stops while the command is at the actuator's force limit
    and the error would drive it further out.
    """

    name = "pid"

    def __init__(self, plant: PlantInfo, gains: PIDGains) -> None:
        super().__init__(plant)
        self.gains = gains
        s = control.tf("s")
        period = plant.control_period_s
        # a part with zero gain is a zero filter (c2d of a zero numerator only warns)
        integral = control.c2d(1 / s, period, method="tustin") * gains.ki_per_s if gains.ki_per_s else control.tf(0, 1, period)
        derivative = control.c2d(s / (gains.tf_s * s + 1), period, method="tustin") * gains.kd_s if gains.kd_s else control.tf(0, 1, period)
        self._integral = DiscreteFilter(integral, plant.n_controlled)
        self._derivative = DiscreteFilter(derivative, plant.n_controlled)

    def reset(self) -> None:
        self._integral.reset()
        self._derivative.reset()

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        error = self.plant.force_reference_n - Measurements.decode(obs, self.plant).contact_force_n
        command = self.gains.kp * error + self._integral.output(error) + self._derivative.output(error)
        limit = self.plant.force_limit_n
        winding = ((command >= limit) & (error > 0)) | ((command <= -limit) & (error < 0))
        self._integral.advance(error, mask=~winding)
        self._derivative.advance(error)
        return command
