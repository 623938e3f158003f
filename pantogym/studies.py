"""Reproducible numerical studies: convergence, modal-exact agreement, speed, what the realistic
world does to the passive pantograph, what a train on a neighbouring track does to it, and the
penalty contact's convergence to the constraint contact.

``pantogym convergence``, ``pantogym agreement``, ``pantogym bench``, ``pantogym realism``,
``pantogym neighbour`` and ``pantogym contact`` print what these return.
"""

from __future__ import annotations

import dataclasses
import statistics as pystats
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from numba import njit

from .config import load_catenary, load_neighbour, load_pantograph
from .kernels.banded import band_ldl_solve, band_symmetric_matvec2
from .kernels.common import add_slack_forces, add_wire_loads, check_droppers, newmark_coefficients, refactor_for_slack
from .kernels.intrinsics import LANES, add, fma, load_lanes, load_run, mul, splat, store_lanes, store_run
from .kernels.modal import _modes_pass, modes_pass_lockstep
from .metrics import STATISTIC_KEYS, lowpass, section_mask
from .simulator import CONSTRAINT_NUMERICAL_DAMPING, DEFAULT_DT_S, Simulator, default_dt_s, simulate

__all__ = [
    "CONVERGENCE_CASES",
    "convergence_study",
    "agreement_study",
    "agreement_tolerance",
    "BenchRow",
    "bench_model",
    "bench_realtime",
    "bench_ppo_env_share",
    "bench_env",
    "bench_vector_env",
    "soak_vector_env",
    "REALISM_CASES",
    "REALISM_SEEDS",
    "realism_study",
    "realism_markdown",
    "NEIGHBOUR_CASES",
    "neighbour_study",
    "CONTACT_STIFFNESSES_N_PER_M",
    "contact_study",
]

# (catenary, pantograph, speed in km/h): the validation cases and the modern benchmark.
CONVERGENCE_CASES = (
    ("en50318-2002", "en50318-2002", 250.0),
    ("en50318-2002", "en50318-2002", 300.0),
    ("benchmark-2015", "benchmark-2015", 275.0),
    ("benchmark-2015", "benchmark-2015", 320.0),
)


def convergence_study(cases=CONVERGENCE_CASES, *, model: str = "exact", progress: bool | None = None) -> list[dict]:
    """Statistics at the defaults and with each numerical parameter refined.

    Exact model: half the element length, half the time step. Modal model: twice the modal basis
    (both cutoff frequencies doubled), half the time step. Returns one row per case and variant
    with the statistics and, for the refined variants, the change of sigma (in %) and of the
    support uplift (in mm) from the defaults.
    """
    rows = []
    for catenary, pantograph, speed in cases:
        config = load_catenary(catenary)
        dt = DEFAULT_DT_S[model]
        cutoff = config.mesh.modal_cutoff_hz
        if model == "exact":
            refined = dataclasses.replace(config, mesh=dataclasses.replace(config.mesh, element_length_m=config.mesh.element_length_m / 2))
            variants = (("default", config, dt, cutoff), ("elements / 2", refined, dt, cutoff), ("dt / 2", config, dt / 2, cutoff))
        else:
            doubled = tuple(2 * c for c in cutoff)
            variants = (("default", config, dt, cutoff), ("basis x 2", config, dt, doubled), ("dt / 2", config, dt / 2, cutoff))
        base = None
        for label, cat, step, cut in variants:
            stats = simulate(cat, pantograph, speed, dt_s=step, model=model, cutoff_hz=cut, progress=progress).statistics()[0]
            row = {
                "model": model,
                "catenary": catenary,
                "pantograph": pantograph,
                "speed_kmh": speed,
                "variant": label,
                "element_length_m": cat.mesh.element_length_m,
                "modal_cutoff_hz": list(cut) if model == "modal" else None,
                "dt_s": step,
                **{k: stats[k] for k in STATISTIC_KEYS},
            }
            if base is None:
                base = stats
            else:
                row["sigma_change_pct"] = 100.0 * (stats["sigma"] - base["sigma"]) / base["sigma"]
                row["uplift_change_mm"] = stats["uplift_support_mm"] - base["uplift_support_mm"]
            rows.append(row)
    return rows


def agreement_tolerance(quantity: str, exact_value: float) -> float:
    """Allowed |modal - exact| for one statistic: 2 % (1 N below 50 N) for forces, 1 mm for uplift, 0 for loss."""
    if quantity == "uplift_support_mm":
        return 1.0
    if quantity == "loss_pct":
        return 0.0
    return 1.0 if abs(exact_value) < 50.0 else 0.02 * abs(exact_value)


def agreement_study(cases=CONVERGENCE_CASES, *, progress: bool | None = None) -> list[dict]:
    """The modal model against the exact one, each at its defaults, on every case and statistic."""
    rows = []
    for catenary, pantograph, speed in cases:
        exact = simulate(catenary, pantograph, speed, model="exact", progress=progress).statistics()[0]
        modal = simulate(catenary, pantograph, speed, model="modal", progress=progress).statistics()[0]
        for key in STATISTIC_KEYS:
            tolerance = agreement_tolerance(key, exact[key])
            difference = modal[key] - exact[key]
            rows.append(
                {
                    "catenary": catenary,
                    "speed_kmh": speed,
                    "quantity": key,
                    "exact": exact[key],
                    "modal": modal[key],
                    "difference": difference,
                    "tolerance": tolerance,
                    "passed": abs(difference) <= tolerance + 1e-12,
                }
            )
    return rows


def _min_median_max(values: list[float]) -> dict[str, float]:
    """How a benchmark reports repeated measurements on a shared machine."""
    return {"min": min(values), "median": pystats.median(values), "max": max(values)}


def _timed_into(spent: dict[str, float], key: str, call: Callable) -> Callable:
    """``call``, adding its wall time in s to ``spent[key]`` (a benchmark's instrument on an env's methods)."""

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return call(*args, **kwargs)
        finally:
            spent[key] += time.perf_counter() - t0

    return timed


def _vector_run(env_id: str, kwargs: dict, num_envs: int, threads: bool) -> dict:
    """What a vector-env benchmark ran: the id, its keywords, the copies and the threads they used."""
    import numba

    threads_used = numba.get_num_threads() if threads and num_envs > 1 else 1
    return {"env_id": env_id, "kwargs": kwargs, "num_envs": num_envs, "threads": threads_used}


