"""Mixed-sensitivity H-infinity loop shaping on the design model's channel from the actuator command to the contact force.

The loop: v = F_ref - F_measured (N), u = K(s) v (N, the actuator command), G(s) the design model's
command-to-force transfer function. The synthesis (python-control ``hinfsyn`` on the augmented plant
of ``augw``, not ``mixsyn``: on this machine ``mixsyn`` did not return on a small test problem) finds
K minimising gamma = || [W1 S; W2 K S; W3 T] ||_inf, S = 1 / (1 + G K), T = G K S:

- W1 on S, performance: (s / M + w_b) / (s + w_b / g), gain g below the crossover w_b, 1 / M above
  it (M the allowed peak of |S|), times a lightly damped peak of gain P at the span frequency (the
  span-periodic wire motion: without it no crossover of 1-3 Hz got |S| below 1 there).
- W2 on K S, effort: (F_dev / F_limit) (s / w_u + 1) / (s / (R w_u) + 1); a contact-force deviation
  of F_dev (N RMS) must not ask more than the force limit below w_u, R times less above it (K rolls
  off against the 2 N sensor noise).
- W3 on T, roll-off: (s / w_t + 1 / M_T) / (E s / w_t + 1), small below w_t (the bandwidth), rising
  above it (the catenary's wire modes are not in the design model: multiplicative uncertainty).

Forces are in newtons on both sides of G (N/N), so they need no further scaling; the plant's states
(m, m/s, N) are brought to a balanced realisation before the synthesis so the Riccati equations are
well conditioned. hinfsyn's modes far above the Nyquist frequency are residualised, then the controller is
reduced by balanced residualisation where its Hankel singular values allow, and discretised with
Tustin (prewarped at its most lightly damped resonance) at the control period.

No integrator: W1's low-frequency gain is finite (the pole at w_b / g), so K(0) is finite and its
state, driven only by the measured force, stays bounded while the command is clipped (no windup by
design). The deviation is taken from the passive operating point's mean force where one is given
(a controller with a large static gain would otherwise lift the mean force to F_ref and with it the
maximum); from ``plant.force_reference_n`` otherwise.
"""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
import time
from dataclasses import dataclass, fields

import control
import numpy as np
import scipy.linalg

from .base import Controller, Measurements, PlantInfo
from .design import DesignModel
from .lqr import OperatingPoint

__all__ = [
    "HInfWeights", "HInfDesign", "HInfinityController", "hinf_candidates", "synthesise", "stack_peak", "weighting_functions",
    "SYNTHESIS_TIMEOUT_S",
]  # fmt: skip

SYNTHESIS_TIMEOUT_S = 120.0  # [A] hinfsyn takes seconds here; a call past this is taken as hung
EFFORT_ROLLOFF_RATIO = 10.0  # R: W2's high-frequency gain over its low-frequency one [A]
T_HIGH_FREQUENCY_FLOOR = 0.1  # E: |T| may not exceed E gamma far above w_t [A: 20 dB of roll-off]
SPAN_PEAK_DAMPING = 0.05  # the span peak's denominator damping ratio: about +-5 % of the span frequency wide [A]
FAST_MODE_FACTOR = 10.0  # K's modes beyond this many times the Nyquist frequency are residualised [A]
REDUCTION_TOLERANCE = 1e-4  # Hankel singular values below this share of the largest are residualised [A]


