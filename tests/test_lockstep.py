"""The lockstep mode pass (issue 16's batch kernel, its dominant phase): N copies, copy axis
innermost, each copy's result the same to the bit as the one-copy pass the simulator runs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numba import njit

from pantogym.kernels.banded import band_symmetric_matvec2
from pantogym.kernels.common import newmark_coefficients
from pantogym.kernels.intrinsics import fma
from pantogym.kernels.modal import _modes_pass, modes_pass_lockstep
from pantogym.simulator import Simulator


@njit(cache=True)
def _one_copy(u, q1, q2, alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, model, y_b, base_b, r_q):
    mode_damping, mode_inverse_d, segment_start, segment_dof, mode_mass = model
    _modes_pass(
        True, u, q1, q2, alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, mode_damping, mode_inverse_d, segment_start,
        segment_dof, mode_mass, y_b, base_b, r_q,
    )  # fmt: skip


@njit(cache=True)
def _y_b(q1_b, q2_b, alpha):
    """q1_b + alpha q2_b rounded as _modes_pass rounds it (one fused multiply-add)."""
    y_b = np.empty_like(q1_b)
    for i in range(y_b.shape[0]):
        y_b[i] = fma(alpha, q2_b[i], q1_b[i])
    return y_b


def _copies(sim: Simulator, n: int, seed: int) -> list[tuple[np.ndarray, ...]]:
    """n different states near the simulator's after 50 steps: u, q1, q2 (n,), r_q (n_q,)."""
    sim.step(0.0, 50)
    state, _, work, _, _ = sim.kernel_arrays()
    n_q = sim.kernel_arrays()[1][-1][2].shape[0]
    rng = np.random.default_rng(seed)
    copies = []
    for _ in range(n):
        u, q1, q2 = (a * (1.0 + 0.1 * rng.standard_normal(a.shape)) + 1e-9 * rng.standard_normal(a.shape) for a in state[:3])
        r_q = work[0][3, :n_q] * (1.0 + 0.1 * rng.standard_normal(n_q))
        copies.append((u, q1, q2, r_q))
    return copies


@pytest.mark.parametrize("catenary", ["benchmark-2015", "en50318-2002"])  # beams (four boundary DOFs a segment), strings (two)
@pytest.mark.parametrize("numerical_damping", [0.0, 0.1])  # average acceleration's branch, the general Newmark update
@pytest.mark.parametrize("n_copies", [4, 132])  # one block of four lanes, and 33 blocks
def test_lockstep_pass_is_the_one_copy_pass_bit_for_bit(catenary, numerical_damping, n_copies):
    sim = Simulator(catenary, catenary, 300.0, record=False)
    _, params, _, _, _ = sim.kernel_arrays()
    mass_band, damping_band = params[-1][:2]
    model = params[-1][2:7]
    n_b = mass_band.shape[1]
    a0, a1, a2, a3, a4, a5, c1, c2 = newmark_coefficients(sim.dt_s, 0.5 + numerical_damping)
    alpha = float(params[6][1])
    gamma = a0 + a1 * alpha
    copies = _copies(sim, n_copies, seed=n_copies)

    lock_u_b = np.ascontiguousarray(np.stack([u[:n_b] for u, _, _, _ in copies], axis=1))
    lock_y_b = np.ascontiguousarray(np.stack([_y_b(q1[:n_b], q2[:n_b], alpha) for _, q1, q2, _ in copies], axis=1))
    lock_base_b = np.zeros((n_b, n_copies))
    for i, (_, q1, q2, _) in enumerate(copies):  # M q1_b + C q2_b, the boundary matvec a copy's own step makes
        matvec = np.zeros(n_b)
        band_symmetric_matvec2(mass_band, q1[:n_b].copy(), damping_band, q2[:n_b].copy(), matvec, True)
        lock_base_b[:, i] = matvec
    lock_q = [np.ascontiguousarray(np.stack([c[k][n_b:] for c in copies], axis=1)) for k in range(3)]
    lock_r_q = np.ascontiguousarray(np.stack([c[3] for c in copies], axis=1))
    modes_pass_lockstep(alpha, gamma, c1, c2, a2, a3, a4, a5, *model, lock_u_b, lock_y_b, lock_base_b, *lock_q, lock_r_q)

    for i, (u, q1, q2, r_q) in enumerate(copies):
        y_b, base_b = np.zeros(n_b), np.zeros(n_b)
        u, q1, q2, r_q = u.copy(), q1.copy(), q2.copy(), r_q.copy()
        _one_copy(u, q1, q2, alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, model, y_b, base_b, r_q)
        for name, got, want in [
            ("u_q", lock_q[0][:, i], u[n_b:]), ("q1_q", lock_q[1][:, i], q1[n_b:]), ("q2_q", lock_q[2][:, i], q2[n_b:]),
            ("r_q", lock_r_q[:, i], r_q), ("base_b", lock_base_b[:, i], base_b),
        ]:  # fmt: skip
            assert np.array_equal(got, want), f"copy {i}: {name} differs, at most {np.max(np.abs(got - want)):.3e}"
    assert np.isfinite(lock_r_q).all() and np.abs(lock_q[0]).max() > 0.0  # the pass moved a live state


def test_bench_lockstep_prints_both_paths_per_copy(capsys):
    from pantogym.cli import main

    assert main(["bench", "--lockstep", "--num-envs", "1", "3", "--repeats", "1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["n_copies"] for r in rows] == [1, 3]
    for r in rows:
        # the default case's segments are all beams', for which the bounds' operation counts hold
        for path in ("one_by_one_us", "lockstep_us", "memory_alone_us", "arithmetic_alone_us"):
            assert 0.0 < r[path]["min"] <= r[path]["median"] <= r[path]["max"]
        assert r["ratio"] == pytest.approx(r["one_by_one_us"]["median"] / r["lockstep_us"]["median"])


def _pass_model():
    """The lockstep pass's model arrays of a small case, with its boundary DOFs and modes."""
    sim = Simulator("en50318-2002", "en50318-2002", 300.0, record=False)
    _, params, _, _, _ = sim.kernel_arrays()
    model = params[-1][2:7]
    return model, params[-1][0].shape[1], model[0].shape[0]


def test_lockstep_pass_refuses_a_partial_block_of_lanes():
    model, n_b, n_q = _pass_model()
    boundary = [np.zeros((n_b, 3)) for _ in range(3)]
    modes = [np.zeros((n_q, 3)) for _ in range(4)]
    with pytest.raises(ValueError, match="multiple of intrinsics.LANES"):
        modes_pass_lockstep(0.1, 1e5, 1e6, 1e3, 1e3, 1.0, 1.0, 0.0, *model, *boundary, *modes)


def test_lockstep_pass_refuses_mode_arrays_of_another_shape():
    model, n_b, n_q = _pass_model()
    boundary = [np.zeros((n_b, 4)) for _ in range(3)]
    modes = [np.zeros((n_q, 4)) for _ in range(3)] + [np.zeros((n_q - 1, 4))]  # r_q one mode short
    with pytest.raises(ValueError, match="must be \\(n_modes, N\\)"):
        modes_pass_lockstep(0.1, 1e5, 1e6, 1e3, 1e3, 1.0, 1.0, 0.0, *model, *boundary, *modes)
