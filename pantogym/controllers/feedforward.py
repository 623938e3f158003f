"""Span-periodic feedforward learned by iterative learning control (ILC), alone or over a feedback controller.

The wire a pantograph meets repeats span after span, so the part of the contact-force fluctuation
that comes from it is periodic in the position in the span and known ahead. The feedforward is a
Fourier series in the span phase, u(phase) = sum_n Re(U_n exp(i n phase)), over the span harmonics
inside the actuator's effective bandwidth (from the design model). It is learned from runs on
training seeds only: a passive run (or one with the feedback alone) gives the force's harmonics E_n
over the evaluation section; one probing run per harmonic measures the response G_n of the
measured force to the command at that harmonic (on the full simulator, through the feedback loop if
any: near the frame's resonance the design model's phase is too far off to learn with); then each
run updates U_n <- U_n - gain E_n / G_n.
"""

from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np

from .base import Controller, Measurements, PlantInfo
from .design import DesignModel

__all__ = ["SpanFeedforward", "learn_span_feedforward", "authority_harmonics", "AUTHORITY_GAIN_RATIO"]

# A harmonic is worth driving while the command-to-force gain is at least this share of its static
# value [A: below it, cancelling 1 N of force costs more than 10 N of actuator force per 1 N the
# static gain would need]. The same threshold defines the effective bandwidth of the bound.
AUTHORITY_GAIN_RATIO = 0.1


def authority_harmonics(model: DesignModel, max_harmonics: int = 12) -> int:
    """Number of span harmonics (from the first) inside the actuator's effective bandwidth."""
    frequencies = model.span_frequency_hz * np.arange(1, max_harmonics + 1)
    gain = np.abs(model.gain_actuator_to_force(frequencies)) / abs(model.gain_actuator_to_force(np.array([0.0]))[0])
    inside = np.flatnonzero(gain < AUTHORITY_GAIN_RATIO)
    return int(inside[0]) if len(inside) else max_harmonics


class SpanFeedforward(Controller):
    """Feedforward u(phase) per controlled pantograph, plus an optional feedback controller's command."""

    name = "feedforward"

    def __init__(self, plant: PlantInfo, coefficients: np.ndarray, feedback: Controller | None = None) -> None:
        super().__init__(plant)
        self.coefficients = np.asarray(coefficients, dtype=complex)  # (n_controlled, n_harmonics), N
        self.feedback = feedback
        if feedback is not None:
            self.name = f"{feedback.name}+feedforward"

    def reset(self) -> None:
        if self.feedback is not None:
            self.feedback.reset()

    def feedforward_n(self, phase_rad: np.ndarray) -> np.ndarray:
        n = np.arange(1, self.coefficients.shape[1] + 1)
        return np.real(np.sum(self.coefficients * np.exp(1j * n[None, :] * phase_rad[:, None]), axis=1))

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        command = self.feedforward_n(Measurements.decode(obs, self.plant).span_phase_rad)
        if self.feedback is not None:
            command = command + self.feedback.force_command_n(obs)
        return command


def learn_span_feedforward(
    make_env: Callable[[], gym.Env],
    model: DesignModel,
    training_seeds: Sequence[int],
    *,
    feedback: Callable[[PlantInfo], Controller] | None = None,
    iterations: int = 6,
    learning_gain: float = 0.7,
    probe_n: float = 20.0,
    n_harmonics: int | None = None,
) -> tuple[SpanFeedforward, list[float]]:
    """Identify and learn over runs on ``training_seeds`` (cycled). Returns the controller and the
    sigma (N, mean over the controlled pantographs) of every run, probing runs included."""
    env = make_env()
    plant = PlantInfo.of(env)
    n_h = authority_harmonics(model) if n_harmonics is None else n_harmonics
    start, end = plant.catenary.evaluation_range_m
    orders = np.arange(1, n_h + 1)
    seeds = iter(np.resize(np.asarray(training_seeds), 2 + n_h + iterations))
    sigmas: list[float] = []

    def run(coefficients: np.ndarray) -> np.ndarray:
        """Harmonics (n_controlled, n_h) of the measured force over the evaluation section."""
        controller = SpanFeedforward(plant, coefficients, feedback(plant) if feedback else None)
        obs, _ = env.reset(seed=int(next(seeds)))
        phases, forces, inside = [], [], []
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(controller(obs))
            x = env.unwrapped.simulator.positions_m[list(plant.controlled)]
            m = Measurements.decode(obs, plant)
            phases.append(m.span_phase_rad)
            forces.append(m.contact_force_n)
            inside.append((x >= start) & (x <= end))  # each pantograph over its own time in the section
        if terminated:
            raise RuntimeError("a learning run ended early: a pantograph head left the wire")
        sigmas.append(float(np.mean([s["sigma"] for s in info["statistics"]])))
        phase, force, mask = np.array(phases), np.array(forces), np.array(inside)  # (n_samples, n_controlled)
        harmonics = np.zeros((plant.n_controlled, n_h), dtype=complex)
        for c in range(plant.n_controlled):
            f, ph = force[mask[:, c], c], phase[mask[:, c], c]
            harmonics[c] = 2.0 * np.mean((f - f.mean())[:, None] * np.exp(-1j * orders[None, :] * ph[:, None]), axis=0)
        return harmonics

    base = run(np.zeros((plant.n_controlled, n_h), dtype=complex))
    response = np.zeros_like(base)
    for n in range(n_h):
        probe = np.zeros_like(base)
        probe[:, n] = probe_n
        response[:, n] = (run(probe)[:, n] - base[:, n]) / probe_n
    coefficients = -learning_gain * base / response
    for _ in range(iterations):
        coefficients = coefficients - learning_gain * run(coefficients) / response
    env.close()
    return SpanFeedforward(plant, coefficients, feedback(plant) if feedback else None), sigmas
