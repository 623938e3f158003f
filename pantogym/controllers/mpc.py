"""Linear MPC on the LQG design: the same Kalman filter and cost, with the actuator's limits as constraints.

Formulation. The prediction model is the LQG's augmented discrete model (``LQGController``: the
design model's pantograph masses and actuator force, the span harmonics of the wire's height as
lightly damped oscillators; zero-order hold at the control period T), started from the LQG's
Kalman estimate x0 (the one-step prediction the LQG's own command uses). Over ``horizon_steps`` = N
future commands u_0 .. u_{N-1} it minimises

    sum_{j<N} (x_j' Q x_j + u_j' R u_j) + x_N' P x_N,

Q and R the LQG's own (``_weights`` on the augmented model's contact-force output, Bryson's rule
at ``force_share``), P the solution of that LQR problem's discrete Riccati equation. P is the
infinite-horizon cost to go of the unconstrained LQR, so where no constraint is active the plan
is the LQR loop's and its first move the LQG's command -K x0 (dynamic programming; see below for
how exactly): the MPC differs from the LQG only where the LQG would ask for what the actuator
cannot do. Constraints, on every move:

* the command within +/- ``force_limit_n``;
* the rate limit as the simulator applies it (``pantogym.kernels.signals.actuator_response``):
  each physics step dt the force moves by (u - f)(1 - exp(-dt / tau)), clipped to
  +/- rate_limit dt. Over a control period the gap |u - f| only shrinks, so the clip never acts
  in period j exactly when |u_j - f_j| <= rate_limit dt / (1 - exp(-dt / tau)) (about
  rate_limit (tau + dt / 2): 102.5 N for the default actuator on the modal model's 1 ms step),
  f_j the actuator force at the start of the period: a linear inequality on u_j minus the
  predicted actuator-force state f_j (for the first move, minus the measured force f_0, which the
  observation reports without noise). Inside it the plant's actuator is exactly the model's lag
  (the period's ZOH factor exp(-T / tau) is the product of the physics steps'), so the prediction
  holds; the LQG's estimator, fed its own clipped command, mis-predicts the force whenever the
  rate limit clips (at force shares 0.05 and 0.1 the LQG asks for more than the force limit on
  88-95 % of the steps of the default env's seed 0, and the rate limit clips on about 40 %).

Solution. The QP is condensed on the commands, in units of the force limit (R is then the
identity and the Hessian of order one). The Hessian, the constraint matrix and the unconstrained
optimum's linear map are built once; OSQP is set up once per controlled pantograph and episode
(anew at ``reset``: OSQP adapts its step size as it solves, and an episode must not depend on the
ones before it). Each step first takes the unconstrained optimum (a matrix-vector product): if it
satisfies every constraint it is the QP's unique optimum, exactly, and OSQP is not called (OSQP's
ADMM answer would agree only to its tolerance, and its polishing has no active set to polish).
Otherwise OSQP solves the QP, with the linear cost and the bounds updated and warm started from the
previous plan and multipliers shifted by a step, polishing on (the reduced KKT system on the
active set OSQP finds: exact where that set is right). If OSQP does not report "solved", the
command is the LQG's, clipped to the force limit, and ``fallbacks`` counts it.

P is the LQG's own Riccati solution (python-control ``dlqr`` with scipy's solver, as the LQG's
gain): the unconstrained plan equals the LQR loop, and its first move the LQG's command, to
round-off. (python-control's slycot solver, which it takes when slycot is installed, left a
relative residual of about 1e-8 on this ill-conditioned problem and a gain 1e-7 off scipy's.)

Preview (``preview`` = the env's ``preview_m`` distances; off by default). The observation holds
the static contact-wire height at those distances ahead. In the design model the wire's height w
enters through its wire-height input: the contact force is k_eq (z_head - w), w the static height
of the unloaded wire [A: the design model's massless-spring wire; the wire's dynamic response to a
height defect is not modelled; the roof's motion, under the observed relative displacements, is
not known]. The LQG already models the span-periodic part of w by its oscillators (harmonics
1 .. ``harmonics``) and its mean by the operating point; a known w that repeated those would be
counted twice (the filter estimates the oscillators from the force the whole w causes). So the
known disturbance is the previewed height minus the design profile's mean and first
``harmonics`` span harmonics. The design profile is the ideal line's static contact-wire height
(``build_catenary_model(plant.catenary)``) over the span in the middle of the evaluation section
(as for the design model's spring), as a Fourier series in the span phase, which the observation
gives [A: the spans of the evaluation section are alike]. What remains, and the MPC takes as
known, is the line's own deviation (dropper errors, the height irregularity) and the design
profile's harmonics above ``harmonics`` (the wire's sag between the droppers): what the
oscillators do not model. The known w enters the prediction through the wire-height input (its
mean over each period for the states, its sample at each step for the contact force in the cost)
and, the same way, the Kalman filter's prediction and innovation, with the LQG's gains (so the
known part is no longer left to the oscillators). Distances become times by the speed (s = v t);
the previewed samples of past steps are kept, so the height at the contact point and between the
preview distances is interpolated linearly, and held beyond the farthest [A]. The cost to go
beyond the horizon ignores the preview (the terminal P is the LQR's) [A]. The preview's
elasticity is not used (the oscillators carry the span's stiffness variation).

Assumptions: [A] the actuator has no transport delay (the design model has none; ``delay_s`` > 0
is not modelled); [A] the plant's physics step is ``physics_step_s`` (default the modal model's,
the env's default; pass ``DEFAULT_DT_S["exact"]`` for ``model="exact"``): the rate bound depends on
it by dt / 2 tau, about 1 %; [A] the first move's rate bound uses the measured actuator force, the
later ones the predicted; [A] the constraints are hard (the estimate's actuator force, like the
plant's, stays within the limits, so the QP is feasible; an infeasible one falls back).

Horizon: default ``DEFAULT_HORIZON_STEPS`` = 20 steps (100 ms at the default 5 ms control period):
five actuator time constants, so a move's whole effect on the force state (and with it on the
rate bounds of the moves after it) lies inside the horizon, and 8.9 m of preview at 320 km/h; the
terminal cost carries the rest. On the default env (benchmark-2015, 320 km/h, training seeds 0-2,
force share 0.1) 10, 20 and 40 steps gave a mean sigma of 42.9, 43.5 and 42.6 N, within the
seeds' scatter, while an OSQP solve took (median / p90 / max over an episode, the least of three
runs per step) 57 / 77 / 140 us, 100 / 171 / 688 us and 337 / 582 / 1907 us: 40 steps come within
a factor of three of the 5 ms period at their worst, 20 steps keep a margin of seven.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import control
import numpy as np
import osqp  # the benchmark extra (pantogym.package_data.OPTIONAL_MODULES names it when missing)
import scipy.linalg
import scipy.sparse as sp

from ..arguments import non_negative_number, positive_number
from ..catenary.model import build_catenary_model
from ..envs.batch import OBSERVATION_PER_PANTOGRAPH
from ..kernels.control import N_MEASURED
from ..simulator import DEFAULT_DT_S
from .base import Measurements, PlantInfo
from .design import DesignModel
from .lqr import FORCE_DEVIATION_SHARE, RICCATI_METHOD, LQGController, OperatingPoint, _disturbance_augmented, _weights

__all__ = ["MPCController", "DEFAULT_HORIZON_STEPS", "DEFAULT_PREVIEW_M", "OSQP_SETTINGS"]

DEFAULT_HORIZON_STEPS = 20
# the distances the env previews for "mpc+preview" [A: every 0.5 m over the horizon's 8.9 m at 320 km/h
# and a little beyond, finer than the 1-50 m irregularity it is meant to see]
DEFAULT_PREVIEW_M = tuple(0.5 * k for k in range(21))
# [A] tight tolerances and polishing: the polished solution is exact on the identified active set
OSQP_SETTINGS = {"eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": True, "polish_refine_iter": 5, "warm_starting": True,
                 "max_iter": 4000, "verbose": False}  # fmt: skip
FEASIBILITY_TOLERANCE = 1e-12  # in units of the force limit: the unconstrained optimum is feasible
PROFILE_STEP_M = 0.25  # grid of the design profile's Fourier series [A: droppers lie >= 4 m apart]
# the observation's scale of a previewed height: the head displacement's (pantogym.kernels.control.observe)
_PREVIEW_SCALE_M = OBSERVATION_PER_PANTOGRAPH[0][2]


def _riccati(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The discrete Riccati equation's solution P and its gain K = (R + B'PB)^-1 B'PA, solved as the LQG's
    (``dlqr`` with ``RICCATI_METHOD``). P spans ten orders of magnitude here (lightly damped,
    uncontrollable oscillators beside a 1e-6 state weight): it is symmetrised before use."""
    gain, p, _ = control.dlqr(a, b, q, r, method=RICCATI_METHOD)
    return 0.5 * (np.asarray(p) + np.asarray(p).T), np.asarray(gain)