@dataclass(frozen=True)
class BenchRow:
    """Measured speed of one model on one case (wall times in s, over ``repeats`` runs)."""

    model: str
    catenary: str
    speed_kmh: float
    dt_s: float
    n_dofs: int
    physics_steps: int
    simulated_s: float
    first_call_s: float
    wall_s: list[float]

    @property
    def realtime_factors(self) -> list[float]:
        return [self.simulated_s / w for w in self.wall_s]

    @property
    def steps_per_s(self) -> list[float]:
        return [self.physics_steps / w for w in self.wall_s]

    def summary(self) -> dict:
        return {
            "model": self.model,
            "catenary": self.catenary,
            "speed_kmh": self.speed_kmh,
            "dt_s": self.dt_s,
            "n_dofs": self.n_dofs,
            "physics_steps": self.physics_steps,
            "simulated_s": self.simulated_s,
            "first_call_s": self.first_call_s,
            "wall_s": _min_median_max(self.wall_s),
            "realtime_factor": _min_median_max(self.realtime_factors),
            "steps_per_s": _min_median_max(self.steps_per_s),
        }


def bench_model(
    model: str,
    catenary: str = "en50318-2002",
    pantograph: str = "en50318-2002",
    speed_kmh: float = 300.0,
    *,
    dt_s: float | None = None,
    repeats: int = 5,
) -> BenchRow:
    """Time full passes of one model; the first call (numba load or compile) is timed apart.

    Each timed pass builds a fresh :class:`Simulator` (its catenary comes from the disk cache) and
    runs it with no history recorded, every dropper checked at every step: the cost a training
    loop would see.
    """
    dt_s = DEFAULT_DT_S[model] if dt_s is None else dt_s
    t0 = time.perf_counter()
    warm = Simulator(catenary, pantograph, speed_kmh, dt_s=dt_s, model=model, record=False)
    warm.step(0.0, 1)
    first_call = time.perf_counter() - t0
    walls = []
    steps = warm.n_steps_total
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim = Simulator(catenary, pantograph, speed_kmh, dt_s=dt_s, model=model, record=False)
        sim.step(0.0, sim.n_steps_total)
        walls.append(time.perf_counter() - t0)
    n_dofs = warm.catenary.n_dofs if warm.modal is None else warm.modal.n_dofs
    return BenchRow(
        model=model,
        catenary=catenary,
        speed_kmh=speed_kmh,
        dt_s=dt_s,
        n_dofs=n_dofs,
        physics_steps=steps,
        simulated_s=steps * dt_s,
        first_call_s=first_call,
        wall_s=walls,
    )


def bench_realtime(
    calls: int = 100_000,
    catenary: str = "benchmark-2015",
    pantograph: str = "benchmark-2015",
    speed_kmh: float = 320.0,
    *,
    control_period_s: float = 0.005,
    disturbances: str | None = "nominal",
    seed: int = 0,
) -> dict:
    """Latency of one control period, ``calls`` times, through :meth:`Simulator.step` and through
    the real-time step (:meth:`Simulator.realtime`), on the environments' default case (modal
    model, a line drawn with ``disturbances``). The command changes at every call (uniform within
    +/-150 N, drawn beforehand); at the end of a pass the simulator restarts (``reset``, not
    timed). One warm-up pass of each first. The garbage collector stays on.

    Returns per path the latency's p50, p99, p99.9 and maximum in ms, the calls over 0.2 and
    0.5 ms, and the slack solver's counters over the timed calls.
    """
    import numpy as np

    sim = Simulator(catenary, pantograph, speed_kmh, disturbances=disturbances, rng=seed, record=False)
    stepper = sim.realtime(control_period_s)
    n = stepper.n_steps
    commands = np.random.default_rng(seed).uniform(-150.0, 150.0, calls).tolist()
    latency_ns = np.zeros(calls)
    clock = time.perf_counter_ns

    def through_step(i: int) -> None:
        sim.step(commands[i], n)

    def through_realtime(i: int) -> None:
        stepper.actuator_force_n.fill(commands[i])
        stepper.step()

    result = {"case": f"{catenary} / {pantograph} at {speed_kmh:g} km/h, {disturbances or 'ideal'} line", "calls": calls,
              "control_period_s": control_period_s, "physics_steps_per_call": n}  # fmt: skip
    for name, call in (("simulator_step", through_step), ("realtime_step", through_realtime)):
        sim.reset()
        while sim.steps_left >= n:  # warm-up pass
            call(0)
        sim.reset()
        most, unconverged = 0, 0  # the solver's counters, summed over the passes (a reset clears them)

        def count() -> None:
            nonlocal most, unconverged
            d = sim.diagnostics
            most, unconverged = max(most, d["max_slack_iterations"]), unconverged + d["unconverged_steps"]

        for i in range(calls):
            if sim.steps_left < n:
                count()
                sim.reset()
            t0 = clock()
            call(i)
            latency_ns[i] = clock() - t0
        count()
        ms = latency_ns / 1e6
        result[name] = {
            **{f"p{q:g}_ms": float(np.percentile(ms, q)) for q in (50, 99, 99.9)},
            "max_ms": float(ms.max()),
            "calls_over_0.2_ms": int((ms > 0.2).sum()),
            "calls_over_0.5_ms": int((ms > 0.5).sum()),
            "max_slack_iterations": most,
            "unconverged_steps": unconverged,
        }
    return result


@njit
def _passes_one_by_one(
    passes, alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, mode_damping, mode_inverse_d, segment_start, segment_dof,
    mode_mass, u, q1, q2, y_b, base_b, r_q,
):  # fmt: skip
    """``passes`` advancing mode passes of each copy (row c of every array), one copy after another."""
    for _ in range(passes):
        for c in range(u.shape[0]):
            _modes_pass(
                True, u[c], q1[c], q2[c], alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, mode_damping, mode_inverse_d,
                segment_start, segment_dof, mode_mass, y_b[c], base_b[c], r_q[c],
            )  # fmt: skip


@njit
def _passes_lockstep(
    passes, alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, mode_damping, mode_inverse_d, segment_start, segment_dof,
    mode_mass, u_b, q1_b, q2_b, base_scratch, lock_u_b, lock_y_b, lock_base_b, u_q, q1_q, q2_q, r_q,
):  # fmt: skip
    """The same passes in lockstep, block by block of ``intrinsics.LANES`` copies (the lock arrays
    are (n_blocks, rows, LANES), each block's state together): per copy its boundary matvec and y_b
    (copy c's rows of u_b, q1_b, q2_b, as a copy's own step leaves them) gathered into its block's
    lane, the block's pass, and the boundary right-hand side handed back to each copy's own row."""
    n_copies, n_b = u_b.shape
    for _ in range(passes):
        for block in range(lock_u_b.shape[0]):
            for c in range(block * LANES, min(n_copies, (block + 1) * LANES)):
                lane = c - block * LANES
                band_symmetric_matvec2(mass_band, q1_b[c], damping_band, q2_b[c], base_scratch[c], True)
                for i in range(n_b):
                    lock_u_b[block, i, lane] = u_b[c, i]
                    lock_y_b[block, i, lane] = fma(alpha, q2_b[c, i], q1_b[c, i])
                    lock_base_b[block, i, lane] = base_scratch[c, i]
            modes_pass_lockstep(
                alpha, gamma, c1, c2, a2, a3, a4, a5, mode_damping, mode_inverse_d, segment_start, segment_dof, mode_mass, lock_u_b[block],
                lock_y_b[block], lock_base_b[block], u_q[block], q1_q[block], q2_q[block], r_q[block],
            )  # fmt: skip
            for c in range(block * LANES, min(n_copies, (block + 1) * LANES)):
                for i in range(n_b):
                    base_scratch[c, i] = lock_base_b[block, i, c - block * LANES]


