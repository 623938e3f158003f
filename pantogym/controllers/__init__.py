"""Classical controllers acting on the env's observation, the linear design model, and trained policies.

Each controller is built for an env (``PlantInfo.of(env)``), maps an observation to an action
(``controller(obs)``) and has ``reset()``. The names below are loaded on first use: the classical
ones need python-control (the ``control`` extra), :class:`SB3Policy` needs stable-baselines3 (the
``rl`` extra), and neither is imported by ``import pantogym`` or by loading a policy alone.
"""

from importlib import import_module

from ..package_data import missing_extra
from .base import Controller, Measurements, PassiveController, PlantInfo

_LAZY = {
    "DesignModel": "design", "design_model": "design", "SpanFeedforward": "feedforward", "learn_span_feedforward": "feedforward",
    "LQGController": "lqr", "LQRController": "lqr", "OperatingPoint": "lqr", "ScheduledLQRController": "lqr",
    "PIDController": "pid", "PIDGains": "pid", "SB3Policy": "policy", "MPCController": "mpc",
    "HInfinityController": "hinf", "HInfWeights": "hinf",
}  # fmt: skip

__all__ = ["Controller", "Measurements", "PassiveController", "PlantInfo", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        try:
            module = import_module(f".{_LAZY[name]}", __name__)
        except ModuleNotFoundError as exc:
            raise (missing_extra(exc, f"pantogym.controllers.{name}") or exc) from exc
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
