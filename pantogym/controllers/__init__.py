"""Classical controllers acting on the env's observation, and the linear design model.

python-control is imported here (and in :mod:`pantogym.comparison`), never by ``import pantogym``.
Each controller is built for an env (``PlantInfo.of(env)``), maps an observation to an action
(``controller(obs)``) and has ``reset()``.
"""

from .base import Controller, Measurements, PassiveController, PlantInfo
from .design import DesignModel, design_model
from .feedforward import SpanFeedforward, learn_span_feedforward
from .lqr import LQGController, LQRController, OperatingPoint, ScheduledLQRController
from .pid import PIDController, PIDGains

__all__ = [
    "Controller", "Measurements", "PassiveController", "PlantInfo", "DesignModel", "design_model", "SpanFeedforward",
    "learn_span_feedforward", "LQGController", "LQRController", "OperatingPoint", "ScheduledLQRController", "PIDController",
    "PIDGains",
]  # fmt: skip
