"""Symmetric banded linear algebra in numba, on LAPACK's lower storage ``band[k, j] = A[j + k, j]``.

Pure functions on arrays, no allocation: the time-stepping kernels call them every step. The
factorisation is LDL^T with the unit lower factor in ``band[1:]`` and 1/D in ``band[0]``, so a solve
has no division (divisions, not multiply-adds, bound a banded solve's speed).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def band_ldl(band: np.ndarray, d: np.ndarray) -> bool:
    """In-place LDL^T factor of an SPD banded matrix; False if it is not positive definite. ``d``
    (>= n) is scratch for the pivots."""
    p = band.shape[0] - 1
    n = band.shape[1]
    for j in range(n):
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
def band_symmetric_matvec2(a: np.ndarray, x: np.ndarray, b: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """out = A x + B y for symmetric banded A and B of the same bandwidth (no aliasing of out).

    One streaming pass per diagonal: loops without carried dependences, which LLVM vectorises.
    """
    p = a.shape[0] - 1
    n = a.shape[1]
    a0 = a[0]
    b0 = b[0]
    for i in range(n):
        out[i] = a0[i] * x[i] + b0[i] * y[i]
    for k in range(1, p + 1):
        ak = a[k]
        bk = b[k]
        for j in range(n - k):
            out[j] += ak[j] * x[j + k] + bk[j] * y[j + k]
        for j in range(n - k):
            out[j + k] += ak[j] * x[j] + bk[j] * y[j]