# The lockstep pass's operations per mode and block of four copies, counted in kernels.modal for a
# beam's segment (four coupling coefficients) with average acceleration, the default case's:
# 14 multiply-adds, 7 multiplies and 4 additions or subtractions on lanes (and 3 negations, which
# LLVM folds into multiply-adds or a sign flip).
@njit
def _arithmetic_alone(iterations, out):
    """``iterations`` rounds of the lockstep pass's lane operations per mode (the counts above) as
    25 independent chains: the rate at which the core issues them, without a load, a store or a
    dependence between them. The chains settle (f -> 0.01) or decay slowly (m, k**iterations), so
    they stay normal numbers; they end in ``out`` (25, LANES), so that the loop is kept."""
    k, d = 0.9999999, 1e-9
    f0 = f1 = f2 = f3 = f4 = f5 = f6 = f7 = f8 = f9 = f10 = f11 = f12 = f13 = splat(1.0)
    m0 = m1 = m2 = m3 = m4 = m5 = m6 = s0 = s1 = s2 = s3 = splat(1.0)
    for _ in range(iterations):
        f0, f1, f2, f3, f4, f5, f6 = fma(f0, k, d), fma(f1, k, d), fma(f2, k, d), fma(f3, k, d), fma(f4, k, d), fma(f5, k, d), fma(f6, k, d)
        f7, f8, f9, f10 = fma(f7, k, d), fma(f8, k, d), fma(f9, k, d), fma(f10, k, d)
        f11, f12, f13 = fma(f11, k, d), fma(f12, k, d), fma(f13, k, d)
        m0, m1, m2, m3, m4, m5, m6 = mul(m0, k), mul(m1, k), mul(m2, k), mul(m3, k), mul(m4, k), mul(m5, k), mul(m6, k)
        s0, s1, s2, s3 = add(s0, d), add(s1, d), add(s2, d), add(s3, d)
    for i, v in enumerate((f0, f1, f2, f3, f4, f5, f6, f7, f8, f9, f10, f11, f12, f13, m0, m1, m2, m3, m4, m5, m6, s0, s1, s2, s3)):
        store_lanes(out, i, 0, v)


@njit
def _memory_alone(passes, mode_damping, mode_inverse_d, mode_mass, u_q, q1_q, q2_q, r_q):
    """The lockstep pass's memory traffic without its arithmetic, on the same block-major arrays
    (n_blocks, n_modes, LANES): per block and mode the six coefficient reads of a beam's mode and the
    same lane loads (r_q, q1_q, q2_q) and stores (q1_q, q2_q, u_q, r_q), one addition each."""
    for _ in range(passes):
        for block in range(u_q.shape[0]):
            for j in range(mode_inverse_d.shape[0]):
                c = mode_mass[0, j] + mode_mass[1, j] + mode_mass[2, j] + mode_mass[3, j] + mode_inverse_d[j] + mode_damping[j]
                r, q1, q2 = load_lanes(r_q[block], j, 0), load_lanes(q1_q[block], j, 0), load_lanes(q2_q[block], j, 0)
                store_lanes(q1_q[block], j, 0, add(q1, c))
                store_lanes(q2_q[block], j, 0, add(q2, c))
                store_lanes(u_q[block], j, 0, add(r, c))
                store_lanes(r_q[block], j, 0, add(r, c))


