"""The exact (full-order) pantograph-catenary time-stepping kernel, in numba.

One implicit Newmark step (average acceleration, beta = 1/4, gamma = 1/2) of the full FE catenary
coupled to N lumped-mass pantographs:

* the catenary's effective matrix S = (1 + a1 beta_R) K(s) + (a0 + a1 alpha_R) M is factored (banded
  Cholesky) for the current set s of slack droppers, and refactored only when that set changes;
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

Pure functions on arrays: no globals, no Python objects. See :mod:`pantogym.simulator` for the
meaning of each array; status codes are ``STATUS_*``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .banded import band_ldl, band_ldl_solve, band_ldl_solve_many, band_symmetric_matvec2

STATUS_OK = 0
STATUS_NOT_FINITE = 1
STATUS_NOT_POSITIVE_DEFINITE = 2

# diagnostics[i]
DIAG_REFACTORISATIONS = 0
DIAG_SLACK_ITERATIONS = 1
DIAG_UNCONVERGED_STEPS = 2
DIAG_MAX_SLACK_ITERATIONS = 3

MAX_SLACK_ITERATIONS = 200
MURTY_AFTER_ITERATIONS = 8
CONTACT_TOLERANCE_N = 1e-9


@njit(cache=True)
def _refactor(s_taut, factor, slack, dropper_c, dropper_m, dropper_k, stiffness_factor):
    factor[:, :] = s_taut
    for d in range(slack.shape[0]):
        if slack[d]:
            ks = stiffness_factor * dropper_k[d]
            c = dropper_c[d]
            m = dropper_m[d]
            factor[0, c] -= ks
            factor[0, m] -= ks
            lo = min(c, m)
            factor[max(c, m) - lo, lo] += ks
    return band_ldl(factor)


@njit(cache=True)
def _contact_shape(x, station_x, contact_dofs, is_beam, dofs_out, values_out):
    """Element of x and the contact wire's shape functions there; returns (element, n_values).

    Before (or beyond) the section the wire is rigid at its design height 0: element -2, no values.
    """
    n_st = station_x.shape[0]
    if x < station_x[0] or x > station_x[n_st - 1]:
        return -2, 0
    e = np.searchsorted(station_x, x, side="right") - 1
    if e > n_st - 2:
        e = n_st - 2
    h = station_x[e + 1] - station_x[e]
    xi = (x - station_x[e]) / h
    if is_beam:
        dofs_out[0] = contact_dofs[e, 0]
        dofs_out[1] = contact_dofs[e, 1]
        dofs_out[2] = contact_dofs[e + 1, 0]
        dofs_out[3] = contact_dofs[e + 1, 1]
        values_out[0] = 1.0 - 3.0 * xi * xi + 2.0 * xi**3
        values_out[1] = h * (xi - 2.0 * xi * xi + xi**3)
        values_out[2] = 3.0 * xi * xi - 2.0 * xi**3
        values_out[3] = h * (xi**3 - xi * xi)
        return e, 4
    dofs_out[0] = contact_dofs[e, 0]
    dofs_out[1] = contact_dofs[e + 1, 0]
    values_out[0] = 1.0 - xi
    values_out[1] = xi
    return e, 2


@njit(cache=True)
def advance_exact(
    n_steps,
    actuator_force_n,
    # catenary state
    u,
    v,
    acc,
    slack,
    factor,
    factor_slack,
    columns,
    column_element,
    int_state,
    # pantograph state
    z,
    zv,
    za,
    contact_force_n,
    # catenary parameters
    s_taut,
    mass_band,
    damping_band,
    dropper_c,
    dropper_m,
    dropper_k,
    dropper_t0,
    station_x,
    contact_dofs,
    contact_height,
    contact_slope,
    is_beam,
    support_dofs,
    # pantograph parameters
    p_mass,
    p_stiffness,
    p_damping,
    p_effective_inverse,
    p_static_force,
    actuator_mass,
    start_x,
    # scalars: dt_s, Rayleigh beta_s, contact_stiffness_n_per_m, speed_m_per_s
    scalars,
    # work arrays and outputs
    work,
    force_out,
    uplift_out,
    head_out,
    diagnostics,
):
    """Advance ``n_steps`` physics steps with the actuator forces held; returns a STATUS_* code.

    ``int_state[0]`` is the step counter (time = counter * dt), ``int_state[1]`` is 1 while
    ``factor`` holds the Cholesky factor for ``factor_slack``. Outputs are written to column
    ``i`` of ``force_out`` (n_p, n_steps), ``uplift_out`` (n_supports, n_steps), ``head_out``.
    """
    dt = scalars[0]
    beta_r = scalars[1]
    k_c = scalars[2]
    speed = scalars[3]
    a0 = 4.0 / (dt * dt)
    a1 = 2.0 / dt
    a2 = 4.0 / dt
    stiffness_factor = 1.0 + a1 * beta_r
    n = u.shape[0]
    n_d = dropper_c.shape[0]
    n_p = z.shape[0]
    n_m = z.shape[1]
    head = n_m - 1
    q1 = work[0]
    q2 = work[1]
    r = work[2]
    rr = work[3]
    ubar = work[4]
    trial = np.empty(n_d, dtype=np.bool_)
    new_slack = np.empty(n_d, dtype=np.bool_)
    cdofs = np.empty((n_p, 4), dtype=np.int64)
    cvals = np.zeros((n_p, 4))
    n_cv = np.zeros(n_p, dtype=np.int64)
    elements = np.zeros(n_p, dtype=np.int64)
    static_height = np.zeros(n_p)
    z0 = np.zeros((n_p, n_m))
    h_head = np.zeros(n_p)
    gap0 = np.zeros(n_p)
    coupling = np.zeros((n_p, n_p))
    force = np.zeros(n_p)
    rp = np.zeros(n_m)
    qp1 = np.zeros(n_m)
    qp2 = np.zeros(n_m)

    for step in range(n_steps):
        k_step = int_state[0] + 1
        t = k_step * dt
        # Newmark predictors and the slack-independent right-hand side.
        for i in range(n):
            q1[i] = a0 * u[i] + a2 * v[i] + acc[i]
            q2[i] = a1 * u[i] + v[i]
        band_symmetric_matvec2(mass_band, q1, damping_band, q2, r)
        # Pantographs: response without contact force, and to a unit contact force on the head.
        for p in range(n_p):
            for j in range(n_m):
                qp1[j] = a0 * z[p, j] + a2 * zv[p, j] + za[p, j]
                qp2[j] = a1 * z[p, j] + zv[p, j]
            for j in range(n_m):
                s = p_static_force[j]
                for q in range(n_m):
                    s += p_mass[j, q] * qp1[q] + p_damping[j, q] * qp2[q]
                rp[j] = s
            rp[actuator_mass] += actuator_force_n[p]
            for j in range(n_m):
                s = 0.0
                for q in range(n_m):
                    s += p_effective_inverse[j, q] * rp[q]
                z0[p, j] = s
            h_head[p] = p_effective_inverse[head, head]
            x = start_x[p] + speed * t
            e, nv = _contact_shape(x, station_x, contact_dofs, is_beam, cdofs[p], cvals[p])
            n_cv[p] = nv
            elements[p] = e
            if nv == 0:
                static_height[p] = 0.0
            elif is_beam:
                static_height[p] = (
                    cvals[p, 0] * contact_height[e]
                    + cvals[p, 1] * contact_slope[e]
                    + cvals[p, 2] * contact_height[e + 1]
                    + cvals[p, 3] * contact_slope[e + 1]
                )
            else:
                static_height[p] = cvals[p, 0] * contact_height[e] + cvals[p, 1] * contact_height[e + 1]

        for d in range(n_d):
            trial[d] = slack[d]
        converged = False
        iterations = 0
        while iterations < MAX_SLACK_ITERATIONS:
            iterations += 1
            # Factor for the trial slack set if the current factor is for another set.
            same = int_state[1] == 1
            if same:
                for d in range(n_d):
                    if factor_slack[d] != trial[d]:
                        same = False
                        break
            if not same:
                if not _refactor(s_taut, factor, trial, dropper_c, dropper_m, dropper_k, stiffness_factor):
                    int_state[1] = 0
                    return STATUS_NOT_POSITIVE_DEFINITE
                for d in range(n_d):
                    factor_slack[d] = trial[d]
                int_state[1] = 1
                diagnostics[DIAG_REFACTORISATIONS] += 1
                for p in range(n_p):
                    column_element[p] = -1
            # Right-hand side with the slack droppers' released tension and damping.
            for i in range(n):
                rr[i] = r[i]
            for d in range(n_d):
                if trial[d]:
                    c = dropper_c[d]
                    m = dropper_m[d]
                    f = dropper_t0[d] - beta_r * dropper_k[d] * (q2[m] - q2[c])
                    rr[m] += f
                    rr[c] -= f
            band_ldl_solve(factor, rr, ubar)
            # Wire response to unit contact forces, cached per element of each pantograph.
            for p in range(n_p):
                if column_element[p] != elements[p]:
                    # The new element's left node is the old one's right node: keep its columns.
                    half = n_cv[p] // 2
                    reuse = column_element[p] >= 0 and elements[p] == column_element[p] + 1
                    first = half if reuse else 0
                    unit = columns[p]
                    if reuse:
                        unit[:half, :] = unit[half : 2 * half, :]
                    unit[first : n_cv[p], :] = 0.0
                    for j in range(first, n_cv[p]):
                        if cdofs[p, j] >= 0:
                            unit[j, cdofs[p, j]] = 1.0
                    band_ldl_solve_many(factor, unit[first : n_cv[p]], unit[first : n_cv[p]])
                    column_element[p] = elements[p]
            # Contact: a small linear complementarity problem, solved exactly by projection.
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
            for p in range(n_p):
                force[p] = 0.0
            for _sweep in range(200):
                change = 0.0
                for p in range(n_p):
                    g = gap0[p]
                    for q in range(n_p):
                        if q != p:
                            g -= coupling[p, q] * force[q]
                    f = k_c * g / (1.0 + k_c * (h_head[p] + coupling[p, p]))
                    if f < 0.0:
                        f = 0.0
                    change = max(change, abs(f - force[p]))
                    force[p] = f
                if change < CONTACT_TOLERANCE_N:
                    break
            for p in range(n_p):
                for j in range(n_cv[p]):
                    fj = force[p] * cvals[p, j]
                    if fj != 0.0:
                        col = columns[p, j]
                        for i in range(n):
                            ubar[i] += fj * col[i]
            # Check every dropper: slack where its tension (elastic + damping) would be negative.
            n_changed = 0
            first_changed = -1
            for d in range(n_d):
                c = dropper_c[d]
                m = dropper_m[d]
                tension = dropper_t0[d] + dropper_k[d] * (stiffness_factor * (ubar[m] - ubar[c]) - beta_r * (q2[m] - q2[c]))
                new_slack[d] = tension < 0.0
                if new_slack[d] != trial[d]:
                    n_changed += 1
                    if first_changed < 0:
                        first_changed = d
            if n_changed == 0:
                converged = True
                break
            if iterations < MURTY_AFTER_ITERATIONS:
                for d in range(n_d):
                    trial[d] = new_slack[d]
            else:
                # Least-index rule (Murty): flip one dropper at a time; finite for this convex problem.
                trial[first_changed] = new_slack[first_changed]
        diagnostics[DIAG_SLACK_ITERATIONS] += iterations
        if iterations > diagnostics[DIAG_MAX_SLACK_ITERATIONS]:
            diagnostics[DIAG_MAX_SLACK_ITERATIONS] = iterations
        if not converged:
            diagnostics[DIAG_UNCONVERGED_STEPS] += 1

        # Newmark update of the catenary and the pantographs.
        finite = True
        for i in range(n):
            a_new = a0 * (ubar[i] - u[i]) - a2 * v[i] - acc[i]
            v[i] += 0.5 * dt * (acc[i] + a_new)
            acc[i] = a_new
            u[i] = ubar[i]
        for d in range(n_d):
            slack[d] = trial[d]
        for p in range(n_p):
            for j in range(n_m):
                z_new = z0[p, j] - p_effective_inverse[j, head] * force[p]
                a_new = a0 * (z_new - z[p, j]) - a2 * zv[p, j] - za[p, j]
                zv[p, j] += 0.5 * dt * (za[p, j] + a_new)
                za[p, j] = a_new
                z[p, j] = z_new
            contact_force_n[p] = force[p]
            force_out[p, step] = force[p]
            head_out[p, step] = z[p, head]
            if not np.isfinite(force[p]) or not np.isfinite(z[p, head]):
                finite = False
        for s in range(support_dofs.shape[0]):
            dof = support_dofs[s]
            uplift_out[s, step] = u[dof] if dof >= 0 else 0.0
        int_state[0] = k_step
        if not finite:
            return STATUS_NOT_FINITE
    return STATUS_OK