@dataclass(frozen=True)
class HInfWeights:
    """The mixed-sensitivity weights' parameters (see the module docstring for the weights)."""

    performance_gain: float = 3.0  # g: W1's low-frequency gain, |S| <= gamma / g there [A: more lifts |S| at 2-6 Hz]
    performance_crossover_hz: float = 0.5  # w_b / 2 pi: where W1 falls through 1 [A: the span peak does the work above it]
    peak_sensitivity: float = 2.0  # M: |S| <= M gamma above the crossover [A: the usual 6 dB]
    force_deviation_rms_n: float = 50.0  # F_dev: the force deviation the command must answer within the force limit [A: passive sigma]
    effort_rolloff_hz: float = 4.0  # w_u / 2 pi: where W2 starts to rise [A: K rolls off towards the 8.5 Hz effective bandwidth]
    roll_off_hz: float = 10.0  # w_t / 2 pi: where W3 passes through 1 [A: above the effective bandwidth]
    peak_complementary: float = 2.0  # M_T: |T| <= M_T gamma well below w_t [A]
    span_peak_gain: float = 10.0  # P: W1 times a resonance of this peak gain at the span frequency (1: none) [A]

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"HInfWeights.{f.name} must be a positive finite number, got {value!r}")
        # S -> 1 and T -> 1 where the loop gain is small or large: bounds below 1 make gamma > 1 whatever K
        for name in ("peak_sensitivity", "peak_complementary", "performance_gain"):
            if getattr(self, name) <= 1.0:
                raise ValueError(f"HInfWeights.{name} must exceed 1, got {getattr(self, name)!r}")
        if self.span_peak_gain < 1.0:
            raise ValueError(f"HInfWeights.span_peak_gain must be at least 1 (1: no peak), got {self.span_peak_gain!r}")

    def check_sampling(self, control_period_s: float) -> None:
        """ValueError naming the field if a corner frequency lies at or above the Nyquist frequency of ``control_period_s`` (s)."""
        nyquist_hz = 0.5 / control_period_s
        for name in ("performance_crossover_hz", "effort_rolloff_hz", "roll_off_hz"):
            if getattr(self, name) >= nyquist_hz:
                raise ValueError(f"HInfWeights.{name} = {getattr(self, name)} Hz lies at or above the Nyquist frequency {nyquist_hz:g} Hz")


def hinf_candidates() -> dict[str, HInfWeights]:
    """The weight sets ``comparison._pick`` chooses among on training seeds: W1's crossover and the height of its
    span-frequency peak [A: crossovers of 1-3 Hz without the peak lifted |S| above 1 at the span frequency
    and cut sigma by at most 4 %; peaks of 20 cost too much effort]."""
    grid = {}
    for crossover in (0.5, 1.0):
        for peak in (5.0, 10.0, 15.0):
            grid[f"wb{crossover:g}Hz-peak{peak:g}"] = HInfWeights(performance_crossover_hz=crossover, span_peak_gain=peak)
    return grid


def weighting_functions(
    weights: HInfWeights, force_limit_n: float, span_frequency_hz: float
) -> tuple[control.StateSpace, control.StateSpace, control.StateSpace]:
    """(W1, W2, W3) as continuous state-space systems (force limit in N, span frequency in Hz: speed over span length)."""
    s = control.tf("s")
    w_b = 2.0 * math.pi * weights.performance_crossover_hz
    w_u = 2.0 * math.pi * weights.effort_rolloff_hz
    w_t = 2.0 * math.pi * weights.roll_off_hz
    w1 = (s / weights.peak_sensitivity + w_b) / (s + w_b / weights.performance_gain)
    if weights.span_peak_gain > 1.0:
        # the span-periodic wire motion: a lightly damped peak of W1 at the span frequency (its fundamental holds
        # most of the passive force's 0-2 Hz variance), gain 1 away from it
        w_s = 2.0 * math.pi * span_frequency_hz
        zeta = SPAN_PEAK_DAMPING
        w1 = w1 * (s**2 + 2.0 * zeta * weights.span_peak_gain * w_s * s + w_s**2) / (s**2 + 2.0 * zeta * w_s * s + w_s**2)
    w2 = weights.force_deviation_rms_n / force_limit_n * (s / w_u + 1.0) / (s / (EFFORT_ROLLOFF_RATIO * w_u) + 1.0)
    w3 = (s / w_t + 1.0 / weights.peak_complementary) / (T_HIGH_FREQUENCY_FLOOR * s / w_t + 1.0)
    return control.ss(w1), control.ss(w2), control.ss(w3)


def command_to_force(model: DesignModel) -> control.StateSpace:
    """G: the design model's channel from the actuator command (N) to the contact force (N), balanced realisation."""
    sys = model.continuous
    g = control.ss(sys.A, sys.B[:, :1], sys.C[:1, :], sys.D[:1, :1])
    return control.balred(g, g.nstates, method="truncate")  # full order: only a change of state coordinates


# The worker: reads the augmented plant's (A, B, C, D) pickled on stdin, writes K's matrices and gamma
# pickled on stdout. A fresh interpreter importing only python-control (not this package: no numba, and
# no dependence on the caller's __main__ guard, which a spawned multiprocessing worker would need).
_WORKER = """
import pickle, sys
import control
import numpy as np
import scipy.linalg
a, b, c, d = pickle.load(sys.stdin.buffer)
k, _, gamma, _ = control.hinfsyn(control.ss(a, b, c, d), 1, 1)
pickle.dump(((np.asarray(k.A), np.asarray(k.B), np.asarray(k.C), np.asarray(k.D)), float(gamma)), sys.stdout.buffer)
"""


