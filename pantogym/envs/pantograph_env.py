"""Gymnasium environment: an actively controlled pantograph under a catenary."""

from __future__ import annotations

import math
import os
from typing import Any

import gymnasium as gym
import numpy as np
import scipy.signal
from gymnasium import spaces

from ..actuator import Actuator
from ..arguments import non_negative_number, positive_number
from ..config import ActuatorConfig, CatenaryConfig, PantographConfig
from ..kernels.signals import filter_contact_forces
from ..metrics import MEASUREMENT_BAND_HZ
from ..simulator import DEFAULT_DT_S, MODELS, Simulator

__all__ = ["PantographEnv", "OBSERVATION_PER_PANTOGRAPH"]

# (name, unit, scale): observation entry = value / scale; one block per controlled pantograph.
OBSERVATION_PER_PANTOGRAPH = (
    ("head displacement", "m", 0.1),
    ("head velocity", "m/s", 1.0),
    ("frame displacement (actuated mass)", "m", 0.1),
    ("frame velocity (actuated mass)", "m/s", 1.0),
    ("measured contact force / F_ref", "1", 1.0),
    ("actuator force / force limit", "1", 1.0),
    ("speed", "m/s", 100.0),
    ("sin(2 pi position in span)", "1", 1.0),
    ("cos(2 pi position in span)", "1", 1.0),
)
FAILURE_HEIGHT_M = 0.5


