"""The pantogym environments for RLlib (the ``ray`` extra).

RLlib builds its environments in its env-runner processes, which know only what Ray's registry
holds: :func:`register_rllib_envs` puts every pantogym id there (``ray.tune.registry.register_env``),
under the same name as in Gymnasium, with a creator that imports pantogym in the process that calls
it. An RLlib ``env_config`` is the env's keyword arguments; ``max_episode_steps`` in it cuts each
episode there (Gymnasium's ``TimeLimit``: the episode is truncated, not terminated)::

    from ray.rllib.algorithms.ppo import PPOConfig

    from pantogym.envs.rllib import register_rllib_envs

    register_rllib_envs()
    config = PPOConfig().environment("pantogym/Pantograph-v1", env_config={"speed_kmh": 300.0})
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from ..package_data import missing_extra
from . import ENV_IDS

__all__ = ["make_env", "register_rllib_envs"]


def make_env(env_id: str, env_config: Mapping[str, Any] | None = None) -> gym.Env:
    """The env ``env_id`` made with ``env_config`` as keyword arguments (RLlib passes its
    ``EnvContext``, a dict with the worker's index beside it); ``max_episode_steps`` is Gymnasium's."""
    if env_id not in ENV_IDS:
        raise ValueError(f"env_id {env_id!r} is not a pantogym id; choose from {list(ENV_IDS)}")
    return gym.make(env_id, **dict(env_config or {}))


def register_rllib_envs() -> list[str]:
    """Register every pantogym id for RLlib (safe to call again: a name registered twice keeps the
    same creator). Returns the names."""
    try:
        from ray.tune.registry import register_env
    except ModuleNotFoundError as exc:
        raise (missing_extra(exc, "pantogym.envs.rllib") or exc) from exc
    for env_id in ENV_IDS:
        # a partial of a module-level function pickles by reference: the env runner imports pantogym.envs.rllib
        register_env(env_id, functools.partial(make_env, env_id))
    return list(ENV_IDS)
