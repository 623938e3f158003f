"""Native Gymnasium vector environment: N copies of one plant stepped by one numba call on threads."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numba
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .batch import REWARD_TERMS, draw_sensor_noise
from .pantograph_env import PantographEnv, check_actions

__all__ = ["PantographVectorEnv"]


class PantographVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`PantographEnv` with the same arguments, stepped together.

    Reached as ``gym.make_vec("pantogym/Pantograph-v1", num_envs=N,
    vectorization_mode="vector_entry_point")`` (also ``DualPantograph-v1`` and the v0 ids); keyword arguments are
    those of :class:`PantographEnv`, plus:

    * ``autoreset_mode``: ``"next_step"`` (default, Gymnasium's default: the step after an episode's
      end resets that copy and returns its first observation with reward 0) or ``"same_step"`` (the
      copy resets within the step that ended it; ``info["final_obs"]`` and ``info["final_info"]``
      hold what the ended episode returned), declared in ``metadata["autoreset_mode"]``;
    * ``threads``: spread the copies over numba's threads (default True; ``NUMBA_NUM_THREADS`` caps
      them), and reset several copies at once on as many Python threads (a realistic line's draw
      releases the GIL in numpy's FFTs and large array operations). Results do not depend on it.

    Step for step it returns what N single environments would, seeded ``seed + i`` (as
    ``SyncVectorEnv``): each copy draws its sensor noise from its own generator, and with
    ``train_bus=True`` keeps its own record of the leading pantograph's measurements (started anew
    when that copy resets). ``reset`` takes an
    int seed, a list of seeds (None entries keep that copy's generator) and
    ``options={"reset_mask": mask}``. Infos are Gymnasium's vector infos (array per key with a
    ``_key`` mask). The randomised environment redraws its plant at every reset and has no native
    vector form; use ``vectorization_mode="sync"`` or ``"async"`` for it.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, threads: bool = True, **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        modes = {"nextstep": AutoresetMode.NEXT_STEP, "samestep": AutoresetMode.SAME_STEP}  # "next_step" or "NextStep" alike
        key = autoreset_mode.value if isinstance(autoreset_mode, AutoresetMode) else str(autoreset_mode)
        mode = modes.get(key.replace("_", "").lower())
        if mode is None:
            raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step' (or an AutoresetMode of them), got {autoreset_mode!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError("the vector environment does not render; render a single environment (render_mode='rgb_array')")
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.threads = bool(threads)
        self.num_envs = int(num_envs)
        self.template = PantographEnv(**kwargs)  # validates the arguments; its simulator is copy 0's
        simulators = [self.template.simulator] + [self.template._new_simulator() for _ in range(self.num_envs - 1)]
        self._batch = self.template._new_batch(simulators)
        self.single_action_space = self.template.action_space
        self.single_observation_space = self.template.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._generators: list[np.random.Generator | None] = [None] * self.num_envs
        self._needs_reset = np.ones(self.num_envs, dtype=np.bool_)  # before the first reset: every copy
        self._observations = np.zeros((self.num_envs, self._batch.observation_size), dtype=np.float32)
        self._started = False
        self._reset_pool: ThreadPoolExecutor | None = None  # built at the first reset of several copies

    def _generator(self, i: int) -> np.random.Generator:
        if self._generators[i] is None:
            self._generators[i], _ = seeding.np_random()
        return self._generators[i]

    def _noise(self, i: int) -> np.ndarray:
        return draw_sensor_noise(self._generator(i), self.template.sensor_noise_n, self._batch.n_pantographs)

    def _reset_copy(self, i: int) -> None:
        sim = self._batch.simulators[i]
        if sim.disturbance_config is not None:  # a new line for each pass, drawn as a single env draws it
            sim.redraw(self._generator(i))
            self._batch.refresh_copy(i)
        self._observations[i] = self._batch.reset_copy(i, self._noise(i))
        self._needs_reset[i] = False

    def _reset_copies(self, copies: np.ndarray) -> None:
        """Reset these copies (into ``_observations``). Each draws from its own generator into its own
        simulator and batch slot, so the order they run in, or running them side by side, changes
        nothing."""
        n_threads = numba.get_num_threads() if self.threads else 1
        if len(copies) < 2 or n_threads < 2:
            for i in copies:
                self._reset_copy(i)
            return
        if self._reset_pool is None:
            self._reset_pool = ThreadPoolExecutor(n_threads, thread_name_prefix="pantogym-reset")
        for done in [self._reset_pool.submit(self._reset_copy, i) for i in copies]:
            done.result()  # raises a copy's error, the first copy's first

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds: list[int | None] = [int(seed) + i for i in range(self.num_envs)]
        elif seed is None:
            seeds = [None] * self.num_envs
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int, None or a list of {self.num_envs} seeds, got {len(seeds)}")
        options = dict(options or {})
        mask = np.asarray(options.pop("reset_mask", np.ones(self.num_envs, dtype=np.bool_)))
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; the only one is 'reset_mask'")
        if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got {mask.dtype} {mask.shape}")
        if not self._started and not mask.all():
            raise ValueError("the first reset must reset every copy")
        copies = np.flatnonzero(mask)
        for i in copies:
            if seeds[i] is not None:
                self._generators[i], _ = seeding.np_random(seeds[i])
        self._reset_copies(copies)
        self._started = True
        return self._observations.copy(), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = check_actions(actions, self.action_space.shape)
        n = self.num_envs
        active = ~self._needs_reset
        noise = np.zeros((n, self._batch.n_pantographs))
        for i in np.flatnonzero(active):
            noise[i] = self._noise(i)
        report = self._batch.step(actions, noise, threads=self.threads, active=active)
        obs, terminated, truncated = report.obs, report.terminated, report.truncated
        ended = terminated | truncated
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        # Infos as SyncVectorEnv builds them: a key is there when a copy reported it, masked per copy;
        # a same-step reset replaces the ended copy's info by its reset's (empty) one.
        reported = active & ~ended if same_step else active
        infos: dict[str, Any] = {}
        if reported.any():
            values = {**{key: report.reward_terms[:, j] for j, key in enumerate(REWARD_TERMS)},
                      "contact_force_n": report.contact_force_n, "actuator_force_n": report.actuator_force_n}  # fmt: skip
            for key, value in values.items():
                infos[key] = np.where(reported.reshape(-1, *[1] * (value.ndim - 1)), value, 0.0)
                infos[f"_{key}"] = reported.copy()
        ended_copies = np.flatnonzero(ended)
        for i in ended_copies:
            statistics = self._batch.episode_statistics(i)
            if same_step:
                info = {**report.info(i), "statistics": statistics}
                infos = self._add_info(infos, {"final_obs": obs[i].copy(), "final_info": info}, i)
            else:
                infos = self._add_info(infos, {"statistics": statistics}, i)
                self._needs_reset[i] = True
        # same-step autoreset: the ended copies start their next episode now; next-step: the copies
        # that ended at the last step start it in this one
        starting = ended_copies if same_step else np.flatnonzero(~active)
        self._reset_copies(starting)
        obs[starting] = self._observations[starting]
        self._observations = obs
        return obs.copy(), report.reward, terminated, truncated, infos

    def episode_statistics(self, i: int) -> list[dict[str, float]]:
        """EN 50318/50367 statistics of copy ``i``'s pass so far, per pantograph, with the RMS actuator force."""
        return self._batch.episode_statistics(i)

    def close_extras(self, **kwargs: Any) -> None:
        if self._reset_pool is not None:
            self._reset_pool.shutdown()
        self.template.close()
