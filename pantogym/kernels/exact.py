"""The exact (full-order) pantograph-catenary time-stepping kernel, in numba.

One implicit Newmark step (average acceleration) of the full FE catenary coupled to N lumped-mass
pantographs:

* the catenary's effective matrix S = (1 + a1 beta_R) K(s) + (a0 + a1 alpha_R) M is factored (banded
  LDL^T) for the current set s of slack droppers, and refactored only when that set changes;
* a slack dropper loses its stiffness and its share of the Rayleigh damping, and its static tension
  is released as a pair of forces: it can neither push nor pull;
* the contact force of each pantograph, F = k_c max(0, head - wire(x)), is solved implicitly at the
  moving contact point: the wire's response to a unit force there (S^-1 N) is cached per element
  and the small complementarity problem between pantographs is solved exactly;
* the slack set is found by iteration inside the step: solve with a trial set, check every dropper,
  repeat with the set the solution implies until they agree (after a few rounds one dropper at a
  time, Murty's least-index rule, which cannot cycle). A dropper is slack when its tension, elastic
  plus damping, would be negative: with that rule the dropper force is continuous at the switch
  and the implicit step has exactly one solution.

The step itself is :func:`.common.advance_steps`; this module holds the full model's parts of it.
Pure functions on arrays: no globals, no Python objects. See :mod:`pantogym.simulator` for the
meaning of each array; status codes are ``STATUS_*`` of :mod:`.common`.
"""

from __future__ import annotations

from numba import njit

from .banded import band_ldl_solve_many, band_symmetric_matvec2
from .common import advance_steps, newmark_advance


@njit(cache=True)
def _arrays(model, work, state, contact, step_arrays, coefficients):
    """The model's part once per call (see common.advance_steps): the arrays of each step part, in
    its argument order."""
    mass_band, damping_band = model
    r, ubar = work[0][0], work[0][2]  # the right-hand side, the solution
    u, q1, q2, factor, columns, column_element = state[0], state[1], state[2], state[4], state[6], state[7]
    z0, gap0, coupling, force = step_arrays
    _, elements, n_cv, cdofs, cvals, static_height = contact
    return (
        r,  # no mode rows: every wire load goes to a row of the right-hand side
        (mass_band, damping_band, q1, q2, r),
        (factor, columns, column_element, elements, n_cv, cdofs),
        (elements, n_cv, cdofs, cvals, static_height, ubar, columns, z0, gap0, coupling),
        (n_cv, cvals, ubar, columns, force),
        (coefficients, u, q1, q2, ubar),
    )


@njit(cache=True)
def _begin_step(mass_band, damping_band, q1, q2, r):
    """The state's part of the right-hand side, M q1 + C q2, into work row 0 ``r`` (the skeleton adds the wire loads)."""
    band_symmetric_matvec2(mass_band, q1, damping_band, q2, r)


@njit(cache=True)
def _update_columns(factor, columns, column_element, elements, n_cv, cdofs):
    """S^-1 N at the FE DOFs of each pantograph's element into ``columns`` where ``column_element``
    is not that element."""
    for p in range(elements.shape[0]):
        old = column_element[p]
        if old != elements[p]:
            # Into the next element, its left node is the old one's right node (moving forward);
            # into the previous one, its right node is the old one's left node: keep those columns.
            half = n_cv[p] // 2
            forward = old >= 0 and elements[p] == old + 1
            backward = old >= 0 and elements[p] == old - 1
            first = half if forward else 0
            last = half if backward else n_cv[p]
            unit = columns[p]
            if forward:
                unit[:half, :] = unit[half : 2 * half, :]
            elif backward:
                unit[half : 2 * half, :] = unit[:half, :]
            unit[first:last, :] = 0.0
            for j in range(first, last):
                if cdofs[p, j] >= 0:
                    unit[j, cdofs[p, j]] = 1.0
            band_ldl_solve_many(factor, unit[first:last], unit[first:last])
            column_element[p] = elements[p]


@njit(cache=True)
def _contact_responses(elements, n_cv, cdofs, cvals, static_height, ubar, columns, z0, gap0, coupling):
    """The gaps without contact force from the solution ``ubar`` and the compliances between the
    contact points, from the wire's response to unit contact forces ``columns`` (S^-1 N)."""
    n_p, head = z0.shape[0], z0.shape[1] - 1
    for p in range(n_p):
        w = 0.0
        for j in range(n_cv[p]):
            if cdofs[p, j] >= 0:
                w += cvals[p, j] * ubar[cdofs[p, j]]
        gap0[p] = z0[p, head] - static_height[p] - w
        for q in range(n_p):
            s = 0.0
            for i in range(n_cv[p]):
                dof = cdofs[p, i]
                if dof < 0:
                    continue
                for j in range(n_cv[q]):
                    s += cvals[p, i] * cvals[q, j] * columns[q, j, dof]
            coupling[p, q] = s


@njit(cache=True)
def _add_contact_responses(n_cv, cvals, ubar, columns, force):
    """The contact forces' response, sum_p F_p S^-1 N_p, into the solution ``ubar`` (work row 2)."""
    n = ubar.shape[0]
    for p in range(force.shape[0]):
        for j in range(n_cv[p]):
            fj = force[p] * cvals[p, j]
            if fj != 0.0:
                for i in range(n):
                    ubar[i] += fj * columns[p, j, i]


@njit(cache=True)
def _advance_catenary(coefficients, u, q1, q2, ubar):
    """The catenary state at the new time from the solution ``ubar`` (every DOF is solved)."""
    a2, a3, a4, a5, c1, c2 = coefficients[3], coefficients[8], coefficients[9], coefficients[10], coefficients[11], coefficients[12]
    newmark_advance(u, q1, q2, ubar, c1, c2, a2, a3, a4, a5, 0, u.shape[0])


@njit(cache=True)
def advance_exact(n_steps, actuator_force_n, state, params, work, out, diagnostics):
    """Advance ``n_steps`` physics steps of the full FE model (:func:`.common.advance_steps`, whose
    docstring describes the arguments); returns a STATUS_* code.

    The full model's parts: ``taut`` is S with every dropper taut on all n DOFs (n_b = n);
    ``params[-1]`` = (mass band, damping band) of the FE model; ``work`` = (rows (3, n), the
    step's scratch, ()): the right-hand side, the same with the slack droppers' forces, the
    solution; ``columns`` (n_p, 4,
    n) hold S^-1 N at the FE DOFs of each pantograph's element, ``column_key`` (n_p,) that element
    (of the pantograph's wire).
    """
    return advance_steps(
        _arrays, _begin_step, _update_columns, _contact_responses, _add_contact_responses, _advance_catenary,
        n_steps, actuator_force_n, state, params, work, out, diagnostics,
    )  # fmt: skip
