"""Gymnasium environments. Registered on ``import pantogym``; safe to register twice.

External code that does not import pantogym reaches them as
``gym.make("pantogym:pantogym/Pantograph-v0")`` (Gymnasium imports the module before the id).
"""

from __future__ import annotations

import gymnasium as gym

from .pantograph_env import OBSERVATION_PER_PANTOGRAPH, PantographEnv

__all__ = ["PantographEnv", "OBSERVATION_PER_PANTOGRAPH", "register_envs", "ENV_IDS"]

_ENTRY_POINT = "pantogym.envs.pantograph_env:PantographEnv"

# id -> default keyword arguments
ENV_IDS: dict[str, dict] = {
    "pantogym/Pantograph-v0": {},
    "pantogym/DualPantograph-v0": {"n_pantographs": 2, "spacing_m": 200.0},
}


def register_envs() -> None:
    """Register every pantogym id that is not registered yet."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=_ENTRY_POINT, kwargs=kwargs)
