"""Configs: frozen dataclasses loaded from TOML and validated.

A catenary, pantograph or actuator config is named (``"en50318-2002"``, looked up first under
``$PANTOGYM_CONFIG_DIR/<kind>/`` if that is set, then among the configs installed with the package,
``pantogym/configs/<kind>/``, which the source tree's top-level ``configs/`` links to) or given as a
path to a TOML file. Every field has its unit in its name; every rule a value breaks is reported as a
:class:`ConfigError` naming the file, the field and the rule. Unknown keys are errors, not ignored.

This is the one config loader of the package: the simulator, the CLI, the tests and the
environments all call :func:`load_catenary` / :func:`load_pantograph`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tomllib
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .package_data import package_path

__all__ = [
    "ConfigError",
    "convert_value",
    "CatenaryConfig",
    "PantographConfig",
    "PantographMass",
    "load_catenary",
    "load_pantograph",
    "ActuatorConfig",
    "Wear",
    "Stitch",
    "load_actuator",
    "DisturbanceConfig",
    "DISTURBANCE_SWITCHES",
    "load_disturbances",
    "NeighbourConfig",
    "SharedSupports",
    "NeighbourTrain",
    "load_neighbour",
    "CONFIG_KINDS",
    "config_dirs",
    "shipped_config_dir",
    "config_hash",
    "available_configs",
]


class ConfigError(ValueError):
    """A config file (or a config given in code) breaks a rule; the message names file, field, rule."""


# ----------------------------------------------------------------------------------------------
# Field rules
# ----------------------------------------------------------------------------------------------

Rule = Callable[[Any], "str | None"]


def _positive(value: Any) -> str | None:
    values = value if isinstance(value, (list, tuple)) else [value]
    if all(v > 0 for v in _flatten(values)):
        return None
    return "must be > 0"


def _non_negative(value: Any) -> str | None:
    values = value if isinstance(value, (list, tuple)) else [value]
    if all(v >= 0 for v in _flatten(values)):
        return None
    return "must be >= 0"


def _at_least_one(value: Any) -> str | None:
    return None if value >= 1 else "must be >= 1"


def _flatten(values: Any) -> list[float]:
    out: list[float] = []
    for v in values:
        out.extend(_flatten(v) if isinstance(v, (list, tuple)) else [v])
    return out


def _f(rule: Rule | None = None, default: Any = dataclasses.MISSING, doc: str = "") -> Any:
    """A dataclass field with a validation rule and a docstring."""
    metadata = {"rule": rule, "doc": doc}
    if default is dataclasses.MISSING:
        return field(metadata=metadata)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default, metadata=metadata)
    return field(default=default, metadata=metadata)


# ----------------------------------------------------------------------------------------------
# Catenary
# ----------------------------------------------------------------------------------------------


# Limits of a section's size. Length: 50 times a long tension section (2 km), and short enough that
# positions along it keep the mesh's precision (the FE stations are merged to 1e-9 m). Elements: a
# model of that size already takes minutes to build; beyond it, memory runs out before any error.
MAX_SECTION_LENGTH_M = 1.0e5
MAX_ELEMENTS_PER_WIRE = 1_000_000


@dataclass(frozen=True)
class Spans:
    """The spans of the section, between consecutive supports."""

    count: int = _f(_at_least_one, doc="number of spans in the section")
    length_m: float | tuple[float, ...] = _f(_positive, doc="span length in m: one value for every span, or one per span")


@dataclass(frozen=True)
class Wire:
    """A tensioned wire (contact wire or messenger)."""

    tension_n: float = _f(_positive, doc="axial tension in N")
    linear_mass_kg_per_m: float = _f(_positive, doc="mass per unit length in kg/m")
    bending_stiffness_n_m2: float = _f(_non_negative, default=0.0, doc="EI in N m^2; 0 models a taut string")


@dataclass(frozen=True)
class Droppers:
    """Droppers between messenger and contact wire: springs in tension, slack in compression."""

    positions_m: tuple[float, ...] | tuple[tuple[float, ...], ...] = _f(
        _positive,
        doc="distance of each dropper from the span's first support in m: one list for every span, or one list per span",
    )
    stiffness_n_per_m: float = _f(_positive, doc="axial stiffness in tension in N/m; none in compression")
    linear_mass_kg_per_m: float = _f(_non_negative, default=0.0, doc="dropper mass per length in kg/m")
    clamp_mass_messenger_kg: float = _f(_non_negative, default=0.0, doc="clamp on the messenger in kg")
    clamp_mass_contact_kg: float = _f(_non_negative, default=0.0, doc="clamp (claw) on the contact wire in kg")


@dataclass(frozen=True)
class PreSag:
    """Design contact-wire profile: parabolic pre-sag between the first and last dropper of a span."""

    mid_span_m: float = _f(_non_negative, default=0.0, doc="pre-sag at mid-span in m (0: level wire)")


@dataclass(frozen=True)
class MessengerSupport:
    """Messenger wire supports at the masts."""

    rigid: bool = _f(None, default=True, doc="true: the messenger is held fixed at each support")
    stiffness_n_per_m: float = _f(_positive, default=5.0e5, doc="vertical spring stiffness in N/m when not rigid")


@dataclass(frozen=True)
class SteadyArm:
    """Steady arm holding the contact wire at each support: a lumped mass on a vertical spring."""

    mass_kg: float = _f(_non_negative, doc="equivalent mass lumped on the contact wire in kg")
    stiffness_n_per_m: float = _f(_positive, doc="vertical stiffness in N/m")


@dataclass(frozen=True)
class Damping:
    """Rayleigh damping C = alpha M + beta K of the catenary (slack droppers lose their share)."""

    alpha_per_s: float = _f(_non_negative, doc="mass-proportional coefficient in 1/s")
    beta_s: float = _f(_non_negative, doc="stiffness-proportional coefficient in s")


@dataclass(frozen=True)
class Evaluation:
    """The evaluation section: statistics are read over these spans only (1-based, inclusive)."""

    first_span: int = _f(_at_least_one, doc="first span of the evaluation section (1-based)")
    last_span: int = _f(_at_least_one, doc="last span of the evaluation section (1-based)")


@dataclass(frozen=True)
class Mesh:
    """Finite-element discretisation."""

    element_length_m: float = _f(_positive, default=0.25, doc="largest element length in m")
    modal_cutoff_hz: tuple[float, ...] = _f(
        _positive,
        default=(100.0, 60.0),
        doc="highest fixed-interface mode the modal model keeps per segment, (contact wire, messenger), in Hz",
    )


@dataclass(frozen=True)
class Wear:
    """Contact-wire wear along the section: the share of the cross-section lost, interpolated
    linearly between the given positions (constant beyond them). A worn element keeps (1 - loss)
    of its mass per length and (1 - loss)^2 of its bending stiffness [A: the second moment of area
    of a section that keeps its shape scales with the area squared]; the tension is unchanged (it
    is set by the tensioning device)."""

    positions_m: tuple[float, ...] = _f(_non_negative, default=(), doc="positions along the section in m, increasing")
    cross_section_loss: tuple[float, ...] = _f(_non_negative, default=(), doc="share of the cross-section worn away there (0 to 0.5)")


@dataclass(frozen=True)
class Stitch:
    """A stitch wire at every inner support (the section's end supports are anchors and have none):
    a short tensioned wire clamped to the messenger at its two ends, symmetric about the support, with
    the stitch droppers hanging the contact wire from it instead of from the messenger. It passes the
    support free [A: the clamps at its ends are its only attachment]. A taut string (no bending
    stiffness) [A: a 35 mm^2 strand's EI is a few N m^2]. Its sag follows from the static solve."""

    length_m: float = _f(_positive, doc="length between the two clamps on the messenger in m (ends at +/- length / 2 from the support)")
    tension_n: float = _f(_positive, doc="axial tension in N")
    linear_mass_kg_per_m: float = _f(_positive, doc="mass per unit length in kg/m")
    dropper_distances_m: tuple[float, ...] = _f(
        _positive,
        doc="distance of each stitch dropper from the support in m, increasing; each gives one dropper on either side",
    )
    dropper_stiffness_n_per_m: float | None = _f(
        _positive, default=None, doc="stitch droppers' axial stiffness in tension in N/m (absent: the droppers' stiffness)"
    )
    clamp_mass_stitch_kg: float | None = _f(
        _non_negative, default=None, doc="stitch dropper clamp on the stitch wire in kg (absent: the droppers' messenger-side clamp)"
    )
    clamp_mass_contact_kg: float | None = _f(
        _non_negative, default=None, doc="stitch dropper clamp on the contact wire in kg (absent: the droppers' contact-side clamp)"
    )


@dataclass(frozen=True)
class CatenaryConfig:
    """A catenary section: spans, wires, droppers, supports, damping, evaluation section."""

    name: str = _f(None, doc="short name")
    encumbrance_m: float = _f(_positive, doc="system height at the supports (messenger above contact wire) in m")
    spans: Spans = _f(None)
    contact_wire: Wire = _f(None)
    messenger: Wire = _f(None)
    droppers: Droppers = _f(None)
    steady_arm: SteadyArm = _f(None)
    damping: Damping = _f(None)
    evaluation: Evaluation = _f(None)
    description: str = _f(None, default="", doc="what this config describes and where it comes from")
    presag: PreSag = _f(None, default=PreSag())
    messenger_support: MessengerSupport = _f(None, default=MessengerSupport())
    mesh: Mesh = _f(None, default=Mesh())
    wear: Wear = _f(None, default=Wear())
    stitch: Stitch | None = _f(None, default=None)
    source: str = _f(None, default="<code>", doc="file the config was loaded from")

    # -- derived geometry ------------------------------------------------------------------
    @property
    def span_lengths_m(self) -> tuple[float, ...]:
        lengths = self.spans.length_m
        if isinstance(lengths, tuple):
            return lengths
        return (float(lengths),) * self.spans.count

    @property
    def support_positions_m(self) -> tuple[float, ...]:
        """Positions of the supports along the track from the first one, in m."""
        positions = [0.0]
        for length in self.span_lengths_m:
            positions.append(positions[-1] + length)
        return tuple(positions)

    @property
    def section_length_m(self) -> float:
        return self.support_positions_m[-1]

    def dropper_positions_in_span_m(self, span: int) -> tuple[float, ...]:
        """Dropper positions of span ``span`` (0-based) from that span's first support, in m."""
        positions = self.droppers.positions_m
        if positions and isinstance(positions[0], tuple):
            return positions[span]  # type: ignore[return-value]
        return positions  # type: ignore[return-value]

    @property
    def evaluation_range_m(self) -> tuple[float, float]:
        supports = self.support_positions_m
        return supports[self.evaluation.first_span - 1], supports[self.evaluation.last_span]

    @property
    def wave_speed_m_per_s(self) -> float:
        """Wave speed of the contact wire as a taut string, sqrt(T / rho), in m/s."""
        return math.sqrt(self.contact_wire.tension_n / self.contact_wire.linear_mass_kg_per_m)

    def scaled(
        self,
        *,
        contact_tension_scale: float = 1.0,
        damping_scale: float = 1.0,
        messenger_tension_scale: float = 1.0,
        steady_arm_stiffness_scale: float = 1.0,
    ) -> CatenaryConfig:
        """This line off its design point (robustness studies, the randomised env): the wires'
        tensions, both Rayleigh damping coefficients and the steady arms' stiffness times the
        factors; the name stays."""
        factors = {
            "contact_tension_scale": contact_tension_scale, "damping_scale": damping_scale,
            "messenger_tension_scale": messenger_tension_scale, "steady_arm_stiffness_scale": steady_arm_stiffness_scale,
        }  # fmt: skip
        for key, factor in factors.items():
            if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not (math.isfinite(factor) and factor > 0.0):
                raise ConfigError(f"{self.source}: {key}: must be a positive finite factor, got {factor!r}")
        contact = dataclasses.replace(self.contact_wire, tension_n=self.contact_wire.tension_n * contact_tension_scale)
        messenger = dataclasses.replace(self.messenger, tension_n=self.messenger.tension_n * messenger_tension_scale)
        damping = dataclasses.replace(
            self.damping, alpha_per_s=self.damping.alpha_per_s * damping_scale, beta_s=self.damping.beta_s * damping_scale
        )
        steady_arm = dataclasses.replace(self.steady_arm, stiffness_n_per_m=self.steady_arm.stiffness_n_per_m * steady_arm_stiffness_scale)
        return dataclasses.replace(self, contact_wire=contact, messenger=messenger, damping=damping, steady_arm=steady_arm)

    def with_dropper_position_errors(self, errors_m: Any) -> CatenaryConfig:
        """This line with its droppers installed off their design positions: ``errors_m`` holds one
        shift along the track (m) per dropper, span by span (positive: further from the span's first
        support). The result lists its positions per span, so it builds its own FE model and modal
        basis (about a second, cached on disk by the config's hash): a study's transform, not a draw
        per episode. Song et al. (Railway Eng. Sci. 29, 2021) model these errors as Gaussian [T]."""
        counts = [len(self.dropper_positions_in_span_m(span)) for span in range(self.spans.count)]
        flat = [float(e) for e in errors_m]
        if len(flat) != sum(counts) or not all(math.isfinite(e) for e in flat):
            raise ConfigError(
                f"{self.source}: dropper position errors: need {sum(counts)} finite shifts (m), one per dropper, got {len(flat)}"
            )
        positions, start = [], 0
        for span, count in enumerate(counts):
            design = self.dropper_positions_in_span_m(span)
            positions.append(tuple(x + e for x, e in zip(design, flat[start : start + count])))
            start += count
        moved = dataclasses.replace(self, droppers=dataclasses.replace(self.droppers, positions_m=tuple(positions)))
        moved._validate()  # a dropper pushed out of its span or past its neighbour is refused by name
        return moved

    def with_evenly_spaced_droppers(self, per_span: int) -> CatenaryConfig:
        """This line with ``per_span`` droppers in every span, evenly spaced between that span's
        first and last design dropper, which keep their places [A: the end droppers' distance from
        the support sets the elasticity at the support and the steady arm's load; keeping it holds
        that effect apart from the spacing's]. The spacing of span k is
        (last - first) / (per_span - 1). A design layout that is not even (EN 50318: 5.5 m at the
        ends, 6.5 m inside) is thus not reproduced by its own dropper count."""
        if isinstance(per_span, bool) or not isinstance(per_span, int) or per_span < 2:
            raise ConfigError(f"{self.source}: droppers per span: expected an integer >= 2 (a first and a last dropper), got {per_span!r}")
        positions = []
        for span in range(self.spans.count):
            design = self.dropper_positions_in_span_m(span)
            first, last = design[0], design[-1]
            if per_span > 2 and last <= first:
                raise ConfigError(
                    f"{self.source}: droppers per span: span {span + 1} has one dropper, so no length to space {per_span} droppers in"
                )
            step = (last - first) / (per_span - 1)
            positions.append(tuple(first + i * step for i in range(per_span - 1)) + (last,))
        spaced = dataclasses.replace(self, droppers=dataclasses.replace(self.droppers, positions_m=tuple(positions)))
        spaced._validate()
        return spaced

    def at_temperature_change(self, delta_k: float, *, tension_change_n_per_k: float) -> CatenaryConfig:
        """This line ``delta_k`` kelvin warmer (negative: colder) than at its design tension: each
        wire's tension changes by ``-tension_change_n_per_k * delta_k`` (a warmer wire expands and
        slackens).

        ``tension_change_n_per_k`` is the wire's property: about E A alpha for a wire anchored at both
        ends (245 N/K for a 120 mm^2 copper wire: 120 GPa x 1.2e-4 m^2 x 1.7e-5 /K [T: textbook copper
        properties]; sag lowers it), close to 0 for automatically tensioned wires, whose balance
        weights hold the tension (their friction leaves a few per cent [A]).
        """
        for key, value in (("delta_k", delta_k), ("tension_change_n_per_k", tension_change_n_per_k)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"{self.source}: {key}: must be a finite number, got {value!r}")
        if tension_change_n_per_k < 0:
            raise ConfigError(f"{self.source}: tension_change_n_per_k: must be >= 0, got {tension_change_n_per_k}")
        change = -tension_change_n_per_k * delta_k
        wires = {}
        for key, wire in (("contact_wire", self.contact_wire), ("messenger", self.messenger)):
            tension = wire.tension_n + change
            if tension <= 0.0:
                raise ConfigError(f"{self.source}: {key}.tension_n: {wire.tension_n} N {change:+g} N at {delta_k:+g} K is not positive")
            wires[key] = dataclasses.replace(wire, tension_n=tension)
        return dataclasses.replace(self, **wires)

    def _validate(self) -> None:
        where = self.source
        count = self.spans.count
        # Size first: the checks below walk every span, and the model allocates every element.
        if count > MAX_ELEMENTS_PER_WIRE:
            raise ConfigError(f"{where}: spans.count: must be <= {MAX_ELEMENTS_PER_WIRE} (each span is at least one element), got {count}")
        if isinstance(self.spans.length_m, tuple) and len(self.spans.length_m) != count:
            raise ConfigError(f"{where}: spans.length_m: must have one value per span (count = {count}), got {len(self.spans.length_m)}")
        section = sum(self.span_lengths_m)
        if section > MAX_SECTION_LENGTH_M:
            raise ConfigError(f"{where}: spans.length_m: the section ({section:g} m) must be at most {MAX_SECTION_LENGTH_M:g} m long")
        element = self.mesh.element_length_m
        elements = section / element if element > 0 else math.inf
        if elements > MAX_ELEMENTS_PER_WIRE:
            raise ConfigError(
                f"{where}: mesh.element_length_m: the {section:g} m section would need {elements:.3g} elements of {element} m per wire, "
                f"more than {MAX_ELEMENTS_PER_WIRE}"
            )
        positions = self.droppers.positions_m
        per_span = bool(positions) and isinstance(positions[0], tuple)
        if per_span and len(positions) != count:
            raise ConfigError(f"{where}: droppers.positions_m: must hold one list per span (count = {count}), got {len(positions)}")
        for span, length in enumerate(self.span_lengths_m):
            in_span = self.dropper_positions_in_span_m(span)
            if not in_span:
                raise ConfigError(f"{where}: droppers.positions_m: span {span + 1} has no dropper")
            for x in in_span:
                if not 0.0 < x < length:
                    raise ConfigError(
                        f"{where}: droppers.positions_m: dropper at {x} m lies outside span "
                        f"{span + 1} (must be strictly between 0 and its length {length} m)"
                    )
            if list(in_span) != sorted(set(in_span)):
                raise ConfigError(f"{where}: droppers.positions_m: positions in span {span + 1} must be strictly increasing")
        ev = self.evaluation
        if not 1 <= ev.first_span <= ev.last_span <= count:
            raise ConfigError(
                f"{where}: evaluation.first_span/last_span: must satisfy 1 <= first_span <= "
                f"last_span <= spans.count = {count}, got {ev.first_span}..{ev.last_span}"
            )
        if self.presag.mid_span_m >= self.encumbrance_m:
            raise ConfigError(f"{where}: presag.mid_span_m: must be smaller than encumbrance_m = {self.encumbrance_m}")
        if len(self.mesh.modal_cutoff_hz) != 2:
            raise ConfigError(
                f"{where}: mesh.modal_cutoff_hz: must hold two values (contact wire, messenger), got {list(self.mesh.modal_cutoff_hz)}"
            )
        wear = self.wear
        if len(wear.positions_m) != len(wear.cross_section_loss):
            raise ConfigError(
                f"{where}: wear: positions_m and cross_section_loss must have the same length, got {len(wear.positions_m)} and "
                f"{len(wear.cross_section_loss)}"
            )
        if list(wear.positions_m) != sorted(set(wear.positions_m)):
            raise ConfigError(f"{where}: wear.positions_m: must be strictly increasing, got {list(wear.positions_m)}")
        if any(loss > 0.5 for loss in wear.cross_section_loss):
            raise ConfigError(
                f"{where}: wear.cross_section_loss: must be at most 0.5 (wires are replaced at 20-30 % loss), "
                f"got {list(wear.cross_section_loss)}"
            )
        if self.stitch is not None:
            self._validate_stitch()

    def _validate_stitch(self) -> None:
        where, stitch = self.source, self.stitch
        assert stitch is not None
        half = 0.5 * stitch.length_m
        distances = list(stitch.dropper_distances_m)
        if self.spans.count < 2:
            raise ConfigError(f"{where}: stitch: a section of one span has no inner support to hang a stitch wire at")
        if not distances:
            raise ConfigError(f"{where}: stitch.dropper_distances_m: a stitch wire needs at least one dropper")
        if distances != sorted(set(distances)):
            raise ConfigError(f"{where}: stitch.dropper_distances_m: must be strictly increasing, got {distances}")
        if distances[-1] >= half:
            raise ConfigError(
                f"{where}: stitch.dropper_distances_m: a stitch dropper at {distances[-1]} m from the support lies at or beyond the "
                f"stitch wire's end (length_m / 2 = {half:g} m)"
            )
        last = self.spans.count - 1
        for span, length in enumerate(self.span_lengths_m):
            # the stitch wires of the span's inner supports (not the anchored section ends) reach into it
            reach = (half if span > 0 else 0.0, length - half if span < last else length)
            if reach[0] >= reach[1]:
                raise ConfigError(
                    f"{where}: stitch.length_m: {stitch.length_m} m long stitch wires would meet or overlap in span {span + 1} ({length} m)"
                )
            inside = [x for x in self.dropper_positions_in_span_m(span) if not reach[0] <= x <= reach[1]]
            if inside:
                raise ConfigError(
                    f"{where}: droppers.positions_m: dropper at {inside[0]} m in span {span + 1} lies within a stitch wire's reach "
                    f"({half:g} m from the support): list it in stitch.dropper_distances_m, or shorten the stitch wire"
                )

    def without_stitch(self) -> CatenaryConfig:
        """This line without its stitch wires: each stitch dropper then hangs from the messenger,
        at the same place (the comparison that shows what the stitch wire does)."""
        if self.stitch is None:
            return self
        distances = self.stitch.dropper_distances_m
        positions = []
        for span, length in enumerate(self.span_lengths_m):
            near_first = tuple(distances) if span > 0 else ()
            near_last = tuple(length - d for d in reversed(distances)) if span < self.spans.count - 1 else ()
            positions.append(near_first + tuple(self.dropper_positions_in_span_m(span)) + near_last)
        droppers = dataclasses.replace(self.droppers, positions_m=tuple(positions))
        plain = dataclasses.replace(self, droppers=droppers, stitch=None)
        plain._validate()
        return plain


# ----------------------------------------------------------------------------------------------
# Pantograph
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PantographMass:
    """One lumped mass of the pantograph chain, with the spring and damper below it."""

    name: str = _f(None, doc="name of the mass (e.g. frame, head)")
    mass_kg: float = _f(_positive, doc="mass in kg")
    stiffness_n_per_m: float = _f(_non_negative, doc="spring to the mass below (or the roof) in N/m")
    damping_n_s_per_m: float = _f(_non_negative, doc="damper to the mass below (or the roof) in N s/m")


@dataclass(frozen=True)
class Uplift:
    """Uplift force: static force plus aerodynamic a + b1 v + b v^2, with v in km/h."""

    static_force_n: float = _f(_non_negative, doc="static uplift force in N")
    applied_to: str = _f(None, doc="name of the mass the uplift force acts on")
    aero_a_n: float = _f(None, default=0.0, doc="aerodynamic constant term in N")
    aero_b1_n_per_kmh: float = _f(None, default=0.0, doc="aerodynamic linear term in N/(km/h)")
    aero_b_n_per_kmh2: float = _f(None, default=0.0, doc="aerodynamic quadratic term in N/(km/h)^2")


@dataclass(frozen=True)
class PantographConfig:
    """A lumped-mass pantograph: masses listed from the roof up, the last one is the head."""

    name: str = _f(None, doc="short name")
    masses: tuple[PantographMass, ...] = _f(None, doc="masses from the roof up; the last is the head")
    uplift: Uplift = _f(None)
    contact_stiffness_n_per_m: float = _f(_positive, doc="penalty contact spring head-wire in N/m")
    actuator_applied_to: str = _f(None, doc="name of the mass the actuator force acts on")
    description: str = _f(None, default="", doc="what this config describes and where it comes from")
    source: str = _f(None, default="<code>", doc="file the config was loaded from")

    def mass_index(self, name: str) -> int:
        for i, mass in enumerate(self.masses):
            if mass.name == name:
                return i
        raise KeyError(name)

    def aerodynamic_uplift_n(self, speed_kmh: Any) -> Any:
        """Aerodynamic part of the uplift, a + b1 v + b v^2, at air speeds ``speed_kmh`` (km/h, a
        number or an array), in N."""
        u = self.uplift
        return u.aero_a_n + u.aero_b1_n_per_kmh * speed_kmh + u.aero_b_n_per_kmh2 * speed_kmh**2

    def uplift_force_n(self, speed_kmh: float) -> float:
        """Total uplift force (static + aerodynamic) at ``speed_kmh``, in N."""
        u = self.uplift
        return u.static_force_n + u.aero_a_n + u.aero_b1_n_per_kmh * speed_kmh + u.aero_b_n_per_kmh2 * speed_kmh**2

    def _validate(self) -> None:
        where = self.source
        if not self.masses:
            raise ConfigError(f"{where}: masses: at least one mass is required")
        names = [m.name for m in self.masses]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where}: masses.name: names must be unique, got {names}")
        if self.masses[0].stiffness_n_per_m <= 0:
            raise ConfigError(f"{where}: masses[0].stiffness_n_per_m: the lowest mass needs a spring to the roof > 0")
        # The head rests on the wire; a mass with a zero spring both below it (to the roof) and above
        # it (to the head) hangs on nothing and its static state is singular.
        zero = [i for i, m in enumerate(self.masses) if m.stiffness_n_per_m == 0]
        if len(zero) > 1:
            raise ConfigError(
                f"{where}: masses[{zero[1]}].stiffness_n_per_m: masses[{zero[0]}] and masses[{zero[1]}] both have no spring, so the "
                f"masses between them hang free; at most one spring above the roof's may be 0"
            )
        for key, target in (("uplift.applied_to", self.uplift.applied_to), ("actuator_applied_to", self.actuator_applied_to)):
            if target not in names:
                raise ConfigError(f"{where}: {key}: must name one of the masses {names}, got {target!r}")


# ----------------------------------------------------------------------------------------------
# Actuator
# ----------------------------------------------------------------------------------------------


ACTUATOR_TARGETS = ("frame", "head")


@dataclass(frozen=True)
class ActuatorConfig:
    """An actuator force on a pantograph mass: first-order lag, force and rate limits, transport delay."""

    name: str = _f(None, doc="short name")
    time_constant_s: float = _f(_positive, doc="first-order lag time constant in s")
    force_limit_n: float = _f(_positive, doc="force limit (+/-) in N; the normalised command is scaled to it")
    rate_limit_n_per_s: float = _f(_positive, doc="slew-rate limit in N/s")
    delay_s: float = _f(_non_negative, default=0.0, doc="transport delay of the command in s")
    applied_to: str = _f(
        None, default="frame", doc='mass the force acts on: "frame" (the one the pantograph config names) or "head" (the last mass)'
    )
    description: str = _f(None, default="", doc="what this config describes and where it comes from")
    source: str = _f(None, default="<code>", doc="file the config was loaded from")

    def _validate(self) -> None:
        if self.applied_to not in ACTUATOR_TARGETS:
            raise ConfigError(f"{self.source}: applied_to: must be one of {ACTUATOR_TARGETS}, got {self.applied_to!r}")


# ----------------------------------------------------------------------------------------------
# Disturbances: what a real line adds to the ideal model (pantogym.disturbances draws them)
# ----------------------------------------------------------------------------------------------


def _share(value: Any) -> str | None:
    return None if 0.0 <= value < 0.5 else "must lie in [0, 0.5)"


def _within(low: float, high: float) -> Rule:
    """A rule: low <= value <= high. The disturbances' upper bounds lie far beyond any line in
    service; above them a value is a unit or typing error [A]."""

    def rule(value: Any) -> str | None:
        return None if low <= value <= high else f"must lie in [{low:g}, {high:g}]"

    return rule


def _band(value: Any) -> str | None:
    if len(value) != 2 or not 0.0 < value[0] < value[1]:
        return "must be two wavelengths (shortest, longest) with 0 < shortest < longest"
    return None


@dataclass(frozen=True)
class DropperErrors:
    """Installed dropper lengths differ from the design: a Gaussian error per dropper, entering the
    static solve (pantogym.catenary.perturbation)."""

    enabled: bool = _f(None, default=True, doc="draw the errors")
    length_sd_m: float = _f(_within(0.0, 0.05), default=0.0, doc="standard deviation of each dropper's length error in m")


@dataclass(frozen=True)
class Irregularity:
    """Vertical irregularity of the contact wire between its attachment points: a Gaussian random
    profile along the line with a one-sided displacement PSD S(k) = S0 (k0 / k)^exponent over a band
    of wavelengths, scaled so that its RMS over the band is ``rms_m``. It changes the wire's static
    shape as the pantograph meets it (a shape deviation of the wire, the way measured irregularity
    enters published models), not its forces."""

    enabled: bool = _f(None, default=True, doc="draw the irregularity")
    rms_m: float = _f(_within(0.0, 0.05), default=0.0, doc="RMS height of the irregularity over the band in m")
    exponent: float = _f(_within(0.0, 5.0), default=2.0, doc="PSD exponent: S ~ k^-exponent (k spatial frequency)")
    wavelength_band_m: tuple[float, ...] = _f(_band, default=(0.4, 55.0), doc="(shortest, longest) wavelength in m")


@dataclass(frozen=True)
class PantographTurbulence:
    """Turbulence the pantograph meets, as a fluctuation u of the along-track air speed relative to
    it, from two von Karman longitudinal spectra: the ambient wind's turbulence, swept through at the
    train's speed (frozen field), and the flow over the carbody roof, whose intensity scales with the
    train's speed. The aerodynamic uplift follows quasi-steadily: F_aero(v + u) - F_aero(v)."""

    enabled: bool = _f(None, default=True, doc="draw the turbulence")
    ambient_sd_m_per_s: float = _f(_within(0.0, 20.0), default=0.0, doc="standard deviation of the ambient turbulence in m/s")
    ambient_length_scale_m: float = _f(_within(0.1, 1000.0), default=100.0, doc="integral length scale of the ambient turbulence in m")
    roof_flow_intensity: float = _f(_share, default=0.0, doc="standard deviation of the roof flow's fluctuation / train speed")
    roof_flow_length_scale_m: float = _f(_within(0.01, 1000.0), default=2.0, doc="integral length scale of the roof flow's turbulence in m")


@dataclass(frozen=True)
class WireWind:
    """Vertical turbulent wind on both wires: a mean crosswind U with vertical turbulence w (von
    Karman vertical spectrum, Davenport coherence exp(-C f dx / U) along the line, the same at both
    wires of one position), acting quasi-steadily as q = 1/2 rho_air D C_D U w per length; optionally
    a static vertical part from a mean inclination of the wind."""

    enabled: bool = _f(None, default=True, doc="draw the wind")
    mean_speed_m_per_s: float = _f(_within(0.0, 60.0), default=0.0, doc="mean crosswind speed U in m/s")
    vertical_intensity: float = _f(_share, default=0.0, doc="standard deviation of w / U")
    vertical_length_scale_m: float = _f(_within(0.1, 1000.0), default=20.0, doc="integral length scale of w in m")
    coherence_decay: float = _f(_within(0.1, 100.0), default=10.0, doc="Davenport's C of w along the line")
    mean_inclination_deg: float = _f(_within(-45.0, 45.0), default=0.0, doc="mean wind angle above horizontal, degrees (static load)")
    drag_coefficient: float = _f(_within(0.01, 5.0), default=1.0, doc="C_D of both wires")
    contact_wire_diameter_m: float = _f(_within(0.001, 0.1), default=0.0148, doc="contact wire diameter in m")
    messenger_diameter_m: float = _f(_within(0.001, 0.1), default=0.014, doc="messenger diameter in m")
    air_density_kg_per_m3: float = _f(_within(0.1, 2.0), default=1.225, doc="air density in kg/m^3")
    highest_frequency_hz: float = _f(_within(1.0, 100.0), default=20.0, doc="highest frequency synthesised in Hz")


@dataclass(frozen=True)
class Carbody:
    """The pantograph's base moves with the carbody roof: a vertical carbody-bogie model (half the
    carbody's mass on one bogie's secondary suspension, the bogie frame on its primary suspension)
    driven at the train's speed by the track's vertical irregularity, a Gaussian profile with the
    German high-speed track spectrum S(Omega) = A Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))
    (one-sided, Omega in rad/m). The pantograph sits on the roof above the bogie."""

    enabled: bool = _f(None, default=True, doc="move the roof")
    carbody_mass_kg: float = _f(_within(100.0, 1.0e6), default=22000.0, doc="carbody mass carried by the bogie in kg")
    secondary_stiffness_n_per_m: float = _f(_within(1.0e3, 1.0e9), default=6.0e5, doc="secondary vertical stiffness per bogie in N/m")
    secondary_damping_n_s_per_m: float = _f(_within(0.0, 1.0e8), default=8.0e4, doc="secondary vertical damping per bogie in N s/m")
    bogie_mass_kg: float = _f(_within(10.0, 1.0e6), default=2400.0, doc="bogie frame mass in kg")
    primary_stiffness_n_per_m: float = _f(_within(1.0e3, 1.0e10), default=2.8e6, doc="primary vertical stiffness per bogie in N/m")
    primary_damping_n_s_per_m: float = _f(_within(0.0, 1.0e8), default=1.6e5, doc="primary vertical damping per bogie in N s/m")
    track_a_m_rad: float = _f(_within(0.0, 1.0e-4), default=4.032e-7, doc="A of the track spectrum in m rad")
    track_omega_c_rad_per_m: float = _f(_within(1.0e-3, 100.0), default=0.8246, doc="Omega_c of the track spectrum in rad/m")
    track_omega_r_rad_per_m: float = _f(_within(1.0e-4, 100.0), default=0.0206, doc="Omega_r of the track spectrum in rad/m")
    track_wavelength_band_m: tuple[float, ...] = _f(_band, default=(1.0, 150.0), doc="(shortest, longest) track wavelength in m")


@dataclass(frozen=True)
class Faults:
    """Faults drawn per pass: droppers missing (broken), at positions drawn uniformly among the
    section's droppers."""

    enabled: bool = _f(None, default=True, doc="draw the faults")
    broken_droppers: int = _f(_within(0, 1000), default=0, doc="number of broken droppers")


DISTURBANCE_SWITCHES = ("dropper_errors", "irregularity", "pantograph_turbulence", "wire_wind", "carbody", "faults")


@dataclass(frozen=True)
class DisturbanceConfig:
    """The disturbances of a realistic line, each a section with its own ``enabled`` switch."""

    name: str = _f(None, doc="short name")
    description: str = _f(None, default="", doc="what this config describes and where it comes from")
    dropper_errors: DropperErrors = _f(None, default=DropperErrors())
    irregularity: Irregularity = _f(None, default=Irregularity())
    pantograph_turbulence: PantographTurbulence = _f(None, default=PantographTurbulence())
    wire_wind: WireWind = _f(None, default=WireWind())
    carbody: Carbody = _f(None, default=Carbody())
    faults: Faults = _f(None, default=Faults())
    source: str = _f(None, default="<code>", doc="file the config was loaded from")

    def switched(self, switches: dict[str, bool]) -> DisturbanceConfig:
        """This config with the named disturbances turned on or off (names: DISTURBANCE_SWITCHES)."""
        unknown = sorted(set(switches) - set(DISTURBANCE_SWITCHES))
        if unknown:
            raise ConfigError(f"{self.source}: {unknown[0]}: unknown disturbance (known: {list(DISTURBANCE_SWITCHES)})")
        changes = {}
        for key, on in switches.items():
            if not isinstance(on, bool):
                raise ConfigError(f"{self.source}: {key}: the switch must be True or False, got {on!r}")
            changes[key] = dataclasses.replace(getattr(self, key), enabled=on)
        return dataclasses.replace(self, **changes)

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the disturbances that are on."""
        return tuple(key for key in DISTURBANCE_SWITCHES if getattr(self, key).enabled)

    def _validate(self) -> None:
        where = self.source
        for key, section in (("irregularity", self.irregularity), ("carbody", self.carbody)):
            band = section.wavelength_band_m if key == "irregularity" else section.track_wavelength_band_m
            problem = _band(band)
            if problem:
                raise ConfigError(f"{where}: {key}: wavelength band {problem}, got {list(band)}")
        if abs(self.wire_wind.mean_inclination_deg) > 45.0:
            raise ConfigError(
                f"{where}: wire_wind.mean_inclination_deg: must lie within +/-45 degrees, got {self.wire_wind.mean_inclination_deg}"
            )


# ----------------------------------------------------------------------------------------------
# A neighbouring track: a second catenary hung from the same supports, with a train of its own
# ----------------------------------------------------------------------------------------------

TRAIN_DIRECTIONS = ("same", "opposite")


@dataclass(frozen=True)
class SharedSupports:
    """The support structures (portals, headspans) both tracks hang from at every inner support of
    the section (the end supports are anchors). Each is one vertical degree of freedom: a mass on a
    spring to the ground, carrying both tracks' messenger supports (a rigid messenger support sits
    on it, an elastic one is a spring to it) and both tracks' steady arms (springs to it instead of
    to the ground) [A: the structure's first vertical mode, with the same displacement at both
    tracks' hanging points]. Statically the structure is regulated so that both catenaries hang at
    their design heights [A: as installed lines are adjusted], so the tracks' static states are
    their single-track ones; it changes the dynamics only."""

    rigid: bool = _f(None, default=False, doc="true: the structures do not move and the two tracks are not coupled")
    stiffness_n_per_m: float = _f(_positive, default=1.0e6, doc="vertical stiffness of each structure to the ground in N/m")
    mass_kg: float = _f(_non_negative, default=0.0, doc="mass moving with each structure's vertical DOF in kg")


@dataclass(frozen=True)
class NeighbourTrain:
    """The train on the neighbouring track. It runs the own train's pantograph config, passive [A:
    the kernels share one pantograph model; a speed of its own changes only its aerodynamic
    uplift, which is applied to it as an extra force]."""

    direction: str = _f(None, default="opposite", doc='"same" as the own train (towards increasing x) or "opposite"')
    speed_kmh: float | None = _f(_positive, default=None, doc="its speed in km/h (absent: the own train's)")
    time_offset_s: float = _f(
        None,
        default=0.0,
        doc="when its leading pantograph passes the section's first support in its direction of travel (x = 0 running "
        "the same way, the last support running the opposite way), in s from the start of the pass (t = 0, the own "
        "train's leading pantograph at its start); negative: earlier, it is then inside the section at t = 0",
    )
    n_pantographs: int = _f(_non_negative, default=1, doc="its number of pantographs (0: no train, the coupling alone)")
    spacing_m: float = _f(_positive, default=200.0, doc="distance between its pantographs in m")

    def _validate(self, where: str) -> None:
        if self.direction not in TRAIN_DIRECTIONS:
            raise ConfigError(f"{where}: train.direction: must be one of {TRAIN_DIRECTIONS}, got {self.direction!r}")


@dataclass(frozen=True)
class NeighbourConfig:
    """A neighbouring track coupled to the own one through shared supports, and the train on it."""

    name: str = _f(None, doc="short name")
    description: str = _f(None, default="", doc="what this config describes and where it comes from")
    catenary: str | None = _f(
        None,
        default=None,
        doc="the neighbouring track's catenary config (name or path; absent: the own track's). Its supports, droppers "
        "and FE stations must lie where the own track's do, and its damping be the same",
    )
    supports: SharedSupports = _f(None, default=SharedSupports())
    train: NeighbourTrain = _f(None, default=NeighbourTrain())
    source: str = _f(None, default="<code>", doc="file the config was loaded from")

    def _validate(self) -> None:
        self.train._validate(self.source)


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------


CONFIG_KINDS = ("catenary", "pantograph", "actuator", "disturbances", "neighbour")


def shipped_config_dir() -> Path:
    """Folder of the named configs installed with pantogym (``configs/`` of the source tree links to it)."""
    return package_path("configs")


def config_dirs() -> list[Path]:
    """Folders searched for a named config, in order: ``$PANTOGYM_CONFIG_DIR`` (if set), then the shipped configs.

    A user's config of the same name as a shipped one is found first."""
    user = os.environ.get("PANTOGYM_CONFIG_DIR")
    return ([Path(user)] if user else []) + [shipped_config_dir()]


