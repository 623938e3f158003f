"""The step shared by the exact and modal time-stepping kernels (numba, pure functions on arrays).

Both kernels advance M a + C v + K u = f with implicit Newmark: by default average acceleration
(beta = 1/4, gamma = 1/2, second order, no numerical damping), or its dissipative member
gamma = 1/2 + alpha_N, beta = (1 + alpha_N)^2 / 4 (alpha_N > 0: first order, the highest
frequencies damped; see :func:`newmark_coefficients`). With a0 = 1/(beta dt^2),
a1 = gamma/(beta dt), a2 = 1/(beta dt), the step solves S u+ = M q1 + C q2 + f with
S = K + a1 C + a0 M, q1 = a0 u + a2 v + a3 a and q2 = a1 u + a4 v + a5 a (average acceleration:
a0 = 4/dt^2, a1 = 2/dt, a2 = 4/dt, a3 = a4 = 1, a5 = 0).

:func:`advance_steps` is the one step skeleton: predict the pantographs, find the contact points,
iterate on the slack-dropper set (factor, solve, contact forces, check the droppers), move the
catenary and the pantographs on, record. What differs between the catenary models (the
right-hand side, the wire's response at the contact points, the state update) it takes as njit
functions, the model's *parts* (see :mod:`.exact`, :mod:`.modal`): ``model_arrays`` picks, once
per call, the arrays each step part works on (a tuple per part, in the part's argument order),
and the step parts ``begin_step``, ``update_columns``, ``contact_responses``,
``add_contact_responses`` and ``advance_catenary`` get them at every step as plain array
arguments (``part(*its_arrays)``). The skeleton is inlined into each model's kernel (numba IR),
so the parts are direct calls of compiled functions, cached with the kernel.

Why this shape: numba counts the references of every array bound to a variable (an atomic add
on the array's memory information, and another when the variable dies), and a function's array
arguments are bound on entry. Its reference-count pruning removes such a pair only where nothing
can leave the function between the two. So a step part must not unpack tuples (every array of
the tuple would be counted, at every step), must not be inlined by numba itself
(``inline="always"`` binds its parameters to new variables: the same) and must not call a
function that may raise (the way out of the call keeps its arguments' counts): the helpers the
parts call are inlined by LLVM (``forceinline``: :func:`newmark_advance`, ``modal._modes_pass``),
the wire loads are the skeleton's, and only ``update_columns``, which solves, keeps its few
counts. Each part's arrays are picked once per call and passed on unpacked (``part(*arrays)``
and no other argument: a mixed call builds a new tuple, counted again). Done otherwise, some 150
atomic operations a step cost about 10 % of a modal step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .banded import band_ldl, band_ldl_solve

STATUS_OK = 0
STATUS_NOT_FINITE = 1
STATUS_NOT_POSITIVE_DEFINITE = 2
STATUS_PAST_END = 3  # the real-time step (kernels.control.advance_realtime): the pass would leave the section

# diagnostics[i]
DIAG_REFACTORISATIONS = 0
DIAG_SLACK_ITERATIONS = 1
DIAG_UNCONVERGED_STEPS = 2
DIAG_MAX_SLACK_ITERATIONS = 3

MAX_SLACK_ITERATIONS = 200
# The real-time step's bound [A]: Murty's one-at-a-time rule starts after MURTY_AFTER_ITERATIONS,
# and no step of the default case at 320 km/h (nominal disturbances) needed more than 3 (docs/performance.md).
REALTIME_SLACK_ITERATIONS = 8
MURTY_AFTER_ITERATIONS = 8
CONTACT_TOLERANCE_N = 1e-9


@njit(cache=True)
def newmark_coefficients(dt, newmark_gamma):
    """Newmark's coefficients for the step ``dt`` (s) and gamma = ``newmark_gamma`` (>= 1/2), with
    beta = (gamma + 1/2)^2 / 4 (the dissipative family; gamma = 1/2: average acceleration): (a0,
    a1, a2, a3, a4, a5, c1, c2), the last two the new state's weights in q1+ = c1 u+ - a2 q2 - a3 q1
    and q2+ = c2 u+ - a4 q2 - a5 q1 (:func:`newmark_advance`).

    Written so that gamma = 1/2 gives exactly the average-acceleration values (every factor of 1/4
    or 1/16 scales by a power of two): a0 = 4/dt^2, c1 = 4 a0, c2 = 2 a1.
    """
    beta = 0.25 * (newmark_gamma + 0.5) ** 2
    a0 = 1.0 / (beta * (dt * dt))
    a1 = newmark_gamma / (beta * dt)
    a2 = 1.0 / (beta * dt)
    a3 = 0.5 / beta - 1.0
    a4 = newmark_gamma / beta - 1.0
    a5 = dt * (0.5 * newmark_gamma / beta - 1.0)
    c1 = (0.5 + newmark_gamma) / (beta * beta * (dt * dt))
    c2 = (newmark_gamma * newmark_gamma + 0.5 * newmark_gamma - beta) / (beta * beta * dt)
    return a0, a1, a2, a3, a4, a5, c1, c2


@njit(cache=True)
def contact_shape(x, station_x, contact_dofs, w, is_beam, dofs_out, values_out, p):
    """Element of x on wire ``w`` and the contact wire's shape functions there, into row ``p`` of
    ``dofs_out``/``values_out``; returns (element, n_values). Indexed in place, not through views of
    the wire's arrays: a view costs a reference count, at every step.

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
        dofs_out[p, 0] = contact_dofs[w, e, 0]
        dofs_out[p, 1] = contact_dofs[w, e, 1]
        dofs_out[p, 2] = contact_dofs[w, e + 1, 0]
        dofs_out[p, 3] = contact_dofs[w, e + 1, 1]
        values_out[p, 0] = 1.0 - 3.0 * xi * xi + 2.0 * xi**3
        values_out[p, 1] = h * (xi - 2.0 * xi * xi + xi**3)
        values_out[p, 2] = 3.0 * xi * xi - 2.0 * xi**3
        values_out[p, 3] = h * (xi**3 - xi * xi)
        return e, 4
    dofs_out[p, 0] = contact_dofs[w, e, 0]
    dofs_out[p, 1] = contact_dofs[w, e + 1, 0]
    values_out[p, 0] = 1.0 - xi
    values_out[p, 1] = xi
    return e, 2