def _hinfsyn(matrices: tuple[np.ndarray, ...], timeout_s: float | None) -> tuple[tuple[np.ndarray, ...], float]:
    """hinfsyn on (A, B, C, D) of the augmented plant (one measurement, one control): in this process if
    ``timeout_s`` is None, otherwise in a worker process killed after ``timeout_s`` (s): a hung slycot
    call cannot be interrupted in-process (signal.alarm waits for the C routine to return)."""
    if timeout_s is None:
        k, _, gamma, _ = control.hinfsyn(control.ss(*matrices), 1, 1)
        return (np.asarray(k.A), np.asarray(k.B), np.asarray(k.C), np.asarray(k.D)), float(gamma)
    try:
        done = subprocess.run([sys.executable, "-c", _WORKER], input=pickle.dumps(matrices), capture_output=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        raise TimeoutError(f"hinfsyn did not return within {timeout_s:g} s") from exc
    if done.returncode != 0:
        raise RuntimeError(f"hinfsyn failed: {done.stderr.decode(errors='replace').strip().splitlines()[-1:]}")
    return pickle.loads(done.stdout)


def _check_standard_assumptions(p: control.StateSpace, n_z: int) -> None:
    """The standard H-infinity assumptions hinfsyn relies on: D12 full column rank, D21 full row rank."""
    d = np.asarray(p.D)
    d12, d21 = d[:n_z, -1:], d[n_z:, :-1]
    if np.linalg.matrix_rank(d12) < 1 or np.linalg.matrix_rank(d21) < 1:
        raise ValueError(f"augmented plant violates the standard assumptions: D12 = {d12.ravel()}, D21 = {d21.ravel()}")
    # no transmission zeros of the plant on the imaginary axis: the weights' poles and G's poles are
    # all in the open left half plane here (checked), so P12 and P21 have none there
    poles = p.poles()
    if np.any(np.abs(poles.real) < 1e-9 * max(1.0, np.abs(poles).max())):
        raise ValueError(f"augmented plant has poles on the imaginary axis: {poles[np.abs(poles.real) < 1e-9]}")


@dataclass(frozen=True, eq=False)
class HInfDesign:
    """A synthesised controller: full-order and reduced continuous K (N/N), the Tustin discretisation, figures."""

    weights: HInfWeights
    plant_tf: control.StateSpace  # G, the design channel
    full: control.StateSpace  # K as hinfsyn returned it
    continuous: control.StateSpace  # K after the reduction
    discrete: control.StateSpace  # Tustin at the control period
    gamma: float  # hinfsyn's achieved gamma (full order)
    gamma_reduced: float  # the weighted stack's peak with the reduced K (frequency sweep)
    synthesis_time_s: float
    hankel_singular_values: np.ndarray

    def margins(self) -> dict[str, float]:
        """Margins of L = G K (reduced K): the smallest gain margin (ratio, over every phase crossover: the one
        nearest 1 in log), the smallest phase margin (deg, over every gain crossover, the phase taken modulo 360:
        L crosses |L| = 1 several times, and python-control's own pick reports the unwrapped -240 deg of a crossing
        at 6.3 Hz as a -60 deg margin), their frequencies (Hz), and the stability margin min |1 + L|."""
        gm, pm, sm, w_g, w_p, _ = control.stability_margins(self.plant_tf * self.continuous, returnall=True)
        gm, pm, w_g, w_p = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (gm, pm, w_g, w_p))
        wrapped = np.abs((pm + 180.0) % 360.0 - 180.0)  # distance of the phase at crossover from -180 deg
        i_g = int(np.argmin(np.abs(np.log(gm)))) if gm.size else None
        i_p = int(np.argmin(wrapped)) if pm.size else None
        return {
            "gain_margin": float(gm[i_g]) if i_g is not None else math.inf,
            "phase_crossover_hz": float(w_g[i_g]) / (2 * math.pi) if i_g is not None else math.nan,
            "phase_margin_deg": float(wrapped[i_p]) if i_p is not None else math.inf,
            "gain_crossover_hz": float(w_p[i_p]) / (2 * math.pi) if i_p is not None else math.nan,
            "stability_margin": float(np.min(np.atleast_1d(sm))),
        }

    def closed_loop_poles(self, reduced: bool = True) -> np.ndarray:
        """Poles (rad/s) of the loop of G and K (reduced or full order) in negative feedback."""
        return control.feedback(self.plant_tf * (self.continuous if reduced else self.full), 1).poles()


