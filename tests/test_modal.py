"""The modal (Craig-Bampton) catenary against the exact full-order model it reduces."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from pantogym import Simulator, build_catenary_model, simulate
from pantogym.catenary.fe import banded_to_dense
from pantogym.catenary.modal import build_modal_catenary
from pantogym.config import Evaluation, Spans, load_catenary
from pantogym.studies import CONVERGENCE_CASES, agreement_tolerance, convergence_study


def _reduced_dense(modal):
    """Mass and stiffness of the reduced model as dense matrices (boundary DOFs, then modes)."""
    n, n_b = modal.n_dofs, modal.n_boundary
    mass, stiffness = np.zeros((n, n)), np.zeros((n, n))
    mass[:n_b, :n_b] = banded_to_dense(modal.boundary_mass_band)
    stiffness[:n_b, :n_b] = banded_to_dense(modal.boundary_stiffness_band)
    for j in range(modal.n_modes):
        mass[n_b + j, n_b + j] = 1.0
        stiffness[n_b + j, n_b + j] = modal.mode_eigenvalue[j]
        for d, m in zip(modal.mode_coupling_dof[j], modal.mode_coupling_mass[j]):
            if d >= 0:
                mass[n_b + j, d] += m
                mass[d, n_b + j] += m
    return mass, stiffness


@pytest.mark.parametrize("name", ["en50318-2002", "benchmark-2015"])
def test_reduction_keeps_the_low_frequencies_of_the_full_model(name):
    fe = build_catenary_model(name)
    full = scipy.linalg.eigh(banded_to_dense(fe.stiffness_band), banded_to_dense(fe.mass_band), eigvals_only=True, subset_by_index=[0, 99])
    every_mode = build_modal_catenary(name, cutoff_hz=math.inf)
    default = build_modal_catenary(name)
    assert every_mode.n_dofs == fe.n_dofs  # nothing truncated: the same space in other coordinates
    assert default.n_dofs < 0.6 * fe.n_dofs
    for modal, rtol in ((every_mode, 1e-8), (default, 2e-3)):
        mass, stiffness = _reduced_dense(modal)
        reduced = scipy.linalg.eigh(stiffness, mass, eigvals_only=True, subset_by_index=[0, 99])
        np.testing.assert_allclose(np.sqrt(reduced), np.sqrt(full), rtol=rtol)


def test_with_every_mode_kept_the_modal_kernel_reproduces_the_exact_one():
    kwargs = dict(n_pantographs=2, spacing_m=150.0, dt_s=5e-4)
    exact = simulate("en50318-2002", "en50318-2002", 300.0, model="exact", **kwargs)
    modal = simulate("en50318-2002", "en50318-2002", 300.0, model="modal", cutoff_hz=math.inf, **kwargs)
    np.testing.assert_allclose(modal.contact_force_n, exact.contact_force_n, atol=1e-6)
    np.testing.assert_allclose(modal.support_uplift_m, exact.support_uplift_m, atol=1e-9)


@pytest.mark.parametrize(("catenary", "pantograph", "speed_kmh"), CONVERGENCE_CASES)
def test_modal_model_agrees_with_the_exact_model(catenary, pantograph, speed_kmh):
    """Every statistic within 2 % (1 N below 50 N), uplift within 1 mm, the same loss of contact."""
    exact = simulate(catenary, pantograph, speed_kmh, model="exact").statistics()[0]
    modal = simulate(catenary, pantograph, speed_kmh, model="modal").statistics()[0]
    misses = [
        f"{k}: modal {modal[k]:.2f} vs exact {exact[k]:.2f}"
        for k in exact
        if abs(modal[k] - exact[k]) > agreement_tolerance(k, exact[k]) + 1e-12
    ]
    assert not misses, misses


@pytest.mark.parametrize("case", CONVERGENCE_CASES)
def test_doubling_the_basis_and_halving_the_time_step_change_sigma_below_one_percent(case):
    rows = convergence_study([case], model="modal", progress=False)
    assert [r["variant"] for r in rows] == ["default", "basis x 2", "dt / 2"]
    for row in rows[1:]:
        assert abs(row["sigma_change_pct"]) < 1.0, row
        assert abs(row["uplift_change_mm"]) < 1.0, row


def test_modal_state_expands_to_the_fe_dofs():
    sim = Simulator("en50318-2002", "en50318-2002", 300.0, model="modal")
    sim.step(0.0, 3000)
    u, _ = sim.catenary_state
    assert u.shape == (sim.catenary.n_dofs,)
    supports = sim.catenary.support_contact_dof
    inside = supports >= 0
    np.testing.assert_array_equal(u[supports[inside]], sim.result().support_uplift_m[inside, -1])
    # the wire between droppers (modes, not boundary DOFs) moves under the pantograph too
    x = float(sim.positions_m[0])
    dofs, values, _, _ = sim.catenary.contact_interpolation(x)
    assert abs(values @ u[dofs]) > 0.02


def test_cached_basis_of_a_twenty_span_section_stays_under_100_mb():
    config = load_catenary("benchmark-2015")  # the finer basis (200/100 Hz) and beams: the larger case
    twenty = dataclasses.replace(config, spans=Spans(count=20, length_m=config.spans.length_m), evaluation=Evaluation(10, 11))
    modal = build_modal_catenary(twenty)
    arrays = [getattr(modal, f.name) for f in dataclasses.fields(modal) if isinstance(getattr(modal, f.name), np.ndarray)]
    assert modal.n_boundary > 700  # twenty spans of boundary DOFs
    assert sum(a.nbytes for a in arrays) < 100e6
