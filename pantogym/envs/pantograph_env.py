"""Gymnasium environment: an actively controlled pantograph under a catenary."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..arguments import non_negative_number, positive_number
from ..config import ActuatorConfig, CatenaryConfig, ConfigError, DisturbanceConfig, NeighbourConfig, PantographConfig, load_actuator
from ..disturbances import NOMINAL, disturbance_config
from ..kernels.control import clip_finite_actions
from ..simulator import DEFAULT_DT_S, MODELS, Simulator
from .batch import FAILURE_HEIGHT_M, OBSERVATION_PER_PANTOGRAPH, ControlBatch, draw_sensor_noise, train_bus_ahead

__all__ = ["PantographEnv", "OBSERVATION_PER_PANTOGRAPH", "OBSERVATION_MODES", "DEFAULT_TRAIN_BUS_PREVIEW_M", "check_actions"]

OBSERVATION_MODES = ("measured", "pantograph", "full")  # what follows the measured block: nothing, masses, all
# Where the train bus previews the force the pantograph ahead measured, m ahead of the contact point
# [A: 0 m, the point under the pantograph; 2 m, about the distance the train runs in the actuator's
# 20 ms lag at 320 km/h (1.8 m); 5 m, the wavelength of the 20 Hz band's top there (4.4 m) and about a
# dropper interval; 10 m, beyond the pantograph's response time. A controller that keeps the farthest
# entry of past steps has the whole record up to it.]
DEFAULT_TRAIN_BUS_PREVIEW_M = (0.0, 2.0, 5.0, 10.0)


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Actions as float64 of ``shape``, clipped to [-1, 1]; anything but real numbers (strings, bools,
    complex, None, objects, ragged lists), a wrong shape, NaN or inf raises ValueError."""
    try:
        array = np.asarray(actions)
    except (ValueError, TypeError) as exc:  # ragged nesting
        raise ValueError(f"action must be an array of real numbers of shape {shape}, got {actions!r}") from exc
    # Only numbers: a cast to float would parse strings, turn bools into 1.0 and drop imaginary parts.
    if array.dtype.kind not in "fiu":
        raise ValueError(f"action must hold real numbers (as the float32 action space), got {type(actions).__name__} of {array.dtype}")
    actions = array.astype(np.float64, order="C")  # a copy: the caller's array stays as given
    if actions.shape != shape:
        actions = actions.reshape(-1) if actions.size == int(np.prod(shape)) and len(shape) == 1 else actions
        if actions.shape != shape:
            raise ValueError(f"action must have shape {shape}, got {actions.shape}")
    if not clip_finite_actions(actions.reshape(-1)):  # C-contiguous: the flat view clips ``actions`` in place
        raise ValueError(f"action must be finite, got {actions.tolist()}")
    return actions