def _check_options(
    plant: PlantInfo, horizon_steps: int, preview: Sequence[float], physics_step_s: float, force_share: float
) -> tuple[int, tuple[float, ...], float, float]:
    """The options as (horizon_steps, preview, physics_step_s, force_share); a ValueError naming the option if one is refused."""
    if isinstance(horizon_steps, bool) or not isinstance(horizon_steps, (int, np.integer)) or horizon_steps < 1:
        raise ValueError(f"horizon_steps must be a whole number of control steps >= 1, got {horizon_steps!r}")
    force_share = positive_number("force_share", force_share)
    physics_step_s = positive_number("physics_step_s", physics_step_s)
    substeps = plant.control_period_s / physics_step_s
    if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
        raise ValueError(f"physics_step_s must divide the control period {plant.control_period_s} s, got {physics_step_s}")
    if isinstance(preview, (str, bytes)) or not isinstance(preview, Sequence):
        raise ValueError(f"preview must be the env's preview_m distances (a sequence of m, empty: no preview), got {preview!r}")
    distances = tuple(non_negative_number(f"preview[{i}]", d) for i, d in enumerate(preview))
    env_preview = getattr(plant, "preview_m", None)  # a PlantInfo that knows the env's distances
    if distances and env_preview is not None and tuple(float(d) for d in env_preview) != distances:
        raise ValueError(f"preview {distances} is not the env's preview_m {tuple(env_preview)} (make the env with preview_m=preview)")
    n_preview = len(env_preview) if env_preview is not None else (plant.block_size - N_MEASURED) // 2
    if distances and len(distances) != n_preview:
        raise ValueError(f"preview has {len(distances)} distances but the env previews {n_preview} (make it with preview_m=preview)")
    return int(horizon_steps), distances, physics_step_s, force_share


