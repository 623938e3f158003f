"""LQR on the design model (full state), gain-scheduled along the span, and LQG (Kalman filter on
the measured outputs, with the span-periodic wire motion as a modelled disturbance).

Weights by Bryson's rule: a contact-force deviation of ``force_share`` times F_ref costs as much as
the full actuator force (the one design parameter; ``pantogym.comparison`` picks it on training
seeds, default ``FORCE_DEVIATION_SHARE`` [A]). Deviations are taken from an operating point: the mean of each
measured quantity over a passive run on a training seed (``OperatingPoint``).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .base import Controller, Measurements, PlantInfo, pantograph_states
from .design import DesignModel

__all__ = ["OperatingPoint", "LQRController", "ScheduledLQRController", "LQGController", "lqr_gain", "FORCE_DEVIATION_SHARE"]

FORCE_DEVIATION_SHARE = 0.1
STATE_WEIGHT = 1e-6  # a small weight on every state keeps the Riccati problem well posed [A]
# LQG noise model [A]: measurement noise of the force sensor as the env's default (2 N), small ones
# on the kinematic sensors; the wire's height at each span harmonic as a lightly damped oscillator
# driven by white noise, about a centimetre in amplitude (the passive uplift's scale).
DISTURBANCE_DAMPING_RATIO = 0.02
DISTURBANCE_AMPLITUDE_M = 0.01
MEASUREMENT_NOISE = {"contact_force": 2.0, "z_head": 1e-4, "v_head": 1e-3, "z_frame": 1e-4, "v_frame": 1e-3, "actuator_force": 0.5}
PROCESS_NOISE_N = 5.0  # unmodelled force on each pantograph mass (N, white) [A]
# python-control solves the Riccati equations with slycot when it is installed (the benchmark extra)
# and with scipy otherwise; the designs must not depend on which extras are installed
RICCATI_METHOD = "scipy"


@dataclass(frozen=True)
class OperatingPoint:
    """Mean pantograph state (2 n_m: displacements then velocities) and measured block (contact
    force, head, frame) of the controlled pantographs over a passive run's evaluation section."""

    states: np.ndarray  # (n_controlled, 2 n_m)
    contact_force_n: np.ndarray  # (n_controlled,)


def _weights(plant: PlantInfo, c_force: np.ndarray, force_share: float) -> tuple[np.ndarray, np.ndarray]:
    q = np.outer(c_force, c_force) / (force_share * plant.force_reference_n) ** 2 + STATE_WEIGHT * np.eye(len(c_force))
    r = np.array([[1.0 / plant.force_limit_n**2]])
    return q, r


def lqr_gain(model: DesignModel, plant: PlantInfo, force_share: float = FORCE_DEVIATION_SHARE) -> np.ndarray:
    """Discrete LQR gain (1, n_states) on the design model's pantograph and actuator states."""
    sys = model.discrete
    q, r = _weights(plant, np.asarray(sys.C[0]).ravel(), force_share)
    gain, _, _ = control.dlqr(sys.A, sys.B[:, :1], q, r, method=RICCATI_METHOD)
    return np.asarray(gain)


class LQRController(Controller):
    """u = -K (x - x0) on the whole pantograph state and the actuator force (observation="pantograph")."""

    name = "lqr"
    env_kwargs = {"observation": "pantograph"}

    def __init__(
        self, plant: PlantInfo, model: DesignModel, operating_point: OperatingPoint, force_share: float = FORCE_DEVIATION_SHARE
    ) -> None:
        super().__init__(plant)
        self.gain = lqr_gain(model, plant, force_share)
        self.operating_point = operating_point

    def _state(self, obs: np.ndarray) -> np.ndarray:
        masses = pantograph_states(obs, self.plant) - self.operating_point.states
        actuator = Measurements.decode(obs, self.plant).actuator_force_n
        return np.concatenate([masses, actuator[:, None]], axis=1)

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        return -(self._state(obs) @ self.gain[0])


class ScheduledLQRController(LQRController):
    """LQR with the gain designed at the wire's static stiffness at each point of the span and
    interpolated by the measured position in the span."""

    name = "lqr-scheduled"
    SCHEDULE_POINTS = 24

    def __init__(
        self, plant: PlantInfo, model: DesignModel, operating_point: OperatingPoint, force_share: float = FORCE_DEVIATION_SHARE
    ) -> None:
        super().__init__(plant, model, operating_point, force_share)
        x, stiffness = model.stiffness_along_span
        self.phases = np.linspace(0.0, 2.0 * np.pi, self.SCHEDULE_POINTS + 1)
        points = np.interp(self.phases / (2.0 * np.pi) * model.span_length_m, x, stiffness)
        self.gains = np.array([lqr_gain(model.at_wire_stiffness(float(k)), plant, force_share)[0] for k in points])

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        phase = Measurements.decode(obs, self.plant).span_phase_rad
        gains = np.stack([np.interp(phase, self.phases, self.gains[:, j]) for j in range(self.gains.shape[1])], axis=1)
        return -np.sum(self._state(obs) * gains, axis=1)


