"""Copies of one plant stepped together: what the single and the vector environments share.

A :class:`ControlBatch` owns the actuator, sensor and reward-filter state of each copy and drives
:func:`pantogym.kernels.control.control_step` on the copies' simulators, one control period per
call. The single environment is a batch of one; the vector environment a batch of N (threads).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import scipy.signal

from ..config import ActuatorConfig
from ..kernels import control
from ..kernels.common import STATUS_NOT_FINITE, STATUS_OK, STATUS_PAST_END, newmark_coefficients
from ..kernels.control import termination_charge_per_step
from ..metrics import MEASUREMENT_BAND_HZ, MIN_STATISTICS_SAMPLES, section_mask
from ..simulator import SimulationError, Simulator

__all__ = [
    "ControlBatch", "StepReport", "draw_sensor_noise", "termination_charge_per_step", "OBSERVATION_PER_PANTOGRAPH", "FAILURE_HEIGHT_M",
    "PREVIEW_ELASTICITY_STEP_M", "TRAIN_BUS_MEASURED", "train_bus_ahead",
]  # fmt: skip

# (name, unit, scale): observation entry = value / scale; one block per controlled pantograph.
OBSERVATION_PER_PANTOGRAPH = (
    ("head displacement", "m", 0.1),
    ("head velocity", "m/s", 1.0),
    ("frame displacement", "m", 0.1),
    ("frame velocity", "m/s", 1.0),
    ("measured contact force / F_ref", "1", 1.0),
    ("actuator force / force limit", "1", 1.0),
    ("speed", "m/s", 100.0),
    ("sin(2 pi position in span)", "1", 1.0),
    ("cos(2 pi position in span)", "1", 1.0),
)
# The train bus's entries of the pantograph ahead now: the first six of OBSERVATION_PER_PANTOGRAPH
# (its speed is the train's, and its span phase is not what the pantograph behind meets).
TRAIN_BUS_MEASURED = OBSERVATION_PER_PANTOGRAPH[: control.N_TRAIN_BUS_MEASURED]
FAILURE_HEIGHT_M = 0.5  # [A] head this far from the wire's design height: off the wire, outside the model
PREVIEW_ELASTICITY_STEP_M = 0.5  # grid of the preview's elasticity table [A: droppers lie >= 4 m apart]


def train_bus_ahead(controlled: np.ndarray, train_bus: bool) -> np.ndarray:
    """Per controlled pantograph, the pantograph ahead of it whose measurements the train bus
    brings (-1: none, the leader itself, or the bus is off). Pantograph 0 leads; the one just ahead
    is read [A: of the pantographs ahead it passed the points last, so its record is the latest of
    the wire there, and on a train of two it is the only one]."""
    controlled = np.asarray(controlled, dtype=np.int64)
    return np.where(controlled > 0, controlled - 1, -1) if train_bus else np.full(len(controlled), -1, dtype=np.int64)


def draw_sensor_noise(rng: np.random.Generator, sigma_n: float, n_pantographs: int) -> np.ndarray:
    """Sensor noise (N) of one observation, one value per pantograph (no draw when ``sigma_n`` is 0)."""
    return rng.normal(0.0, sigma_n, n_pantographs) if sigma_n > 0 else np.zeros(n_pantographs)


REWARD_TERMS = ("reward_force", "reward_loss", "reward_effort", "reward_termination")  # info keys, StepReport.reward_terms' columns


class StepReport(NamedTuple):
    """What one control period gave, one row per copy (see :meth:`ControlBatch.step`)."""

    obs: np.ndarray  # (n, n_obs) float32
    reward: np.ndarray  # (n,): the sum of the reward terms
    reward_terms: np.ndarray  # (n, 4): force, loss, effort and termination terms (REWARD_TERMS)
    terminated: np.ndarray  # (n,) bool: a head left the wire
    truncated: np.ndarray  # (n,) bool: the end of the pass, not terminated
    contact_force_n: np.ndarray  # (n, n_p): raw contact force at the last physics step
    actuator_force_n: np.ndarray  # (n, n_p)

    def info(self, i: int) -> dict[str, Any]:
        """The single environment's ``info`` of copy ``i`` (without the end-of-episode statistics)."""
        return {
            **dict(zip(REWARD_TERMS, self.reward_terms[i].tolist())),
            "contact_force_n": self.contact_force_n[i].copy(),
            "actuator_force_n": self.actuator_force_n[i].copy(),
        }