@njit(cache=True)
def static_height_at(e, nv, values, p, contact_height, contact_slope, w, is_beam):
    """Static height of wire ``w`` at a point with the shape-function values ``values[p]`` of
    :func:`contact_shape`."""
    if nv == 0:
        return 0.0
    if is_beam:
        return (
            values[p, 0] * contact_height[w, e]
            + values[p, 1] * contact_slope[w, e]
            + values[p, 2] * contact_height[w, e + 1]
            + values[p, 3] * contact_slope[w, e + 1]
        )
    return values[p, 0] * contact_height[w, e] + values[p, 1] * contact_height[w, e + 1]


@njit(cache=True)
def factor_matches(factor_valid, factor_slack, trial):
    """Whether the current factor was made for the slack set ``trial``."""
    if not factor_valid:
        return False
    for d in range(trial.shape[0]):
        if factor_slack[d] != trial[d]:
            return False
    return True


@njit(cache=True)
def ensure_factor(int_state, factor_slack, trial, s_taut, factor, dropper_c, dropper_m, dropper_k, stiffness_factor, diagnostics, pivots):
    """Make ``factor`` the factor for the slack set ``trial``; returns (positive definite, refactored).

    ``int_state[1]`` is 1 while ``factor`` holds the factor of ``factor_slack``.
    """
    if factor_matches(int_state[1] == 1, factor_slack, trial):
        return True, False
    if not refactor_for_slack(s_taut, factor, trial, dropper_c, dropper_m, dropper_k, stiffness_factor, pivots):
        int_state[1] = 0
        return False, True
    factor_slack[:] = trial
    int_state[1] = 1
    diagnostics[DIAG_REFACTORISATIONS] += 1
    return True, True