def _block_offsets(plant: PlantInfo) -> tuple[int, ...]:
    """Where each controlled pantograph's block starts in the observation."""
    offsets = getattr(plant, "block_offsets", None)  # blocks of different sizes (the train bus)
    return tuple(offsets) if offsets is not None else tuple(c * plant.block_size for c in range(plant.n_controlled))


class MPCController(LQGController):
    """Constrained linear MPC on the LQG's Kalman estimate (see the module docstring).

    ``horizon_steps``: commands planned ahead; ``preview``: the env's ``preview_m`` (the env must
    be made with it; ``env_kwargs`` then holds it), empty for none; ``physics_step_s``: the
    simulator's time step, for the rate bound. After each step ``solve_times_s`` holds the wall
    time of each OSQP update and solve of the episode, ``fallbacks`` the solves that did not
    succeed (both reset with ``reset()``).
    """

    name = "mpc"
    # Take the unconstrained optimum where it is feasible: it is then the QP's unique optimum, and
    # exact, where OSQP's ADMM solution is only within its tolerance (polishing has no active set
    # to polish). False: OSQP solves every step (for timing it).
    exact_unconstrained = True

    def __init__(
        self, plant: PlantInfo, model: DesignModel, operating_point: OperatingPoint, harmonics: int,
        force_share: float = FORCE_DEVIATION_SHARE, horizon_steps: int = DEFAULT_HORIZON_STEPS, preview: Sequence[float] = (),
        physics_step_s: float = DEFAULT_DT_S["modal"],
    ) -> None:  # fmt: skip
        self.horizon_steps, self.preview_m, physics_step_s, force_share = _check_options(
            plant, horizon_steps, preview, physics_step_s, force_share
        )
        self.env_kwargs = {"preview_m": self.preview_m} if self.preview_m else {}
        super().__init__(plant, model, operating_point, harmonics, force_share)  # the LQG's filter and gain; calls reset()
        n, n_h = self.a.shape[0], self.horizon_steps
        limit = plant.force_limit_n
        # the LQG's weights, with the wire height's feedthrough to the contact force appended (the
        # cross term a known wire height adds to the stage cost)
        c_force = self.c[0]
        d_force = float(np.asarray(model.continuous.D)[0, 1])
        q_ext, r = _weights(plant, np.append(c_force, d_force), force_share)
        q, q_cross = q_ext[:n, :n], q_ext[:n, n]
        self.terminal_cost, self.lqr_gain = _riccati(self.a, self.b, q, r)
        # the wire height as a known input of the augmented model (zero-order hold, as the LQG's)
        a_c, _, _, c_c = _disturbance_augmented(model, harmonics)
        b_w = np.zeros((n, 1))
        b_w[: model.continuous.nstates, 0] = np.asarray(model.continuous.B)[:, 1]
        d_w = np.asarray(model.continuous.D)[:, 1]
        wire = control.c2d(control.ss(a_c, b_w, c_c, d_w[:, None]), plant.control_period_s, "zoh")
        self.b_wire, self.d_wire = np.asarray(wire.B)[:, 0], d_w
        # condensed prediction: x_{j+1} = A^{j+1} x0 + sum_i A^{j-i} (B u_i + B_w w_i), stacked j = 0 .. N-1
        powers = [np.eye(n)]
        for _ in range(n_h):
            powers.append(self.a @ powers[-1])
        phi = np.vstack(powers[1:])  # (N n, n)
        gam = np.zeros((n_h * n, n_h))
        gam_w = np.zeros((n_h * n, n_h))
        for j in range(n_h):
            for i in range(j + 1):
                gam[j * n : (j + 1) * n, i] = powers[j - i] @ self.b[:, 0]
                gam_w[j * n : (j + 1) * n, i] = powers[j - i] @ self.b_wire
        q_bar = np.kron(np.eye(n_h), q)
        q_bar[-n:, -n:] = self.terminal_cost
        # in v = u / limit: 1/2 v' H v + (F_x x0 + F_w w_mid + F_s w_sample)' v
        hessian = 2.0 * limit**2 * (gam.T @ q_bar @ gam + r[0, 0] * np.eye(n_h))
        self._hessian = 0.5 * (hessian + hessian.T)
        self._f_x = 2.0 * limit * gam.T @ q_bar @ phi
        self._f_w = 2.0 * limit * gam.T @ q_bar @ gam_w
        self._f_s = np.zeros((n_h, max(n_h - 1, 0)))  # the cost's cross term at the samples w(t_j), j = 1 .. N-1
        for j in range(1, n_h):
            self._f_s[:, j - 1] = 2.0 * limit * gam[(j - 1) * n : j * n].T @ q_cross
        # rate rows: v_j - f_j / limit within +/- bound / limit, f_j = e_f' x_j (f_0 measured)
        self._phi, self._gam, self._gam_w = phi, gam, gam_w
        force = model.continuous.nstates - 1  # the actuator force is the design model's last state
        self._force_state = force
        rate = np.eye(n_h)
        self._rate_x = np.zeros((n_h, n))
        self._rate_w = np.zeros((n_h, n_h))
        self._rate_x[0, force] = 1.0
        for j in range(1, n_h):
            rows = slice((j - 1) * n, j * n)
            rate[j, :] -= gam[rows][force]  # f_j per N of command: per unit of v after dividing the row by the limit
            self._rate_x[j] = phi[rows][force]
            self._rate_w[j] = gam_w[rows][force]
        act = plant.actuator
        decay = math.exp(-physics_step_s / act.time_constant_s)
        self.rate_bound_n = act.rate_limit_n_per_s * physics_step_s / (1.0 - decay)
        self._constraint_rows = np.vstack([np.eye(n_h), rate])
        self._constraints = sp.csc_matrix(self._constraint_rows)
        # the unconstrained optimum, v = -H^-1 (F_x x0 + F_w w_mid + F_s w_sample)
        factor = scipy.linalg.cho_factor(self._hessian)
        self._free_x, self._free_w = -scipy.linalg.cho_solve(factor, self._f_x), -scipy.linalg.cho_solve(factor, self._f_w)
        self._free_s = -scipy.linalg.cho_solve(factor, self._f_s) if n_h > 1 else self._f_s
        self._hessian_upper = sp.triu(sp.csc_matrix(self._hessian), format="csc")
        self._speed_m_per_s = plant.speed_kmh / 3.6
        self._span_m = plant.span_length_m
        self._profile = self._modelled_profile(plant, model, harmonics) if self.preview_m else None
        self.reset()

    # -- the pieces -------------------------------------------------------------------------
    @staticmethod
    def _modelled_profile(plant: PlantInfo, model: DesignModel, harmonics: int) -> np.ndarray:
        """Complex Fourier coefficients (harmonics 0 .. ``harmonics``) of the ideal line's static
        contact-wire height over the span in the middle of the evaluation section, in the span
        phase: the part of the wire's height the LQG's oscillators and operating point model."""
        cat = build_catenary_model(plant.catenary)
        supports = np.array(plant.catenary.support_positions_m)
        start, end = plant.catenary.evaluation_range_m
        span = int(np.clip(np.searchsorted(supports, 0.5 * (start + end)) - 1, 0, len(supports) - 2))
        length = supports[span + 1] - supports[span]
        n_points = max(int(round(length / PROFILE_STEP_M)), 4 * harmonics + 4)
        x = supports[span] + length * np.arange(n_points) / n_points
        height = cat.contact_wire_height_m(x)
        phase = 2.0 * np.pi * (x - supports[span]) / length
        return np.array([np.mean(height * np.exp(-1j * k * phase)) for k in range(harmonics + 1)])

    def _modelled_height_m(self, phase_rad: np.ndarray) -> np.ndarray:
        k = np.arange(self._profile.shape[0])
        terms = self._profile[None, :] * np.exp(1j * np.outer(phase_rad, k))
        return terms[:, 0].real + 2.0 * terms[:, 1:].real.sum(axis=1)

    def _bounds(self, state: np.ndarray, actuator_force_n: float, wire_mid_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        limit = self.plant.force_limit_n
        predicted = self._rate_x @ state + self._rate_w @ wire_mid_m
        predicted[0] = actuator_force_n
        box = np.ones(self.horizon_steps)
        return (np.concatenate([-box, (predicted - self.rate_bound_n) / limit]),
                np.concatenate([box, (predicted + self.rate_bound_n) / limit]))  # fmt: skip

    def _wire(self, known_wire_m: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(mean over each period j = 0 .. N-1, sample at t_j, j = 1 .. N-1) of the known wire height."""
        if known_wire_m is None:
            return np.zeros(self.horizon_steps), np.zeros(max(self.horizon_steps - 1, 0))
        w = np.asarray(known_wire_m, dtype=float)
        if w.shape != (self.horizon_steps + 1,):
            raise ValueError(f"known_wire_m must hold the height at the horizon's {self.horizon_steps + 1} steps, got shape {w.shape}")
        return 0.5 * (w[:-1] + w[1:]), w[1:-1]

    # -- the public pieces ------------------------------------------------------------------
    def plan(
        self, state: np.ndarray, pantograph: int = 0, *, actuator_force_n: float | None = None, known_wire_m: np.ndarray | None = None
    ) -> np.ndarray:
        """The planned commands u_0 .. u_{N-1} (N) from the augmented state ``state`` (the LQG's
        estimate layout) for controlled pantograph ``pantograph`` (whose solver and warm start it
        uses); ``actuator_force_n``: the measured actuator force for the first move's rate bound
        (default the state's); ``known_wire_m``: the known wire height at t_0 .. t_N (m; N + 1
        values; default none). A failed solve returns the LQG's command, clipped, held over the horizon."""
        x0 = np.asarray(state, dtype=float)
        limit = self.plant.force_limit_n
        mid, samples = self._wire(known_wire_m)
        f0 = float(x0[self._force_state] if actuator_force_n is None else actuator_force_n)
        lower, upper = self._bounds(x0, f0, mid)
        n_h = self.horizon_steps
        if self.exact_unconstrained:
            free = self._free_x @ x0 + self._free_w @ mid + self._free_s @ samples
            rows = self._constraint_rows @ free
            if np.all(rows >= lower - FEASIBILITY_TOLERANCE) and np.all(rows <= upper + FEASIBILITY_TOLERANCE):
                self.last_status = "unconstrained"
                self._warm_x[pantograph] = np.append(free[1:], free[-1])
                self._warm_y[pantograph] = np.zeros(2 * n_h)  # no constraint active: the multipliers are zero
                return free * limit
        linear = self._f_x @ x0 + self._f_w @ mid + self._f_s @ samples
        solver = self._solvers[pantograph]
        started = time.perf_counter()
        solver.update(q=linear, l=lower, u=upper)
        solver.warm_start(x=self._warm_x[pantograph], y=self._warm_y[pantograph])
        result = solver.solve(raise_error=False)
        self.solve_times_s.append(time.perf_counter() - started)
        self.last_status, self.last_info = result.info.status, result.info
        if result.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
            self.fallbacks += 1
            command = float(np.clip(-(self.gain[0] @ x0), -limit, limit))
            self._warm_x[pantograph] = np.full(self.horizon_steps, command / limit)
            self._warm_y[pantograph] = np.zeros(2 * self.horizon_steps)
            return np.full(self.horizon_steps, command)
        v, y = np.asarray(result.x), np.asarray(result.y)
        self._warm_x[pantograph] = np.append(v[1:], v[-1])
        self._warm_y[pantograph] = np.concatenate([np.append(y[1:n_h], 0.0), np.append(y[n_h + 1 :], 0.0)])
        return v * limit

    def predict(self, state: np.ndarray, commands_n: np.ndarray, known_wire_m: np.ndarray | None = None) -> np.ndarray:
        """The model's states x_1 .. x_N (N, n) under ``commands_n`` (N,) from ``state`` (what the QP predicts)."""
        mid, _ = self._wire(known_wire_m)
        stacked = self._phi @ np.asarray(state, dtype=float) + self._gam @ np.asarray(commands_n, dtype=float) + self._gam_w @ mid
        return stacked.reshape(self.horizon_steps, self.a.shape[0])

    # -- the controller ---------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        n_c = self.plant.n_controlled
        self.fallbacks = 0
        self.solve_times_s: list[float] = []
        self.last_status = ""
        self.last_info = None  # OSQP's info of the last solve
        self._step = 0
        self._warm_x = [np.zeros(self.horizon_steps) for _ in range(n_c)]
        self._warm_y = [np.zeros(2 * self.horizon_steps) for _ in range(n_c)]
        self._samples: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros(0), np.zeros(0)) for _ in range(n_c)]
        if hasattr(self, "_hessian_upper"):  # (not yet when the LQG's constructor resets)
            self._setup_solvers()

    def _setup_solvers(self) -> None:
        """One OSQP solver per controlled pantograph, set up anew: OSQP adapts its step size and
        constraint weights as it solves, so an episode would otherwise depend on those before it."""
        n_h = self.horizon_steps
        lower, upper = self._bounds(np.zeros(self.a.shape[0]), 0.0, np.zeros(n_h))
        self._solvers = []
        for _ in range(self.plant.n_controlled):
            solver = osqp.OSQP()
            solver.setup(self._hessian_upper, np.zeros(n_h), self._constraints, lower, upper, **OSQP_SETTINGS)
            self._solvers.append(solver)

    def _known_wire(self, obs: np.ndarray, phase_rad: np.ndarray) -> np.ndarray:
        """(n_controlled, N + 1) the known part of the wire's height at the horizon's steps (see the module docstring)."""
        plant, step_m = self.plant, self._speed_m_per_s * self.plant.control_period_s
        here = self._step * step_m  # distance run since the reset
        ahead = np.arange(self.horizon_steps + 1) * step_m
        obs = np.asarray(obs, dtype=float)
        distances = np.array(self.preview_m)
        known = np.empty((plant.n_controlled, self.horizon_steps + 1))
        for c, o in enumerate(_block_offsets(plant)):
            heights = obs[o + N_MEASURED : o + N_MEASURED + 2 * len(distances) : 2] * _PREVIEW_SCALE_M
            s, h = self._samples[c]
            keep = s >= here - step_m  # the samples behind the contact point are no longer needed
            s, h = np.concatenate([s[keep], here + distances]), np.concatenate([h[keep], heights])
            order = np.argsort(s, kind="stable")
            s, h = s[order], h[order]
            self._samples[c] = (s, h)
            modelled = self._modelled_height_m(phase_rad[c] + 2.0 * np.pi * ahead / self._span_m)
            known[c] = np.interp(here + ahead, s, h) - modelled
        return known

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        m = Measurements.decode(obs, self.plant)
        measured = (m.contact_force_n, m.head_m, m.head_velocity_m_per_s, m.frame_m, m.frame_velocity_m_per_s, m.actuator_force_n)
        y = np.stack(measured, axis=1) - self._offsets
        known = self._known_wire(obs, m.span_phase_rad) if self.preview_m else None
        limit = self.plant.force_limit_n
        commands = np.empty(self.plant.n_controlled)
        for c in range(self.plant.n_controlled):
            wire = None if known is None else known[c]
            commands[c] = self.plan(self.estimate[c], c, actuator_force_n=float(m.actuator_force_n[c]), known_wire_m=wire)[0]
        applied = np.clip(commands, -limit, limit)
        # the LQG's filter (its gains), on the command applied and with the known wire height as an input
        predicted_y = self.estimate @ self.c.T
        drive = self.estimate @ self.a.T + applied[:, None] * self.b[:, 0]
        if known is not None:
            predicted_y = predicted_y + known[:, :1] * self.d_wire
            drive = drive + 0.5 * (known[:, :1] + known[:, 1:2]) * self.b_wire
        self.estimate = drive + (y - predicted_y) @ np.asarray(self.kalman).T
        self._step += 1
        return commands
