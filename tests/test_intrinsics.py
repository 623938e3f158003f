"""The lane intrinsics the mode pass is written with (kernels.intrinsics), against numpy."""

from __future__ import annotations

import numpy as np
from numba import njit

from pantogym.kernels.intrinsics import fma, lane, load_lanes, load_run, pack, spread, store_lanes, store_run, transpose


@njit(cache=True)
def _moves(vector, matrix, out_vector, out_matrix):
    """Four-entry runs and matrix lanes loaded and stored back elsewhere, unchanged."""
    store_run(out_vector, 2, load_run(vector, 1))
    store_lanes(out_matrix, 1, 0, load_lanes(matrix, 0, 2))


def test_runs_and_matrix_lanes_move_four_adjacent_entries():
    vector, matrix = np.arange(8.0), np.arange(12.0).reshape(2, 6)
    out_vector, out_matrix = np.zeros(8), np.zeros((2, 4))
    _moves(vector, matrix, out_vector, out_matrix)
    np.testing.assert_array_equal(out_vector, [0, 0, 1, 2, 3, 4, 0, 0])
    np.testing.assert_array_equal(out_matrix, [[0, 0, 0, 0], [2, 3, 4, 5]])


@njit(cache=True)
def _shuffles(rows, out):
    """out[0:4] the transpose of rows (4, 4); out[4] lane 2 of row 0 spread; out[5] (lane 1, lane 3
    of row 1, 0, 0) packed."""
    a, b, c, d = load_run(rows[0], 0), load_run(rows[1], 0), load_run(rows[2], 0), load_run(rows[3], 0)
    for k, column in enumerate(transpose(a, b, c, d)):
        store_run(out[k], 0, column)
    store_run(out[4], 0, spread(a, 2))
    store_run(out[5], 0, pack(lane(b, 1), lane(b, 3), 0.0, 0.0))


def test_transpose_spread_lane_and_pack_rearrange_as_numpy_does():
    rows = np.arange(16.0).reshape(4, 4) + 1.0
    out = np.zeros((6, 4))
    _shuffles(rows, out)
    np.testing.assert_array_equal(out[:4], rows.T)
    np.testing.assert_array_equal(out[4], [3.0] * 4)
    np.testing.assert_array_equal(out[5], [6.0, 8.0, 0.0, 0.0])


@njit(cache=True)
def _fmas(a, b, c, out):
    out[0] = fma(a[0], b[0], c[0])
    store_run(out, 1, fma(load_run(a, 0), b[0], load_run(c, 0)))  # lanes times a scalar broadcast


def test_fma_rounds_once_in_scalars_and_lanes():
    # (1 + 2^-30)^2 - 1 - 2^-29 = 2^-60 exactly: a product rounded before the addition gives 0
    x = 1.0 + 2.0**-30
    a = np.array([x, x, 2.0, 3.0])
    c = np.array([-(1.0 + 2.0**-29), -(1.0 + 2.0**-29), 1.0, 1.0])
    out = np.zeros(5)
    _fmas(a, np.array([x]), c, out)
    assert out[0] == 2.0**-60 and np.float64(x) * x + c[0] == 0.0
    np.testing.assert_array_equal(out[1:], [2.0**-60, 2.0**-60, 2.0 * x + 1.0, 3.0 * x + 1.0])