def _disturbance_augmented(model: DesignModel, harmonics: int) -> tuple[np.ndarray, ...]:
    """Continuous (A, B_u, G, C) of the design model with the wire height as a sum of damped
    oscillators at the span harmonics (states: model states, then (w_n, dw_n/dt) per harmonic)."""
    sys = model.continuous
    a_p, b_p, c_p, d_p = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    n_p, n_w = a_p.shape[0], 2 * harmonics
    a = np.zeros((n_p + n_w, n_p + n_w))
    a[:n_p, :n_p] = a_p
    g = np.zeros((n_p + n_w, model.n_masses + harmonics))
    masses = np.linalg.inv(model.pantograph_model.mass)
    g[model.n_masses : 2 * model.n_masses, : model.n_masses] = masses
    c = np.zeros((c_p.shape[0], n_p + n_w))
    c[:, :n_p] = c_p
    for n in range(harmonics):
        omega = 2.0 * np.pi * model.span_frequency_hz * (n + 1)
        i = n_p + 2 * n
        a[i, i + 1] = 1.0
        a[i + 1, i] = -(omega**2)
        a[i + 1, i + 1] = -2.0 * DISTURBANCE_DAMPING_RATIO * omega
        a[:n_p, i] = b_p[:, 1]  # the wire's height drives the model through its disturbance input
        c[:, i] = d_p[:, 1]
        g[i + 1, model.n_masses + n] = 1.0
    b = np.zeros((n_p + n_w, 1))
    b[:n_p, 0] = b_p[:, 0]
    return a, b, g, c


class LQGController(Controller):
    """The LQR gain on the design model with the wire's motion as a disturbance, on a Kalman
    filter (python-control ``dlqe``) of the measured outputs only (contact force, head and frame
    displacement and velocity, actuator force)."""

    name = "lqg"

    def __init__(
        self, plant: PlantInfo, model: DesignModel, operating_point: OperatingPoint, harmonics: int,
        force_share: float = FORCE_DEVIATION_SHARE,
    ) -> None:  # fmt: skip
        super().__init__(plant)
        self.operating_point = operating_point
        a, b, g, c = _disturbance_augmented(model, harmonics)
        big = control.c2d(control.ss(a, np.hstack([b, g]), c, np.zeros((c.shape[0], 1 + g.shape[1]))), plant.control_period_s, "zoh")
        self.a, self.b = np.asarray(big.A), np.asarray(big.B)[:, :1]
        g_d = np.asarray(big.B)[:, 1:]
        self.c = np.asarray(big.C)
        omega = 2.0 * np.pi * model.span_frequency_hz * np.arange(1, harmonics + 1)
        # white-noise intensity giving each oscillator the set amplitude: var = q / (4 zeta omega^3)
        disturbance_q = DISTURBANCE_AMPLITUDE_M**2 * 4.0 * DISTURBANCE_DAMPING_RATIO * omega**3 / plant.control_period_s
        qn = np.diag(np.concatenate([np.full(model.n_masses, PROCESS_NOISE_N**2 / plant.control_period_s), disturbance_q]))
        rn = np.diag([MEASUREMENT_NOISE[name] ** 2 for name in model.continuous.output_labels])
        self.kalman, _, _ = control.dlqe(self.a, g_d, self.c, qn, rn, method=RICCATI_METHOD)
        q, r = _weights(plant, self.c[0], force_share)
        self.gain, _, _ = control.dlqr(self.a, self.b, q, r, method=RICCATI_METHOD)
        n_m = model.n_masses
        self._offsets = np.stack(
            [operating_point.contact_force_n, operating_point.states[:, n_m - 1], operating_point.states[:, 2 * n_m - 1],
             operating_point.states[:, model.frame_mass], operating_point.states[:, n_m + model.frame_mass],
             np.zeros(plant.n_controlled)], axis=1,
        )  # fmt: skip
        self.reset()

    def reset(self) -> None:
        self.estimate = np.zeros((self.plant.n_controlled, self.a.shape[0]))

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        m = Measurements.decode(obs, self.plant)
        measured = (m.contact_force_n, m.head_m, m.head_velocity_m_per_s, m.frame_m, m.frame_velocity_m_per_s, m.actuator_force_n)
        y = np.stack(measured, axis=1)
        innovation = (y - self._offsets) - self.estimate @ self.c.T
        command = -(self.estimate @ self.gain[0])
        clipped = np.clip(command, -self.plant.force_limit_n, self.plant.force_limit_n)
        self.estimate = self.estimate @ self.a.T + clipped[:, None] * self.b[:, 0] + innovation @ np.asarray(self.kalman).T
        return command
