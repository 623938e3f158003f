"""The kernels' pantograph arrays: a signed velocity per pantograph, a contact wire per pantograph.

The tests call the kernels directly with the Simulator's own argument tuples (see
:func:`pantogym.kernels.common.advance_steps` for their layout), changed where the Simulator's
public options do not reach: a pantograph running towards decreasing x, and a system of two
tracks built by hand from two copies of one single-track model.
"""

from __future__ import annotations

import numpy as np
import pytest

from pantogym.kernels.common import step_scratch
from pantogym.simulator import Simulator

CATENARY = PANTOGRAPH = "en50318-2002"
SPEED_KMH = 300.0
# tuple slots of the kernels' parameters: (taut, droppers, geometry, support_dofs, pantographs, loads, scalars, model)
TAUT, DROPPERS, GEOMETRY, SUPPORTS, PANTOGRAPHS, LOADS, SCALARS, MODEL = range(8)
START_X, VELOCITY, WIRE = 5, 6, 7  # in the pantographs' tuple


def _simulator(model: str, speed_kmh: float = SPEED_KMH, start_m: float = 0.0) -> Simulator:
    return Simulator(CATENARY, PANTOGRAPH, speed_kmh, model=model, start_m=start_m, record=False)


def _with_pantographs(params: tuple, start_x, velocity, wire) -> tuple:
    """``params`` with other start positions, velocities and wires of the pantographs."""
    pantographs = params[PANTOGRAPHS][:START_X] + (
        np.asarray(start_x, dtype=float),
        np.asarray(velocity, dtype=float),
        np.asarray(wire, dtype=np.int64),
    )
    return params[:PANTOGRAPHS] + (pantographs,) + params[PANTOGRAPHS + 1 :]


def _run(sim: Simulator, state: tuple, params: tuple, work: tuple, n_steps: int, n_s: int) -> tuple[np.ndarray, np.ndarray]:
    """(contact force, head displacement), each (n_p, n_steps), of ``n_steps`` kernel steps."""
    n_p = state[9].shape[0]
    out = (np.zeros((n_p, n_steps)), np.zeros((n_s, n_steps)), np.zeros((n_p, n_steps)))
    status = sim.kernel(n_steps, np.zeros((n_steps, n_p)), state, params, work, out, np.zeros(4, dtype=np.int64))
    assert status == 0
    return out[0], out[2]


