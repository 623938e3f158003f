"""Finite elements of the catenary wires, and symmetric banded storage.

A wire with bending stiffness is a tensioned Euler-Bernoulli beam (cubic Hermite elements, DOFs
(w, theta) per node); a wire without is a taut string (linear elements, DOF w per node). Mass
matrices are consistent. Banded matrices are stored in LAPACK's lower form, ``band[k, j] = A[j + k, j]``,
the layout of ``scipy.linalg.solveh_banded(..., lower=True)`` and of the numba kernels.
"""

from __future__ import annotations

import numpy as np


def string_element(tension_n: float, linear_mass_kg_per_m: float, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass of a linear taut-string element, DOFs (w1, w2)."""
    k = tension_n / length_m * np.array([[1.0, -1.0], [-1.0, 1.0]])
    m = linear_mass_kg_per_m * length_m / 6.0 * np.array([[2.0, 1.0], [1.0, 2.0]])
    return k, m


def beam_element(
    tension_n: float, linear_mass_kg_per_m: float, bending_stiffness_n_m2: float, length_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness (bending + geometric) and consistent mass of a tensioned Hermite beam element.

    DOFs (w1, theta1, w2, theta2); the geometric stiffness is the exact one of the cubic field.
    """
    h = length_m
    ei = bending_stiffness_n_m2
    k_bend = (
        ei
        / h**3
        * np.array(
            [
                [12, 6 * h, -12, 6 * h],
                [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                [-12, -6 * h, 12, -6 * h],
                [6 * h, 2 * h * h, -6 * h, 4 * h * h],
            ]
        )
    )
    k_geo = (
        tension_n
        / (30 * h)
        * np.array(
            [
                [36, 3 * h, -36, 3 * h],
                [3 * h, 4 * h * h, -3 * h, -h * h],
                [-36, -3 * h, 36, -3 * h],
                [3 * h, -h * h, -3 * h, 4 * h * h],
            ]
        )
    )
    m = (
        linear_mass_kg_per_m
        * h
        / 420
        * np.array(
            [
                [156, 22 * h, 54, -13 * h],
                [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                [54, 13 * h, 156, -22 * h],
                [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
            ]
        )
    )
    return k_bend + k_geo, m


def element_weight_load(linear_mass_kg_per_m: float, length_m: float, beam: bool, gravity_m_per_s2: float) -> np.ndarray:
    """Consistent nodal load of a wire's own weight (downward, negative) on one element."""
    q = -linear_mass_kg_per_m * gravity_m_per_s2
    h = length_m
    if beam:
        return q * np.array([h / 2, h * h / 12, h / 2, -h * h / 12])
    return q * np.array([h / 2, h / 2])


def hermite_shape(xi: float, length_m: float) -> np.ndarray:
    """Cubic Hermite shape functions at local coordinate xi in [0, 1] for (w1, theta1, w2, theta2)."""
    h = length_m
    return np.array([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3, h * (xi**3 - xi**2)])


class BandedAssembler:
    """Accumulates a symmetric matrix in lower banded storage; DOF index -1 means fixed (skipped).

    Zero entries are skipped, so a block may be wider than the band where it is zero.
    """

    def __init__(self, n_dofs: int, half_bandwidth: int) -> None:
        self.band = np.zeros((half_bandwidth + 1, n_dofs))
        self.half_bandwidth = half_bandwidth

    def add(self, dofs: np.ndarray | list[int], block: np.ndarray) -> None:
        for a, i in enumerate(dofs):
            if i < 0:
                continue
            for b, j in enumerate(dofs):
                if j < 0 or i < j or block[a, b] == 0.0:
                    continue
                self.band[i - j, j] += block[a, b]


def banded_to_dense(band: np.ndarray) -> np.ndarray:
    """Dense symmetric matrix from lower banded storage (for tests and small problems)."""
    p1, n = band.shape
    dense = np.zeros((n, n))
    for k in range(p1):
        idx = np.arange(n - k)
        dense[idx + k, idx] = band[k, : n - k]
        dense[idx, idx + k] = band[k, : n - k]
    return dense