def available_configs(kind: str) -> list[str]:
    """Names of the configs of ``kind`` ("catenary", "pantograph" or "actuator") in every searched folder."""
    if kind not in CONFIG_KINDS:
        raise ValueError(f"kind must be one of {CONFIG_KINDS}, got {kind!r}")
    return sorted({p.stem for folder in config_dirs() for p in (folder / kind).glob("*.toml")})


def _resolve(name_or_path: str | os.PathLike[str], kind: str) -> Path:
    path = Path(name_or_path)
    # a name is a name even where a folder of that name exists (``--actuators head-fast --out head-fast``)
    if path.suffix == ".toml" or path.is_file():
        if not path.is_file():
            raise ConfigError(f"{path}: no such {kind} config file")
        return path
    for folder in config_dirs():
        named = folder / kind / f"{name_or_path}.toml"
        if named.is_file():
            return named
    searched = ", ".join(str(folder / kind) for folder in config_dirs())
    raise ConfigError(f"unknown {kind} config {str(name_or_path)!r}: not a file, and not one of {available_configs(kind)} in {searched}")


# Every number of a config lies far inside this range in its own unit (N, kg, m, s ...). Values
# outside it are unit or typing errors, and they overflow, underflow or swamp double precision in
# the static solve (a dropper 1e20 N/m stiff makes the stiffness matrix numerically indefinite).
FLOAT_MAGNITUDE = (1.0e-12, 1.0e12)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def convert_value(value: Any, tp: Any, where: str, key: str) -> Any:
    """Check ``value`` (as TOML gives it) against the annotation ``tp`` and convert lists to tuples,
    ints to floats; a :class:`ConfigError` naming ``where`` and ``key`` if it does not fit. The
    loader's own check of every field, also used on values given from code (a sweep's overrides)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        # Convert with the one option whose shape the value has, so that its own, specific error
        # (e.g. "must be finite") reaches the user.
        options = [t for t in typing.get_args(tp) if _has_shape(value, t)]
        if len(options) == 1:
            return convert_value(value, options[0], where, key)
        for option in options:
            try:
                return convert_value(value, option, where, key)
            except ConfigError:
                continue
        expected = " or ".join(_describe(t) for t in typing.get_args(tp))
        raise ConfigError(f"{where}: {key}: expected {expected}, got {value!r}")
    if origin is tuple:
        (item_tp, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{where}: {key}: expected a list, got {value!r}")
        return tuple(convert_value(v, item_tp, where, f"{key}[{i}]") for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: {key}: expected a table, got {value!r}")
        return _build(tp, value, where, key)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: {key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {key}: must be finite, got {value!r}")
        if value != 0 and not FLOAT_MAGNITUDE[0] <= abs(value) <= FLOAT_MAGNITUDE[1]:
            raise ConfigError(
                f"{where}: {key}: must be 0 or between {FLOAT_MAGNITUDE[0]:g} and {FLOAT_MAGNITUDE[1]:g} in magnitude (in the unit its "
                f"name gives), got {value!r}"
            )
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: {key}: expected an integer, got {value!r}")
        return value
    if tp in (str, bool):
        if not isinstance(value, tp):
            raise ConfigError(f"{where}: {key}: expected {_type_name(tp)}, got {value!r}")
        return value
    raise TypeError(f"unsupported annotation {tp!r}")  # a programming error, not a config error


def _has_shape(value: Any, tp: Any) -> bool:
    """Whether ``value`` has the outer shape of ``tp`` (a number, a list of ..., a table)."""
    if typing.get_origin(tp) is tuple:
        item = typing.get_args(tp)[0]
        return isinstance(value, list) and (not value or _has_shape(value[0], item))
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if dataclasses.is_dataclass(tp):
        return isinstance(value, dict)
    return isinstance(value, tp)


def _describe(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is tuple:
        return f"a list of {_describe(typing.get_args(tp)[0])}"
    if tp is float:
        return "a number"
    return _type_name(tp)


def _build(cls: Any, table: dict[str, Any], where: str, prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    unknown = sorted(set(table) - set(fields))
    scope = f"{prefix}." if prefix else ""
    if unknown:
        raise ConfigError(f"{where}: {scope}{unknown[0]}: unknown key (known keys here: {sorted(fields)})")
    kwargs: dict[str, Any] = {}
    for name, fld in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in table:
            if fld.default is dataclasses.MISSING and fld.default_factory is dataclasses.MISSING:
                what = "table" if dataclasses.is_dataclass(hints[name]) else "field"
                doc = fld.metadata.get("doc") or (hints[name].__doc__ or "").strip().splitlines()[0]
                raise ConfigError(f"{where}: {key}: missing required {what} ({doc})")
            continue
        value = convert_value(table[name], hints[name], where, key)
        rule = fld.metadata.get("rule")
        if rule is not None:
            problem = rule(value)
            if problem:
                raise ConfigError(f"{where}: {key}: {problem}, got {table[name]!r}")
        kwargs[name] = value
    return cls(**kwargs)


def _load(cls: Any, name_or_path: Any, kind: str) -> Any:
    if isinstance(name_or_path, cls):
        name_or_path._validate()
        return name_or_path
    path = _resolve(name_or_path, kind)
    try:
        with path.open("rb") as fh:
            table = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    config = _build(cls, table, str(path))
    config = dataclasses.replace(config, source=str(path))
    config._validate()
    return config


def load_catenary(name_or_path: str | os.PathLike[str] | CatenaryConfig) -> CatenaryConfig:
    """Load and validate a catenary config given by name, path, or as an already loaded config."""
    return _load(CatenaryConfig, name_or_path, "catenary")


def load_pantograph(name_or_path: str | os.PathLike[str] | PantographConfig) -> PantographConfig:
    """Load and validate a pantograph config given by name, path, or as an already loaded config."""
    return _load(PantographConfig, name_or_path, "pantograph")


def load_actuator(name_or_path: str | os.PathLike[str] | ActuatorConfig) -> ActuatorConfig:
    """Load and validate an actuator config given by name, path, or as an already loaded config."""
    return _load(ActuatorConfig, name_or_path, "actuator")


def load_disturbances(name_or_path: str | os.PathLike[str] | DisturbanceConfig) -> DisturbanceConfig:
    """Load and validate a disturbance config given by name, path, or as an already loaded config."""
    return _load(DisturbanceConfig, name_or_path, "disturbances")


def load_neighbour(name_or_path: str | os.PathLike[str] | NeighbourConfig) -> NeighbourConfig:
    """Load and validate a neighbouring-track config given by name, path, or as an already loaded config."""
    return _load(NeighbourConfig, name_or_path, "neighbour")


def config_hash(config: Any) -> str:
    """A stable hash of a config's physical content (name, description and source excluded)."""
    data = dataclasses.asdict(config)
    for key in ("name", "description", "source"):
        data.pop(key, None)
    if data.get("wear") == {"positions_m": (), "cross_section_loss": ()}:
        data.pop("wear")  # an unworn line keeps the hash (and the cached models) it had before wear existed
    if "stitch" in data and data["stitch"] is None:
        data.pop("stitch")  # so does a line without stitch wires
    text = json.dumps(data, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