@njit(cache=True)
def count_iterations(diagnostics, iterations, converged):
    """Solver counters of one step."""
    diagnostics[DIAG_SLACK_ITERATIONS] += iterations
    diagnostics[DIAG_MAX_SLACK_ITERATIONS] = max(diagnostics[DIAG_MAX_SLACK_ITERATIONS], iterations)
    if not converged:
        diagnostics[DIAG_UNCONVERGED_STEPS] += 1


@njit(cache=True)
def record_step(step, force, z, u, support_dofs, contact_force_n, force_out, head_out, uplift_out):
    """Outputs of one step: contact forces, head heights, contact-wire uplift at the supports."""
    head = z.shape[1] - 1
    for p in range(force.shape[0]):
        contact_force_n[p] = force[p]
        force_out[p, step] = force[p]
        head_out[p, step] = z[p, head]
    for s in range(support_dofs.shape[0]):
        dof = support_dofs[s]
        uplift_out[s, step] = u[dof] if dof >= 0 else 0.0


@njit(cache=True)
def refactor_for_slack(s_taut, factor, slack, dropper_c, dropper_m, dropper_k, stiffness_factor, pivots):
    """Factor S for a slack set: S_taut without the slack droppers' stiffness and damping (``pivots``: scratch, n)."""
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
    return band_ldl(factor, pivots)


@njit(cache=True)
def add_slack_forces(rhs, trial, dropper_c, dropper_m, dropper_k, dropper_t0, beta_r, q2):
    """Slack droppers release their static tension and drop out of the damping term of the RHS."""
    for d in range(trial.shape[0]):
        if trial[d]:
            c = np.uint64(dropper_c[d])  # unsigned: no negative-index wraparound (see modal._modes_pass)
            m = np.uint64(dropper_m[d])
            f = dropper_t0[d] - beta_r * dropper_k[d] * (q2[m] - q2[c])
            rhs[m] += f
            rhs[c] -= f


@njit(cache=True)
def check_droppers(u_new, q2, dropper_c, dropper_m, dropper_k, dropper_t0, stiffness_factor, beta_r, trial, new_slack, iterations):
    """Check every dropper against a solution; update ``trial``; return True if it was consistent.

    A dropper is slack where its tension, elastic plus damping, would be negative. Inconsistent
    droppers all flip at first; after a few rounds only the first one does (Murty's least-index
    rule, which cannot cycle on this convex problem).
    """
    first_changed = -1
    for d in range(trial.shape[0]):
        c = np.uint64(dropper_c[d])  # unsigned: no negative-index wraparound (see modal._modes_pass)
        m = np.uint64(dropper_m[d])
        tension = dropper_t0[d] + dropper_k[d] * (stiffness_factor * (u_new[m] - u_new[c]) - beta_r * (q2[m] - q2[c]))
        new_slack[d] = tension < 0.0
        if new_slack[d] != trial[d] and first_changed < 0:
            first_changed = d
    if first_changed < 0:
        return True
    if iterations < MURTY_AFTER_ITERATIONS:
        for d in range(trial.shape[0]):
            trial[d] = new_slack[d]
    else:
        trial[first_changed] = new_slack[first_changed]
    return False


@njit(cache=True)
def predict_pantographs(
    z, zv, za, p_mass, p_damping, p_effective_inverse, p_static_force, actuator_mass, actuator_force_n, pantograph_load, k_step,
    a0, a1, a2, a3, a4, a5, z0, rp,
):  # fmt: skip
    """Pantograph positions at the new time without contact force (``z0``, per pantograph; ``rp``
    (n_m,): scratch).

    ``pantograph_load`` (n_t, n_p, n_m): disturbance forces on the masses at each step (row
    ``k_step``, the new time), or an array with no rows: none.
    """
    n_p, n_m = z.shape
    loaded = pantograph_load.shape[0] > 0
    for p in range(n_p):
        for j in range(n_m):
            s = p_static_force[j]
            if loaded:
                s += pantograph_load[k_step, p, j]
            for q in range(n_m):
                s += p_mass[j, q] * (a0 * z[p, q] + a2 * zv[p, q] + a3 * za[p, q]) + p_damping[j, q] * (
                    a1 * z[p, q] + a4 * zv[p, q] + a5 * za[p, q]
                )
            rp[j] = s
        rp[actuator_mass] += actuator_force_n[p]
        for j in range(n_m):
            s = 0.0
            for q in range(n_m):
                s += p_effective_inverse[j, q] * rp[q]
            z0[p, j] = s


