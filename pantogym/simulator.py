"""The simulator: owns the state arrays, drives the numba kernel, records what was asked for.

:func:`simulate` runs a whole pass over the section; :class:`Simulator` can also be stepped one
control interval at a time with an actuator force per pantograph (what the environments do).

Pantographs run on the same wire at the same speed. Pantograph 0 leads: it starts at ``start_m``
(default 0, the section's first support), pantograph i starts ``i * spacing_m`` behind it, and the
run ends when the leading one reaches the section's last support. Before the first support the wire
is taken as rigid at its design height [A: the anchored end of the section], so a trailing pantograph
waits there at rest and enters the section as the leading one did, with no start transient of its
own. Every pantograph starts at rest in static equilibrium against the wire's static height at its
starting point; the catenary starts in its static state.

A neighbouring track (``neighbour``, :mod:`pantogym.catenary.tracks`) adds a second catenary hung from
the same support structures and a passive train on it, simulated with the own one as one system:
its pantographs follow the own train's in every per-pantograph array (records, statistics), and the
pass still ends when the own train's leading pantograph reaches the section's last support.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse

from .arguments import non_negative_number, positive_number
from .catenary.modal import ModalCatenary, build_modal_catenary
from .catenary.model import CatenaryModel, build_catenary_model
from .catenary.perturbation import LoadZones, load_zones, perturbed_model, remove_droppers_from_band
from .catenary.tracks import CoupledCatenary, CoupledModal, couple_modal, couple_tracks
from .config import (
    ACTUATOR_TARGETS,
    CatenaryConfig,
    DisturbanceConfig,
    NeighbourConfig,
    PantographConfig,
    config_hash,
    load_neighbour,
    load_pantograph,
)
from .disturbances.realisation import DrawnDisturbances, disturbance_config, draw_disturbances
from .kernels.common import (
    DIAG_MAX_SLACK_ITERATIONS,
    DIAG_REFACTORISATIONS,
    DIAG_SLACK_ITERATIONS,
    DIAG_UNCONVERGED_STEPS,
    MAX_SLACK_ITERATIONS,
    REALTIME_SLACK_ITERATIONS,
    STATUS_NOT_FINITE,
    STATUS_OK,
    STATUS_PAST_END,
    newmark_coefficients,
    step_scratch,
)
from .kernels.control import advance_realtime, new_copy_list
from .kernels.exact import advance_exact
from .kernels.modal import advance_modal
from .metrics import contact_statistics
from .pantograph import CONTACTS, PantographModel, build_pantograph_model

__all__ = ["Simulator", "SimulationResult", "RealtimeStepper", "simulate", "DEFAULT_DT_S", "default_dt_s", "SimulationError"]

MODELS = ("modal", "exact")
# The constraint contact's default Newmark damping [A]: gamma = 0.6, a spectral radius at infinite
# frequency of (1 - alpha_N) / (1 + alpha_N) = 0.82 (tests/test_contact.py checks the formula); a
# constraint's step-to-step force error then shrinks by that factor a step instead of growing
# (docs/contact.md). The family: Hughes, The Finite Element Method, 1987, ch. 9.
CONSTRAINT_NUMERICAL_DAMPING = 0.1
MAX_NUMERICAL_DAMPING = 0.5
# Each pantograph keeps work arrays the size of the catenary model (the exact one: 4 x its DOFs), and
# no train raises more than a handful.
MAX_PANTOGRAPHS = 100

# Physics time step per model; a 5 ms control period holds a whole number of steps. Exact: halving
# it changes sigma by less than 1 % on the validation cases (README, `pantogym convergence`).
# Modal: the same criterion, and agreement with the exact model within 2 % (`pantogym agreement`);
# both are tests (tests/test_validation.py, tests/test_modal.py).
DEFAULT_DT_S = {"exact": 5.0e-4, "modal": 1.0e-3}
# With the constraint contact, both models [A: the same criterion, measured on benchmark-2015 at 320
# km/h, docs/contact.md]: its Newmark damping makes the step first order, and at the modal model's
# 1 ms the minimum lies 2.7 N (3.7 %) from the exact model's; at 0.5 ms the two agree within 0.2 N,
# and halving the exact model's step changes sigma by 0.4 %.
CONSTRAINT_DT_S = 5.0e-4


def default_dt_s(model: str, contact: str = "penalty") -> float:
    """The validated physics step in s of a catenary model with a contact formulation."""
    return CONSTRAINT_DT_S if contact == "constraint" else DEFAULT_DT_S[model]


# Per (design line, model, cutoff, step): the load zones' kernel triplets and the kernel's matrices per
# broken-dropper set, read-only and shared between simulators (a few lines in a process).
_PLANT_CACHE: dict[tuple, dict] = {}


def _arrays_in(nested: tuple) -> list[np.ndarray]:
    """The arrays in a nested tuple (the kernel's parameters)."""
    found = []
    for a in nested:
        if isinstance(a, tuple):
            found.extend(_arrays_in(a))
        elif isinstance(a, np.ndarray):
            found.append(a)
    return found


class SimulationError(RuntimeError):
    """The simulation cannot go on (non-finite state, singular system, end of the section)."""


@dataclass(frozen=True)
class SimulationResult:
    """Records of one run (n_p pantographs, n_t samples at ``dt_s``, n_s supports).

    Attributes:
        time_s: (n_t,) time in s of each sample.
        position_m: (n_p, n_t) pantograph positions along the track from the first support, in m.
        contact_force_n: (n_p, n_t) raw (unfiltered) contact force in N.
        head_displacement_m: (n_p, n_t) head height in m (relative to the supports' contact-wire height).
        support_uplift_m: (n_s, n_t) contact-wire uplift at each support from its static position, in m.
        support_x_m: (n_s,) support positions in m.
        evaluation_range_m: (start, end) of the evaluation section in m.
        diagnostics: counters of the solver (refactorisations, slack iterations, unconverged steps).
        pantograph_track, support_track: (n_p,), (n_s,) the track (0: own, 1: the neighbouring one)
            of each pantograph and support record; None: one track.
    """

    time_s: np.ndarray
    position_m: np.ndarray
    contact_force_n: np.ndarray
    head_displacement_m: np.ndarray
    support_uplift_m: np.ndarray
    support_x_m: np.ndarray
    evaluation_range_m: tuple[float, float]
    dt_s: float
    speed_kmh: float
    catenary: str
    pantograph: str
    diagnostics: dict[str, int] = field(default_factory=dict)
    pantograph_track: np.ndarray | None = None
    support_track: np.ndarray | None = None

    @property
    def n_pantographs(self) -> int:
        return self.contact_force_n.shape[0]

    def statistics(self) -> list[dict[str, float]]:
        """EN 50318 statistics per pantograph (keys of ``pantogym validate --json``)."""
        return [self.pantograph_statistics(p) for p in range(self.n_pantographs)]

    def pantograph_statistics(self, pantograph: int) -> dict[str, float]:
        """EN 50318 statistics of pantograph ``pantograph`` (0 leads), with the uplift at its own track's supports."""
        on_track = slice(None)
        if self.support_track is not None:
            on_track = self.support_track == self.pantograph_track[pantograph]
        return contact_statistics(
            self.dt_s,
            self.position_m[pantograph],
            self.contact_force_n[pantograph],
            self.support_uplift_m[on_track],
            self.support_x_m[on_track],
            self.evaluation_range_m,
        )


class Simulator:
    """Pantograph-catenary simulator that can be stepped, on the modal or the exact catenary model.

    Args:
        catenary: catenary config name, path to a TOML file, or a loaded :class:`CatenaryConfig`.
        pantograph: pantograph config name, path, or a loaded :class:`PantographConfig`.
        speed_kmh: train speed in km/h; must stay below the contact wire's wave speed unless
            ``allow_supercritical`` is set.
        n_pantographs: number of pantographs on the wire.
        spacing_m: distance between consecutive pantographs in m.
        start_m: starting position of the leading pantograph in m (0: the section's first support).
        dt_s: physics time step in s (default: the validated one of the model and the contact,
            :func:`default_dt_s`).
        model: ``"modal"`` (component-mode synthesis, fast, the default) or ``"exact"`` (the full
            FE model, the reference).
        cutoff_hz: highest fixed-interface mode the modal model keeps per wire segment, in Hz: one
            value, or (contact wire, messenger); default: the catenary config's ``mesh.modal_cutoff_hz``.
        record: keep the time histories (needed for :meth:`result`); False keeps none.
        allow_supercritical: explicit opt-in for speeds at or above the wave speed.
        height_irregularity: optional function of the position x (m, an array) giving a change of the
            contact wire's static height (m) that the pantograph meets, e.g. installation errors and
            wear [A: it changes the contact geometry only, not the wire's dynamics or its static
            forces].
        actuator_on: the mass the actuator forces act on: ``"frame"`` (the one the pantograph config
            names) or ``"head"``.
        disturbances: a realistic line's disturbances (:mod:`pantogym.disturbances`): a
            disturbance config (name, path or loaded), drawn with ``rng``, or a
            :class:`~pantogym.disturbances.DrawnDisturbances` to run again; None: the ideal line.
        rng: generator (or seed) the disturbances are drawn from (default: a fresh one);
            :meth:`redraw` draws anew.
        neighbour: a neighbouring track on the same supports with a passive train of its own
            (:class:`~pantogym.config.NeighbourConfig`: name, path or loaded; None: one track). The
            disturbances act on the own track and train only [A: the other track is the design line].
        contact: ``"penalty"`` (a contact spring of the pantograph config's
            ``contact_stiffness_n_per_m``, the EN 50318 reference model's contact) or
            ``"constraint"`` (a unilateral constraint: a pressed head follows the wire exactly,
            the spring's infinite-stiffness limit, and still lifts off; see docs/contact.md).
        numerical_damping: alpha_N of the dissipative Newmark family (gamma = 1/2 + alpha_N, beta =
            (1 + alpha_N)^2 / 4), in [0, MAX_NUMERICAL_DAMPING]; 0 is average acceleration (no
            numerical damping, second order: the validated default). Default: 0 with the penalty
            contact, ``CONSTRAINT_NUMERICAL_DAMPING`` with the constraint contact, which needs it
            (average acceleration lets a constraint's force oscillate from step to step, without
            bound; docs/contact.md).
    """

    def __init__(
        self,
        catenary: str | os.PathLike[str] | CatenaryConfig,
        pantograph: str | os.PathLike[str] | PantographConfig,
        speed_kmh: float,
        *,
        n_pantographs: int = 1,
        spacing_m: float = 200.0,
        start_m: float = 0.0,
        dt_s: float | None = None,
        model: str = "modal",
        cutoff_hz: float | tuple[float, float] | None = None,
        record: bool = True,
        allow_supercritical: bool = False,
        height_irregularity: Callable[[np.ndarray], np.ndarray] | None = None,
        actuator_on: str = "frame",
        disturbances: str | os.PathLike[str] | DisturbanceConfig | DrawnDisturbances | None = None,
        rng: np.random.Generator | int | None = None,
        neighbour: str | os.PathLike[str] | NeighbourConfig | None = None,
        contact: str = "penalty",
        numerical_damping: float | None = None,
    ) -> None:
        self._init_args = dict(
            catenary=catenary, pantograph=pantograph, speed_kmh=speed_kmh, n_pantographs=n_pantographs, spacing_m=spacing_m,
            start_m=start_m, dt_s=dt_s, model=model, cutoff_hz=cutoff_hz, record=record, allow_supercritical=allow_supercritical,
            height_irregularity=height_irregularity, actuator_on=actuator_on, disturbances=disturbances, rng=None, neighbour=neighbour,
            contact=contact, numerical_damping=numerical_damping,
        )  # fmt: skip
        if actuator_on not in ACTUATOR_TARGETS:
            raise ValueError(f"actuator_on must be one of {ACTUATOR_TARGETS}, got {actuator_on!r}")
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        if contact not in CONTACTS:
            raise ValueError(f"contact must be one of {CONTACTS}, got {contact!r}")
        if numerical_damping is None:
            numerical_damping = CONSTRAINT_NUMERICAL_DAMPING if contact == "constraint" else 0.0
        numerical_damping = non_negative_number("numerical_damping", numerical_damping)
        if numerical_damping > MAX_NUMERICAL_DAMPING:
            raise ValueError(f"numerical_damping must lie in [0, {MAX_NUMERICAL_DAMPING}], got {numerical_damping!r}")
        if dt_s is None:
            dt_s = default_dt_s(model, contact)
        speed_kmh = positive_number("speed_kmh", speed_kmh)
        dt_s = positive_number("dt_s", dt_s)
        if isinstance(n_pantographs, bool) or not isinstance(n_pantographs, (int, np.integer)) or not 1 <= n_pantographs <= MAX_PANTOGRAPHS:
            raise ValueError(f"n_pantographs must be an integer >= 1 (and at most {MAX_PANTOGRAPHS}), got {n_pantographs!r}")
        spacing_m = positive_number("spacing_m", spacing_m)  # unused by one pantograph, but a wrong value is a caller's error
        if cutoff_hz is not None:  # checked for the exact model too (which does not use it); a bool is not 1 Hz
            pair = isinstance(cutoff_hz, (tuple, list))
            values = cutoff_hz if pair else (cutoff_hz,)
            numbers = all(isinstance(c, (int, float)) and not isinstance(c, bool) and c > 0 for c in values)
            if not numbers or (pair and len(values) != 2):
                raise ValueError(
                    f"cutoff_hz must be > 0 (inf keeps every mode), or a pair of such (contact wire, messenger); got {cutoff_hz!r}"
                )
        for name, flag in (("record", record), ("allow_supercritical", allow_supercritical)):
            if not isinstance(flag, (bool, np.bool_)):  # a string such as "no" would count as true
                raise ValueError(f"{name} must be True or False, got {flag!r}")
        self.model = model
        self.design_catenary: CatenaryModel = build_catenary_model(catenary)
        self.catenary: CatenaryModel = self.design_catenary  # the line as installed (see :meth:`redraw`)
        self.modal: ModalCatenary | None = build_modal_catenary(self.design_catenary, cutoff_hz=cutoff_hz) if model == "modal" else None
        pantograph = load_pantograph(pantograph)
        try:  # the aerodynamic uplift grows with the speed squared, which overflows for absurd speeds
            uplift_n = pantograph.uplift_force_n(speed_kmh)
        except OverflowError:
            uplift_n = math.inf
        if not math.isfinite(uplift_n):
            raise ValueError(f"speed_kmh = {speed_kmh} gives a non-finite uplift force with {pantograph.source}")
        self.pantograph: PantographModel = build_pantograph_model(pantograph, speed_kmh, actuator_on=actuator_on, contact=contact)
        self.contact = contact
        self.numerical_damping = float(numerical_damping)
        self.newmark_gamma = 0.5 + self.numerical_damping
        config = self.catenary.config
        wave_kmh = config.wave_speed_m_per_s * 3.6
        if speed_kmh >= wave_kmh and not allow_supercritical:
            raise ValueError(
                f"speed_kmh = {speed_kmh} is at or above the contact wire's wave speed {wave_kmh:.1f} km/h "
                f"(sqrt(tension / linear mass) of {config.source}); pass allow_supercritical=True to run it anyway"
            )
        length = config.section_length_m
        start_m = non_negative_number("start_m", start_m)  # a number (not a bool), finite (an int beyond floats too)
        if not start_m < length:
            raise ValueError(f"start_m must lie in [0, {length}) m, the section of {config.source}; got {start_m!r}")
        self.speed_kmh = speed_kmh
        self.speed_m_per_s = speed_kmh / 3.6
        self.dt_s = dt_s
        self.n_pantographs = int(n_pantographs)
        self.spacing_m = spacing_m
        self.start_x_m = float(start_m) - np.arange(n_pantographs) * (spacing_m if n_pantographs > 1 else 0.0)
        distance = length - self.start_x_m[0]
        with np.errstate(divide="ignore", over="ignore"):  # a speed that underflows to 0 m/s gives inf, refused below
            steps = distance / np.float64(self.speed_m_per_s * dt_s) * (1 - 1e-12)
        if not 1 <= steps < 2**63:  # the kernels count steps in int64
            raise ValueError(
                f"speed_kmh = {speed_kmh}, dt_s = {dt_s} and start_m = {start_m} give a pass of {steps:.3g} time steps over the "
                f"{distance:g} m to the section's end; it must hold at least one (and fewer than 2**63)"
            )
        self.n_steps_total = int(math.floor(steps))
        self.record = record
        self._height_irregularity = height_irregularity
        # what depends on the design line, the model and the step only, shared by every simulator of them
        # (environments that build a simulator per reset, such as the randomised one, reuse it)
        cutoff = self.modal.cutoff_hz if self.modal is not None else None
        self._plant_key = (config_hash(self.design_catenary.config), model, cutoff, self.dt_s, self.newmark_gamma)
        self._set_up_neighbour(neighbour, allow_supercritical)
        if contact == "constraint" and not self.catenary.contact_is_beam:
            # measured (docs/contact.md): en50318-2002 at 300 km/h, exact model, loses contact 78 % of
            # the time with 0.25 m elements and 62 % with 0.125 m; the penalty spring, 0 %
            raise ValueError(
                f"contact='constraint' needs a contact wire with bending stiffness, and {config.source} models it as a string "
                "(bending_stiffness_n_m2 = 0): a string's path between FE nodes kinks at every node, and a head that follows it "
                "exactly bounces off each kink; use the penalty contact there"
            )
        self.disturbance_config: DisturbanceConfig | None = None
        self.disturbances: DrawnDisturbances | None = None
        if isinstance(disturbances, DrawnDisturbances):
            n_d = len(self.design_catenary.dropper_x_m)
            disturbances.check_matches(n_d, self.n_steps_total + 1, self.n_pantographs, self._load_zones()[0].n_zones, self.dt_s)
            self.disturbance_config = disturbances.config
            self._apply(disturbances)
        elif disturbances is not None:
            self.disturbance_config = disturbance_config(disturbances)
            self.redraw(rng)
        else:
            self._apply(None)

    # -- set-up ----------------------------------------------------------------------------
    def _set_up_neighbour(self, neighbour: str | os.PathLike[str] | NeighbourConfig | None, allow_supercritical: bool) -> None:
        """The plant the kernel runs (one track, or both on shared supports) and the neighbouring
        train's pantographs: where each starts, its signed velocity, its track."""
        self.neighbour: NeighbourConfig | None = None if neighbour is None else load_neighbour(neighbour)
        self._coupled: CoupledCatenary | None = None
        self._coupled_modal: CoupledModal | None = None
        start, velocity = np.zeros(0), np.zeros(0)
        self.neighbour_speed_kmh: float | None = None
        if self.neighbour is not None:
            self._plant_key += (config_hash(self.neighbour),)
            cache = _PLANT_CACHE.setdefault(self._plant_key, {})
            if "coupled" not in cache:
                coupled = couple_tracks(self.design_catenary, self.neighbour)
                cutoff = self.modal.cutoff_hz if self.modal is not None else None
                cache["coupled"] = (coupled, couple_modal(coupled, cutoff_hz=cutoff) if self.modal is not None else None)
            self._coupled, self._coupled_modal = cache["coupled"]
            train, where = self.neighbour.train, self.neighbour.source
            other = self._coupled.tracks[1].config
            speed_kmh = self.speed_kmh if train.speed_kmh is None else train.speed_kmh
            if speed_kmh >= other.wave_speed_m_per_s * 3.6 and not allow_supercritical:
                raise ValueError(
                    f"{where}: train.speed_kmh: {speed_kmh} km/h is at or above the neighbouring contact wire's wave speed "
                    f"{other.wave_speed_m_per_s * 3.6:.1f} km/h ({other.source}); pass allow_supercritical=True to run it anyway"
                )
            if self.n_pantographs + train.n_pantographs > MAX_PANTOGRAPHS:
                raise ValueError(f"{where}: train.n_pantographs: with the own train's {self.n_pantographs}, at most {MAX_PANTOGRAPHS}")
            v = speed_kmh / 3.6
            behind = np.arange(train.n_pantographs) * train.spacing_m
            if train.direction == "same":  # passes x = 0 at time_offset_s
                start, velocity = -v * train.time_offset_s - behind, np.full(train.n_pantographs, v)
            else:  # passes the last support at time_offset_s
                start = self.catenary.config.section_length_m + v * train.time_offset_s + behind
                velocity = np.full(train.n_pantographs, -v)
            self.neighbour_speed_kmh = speed_kmh
        # every simulated pantograph: the own train's first, then the neighbouring train's
        self.pantograph_start_x_m = np.concatenate([self.start_x_m, start])
        self.pantograph_velocity_m_per_s = np.concatenate([np.full(self.n_pantographs, self.speed_m_per_s), velocity])
        self.pantograph_track = np.concatenate([np.zeros(self.n_pantographs, dtype=np.int64), np.ones(len(start), dtype=np.int64)])

    @property
    def _newmark_a0_a1(self) -> tuple[float, float]:
        """Newmark's a0 = 1/(beta dt^2) and a1 = gamma/(beta dt), the kernels' own values."""
        a0, a1 = newmark_coefficients(self.dt_s, self.newmark_gamma)[:2]
        return a0, a1

    @property
    def n_simulated_pantographs(self) -> int:
        """The own train's pantographs and the neighbouring train's (``n_pantographs`` without a neighbour)."""
        return len(self.pantograph_start_x_m)

    @property
    def _plant_fe(self) -> CatenaryModel | CoupledCatenary:
        """The FE system the kernel runs: the own track's design model, or both tracks coupled."""
        return self.design_catenary if self._coupled is None else self._coupled

    @property
    def _plant_modal(self) -> ModalCatenary | CoupledModal | None:
        return self.modal if self._coupled_modal is None else self._coupled_modal

    def redraw(self, rng: np.random.Generator | int | None = None) -> DrawnDisturbances:
        """Draw the disturbances anew from ``rng`` (a generator or a seed) and restart the pass:
        a new installed line, wind, track and turbulence. Needs a disturbance config."""
        if self.disturbance_config is None:
            raise SimulationError("this simulator has no disturbance config to draw from (disturbances=None)")
        generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        zones = self._load_zones()[0]
        drawn = draw_disturbances(
            self.disturbance_config, self.design_catenary, zones, self.pantograph.config, self.speed_kmh, self.start_x_m, self.dt_s,
            self.n_steps_total, generator,
        )  # fmt: skip
        self._apply(drawn)
        return drawn

    def _apply(self, drawn: DrawnDisturbances | None) -> None:
        """Build the installed line and the kernel's arrays for ``drawn`` (None: the ideal line)."""
        self.disturbances = drawn
        self._init_args["disturbances"] = drawn  # a copy (pickle) reruns what was drawn
        design = self.design_catenary
        if drawn is None:
            self.catenary = design
        else:
            static_wind = drawn.wire_static_load_n_per_m
            static_load = self._load_zones()[0].fe_load(design.n_dofs, static_wind) if static_wind.any() else None  # mostly none
            errors, broken = drawn.dropper_length_error_m, drawn.broken_droppers
            self.catenary = perturbed_model(design, dropper_length_error_m=errors, broken_droppers=broken, static_load_n=static_load)
        self._contact_height_m, self._contact_slope = self._static_contact_geometry()
        self._setup_arrays()

    def _load_zones(self) -> tuple[LoadZones, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The line's load zones, and their unit loads as triplets over the kernel's right-hand side;
        built on first use (wind on the wires).

        Modal kernel: the reduced loads T^T f (boundary DOFs, then modes), and a mode's load also
        enters the boundary rows it couples to as the kernel's elimination of the modes does,
        r_b - gamma M_bq D^-1 r_q."""
        cache = _PLANT_CACHE.setdefault(self._plant_key, {})
        if "zones" in cache:
            return cache["zones"]
        zones = load_zones(self.design_catenary)
        rows, cols, values = zones.rows, zones.cols, zones.values
        mod = self._plant_modal
        if self._coupled_modal is not None:  # the own track's wind, on the composite DOFs
            rows, cols, values = self._coupled_modal.project_own(rows, cols, values, zones.n_zones)
        elif mod is not None:
            rows, cols, values = mod.project(rows, cols, values, zones.n_zones)
        elif self._coupled is not None:
            rows = self._coupled.own_dof[rows]
        if mod is not None:
            damping = self.design_catenary.config.damping
            a0, a1 = self._newmark_a0_a1
            gamma = a0 + a1 * damping.alpha_per_s
            mode_d = (1.0 + a1 * damping.beta_s) * mod.mode_eigenvalue + gamma
            n_b = mod.n_boundary
            modes = rows >= n_b
            j = rows[modes] - n_b
            all_rows, all_cols, all_values = [rows], [cols], [values]
            for c in range(mod.mode_coupling_dof.shape[1]):
                dof = mod.mode_coupling_dof[j, c]
                keep = dof >= 0
                all_rows.append(dof[keep])
                all_cols.append(cols[modes][keep])
                all_values.append(-gamma * mod.mode_coupling_mass[j, c][keep] * values[modes][keep] / mode_d[j][keep])
            summed = scipy.sparse.csr_matrix(
                (np.concatenate(all_values), (np.concatenate(all_rows), np.concatenate(all_cols))), shape=(mod.n_dofs, zones.n_zones)
            ).tocoo()  # duplicates summed
            rows, cols, values = summed.row.astype(np.int64), summed.col.astype(np.int64), summed.data
        # round-off of loads that vanish by symmetry (a uniform load on an antisymmetric mode) is not a load
        keep = np.abs(values) > 1e-12 * np.abs(values).max()
        order = np.argsort(rows[keep], kind="stable")  # the kernel takes the rows in order
        rows, cols, values = rows[keep][order], cols[keep][order], values[keep][order]
        for a in (rows, cols, values):
            a.flags.writeable = False
        cache["zones"] = (zones, (rows, cols, values))
        return cache["zones"]

    def _static_contact_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Static contact-wire height and slope at the FE stations: the installed line's, with the
        drawn irregularity and the given ``height_irregularity``."""
        cat = self.catenary
        x = cat.station_x_m
        offset = np.zeros_like(x)
        if self._height_irregularity is not None:
            given = np.asarray(self._height_irregularity(x), dtype=float)
            if given.shape != x.shape or not np.all(np.isfinite(given)):
                raise ValueError(
                    f"height_irregularity must return finite heights (m) of the shape of its input {x.shape}, got {given.shape}"
                )
            offset += given
        if self.disturbances is not None:
            offset += self.disturbances.irregularity(x)
        if not offset.any():
            return cat.contact_height_m, cat.contact_slope
        slope = cat.contact_slope + np.gradient(offset, x) if cat.contact_is_beam else cat.contact_slope
        return cat.contact_height_m + offset, slope

    def _pantograph_load(self) -> np.ndarray:
        """(n_t, n_p, n_m) disturbance forces on the pantograph masses per step (no rows: none), over
        every simulated pantograph: the uplift's change on the mass it acts on, and the roof's motion
        through the lowest spring and damper, k_0 r + c_0 dr/dt (the own train's); the neighbouring
        train's uplift difference at its own speed."""
        drawn, pan = self.disturbances, self.pantograph
        n_p, n_all = self.n_pantographs, self.n_simulated_pantographs
        uplift_mass = pan.config.mass_index(pan.config.uplift.applied_to)
        # the neighbouring train runs the own pantograph config; at a speed of its own its aerodynamic uplift differs
        other_uplift_n = 0.0 if self.neighbour_speed_kmh is None else pan.config.uplift_force_n(self.neighbour_speed_kmh)
        uplift_difference_n = other_uplift_n - pan.config.uplift_force_n(self.speed_kmh) if n_all > n_p else 0.0
        disturbed = drawn is not None and (drawn.uplift_change_n.any() or drawn.roof_displacement_m.any())
        if not disturbed and uplift_difference_n == 0.0:
            return np.zeros((0, n_all, pan.n_masses))
        load = np.zeros((self.n_steps_total + 1, n_all, pan.n_masses))
        load[:, n_p:, uplift_mass] = uplift_difference_n
        if disturbed:
            load[:, :n_p, uplift_mass] += drawn.uplift_change_n
            lowest = pan.config.masses[0]
            roof = lowest.stiffness_n_per_m * drawn.roof_displacement_m + lowest.damping_n_s_per_m * drawn.roof_velocity_m_per_s
            load[:, :n_p, 0] += roof
        return load

    def _wire_load_arrays(self) -> tuple[np.ndarray, ...]:
        """(series, rows, cols, values) of the wire loads for the kernel, and the sampling step in s."""
        drawn = self.disturbances
        if drawn is None or not drawn.wire_load_n_per_m.any():
            empty = np.zeros(0, dtype=np.int64)
            return np.zeros((2, 1)), empty, empty, np.zeros(0), 1.0
        _, (rows, cols, values) = self._load_zones()
        return np.ascontiguousarray(drawn.wire_load_n_per_m), rows, cols, values, drawn.wire_load_dt_s

    def _setup_arrays(self) -> None:
        cat, pan = self.catenary, self.pantograph
        length = cat.config.section_length_m
        dt = self.dt_s
        alpha = cat.config.damping.alpha_per_s
        beta = cat.config.damping.beta_s
        a0, a1 = self._newmark_a0_a1
        n_p, n_m = self.n_simulated_pantographs, pan.n_masses
        coupled = self._coupled
        other = coupled.tracks[1] if coupled is not None else None
        n_d = len(cat.dropper_x_m) + (len(other.dropper_x_m) if other is not None else 0)
        p_effective = pan.stiffness + a1 * pan.damping + a0 * pan.mass
        self._p_effective_inverse = np.linalg.inv(p_effective)
        self._z = np.zeros((n_p, n_m))
        self._zv = np.zeros((n_p, n_m))
        self._za = np.zeros((n_p, n_m))
        self._force = np.zeros(n_p)
        pantograph_load = self._pantograph_load()
        heights = [self._contact_height_m] + ([other.contact_height_m] if other is not None else [])
        for p in range(n_p):
            x = float(np.clip(self.pantograph_start_x_m[p], 0.0, length))
            height = float(np.interp(x, cat.station_x_m, heights[self.pantograph_track[p]]))
            extra = pantograph_load[0, p] if len(pantograph_load) else None
            self._z[p], self._force[p] = pan.static_state(height, extra_force_n=extra)
        self._slack = np.zeros(n_d, dtype=np.bool_)
        self._int_state = np.zeros(3, dtype=np.int64)
        self._diagnostics = np.zeros(4, dtype=np.int64)
        # the kernels take a contact wire per pantograph (its track's), on one station grid
        pantograph_params = (
            pan.mass, pan.damping, self._p_effective_inverse, pan.static_force_n, pan.actuator_mass, self.pantograph_start_x_m,
            self.pantograph_velocity_m_per_s, self.pantograph_track,
        )  # fmt: skip
        if coupled is None:
            contact_dofs = cat.contact_dofs[None]
            droppers = (cat.dropper_stiffness_n_per_m, cat.dropper_tension_n)
        else:  # the own track as installed, the neighbouring one as designed
            contact_dofs = coupled.contact_dofs
            droppers = tuple(np.concatenate([a, b]) for a, b in ((cat.dropper_stiffness_n_per_m, other.dropper_stiffness_n_per_m),
                                                                  (cat.dropper_tension_n, other.dropper_tension_n)))  # fmt: skip
        heights = np.stack(heights)
        slopes = np.stack([self._contact_slope] + ([other.contact_slope] if other is not None else []))
        geometry = (cat.station_x_m, contact_dofs, heights, slopes, cat.contact_is_beam)
        broken = np.flatnonzero(cat.dropper_stiffness_n_per_m != self.design_catenary.dropper_stiffness_n_per_m)
        matrices = self._matrices(tuple(broken.tolist()))
        *wire_loads, wire_load_dt = self._wire_load_arrays()
        loads = (pantograph_load, *wire_loads)
        scalars = np.array([dt, alpha, beta, pan.contact_stiffness_n_per_m, wire_load_dt, self.newmark_gamma, MAX_SLACK_ITERATIONS])
        if self.modal is None:
            fe = self._plant_fe
            n = n_b = fe.n_dofs
            s_taut, damping_band = matrices
            dropper_dofs = (fe.dropper_contact_dof, fe.dropper_messenger_dof)
            support_dofs = fe.support_contact_dof
            taut, model_params = s_taut, (fe.mass_band, damping_band)
            model_work = ()
            self._kernel = advance_exact
        else:
            mod = self._plant_modal
            n_b, n = mod.n_boundary, mod.n_dofs
            schur, damping_band, mode_d = matrices
            dropper_dofs = (mod.dropper_contact_dof, mod.dropper_messenger_dof)
            support_dofs = mod.support_contact_dof
            element_arrays = (
                mod.element_segment, mod.element_boundary_dof, mod.element_boundary_shape, mod.element_mode_start,
                mod.element_mode_count, mod.element_mode_shape, mod.element_residual,
            )  # fmt: skip
            taut = schur
            if coupled is None:  # one wire
                element_arrays = tuple(a[None] for a in element_arrays)
            model_params = (
                mod.boundary_mass_band, damping_band, alpha + beta * mod.mode_eigenvalue, 1.0 / mode_d, *mod.segment_layout(),
                *element_arrays,
            )  # fmt: skip
            shapes = mod.element_mode_shape.shape[-1]  # the most modes of one segment
            model_work = (np.zeros((n_p, n_b)), np.zeros((n_p, 4)), np.zeros((n_p, shapes)), np.zeros(n_p), np.zeros(4))
            self._kernel = advance_modal
        work = (np.zeros((3 if self.modal is None else 5, n)), step_scratch(n, n_d, n_p, n_m, wire_loads[0].shape[1]), model_work)
        self._u, self._q1, self._q2 = np.zeros(n), np.zeros(n), np.zeros(n)
        state = (
            self._u, self._q1, self._q2, self._slack, np.zeros_like(taut), np.zeros(n_d, dtype=np.bool_),
            np.zeros((n_p, 4, n_b) if self.modal is None else (n_p, n_b, 4)), np.full(n_p, -1, dtype=np.int64), self._int_state,
            self._z, self._zv, self._za, self._force,
        )  # fmt: skip
        params = (taut, (*dropper_dofs, *droppers), geometry, support_dofs, pantograph_params, loads, scalars, model_params)
        self._kernel_state = state
        for a in _arrays_in(params):  # shared, never written: read-only also lets environments share them between copies
            a.flags.writeable = False
        self._kernel_params = params
        self._kernel_work = work  # evolving scratch (the modal kernel keeps its right-hand side there)
        self._initial_values = [a.copy() for a in self._evolving_arrays()]
        # Record buffers grow by doubling (a slow run over a long section would otherwise
        # allocate its whole history up front); without recording they are scratch space.
        self._n_support_records = len(support_dofs)
        self._records = self._allocate_records(min(self.n_steps_total, 1 << 14) if self.record else 1)
        self._last_call_force = np.zeros((n_p, 0))

    def _matrices(self, broken: tuple[int, ...]) -> tuple[np.ndarray, ...]:
        """The kernel's matrices for the line without the ``broken`` droppers, computed once per set:
        exact model (S_taut, C); modal model (Sigma, C_bb, the modes' d = (1 + a1 beta) lambda + gamma)."""
        cache = _PLANT_CACHE.setdefault(self._plant_key, {}).setdefault("matrices", {})
        if broken in cache:
            return cache[broken]
        damping = self.design_catenary.config.damping
        alpha, beta = damping.alpha_per_s, damping.beta_s
        a0, a1 = self._newmark_a0_a1
        design = self._plant_fe  # the own track's droppers come first in it
        index = np.array(broken, dtype=np.int64)
        k_removed = design.dropper_stiffness_n_per_m[index]
        if self.modal is None:
            # a dropper spring joins two FE DOFs; removing it leaves the rest of K as it was
            stiffness = remove_droppers_from_band(
                design.stiffness_band, design.dropper_contact_dof[index], design.dropper_messenger_dof[index], k_removed
            )
            damping_band = alpha * design.mass_band + beta * stiffness
            matrices = (stiffness + a1 * damping_band + a0 * design.mass_band, damping_band)
        else:
            mod = self._plant_modal
            gamma = a0 + a1 * alpha
            stiffness_factor = 1.0 + a1 * beta
            mode_d = stiffness_factor * mod.mode_eigenvalue + gamma
            # a dropper's DOFs are boundary DOFs: removing its spring is exact on the boundary
            stiffness = remove_droppers_from_band(
                mod.boundary_stiffness_band, mod.dropper_contact_dof[index], mod.dropper_messenger_dof[index], k_removed
            )
            # Sigma = S_bb - gamma^2 sum_j m_j m_j^T / d_j, into S_bb's lower band
            schur = stiffness_factor * stiffness + gamma * mod.boundary_mass_band
            dof, mass = mod.mode_coupling_dof, mod.mode_coupling_mass
            for c1 in range(dof.shape[1]):
                for c2 in range(dof.shape[1]):
                    keep = (dof[:, c1] >= 0) & (dof[:, c2] >= dof[:, c1])
                    rows, cols = dof[keep, c2], dof[keep, c1]
                    np.add.at(schur, (rows - cols, cols), -(gamma**2) * mass[keep, c1] * mass[keep, c2] / mode_d[keep])
            matrices = (schur, alpha * mod.boundary_mass_band + beta * stiffness, mode_d)
        for a in matrices:
            a.flags.writeable = False
        if len(cache) > 16:  # broken-dropper sets are drawn anew per pass: keep the intact line's and a few
            for key in [k for k in cache if k]:
                del cache[key]
        cache[broken] = matrices
        return matrices

    def _allocate_records(self, n_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Buffers for (contact force, support uplift, head displacement) of ``n_steps`` steps."""
        n_p, n_s = self.n_simulated_pantographs, self._n_support_records
        return np.zeros((n_p, n_steps)), np.zeros((n_s, n_steps)), np.zeros((n_p, n_steps))

    def _evolving_arrays(self) -> list[np.ndarray]:
        """Every array the kernel changes, the records and diagnostics aside."""
        return [*self._kernel_state, *_arrays_in(self._kernel_work)]

    def reset(self) -> None:
        """Back to the starting state (time 0, static state, pantographs at rest), in place."""
        for target, value in zip(self._evolving_arrays(), self._initial_values, strict=True):
            target[...] = value
        self._diagnostics[:] = 0
        self._last_call_force = np.zeros((self.n_simulated_pantographs, 0))

    def kernel_arrays(self) -> tuple[tuple, tuple, tuple, tuple, np.ndarray]:
        """(state, parameters, work, records, diagnostics) as the kernel takes them, for callers that
        drive the kernel themselves (the environments' batched step). The records are grown to the
        whole pass first, so the arrays stay the same objects until the end of the pass; the
        parameters are read-only and equal between simulators of the same arguments."""
        if self.record:
            self._grow_records(self.n_steps_total)
        return self._kernel_state, self._kernel_params, self._kernel_work, self._records, self._diagnostics

    @property
    def kernel(self) -> Callable:
        """The numba kernel this simulator drives (``advance_modal`` or ``advance_exact``)."""
        return self._kernel

    def _grow_records(self, n_steps: int) -> None:
        capacity = self._records[0].shape[1]
        if n_steps > capacity:
            start = self.step_index if self.record else 0
            grown = self._allocate_records(max(n_steps, 2 * capacity) if self.record else n_steps)
            for new, old in zip(grown, self._records):
                new[:, :start] = old[:, :start]
            self._records = grown

    # -- pickling: rebuild from the arguments, then restore the evolving arrays --------------
    def __getstate__(self) -> dict:
        evolving = self._evolving_arrays()
        return {"init_args": self._init_args, "evolving": evolving, "records": self._records, "diagnostics": self._diagnostics}

    def __setstate__(self, state: dict) -> None:
        # Rebuilding shares the read-only cached model arrays, so the kernel runs the same compiled
        # specialisation as the original and a copy continues bit for bit.
        self.__init__(**state["init_args"])
        for target, value in zip(self._evolving_arrays(), state["evolving"], strict=True):
            target[...] = value
        self._records = state["records"]
        self._diagnostics[:] = state["diagnostics"]

    # -- state -----------------------------------------------------------------------------
    @property
    def step_index(self) -> int:
        """Number of physics steps taken."""
        return int(self._int_state[0])

    @property
    def time_s(self) -> float:
        return self.step_index * self.dt_s

    @property
    def positions_m(self) -> np.ndarray:
        """Current pantograph positions along the track in m (leading first)."""
        return self.start_x_m + self.speed_m_per_s * self.time_s

    @property
    def steps_left(self) -> int:
        return self.n_steps_total - self.step_index

    @property
    def last_call_contact_force_n(self) -> np.ndarray:
        """Contact force (N) of each pantograph at every physics step of the last :meth:`step` call (copy)."""
        return self._last_call_force.copy()

    @property
    def contact_force_n(self) -> np.ndarray:
        """Contact force of each pantograph at the last step in N (a copy)."""
        return self._force.copy()

    @property
    def pantograph_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Displacements (m) and velocities (m/s) of the pantograph masses, (n_p, n_m) copies."""
        return self._z.copy(), self._zv.copy()

    @property
    def slack_droppers(self) -> np.ndarray:
        """Boolean mask of the droppers that are slack now (copy)."""
        return self._slack.copy()

    @property
    def catenary_state(self) -> tuple[np.ndarray, np.ndarray]:
        """FE DOF displacements (m, rad) from the static state and their rates (copies).

        DOF numbering: ``self.catenary.contact_dofs`` / ``messenger_dofs``; with a neighbouring track
        the coupled system's (:class:`~pantogym.catenary.tracks.CoupledCatenary`, ``track_dof``).
        The modal model's reduced state is expanded to the FE DOFs.
        """
        velocity = self._q2 - self._newmark_a0_a1[1] * self._u  # q2 = a1 u + v
        if self.modal is None:
            return self._u.copy(), velocity
        return self._plant_modal.to_full(self._u), self._plant_modal.to_full(velocity)

    @property
    def static_contact_height_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(x of the FE stations in m, static contact-wire height there in m from the supports'
        height): the design profile plus the height irregularity, as the pantograph meets it."""
        return self.catenary.station_x_m, self._contact_height_m

    @property
    def diagnostics(self) -> dict[str, int]:
        d = self._diagnostics
        return {
            "refactorisations": int(d[DIAG_REFACTORISATIONS]),
            "slack_iterations": int(d[DIAG_SLACK_ITERATIONS]),
            "unconverged_steps": int(d[DIAG_UNCONVERGED_STEPS]),
            "max_slack_iterations": int(d[DIAG_MAX_SLACK_ITERATIONS]),
        }

    # -- stepping --------------------------------------------------------------------------
    def _actuator_array(self, actuator_force_n: float | np.ndarray | None, n_steps: int) -> np.ndarray:
        """Actuator forces as (n_steps, n_simulated_pantographs), from a number, (n_p,) or (n_steps,
        n_p) for the own train's pantographs (the neighbouring train's are passive: zero)."""
        if actuator_force_n is None:
            return np.zeros((n_steps, self.n_simulated_pantographs))
        forces = np.asarray(actuator_force_n, dtype=float)
        shapes = ((), (self.n_pantographs,), (n_steps, self.n_pantographs))
        if forces.shape not in shapes:
            raise ValueError(
                f"actuator_force_n must be a number or have shape ({self.n_pantographs},) or ({n_steps}, {self.n_pantographs}), "
                f"got shape {forces.shape}"
            )
        if not np.all(np.isfinite(forces)):
            raise ValueError(f"actuator_force_n must be finite, got {forces.tolist()}")
        own = np.broadcast_to(forces, (n_steps, self.n_pantographs))
        if self.n_simulated_pantographs == self.n_pantographs:
            return np.ascontiguousarray(own)
        return np.concatenate([own, np.zeros((n_steps, self.n_simulated_pantographs - self.n_pantographs))], axis=1)

    def step(self, actuator_force_n: float | np.ndarray | None = None, n_steps: int = 1) -> np.ndarray:
        """Advance ``n_steps`` physics steps with the actuator forces in N: one value for every
        pantograph and step, one per pantograph (held), or one per step and pantograph
        (``(n_steps, n_pantographs)``).

        Returns the contact force of each pantograph at the last step in N.
        """
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        if n_steps > self.steps_left:
            raise SimulationError(
                f"cannot advance {n_steps} steps: only {self.steps_left} are left before the leading pantograph leaves the section"
            )
        forces = self._actuator_array(actuator_force_n, n_steps)
        start = self.step_index if self.record else 0
        self._grow_records(start + n_steps)
        out = tuple(a[:, start : start + n_steps] for a in self._records)
        status = self._kernel(n_steps, forces, self._kernel_state, self._kernel_params, self._kernel_work, out, self._diagnostics)
        self._last_call_force = out[0]
        if status != STATUS_OK:
            what = "a non-finite state" if status == STATUS_NOT_FINITE else "a system that is not positive definite"
            raise SimulationError(f"the simulation reached {what} at t = {self.time_s:.4f} s (step {self.step_index})")
        return self._force.copy()

    def realtime(self, control_period_s: float = 0.005, *, max_slack_iterations: int = REALTIME_SLACK_ITERATIONS) -> RealtimeStepper:
        """A real-time step for hardware-in-the-loop rigs: see :class:`RealtimeStepper`."""
        return RealtimeStepper(self, control_period_s, max_slack_iterations=max_slack_iterations)

    def run(self, actuator_force_n: float | np.ndarray | None = None, *, progress: bool | None = None) -> SimulationResult:
        """Run to the end of the section with a constant actuator force and return the records."""
        if progress is None:
            progress = sys.stderr.isatty()
        chunk = max(1, int(round(0.25 / self.dt_s)))
        while self.steps_left > 0:
            self.step(actuator_force_n, min(chunk, self.steps_left))
            if progress:
                done = self.step_index / self.n_steps_total
                bar = "#" * int(30 * done)
                sys.stderr.write(f"\r  simulating {self.speed_kmh:g} km/h [{bar:<30}] {100 * done:5.1f} %")
                sys.stderr.flush()
        if progress:
            sys.stderr.write("\n")
        return self.result()

    def result(self) -> SimulationResult:
        """The records so far (requires ``record=True``)."""
        if not self.record:
            raise SimulationError("this simulator keeps no history (record=False)")
        k = self.step_index
        time = (np.arange(k) + 1) * self.dt_s
        return SimulationResult(
            time_s=time,
            position_m=self.pantograph_start_x_m[:, None] + self.pantograph_velocity_m_per_s[:, None] * time[None, :],
            contact_force_n=self._records[0][:, :k].copy(),
            head_displacement_m=self._records[2][:, :k].copy(),
            support_uplift_m=self._records[1][:, :k].copy(),
            support_x_m=np.tile(self.catenary.support_x_m, self._n_support_records // len(self.catenary.support_x_m)),
            evaluation_range_m=self.catenary.config.evaluation_range_m,
            dt_s=self.dt_s,
            speed_kmh=self.speed_kmh,
            catenary=self.catenary.config.name,
            pantograph=self.pantograph.config.name,
            diagnostics=self.diagnostics,
            pantograph_track=None if self.neighbour is None else self.pantograph_track.copy(),
            support_track=None if self.neighbour is None else np.repeat([0, 1], len(self.catenary.support_x_m)),
        )


class RealtimeStepper:
    """One control period of a :class:`Simulator` at a time, for hardware-in-the-loop rigs.

    Everything a call touches is allocated here: the actuator commands, the outputs, the kernel's
    scratch (:func:`pantogym.kernels.common.step_scratch`); and the simulator's arrays travel in a
    numba typed list, so a call neither allocates nor unboxes them. The kernel is compiled (or
    loaded from numba's cache) here too, by a call of no steps. So :meth:`step` does nothing but
    the physics: no compile, no allocation that could wake the garbage collector.

    Per step, at most ``max_slack_iterations`` rounds find the slack droppers (the simulator's own
    bound is 200); a step that reaches it goes on with its last trial set and counts in
    ``simulator.diagnostics["unconverged_steps"]``. The simulator must keep no history
    (``record=False``): the stepper does not write one, and :meth:`Simulator.result` would miss
    its steps.

    Usage: write the commands into :attr:`actuator_force_n` (``(n_steps, n_pantographs)`` in N,
    one row per physics step), call :meth:`step`, read :attr:`contact_force_n`.

    Attributes:
        n_steps: physics steps per call (``control_period_s / dt_s``).
        actuator_force_n: (n_steps, n_pantographs) commands of the next call, N (the own train's;
            a neighbouring train is passive).
        contact_force_n: (n_simulated_pantographs,) contact force after the last call, N: the
            simulator's own array, updated in place.
        step_forces_n: (n_simulated_pantographs, n_steps) contact force at each physics step of
            the last call, N.
    """

    def __init__(self, simulator: Simulator, control_period_s: float = 0.005, *, max_slack_iterations: int = REALTIME_SLACK_ITERATIONS):
        period = positive_number("control_period_s", control_period_s)
        n_steps = round(period / simulator.dt_s)
        if n_steps < 1 or abs(n_steps * simulator.dt_s - period) > 1e-9 * period:
            raise ValueError(f"control_period_s must be a whole multiple of the {simulator.dt_s} s physics step, got {control_period_s!r}")
        if isinstance(max_slack_iterations, bool) or not isinstance(max_slack_iterations, (int, np.integer)) or max_slack_iterations < 1:
            raise ValueError(f"max_slack_iterations must be an integer >= 1, got {max_slack_iterations!r}")
        if simulator.record:
            raise ValueError("the real-time step keeps no history: make the simulator with record=False")
        self.simulator = simulator
        self.n_steps = int(n_steps)
        n_p = simulator.n_simulated_pantographs
        forces = np.zeros((self.n_steps, n_p))  # the kernel's: every simulated pantograph
        self.actuator_force_n = forces[:, : simulator.n_pantographs]
        self.contact_force_n = simulator._force
        self.step_forces_n = np.zeros((n_p, self.n_steps))
        out = (self.step_forces_n, np.zeros((simulator._n_support_records, self.n_steps)), np.zeros((n_p, self.n_steps)))
        taut, droppers, geometry, supports, pantographs, loads, scalars, model = simulator._kernel_params
        scalars = scalars.copy()  # the simulator's own bound stays
        scalars[6] = int(max_slack_iterations)
        scalars.flags.writeable = False
        params = (taut, droppers, geometry, supports, pantographs, loads, scalars, model)
        self._state = simulator._kernel_state
        steps_total = np.array([simulator.n_steps_total], dtype=np.int64)
        listed = (forces, self._state, params, simulator._kernel_work, out, simulator._diagnostics, steps_total)
        self._copies = new_copy_list(listed)
        self._check(advance_realtime(0, self._copies))  # compiles (or loads) it; moves nothing

    def step(self) -> np.ndarray:
        """Advance one control period with :attr:`actuator_force_n`; returns :attr:`contact_force_n` (N,
        the same array at every call). SimulationError if the pass would leave the section (nothing
        is done then; ``simulator.reset()`` starts it again) or the state is lost."""
        if self.simulator._kernel_state is not self._state:
            raise SimulationError("the simulator was redrawn or rebuilt: make a new real-time stepper for it")
        status = advance_realtime(self.n_steps, self._copies)
        if status:
            self._check(status)
        return self.contact_force_n

    def _check(self, status: int) -> None:
        if status == STATUS_OK:
            return
        sim = self.simulator
        if status == STATUS_PAST_END:
            raise SimulationError(f"cannot advance {self.n_steps} steps: only {sim.steps_left} are left before the section's end")
        what = "a non-finite state" if status == STATUS_NOT_FINITE else "a system that is not positive definite"
        raise SimulationError(f"the simulation reached {what} at t = {sim.time_s:.4f} s (step {sim.step_index})")


def simulate(
    catenary: str | os.PathLike[str] | CatenaryConfig,
    pantograph: str | os.PathLike[str] | PantographConfig,
    speed_kmh: float,
    *,
    n_pantographs: int = 1,
    spacing_m: float = 200.0,
    start_m: float = 0.0,
    dt_s: float | None = None,
    model: str = "modal",
    cutoff_hz: float | tuple[float, float] | None = None,
    actuator_force_n: float | np.ndarray | None = None,
    allow_supercritical: bool = False,
    height_irregularity: Callable[[np.ndarray], np.ndarray] | None = None,
    disturbances: str | os.PathLike[str] | DisturbanceConfig | DrawnDisturbances | None = None,
    rng: np.random.Generator | int | None = None,
    progress: bool | None = None,
    neighbour: str | os.PathLike[str] | NeighbourConfig | None = None,
    contact: str = "penalty",
    numerical_damping: float | None = None,
) -> SimulationResult:
    """Run the simulator over the whole section and return the records.

    ``catenary`` and ``pantograph`` are config names (``"en50318-2002"``), paths to TOML files, or
    loaded configs. ``actuator_force_n`` is a constant force per pantograph (N, default none).
    See :class:`Simulator` for the other arguments and :class:`SimulationResult` for the output.
    """
    sim = Simulator(
        catenary,
        pantograph,
        speed_kmh,
        n_pantographs=n_pantographs,
        spacing_m=spacing_m,
        start_m=start_m,
        dt_s=dt_s,
        model=model,
        cutoff_hz=cutoff_hz,
        allow_supercritical=allow_supercritical,
        height_irregularity=height_irregularity,
        disturbances=disturbances,
        rng=rng,
        neighbour=neighbour,
        contact=contact,
        numerical_damping=numerical_damping,
    )
    return sim.run(actuator_force_n, progress=progress)