def bench_lockstep(
    n_copies: tuple[int, ...] = (1, 8, 16, 32, 48, 64, 128),
    catenary: str = "benchmark-2015",
    pantograph: str = "benchmark-2015",
    speed_kmh: float = 320.0,
    *,
    repeats: int = 7,
    passes: int = 20,
) -> list[dict]:
    """The advancing mode pass, the largest phase of a modal step, per copy on one core: N copies one
    after another (``kernels.modal._modes_pass`` on each copy's own arrays, as the vector env steps
    them today) against N copies in lockstep, the copy axis innermost
    (``kernels.modal.modes_pass_lockstep``), with the boundary matvec of each copy and the gathers
    into and out of the lockstep layout that an integration would make at every step.

    Every copy starts from the state of one simulator stepped 200 steps on the ideal line (each its
    own arrays; the lockstep's copies come in blocks of ``intrinsics.LANES``, each block's state
    together, the last block padded with copies of the same state, and the time is per real copy); each timed run restores
    it and makes ``passes`` passes in a compiled loop (the boundary DOFs held, so the state stays
    finite). Returns per N the microseconds per copy and pass
    (min/median/max over ``repeats`` runs, after one warm-up run) of both, and their ratio of medians.
    """
    import numpy as np

    sim = Simulator(catenary, pantograph, speed_kmh, record=False)
    sim.step(0.0, 200)
    state, params, work, _, _ = sim.kernel_arrays()
    model = params[-1][:7]
    mode_damping = model[2]
    n_q = mode_damping.shape[0]
    n_b = state[0].shape[0] - n_q
    a0, a1, a2, a3, a4, a5, c1, c2 = newmark_coefficients(sim.dt_s, sim.newmark_gamma)
    alpha = float(params[6][1])  # the Rayleigh alpha (scalars[1])
    coefficients = (alpha, a0 + a1 * alpha, c1, c2, a2, a3, a4, a5)
    beams = bool((model[5][:, 2] >= 0).all())  # the bounds' counts are a beam's segment's (every one here)
    out = []
    for n in n_copies:
        u, q1, q2 = (np.repeat(a[None, :], n, axis=0) for a in state[:3])
        r_q = np.repeat(work[0][3:4, :n_q], n, axis=0)
        one_by_one = (u, q1, q2, np.zeros((n, n_b)), np.zeros((n, n_b)), r_q)
        boundary = (u[:, :n_b].copy(), q1[:, :n_b].copy(), q2[:, :n_b].copy(), np.zeros((n, n_b)))
        n_blocks = -(-n // LANES)  # whole blocks of four lanes, the last padded with the same state
        lock = (
            *(np.zeros((n_blocks, n_b, LANES)) for _ in range(3)),
            *(np.ascontiguousarray(np.broadcast_to(a[None, n_b:, None], (n_blocks, n_q, LANES))) for a in state[:3]),
            np.ascontiguousarray(np.broadcast_to(work[0][3, None, :n_q, None], (n_blocks, n_q, LANES))),
        )  # fmt: skip
        starts = [a.copy() for a in (*one_by_one, *lock)]
        times_one, times_lock = [], []
        for _ in range(repeats + 1):
            for a, a_start in zip((*one_by_one, *lock), starts):
                a[...] = a_start
            t = time.perf_counter()
            _passes_one_by_one(passes, *coefficients, *model, *one_by_one)
            times_one.append((time.perf_counter() - t) / (passes * n) * 1e6)
            t = time.perf_counter()
            _passes_lockstep(passes, *coefficients, *model, *boundary, *lock)
            times_lock.append((time.perf_counter() - t) / (passes * n) * 1e6)
        if not all(np.isfinite(a).all() for a in (*one_by_one, *lock)):
            raise RuntimeError(f"bench_lockstep: the state left the finite range at N = {n}")
        one, batched = _min_median_max(times_one[1:]), _min_median_max(times_lock[1:])
        row = {"n_copies": n, "one_by_one_us": one, "lockstep_us": batched, "ratio": one["median"] / batched["median"]}
        if beams:
            row["memory_alone_us"], row["arithmetic_alone_us"] = _pass_bounds(passes, repeats, model, lock[3:])
        out.append(row)
    return out


def _pass_bounds(passes: int, repeats: int, model: tuple, lock_modes: tuple) -> tuple[dict, dict]:
    """Per copy and pass (us, min/median/max over ``repeats`` runs after a warm-up): the lockstep
    pass's memory traffic alone on its own arrays ``lock_modes`` (overwritten: the caller is done
    with them), and its lane operations alone."""
    import numpy as np

    _, _, mode_damping, mode_inverse_d, _, _, mode_mass = model
    n_blocks, n_q, _ = lock_modes[0].shape
    memory, arithmetic = [], []
    for _ in range(repeats + 1):
        t = time.perf_counter()
        _memory_alone(passes, mode_damping, mode_inverse_d, mode_mass, *lock_modes)
        memory.append((time.perf_counter() - t) / (passes * n_blocks * LANES) * 1e6)
        t = time.perf_counter()
        _arithmetic_alone(passes * n_blocks * n_q, np.zeros((25, LANES)))
        arithmetic.append((time.perf_counter() - t) / (passes * n_blocks * LANES) * 1e6)
    return _min_median_max(memory[1:]), _min_median_max(arithmetic[1:])


@njit
def _matvec_loop(calls, mass_band, damping_band, q1_b, q2_b, out):
    for _ in range(calls):
        band_symmetric_matvec2(mass_band, q1_b, damping_band, q2_b, out, True)


@njit
def _solve_loop(calls, factor, rhs, out):
    for _ in range(calls):
        band_ldl_solve(factor, rhs, out)


@njit
def _refactor_loop(calls, taut, factor, slack, dropper_c, dropper_m, dropper_k, stiffness_factor, pivots):
    for _ in range(calls):
        refactor_for_slack(taut, factor, slack, dropper_c, dropper_m, dropper_k, stiffness_factor, pivots)


@njit
def _droppers_loop(calls, rhs, solution, q2, dropper_c, dropper_m, dropper_k, dropper_t0, stiffness_factor, beta_r, trial, new_slack):
    """One slack round's dropper work: the slack forces into the right-hand side, and the check."""
    for _ in range(calls):
        add_slack_forces(rhs, trial, dropper_c, dropper_m, dropper_k, dropper_t0, beta_r, q2)
        check_droppers(solution, q2, dropper_c, dropper_m, dropper_k, dropper_t0, stiffness_factor, beta_r, trial, new_slack, 1)


@njit
def _wire_loads_loop(calls, rhs_b, rhs_q, n_b, dt, load_dt, series, rows, cols, values, zone_load):
    """The wire loads of ``calls`` successive steps (their time moves on, wrapping within the series)."""
    n_times = int((series.shape[0] - 2) * load_dt / dt)
    for k in range(calls):
        add_wire_loads(rhs_b, rhs_q, n_b, (k % n_times) * dt, load_dt, series, rows, cols, values, zone_load)


@njit
def _one_copy_memory_alone(passes, mode_damping, mode_inverse_d, mode_mass, n_b, u, q1, q2, r_q):
    """The one-copy pass's memory traffic without its arithmetic: per four modes the same
    coefficient runs (four coupling masses, 1/d, damping) and state loads (r_q, q1, q2) and stores
    (q1, q2, u, r_q), one addition each. (The sums and a segment's leftover modes aside.)"""
    n_q = mode_inverse_d.shape[0]
    for _ in range(passes):
        for j in range(0, n_q - LANES + 1, LANES):
            masses = add(add(load_run(mode_mass[0], j), load_run(mode_mass[1], j)), load_run(mode_mass[2], j))
            masses = add(masses, load_run(mode_mass[3], j))
            c = add(masses, add(load_run(mode_inverse_d, j), load_run(mode_damping, j)))
            i = n_b + j
            r, q1_j, q2_j = load_run(r_q, j), load_run(q1, i), load_run(q2, i)
            store_run(q1, i, add(q1_j, c))
            store_run(q2, i, add(q2_j, c))
            store_run(u, i, add(r, c))
            store_run(r_q, j, add(r, c))


def bench_phases(
    catenary: str = "benchmark-2015",
    pantograph: str = "benchmark-2015",
    speed_kmh: float = 320.0,
    *,
    disturbances: str | None = "nominal",
    repeats: int = 5,
    calls: int = 2_000,
) -> dict:
    """Where one modal physics step's time goes, on one core: the whole step (``Simulator.step``
    over 1 000 steps, from 200 steps in), and each phase alone in a compiled loop of ``calls``
    calls on a copy of that simulator's own arrays, with the calls per step the simulator made
    (its slack rounds and refactorisations over the timed steps). "The rest" is the step less the
    phases: the pantographs' prediction and update, the contact points and their responses, the
    cached columns, the contact solve and the records. Beside the mode pass, its two bounds (per
    pass): its memory traffic alone and its lane operations alone (the counts of
    :func:`_arithmetic_alone`, which hold for four modes of one copy as for one mode of four copies).

    Returns the case, the steps' counters and, per phase, us per call (min/median/max over
    ``repeats`` runs after a warm-up), calls per step and us per step (median times calls).
    """
    import numpy as np

    sim = Simulator(catenary, pantograph, speed_kmh, disturbances=disturbances, rng=0, record=False)
    if sim.modal is None:
        raise ValueError("bench_phases: the phases are the modal model's")
    n_steps, warm_up = 1_000, 200
    step_times = []
    for _ in range(repeats + 1):
        sim.reset()
        sim.step(0.0, warm_up)
        before = sim.diagnostics
        t = time.perf_counter()
        sim.step(0.0, n_steps)
        step_times.append((time.perf_counter() - t) / n_steps * 1e6)
        after = sim.diagnostics
    rounds = (after["slack_iterations"] - before["slack_iterations"]) / n_steps
    refactorisations = (after["refactorisations"] - before["refactorisations"]) / n_steps

    state, params, work, _, _ = sim.kernel_arrays()
    taut, droppers, _, _, _, loads, scalars, model = params
    mass_band, damping_band = model[:2]
    n_b = taut.shape[1]
    n_q = model[2].shape[0]
    dt, alpha, beta_r, newmark_gamma = float(scalars[0]), float(scalars[1]), float(scalars[2]), float(scalars[5])
    a0, a1, a2, a3, a4, a5, c1, c2 = newmark_coefficients(dt, newmark_gamma)
    stiffness_factor = 1.0 + a1 * beta_r
    u, q1, q2, slack, factor = (a.copy() for a in state[:5])
    rows = work[0].copy()
    series, load_rows, load_cols, load_values = loads[1:]
    pivots = np.zeros(u.shape[0])
    trial, new_slack = slack.copy(), np.zeros_like(slack)

    def timed(run) -> dict:
        times = []
        for _ in range(repeats + 1):
            t = time.perf_counter()
            run()
            times.append((time.perf_counter() - t) / calls * 1e6)
        return _min_median_max(times[1:])

    pass_arrays = (u[None], q1[None], q2[None], np.zeros((1, n_b)), np.zeros((1, n_b)), rows[3:4, :n_q].copy())
    pass_coefficients = (alpha, a0 + a1 * alpha, c1, c2, a2, a3, a4, a5)
    phases = [
        ("mode pass (with the boundary matvec)", 1.0, lambda: _passes_one_by_one(calls, *pass_coefficients, *model[:7], *pass_arrays)),
        ("  of it: the boundary matvec", None, lambda: _matvec_loop(calls, mass_band, damping_band, q1[:n_b], q2[:n_b], rows[4, :n_b])),
        ("banded solve with the factor", rounds, lambda: _solve_loop(calls, factor, rows[1, :n_b].copy(), rows[2, :n_b])),
        (
            "dropper forces and check",
            rounds,
            lambda: _droppers_loop(calls, rows[1, :n_b], rows[2, :n_b], q2, *droppers, stiffness_factor, beta_r, trial, new_slack),
        ),
        ("refactorisation", refactorisations, lambda: _refactor_loop(calls, taut, factor, slack, *droppers[:3], stiffness_factor, pivots)),
    ]
    if load_rows.shape[0]:
        zone_load = np.zeros(series.shape[1])
        phases.append(("wire loads", 1.0, lambda: _wire_loads_loop(calls, rows[0, :n_b], rows[3, :n_q], n_b, dt, float(scalars[4]), series,
                                                                    load_rows, load_cols, load_values, zone_load)))  # fmt: skip
    bounds = [
        (
            "  its memory traffic alone",
            None,
            lambda: _one_copy_memory_alone(calls, model[2], model[3], model[6], n_b, u.copy(), q1.copy(), q2.copy(), rows[3, :n_q].copy()),
        ),
        ("  its lane operations alone", None, lambda: _arithmetic_alone(calls * n_q // LANES, np.zeros((25, LANES)))),
    ]
    out_rows = []
    for name, per_step, run in phases[:1] + bounds + phases[1:]:
        row = {"phase": name, "us_per_call": timed(run), "calls_per_step": per_step}
        row["us_per_step"] = None if per_step is None else row["us_per_call"]["median"] * per_step
        out_rows.append(row)
    step = _min_median_max(step_times[1:])
    rest = step["median"] - sum(r["us_per_step"] for r in out_rows if r["us_per_step"] is not None)
    out_rows.append({"phase": "the rest (step less the phases)", "us_per_call": None, "calls_per_step": 1.0, "us_per_step": rest})
    return {
        "case": f"{catenary} / {pantograph} at {speed_kmh:g} km/h, {disturbances or 'ideal'} line",
        "boundary_dofs": n_b, "modes": n_q, "step_us": step, "slack_rounds_per_step": rounds,
        "refactorisations_per_step": refactorisations, "phases": out_rows,
    }  # fmt: skip


def bench_ppo_env_share(steps: int = 20_480, *, config: str = "ppo", task: str = "default", seed: int = 0) -> dict:
    """The share of PPO's wall time spent in the environment: the shipped training program's env
    (``pantogym.benchmark.training.make_training_env``: for ``ppo`` on ``default``, 8 native copies
    behind the SB3 adapter, VecNormalize, one torch thread) and its hyperparameters, ``steps``
    environment steps after a warm-up of 2 048, with the vector env's ``step_wait`` and ``reset``
    timed from inside. Needs the ``rl`` extra."""
    from stable_baselines3 import PPO

    from .benchmark.training import make_training_env, parse_args, seed_everything

    args = parse_args(["--config", config, "--task", task, "--seed", str(seed)])
    if args.algo != "ppo":
        raise ValueError(f"config {config!r} trains {args.algo}, not ppo")
    seed_everything(args.seed, args.torch_threads)
    env = make_training_env(args, None)
    inner = env.venv if hasattr(env, "venv") else env  # the VecEnv under VecNormalize
    spent = {"env": 0.0}
    inner.step_wait, inner.reset = _timed_into(spent, "env", inner.step_wait), _timed_into(spent, "env", inner.reset)
    model = PPO("MlpPolicy", env, seed=args.seed, verbose=0, **args.hyperparameters)
    model.learn(2048)  # numba and torch warm up
    spent["env"] = 0.0
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    env.close()
    return {"config": config, "task": task, "n_envs": args.n_envs, "steps": steps, "wall_s": wall, "env_s": spent["env"],
            "env_share_pct": 100.0 * spent["env"] / wall, "steps_per_s": steps / wall}  # fmt: skip


def bench_env(env_id: str = "pantogym/Pantograph-v1", *, episodes: int = 3, **kwargs) -> dict:
    """Env steps per second over whole episodes with uniform random actions (drawn beforehand), the
    reset's time (the realistic world draws a line there) and the rate with resets counted.

    One warm-up episode first (numba load or compile). Returns min/median/max over ``episodes``.
    """
    import gymnasium as gym
    import numpy as np

    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(0)

    def episode(seed: int) -> tuple[int, float, float]:
        actions = rng.uniform(-1.0, 1.0, (100_000, *env.action_space.shape)).astype(np.float32)
        t_reset = time.perf_counter()
        env.reset(seed=seed)  # the realistic world draws its line here
        t0 = time.perf_counter()
        for n, action in enumerate(actions, start=1):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                return n, time.perf_counter() - t0, t0 - t_reset
        raise RuntimeError("episode longer than 100 000 steps")

    episode(0)
    rates, resets, with_resets = [], [], []
    for k in range(episodes):
        n, wall, reset = episode(k + 1)
        rates.append(n / wall)
        resets.append(1e3 * reset)
        with_resets.append(n / (wall + reset))
    env.close()
    return {
        "env_id": env_id,
        "kwargs": kwargs,
        "episodes": episodes,
        "steps_per_episode": n,
        "steps_per_s": _min_median_max(rates),
        "reset_ms": _min_median_max(resets),
        "steps_per_s_with_resets": _min_median_max(with_resets),
    }


def bench_vector_env(
    env_id: str = "pantogym/Pantograph-v1", num_envs: int = 8, *, episodes: int = 3, threads: bool = True, **kwargs
) -> dict:
    """Aggregated env steps per second of the native vector env over whole episodes of every copy
    (random actions drawn beforehand); one warm-up episode first. Min/median/max over ``episodes``.

    Also the rate with the episode's first reset counted (the realistic world draws every copy's
    line there) and where the wall time of reset and steps goes, in % (medians):
    ``ControlBatch.step`` (the compiled control step of every copy, on the threads, and its few lines
    of Python), the copies' resets (the first one and the autoresets of copies that terminated early;
    side by side on the threads, each holding the GIL for part of its draw) and the rest (the vector
    env's own Python: actions, sensor noise, infos, on one core). The last two say how far more
    cores can take the vector env.
    """
    import gymnasium as gym
    import numpy as np

    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", threads=threads, **kwargs)
    vector_env = env.unwrapped
    spent = {"control_step": 0.0, "resets": 0.0}
    vector_env._batch.step = _timed_into(spent, "control_step", vector_env._batch.step)
    vector_env._reset_copies = _timed_into(spent, "resets", vector_env._reset_copies)  # side by side: their wall time
    rng = np.random.default_rng(0)
    steps = vector_env.template.simulator.n_steps_total // vector_env.template.substeps

    def episode(seed: int) -> tuple[float, float, dict[str, float]]:
        actions = rng.uniform(-1.0, 1.0, (steps, *env.action_space.shape))
        spent.update(control_step=0.0, resets=0.0)
        t_reset = time.perf_counter()
        env.reset(seed=seed)
        t0 = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
        wall = time.perf_counter() - t0
        if not np.all(terminated | truncated):
            raise RuntimeError(f"the copies did not end after {steps} steps")
        total = wall + (t0 - t_reset)
        shares = {key: 100.0 * value / total for key, value in spent.items()}
        shares["rest"] = 100.0 - sum(shares.values())
        return steps * num_envs / wall, steps * num_envs / total, shares

    episode(0)
    runs = [episode(k + 1) for k in range(episodes)]
    env.close()
    return {
        **_vector_run(env_id, kwargs, num_envs, threads),
        "episodes": episodes,
        "steps_per_episode": steps,
        "steps_per_s": _min_median_max([r[0] for r in runs]),
        "steps_per_s_with_resets": _min_median_max([r[1] for r in runs]),
        "share_pct": {key: pystats.median(r[2][key] for r in runs) for key in runs[0][2]},
    }


def _rss_mb() -> tuple[float, float]:
    """(resident set size now, its peak) of this process in MB: /proc/self/status on Linux; elsewhere
    ``resource``'s peak stands for both (it never falls, so it shows growth, not release)."""
    try:
        with open("/proc/self/status") as f:
            fields = dict(line.split(":", 1) for line in f if ":" in line)
        return int(fields["VmRSS"].split()[0]) / 1024.0, int(fields["VmHWM"].split()[0]) / 1024.0
    except (OSError, KeyError, ValueError):
        import resource
        import sys

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / (1024.0 * 1024.0 if sys.platform == "darwin" else 1024.0)
        return peak, peak


def soak_vector_env(
    env_id: str = "pantogym/Pantograph-v1",
    num_envs: int = 8,
    *,
    episodes: int = 50,
    samples: int = 10,
    threads: bool = True,
    trace_python: bool = True,
    seed: int = 0,
    **kwargs,
) -> dict:
    """Soak the native vector env: ``episodes`` whole episodes per copy with next-step autoreset and
    uniform random actions, measuring memory as it goes.

    One warm-up episode per copy first (numba load, first allocations); the baseline is taken after
    it. About ``samples`` times during the soak (and at its end), after a garbage collection: the
    process's resident set size (RSS, from ``/proc/self/status``) and, with ``trace_python``, the
    Python-side allocations ``tracemalloc`` traces (numpy arrays included); tracing every allocation
    slows the env about 2.5 times (8 copies on 2 cores: 5 700 against 14 500 env steps/s), so
    ``trace_python=False`` gives the speed, RSS alone and NaN for the traced figures. The report's
    ``*_growth_mb`` are end minus baseline; ``rss_slope_mb_per_100_episodes`` is a least-squares
    fit over the samples; ``top_growth`` the source lines whose traced memory grew most.
    ``steps_per_s`` counts aggregated env steps (every copy, autoreset steps included).
    """
    import gc
    import tracemalloc

    import gymnasium as gym
    import numpy as np

    if episodes < 1 or samples < 1:
        raise ValueError(f"episodes and samples must be >= 1, got {episodes} and {samples}")
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", threads=threads, **kwargs)
    template = env.unwrapped.template
    steps_per_episode = template.simulator.n_steps_total // template.substeps
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape
    ended = np.zeros(num_envs, dtype=np.int64)  # episodes each copy has finished
    env.reset(seed=seed)

    def run_until(done: int) -> int:
        """Step until every copy has finished ``done`` episodes; returns the vector steps taken."""
        n = 0
        while ended.min() < done:
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, shape).astype(np.float32))
            ended[:] += terminated | truncated
            n += 1
        return n

    run_until(1)  # warm-up
    gc.collect()
    if trace_python:
        tracemalloc.start()
        start_snapshot = tracemalloc.take_snapshot()
    rss_start, _ = _rss_mb()
    traced_start = tracemalloc.get_traced_memory()[0] / 2**20 if trace_python else float("nan")
    rows = []
    vector_steps, t0 = 0, time.perf_counter()
    marks = sorted({round(episodes * (k + 1) / samples) for k in range(samples)} - {0})
    for mark in marks:
        t_mark = time.perf_counter()
        n = run_until(1 + mark)
        wall = time.perf_counter() - t_mark
        vector_steps += n
        gc.collect()
        rss, _ = _rss_mb()
        rows.append(
            {
                "episodes": mark,
                "env_steps": vector_steps * num_envs,
                "wall_s": time.perf_counter() - t0,
                "steps_per_s": n * num_envs / wall,
                "rss_mb": rss,
                "traced_mb": tracemalloc.get_traced_memory()[0] / 2**20 if trace_python else float("nan"),
            }
        )
    duration = time.perf_counter() - t0
    rss_end, rss_peak = _rss_mb()
    top_growth: list[dict] = []
    traced_peak = float("nan")
    if trace_python:
        traced_peak = tracemalloc.get_traced_memory()[1] / 2**20
        ignore = [tracemalloc.Filter(False, tracemalloc.__file__), tracemalloc.Filter(False, "<frozen importlib._bootstrap*>")]
        growth = tracemalloc.take_snapshot().filter_traces(ignore).compare_to(start_snapshot.filter_traces(ignore), "lineno")
        top_growth = [{"where": str(g.traceback), "kib": g.size_diff / 1024.0, "count": g.count_diff} for g in growth[:5]]
        tracemalloc.stop()
    env.close()
    episodes_axis = np.array([r["episodes"] for r in rows], dtype=float)
    rss_axis = np.array([r["rss_mb"] for r in rows])
    slope = float(np.polyfit(episodes_axis, rss_axis, 1)[0]) * 100.0 if len(rows) > 1 else float("nan")
    return {
        **_vector_run(env_id, kwargs, num_envs, threads),
        "episodes_per_copy": episodes,
        "steps_per_episode": steps_per_episode,
        "env_steps": vector_steps * num_envs,
        "duration_s": duration,
        "steps_per_s": vector_steps * num_envs / duration,
        "trace_python": trace_python,
        "rss_start_mb": rss_start,
        "rss_end_mb": rss_end,
        "rss_growth_mb": rss_end - rss_start,
        "rss_peak_mb": rss_peak,
        "rss_slope_mb_per_100_episodes": slope,
        "traced_start_mb": traced_start,
        "traced_end_mb": rows[-1]["traced_mb"],
        "traced_growth_mb": rows[-1]["traced_mb"] - traced_start,
        "traced_peak_mb": traced_peak,
        "samples": rows,
        "top_growth": top_growth,
    }


# -- what the realistic world does to the passive pantograph ------------------------------------

# The validation case and the default task [A: the same two the issue names]; the evaluation seeds
# of the comparison (pantogym.comparison.EVALUATION_SEEDS starts at 1000): each draws a line.
REALISM_CASES = (("benchmark-2015", "benchmark-2015", 320.0), ("en50318-2002", "en50318-2002", 300.0))
REALISM_SEEDS = tuple(range(1000, 1050))
REALISM_KEYS = ("sigma", "fm", "max", "min", "stat_max", "stat_min", "loss_pct")


def _passive_pass(task: tuple) -> dict:
    """Statistics and band shares of pantograph 0's passive pass (a worker's job)."""
    from .metrics import band_shares

    catenary, pantograph, speed_kmh, disturbances, seed = task
    sim = Simulator(catenary, pantograph, speed_kmh, disturbances=disturbances, rng=seed)
    result = sim.run(progress=False)
    shares = band_shares(result.dt_s, result.position_m[0], result.contact_force_n[0], result.evaluation_range_m)
    return {"statistics": result.statistics()[0], "band_share": [float(s) for s in shares]}


def _spread(values: list[float]) -> dict[str, float]:
    import numpy as np

    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if len(a) > 1 else 0.0, "min": float(a.min()),
            "p5": float(np.percentile(a, 5)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}  # fmt: skip


def realism_study(
    cases=REALISM_CASES, seeds=REALISM_SEEDS, *, disturbances="nominal", workers: int = 2, progress: bool | None = None
) -> list[dict]:
    """Passive statistics on the ideal line and on lines drawn with ``disturbances`` (one per seed),
    and with each of its disturbances alone on the same seeds (each disturbance draws from its own
    stream, so "alone" is the same realisation as in the full world).

    Returns per case: the ideal pass's statistics and band shares; over the seeds, each statistic's
    mean, standard deviation, 5th/95th percentiles and range, the share of lines worse than the
    ideal one (sigma above it), the mean band shares; and per disturbance alone, the same for sigma.
    """
    import sys

    from .config import DISTURBANCE_SWITCHES
    from .disturbances import disturbance_config

    if progress is None:
        progress = sys.stderr.isatty()
    full = disturbance_config(disturbances)
    alone = {name: full.switched({key: key == name for key in DISTURBANCE_SWITCHES}) for name in full.active}
    tasks = []
    for catenary, pantograph, speed in cases:
        tasks.append((catenary, pantograph, speed, None, 0))
        for world in (full, *alone.values()):
            tasks.extend((catenary, pantograph, speed, world, int(seed)) for seed in seeds)
    if workers > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            runs = []
            for i, run in enumerate(pool.map(_passive_pass, tasks, chunksize=8)):
                runs.append(run)
                if progress and i % 50 == 0:
                    sys.stderr.write(f"\r  realism: {i + 1}/{len(tasks)} passes")
    else:
        runs = [_passive_pass(task) for task in tasks]
    if progress:
        sys.stderr.write("\n")
    out = []
    per_case = 1 + len(seeds) * (1 + len(alone))
    for k, (catenary, pantograph, speed) in enumerate(cases):
        chunk = runs[k * per_case : (k + 1) * per_case]
        ideal, drawn = chunk[0], chunk[1 : 1 + len(seeds)]
        ideal_sigma = ideal["statistics"]["sigma"]
        sigmas = [r["statistics"]["sigma"] for r in drawn]
        case = {
            "catenary": catenary, "pantograph": pantograph, "speed_kmh": speed, "disturbances": full.name, "seeds": [int(s) for s in seeds],
            "ideal": {**{key: ideal["statistics"][key] for key in REALISM_KEYS}, "band_share": ideal["band_share"]},
            "realistic": {key: _spread([r["statistics"][key] for r in drawn]) for key in REALISM_KEYS},
            "worse_than_ideal_share": sum(s > ideal_sigma for s in sigmas) / len(sigmas),
            "realistic_band_share": [float(v) for v in _mean_rows([r["band_share"] for r in drawn])],
            "realistic_sigma": sigmas,
            "alone": {},
        }  # fmt: skip
        for j, name in enumerate(alone):
            block = chunk[1 + len(seeds) * (1 + j) : 1 + len(seeds) * (2 + j)]
            values = [r["statistics"]["sigma"] for r in block]
            case["alone"][name] = {**_spread(values), "worse_than_ideal_share": sum(s > ideal_sigma for s in values) / len(values)}
        out.append(case)
    return out


def _mean_rows(rows: list[list[float]]) -> list[float]:
    return [sum(column) / len(column) for column in zip(*rows)]


def realism_markdown(study: list[dict]) -> str:
    """The realism study as markdown tables (the docs show them)."""
    from .metrics import FORCE_BANDS_HZ

    lines = []
    for case in study:
        ideal, realistic = case["ideal"], case["realistic"]
        title = f"{case['catenary']} / {case['pantograph']} at {case['speed_kmh']:g} km/h"
        lines += [
            f"### {title}: the ideal line and {len(case['seeds'])} lines drawn with `{case['disturbances']}` "
            f"(seeds {case['seeds'][0]}-{case['seeds'][-1]})",
            "",
            "| statistic (N; loss %) | ideal | drawn: mean | sd | 5-95 % | range |",
            "|---|---|---|---|---|---|",
        ]
        for key in REALISM_KEYS:
            s = realistic[key]
            spread = f"{s['p5']:.2f}-{s['p95']:.2f} | {s['min']:.2f}-{s['max']:.2f}"
            lines.append(f"| {key} | {ideal[key]:.2f} | {s['mean']:.2f} | {s['sd']:.2f} | {spread} |")
        lines += [
            "",
            f"Lines worse than the ideal one (sigma above {ideal['sigma']:.2f} N): {100 * case['worse_than_ideal_share']:.0f} %.",
            "",
        ]
        bands = [f"{lo:g}-{hi:g} Hz" for lo, hi in FORCE_BANDS_HZ]
        lines += ["| variance share | " + " | ".join(bands) + " |", "|---|" + "---|" * len(bands)]
        lines.append("| ideal | " + " | ".join(f"{100 * v:.0f} %" for v in ideal["band_share"]) + " |")
        lines.append("| drawn (mean) | " + " | ".join(f"{100 * v:.0f} %" for v in case["realistic_band_share"]) + " |")
        lines += ["", "| alone | sigma mean (N) | change vs ideal | sd | range | worse than ideal |", "|---|---|---|---|---|---|"]
        for name, s in sorted(case["alone"].items(), key=lambda item: -item[1]["mean"]):
            change = 100 * (s["mean"] / ideal["sigma"] - 1)
            lines.append(
                f"| {name} | {s['mean']:.2f} | {change:+.1f} % | {s['sd']:.2f} | {s['min']:.2f}-{s['max']:.2f} | "
                f"{100 * s['worse_than_ideal_share']:.0f} % |"
            )
        lines.append("")
    return "\n".join(lines)


# (support structures, speed in km/h, direction, where the trains meet or how far ahead the other
# runs in m): trains meeting mid-section (the evaluation section's middle) and at its start, and
# running side by side and 100 m apart the same way.
NEIGHBOUR_CASES = tuple(
    (supports, speed, direction, place)
    for supports in ("portal", "headspan")
    for speed in (250.0, 300.0)
    for direction, place in (("opposite", 300.0), ("opposite", 240.0), ("same", 0.0), ("same", 100.0))
)


def neighbour_study(
    cases=NEIGHBOUR_CASES, *, catenary: str = "en50318-2002", pantograph: str = "en50318-2002", model: str = "modal"
) -> list[dict]:
    """How a passive train on the neighbouring track changes the own pantograph's contact force.

    For each case the same coupled system (both tracks on the shared supports) runs twice, with the
    other train and without it (``train.n_pantographs = 0``), so the difference is the other
    train's alone and not the softer supports'. ``place``: for trains meeting, where (m) their
    leading pantographs pass each other; running the same way, how far (m) the other train's is
    ahead. Returns one row per case: the own pantograph's EN 50318 statistics with the other train,
    their change, and the largest change of the 20 Hz-filtered force over the evaluation section.
    """
    rows = []
    length_m = load_catenary(catenary).section_length_m
    for supports, speed_kmh, direction, place in cases:
        base = load_neighbour(supports)
        v = speed_kmh / 3.6
        offset_s = (2.0 * place - length_m) / v if direction == "opposite" else -place / v
        runs = {}
        for n in (0, 1):
            train = dataclasses.replace(base.train, direction=direction, time_offset_s=offset_s, n_pantographs=n)
            neighbour = dataclasses.replace(base, train=train)
            runs[n] = simulate(catenary, pantograph, speed_kmh, model=model, progress=False, neighbour=neighbour)
        alone, passing = runs[0].pantograph_statistics(0), runs[1].pantograph_statistics(0)
        result = runs[1]
        inside = section_mask(result.position_m[0], result.evaluation_range_m)
        difference = lowpass(runs[1].contact_force_n[0] - runs[0].contact_force_n[0], result.dt_s)[inside]
        row = {"supports": supports, "speed_kmh": speed_kmh, "direction": direction, "place_m": place, **passing}
        for key in ("sigma", "max", "min", "uplift_support_mm"):
            row[f"{key}_change"] = passing[key] - alone[key]
        row["max_force_change_n"] = float(abs(difference).max())
        rows.append(row)
    return rows


# the EN 50318 reference model's contact spring [S 004], then one to four decades stiffer
CONTACT_STIFFNESSES_N_PER_M = (5.0e4, 2.0e5, 1.0e6, 1.0e7, 1.0e8)


def contact_study(
    catenary: str = "benchmark-2015",
    pantograph: str = "benchmark-2015",
    speed_kmh: float = 320.0,
    *,
    stiffnesses: tuple[float, ...] = CONTACT_STIFFNESSES_N_PER_M,
    model: str = "exact",
    numerical_damping: float = CONSTRAINT_NUMERICAL_DAMPING,
) -> list[dict]:
    """The penalty contact at growing contact stiffness against the constraint contact (its limit).

    Every run uses the same Newmark damping ``numerical_damping`` and time step (the constraint
    contact's defaults), so the constraint row is exactly the limit the penalty rows approach. Returns one
    row per stiffness and then the constraint's (``contact_stiffness_n_per_m`` inf): the EN 50318
    statistics, the largest raw force (N), and for the penalty rows each statistic's change from
    the constraint's and ``max_force_difference_n``, the largest difference of the 20 Hz-filtered
    forces over the evaluation section.
    """
    config = load_pantograph(pantograph)
    common = dict(model=model, dt_s=default_dt_s(model, "constraint"), numerical_damping=numerical_damping, progress=False)
    runs = []
    for k in stiffnesses:
        spring = dataclasses.replace(config, contact_stiffness_n_per_m=float(k))
        runs.append((float(k), simulate(catenary, spring, speed_kmh, **common)))
    constraint = simulate(catenary, config, speed_kmh, contact="constraint", **common)
    inside = section_mask(constraint.position_m[0], constraint.evaluation_range_m)
    limit_force = lowpass(constraint.contact_force_n[0], constraint.dt_s)[inside]
    limit = constraint.pantograph_statistics(0)
    rows = []
    for k, result in runs + [(float("inf"), constraint)]:
        stats = result.pantograph_statistics(0)
        row = {
            "catenary": catenary,
            "pantograph": pantograph,
            "speed_kmh": speed_kmh,
            "model": model,
            "numerical_damping": numerical_damping,
            "dt_s": result.dt_s,
            "contact": "constraint" if k == float("inf") else "penalty",
            "contact_stiffness_n_per_m": k,
            **stats,
            "raw_max_n": float(result.contact_force_n[0].max()),
        }
        if result is not constraint:
            for key in STATISTIC_KEYS:
                row[f"{key}_change"] = stats[key] - limit[key]
            row["max_force_difference_n"] = float(abs(lowpass(result.contact_force_n[0], result.dt_s)[inside] - limit_force).max())
        rows.append(row)
    return rows