@njit(cache=True)
def solve_contact(gap0, coupling, head_compliance, k_c, force):
    """Contact forces F_p = k_c max(0, gap0_p - head_compliance_p F_p - sum_q coupling_pq F_q).

    ``coupling`` holds the wire's compliance between contact points (m/N). A linear
    complementarity problem with a symmetric positive definite matrix, solved by projected
    Gauss-Seidel to 1e-9 N (one sweep is exact for one pantograph). ``k_c = inf`` is the
    constraint contact, the problem's limit: F_p >= 0, the gap left after the step <= 0 (the head
    does not pass the wire), and one of them zero (pressed heads follow the wire exactly).
    """
    constraint = k_c == np.inf
    n_p = gap0.shape[0]
    for p in range(n_p):
        force[p] = 0.0
    for _sweep in range(200):
        change = 0.0
        for p in range(n_p):
            g = gap0[p]
            for q in range(n_p):
                if q != p:
                    g -= coupling[p, q] * force[q]
            if constraint:
                f = g / (head_compliance[p] + coupling[p, p])
            else:
                f = k_c * g / (1.0 + k_c * (head_compliance[p] + coupling[p, p]))
            if f < 0.0:
                f = 0.0
            change = max(change, abs(f - force[p]))
            force[p] = f
        if change < CONTACT_TOLERANCE_N:
            break


# forceinline: inlined into the models' advance_catenary, which then calls nothing (see the module docstring)
@njit(cache=True, forceinline=True)
def newmark_advance(u, q1, q2, u_new, c1, c2, a2, a3, a4, a5, start, stop):
    """Move the catenary state to the new time, for DOFs ``start`` to ``stop``.

    The state is (u, q1, q2) with q1 = a0 u + a2 v + a3 a and q2 = a1 u + a4 v + a5 a, the parts
    of the next step's right-hand side M q1 + C q2; a+ = a0 u+ - q1 and v+ = a1 u+ - q2, so
    q1+ = c1 u+ - a2 q2 - a3 q1 and q2+ = c2 u+ - a4 q2 - a5 q1 (:func:`newmark_coefficients`; v
    and a are never stored). Average acceleration: q1+ = 4 a0 u+ - a2 q2 - q1, q2+ = 2 a1 u+ - q2
    (a3 = a4 = 1 and a5 = 0 multiply exactly).
    """
    for i in range(start, stop):
        x = u_new[i]
        q1_old = q1[i]
        q2_old = q2[i]
        q1[i] = c1 * x - a2 * q2_old - a3 * q1_old
        q2[i] = c2 * x - a4 * q2_old - a5 * q1_old
        u[i] = x


@njit(cache=True)
def update_pantographs(z, zv, za, z0, p_effective_inverse, force, a0, a2, a3, newmark_gamma, dt):
    """Newmark update of the pantographs once the contact forces are known; False if not finite."""
    n_p, n_m = z.shape
    head = n_m - 1
    finite = True
    for p in range(n_p):
        for j in range(n_m):
            z_new = z0[p, j] - p_effective_inverse[j, head] * force[p]
            a_new = a0 * (z_new - z[p, j]) - a2 * zv[p, j] - a3 * za[p, j]
            zv[p, j] += dt * ((1.0 - newmark_gamma) * za[p, j] + newmark_gamma * a_new)
            za[p, j] = a_new
            z[p, j] = z_new
        if not (np.isfinite(force[p]) and np.isfinite(z[p, head])):
            finite = False
    return finite


