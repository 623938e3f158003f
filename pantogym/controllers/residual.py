"""Residual policy learning: a learned correction on top of a classical controller.

The env's action becomes ``clip(base(obs) + scale * a)``, where ``base`` is a classical controller
designed beforehand on training seeds and ``a`` in [-1, 1] is the policy's output; the policy
starts from the base's performance instead of from passive (Johannink et al. 2019, "Residual
reinforcement learning for robot control"; Silver et al. 2018, "Residual policy learning").
:class:`BaseDesign` is the base's parameters, saved beside a policy as ``base.json``;
:class:`ResidualActionWrapper` is the env a residual policy is trained on.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .base import Controller, PlantInfo
from .feedforward import SpanFeedforward
from .pid import PIDController, PIDGains
from .policy import BASE_FILE

__all__ = ["BaseDesign", "ResidualActionWrapper", "BASE_FILE", "RESIDUAL_CONTROLLERS"]

RESIDUAL_CONTROLLERS = ("pid", "feedforward", "pid+feedforward")  # the bases that are saved as parameters


@dataclass(frozen=True)
class BaseDesign:
    """A classical controller as parameters: ``controller`` one of RESIDUAL_CONTROLLERS, the PID's
    gains (pid, pid+feedforward) and the feedforward's span-harmonic coefficients in N, one row per
    controlled pantograph (feedforward, pid+feedforward); ``scale``: the residual's full range as
    a fraction of the actuator's force limit."""

    controller: str
    scale: float
    pid_gains: dict[str, float] | None = None
    feedforward_coefficients: list[list[complex]] | None = None

    def __post_init__(self) -> None:
        if self.controller not in RESIDUAL_CONTROLLERS:
            raise ValueError(f"base controller must be one of {RESIDUAL_CONTROLLERS}, got {self.controller!r}")
        if not 0.0 < self.scale <= 2.0:
            raise ValueError(f"residual scale must be in (0, 2] (fractions of the force limit), got {self.scale}")
        if "pid" in self.controller and self.pid_gains is None:
            raise ValueError(f"base {self.controller!r} needs pid_gains")
        if "feedforward" in self.controller and self.feedforward_coefficients is None:
            raise ValueError(f"base {self.controller!r} needs feedforward_coefficients")

    def build(self, plant: PlantInfo) -> Controller:
        """The base controller for ``plant``."""
        feedback = PIDController(plant, PIDGains(**self.pid_gains)) if self.pid_gains is not None else None
        if self.feedforward_coefficients is None:
            return feedback
        return SpanFeedforward(plant, np.array(self.feedforward_coefficients, dtype=complex), feedback)

    def save(self, directory: str | os.PathLike[str]) -> Path:
        record: dict[str, Any] = asdict(self)
        if self.feedforward_coefficients is not None:
            coefficients = np.array(self.feedforward_coefficients, dtype=complex)
            record["feedforward_coefficients"] = {"real": coefficients.real.tolist(), "imag": coefficients.imag.tolist()}
        path = Path(directory) / BASE_FILE
        path.write_text(json.dumps(record, indent=2))
        return path

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> BaseDesign:
        record = json.loads((Path(directory) / BASE_FILE).read_text())
        if record.get("feedforward_coefficients") is not None:
            parts = record["feedforward_coefficients"]
            record["feedforward_coefficients"] = (np.array(parts["real"]) + 1j * np.array(parts["imag"])).tolist()
        return cls(**record)


class ResidualActionWrapper(gym.Wrapper):
    """The env with the action ``clip(base(obs) + scale * a, -1, 1)``: ``base`` built for the plant
    at every reset (a randomised env draws a new one), ``obs`` the observation the action answers."""

    def __init__(self, env: gym.Env, base: BaseDesign) -> None:
        super().__init__(env)
        self.base = base
        self._controller: Controller | None = None
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._controller = self.base.build(PlantInfo.of(self.env))
        self._controller.reset()
        self._obs = obs
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._controller is None:
            raise RuntimeError("reset the env before stepping it")
        combined = self._controller(self._obs) + self.base.scale * np.asarray(action, dtype=np.float32)
        obs, reward, terminated, truncated, info = self.env.step(np.clip(combined, -1.0, 1.0).astype(np.float32))
        self._obs = obs
        return obs, reward, terminated, truncated, info