def _single(model: str, start_x: float, velocity: float, n_steps: int, start_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """One pantograph alone on the single-track model, its initial state that of a pantograph at ``start_m``."""
    sim = _simulator(model, start_m=start_m)
    state, params, work, _, _ = sim.kernel_arrays()
    params = _with_pantographs(params, [start_x], [velocity], [0])
    _read_only(params)
    return _run(sim, state, params, work, n_steps, len(sim.catenary.support_x_m))


@pytest.mark.parametrize("model", ["exact", "modal"])
def test_a_pantograph_running_backwards_sees_the_mirror_image_of_the_forward_run(model):
    sim = _simulator(model)
    cat = sim.catenary
    length = cat.config.section_length_m
    # the section is mirror-symmetric about its middle
    np.testing.assert_allclose(length - cat.dropper_x_m[::-1], cat.dropper_x_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(length - cat.support_x_m[::-1], cat.support_x_m, rtol=0, atol=1e-9)
    x, height = sim.static_contact_height_m
    np.testing.assert_allclose(length - x[::-1], x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(height[::-1], height, rtol=0, atol=1e-9)

    n_steps = sim.n_steps_total
    v = sim.speed_m_per_s
    forward = _single(model, 0.0, v, n_steps)
    backward = _single(model, length, -v, n_steps)
    # mirror images to round-off (the mirrored FE matrices factor with other round-off)
    reference = np.abs(forward[0]).max()
    assert np.abs(backward[0] - forward[0]).max() <= 1e-8 * reference  # measured: 5e-12 (exact), 2.5e-12 (modal)
    assert np.abs(backward[1] - forward[1]).max() <= 1e-10  # m; measured: 4e-13
    assert forward[0].std() > 10.0  # a real run: the force varies (and the droppers go slack)


def _offset(dofs: np.ndarray, by: int) -> np.ndarray:
    """DOF indices of the second copy (-1 stays none)."""
    return np.where(dofs >= 0, dofs + by, -1)


def _block_diagonal(band: np.ndarray) -> np.ndarray:
    """Lower band storage (p + 1, n) of diag(A, A): the two bands side by side, which holds as long
    as A's band entries reaching past its last DOF are zero."""
    n = band.shape[1]
    for k in range(1, band.shape[0]):
        assert not band[k, n - k :].any()
    return np.ascontiguousarray(np.concatenate([band, band], axis=1))


def _read_only(nested: tuple) -> None:
    for a in nested:
        if isinstance(a, tuple):
            _read_only(a)
        elif isinstance(a, np.ndarray):
            a.flags.writeable = False


def _two_tracks(sim: Simulator, start_x, velocity, z0) -> tuple[tuple, tuple, tuple]:
    """(state, params, work) of two copies of ``sim``'s single-track model side by side, pantograph
    i on wire i, at rest in the states ``z0`` (n_p, n_m); the catenary in its static state."""
    state, params, work, _, _ = sim.kernel_arrays()
    taut, droppers, geometry, support_dofs, pantographs, loads, scalars, model = params
    dropper_c, dropper_m, dropper_k, dropper_t0 = droppers
    station_x, contact_dofs, contact_height, contact_slope, is_beam = geometry
    assert contact_dofs.shape[0] == 1 and not loads[0].shape[0] and not loads[2].shape[0]  # one wire, no disturbances
    n_b = taut.shape[1]  # the solved DOFs: every FE DOF, or the modal model's boundary DOFs
    n = state[0].shape[0]
    n_fe = sim.catenary.n_dofs
    pair = np.concatenate
    geometry = (
        station_x,
        np.ascontiguousarray(pair([contact_dofs, _offset(contact_dofs, n_fe)])),
        np.ascontiguousarray(pair([contact_height, contact_height])),
        np.ascontiguousarray(pair([contact_slope, contact_slope])),
        is_beam,
    )
    droppers = (
        pair([dropper_c, _offset(dropper_c, n_b)]),
        pair([dropper_m, _offset(dropper_m, n_b)]),
        pair([dropper_k] * 2),
        pair([dropper_t0] * 2),
    )
    if sim.modal is None:
        model = tuple(_block_diagonal(band) for band in model)
        model_work = ()
    else:
        # boundary DOFs of both copies first, then the modes of both
        n_q = n - n_b
        mass_band, damping_band, mode_damping, mode_inverse_d, segment_start, segment_dof, mode_mass = model[:7]
        segment, boundary_dof, boundary_shape, mode_start, mode_count, mode_shape, residual = (a[0] for a in model[7:])
        n_seg = segment_start.shape[0] - 1
        wires = lambda a, b: np.ascontiguousarray(np.stack([a, b]))  # noqa: E731
        model = (
            _block_diagonal(mass_band),
            _block_diagonal(damping_band),
            pair([mode_damping] * 2),
            pair([mode_inverse_d] * 2),
            pair([segment_start, segment_start[1:] + n_q]),
            pair([segment_dof, _offset(segment_dof, n_b)]),
            np.ascontiguousarray(pair([mode_mass] * 2, axis=1)),
            wires(segment, _offset(segment, n_seg)),
            wires(boundary_dof, _offset(boundary_dof, n_b)),
            wires(boundary_shape, boundary_shape),
            wires(mode_start + n_b, mode_start + n_b + n_q),  # a state index: past both copies' boundary DOFs
            wires(mode_count, mode_count),
            wires(mode_shape, mode_shape),
            wires(residual, residual),
        )
        shapes = work[2][2].shape[1]
        model_work = (np.zeros((2, 2 * n_b)), np.zeros((2, 4)), np.zeros((2, shapes)), np.zeros(2), np.zeros(4))
    pantographs = pantographs[:START_X] + (np.asarray(start_x, dtype=float), np.asarray(velocity, dtype=float), np.array([0, 1]))
    loads = (np.zeros((0, 2, z0.shape[1])), *loads[1:])
    supports = pair([support_dofs, _offset(support_dofs, n_b)])
    params = (_block_diagonal(taut), droppers, geometry, supports, pantographs, loads, scalars, model)
    _read_only(params)  # as the Simulator's: the kernel's results can differ by round-off between its specialisations
    n_d = 2 * dropper_c.shape[0]
    work = (np.zeros((work[0].shape[0], 2 * n)), step_scratch(2 * n, n_d, 2, z0.shape[1], loads[1].shape[1]), model_work)
    state = (
        np.zeros(2 * n), np.zeros(2 * n), np.zeros(2 * n), np.zeros(n_d, dtype=np.bool_), np.zeros_like(params[TAUT]),
        np.zeros(n_d, dtype=np.bool_), np.zeros((2, 4, 2 * n_b) if sim.modal is None else (2, 2 * n_b, 4)), np.full(2, -1, dtype=np.int64),
        np.zeros(3, dtype=np.int64),
        np.array(z0), np.zeros_like(z0), np.zeros_like(z0), np.zeros(2),
    )  # fmt: skip
    return state, params, work


@pytest.mark.parametrize("model", ["exact", "modal"])
@pytest.mark.parametrize(
    "starts_m, speeds_kmh",
    [((0.0, 150.0), (300.0, 250.0)), ((0.0, 540.0), (300.0, -280.0))],
    ids=["same-direction", "opposite-directions"],
)
def test_two_tracks_with_a_pantograph_each_run_as_each_track_alone(model, starts_m, speeds_kmh):
    # pantograph i runs on wire i of two copies of one line: nothing couples the two
    n_steps = 2000
    velocity = [s / 3.6 for s in speeds_kmh]
    sims = [_simulator(model, start_m=s) for s in starts_m]  # each pantograph's initial (static) state
    z0 = np.array([s.pantograph_state[0][0] for s in sims])
    alone = [_single(model, x, v, n_steps, start_m=x) for x, v in zip(starts_m, velocity, strict=True)]

    sim = sims[0]
    state, params, work = _two_tracks(sim, starts_m, velocity, z0)
    force, head = _run(sim, state, params, work, n_steps, 2 * len(sim.catenary.support_x_m))
    for p in range(2):
        assert np.array_equal(force[p], alone[p][0][0])
        assert np.array_equal(head[p], alone[p][1][0])
    assert min(force[0].std(), force[1].std()) > 1.0  # both run on their wires


@pytest.mark.parametrize("p", [1, 2, 3, 5, 7])
@pytest.mark.parametrize("n", [11, 60])
def test_banded_ldl_factors_and_solves_against_dense_algebra(p, n):
    from pantogym.kernels.banded import _ldl_columns, band_ldl, band_ldl_solve

    rng = np.random.default_rng(100 * p + n)
    dense = np.zeros((n, n))
    for k in range(1, p + 1):
        off = rng.uniform(-1.0, 1.0, n - k)
        dense += np.diag(off, k) + np.diag(off, -k)
    dense += np.diag(2.0 * p + rng.uniform(0.5, 1.5, n))  # diagonally dominant: SPD
    band = np.zeros((p + 1, n))
    for k in range(p + 1):
        band[k, : n - k] = np.diag(dense, -k)
    factor, pivots = band.copy(), np.zeros(n)
    assert band_ldl(factor, pivots)
    unit_lower = np.eye(n)
    for k in range(1, p + 1):
        unit_lower += np.diag(factor[k, : n - k], -k)
    np.testing.assert_allclose(unit_lower @ np.diag(1.0 / factor[0]) @ unit_lower.T, dense, rtol=0, atol=1e-12 * np.abs(dense).max())
    rhs = rng.standard_normal(n)
    out = np.zeros(n)
    band_ldl_solve(factor, rhs, out)
    np.testing.assert_allclose(out, np.linalg.solve(dense, rhs), rtol=1e-11, atol=1e-12)
    general = band.copy()
    assert _ldl_columns(general, np.zeros(n), 0, n)
    np.testing.assert_array_equal(factor, general)  # the specialised bandwidth-5 loop is the general one, to the bit
    indefinite = band.copy()
    indefinite[0, n // 2] = -1.0
    assert not band_ldl(indefinite, np.zeros(n))


@pytest.mark.parametrize("p", [1, 2, 3, 5])  # the lanes forms of half bandwidths 2 and 5, and the general one
@pytest.mark.parametrize("n", [11, 60])
def test_four_column_solve_is_four_row_solves_to_the_bit(p, n):
    from pantogym.kernels.banded import band_ldl, band_ldl_solve_four, band_ldl_solve_many

    rng = np.random.default_rng(10 * p + n)
    factor = np.zeros((p + 1, n))
    factor[0] = 2.0 * p + rng.uniform(0.5, 1.5, n)
    for k in range(1, p + 1):
        factor[k, : n - k] = rng.uniform(-1.0, 1.0, n - k)
    assert band_ldl(factor, np.zeros(n))
    rhs = rng.standard_normal((4, n))
    rows = rhs.copy()
    band_ldl_solve_many(factor, rows, rows)
    columns = np.ascontiguousarray(rhs.T)
    band_ldl_solve_four(factor, columns)
    np.testing.assert_array_equal(columns.T, rows)
    with pytest.raises(ValueError, match="must be \\(n, 4\\)"):
        band_ldl_solve_four(factor, np.zeros((n, 3)))