@njit(cache=True)
def add_wire_loads(rhs_b, rhs_q, n_b, t, load_dt, series, rows, cols, values, zone_load):
    """Distributed disturbance loads at time ``t`` onto the right-hand side: rhs[rows] += values *
    series(t)[cols], the series (n_w, n_cols) interpolated linearly between samples ``load_dt``
    apart (into ``zone_load``, scratch of n_cols). The triplets are sorted by row: rows below
    ``n_b`` go to ``rhs_b``, the others to ``rhs_q[row - n_b]`` (the modal kernel's mode rows; the
    exact kernel passes n_b = n)."""
    if rows.shape[0] == 0:
        return
    position = t / load_dt
    j = min(int(position), series.shape[0] - 2)
    frac = position - j
    for c in range(zone_load.shape[0]):
        zone_load[c] = (1.0 - frac) * series[j, c] + frac * series[j + 1, c]
    i = 0
    n = rows.shape[0]
    # unsigned indices: no negative-index wraparound per access (see modal._modes_pass)
    while i < n and rows[i] < n_b:
        rhs_b[np.uint64(rows[i])] += values[i] * zone_load[np.uint64(cols[i])]
        i += 1
    while i < n:
        rhs_q[np.uint64(rows[i] - n_b)] += values[i] * zone_load[np.uint64(cols[i])]
        i += 1


def step_scratch(n_dofs: int, n_droppers: int, n_pantographs: int, n_masses: int, n_load_zones: int) -> tuple:
    """The scratch arrays of :func:`advance_steps` (``work[1]``), made once per simulator: the
    trial and checked slack sets (n_d,), the contact points' DOFs, shape values, value counts,
    elements and static heights, the pantographs' predicted positions, head compliances, gaps,
    coupling and contact forces, the wire loads' zone values, a pantograph right-hand side and
    the banded factorisation's pivots (n)."""
    n_p = n_pantographs
    return (
        np.zeros(n_droppers, dtype=np.bool_), np.zeros(n_droppers, dtype=np.bool_), np.zeros((n_p, 4), dtype=np.int64),
        np.zeros((n_p, 4)), np.zeros(n_p, dtype=np.int64), np.zeros(n_p, dtype=np.int64), np.zeros(n_p), np.zeros((n_p, n_masses)),
        np.zeros(n_p), np.zeros(n_p), np.zeros((n_p, n_p)), np.zeros(n_p), np.zeros(n_load_zones), np.zeros(n_masses), np.zeros(n_dofs),
    )  # fmt: skip


