"""Symmetric banded linear algebra in numba, on LAPACK's lower storage ``band[k, j] = A[j + k, j]``.

Pure functions on arrays, no allocation: the time-stepping kernels call them every step. The
factorisation is LDL^T with the unit lower factor in ``band[1:]`` and 1/D in ``band[0]``, so a solve
has no division (divisions, not multiply-adds, bound a banded solve's speed).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .intrinsics import LANES, fma, load_lanes, mul, store_lanes, sub


@njit(cache=True)
def band_ldl(band: np.ndarray, d: np.ndarray) -> bool:
    """In-place LDL^T factor of an SPD banded matrix; False if it is not positive definite. ``d``
    (>= n) is scratch for the pivots."""
    if band.shape[0] == 6 and band.shape[1] >= 11:
        return _ldl_bandwidth_5(band, d)
    return _ldl_columns(band, d, 0, band.shape[1])


@njit(cache=True)
def _ldl_columns(band, d, start, stop):
    # Columns start..stop-1 of the factor, the ones before them done.
    p = band.shape[0] - 1
    n = band.shape[1]
    for j in range(start, stop):
        s = band[0, j]
        for k in range(1, min(p, j) + 1):
            lval = band[k, j - k]
            s -= lval * lval * d[j - k]
        if not s > 0.0:
            return False
        d[j] = s
        inv = 1.0 / s
        band[0, j] = inv
        for i in range(1, min(p, n - 1 - j) + 1):
            s = band[i, j]
            for k in range(1, min(p - i, j) + 1):
                s -= band[i + k, j - k] * band[k, j - k] * d[j - k]
            band[i, j] = s * inv
    return True


@njit(cache=True)
def _ldl_bandwidth_5(band, d):
    # Half bandwidth 5 (the modal model's boundary DOFs on beams), as the bandwidth-5 solve: the
    # first and last five columns through the general loops, the rest with the last five
    # columns' factor entries and pivots in registers. Every sum runs in the general loops'
    # order, so the factor is the same to the bit; the five row sums of a column are
    # independent, which the general loops, through memory, leave unused.
    n = band.shape[1]
    if not _ldl_columns(band, d, 0, 5):
        return False
    # w{k}{m} = band[m, j - k], the factor column k before j; d{k} its pivot
    w11, w12, w13, w14, w15 = band[1, 4], band[2, 4], band[3, 4], band[4, 4], band[5, 4]
    w22, w23, w24, w25 = band[2, 3], band[3, 3], band[4, 3], band[5, 3]
    w33, w34, w35 = band[3, 2], band[4, 2], band[5, 2]
    w44, w45 = band[4, 1], band[5, 1]
    w55 = band[5, 0]
    d1, d2, d3, d4, d5 = d[4], d[3], d[2], d[1], d[0]
    for j in range(5, n - 5):
        s = band[0, j] - w11 * w11 * d1 - w22 * w22 * d2 - w33 * w33 * d3 - w44 * w44 * d4 - w55 * w55 * d5
        if not s > 0.0:
            return False
        d[j] = s
        inv = 1.0 / s
        band[0, j] = inv
        n1 = (band[1, j] - w12 * w11 * d1 - w23 * w22 * d2 - w34 * w33 * d3 - w45 * w44 * d4) * inv
        n2 = (band[2, j] - w13 * w11 * d1 - w24 * w22 * d2 - w35 * w33 * d3) * inv
        n3 = (band[3, j] - w14 * w11 * d1 - w25 * w22 * d2) * inv
        n4 = (band[4, j] - w15 * w11 * d1) * inv
        n5 = band[5, j] * inv
        band[1, j], band[2, j], band[3, j], band[4, j], band[5, j] = n1, n2, n3, n4, n5
        w55 = w45
        w44, w45 = w34, w35
        w33, w34, w35 = w23, w24, w25
        w22, w23, w24, w25 = w12, w13, w14, w15
        w11, w12, w13, w14, w15 = n1, n2, n3, n4, n5
        d1, d2, d3, d4, d5 = s, d1, d2, d3, d4
    return _ldl_columns(band, d, n - 5, n)


@njit(cache=True)
def _solve_bandwidth_2(factor, rhs, out, rows):
    # Half bandwidth 2 (taut-string catenaries): the recurrences keep their last two values in
    # registers; through memory, store-to-load latency would double the solve's time.
    n = factor.shape[1]
    f1 = factor[1]
    f2 = factor[2]
    d = factor[0]
    for r in range(rows):
        b = rhs[r]
        x = out[r]
        y2 = b[0]
        x[0] = y2
        y1 = b[1] - f1[0] * y2
        x[1] = y1
        for j in range(2, n):
            y = b[j] - f2[j - 2] * y2 - f1[j - 1] * y1
            x[j] = y
            y2 = y1
            y1 = y
        x2 = x[n - 1] * d[n - 1]
        x[n - 1] = x2
        x1 = x[n - 2] * d[n - 2] - f1[n - 2] * x2
        x[n - 2] = x1
        for j in range(n - 3, -1, -1):
            xj = x[j] * d[j] - f1[j] * x1 - f2[j] * x2
            x[j] = xj
            x2 = x1
            x1 = xj


@njit(cache=True)
def _solve_bandwidth_5(factor, rhs, out, rows):
    # Half bandwidth 5 (catenaries with bending stiffness: two DOFs per node), as the
    # bandwidth-2 solve: the first and last five rows through the general loops, the rest with
    # the recurrence's last five values in registers and the newest one subtracted last, so
    # the loop-carried chain is one multiply and one subtraction long.
    n = factor.shape[1]
    d, f1, f2, f3, f4, f5 = factor[0], factor[1], factor[2], factor[3], factor[4], factor[5]
    for r in range(rows):
        b = rhs[r]
        x = out[r]
        for j in range(5):
            s = b[j]
            for k in range(1, j + 1):
                s -= factor[k, j - k] * x[j - k]
            x[j] = s
        y5, y4, y3, y2, y1 = x[0], x[1], x[2], x[3], x[4]
        for j in range(5, n):
            y = b[j] - f5[j - 5] * y5 - f4[j - 4] * y4 - f3[j - 3] * y3 - f2[j - 2] * y2 - f1[j - 1] * y1
            x[j] = y
            y5, y4, y3, y2, y1 = y4, y3, y2, y1, y
        for j in range(n - 1, n - 6, -1):
            s = x[j] * d[j]
            for k in range(1, n - j):
                s -= factor[k, j] * x[j + k]
            x[j] = s
        x1, x2, x3, x4, x5 = x[n - 5], x[n - 4], x[n - 3], x[n - 2], x[n - 1]
        for j in range(n - 6, -1, -1):
            xj = x[j] * d[j] - f5[j] * x5 - f4[j] * x4 - f3[j] * x3 - f2[j] * x2 - f1[j] * x1
            x[j] = xj
            x5, x4, x3, x2, x1 = x4, x3, x2, x1, xj


@njit(cache=True)
def _solve_general(factor, rhs, out, rows):
    p = factor.shape[0] - 1
    n = factor.shape[1]
    for r in range(rows):
        b = rhs[r]
        x = out[r]
        for j in range(n):
            s = b[j]
            for k in range(1, min(p, j) + 1):
                s -= factor[k, j - k] * x[j - k]
            x[j] = s
        for j in range(n - 1, -1, -1):
            s = x[j] * factor[0, j]
            for k in range(1, min(p, n - 1 - j) + 1):
                s -= factor[k, j] * x[j + k]
            x[j] = s


@njit(cache=True)
def _solve_lanes_bandwidth_2(factor, x):
    # _solve_bandwidth_2 on four right-hand sides at once, the columns of x (n, 4), a column a lane:
    # the same operations in the same order per column
    n = factor.shape[1]
    f1, f2, d = factor[1], factor[2], factor[0]
    y2 = load_lanes(x, 0, 0)
    y1 = sub(load_lanes(x, 1, 0), mul(f1[0], y2))
    store_lanes(x, 1, 0, y1)
    for j in range(2, n):
        y = sub(sub(load_lanes(x, j, 0), mul(f2[j - 2], y2)), mul(f1[j - 1], y1))
        store_lanes(x, j, 0, y)
        y2, y1 = y1, y
    x2 = mul(load_lanes(x, n - 1, 0), d[n - 1])
    store_lanes(x, n - 1, 0, x2)
    x1 = sub(mul(load_lanes(x, n - 2, 0), d[n - 2]), mul(f1[n - 2], x2))
    store_lanes(x, n - 2, 0, x1)
    for j in range(n - 3, -1, -1):
        xj = sub(sub(mul(load_lanes(x, j, 0), d[j]), mul(f1[j], x1)), mul(f2[j], x2))
        store_lanes(x, j, 0, xj)
        x2, x1 = x1, xj


@njit(cache=True)
def _solve_lanes_bandwidth_5(factor, x):
    # _solve_bandwidth_5 on the four columns of x (n, 4), a column a lane, operation for operation
    n = factor.shape[1]
    d, f1, f2, f3, f4, f5 = factor[0], factor[1], factor[2], factor[3], factor[4], factor[5]
    for j in range(5):
        s = load_lanes(x, j, 0)
        for k in range(1, j + 1):
            s = sub(s, mul(factor[k, j - k], load_lanes(x, j - k, 0)))
        store_lanes(x, j, 0, s)
    y5, y4, y3, y2, y1 = load_lanes(x, 0, 0), load_lanes(x, 1, 0), load_lanes(x, 2, 0), load_lanes(x, 3, 0), load_lanes(x, 4, 0)
    for j in range(5, n):
        y = sub(sub(sub(sub(sub(load_lanes(x, j, 0), mul(f5[j - 5], y5)), mul(f4[j - 4], y4)), mul(f3[j - 3], y3)), mul(f2[j - 2], y2)),
                mul(f1[j - 1], y1))  # fmt: skip
        store_lanes(x, j, 0, y)
        y5, y4, y3, y2, y1 = y4, y3, y2, y1, y
    for j in range(n - 1, n - 6, -1):
        s = mul(load_lanes(x, j, 0), d[j])
        for k in range(1, n - j):
            s = sub(s, mul(factor[k, j], load_lanes(x, j + k, 0)))
        store_lanes(x, j, 0, s)
    x1, x2, x3 = load_lanes(x, n - 5, 0), load_lanes(x, n - 4, 0), load_lanes(x, n - 3, 0)
    x4, x5 = load_lanes(x, n - 2, 0), load_lanes(x, n - 1, 0)
    for j in range(n - 6, -1, -1):
        xj = sub(sub(sub(sub(sub(mul(load_lanes(x, j, 0), d[j]), mul(f5[j], x5)), mul(f4[j], x4)), mul(f3[j], x3)), mul(f2[j], x2)),
                 mul(f1[j], x1))  # fmt: skip
        store_lanes(x, j, 0, xj)
        x5, x4, x3, x2, x1 = x4, x3, x2, x1, xj


@njit(cache=True)
def _solve_lanes_general(factor, x):
    # _solve_general on the four columns of x (n, 4), a column a lane
    p = factor.shape[0] - 1
    n = factor.shape[1]
    for j in range(n):
        s = load_lanes(x, j, 0)
        for k in range(1, min(p, j) + 1):
            s = sub(s, mul(factor[k, j - k], load_lanes(x, j - k, 0)))
        store_lanes(x, j, 0, s)
    for j in range(n - 1, -1, -1):
        s = mul(load_lanes(x, j, 0), factor[0, j])
        for k in range(1, min(p, n - 1 - j) + 1):
            s = sub(s, mul(factor[k, j], load_lanes(x, j + k, 0)))
        store_lanes(x, j, 0, s)


@njit(cache=True)
def band_ldl_solve_four(factor: np.ndarray, x: np.ndarray) -> None:
    """Solve A X = B in place for the four columns of ``x`` (n, 4), C-contiguous, with a factor from
    :func:`band_ldl`: each column exactly as :func:`band_ldl_solve_many` solves it as a row (the
    same operations in the same order), four at once in ``intrinsics.Lanes``. A solve is two
    recurrences, each step waiting for the one before, so four in lanes take about the time of
    one."""
    if x.shape[1] != LANES or x.shape[0] != factor.shape[1]:
        raise ValueError("band_ldl_solve_four: x must be (n, 4), n the factor's order")
    if factor.shape[0] == 3 and factor.shape[1] >= 3:
        _solve_lanes_bandwidth_2(factor, x)
    elif factor.shape[0] == 6 and factor.shape[1] >= 10:
        _solve_lanes_bandwidth_5(factor, x)
    else:
        _solve_lanes_general(factor, x)


@njit(cache=True)
def band_ldl_solve_many(factor: np.ndarray, rhs: np.ndarray, out: np.ndarray) -> None:
    """Solve A X = RHS for the rows of ``rhs`` with a factor from :func:`band_ldl`.

    ``out`` may alias ``rhs``.
    """
    if factor.shape[0] == 3 and factor.shape[1] >= 3:
        _solve_bandwidth_2(factor, rhs, out, rhs.shape[0])
    elif factor.shape[0] == 6 and factor.shape[1] >= 10:
        _solve_bandwidth_5(factor, rhs, out, rhs.shape[0])
    else:
        _solve_general(factor, rhs, out, rhs.shape[0])


@njit(cache=True)
def band_ldl_solve(factor: np.ndarray, rhs: np.ndarray, out: np.ndarray) -> None:
    """Solve A x = rhs with a factor from :func:`band_ldl`; ``out`` may alias ``rhs``."""
    band_ldl_solve_many(factor, rhs.reshape(1, -1), out.reshape(1, -1))


@njit(cache=True)
def band_symmetric_matvec2(a: np.ndarray, x: np.ndarray, b: np.ndarray, y: np.ndarray, out: np.ndarray, fused: bool = False) -> None:
    """out = A x + B y for symmetric banded A and B of the same bandwidth (no aliasing of out).

    One streaming pass per diagonal: loops without carried dependences, which LLVM vectorises.
    ``fused``: each entry's a x + b y as fma(a, x, b y), one rounding fewer: the modal kernel's form
    (its results were computed so), the exact kernel's rounds both products.
    """
    p = a.shape[0] - 1
    n = a.shape[1]
    a0 = a[0]
    b0 = b[0]
    for i in range(n):
        out[i] = fma(a0[i], x[i], b0[i] * y[i]) if fused else a0[i] * x[i] + b0[i] * y[i]
    for k in range(1, p + 1):
        ak = a[k]
        bk = b[k]
        for j in range(n - k):
            out[j] += fma(ak[j], x[j + k], bk[j] * y[j + k]) if fused else ak[j] * x[j + k] + bk[j] * y[j + k]
        for j in range(n - k):
            out[j + k] += fma(ak[j], x[j], bk[j] * y[j]) if fused else ak[j] * x[j] + bk[j] * y[j]