class PantographEnv(gym.Env):
    """Active control of pantographs running under a railway catenary.

    A train runs at constant speed under one pass of a catenary section (by default the 2015
    benchmark catenary with its 3-mass pantograph at 320 km/h, where a passive pantograph sits at
    the EN 50367 limit sigma <= 0.3 Fm). The agent commands an actuator force on the pantograph's
    frame to smooth the contact force.

    ## Action Space

    ``Box(-1, 1, (n_controlled,), float32)``: the actuator command of each controlled pantograph as a
    fraction of the actuator's force limit (default +/-100 N). Actions outside [-1, 1] are clipped;
    NaN or infinite actions raise ``ValueError``. The actuator (default ``configs/actuator/
    frame-20ms.toml``) follows the command with a first-order lag (20 ms), a rate limit (5 kN/s) and
    an optional transport delay; its force acts on the pantograph mass the pantograph config names.

    ## Observation Space

    ``Box(-inf, inf, (9 n_controlled,), float32)``, per controlled pantograph (value / scale):

    | index | observation | unit | scale |
    |---|---|---|---|
    | 0 | head displacement from the contact wire's height at the supports | m | 0.1 |
    | 1 | head velocity | m/s | 1 |
    | 2 | frame (actuated mass) displacement | m | 0.1 |
    | 3 | frame (actuated mass) velocity | m/s | 1 |
    | 4 | measured contact force / F_ref: first-order low-pass at ``sensor_bandwidth_hz`` plus | 1 | 1 |
    |   | Gaussian noise of standard deviation ``sensor_noise_n`` (default 2 N) | | |
    | 5 | actuator force / force limit | 1 | 1 |
    | 6 | train speed | m/s | 100 |
    | 7, 8 | sin, cos of 2 pi times the position in the current span (0 at a support) | 1 | 1 |

    ## Rewards

    Per control step: ``- mean_k ((F_k - F_ref) / F_ref)^2 - loss_weight * share_k(F_raw,k <= 0)
    - effort_weight * mean(action^2)``, over the physics steps k of the control period and the
    pantographs on the wire. F is the contact force through a causal 20 Hz low-pass (2nd-order
    Butterworth, the EN 50317 band; ``filtered_reward=False`` takes the raw force), F_raw the raw
    force. F_ref defaults to the pantograph's mean uplift force at the speed. Each term is in
    ``info`` every step (``reward_force``, ``reward_loss``, ``reward_effort``).

    ## Episode End

    ``truncated=True`` when the leading pantograph reaches the end of the section (one pass).
    ``terminated=True`` only if a pantograph head leaves +/-0.5 m around the contact wire's design
    height: the pantograph has left the wire, and the model no longer describes it. At the end,
    ``info["statistics"]`` holds, per pantograph, the EN 50318/50367 statistics of the pass from
    :mod:`pantogym.metrics` (the numbers ``pantogym simulate`` prints) and its RMS actuator force
    (``rms_actuator_n``).

    ## Arguments

    ``catenary``, ``pantograph``, ``actuator`` (names or paths of configs), ``speed_kmh``,
    ``n_pantographs`` and ``spacing_m``, ``controlled`` (``"all"`` or ``"trailing"``),
    ``control_period_s`` (default 5 ms), ``model`` (``"modal"`` default, or ``"exact"``),
    ``sensor_noise_n``, ``sensor_bandwidth_hz``, ``force_reference_n``, ``loss_weight``,
    ``effort_weight``, ``filtered_reward``.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        catenary: str | os.PathLike[str] | CatenaryConfig = "benchmark-2015",
        pantograph: str | os.PathLike[str] | PantographConfig = "benchmark-2015",
        speed_kmh: float = 320.0,
        *,
        actuator: str | os.PathLike[str] | ActuatorConfig = "frame-20ms",
        n_pantographs: int = 1,
        spacing_m: float = 200.0,
        controlled: str = "all",
        control_period_s: float = 0.005,
        model: str = "modal",
        sensor_noise_n: float = 2.0,
        sensor_bandwidth_hz: float = 20.0,
        force_reference_n: float | None = None,
        loss_weight: float = 1.0,
        effort_weight: float = 0.01,
        filtered_reward: bool = True,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (this environment does not render), got {render_mode!r}")
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        if controlled not in ("all", "trailing"):
            raise ValueError(f"controlled must be 'all' or 'trailing', got {controlled!r}")
        control_period_s = positive_number("control_period_s", control_period_s)
        dt = DEFAULT_DT_S[model]
        substeps = control_period_s / dt
        if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
            raise ValueError(f"control_period_s must be a whole multiple of the {model} model's time step {dt} s, got {control_period_s}")
        self.substeps = int(round(substeps))
        self.control_period_s = control_period_s
        self.sensor_noise_n = non_negative_number("sensor_noise_n", sensor_noise_n)
        self.sensor_bandwidth_hz = positive_number("sensor_bandwidth_hz", sensor_bandwidth_hz)
        self.loss_weight = non_negative_number("loss_weight", loss_weight)
        self.effort_weight = non_negative_number("effort_weight", effort_weight)
        self.filtered_reward = bool(filtered_reward)
        self._simulator_args = dict(
            catenary=catenary, pantograph=pantograph, speed_kmh=speed_kmh, n_pantographs=n_pantographs, spacing_m=spacing_m, model=model
        )
        self._sim = self._new_simulator()  # validates the configs and the speed now, not at reset
        self.n_pantographs = self._sim.n_pantographs
        self.controlled = np.arange(self.n_pantographs) if controlled == "all" else np.array([self.n_pantographs - 1])
        pan = self._sim.pantograph
        self.force_reference_n = (
            float(pan.static_force_n.sum()) if force_reference_n is None else positive_number("force_reference_n", force_reference_n)
        )
        self.actuator = Actuator(actuator, self.n_pantographs, dt, control_period_s)
        self._actuated = pan.actuator_mass
        supports = np.array(self._sim.catenary.config.support_positions_m)
        self._supports = supports
        n_c = len(self.controlled)
        self.action_space = spaces.Box(-1.0, 1.0, (n_c,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(OBSERVATION_PER_PANTOGRAPH) * n_c,), np.float32)
        self._scales = np.array([s for _, _, s in OBSERVATION_PER_PANTOGRAPH])
        # causal 2nd-order Butterworth at the EN 50317 band for the reward; first-order sensor filter
        self._reward_sos = scipy.signal.butter(2, MEASUREMENT_BAND_HZ, fs=1.0 / dt, output="sos")
        self._sensor_decay = math.exp(-2.0 * math.pi * self.sensor_bandwidth_hz * dt)

    def _new_simulator(self) -> Simulator:
        return Simulator(**self._simulator_args, record=True)

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._sim = self._new_simulator()
        self.actuator.reset()
        force = self._sim.contact_force_n
        zi = scipy.signal.sosfilt_zi(self._reward_sos)  # steady state for a constant input of 1
        self._reward_state = np.ascontiguousarray(zi[None] * force[:, None, None])
        self._measured_n = force.copy()
        self._actuator_history: list[np.ndarray] = []
        return self._observation(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=float).reshape(-1)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action must be finite, got {action.tolist()}")
        action = np.clip(action, -1.0, 1.0)
        command = np.zeros(self.n_pantographs)
        command[self.controlled] = action * self.actuator.config.force_limit_n
        forces = self.actuator.forces_over(command, self.substeps)
        self._sim.step(forces, self.substeps)
        raw = self._sim.last_call_contact_force_n
        self._actuator_history.append(forces)
        filtered = np.empty_like(raw)
        filter_contact_forces(raw, self._reward_sos, self._reward_state, self._measured_n, self._sensor_decay, filtered)
        seen = filtered if self.filtered_reward else raw
        # math.fsum: exactly rounded, so the reward cannot depend on how numpy vectorises a sum
        # over memory of a different alignment (a pickled copy must continue bit for bit)
        force_term = -math.fsum((((seen - self.force_reference_n) / self.force_reference_n) ** 2).ravel()) / seen.size
        loss_term = -self.loss_weight * float(np.count_nonzero(raw <= 0.0)) / raw.size
        effort_term = -self.effort_weight * math.fsum(action**2) / action.size
        reward = force_term + loss_term + effort_term
        z, _ = self._sim.pantograph_state
        terminated = bool(np.any(np.abs(z[:, -1]) > FAILURE_HEIGHT_M))
        truncated = self._sim.steps_left < self.substeps and not terminated
        info: dict[str, Any] = {
            "reward_force": force_term,
            "reward_loss": loss_term,
            "reward_effort": effort_term,
            "contact_force_n": raw[:, -1].copy(),
            "actuator_force_n": self.actuator.force_n.copy(),
        }
        if terminated or truncated:
            info["statistics"] = self.episode_statistics()
        return self._observation(), float(reward), terminated, truncated, info

    # -- helpers ---------------------------------------------------------------------------
    def episode_statistics(self) -> list[dict[str, float]]:
        """EN 50318/50367 statistics of the pass so far per pantograph, with the RMS actuator force."""
        stats = self._sim.result().statistics()
        history = np.concatenate(self._actuator_history) if self._actuator_history else np.zeros((1, self.n_pantographs))
        for p, s in enumerate(stats):
            s["rms_actuator_n"] = float(np.sqrt(np.mean(history[:, p] ** 2)))
        return stats

    def _observation(self) -> np.ndarray:
        z, zv = self._sim.pantograph_state
        positions = self._sim.positions_m
        noise = self.np_random.normal(0.0, self.sensor_noise_n, self.n_pantographs) if self.sensor_noise_n > 0 else 0.0
        measured = (self._measured_n + noise) / self.force_reference_n
        span = np.clip(np.searchsorted(self._supports, positions, side="right") - 1, 0, len(self._supports) - 2)
        phase = 2.0 * np.pi * (positions - self._supports[span]) / (self._supports[span + 1] - self._supports[span])
        speed = np.full(self.n_pantographs, self._sim.speed_m_per_s)
        a = self._actuated
        per = np.stack(
            [z[:, -1], zv[:, -1], z[:, a], zv[:, a], measured, self.actuator.force_n / self.actuator.config.force_limit_n, speed,
             np.sin(phase), np.cos(phase)],
            axis=1,
        )  # fmt: skip
        return (per[self.controlled] / self._scales).astype(np.float32).reshape(-1)
