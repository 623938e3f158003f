"""The modal (Craig-Bampton) pantograph-catenary time-stepping kernel, in numba.

Same step as :mod:`.exact` (implicit Newmark, exact slack droppers, implicit contact, N pantographs)
on the reduced coordinates of :mod:`pantogym.catenary.modal`: boundary DOFs b (every dropper and
steady-arm attachment point, physical) then fixed-interface modes q of the wire segments between
them. The modes have unit mass and stiffness lambda; mode j couples through mass only, with
coefficients m_j, to the boundary DOFs at its segment's ends. So S = K + a1 C + a0 M has

    S_bb (banded),   S_qq = d (diagonal),   S_qb = gamma m  (gamma = a0 + a1 alpha),

and S x = r is solved by eliminating the modes: the Schur complement
Sigma = S_bb - gamma^2 sum_j m_j m_j^T / d_j is banded on the boundary DOFs (precomputed with every
dropper taut; a slack dropper changes S_bb, hence Sigma, by its own stiffness exactly as in the full
model). The contact point's height is g^T x plus the segment's residual flexibility times the
contact force (the static response of the truncated modes).

The step itself is :func:`.common.advance_steps`; this module holds the reduced model's parts of
it. With several wires (one per pantograph, see ``pantograph_wire``) the element arrays have a
leading wire axis; the boundary DOFs of every wire come first, then the modes of every wire.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .banded import band_ldl_solve_four, band_symmetric_matvec2
from .common import advance_steps, newmark_advance
from .intrinsics import LANES, add, fma, lane, load_lanes, load_run, mul, neg, pack, splat, spread, store_lanes, store_run, sub, transpose


# The arithmetic of one mode, shared by the one-copy and the lockstep pass so that both round alike:
# written with the intrinsics' operations, which take float64 scalars (one mode) or Lanes (four
# modes of one copy, or one mode of four copies), and forceinline (no arrays, nothing counted).
@njit(cache=True, forceinline=True)
def _mode_coupling(four, m0, m1, m2, m3, v0, v1, v2, v3):
    """m_j^T v_b on the segment's boundary DOFs: two (a string's segment) or four (a beam's)."""
    coupled = fma(m0, v0, mul(m1, v1))
    if four:
        coupled = add(coupled, fma(m2, v2, mul(m3, v3)))
    return coupled


@njit(cache=True, forceinline=True)
def _mode_advance(r_j, coupled_u, q1_j, q2_j, gamma, inverse_d, c1, c2, a2, a3, a4, a5, plain):
    """Mode j's solve x = (r_j - gamma m_j^T u_b) / d_j and its new (q1, q2) (as common.newmark_advance)."""
    x = mul(fma(-gamma, coupled_u, r_j), inverse_d)
    if plain:  # average acceleration: two multiply-adds fewer, about 3 % of a step
        return x, sub(fma(c1, x, neg(mul(a2, q2_j))), q1_j), fma(c2, x, neg(q2_j))
    return x, sub(fma(c1, x, neg(mul(a2, q2_j))), mul(a3, q1_j)), fma(-a5, q1_j, fma(c2, x, neg(mul(a4, q2_j))))


@njit(cache=True, forceinline=True)
def _mode_rows(q1_j, q2_j, coupled_y, damping, alpha, gamma, inverse_d):
    """Mode j's row of the next right-hand side, and the weight w of its column on the boundary rows."""
    s = add(fma(damping, q2_j, q1_j), coupled_y)
    return s, fma(neg(mul(gamma, s)), inverse_d, fma(alpha, q2_j, q1_j))


@njit(cache=True, forceinline=True)
def _mode(advance, four, m0, m1, m2, m3, boundary_u, boundary_y, r_j, q1_j, q2_j, inverse_d, damping, coefficients, plain):
    """Mode j's step in :func:`_modes_pass`, on scalars (one mode) or lanes (four modes side by side):
    if ``advance``, its solve and new (q1, q2) (:func:`_mode_advance`), then its row of the next
    right-hand side and its column weight (:func:`_mode_rows`). Returns (x, q1, q2, s, w); x is
    ``r_j`` unless ``advance``. ``boundary_u``, ``boundary_y``: the segment's four boundary values
    of u and y (slots 2, 3 unused on a string's segment); ``coefficients`` = (alpha, gamma, c1, c2,
    a2, a3, a4, a5)."""
    alpha, gamma, c1, c2, a2, a3, a4, a5 = coefficients
    x = r_j
    if advance:
        coupled_u = _mode_coupling(four, m0, m1, m2, m3, *boundary_u)
        x, q1_j, q2_j = _mode_advance(r_j, coupled_u, q1_j, q2_j, gamma, inverse_d, c1, c2, a2, a3, a4, a5, plain)
    coupled_y = _mode_coupling(four, m0, m1, m2, m3, *boundary_y)
    s, w = _mode_rows(q1_j, q2_j, coupled_y, damping, alpha, gamma, inverse_d)
    return x, q1_j, q2_j, s, w


# forceinline: inlined into _advance_catenary, which then calls nothing (see the docstring of .common)
@njit(cache=True, forceinline=True)
def _modes_pass(
    advance, u, q1, q2, alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, mode_damping, mode_inverse_d, segment_start,
    segment_dof,
    mode_mass, y_b, base_b, r_q,
):  # fmt: skip
    """One pass over the modes, segment by segment, four modes at a time in lanes (boundary values
    and column sums stay in registers).

    If ``advance``: first solve each mode's row, d_j u_j = r_q_j - gamma m_j^T u_b (the boundary
    DOFs already at the new time), and move its state on (as common.newmark_advance). Then, for
    the next step, the state's part of the right-hand side M q1 + C q2 with the modes eliminated
    from the boundary rows: r_q (mode rows) and base_b = r_b - gamma M_bq D^-1 r_q. Mode j's row is
    q1_j + (alpha + beta lambda_j) q2_j + m_j^T (q1_b + alpha q2_b); its column adds
    m_j (q1_j + alpha q2_j) to the boundary rows.

    A segment's modes are independent of one another but for the column sums, so four of them
    share one set of lane operations (:func:`_mode`, the arithmetic of one mode), the leftover
    modes of a segment (its count modulo four) go one by one through the same function, and the
    column sums take the modes in their order, one multiply-add each, as one mode after another
    would: the results are the same to the bit, in 1.7-1.9 times less time (docs/performance.md).
    The sums of a segment's four boundary slots are one vector, a slot a lane, so a mode's four
    multiply-adds are one (its coupling masses, a column of ``mode_mass``, come from transposing
    four modes' rows in registers).

    The fused multiply-adds (here and in the boundary matvec) are written out with
    :func:`.intrinsics.fma`. Left to LLVM's contraction, which products it fuses depends on the
    compiled form, and the copies of :func:`modes_pass_lockstep` would round otherwise than one
    copy alone. These are the products the contraction had fused in the simulator's kernel, so the
    results stayed the same to the bit.
    """
    n_b = base_b.shape[0]
    plain = a3 == 1.0 and a4 == 1.0 and a5 == 0.0
    coefficients = (alpha, gamma, c1, c2, a2, a3, a4, a5)
    band_symmetric_matvec2(mass_band, q1[:n_b], damping_band, q2[:n_b], base_b, True)
    for i in range(n_b):
        y_b[i] = fma(alpha, q2[i], q1[i])
    # rows of the (4, n_q) coupling masses; a string's rows 2, 3 are zeros (catenary.modal.segment_layout)
    mass0, mass1, mass2, mass3 = mode_mass[0], mode_mass[1], mode_mass[2], mode_mass[3]
    # Unsigned indices: numba wraps a negative signed index around, a test and an add per access
    # that LLVM keeps for indices read from arrays (the segment's DOFs and mode range); unsigned,
    # the inner loop is 40 instructions instead of 85, the same arithmetic. (uint64 with int64 is
    # float64 in numba, so every index here is uint64.)
    n_b_u, four_modes = np.uint64(n_b), np.uint64(LANES)
    for k in range(segment_dof.shape[0]):
        # a string's segment couples to two boundary DOFs, a beam's to four (slots 2, 3: rotations);
        # the branch is the same for the whole segment, whose loops LLVM compiles twice
        four = segment_dof[k, 2] >= 0
        d0, d1 = np.uint64(segment_dof[k, 0]), np.uint64(segment_dof[k, 1])
        d2 = d3 = d0
        if four:
            d2, d3 = np.uint64(segment_dof[k, 2]), np.uint64(segment_dof[k, 3])
            boundary_u, boundary_y = (u[d0], u[d1], u[d2], u[d3]), (y_b[d0], y_b[d1], y_b[d2], y_b[d3])
        else:
            boundary_u, boundary_y = (u[d0], u[d1], 0.0, 0.0), (y_b[d0], y_b[d1], 0.0, 0.0)
        sums = splat(0.0)  # the column sums on the segment's boundary slots 0-3, a slot a lane
        first, end = np.uint64(segment_start[k]), np.uint64(segment_start[k + 1])
        whole_end = first + (end - first) // four_modes * four_modes
        for j in range(first, whole_end, four_modes):  # modes j .. j + 3, a mode a lane
            i = n_b_u + j
            m0, m1, m2, m3 = load_run(mass0, j), load_run(mass1, j), load_run(mass2, j), load_run(mass3, j)
            x, q1_j, q2_j, s, w = _mode(
                advance, four, m0, m1, m2, m3, boundary_u, boundary_y, load_run(r_q, j), load_run(q1, i), load_run(q2, i),
                load_run(mode_inverse_d, j), load_run(mode_damping, j), coefficients, plain,
            )  # fmt: skip
            if advance:
                store_run(q1, i, q1_j)
                store_run(q2, i, q2_j)
                store_run(u, i, x)
            store_run(r_q, j, s)
            column0, column1, column2, column3 = transpose(m0, m1, m2, m3)  # mode j + t's four masses
            sums = fma(column0, spread(w, 0), sums)
            sums = fma(column1, spread(w, 1), sums)
            sums = fma(column2, spread(w, 2), sums)
            sums = fma(column3, spread(w, 3), sums)
        for j in range(whole_end, end):  # the segment's last modes, one by one
            i = n_b_u + j
            m0, m1, m2, m3 = mass0[j], mass1[j], mass2[j], mass3[j]
            x, q1_j, q2_j, s, w = _mode(
                advance, four, m0, m1, m2, m3, boundary_u, boundary_y, r_q[j], q1[i], q2[i], mode_inverse_d[j], mode_damping[j],
                coefficients, plain,
            )  # fmt: skip
            if advance:
                q1[i] = q1_j
                q2[i] = q2_j
                u[i] = x
            r_q[j] = s
            sums = fma(pack(m0, m1, m2, m3), w, sums)
        base_b[d0] += lane(sums, 0)
        base_b[d1] += lane(sums, 1)
        if four:
            base_b[d2] += lane(sums, 2)
            base_b[d3] += lane(sums, 3)


@njit(cache=True)
def modes_pass_lockstep(
    alpha, gamma, c1, c2, a2, a3, a4, a5, mode_damping, mode_inverse_d, segment_start, segment_dof, mode_mass, u_b, y_b, base_b, u_q, q1_q,
    q2_q, r_q,
):  # fmt: skip
    """The advancing mode pass of :func:`_modes_pass` for N copies of one model in lockstep, the
    copy axis innermost (issue 16's batch kernel, its dominant phase; the environments do not use
    it, as docs/performance.md tells), four copies at a time in one vector register each
    (``intrinsics.Lanes``).

    Per copy c (column c of every array; N a multiple of ``intrinsics.LANES``, pad with copies of
    a live column): the boundary DOFs at the new time ``u_b`` (n_b, N), y_b = q1_b + alpha q2_b
    (n_b, N), ``base_b`` (n_b, N) holding M q1_b + C q2_b on entry and the next step's boundary
    right-hand side on return; the modes' ``u_q``, ``q1_q``, ``q2_q`` and rows ``r_q`` (n_q, N),
    moved on in place. Every copy's arithmetic is _modes_pass's, the same functions
    (:func:`_mode_coupling`, :func:`_mode_advance`, :func:`_mode_rows`) on lanes instead of
    scalars, so a copy's result is the same to the bit (tests/test_lockstep.py). Each mode's
    coefficients are read once per four copies, and each block of four keeps its boundary values and
    column sums in registers, as one copy's pass does.
    """
    n_copies = u_b.shape[1]
    if n_copies % LANES != 0:
        raise ValueError("modes_pass_lockstep: the number of copies (the arrays' last axis) must be a multiple of intrinsics.LANES")
    n_q = mode_inverse_d.shape[0]
    for modes in (u_q, q1_q, q2_q, r_q):  # the lanes' loads and stores are unchecked
        if modes.shape[0] != n_q or modes.shape[1] != n_copies:
            raise ValueError("modes_pass_lockstep: u_q, q1_q, q2_q and r_q must be (n_modes, N)")
    for boundary in (y_b, base_b):
        if boundary.shape[0] != u_b.shape[0] or boundary.shape[1] != n_copies:
            raise ValueError("modes_pass_lockstep: u_b, y_b and base_b must be (n_boundary, N)")
    plain = a3 == 1.0 and a4 == 1.0 and a5 == 0.0
    zero = splat(0.0)
    for k in range(segment_dof.shape[0]):
        four = segment_dof[k, 2] >= 0
        d0, d1 = np.uint64(segment_dof[k, 0]), np.uint64(segment_dof[k, 1])
        d2 = d3 = d0
        if four:
            d2, d3 = np.uint64(segment_dof[k, 2]), np.uint64(segment_dof[k, 3])
        for c in range(np.uint64(0), np.uint64(n_copies), np.uint64(LANES)):
            u0, u1, y0, y1 = load_lanes(u_b, d0, c), load_lanes(u_b, d1, c), load_lanes(y_b, d0, c), load_lanes(y_b, d1, c)
            u2 = u3 = y2 = y3 = zero
            if four:
                u2, u3, y2, y3 = load_lanes(u_b, d2, c), load_lanes(u_b, d3, c), load_lanes(y_b, d2, c), load_lanes(y_b, d3, c)
            w0 = w1 = w2 = w3 = zero
            for j in range(np.uint64(segment_start[k]), np.uint64(segment_start[k + 1])):
                m0, m1, m2, m3 = mode_mass[0, j], mode_mass[1, j], 0.0, 0.0
                if four:
                    m2, m3 = mode_mass[2, j], mode_mass[3, j]
                coupled_u = _mode_coupling(four, m0, m1, m2, m3, u0, u1, u2, u3)
                coupled_y = _mode_coupling(four, m0, m1, m2, m3, y0, y1, y2, y3)
                inverse_d = mode_inverse_d[j]
                x, q1_j, q2_j = _mode_advance(
                    load_lanes(r_q, j, c), coupled_u, load_lanes(q1_q, j, c), load_lanes(q2_q, j, c), gamma, inverse_d, c1, c2, a2, a3,
                    a4, a5, plain,
                )  # fmt: skip
                store_lanes(q1_q, j, c, q1_j)
                store_lanes(q2_q, j, c, q2_j)
                store_lanes(u_q, j, c, x)
                s, w = _mode_rows(q1_j, q2_j, coupled_y, mode_damping[j], alpha, gamma, inverse_d)
                store_lanes(r_q, j, c, s)
                w0 = fma(m0, w, w0)
                w1 = fma(m1, w, w1)
                if four:
                    w2 = fma(m2, w, w2)
                    w3 = fma(m3, w, w3)
            store_lanes(base_b, d0, c, add(load_lanes(base_b, d0, c), w0))
            store_lanes(base_b, d1, c, add(load_lanes(base_b, d1, c), w1))
            if four:
                store_lanes(base_b, d2, c, add(load_lanes(base_b, d2, c), w2))
                store_lanes(base_b, d3, c, add(load_lanes(base_b, d3, c), w3))


@njit(cache=True)
def _arrays(model, work, state, contact, step_arrays, coefficients):
    """The model's part once per call (see common.advance_steps): the state's right-hand side,
    base_b and r_q, made if ``work`` does not hold it yet (``int_state[2]``: the steps keep it up
    to date), and the arrays of each step part, in its argument order. From the model's own work
    arrays (``work[2]``): per pantograph, the response to a unit contact force on the boundary
    response_b, the contact point's reduced shape on its segment's boundary DOFs g_b (n_p, 4) and
    modes g_q (n_p, n_modes max), its residual flexibility (n_p,), and a (4,) scratch rho; the
    views of ``work[0]``: the state's right-hand side on the boundary base_b, the solution ubar_b,
    the mode rows r_q, scratch y_b."""
    (
        mass_band, damping_band, mode_damping, mode_inverse_d, segment_start, segment_dof, mode_mass, element_segment,
        element_boundary_dof, element_boundary_shape, element_mode_start, element_mode_count, element_mode_shape, element_residual,
    ) = model  # fmt: skip
    rows, (response_b, g_b, g_q, residual, rho) = work[0], work[2]
    u, q1, q2, factor, columns, column_segment, int_state = state[0], state[1], state[2], state[4], state[6], state[7], state[8]
    z0, gap0, coupling, force = step_arrays
    wires, elements, n_shape, _, shape, static_height = contact
    n_p, n_b = response_b.shape
    n_q = rows.shape[1] - n_b
    base_b, ubar_b, r_q, y_b = rows[0, :n_b], rows[2, :n_b], rows[3, :n_q], rows[4, :n_b]
    alpha, gamma = coefficients[4], coefficients[6]
    a2, a3, a4, a5, c1, c2 = coefficients[3], coefficients[8], coefficients[9], coefficients[10], coefficients[11], coefficients[12]
    if int_state[2] == 0:  # the state's right-hand side, kept from step to step in ``work``
        _modes_pass(
            False, u, q1, q2, alpha, gamma, c1, c2, a2, a3, a4, a5, mass_band, damping_band, mode_damping, mode_inverse_d,
            segment_start, segment_dof, mode_mass, y_b, base_b, r_q,
        )  # fmt: skip
        int_state[2] = 1
    begin = (
        element_boundary_shape, element_mode_count, element_mode_shape, element_residual, wires, elements, n_shape, shape, g_b, g_q,
        residual,
    )  # fmt: skip
    columns_arrays = (factor, columns, column_segment, wires, elements, n_shape, element_segment, element_boundary_dof)
    responses = (
        coefficients, mode_inverse_d, mode_mass, element_boundary_dof, element_mode_start, element_mode_count, wires, elements,
        n_shape, static_height, g_b, g_q, residual, rho, ubar_b, r_q, response_b, columns, z0, gap0, coupling,
    )  # fmt: skip
    modes = (mass_band, damping_band, mode_damping, mode_inverse_d, segment_start, segment_dof, mode_mass)
    advance = (
        (coefficients,) + modes
        + (element_mode_start, element_mode_count, wires, elements, n_shape, g_q, base_b, ubar_b, r_q, y_b, u, q1, q2, force)
    )  # fmt: skip
    return r_q, begin, columns_arrays, responses, (response_b, ubar_b, force), advance


@njit(cache=True)
def _begin_step(
    element_boundary_shape, element_mode_count, element_mode_shape, element_residual, wires, elements, n_shape, shape, g_b, g_q,
    residual,
):  # fmt: skip
    """At the contact points: the reduced shape g and the residual flexibility. (The right-hand side
    is the one the last step left in ``work``, to which the skeleton adds the wire loads.)"""
    for p in range(wires.shape[0]):
        for c in range(g_b.shape[1]):
            g_b[p, c] = 0.0
        for j in range(g_q.shape[1]):
            g_q[p, j] = 0.0
        residual[p] = 0.0
        nv = n_shape[p]
        if nv == 0:
            continue
        w, e = wires[p], elements[p]
        for a in range(nv):
            for c in range(4):
                g_b[p, c] += shape[p, a] * element_boundary_shape[w, e, a, c]
            for j in range(element_mode_count[w, e]):
                g_q[p, j] += shape[p, a] * element_mode_shape[w, e, a, j]
            for a_ in range(nv):
                residual[p] += shape[p, a] * element_residual[w, e, a, a_] * shape[p, a_]


@njit(cache=True)
def _update_columns(factor, columns, column_segment, wires, elements, n_shape, element_segment, element_boundary_dof):
    """Sigma^-1 at the boundary DOFs of each pantograph's segment into ``columns`` where
    ``column_segment`` is not that segment."""
    for p in range(n_shape.shape[0]):
        if n_shape[p] == 0:
            continue
        w, e = wires[p], elements[p]
        segment = element_segment[w, e]
        if column_segment[p] != segment:
            unit = columns[p]
            unit[:, :] = 0.0
            for c in range(4):
                b = element_boundary_dof[w, e, c]
                if b >= 0:
                    unit[b, c] = 1.0
            band_ldl_solve_four(factor, unit)  # the four columns at once, each as a solve of its own
            column_segment[p] = segment


@njit(cache=True)
def _contact_responses(
    coefficients, mode_inverse_d, mode_mass, element_boundary_dof, element_mode_start, element_mode_count, wires, elements, n_shape,
    static_height, g_b, g_q, residual, rho, ubar_b, r_q, response_b, columns, z0, gap0, coupling,
):  # fmt: skip
    """The boundary response to a unit contact force of each pantograph, z_b = Sigma^-1 rho (into
    ``response_b``; ``columns`` holds Sigma^-1 at its segment's boundary DOFs), and the gaps and
    compliances at the contact points: they need the modes of their segments only."""
    gamma = coefficients[6]
    n_b = response_b.shape[1]
    n_p, head = z0.shape[0], z0.shape[1] - 1
    for p in range(n_p):
        for i in range(n_b):
            response_b[p, i] = 0.0
        if n_shape[p] == 0:
            continue
        w, e = wires[p], elements[p]
        start = element_mode_start[w, e] - n_b
        for c in range(4):
            rho[c] = g_b[p, c]
        # a segment's modes couple to its boundary DOFs in the element's slot order (mode_mass[c])
        for j in range(element_mode_count[w, e]):
            t_j = gamma * g_q[p, j] * mode_inverse_d[start + j]
            for c in range(4):
                if element_boundary_dof[w, e, c] >= 0:
                    rho[c] -= t_j * mode_mass[c, start + j]
        for c in range(4):
            if element_boundary_dof[w, e, c] >= 0 and rho[c] != 0.0:
                for i in range(n_b):
                    response_b[p, i] += rho[c] * columns[p, i, c]
    for p in range(n_p):
        if n_shape[p] == 0:
            gap0[p] = z0[p, head] - static_height[p]
            coupling[p, :] = 0.0
            continue
        w, e = wires[p], elements[p]
        start = element_mode_start[w, e] - n_b
        s_w = 0.0
        for c in range(4):
            b = element_boundary_dof[w, e, c]
            if b >= 0:
                s_w += g_b[p, c] * ubar_b[b]
        for q in range(n_p):
            s = 0.0
            for c in range(4):
                b = element_boundary_dof[w, e, c]
                if b >= 0:
                    s += g_b[p, c] * response_b[q, b]
            coupling[p, q] = s
        for j in range(element_mode_count[w, e]):
            jj = start + j
            mb = 0.0
            for c in range(4):
                b = element_boundary_dof[w, e, c]
                if b >= 0:
                    mb += mode_mass[c, jj] * ubar_b[b]
            s_w += g_q[p, j] * (r_q[jj] - gamma * mb) * mode_inverse_d[jj]
            for q in range(n_p):
                mz = 0.0
                for c in range(4):
                    b = element_boundary_dof[w, e, c]
                    if b >= 0:
                        mz += mode_mass[c, jj] * response_b[q, b]
                own = g_q[p, j] if q == p else 0.0
                coupling[p, q] += g_q[p, j] * (own - gamma * mz) * mode_inverse_d[jj]
        coupling[p, p] += residual[p]
        gap0[p] = z0[p, head] - static_height[p] - s_w


@njit(cache=True)
def _add_contact_responses(response_b, ubar_b, force):
    """The contact forces' response on the boundary DOFs, sum_p F_p z_b,p, into the solution ``ubar_b`` (work row 2).

    Pantograph by pantograph, each a streaming loop over the DOFs that LLVM vectorises (with the
    pantographs innermost it ran 0.76 us for 400 DOFs, against 0.06); each DOF still adds the
    pantographs in their order, so the sums are the same to the bit."""
    for p in range(force.shape[0]):
        f = force[p]
        response = response_b[p]
        for i in range(ubar_b.shape[0]):
            ubar_b[i] += f * response[i]


@njit(cache=True)
def _advance_catenary(
    coefficients, boundary_mass_band, boundary_damping_band, mode_damping, mode_inverse_d, segment_start, segment_dof, mode_mass,
    element_mode_start, element_mode_count, wires, elements, n_shape, g_q, base_b, ubar_b, r_q, y_b, u, q1, q2, force,
):  # fmt: skip
    """The modes, once: S_qq u_q = r_q + sum_p F_p g_q - S_qb u_b; then the new state and the next
    step's right-hand side (it depends on the state only), in one pass over the modes."""
    alpha, gamma = coefficients[4], coefficients[6]
    a2, a3, a4, a5, c1, c2 = coefficients[3], coefficients[8], coefficients[9], coefficients[10], coefficients[11], coefficients[12]
    n_b = ubar_b.shape[0]
    for p in range(force.shape[0]):
        if n_shape[p] > 0 and force[p] != 0.0:
            w, e = wires[p], elements[p]
            start = element_mode_start[w, e] - n_b
            for j in range(element_mode_count[w, e]):
                r_q[start + j] += force[p] * g_q[p, j]
    newmark_advance(u, q1, q2, ubar_b, c1, c2, a2, a3, a4, a5, 0, n_b)
    _modes_pass(
        True, u, q1, q2, alpha, gamma, c1, c2, a2, a3, a4, a5, boundary_mass_band, boundary_damping_band, mode_damping, mode_inverse_d,
        segment_start, segment_dof, mode_mass, y_b, base_b, r_q,
    )  # fmt: skip


@njit(cache=True)
def advance_modal(n_steps, actuator_force_n, state, params, work, out, diagnostics):
    """Advance ``n_steps`` physics steps of the reduced model (:func:`.common.advance_steps`, whose
    docstring describes the arguments); returns a STATUS_* code.

    The reduced model's parts: u, q1, q2 (n,) hold the boundary DOFs (n_b) then the modes; ``taut``
    is Sigma with every dropper taut (n_b); ``params[-1]`` = (boundary mass band, boundary damping
    band, mode damping alpha + beta lambda_j (n_q,), 1 / d_j (n_q,), segment_start (n_seg + 1,),
    segment_dof (n_seg, 4), mode_mass (4, n_q), element_segment (n_w, n_e), element_boundary_dof
    (n_w, n_e, 4), element_boundary_shape (n_w, n_e, 4, 4), element_mode_start (n_w, n_e) (state
    index of the element's segment's first mode), element_mode_count (n_w, n_e),
    element_mode_shape (n_w, n_e, 4, n_modes max), element_residual (n_w, n_e, 4, 4)); the
    element arrays per wire, on the grid ``station_x``; the wire loads' rows are over the boundary
    DOFs (modes eliminated) then the modes. ``work`` = (rows (5, n), the step's scratch, (response_b
    (n_p, n_b), g_b (n_p, 4), g_q (n_p, n_modes max), residual (n_p,), rho (4,))): rows 0-2 as in
    advance_steps (the right-hand side kept from step to step: ``int_state[2]`` is 1 once it is
    there), row 3 the mode rows r_q, row 4 scratch; ``response_b`` the response to a unit contact
    force on the boundary DOFs (see :func:`_arrays` for the rest). ``columns`` (n_p, n_b, 4) cache Sigma^-1 at the boundary DOFs of each
    pantograph's segment, ``column_key`` (n_p,) that segment.
    """
    return advance_steps(
        _arrays, _begin_step, _update_columns, _contact_responses, _add_contact_responses, _advance_catenary,
        n_steps, actuator_force_n, state, params, work, out, diagnostics,
    )  # fmt: skip
