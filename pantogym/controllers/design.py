"""The linear design model: the pantograph's masses, the actuator's lag, the catenary as a spring.

States (deviations from a static equilibrium): the displacement of every pantograph mass (m, from
the roof up, the head last), their velocities (m/s), the actuator force (N). Inputs: the actuator
command (N) and the contact wire's height at the contact point (m, a disturbance: the span-periodic
wire motion the pantograph meets). Outputs: the contact force (N), head displacement and velocity,
frame displacement and velocity, actuator force: the quantities the env measures. The actuator's
force acts on the frame or the head, as its config says.

The catenary is an equivalent spring at the contact: the wire's static stiffness (1 / the static
elasticity of the simulator's own catenary model, over a span in the middle of the evaluation
section) in series with the contact stiffness [A: no wire mass or damping; the wire's dynamics enter
only through the disturbance input]. ``wire_stiffness_n_per_m`` gives its mean; the variation along
the span is in ``stiffness_along_span`` for gain scheduling.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import control
import numpy as np

from ..catenary.model import build_catenary_model
from ..config import ActuatorConfig, CatenaryConfig, PantographConfig, load_actuator
from ..pantograph import PantographModel, build_pantograph_model

__all__ = ["DesignModel", "design_model"]

STIFFNESS_PROFILE_STEP_M = 0.5


@dataclass(frozen=True, eq=False)
class DesignModel:
    """The design model of one plant (see the module docstring for states, inputs and outputs)."""

    continuous: control.StateSpace
    discrete: control.StateSpace  # zero-order hold at ``control_period_s``
    control_period_s: float
    wire_stiffness_n_per_m: float  # the spring used: mean static stiffness over the span, or as given
    contact_stiffness_n_per_m: float
    span_length_m: float
    speed_m_per_s: float
    stiffness_along_span: tuple[np.ndarray, np.ndarray]  # (x in the span in m, static wire stiffness in N/m)
    n_masses: int
    actuated_mass: int  # where the actuator force acts
    frame_mass: int  # the frame the env observes
    force_limit_n: float
    pantograph_model: PantographModel
    actuator: ActuatorConfig

    def at_wire_stiffness(self, wire_stiffness_n_per_m: float) -> DesignModel:
        """The same model with another wire spring (gain scheduling along the span)."""
        return _build(self.pantograph_model, self.actuator, wire_stiffness_n_per_m, self.control_period_s, self.span_length_m,
                      self.speed_m_per_s, self.stiffness_along_span)  # fmt: skip

    @property
    def equivalent_stiffness_n_per_m(self) -> float:
        """Wire and contact springs in series, N/m."""
        k_w, k_c = self.wire_stiffness_n_per_m, self.contact_stiffness_n_per_m
        return k_w * k_c / (k_w + k_c)

    @property
    def span_frequency_hz(self) -> float:
        return self.speed_m_per_s / self.span_length_m

    def stiffness_variation(self) -> float:
        """Half the peak-to-peak variation of the wire's static stiffness along the span over its mean."""
        k = self.stiffness_along_span[1]
        return float((k.max() - k.min()) / (2.0 * k.mean()))

    def gain_actuator_to_force(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Complex frequency response from the actuator command (N) to the contact force (N), continuous."""
        return control.frequency_response(self.continuous[0, 0], 2.0 * np.pi * np.asarray(frequency_hz, dtype=float)).complex.ravel()


def _matrices(pan, k_eq: float, time_constant_s: float) -> tuple[np.ndarray, ...]:
    n_m = pan.n_masses
    head, act, frame = n_m - 1, pan.actuator_mass, pan.frame_mass
    stiffness = pan.stiffness.copy()
    stiffness[head, head] += k_eq
    m_inv = np.linalg.inv(pan.mass)
    n = 2 * n_m + 1
    a = np.zeros((n, n))
    a[:n_m, n_m : 2 * n_m] = np.eye(n_m)
    a[n_m : 2 * n_m, :n_m] = -m_inv @ stiffness
    a[n_m : 2 * n_m, n_m : 2 * n_m] = -m_inv @ pan.damping
    a[n_m : 2 * n_m, 2 * n_m] = m_inv[:, act]
    a[2 * n_m, 2 * n_m] = -1.0 / time_constant_s
    b = np.zeros((n, 2))
    b[2 * n_m, 0] = 1.0 / time_constant_s
    b[n_m : 2 * n_m, 1] = m_inv[:, head] * k_eq  # the wire's height pulls the head through k_eq
    c = np.zeros((6, n))
    d = np.zeros((6, 2))
    c[0, head], d[0, 1] = k_eq, -k_eq  # contact force = k_eq (z_head - w)
    c[1, head] = 1.0
    c[2, n_m + head] = 1.0
    c[3, frame] = 1.0
    c[4, n_m + frame] = 1.0
    c[5, 2 * n_m] = 1.0
    return a, b, c, d


def design_model(
    catenary: str | os.PathLike[str] | CatenaryConfig = "benchmark-2015",
    pantograph: str | os.PathLike[str] | PantographConfig = "benchmark-2015",
    speed_kmh: float = 320.0,
    *,
    actuator: str | os.PathLike[str] | ActuatorConfig = "frame-20ms",
    control_period_s: float = 0.005,
    wire_stiffness_n_per_m: float | None = None,
) -> DesignModel:
    """The design model of a plant; ``wire_stiffness_n_per_m`` overrides the span's mean stiffness
    (for gain scheduling at a position in the span)."""
    cat = build_catenary_model(catenary)
    act = load_actuator(actuator)
    pan = build_pantograph_model(pantograph, speed_kmh, actuator_on=act.applied_to)
    supports = np.array(cat.config.support_positions_m)
    start, end = cat.config.evaluation_range_m
    middle = 0.5 * (start + end)
    span = int(np.clip(np.searchsorted(supports, middle) - 1, 0, len(supports) - 2))
    length = float(supports[span + 1] - supports[span])
    x = np.arange(0.0, length + 1e-9, STIFFNESS_PROFILE_STEP_M)
    stiffness = 1.0 / (cat.static_elasticity_mm_per_n(supports[span] + x) * 1e-3)
    k_w = float(stiffness.mean()) if wire_stiffness_n_per_m is None else wire_stiffness_n_per_m
    return _build(pan, act, k_w, control_period_s, length, speed_kmh / 3.6, (x, stiffness))


def _build(pan: PantographModel, act: ActuatorConfig, k_w: float, control_period_s: float, span_length_m: float, speed_m_per_s: float,
           stiffness_along_span: tuple[np.ndarray, np.ndarray]) -> DesignModel:  # fmt: skip
    if not (isinstance(k_w, (int, float, np.floating)) and math.isfinite(k_w) and k_w > 0):
        raise ValueError(f"wire_stiffness_n_per_m must be a positive finite stiffness in N/m, got {k_w!r}")
    k_c = pan.contact_stiffness_n_per_m
    k_eq = k_w * k_c / (k_w + k_c)
    a, b, c, d = _matrices(pan, k_eq, act.time_constant_s)
    names = [m.name for m in pan.config.masses]
    states = [f"z_{n}" for n in names] + [f"v_{n}" for n in names] + ["actuator_force"]
    outputs = ["contact_force", "z_head", "v_head", "z_frame", "v_frame", "actuator_force"]
    continuous = control.ss(a, b, c, d, inputs=["actuator_command", "wire_height"], outputs=outputs, states=states)
    discrete = control.c2d(continuous, control_period_s, method="zoh")
    return DesignModel(
        continuous=continuous,
        discrete=discrete,
        control_period_s=control_period_s,
        wire_stiffness_n_per_m=float(k_w),
        contact_stiffness_n_per_m=k_c,
        span_length_m=span_length_m,
        speed_m_per_s=speed_m_per_s,
        stiffness_along_span=stiffness_along_span,
        n_masses=pan.n_masses,
        actuated_mass=pan.actuator_mass,
        frame_mass=pan.frame_mass,
        force_limit_n=act.force_limit_n,
        pantograph_model=pan,
        actuator=act,
    )