# inlined (numba IR) into each model's kernel: the model's functions are then plain calls, not
# values (a function passed on as a value is a pointer, which numba's on-disk cache cannot keep)
@njit(cache=True, inline="always")
def advance_steps(
    model_arrays, begin_step, update_columns, contact_responses, add_contact_responses, advance_catenary,
    n_steps, actuator_force_n, state, params, work, out, diagnostics,
):  # fmt: skip
    """Advance ``n_steps`` physics steps of a catenary model with N pantographs; returns a STATUS_* code.

    ``actuator_force_n`` (n_steps, n_p): the force of each pantograph's actuator at each step (N).

    ``state`` = (u, q1, q2, slack, factor, factor_slack, columns, column_key, int_state, z, zv, za,
    contact_force_n): the catenary's displacements and Newmark predictors (n,) (see
    :func:`newmark_advance`), the slack droppers (n_d,), the LDL^T factor of the catenary's
    effective matrix on its n_b solved DOFs and the slack set it was made for, each pantograph's
    cached wire responses ``columns`` ((n_p, 4, n_b) in the exact model, (n_p, n_b, 4) in the modal
    one) and what they were made for ``column_key`` (n_p,) (-1: nothing; the model's own key), ``int_state`` (3,) = (step counter: time =
    counter * dt, 1 while ``factor`` is valid, the model's flag), the pantographs' displacements,
    velocities, accelerations (n_p, n_m) and contact forces (n_p,).

    ``params`` = (taut, droppers, geometry, support_dofs, pantographs, loads, scalars, model):

    * ``taut`` (p + 1, n_b): the effective matrix with every dropper taut, lower band;
    * ``droppers`` = (contact DOF, messenger DOF, stiffness, static tension), each (n_d,);
    * ``geometry`` = (station_x (n_st,), contact_dofs (n_w, n_st, 2), contact_height (n_w, n_st),
      contact_slope (n_w, n_st), is_beam): the contact wires on one station grid, their FE DOFs
      (translation, rotation; -1: none) and static height and slope; every wire of one kind;
    * ``support_dofs`` (n_s,): the contact-wire DOF at each support (-1: fixed), for the uplift;
    * ``pantographs`` = (mass (n_m, n_m), damping, effective inverse, static force (n_m,), the
      actuator's mass, start_x (n_p,) in m, velocity_m_per_s (n_p,), pantograph_wire (n_p,)):
      pantograph p's contact point is at start_x[p] + velocity_m_per_s[p] t on wire
      pantograph_wire[p] (a negative velocity runs towards decreasing x);
    * ``loads`` = (pantograph_load (n_t, n_p, n_m) or no rows, the wire loads' series, rows, cols,
      values) (see :func:`predict_pantographs`, :func:`add_wire_loads`);
    * ``scalars`` = (dt_s, Rayleigh alpha_per_s, Rayleigh beta_s, contact_stiffness_n_per_m (inf:
      the constraint contact, :func:`solve_contact`), wire load sampling step in s, Newmark's
      gamma (:func:`newmark_coefficients`), the bound on slack iterations per step (a step that
      reaches it goes on with its last trial set and counts as unconverged; MAX_SLACK_ITERATIONS
      unless a real-time loop needs a tighter one));
    * ``model``: the catenary model's own arrays (see its kernel).

    ``work`` = (rows, scratch, the model's own): ``rows`` (>= 3, n) holds in rows 0-2 the
    right-hand side on the solved DOFs, the same with the slack droppers' forces, and the
    solution (further rows are the model's); ``scratch`` is the step's own (:func:`step_scratch`),
    so that a call allocates nothing. ``out`` = (force_out (n_p, n_steps), uplift_out (n_s, n_steps), head_out (n_p,
    n_steps)): column ``i`` of each is written at step ``i``.

    The model's parts (see the module docstring for why they look as they do):

    * ``model_arrays(model, work, state, contact, step_arrays, coefficients)``, once per call, before
      the first step: anything the model keeps in ``work`` made if it is not there yet, and
      (mode_rows, then a tuple of arrays for each step part below, in the part's argument order;
      scalars may be among them). ``mode_rows`` is where the wire loads' rows from n_b on go
      (:func:`add_wire_loads`). It gets the model's arrays ``model`` = ``params[-1]``, ``work``,
      ``state``, the contact points ``contact`` = (pantograph_wire, element (n_p,), n_values (n_p,),
      FE DOFs (n_p, 4), shape values (n_p, 4), static height (n_p,)) at the new time (rewritten
      at each step, :func:`contact_shape`), ``step_arrays`` = (z0, the pantographs' predicted
      positions (:func:`predict_pantographs`), gap0 (n_p,), coupling (n_p, n_p), force (n_p,),
      the contact forces) and ``coefficients`` = (dt, a0, a1, a2, alpha, beta_r, gamma,
      stiffness_factor, a3, a4, a5, c1, c2) (:func:`newmark_coefficients`). Scratch arrays and
      views of ``work`` are made here (a view made in a step part would be counted at every step).
    * ``begin_step``: the state's part of the right-hand side into work row 0 (the skeleton then
      adds the wire loads at the new time) and what the contact points need;
    * ``update_columns``, in each slack iteration: the cached wire responses ``columns`` for the
      pantographs whose ``column_key`` no longer fits (after a refactorisation: none does);
    * ``contact_responses``: each pantograph's gap without contact force into ``gap0`` (from the
      solution in work row 2 and ``z0``) and the wire's compliance between the contact points
      into ``coupling``;
    * ``add_contact_responses``: the response to ``force`` into work row 2;
    * ``advance_catenary``: the catenary's state at the new time, from the solution and ``force``.

    The step parts are compiled functions (``njit(cache=True)``), not ``inline="always"``: that
    would bind their arguments to new variables, counted at every step.
    """
    u, q1, q2, slack, factor, factor_slack, columns, column_key, int_state, z, zv, za, contact_force_n = state
    taut, droppers, geometry, support_dofs, pantographs, loads, scalars, _ = params
    dropper_c, dropper_m, dropper_k, dropper_t0 = droppers
    station_x, contact_dofs, contact_height, contact_slope, is_beam = geometry
    p_mass, p_damping, p_effective_inverse, p_static_force, actuator_mass, start_x, velocity, pantograph_wire = pantographs
    pantograph_load = loads[0]
    force_out, uplift_out, head_out = out
    dt = scalars[0]
    alpha = scalars[1]
    beta_r = scalars[2]
    k_c = scalars[3]
    newmark_gamma = scalars[5]
    a0, a1, a2, a3, a4, a5, c1, c2 = newmark_coefficients(dt, newmark_gamma)
    gamma = a0 + a1 * alpha
    stiffness_factor = 1.0 + a1 * beta_r
    coefficients = (dt, a0, a1, a2, alpha, beta_r, gamma, stiffness_factor, a3, a4, a5, c1, c2)
    n_b = taut.shape[1]
    n_d = dropper_c.shape[0]
    n_p, n_m = z.shape
    head = n_m - 1
    rhs = work[0][0, :n_b]
    rr = work[0][1, :n_b]
    solution = work[0][2, :n_b]
    trial, new_slack, dofs, values, n_values, elements, static_height, z0, head_compliance, gap0, coupling, force, zone_load, rp, pivots = (
        work[1]
    )  # fmt: skip
    contact = (pantograph_wire, elements, n_values, dofs, values, static_height)
    wire_load_dt = scalars[4]
    max_iterations = int(scalars[6])
    wire_load_series, wire_load_rows, wire_load_cols, wire_load_values = loads[1:]
    mode_rows, begin_arrays, column_arrays, response_arrays, add_arrays, advance_arrays = model_arrays(
        params[7], work, state, contact, (z0, gap0, coupling, force), coefficients
    )
    for p in range(n_p):
        head_compliance[p] = p_effective_inverse[head, head]

    for step in range(n_steps):
        k_step = int_state[0] + 1
        t = k_step * dt
        predict_pantographs(
            z, zv, za, p_mass, p_damping, p_effective_inverse, p_static_force, actuator_mass, actuator_force_n[step], pantograph_load,
            k_step, a0, a1, a2, a3, a4, a5, z0, rp,
        )  # fmt: skip
        for p in range(n_p):
            w = pantograph_wire[p]
            e, nv = contact_shape(start_x[p] + velocity[p] * t, station_x, contact_dofs, w, is_beam, dofs, values, p)
            n_values[p] = nv
            elements[p] = e
            static_height[p] = static_height_at(e, nv, values, p, contact_height, contact_slope, w, is_beam)
        begin_step(*begin_arrays)
        add_wire_loads(rhs, mode_rows, n_b, t, wire_load_dt, wire_load_series, wire_load_rows, wire_load_cols, wire_load_values, zone_load)

        # The slack set: solve with a trial set, check every dropper, until they agree.
        for d in range(n_d):
            trial[d] = slack[d]
        converged = False
        iterations = 0
        while iterations < max_iterations:
            iterations += 1
            positive, refactored = ensure_factor(
                int_state, factor_slack, trial, taut, factor, dropper_c, dropper_m, dropper_k, stiffness_factor, diagnostics, pivots
            )
            if not positive:
                return STATUS_NOT_POSITIVE_DEFINITE
            if refactored:
                column_key[:] = -1
            update_columns(*column_arrays)
            rr[:] = rhs
            add_slack_forces(rr, trial, dropper_c, dropper_m, dropper_k, dropper_t0, beta_r, q2)
            band_ldl_solve(factor, rr, solution)
            contact_responses(*response_arrays)
            solve_contact(gap0, coupling, head_compliance, k_c, force)
            add_contact_responses(*add_arrays)
            if check_droppers(
                solution, q2, dropper_c, dropper_m, dropper_k, dropper_t0, stiffness_factor, beta_r, trial, new_slack, iterations
            ):
                converged = True
                break
        count_iterations(diagnostics, iterations, converged)

        advance_catenary(*advance_arrays)
        slack[:] = trial
        finite = update_pantographs(z, zv, za, z0, p_effective_inverse, force, a0, a2, a3, newmark_gamma, dt)
        record_step(step, force, z, u, support_dofs, contact_force_n, force_out, head_out, uplift_out)
        int_state[0] = k_step
        if not finite:
            return STATUS_NOT_FINITE
    return STATUS_OK