def stack_peak(g: control.StateSpace, k: control.StateSpace, weights: HInfWeights, force_limit_n: float, span_frequency_hz: float,
               frequencies_rad_s: np.ndarray | None = None) -> float:  # fmt: skip
    """Peak over a frequency grid (rad/s) of the largest singular value of [W1 S; W2 K S; W3 T] (a column: its 2-norm)."""
    w = np.logspace(-3, 4, 4000) if frequencies_rad_s is None else frequencies_rad_s
    w1, w2, w3 = weighting_functions(weights, force_limit_n, span_frequency_hz)
    systems = {"g": g, "k": k, "w1": w1, "w2": w2, "w3": w3}
    resp = {name: control.frequency_response(sys, w).complex.ravel() for name, sys in systems.items()}
    sens = 1.0 / (1.0 + resp["g"] * resp["k"])
    stack = np.stack([resp["w1"] * sens, resp["w2"] * resp["k"] * sens, resp["w3"] * resp["g"] * resp["k"] * sens])
    return float(np.max(np.linalg.norm(stack, axis=0)))


_CACHE: dict[tuple, HInfDesign] = {}


def synthesise(
    model: DesignModel, weights: HInfWeights, control_period_s: float, *, timeout_s: float | None = SYNTHESIS_TIMEOUT_S
) -> HInfDesign:
    """The H-infinity controller for ``weights`` on ``model`` at ``control_period_s`` (s); hinfsyn runs in a
    worker process killed after ``timeout_s`` (s; None: in this process, no time limit). TimeoutError past it,
    RuntimeError if the synthesis fails or the loop on the design model is unstable. Designs are cached."""
    weights.check_sampling(control_period_s)
    g = command_to_force(model)
    key = (weights, control_period_s, model.span_frequency_hz, model.force_limit_n, *(np.asarray(m).tobytes() for m in (g.A, g.B, g.C)))
    if key in _CACHE:
        return _CACHE[key]
    w1, w2, w3 = weighting_functions(weights, model.force_limit_n, model.span_frequency_hz)
    p = control.augw(g, w1, w2, w3)
    _check_standard_assumptions(p, 3)
    matrices = tuple(np.asarray(m) for m in (p.A, p.B, p.C, p.D))
    started = time.perf_counter()
    try:
        k_matrices, gamma = _hinfsyn(matrices, timeout_s)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError, RuntimeError) as exc:
        raise RuntimeError(f"hinfsyn failed for {weights}: {exc}") from exc
    elapsed = time.perf_counter() - started
    full = control.ss(*k_matrices)
    if np.any(control.feedback(g * full, 1).poles().real >= 0):
        raise RuntimeError(f"the synthesised loop on the design model is unstable for {weights}")
    reduced, hsv = _reduce(full, g, control_period_s)
    discrete = _tustin(reduced, control_period_s)
    peak = stack_peak(g, reduced, weights, model.force_limit_n, model.span_frequency_hz)
    design = HInfDesign(weights, g, full, reduced, discrete, gamma, peak, elapsed, hsv)
    _CACHE[key] = design
    return design


def _residualise_fast(k: control.StateSpace, limit_rad_s: float) -> control.StateSpace:
    """K with its modes faster than ``limit_rad_s`` (rad/s) residualised (their static response kept). hinfsyn leaves a
    pole near -1e8 rad/s here (a near-singular D12 direction): Tustin would put it at z = -0.99999, a 100 Hz mode
    that rings for 1e5 steps, and it leaves the Gramians singular (Hankel singular values NaN)."""
    a, b, c, d = (np.asarray(m, dtype=float) for m in (k.A, k.B, k.C, k.D))
    _, t, n_slow = scipy.linalg.schur(a, output="real", sort=lambda re, im: abs(complex(re, im)) < limit_rad_s)
    if n_slow == a.shape[0]:
        return k
    a_t, b_t, c_t = t.T @ a @ t, t.T @ b, c @ t  # slow states first (t orthogonal: the Schur vectors)
    s_, f_ = slice(0, n_slow), slice(n_slow, None)
    a_ff_inv = np.linalg.inv(a_t[f_, f_])
    a_r = a_t[s_, s_] - a_t[s_, f_] @ a_ff_inv @ a_t[f_, s_]
    b_r = b_t[s_] - a_t[s_, f_] @ a_ff_inv @ b_t[f_]
    c_r = c_t[:, s_] - c_t[:, f_] @ a_ff_inv @ a_t[f_, s_]
    d_r = d - c_t[:, f_] @ a_ff_inv @ b_t[f_]
    return control.ss(a_r, b_r, c_r, d_r)


