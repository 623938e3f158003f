"""What every controller shares: the env it was built for, the observation decoded into physical units."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from ..envs.batch import OBSERVATION_PER_PANTOGRAPH
from ..kernels.control import N_MEASURED

__all__ = ["Controller", "Measurements", "PassiveController", "PlantInfo", "pantograph_states"]


@dataclass(frozen=True)
class PlantInfo:
    """What a controller needs to know of the env it acts on (read from the env, never assumed)."""

    n_controlled: int
    controlled: tuple[int, ...]  # indices of the controlled pantographs (0 leads)
    n_pantographs: int
    n_masses: int
    block_size: int  # observation entries per controlled pantograph
    force_reference_n: float
    force_limit_n: float
    control_period_s: float
    sensor_bandwidth_hz: float
    catenary: Any
    pantograph: Any
    actuator: Any
    speed_kmh: float
    span_length_m: float

    @classmethod
    def of(cls, env: gym.Env) -> PlantInfo:
        base = env.unwrapped
        sim = base.simulator
        supports = np.array(sim.catenary.config.support_positions_m)
        return cls(
            n_controlled=len(base.controlled),
            controlled=tuple(int(c) for c in base.controlled),
            n_pantographs=base.n_pantographs,
            n_masses=sim.pantograph.n_masses,
            block_size=N_MEASURED + 2 * len(base.preview_m),
            force_reference_n=base.force_reference_n,
            force_limit_n=base.actuator_config.force_limit_n,
            control_period_s=base.control_period_s,
            sensor_bandwidth_hz=base.sensor_bandwidth_hz,
            catenary=sim.catenary.config,
            pantograph=sim.pantograph.config,
            actuator=base.actuator_config,
            speed_kmh=sim.speed_kmh,
            span_length_m=float(np.median(np.diff(supports))),
        )


@dataclass(frozen=True)
class Measurements:
    """The measured block of the observation, per controlled pantograph, in physical units."""

    head_m: np.ndarray
    head_velocity_m_per_s: np.ndarray
    frame_m: np.ndarray
    frame_velocity_m_per_s: np.ndarray
    contact_force_n: np.ndarray
    actuator_force_n: np.ndarray
    span_phase_rad: np.ndarray  # 0 at a support, 2 pi at the next

    @classmethod
    def decode(cls, obs: np.ndarray, plant: PlantInfo) -> Measurements:
        blocks = np.asarray(obs, dtype=float)[: plant.n_controlled * plant.block_size].reshape(plant.n_controlled, plant.block_size)
        scaled = blocks[:, :N_MEASURED] * np.array([s for _, _, s in OBSERVATION_PER_PANTOGRAPH])
        phase = np.mod(np.arctan2(scaled[:, 7], scaled[:, 8]), 2.0 * math.pi)
        return cls(
            head_m=scaled[:, 0],
            head_velocity_m_per_s=scaled[:, 1],
            frame_m=scaled[:, 2],
            frame_velocity_m_per_s=scaled[:, 3],
            contact_force_n=scaled[:, 4] * plant.force_reference_n,
            actuator_force_n=scaled[:, 5] * plant.force_limit_n,
            span_phase_rad=phase,
        )


def pantograph_states(obs: np.ndarray, plant: PlantInfo) -> np.ndarray:
    """(n_controlled, 2 n_m) displacements (m) then velocities (m/s) of every mass of each
    controlled pantograph, from an observation with ``observation="pantograph"`` or ``"full"``."""
    start = plant.n_controlled * plant.block_size
    masses = np.asarray(obs[start : start + 2 * plant.n_pantographs * plant.n_masses], dtype=float)
    if masses.size != 2 * plant.n_pantographs * plant.n_masses:
        raise ValueError("this controller needs the pantograph's whole state (env keyword observation='pantograph')")
    pairs = masses.reshape(plant.n_pantographs, plant.n_masses, 2)[list(plant.controlled)]
    scale_z, scale_v = OBSERVATION_PER_PANTOGRAPH[0][2], OBSERVATION_PER_PANTOGRAPH[1][2]
    return np.concatenate([pairs[:, :, 0] * scale_z, pairs[:, :, 1] * scale_v], axis=1)


class Controller:
    """A controller acting on the env's observation: ``action = controller(obs)``; ``reset()`` between episodes.

    ``env_kwargs``: what the controller needs of the env beyond its defaults (e.g. the full state).
    """

    name = "controller"
    env_kwargs: dict[str, Any] = {}

    def __init__(self, plant: PlantInfo) -> None:
        self.plant = plant

    def reset(self) -> None:
        """Forget the past (a new episode)."""

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        """The actuator force command (N) per controlled pantograph."""
        raise NotImplementedError

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        command = self.force_command_n(obs)
        return np.clip(command / self.plant.force_limit_n, -1.0, 1.0).astype(np.float32)


class PassiveController(Controller):
    """No actuation: the reference every result is compared with."""

    name = "passive"

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(self.plant.n_controlled)