class PantographEnv(gym.Env):
    """Active control of pantographs running under a railway catenary.

    A train runs at constant speed under one pass of a catenary section (by default the 2015
    benchmark catenary with its 3-mass pantograph at 320 km/h, where a passive pantograph on the
    ideal line sits at the EN 50367 limit sigma <= 0.3 Fm). The agent commands an actuator force on
    the pantograph's frame to smooth the contact force.

    ## The World

    By default each pass runs on a line drawn anew at ``reset`` from ``np_random``: the disturbances
    of ``pantogym/configs/disturbances/nominal.toml`` (:mod:`pantogym.disturbances`): dropper length
    errors entering the static state, a contact-wire height irregularity, turbulence on the
    pantograph's aerodynamic uplift, turbulent wind on the wires and the carbody roof's motion
    under the pantograph. So the seed draws the line, and ``reset``'s ``info["disturbances"]`` says
    what was drawn (RMS values, broken droppers); ``env.unwrapped.simulator.disturbances`` holds
    the arrays, and ``Simulator(..., disturbances=that)`` runs the same line again.
    ``disturbances=None`` is the ideal line (as v0), ``disturbances={"wire_wind": False}`` turns
    single disturbances off (names: ``pantogym.config.DISTURBANCE_SWITCHES``), and a config name,
    path or :class:`~pantogym.config.DisturbanceConfig` chooses other magnitudes.

    ``neighbour`` (a :class:`~pantogym.config.NeighbourConfig`: name such as ``"portal"`` or
    ``"headspan"``, path or loaded; default None) hangs a second track from the same support
    structures, with a passive train of its own (:mod:`pantogym.catenary.tracks`): it excites the
    own track through the supports, and the agent neither observes nor controls it, nor is
    rewarded for its contact force; it ends the episode only if its head leaves the wire (see
    Episode End). The disturbances act on the own track.

    ## Action Space

    ``Box(-1, 1, (n_controlled,), float32)``: the actuator command of each controlled pantograph as a
    fraction of the actuator's force limit (default +/-100 N). Actions outside [-1, 1] are clipped;
    NaN or infinite actions raise ``ValueError``. The actuator (default ``pantogym/configs/actuator/
    frame-20ms.toml``) follows the command with a first-order lag (20 ms), a rate limit (5 kN/s) and
    an optional transport delay; its force acts on the pantograph mass the pantograph config names
    (the frame), or on the head for an actuator config with ``applied_to = "head"``.

    ## Observation Space

    ``Box(-inf, inf, (n_obs,), float32)``. Per controlled pantograph (value / scale):

    | index | observation | unit | scale |
    |---|---|---|---|
    | 0 | head displacement from its static rest height (the wire's height at the supports), | m | 0.1 |
    |   | relative to the carbody roof (what a sensor on the roof measures) | | |
    | 1 | head velocity relative to the roof | m/s | 1 |
    | 2 | frame displacement relative to the roof (the mass the pantograph config names for the | m | 0.1 |
    |   | actuator) | | |
    | 3 | frame velocity relative to the roof | m/s | 1 |
    | 4 | measured contact force / F_ref: first-order low-pass at ``sensor_bandwidth_hz`` plus | 1 | 1 |
    |   | Gaussian noise of standard deviation ``sensor_noise_n`` (default 2 N) | | |
    | 5 | actuator force / force limit | 1 | 1 |
    | 6 | train speed | m/s | 100 |
    | 7, 8 | sin, cos of 2 pi times the position in the current span (0 at a support) | 1 | 1 |
    | 9 + 2 v | preview ``v``: static contact-wire height ``preview_m[v]`` ahead (design profile | m | 0.1 |
    |         | and irregularity, from the supports' height) | | |
    | 10 + 2 v | preview ``v``: static elasticity there (every dropper taut) | mm/N | 1 |

    so ``9 + 2 len(preview_m)`` entries per controlled pantograph (``preview_m`` default: none).

    With ``train_bus=True`` (the train bus joining the pantographs of one train; default off, which
    leaves the observation as above) the block of each controlled pantograph that has a pantograph
    ahead of it (index 0 leads; the one just ahead, ``p - 1``, is read) goes on with what that
    pantograph's sensors send (``n = 9 + 2 len(preview_m)``):

    | index | observation | unit | scale |
    |---|---|---|---|
    | n + 0 ... n + 5 | the pantograph ahead's entries 0-5 now (head and frame displacement and | | as 0-5 |
    |   | velocity relative to its roof, its measured contact force / F_ref, its actuator force | | |
    |   | / force limit), whether it is controlled or not | | |
    | n + 6 + b | the contact force / F_ref the pantograph ahead measured (low-pass and noise as | 1 | 1 |
    |   | entry 4) where it passed the point ``train_bus_preview_m[b]`` ahead of this contact | | |
    |   | point: linear between its recorded observations; 1 (F_ref) where it has no record | | |
    |   | (before the section's start, where the trailing pantograph waits) | | |

    so ``n + 6 + len(train_bus_preview_m)`` entries (default distances
    ``DEFAULT_TRAIN_BUS_PREVIEW_M`` = 0, 2, 5, 10 m). A pantograph with none ahead (the leading one
    with ``controlled="all"``) keeps its ``n`` entries, so there the blocks differ in size
    (``pantogym.controllers.PlantInfo.block_sizes``, ``pantogym.controllers.base.TrainBus.decode``).
    The record is the copy's own, kept for the whole pass and started anew at ``reset``. The
    trailing pantograph reaches a point ``spacing_m`` / speed (2.25 s at 200 m and 320 km/h) after
    the leading one, on the same static line (stiffness, irregularity, dropper errors), so the
    leading one's force there previews what it will meet.

    With ``observation="pantograph"`` every pantograph mass of every pantograph follows
    (displacement / 0.1 m, velocity / 1 m/s, relative to the roof, pairs in the pantograph config's
    order, pantograph by pantograph: state feedback). With ``observation="full"`` (for model-based research) the whole
    state follows: those pairs, then the catenary's state vector of the
    simulator (displacements / 0.1 m, then rates / 1 m/s): for the modal model the boundary DOFs
    (physical, m or rad) then the modal coordinates (unit-mass modes, m kg^0.5); for the exact one
    the FE DOFs. With the actuator, sensor and filter states in the measured block this is all the
    step depends on, the reward filter's two states per pantograph aside.

    ## Rewards

    Per control step: ``- mean_k ((F_k - F_ref) / F_ref)^2 - loss_weight * share_k(F_raw,k <= 0)
    - effort_weight * mean(action^2)``, over the physics steps k of the control period and the
    pantographs on the wire. F is the contact force through a causal 20 Hz low-pass (2nd-order
    Butterworth, the EN 50317 band; ``filtered_reward=False`` takes the raw force), F_raw the raw
    force. F_ref defaults to the pantograph's mean uplift force at the speed.

    Every reward is negative, so an episode cut short would pay less: the step that terminates an
    episode (see Episode End) is also charged for each control step the pass still had, at
    ``-(1 + loss_weight + effort_weight)`` (a step without contact, at full effort) or at that
    step's own reward if it was worse (``pantogym.kernels.control.termination_charge_per_step``). A
    terminated episode therefore returns less than any episode on the same plant that stays on
    the wire to the end (``charge_termination=False`` turns the charge off, as in v0). Each term
    is in ``info`` every step (``reward_force``, ``reward_loss``, ``reward_effort``,
    ``reward_termination``); they add up to the reward.

    ## Episode End

    ``truncated=True`` when the leading pantograph reaches the end of the section (one pass).
    ``terminated=True`` only if a pantograph head (a neighbouring train's too) leaves +/-``failure_height_m`` (default 0.5 m)
    around the contact wire's design height: the pantograph has left the wire, and the model no
    longer describes it. At the end,
    ``info["statistics"]`` holds, per pantograph, the EN 50318/50367 statistics of the pass from
    :mod:`pantogym.metrics` (the numbers ``pantogym simulate`` prints; of the part of the
    evaluation section the pass covered) and its RMS actuator force (``rms_actuator_n``); a
    pantograph whose pass terminated before the evaluation section has ``rms_actuator_n`` alone.

    ## Rendering

    ``render_mode="rgb_array"`` (needs matplotlib, ``pip install 'pantogym[plot]'``): the contact
    wire's height around the pantographs with the heads marked, and the last second of contact force.

    ## Arguments

    ``catenary``, ``pantograph``, ``actuator`` (names or paths of configs), ``speed_kmh``,
    ``n_pantographs`` and ``spacing_m``, ``controlled`` (``"all"`` or ``"trailing"``),
    ``control_period_s`` (default 5 ms), ``model`` (``"modal"`` default, or ``"exact"``),
    ``sensor_noise_n``, ``sensor_bandwidth_hz``, ``force_reference_n``, ``loss_weight``,
    ``effort_weight``, ``filtered_reward``, ``failure_height_m``, ``charge_termination``,
    ``preview_m``, ``observation`` (``"measured"``, ``"pantograph"`` or ``"full"``), ``train_bus``
    (True: the pantograph ahead's measurements, see Observation Space; ValueError with one
    pantograph, which has none ahead) and ``train_bus_preview_m`` (distances in m, each >= 0 and
    shorter than ``spacing_m``; only with ``train_bus=True``), ``disturbances`` and ``neighbour``
    (see The World), ``render_mode``.

    ## Version History

    * v1, later: the ``neighbour`` option (off by default: the plant is unchanged).
    * v1, later: the ``train_bus`` option (off by default: the observations are unchanged).
    * v1: the realistic world (see The World: a seed draws the line); the pantograph's observed
      displacements are relative to the roof; a terminated episode is charged for the rest of the
      pass (see Rewards), so that leaving the wire no longer ends the penalties early;
      ``info["reward_termination"]``.
    * v0: initial version: the ideal line, ``disturbances=None`` and ``charge_termination=False``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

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
        failure_height_m: float = FAILURE_HEIGHT_M,
        charge_termination: bool = True,
        preview_m: tuple[float, ...] | list[float] = (),
        observation: str = "measured",
        train_bus: bool = False,
        train_bus_preview_m: tuple[float, ...] | list[float] | None = None,
        disturbances: str | os.PathLike[str] | DisturbanceConfig | Mapping[str, bool] | None = NOMINAL,
        neighbour: str | os.PathLike[str] | NeighbourConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        if controlled not in ("all", "trailing"):
            raise ValueError(f"controlled must be 'all' or 'trailing', got {controlled!r}")
        if observation not in OBSERVATION_MODES:
            raise ValueError(f"observation must be one of {OBSERVATION_MODES}, got {observation!r}")
        control_period_s = positive_number("control_period_s", control_period_s)
        dt = DEFAULT_DT_S[model]
        substeps = control_period_s / dt
        if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
            raise ValueError(f"control_period_s must be a whole multiple of the {model} model's time step {dt} s, got {control_period_s}")
        self.control_period_s = control_period_s
        self.sensor_noise_n = non_negative_number("sensor_noise_n", sensor_noise_n)
        self.preview_m = tuple(non_negative_number(f"preview_m[{i}]", d) for i, d in enumerate(preview_m))
        if not isinstance(train_bus, (bool, np.bool_)):  # a string such as "no" would count as true
            raise ValueError(f"train_bus must be True or False, got {train_bus!r}")
        if not train_bus and train_bus_preview_m is not None:
            raise ValueError("train_bus_preview_m is the train bus's: pass train_bus=True with it (or leave it out)")
        self.train_bus = bool(train_bus)
        bus_preview = DEFAULT_TRAIN_BUS_PREVIEW_M if train_bus_preview_m is None else train_bus_preview_m
        if not isinstance(bus_preview, (tuple, list, np.ndarray)):
            raise ValueError(f"train_bus_preview_m must be a sequence of distances in m, got {train_bus_preview_m!r}")
        self.train_bus_preview_m = tuple(non_negative_number(f"train_bus_preview_m[{i}]", d) for i, d in enumerate(bus_preview))
        if not self.train_bus:
            self.train_bus_preview_m = ()
        self.observation_mode = observation
        self.sensor_bandwidth_hz = positive_number("sensor_bandwidth_hz", sensor_bandwidth_hz)
        self._batch_args = dict(
            sensor_bandwidth_hz=self.sensor_bandwidth_hz,
            loss_weight=non_negative_number("loss_weight", loss_weight),
            effort_weight=non_negative_number("effort_weight", effort_weight),
            filtered_reward=bool(filtered_reward),
            failure_height_m=positive_number("failure_height_m", failure_height_m),
            charge_termination=bool(charge_termination),
            preview_m=self.preview_m,
            state_block=OBSERVATION_MODES.index(observation),
        )
        self._force_reference_arg = None if force_reference_n is None else positive_number("force_reference_n", force_reference_n)
        self._simulator_args = dict(
            catenary=catenary, pantograph=pantograph, speed_kmh=speed_kmh, n_pantographs=n_pantographs, spacing_m=spacing_m, model=model,
            disturbances=disturbance_config(disturbances), neighbour=neighbour,
        )  # fmt: skip
        self.actuator_config = load_actuator(actuator)
        self._simulator_args["actuator_on"] = self.actuator_config.applied_to
        self._sim = self._new_simulator()  # validates the configs and the speed now, not at reset
        # The batch keeps a queue of the delayed commands: a delay as long as the pass would never act
        # (and an absurd one could not be allocated).
        pass_steps = self._sim.n_steps_total // round(substeps)
        if self.actuator_config.delay_s / control_period_s >= pass_steps:
            raise ConfigError(
                f"{self.actuator_config.source}: delay_s: must be shorter than the pass ({pass_steps} control steps of "
                f"{control_period_s} s), got {self.actuator_config.delay_s}"
            )
        self.n_pantographs = self._sim.n_pantographs
        self.controlled = np.arange(self.n_pantographs) if controlled == "all" else np.array([self.n_pantographs - 1])
        if self.train_bus and self.n_pantographs == 1:  # refused, not ignored: the option could add nothing
            raise ValueError("train_bus=True needs a pantograph ahead of a controlled one: n_pantographs must be at least 2, got 1")
        for i, d in enumerate(self.train_bus_preview_m):  # beyond the pantograph ahead: it has not been there
            if d >= self._sim.spacing_m:
                raise ValueError(f"train_bus_preview_m[{i}] must be shorter than spacing_m = {self._sim.spacing_m} m, got {d}")
        self._batch_args.update(train_bus=self.train_bus, train_bus_preview_m=self.train_bus_preview_m)
        self._batch = self._new_batch([self._sim])
        n_c = len(self.controlled)
        self.action_space = spaces.Box(-1.0, 1.0, (n_c,), np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self._batch.observation_size,), np.float32)

    # -- building ---------------------------------------------------------------------------
    def _new_simulator(self) -> Simulator:
        return Simulator(**self._simulator_args, record=True)

    def _new_batch(self, simulators: list[Simulator]) -> ControlBatch:
        """A batch over ``simulators`` (built by :meth:`_new_simulator`) with this env's settings."""
        pan = simulators[0].pantograph
        reference = float(pan.static_force_n.sum()) if self._force_reference_arg is None else self._force_reference_arg
        return ControlBatch(
            simulators, self.actuator_config, self.control_period_s, self.controlled, force_reference_n=reference, **self._batch_args
        )

    def _start_pass(self) -> None:
        """Put the plant at the start of a pass: the line's disturbances are drawn anew from
        ``np_random`` (a randomised env draws a new plant here)."""
        if self._sim.disturbance_config is None:
            self._sim.reset()
            return
        self._sim.redraw(self.np_random)
        self._batch.refresh_copy(0)

    def sensor_noise(self) -> np.ndarray:
        """Sensor noise (N) of one observation, one value per pantograph, drawn from ``np_random``."""
        return draw_sensor_noise(self.np_random, self.sensor_noise_n, self.n_pantographs)

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return self._batch.substeps

    @property
    def block_sizes(self) -> tuple[int, ...]:
        """Observation entries of each controlled pantograph's block, in the order of ``controlled``
        (they differ only with ``train_bus`` and the leading pantograph controlled)."""
        return self._batch.block_sizes

    @property
    def train_bus_ahead(self) -> tuple[int, ...]:
        """Per controlled pantograph, the pantograph whose measurements the train bus brings (-1: none)."""
        return tuple(int(a) for a in train_bus_ahead(self.controlled, self.train_bus))

    @property
    def force_reference_n(self) -> float:
        """F_ref of the reward and the measured-force observation, in N."""
        return self._batch.force_reference_n

    @property
    def simulator(self) -> Simulator:
        """The simulator of the current pass (read its state; stepping it directly desynchronises the env)."""
        return self._sim

    @property
    def actuator_force_n(self) -> np.ndarray:
        """Actuator force of each pantograph now, in N (a copy)."""
        return self._batch.actuator_force_n(0)

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._start_pass()
        info = {}
        if self._sim.disturbances is not None:
            info["disturbances"] = self._sim.disturbances.summary(self._sim.catenary)
        return self._batch.reset_copy(0, self.sensor_noise(), restart_simulator=False), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = check_actions(action, self.action_space.shape)
        report = self._batch.step(action[None], self.sensor_noise()[None], threads=False)
        info = report.info(0)
        terminated, truncated = bool(report.terminated[0]), bool(report.truncated[0])
        if terminated or truncated:
            info["statistics"] = self.episode_statistics()
        return report.obs[0], float(report.reward[0]), terminated, truncated, info

    def episode_statistics(self) -> list[dict[str, float]]:
        """EN 50318/50367 statistics of the pass so far per pantograph, with the RMS actuator force."""
        return self._batch.episode_statistics(0)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to the constructor")
            return None
        from ..plotting import render_frame  # matplotlib only when rendering

        return render_frame(self._sim, self.force_reference_n)

    # -- pickling: the numba batch is rebuilt around the unpickled simulator ------------------
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_batch"] = [a.copy() for a in self._batch.env_state(0)]
        return state

    def __setstate__(self, state: dict) -> None:
        env_state = state.pop("_batch")
        self.__dict__.update(state)
        self._batch = self._new_batch([self._sim])
        for target, value in zip(self._batch.env_state(0), env_state, strict=True):
            target[...] = value