def _reduce(k: control.StateSpace, g: control.StateSpace, control_period_s: float) -> tuple[control.StateSpace, np.ndarray]:
    """K with the modes far above the Nyquist frequency residualised, then the states of negligible Hankel singular value
    residualised (static gain kept), if K is stable and the reduced loop stays stable. Also the Hankel singular values."""
    fast = _residualise_fast(k, FAST_MODE_FACTOR * math.pi / control_period_s)
    if np.any(control.feedback(g * fast, 1).poles().real >= 0):
        fast = k
    if np.any(fast.poles().real >= 0):
        return fast, np.array([])
    hsv = np.asarray(control.hsvd(fast))
    if not np.all(np.isfinite(hsv)):  # slycot's balancing failed (a badly conditioned K): keep it whole
        return fast, hsv
    order = int(np.sum(hsv > REDUCTION_TOLERANCE * hsv.max()))
    if order >= fast.nstates:
        return fast, hsv
    reduced = control.balred(fast, order, method="matchdc")
    if np.any(control.feedback(g * reduced, 1).poles().real >= 0):
        return fast, hsv
    return reduced, hsv


def _tustin(k: control.StateSpace, control_period_s: float) -> control.StateSpace:
    """Tustin, prewarped at K's most lightly damped resonance below the Nyquist frequency (K nearly cancels the design
    model's 6.3 Hz mode with a pole pair of damping ratio ~0.02: unwarped, Tustin's 0.4 % frequency shift there would
    move |K| by 20 % at the peak); plain Tustin if K has no such resonance."""
    poles = k.poles()
    resonant = poles[(poles.imag > 0) & (np.abs(poles) < math.pi / control_period_s)]
    if not resonant.size:
        return control.c2d(k, control_period_s, method="tustin")
    lightest = resonant[np.argmin(-resonant.real / np.abs(resonant))]
    return control.c2d(k, control_period_s, method="tustin", prewarp_frequency=float(np.abs(lightest)))


class HInfinityController(Controller):
    """u = K(z) (F_0 - F_measured), K the Tustin discretisation of the mixed-sensitivity H-infinity controller, run as a
    state-space difference equation per step; F_0 the operating point's mean force (N), a given force (N), or
    ``plant.force_reference_n`` (None). The command is clipped to the force limit by :class:`Controller`."""

    name = "hinf"

    def __init__(self, plant: PlantInfo, model: DesignModel, operating_point_or_reference: OperatingPoint | float | None = None,
                 weights: HInfWeights | None = None, *, timeout_s: float | None = SYNTHESIS_TIMEOUT_S) -> None:  # fmt: skip
        super().__init__(plant)
        if not math.isclose(model.control_period_s, plant.control_period_s):
            raise ValueError(f"the design model's period {model.control_period_s} s differs from the env's {plant.control_period_s} s")
        self.weights = weights if weights is not None else HInfWeights()
        self.design = synthesise(model, self.weights, plant.control_period_s, timeout_s=timeout_s)
        ref = operating_point_or_reference
        if ref is None:
            self.reference_n = np.full(plant.n_controlled, plant.force_reference_n)
        elif isinstance(ref, OperatingPoint):
            self.reference_n = np.asarray(ref.contact_force_n, dtype=float).copy()
        else:
            self.reference_n = np.full(plant.n_controlled, float(ref))
        k = self.design.discrete
        self._a, self._b, self._c, self._d = (np.asarray(m, dtype=float) for m in (k.A, k.B, k.C, k.D))
        self.reset()

    @property
    def order(self) -> int:
        return int(self._a.shape[0])

    def reset(self) -> None:
        self.state = np.zeros((self.plant.n_controlled, self.order))

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        error = self.reference_n - Measurements.decode(obs, self.plant).contact_force_n
        command = self.state @ self._c[0] + self._d[0, 0] * error
        self.state = self.state @ self._a.T + error[:, None] * self._b[:, 0]
        return command