class ControlBatch:
    """Simulators of one plant, with the actuator, sensor and reward state of each, stepped by one numba call.

    Args:
        simulators: simulators built with the same arguments (``record=True``).
        actuator: loaded actuator config.
        control_period_s: a whole number of the simulators' time steps.
        controlled: indices of the pantographs the actions drive.
        sensor_bandwidth_hz, force_reference_n, loss_weight, effort_weight, filtered_reward,
            failure_height_m, charge_termination: as the environment's arguments of the same names.
        preview_m: distances ahead (m) at which the observation holds the static height and elasticity.
        train_bus: extend the block of each controlled pantograph with one ahead of it by that one's
            measurements now and its measured contact force recorded at ``train_bus_preview_m`` ahead.
        train_bus_preview_m: distances ahead (m, each >= 0 and shorter than the spacing) of the train bus's recorded forces.
        state_block: what follows the measured block: 0 nothing, 1 every pantograph mass's state, 2 those and the catenary's.
    """

    def __init__(
        self,
        simulators: Sequence[Simulator],
        actuator: ActuatorConfig,
        control_period_s: float,
        controlled: np.ndarray,
        *,
        sensor_bandwidth_hz: float,
        force_reference_n: float,
        loss_weight: float,
        effort_weight: float,
        filtered_reward: bool,
        failure_height_m: float = FAILURE_HEIGHT_M,
        charge_termination: bool = True,
        preview_m: tuple[float, ...] = (),
        train_bus: bool = False,
        train_bus_preview_m: tuple[float, ...] = (),
        state_block: int = 0,
    ) -> None:
        self.simulators = list(simulators)
        sim = self.simulators[0]
        self.n_copies, self.n_pantographs = len(self.simulators), sim.n_pantographs
        n_all = sim.n_simulated_pantographs  # a neighbouring train's follow the own ones: passive, in the physics only
        self.dt_s = sim.dt_s
        self.substeps = int(round(control_period_s / sim.dt_s))
        self.actuator = actuator
        self.delay_periods = int(round(actuator.delay_s / control_period_s))
        self.controlled = np.ascontiguousarray(controlled, dtype=np.int64)
        self.force_reference_n = force_reference_n
        self.charge_termination = charge_termination
        self.reward_sos = scipy.signal.butter(2, MEASUREMENT_BAND_HZ, fs=1.0 / sim.dt_s, output="sos")
        floats = np.zeros(control.N_FLOAT_PARAMS)
        floats[control.P_ACTUATOR_DECAY] = math.exp(-sim.dt_s / actuator.time_constant_s)
        floats[control.P_ACTUATOR_MAX_CHANGE_N] = actuator.rate_limit_n_per_s * sim.dt_s
        floats[control.P_FORCE_LIMIT_N] = actuator.force_limit_n
        floats[control.P_SENSOR_DECAY] = math.exp(-2.0 * math.pi * sensor_bandwidth_hz * sim.dt_s)
        floats[control.P_FORCE_REFERENCE_N] = force_reference_n
        floats[control.P_LOSS_WEIGHT] = loss_weight
        floats[control.P_EFFORT_WEIGHT] = effort_weight
        floats[control.P_SPEED_M_PER_S] = sim.speed_m_per_s
        floats[control.P_DT_S] = sim.dt_s
        floats[control.P_FAILURE_HEIGHT_M] = failure_height_m
        floats[control.P_NEWMARK_A1_PER_S] = newmark_coefficients(sim.dt_s, sim.newmark_gamma)[1]
        ints = np.zeros(control.N_INT_PARAMS, dtype=np.int64)
        ints[control.P_FRAME_MASS] = sim.pantograph.frame_mass
        ints[control.P_FILTERED_REWARD] = int(filtered_reward)
        ints[control.P_STATE_BLOCK] = state_block
        ints[control.P_OWN_PANTOGRAPHS] = self.n_pantographs
        ints[control.P_STEPS_TOTAL] = sim.n_steps_total
        ints[control.P_CHARGE_TERMINATION] = int(charge_termination)
        self.preview_m = np.asarray(preview_m, dtype=float)
        self.train_bus_ahead = train_bus_ahead(self.controlled, train_bus)
        self.train_bus_preview_m = np.asarray(train_bus_preview_m if train_bus else (), dtype=float)
        self._shared_env_params = (self.controlled, floats, ints)
        self._bus_params = (self.train_bus_ahead, self.train_bus_preview_m)
        for a in (*self._shared_env_params, *self._bus_params):
            a.flags.writeable = False
        n_m = sim.pantograph.n_masses
        own = control.N_MEASURED + 2 * len(self.preview_m)
        bus = control.N_TRAIN_BUS_MEASURED + len(self.train_bus_preview_m)
        # observation entries of each controlled pantograph's block, in the order of ``controlled``
        self.block_sizes = tuple(own + (bus if a >= 0 else 0) for a in self.train_bus_ahead)
        self.observation_size = sum(self.block_sizes)
        # The train bus records every observation of the pass (one per control period, and the reset's),
        # preallocated: a step appends a row, never grows an array.
        n_records = sim.n_steps_total // self.substeps + 1 if (self.train_bus_ahead >= 0).any() else 0
        if state_block >= 1:
            self.observation_size += 2 * self.n_pantographs * n_m
        if state_block == 2:
            self.observation_size += 2 * sim.kernel_arrays()[0][0].shape[0]
        # Python-side references to what the copies' typed list holds: a typed list indexed (or filled)
        # from Python compiles its methods in every new process (about 2 s each; numba does not cache them)
        self._copies = None
        self._env_states, self._sim_states, self._env_params = [], [], []
        for i, s in enumerate(self.simulators):
            if s.kernel is not sim.kernel or s.dt_s != sim.dt_s:
                raise ValueError("the simulators of a batch must share their arguments")
            env_state = (
                np.zeros(n_all), np.zeros((self.delay_periods, n_all)), np.zeros(1, dtype=np.int64),
                np.zeros((n_all, self.reward_sos.shape[0], 2)), np.zeros(n_all), np.zeros(n_all),
                np.zeros(n_records), np.zeros((n_records, self.n_pantographs)), np.zeros(1, dtype=np.int64),
            )  # fmt: skip
            self._env_states.append(env_state)
            copy = self._copy_tuple(i)
            if self._copies is None:
                self._copies = control.new_copy_list(copy)
            else:
                control.append_copy(self._copies, copy)
        self._status = np.zeros(self.n_copies, dtype=np.int64)
        self._all_active = np.ones(self.n_copies, dtype=np.bool_)
        self._all_active.flags.writeable = False

    def _copy_tuple(self, i: int) -> tuple:
        """Copy ``i``'s tuple for the kernel, from its simulator's current arrays (and keep the
        Python-side references to them)."""
        sim = self.simulators[i]
        state, sim_params, work, records, diagnostics = sim.kernel_arrays()
        env_params = (*self._shared_env_params, *self._plant_env_params(sim), self.reward_sos, *self._bus_params)
        if i < len(self._sim_states):
            self._sim_states[i], self._env_params[i] = state, env_params
        else:
            self._sim_states.append(state)
            self._env_params.append(env_params)
        return (self._env_states[i], state, work, records, diagnostics, sim_params, env_params)

    def _plant_env_params(self, sim: Simulator) -> tuple[np.ndarray, ...]:
        """What the observation reads of one copy's plant: supports, scales, start positions, the
        preview's tables of static height and elasticity, and the roof's motion per physics step."""
        if len(self.preview_m):  # on the FE stations: the height there is the simulator's own
            table_x, table_height = sim.static_contact_height_m
            elasticity_x, elasticity = sim.catenary.elasticity_profile_mm_per_n(PREVIEW_ELASTICITY_STEP_M)
            elasticity = np.interp(table_x, elasticity_x, elasticity)
        else:
            table_x = table_height = elasticity = np.zeros(1)
        scales = np.array([s for _, _, s in OBSERVATION_PER_PANTOGRAPH])
        supports = np.array(sim.catenary.config.support_positions_m)
        drawn = sim.disturbances
        if drawn is not None and drawn.roof_displacement_m.any():
            roof = np.ascontiguousarray(np.stack([drawn.roof_displacement_m, drawn.roof_velocity_m_per_s], axis=-1))
        else:
            roof = np.zeros((0, self.n_pantographs, 2))
        params = (supports, scales, np.array(sim.start_x_m), self.preview_m.copy(), table_x, table_height, elasticity, roof)
        for a in params:
            a.flags.writeable = False
        return params

    def refresh_copy(self, i: int) -> None:
        """Take copy ``i``'s simulator's arrays anew (after :meth:`Simulator.redraw` drew a new plant)."""
        control.set_copy(self._copies, i, self._copy_tuple(i))

    def reset_copy(self, i: int, noise_n: np.ndarray, *, restart_simulator: bool = True) -> np.ndarray:
        """Restart copy ``i`` (simulator, actuator, filters) and return its first observation."""
        sim = self.simulators[i]
        if restart_simulator:
            sim.reset()
        force = sim.contact_force_n
        actuator_force, queue, queue_index, reward_state, sensor_state, effort_sq, _, _, bus_count = self._env_states[i]
        actuator_force[:] = 0.0
        queue[:] = 0.0
        queue_index[:] = 0
        zi = scipy.signal.sosfilt_zi(self.reward_sos)  # steady state for a constant input of 1
        reward_state[...] = zi[None] * force[:, None, None]
        sensor_state[:] = force
        effort_sq[:] = 0.0
        bus_count[:] = 0  # the train bus's record starts anew (observe writes the first row)
        obs = np.zeros(self.observation_size, dtype=np.float32)
        control.observe(self._env_states[i], self._sim_states[i], self._env_params[i], np.ascontiguousarray(noise_n, dtype=float), obs)
        return obs

    def step(self, actions: np.ndarray, noise_n: np.ndarray, *, threads: bool, active: np.ndarray | None = None) -> StepReport:
        """One control period for every copy (or those where ``active``): ``actions`` (n, n_c)
        clipped fractions of the force limit, ``noise_n`` (n, n_p). Rows of inactive copies are zeros."""
        # Few numpy calls on these small arrays (the kernel does the episode's bookkeeping): each
        # costs microseconds, as much as the Python around a single copy's physics can afford
        # (docs/performance.md).
        active = self._all_active if active is None else active
        n, n_all = self.n_copies, self.simulators[0].n_simulated_pantographs
        obs = np.zeros((n, self.observation_size), dtype=np.float32)
        terms, reward, forces = np.zeros((n, 4)), np.zeros(n), np.zeros((n, 2, n_all))
        terminated, truncated = np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
        status = self._status
        status.fill(STATUS_OK)
        threads = threads and n > 1  # one copy: no thread launch
        control.control_step(
            threads, self.substeps, active, actions, noise_n, self._copies, obs, terms, reward, terminated, truncated, forces, status
        )
        if status.any():  # STATUS_OK is 0
            i = int(status.nonzero()[0][0])
            if status[i] == STATUS_PAST_END:  # nothing moved
                raise SimulationError(f"copy {i} reached the end of its pass; reset it before stepping")
            what = "a non-finite state" if status[i] == STATUS_NOT_FINITE else "a system that is not positive definite"
            raise SimulationError(f"copy {i}: the simulation reached {what} at t = {self.simulators[i].time_s:.4f} s")
        own = slice(self.n_pantographs)
        return StepReport(obs, reward, terms, terminated, truncated, forces[:, 0, own], forces[:, 1, own])

    def env_state(self, i: int) -> tuple[np.ndarray, ...]:
        """Copy ``i``'s actuator, sensor, reward-filter and train-bus arrays (live; see pantogym.kernels.control)."""
        return self._env_states[i]

    def steps_left(self, i: int) -> int:
        return self.simulators[i].steps_left

    def actuator_force_n(self, i: int) -> np.ndarray:
        """Actuator force of each own pantograph of copy ``i`` now, in N (a copy)."""
        return self._env_states[i][0][: self.n_pantographs].copy()

    def contact_force_n(self, i: int) -> np.ndarray:
        """Raw contact force of each own pantograph of copy ``i`` at the last physics step, in N (a copy)."""
        return self.simulators[i].contact_force_n[: self.n_pantographs]

    def episode_statistics(self, i: int) -> list[dict[str, float]]:
        """EN 50318/50367 statistics of copy ``i``'s pass so far per pantograph, with its RMS actuator
        force. A pantograph whose record holds fewer than two samples of the evaluation section (a
        pass terminated before it) has its RMS actuator force alone: there is nothing to evaluate."""
        sim = self.simulators[i]
        result = sim.result()
        effort_sq = self._env_states[i][5]
        stats = []
        for p in range(self.n_pantographs):  # the own train's
            covered = section_mask(result.position_m[p], result.evaluation_range_m).sum() >= MIN_STATISTICS_SAMPLES
            s = result.pantograph_statistics(p) if covered else {}
            s["rms_actuator_n"] = float(np.sqrt(effort_sq[p] / max(sim.step_index, 1)))
            stats.append(s)
        return stats
