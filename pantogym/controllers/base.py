"""What every controller shares: the env it was built for, the observation decoded into physical units."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from ..envs.batch import OBSERVATION_PER_PANTOGRAPH, TRAIN_BUS_MEASURED
from ..kernels.control import N_MEASURED, N_TRAIN_BUS_MEASURED

__all__ = ["Controller", "Measurements", "PassiveController", "PlantInfo", "TrainBus", "pantograph_states"]


@dataclass(frozen=True)
class PlantInfo:
    """What a controller needs to know of the env it acts on (read from the env, never assumed)."""

    n_controlled: int
    controlled: tuple[int, ...]  # indices of the controlled pantographs (0 leads)
    n_pantographs: int
    n_masses: int
    block_sizes: tuple[int, ...]  # observation entries of each controlled pantograph's block, in the order of ``controlled``
    force_reference_n: float
    force_limit_n: float
    control_period_s: float
    sensor_bandwidth_hz: float
    catenary: Any
    pantograph: Any
    actuator: Any
    speed_kmh: float
    span_length_m: float
    preview_m: tuple[float, ...] = ()  # the static preview's distances (m)
    train_bus_ahead: tuple[int, ...] = ()  # per controlled pantograph, the one the train bus reads (-1: none); () when off
    train_bus_preview_m: tuple[float, ...] = ()  # distances (m) of the train bus's recorded forces

    @property
    def block_size(self) -> int:
        """Observation entries per controlled pantograph, where every block has the same size
        (ValueError where they differ: the train bus with the leading pantograph controlled; use
        ``block_sizes`` and ``block_offsets`` there)."""
        if len(set(self.block_sizes)) != 1:
            raise ValueError(f"the controlled pantographs' observation blocks differ in size {self.block_sizes}; use block_sizes")
        return self.block_sizes[0]

    @property
    def block_offsets(self) -> tuple[int, ...]:
        """Where each controlled pantograph's block starts in the observation."""
        return tuple(int(o) for o in np.concatenate([[0], np.cumsum(self.block_sizes)[:-1]]))

    @property
    def measured_size(self) -> int:
        """The controlled pantographs' blocks together: where a state block (``observation="pantograph"``) starts."""
        return int(sum(self.block_sizes))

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
            block_sizes=tuple(int(b) for b in base.block_sizes),
            force_reference_n=base.force_reference_n,
            force_limit_n=base.actuator_config.force_limit_n,
            control_period_s=base.control_period_s,
            sensor_bandwidth_hz=base.sensor_bandwidth_hz,
            catenary=sim.catenary.config,
            pantograph=sim.pantograph.config,
            actuator=base.actuator_config,
            speed_kmh=sim.speed_kmh,
            span_length_m=float(np.median(np.diff(supports))),
            preview_m=tuple(base.preview_m),
            train_bus_ahead=base.train_bus_ahead if base.train_bus else (),
            train_bus_preview_m=tuple(base.train_bus_preview_m),
        )


def _measured_fields(scaled: np.ndarray, plant: PlantInfo) -> dict[str, np.ndarray]:
    """Entries 0-5 of measured blocks (rows; already times their observation scales) in physical
    units: the own block's and the train bus's share the layout (``TRAIN_BUS_MEASURED``)."""
    return {
        "head_m": scaled[:, 0],
        "head_velocity_m_per_s": scaled[:, 1],
        "frame_m": scaled[:, 2],
        "frame_velocity_m_per_s": scaled[:, 3],
        "contact_force_n": scaled[:, 4] * plant.force_reference_n,
        "actuator_force_n": scaled[:, 5] * plant.force_limit_n,
    }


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
        obs = np.asarray(obs, dtype=float)
        blocks = np.stack([obs[o : o + N_MEASURED] for o in plant.block_offsets])
        scaled = blocks * np.array([s for _, _, s in OBSERVATION_PER_PANTOGRAPH])
        phase = np.mod(np.arctan2(scaled[:, 7], scaled[:, 8]), 2.0 * math.pi)
        return cls(**_measured_fields(scaled, plant), span_phase_rad=phase)


def pantograph_states(obs: np.ndarray, plant: PlantInfo) -> np.ndarray:
    """(n_controlled, 2 n_m) displacements (m) then velocities (m/s) of every mass of each
    controlled pantograph, from an observation with ``observation="pantograph"`` or ``"full"``."""
    start = plant.measured_size
    masses = np.asarray(obs[start : start + 2 * plant.n_pantographs * plant.n_masses], dtype=float)
    if masses.size != 2 * plant.n_pantographs * plant.n_masses:
        raise ValueError("this controller needs the pantograph's whole state (env keyword observation='pantograph')")
    pairs = masses.reshape(plant.n_pantographs, plant.n_masses, 2)[list(plant.controlled)]
    scale_z, scale_v = OBSERVATION_PER_PANTOGRAPH[0][2], OBSERVATION_PER_PANTOGRAPH[1][2]
    return np.concatenate([pairs[:, :, 0] * scale_z, pairs[:, :, 1] * scale_v], axis=1)


@dataclass(frozen=True)
class TrainBus:
    """The train bus's entries of the observation (env keyword ``train_bus=True``), in physical
    units: one row per controlled pantograph, NaN in the rows of those with no pantograph ahead
    (``has_leader`` False: the leading one). The "leader" of a row is the pantograph just ahead of it.

    ``preview_force_n[:, b]`` is the contact force (N) the leader measured where it passed the point
    ``preview_m[b]`` (m) ahead of this pantograph's contact point (F_ref where it has no record)."""

    has_leader: np.ndarray  # (n_c,) bool
    leader: np.ndarray  # (n_c,) the pantograph ahead, -1 where none
    head_m: np.ndarray  # the leader's head displacement relative to its roof, m
    head_velocity_m_per_s: np.ndarray
    frame_m: np.ndarray
    frame_velocity_m_per_s: np.ndarray
    contact_force_n: np.ndarray  # the leader's measured contact force now, N
    actuator_force_n: np.ndarray  # the leader's actuator force now, N (0 if it is not controlled)
    preview_m: tuple[float, ...]  # distances ahead (m) of ``preview_force_n``'s columns
    preview_force_n: np.ndarray  # (n_c, n_b), N

    @classmethod
    def decode(cls, obs: np.ndarray, plant: PlantInfo) -> TrainBus:
        """The train-bus entries of ``obs``; ValueError if the env has no train bus."""
        if not plant.train_bus_ahead:
            raise ValueError("this observation has no train bus: make the env with train_bus=True (and at least two pantographs)")
        obs = np.asarray(obs, dtype=float)
        n_c, n_b = plant.n_controlled, len(plant.train_bus_preview_m)
        now = np.full((n_c, N_TRAIN_BUS_MEASURED), np.nan)
        preview = np.full((n_c, n_b), np.nan)
        own = N_MEASURED + 2 * len(plant.preview_m)
        for c, (offset, ahead) in enumerate(zip(plant.block_offsets, plant.train_bus_ahead)):
            if ahead >= 0:
                start = offset + own
                now[c] = obs[start : start + N_TRAIN_BUS_MEASURED]
                preview[c] = obs[start + N_TRAIN_BUS_MEASURED : start + N_TRAIN_BUS_MEASURED + n_b]
        now = now * np.array([s for _, _, s in TRAIN_BUS_MEASURED])
        leader = np.array(plant.train_bus_ahead, dtype=int)
        return cls(
            has_leader=leader >= 0,
            leader=leader,
            **_measured_fields(now, plant),
            preview_m=plant.train_bus_preview_m,
            preview_force_n=preview * OBSERVATION_PER_PANTOGRAPH[4][2] * plant.force_reference_n,
        )

    def preview_force_at(self, lead_m: float) -> np.ndarray:
        """(n_c,) the leader's recorded force (N) ``lead_m`` ahead, linear between the previewed
        distances (ValueError outside them: the observation holds nothing beyond)."""
        distances = np.asarray(self.preview_m, dtype=float)
        if not len(distances) or not distances.min() <= lead_m <= distances.max():
            raise ValueError(f"lead_m = {lead_m} m lies outside the train bus's preview distances {self.preview_m} m")
        order = np.argsort(distances)
        return np.array([np.interp(lead_m, distances[order], row[order]) for row in self.preview_force_n])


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
