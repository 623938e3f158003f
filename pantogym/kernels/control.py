"""The environments' control step in numba: actuator, physics, filters, reward terms, observation.

One call advances a batch of copies of one plant by one control period each, on threads across
the copies (or serially). Each copy is one tuple in a numba typed list (see
:class:`pantogym.envs.batch.ControlBatch`):

    (env_state, sim_state, sim_work, records, diagnostics, sim_params, env_params)

``env_state`` = (actuator force (n_p,), delay queue (n_delay, n_p), queue index (1,), reward
filter state (n_p, n_sections, 2), sensor filter state (n_p,), sum of squared actuator forces
(n_p,), the train bus's record: time of each observation (n_record,) in s, every own pantograph's
measured contact force then (n_record, n_own) in N, and the number of records (1,); n_record = 0
without the train bus); n_p counts every simulated pantograph, the own train's n_own first (a
neighbouring train's are passive, and neither observed nor rewarded). ``sim_state``, ``sim_work``,
``records`` and ``diagnostics`` are the simulator's own arrays
(:meth:`pantogym.simulator.Simulator.kernel_arrays`), so the simulator object sees every step.
The plant's parameters (``sim_params``) and the environment's (``env_params``) are each copy's
own: in the realistic world every copy runs on its own drawn line, and a reset replaces its tuple
(:func:`set_copy`). They travel inside the typed list because unboxing a tuple of some fifty
arrays at every call would cost about as much as a physics step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numba.extending import overload
from numba.typed import List

from .common import STATUS_OK, STATUS_PAST_END
from .exact import advance_exact
from .modal import advance_modal
from .signals import actuator_response, filter_contact_forces

# env_params[1], the float scalars
P_ACTUATOR_DECAY = 0  # first-order lag factor per physics step
P_ACTUATOR_MAX_CHANGE_N = 1  # rate limit times the physics step
P_FORCE_LIMIT_N = 2
P_SENSOR_DECAY = 3  # first-order sensor low-pass factor per physics step
P_FORCE_REFERENCE_N = 4
P_LOSS_WEIGHT = 5
P_EFFORT_WEIGHT = 6
P_SPEED_M_PER_S = 7
P_DT_S = 8
P_FAILURE_HEIGHT_M = 9
P_NEWMARK_A1_PER_S = 10  # the simulator's Newmark a1 = gamma / (beta dt), for the catenary's velocities
N_FLOAT_PARAMS = 11
# env_params[2], the integer scalars
P_FRAME_MASS = 0  # index of the frame mass the observation reports
P_FILTERED_REWARD = 1  # 1: the reward sees the 20 Hz low-passed force, 0: the raw force
P_STATE_BLOCK = 2  # after the measured block: 0 nothing, 1 every pantograph mass, 2 those and the catenary's state
P_OWN_PANTOGRAPHS = 3  # the own train's pantographs, the first of the simulated ones (a neighbouring train's follow)
P_STEPS_TOTAL = 4  # physics steps of the whole pass (the simulator's n_steps_total)
P_CHARGE_TERMINATION = 5  # 1: a terminated episode is charged for the control steps its pass still had
N_INT_PARAMS = 6
# the simulator state's fixed slots (the same in both kernels' state tuple, see common.advance_steps)
SIM_INT_STATE, SIM_Z, SIM_ZV, SIM_FORCE = 8, 9, 10, 12
N_MEASURED = 9  # measured entries per controlled pantograph, before the preview
N_TRAIN_BUS_MEASURED = 6  # the pantograph ahead's measured block now: its entries 0-5 (speed and span phase are not its own)


def _advance(n_steps, forces, sim_state, sim_params, sim_work, out, diagnostics):  # pragma: no cover - typing stub
    raise NotImplementedError


@overload(_advance)
def _advance_overload(n_steps, forces, sim_state, sim_params, sim_work, out, diagnostics):
    """The simulator's kernel, chosen while typing: the modal one keeps work arrays of its own
    (``sim_work[2]``), the exact one none."""
    if len(sim_work.types[2]) > 0:

        def modal(n_steps, forces, sim_state, sim_params, sim_work, out, diagnostics):
            return advance_modal(n_steps, forces, sim_state, sim_params, sim_work, out, diagnostics)

        return modal

    def exact(n_steps, forces, sim_state, sim_params, sim_work, out, diagnostics):
        return advance_exact(n_steps, forces, sim_state, sim_params, sim_work, out, diagnostics)

    return exact


@njit(cache=True, inline="always")
def _write_measured(obs, o, p, z, zv, head, frame, roof_z, roof_v, measured_force_n, actuator_force_n, floats, scales):
    """Entries 0-5 of pantograph ``p``'s measured block at ``obs[o:]`` (one expression for the own
    block and the train bus, so that the two agree bit for bit)."""
    obs[o + 0] = (z[p, head] - roof_z) / scales[0]
    obs[o + 1] = (zv[p, head] - roof_v) / scales[1]
    obs[o + 2] = (z[p, frame] - roof_z) / scales[2]
    obs[o + 3] = (zv[p, frame] - roof_v) / scales[3]
    obs[o + 4] = measured_force_n / floats[P_FORCE_REFERENCE_N] / scales[4]
    obs[o + 5] = actuator_force_n / floats[P_FORCE_LIMIT_N] / scales[5]


@njit(cache=True)
def _record_train_bus(env_state, time_s, noise_n):
    """Append every pantograph's measured contact force (N) at ``time_s`` to the copy's train-bus
    record (preallocated for the pass; nothing without the train bus)."""
    sensor_state, times, forces, count = env_state[4], env_state[6], env_state[7], env_state[8]
    k = count[0]
    if times.shape[0] == 0:
        return
    if k > 0 and times[k - 1] >= time_s:  # observed again at the same time: the newer measurement stands
        k -= 1
    if k >= times.shape[0]:  # the pass holds no more observations than the record has rows
        return
    times[k] = time_s
    for p in range(forces.shape[1]):
        forces[k, p] = sensor_state[p] + noise_n[p]
    count[0] = k + 1


@njit(cache=True)
def _recorded_force_at(env_state, start_x, speed, q, target_x, reference):
    """Pantograph ``q``'s recorded measured contact force (N) where it passed ``target_x`` (m),
    linear between its recorded positions; ``reference`` where it has no record (not there yet)."""
    times, forces, count = env_state[6], env_state[7], env_state[8][0]
    if count == 0:
        return reference
    first = start_x[q] + speed * times[0]
    last = start_x[q] + speed * times[count - 1]
    if target_x < first or target_x > last:
        return reference
    if count == 1 or target_x == last:
        return forces[count - 1, q]
    lo, hi = 0, count - 1  # x(lo) <= target < x(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if start_x[q] + speed * times[mid] <= target_x:
            lo = mid
        else:
            hi = mid
    x_lo = start_x[q] + speed * times[lo]
    x_hi = start_x[q] + speed * times[hi]
    w = (target_x - x_lo) / (x_hi - x_lo)
    return forces[lo, q] + w * (forces[hi, q] - forces[lo, q])


@njit(cache=True)
def observe(env_state, sim_state, env_params, noise_n, obs):
    """Write one copy's observation into ``obs`` (float32; layout in pantogym.envs.pantograph_env)
    and add this observation's measured forces to the train bus's record.

    ``env_params`` = (controlled (n_c,), floats, ints, supports (n_s,), scales (9,), start_x (n_p,),
    preview distances (n_v,), table x (n_t,), table height (n_t,), table elasticity (n_t,), roof
    motion (n_steps + 1, n_p, 2) = (displacement m, velocity m/s) per physics step or no rows (the
    pantograph displacements are observed relative to the roof), reward filter sections (n_sections, 6),
    train bus: the pantograph ahead of each controlled one (n_c,) (-1: none, or the bus is off),
    train bus preview distances (n_b,) in m).
    ``noise_n`` (n_p,) is the sensor noise drawn for this
    observation.
    """
    controlled, floats, ints, supports, scales, start_x, preview, table_x, table_height, table_elasticity, roof, _, ahead, bus_preview = (
        env_params
    )
    actuator_force, sensor_state = env_state[0], env_state[4]
    z, zv = sim_state[SIM_Z], sim_state[SIM_ZV]
    head = z.shape[1] - 1
    frame = ints[P_FRAME_MASS]
    step = sim_state[SIM_INT_STATE][0]
    time_s = step * floats[P_DT_S]
    _record_train_bus(env_state, time_s, noise_n)  # first: a preview at 0 m of a pantograph right behind reads it
    moving_roof = roof.shape[0] > 0
    speed = floats[P_SPEED_M_PER_S]
    reference = floats[P_FORCE_REFERENCE_N]
    n_s = supports.shape[0]
    o = 0
    for c in range(controlled.shape[0]):
        p = controlled[c]
        x = start_x[p] + speed * time_s
        span = min(max(np.searchsorted(supports, x, side="right") - 1, 0), n_s - 2)
        phase = 2.0 * math.pi * (x - supports[span]) / (supports[span + 1] - supports[span])
        roof_z = roof[step, p, 0] if moving_roof else 0.0
        roof_v = roof[step, p, 1] if moving_roof else 0.0
        _write_measured(obs, o, p, z, zv, head, frame, roof_z, roof_v, sensor_state[p] + noise_n[p], actuator_force[p], floats, scales)
        obs[o + 6] = speed / scales[6]
        obs[o + 7] = math.sin(phase) / scales[7]
        obs[o + 8] = math.cos(phase) / scales[8]
        for v in range(preview.shape[0]):
            ahead_x = x + preview[v]
            obs[o + N_MEASURED + 2 * v] = np.interp(ahead_x, table_x, table_height) / scales[0]
            obs[o + N_MEASURED + 2 * v + 1] = np.interp(ahead_x, table_x, table_elasticity)
        o += N_MEASURED + 2 * preview.shape[0]
        q = ahead[c]
        if q >= 0:  # the train bus: the pantograph ahead's measurements now, then its record at the points ahead of p
            roof_z = roof[step, q, 0] if moving_roof else 0.0
            roof_v = roof[step, q, 1] if moving_roof else 0.0
            _write_measured(obs, o, q, z, zv, head, frame, roof_z, roof_v, sensor_state[q] + noise_n[q], actuator_force[q], floats, scales)
            o += N_TRAIN_BUS_MEASURED
            for b in range(bus_preview.shape[0]):
                force = _recorded_force_at(env_state, start_x, speed, q, x + bus_preview[b], reference)
                obs[o + b] = force / reference / scales[4]
            o += bus_preview.shape[0]
    if ints[P_STATE_BLOCK] >= 1:
        for p in range(ints[P_OWN_PANTOGRAPHS]):
            roof_z = roof[step, p, 0] if moving_roof else 0.0
            roof_v = roof[step, p, 1] if moving_roof else 0.0
            for m in range(z.shape[1]):
                obs[o] = (z[p, m] - roof_z) / scales[0]
                obs[o + 1] = (zv[p, m] - roof_v) / scales[1]
                o += 2
    if ints[P_STATE_BLOCK] == 2:
        u, q2 = sim_state[0], sim_state[2]
        rate = floats[P_NEWMARK_A1_PER_S]  # q2 = a1 u + v (pantogym.kernels.common.newmark_advance)
        for j in range(u.shape[0]):
            obs[o + j] = u[j] / scales[0]
            obs[o + u.shape[0] + j] = (q2[j] - rate * u[j]) / scales[1]


@njit(cache=True)
def _control_step_one(n_sub, action, noise_n, copy, obs, terms, forces_out):
    env_state, sim_state, sim_work, records, diagnostics, sim_params, env_params = copy
    actuator_force, queue, queue_index, reward_state, sensor_state, effort_sq = env_state[:6]
    controlled, floats, ints = env_params[0], env_params[1], env_params[2]
    n_p = actuator_force.shape[0]
    limit = floats[P_FORCE_LIMIT_N]
    command = np.zeros(n_p)
    for c in range(controlled.shape[0]):
        command[controlled[c]] = action[c] * limit
    if queue.shape[0] > 0:  # transport delay of whole control periods
        slot = queue_index[0]
        target = queue[slot].copy()
        queue[slot] = command
        queue_index[0] = (slot + 1) % queue.shape[0]
    else:
        target = command
    forces = np.empty((n_sub, n_p))
    actuator_response(actuator_force, target, floats[P_ACTUATOR_DECAY], floats[P_ACTUATOR_MAX_CHANGE_N], limit, forces)
    for k in range(n_sub):
        for p in range(n_p):
            effort_sq[p] += forces[k, p] * forces[k, p]
    start = sim_state[SIM_INT_STATE][0]
    out = (records[0][:, start : start + n_sub], records[1][:, start : start + n_sub], records[2][:, start : start + n_sub])
    status = _advance(n_sub, forces, sim_state, sim_params, sim_work, out, diagnostics)
    raw = out[0]
    filtered = np.empty((n_p, n_sub))
    filter_contact_forces(raw, env_params[11], reward_state, sensor_state, floats[P_SENSOR_DECAY], filtered)
    seen = filtered if ints[P_FILTERED_REWARD] == 1 else raw
    reference = floats[P_FORCE_REFERENCE_N]
    force_sum = 0.0
    lost = 0
    n_own = ints[P_OWN_PANTOGRAPHS]  # the reward is the own train's: a neighbouring train's force is not
    for p in range(n_own):
        for k in range(n_sub):
            e = (seen[p, k] - reference) / reference
            force_sum += e * e
            if raw[p, k] <= 0.0:
                lost += 1
    effort = 0.0
    for c in range(action.shape[0]):
        effort += action[c] * action[c]
    terms[0] = -force_sum / (n_own * n_sub)
    terms[1] = -floats[P_LOSS_WEIGHT] * lost / (n_own * n_sub)
    terms[2] = -floats[P_EFFORT_WEIGHT] * effort / action.shape[0]
    z = sim_state[SIM_Z]
    failed = 0.0
    for p in range(n_p):  # a neighbouring train's head off the wire too: the model no longer describes the plant
        if abs(z[p, z.shape[1] - 1]) > floats[P_FAILURE_HEIGHT_M]:
            failed = 1.0
    terms[3] = failed
    for p in range(n_p):
        forces_out[0, p] = sim_state[SIM_FORCE][p]
        forces_out[1, p] = actuator_force[p]
    observe(env_state, sim_state, env_params, noise_n, obs)
    return status


@njit(cache=True)
def clip_finite_actions(actions):
    """Clip ``actions`` (a flat float64 array) to [-1, 1] in place and return True, or return False,
    the array untouched, if a value is not finite. (numpy's isfinite, all and clip on one action
    take about 3 us; this call about 0.2.)"""
    for i in range(actions.shape[0]):
        if not np.isfinite(actions[i]):
            return False
    for i in range(actions.shape[0]):
        actions[i] = min(max(actions[i], -1.0), 1.0)
    return True


@njit(cache=True)
def termination_charge_per_step(step_reward: float, loss_weight: float, effort_weight: float) -> float:
    """Reward charged for each control step of the pass a terminated episode no longer runs.

    A head that left the wire would have run the rest of the pass without contact: every physics
    step with the filtered force at 0 (force term -1) and the raw force at 0 (loss term
    ``-loss_weight``), at full effort at worst (``-effort_weight``). The terminating step's own
    reward is charged instead where it was worse (a head pushed far up presses the wire hard), so
    that leaving the wire never pays more than staying on it to the end of the pass.
    """
    return min(step_reward, -(1.0 + loss_weight + effort_weight))


@njit(cache=True)
def _steps_left(copy):
    """Physics steps copy ``copy`` has left in its pass."""
    sim_state, env_params = copy[1], copy[6]
    return env_params[2][P_STEPS_TOTAL] - sim_state[SIM_INT_STATE][0]


@njit(cache=True)
def _episode_step(n_sub, copy, terms):
    """After copy ``copy``'s control period: (its reward, terminated: a head left the wire,
    truncated: the pass has no whole control period left). ``terms[3]``, the kernel's failure
    flag, becomes the termination term."""
    env_params = copy[6]
    floats, ints = env_params[1], env_params[2]
    steps_left = _steps_left(copy)
    terminated = terms[3] > 0.0
    step_reward = terms[0] + terms[1] + terms[2]
    terms[3] = 0.0
    if terminated and ints[P_CHARGE_TERMINATION] == 1:  # the control steps the pass still had, each at the charge
        charge = termination_charge_per_step(step_reward, floats[P_LOSS_WEIGHT], floats[P_EFFORT_WEIGHT])
        terms[3] = charge * (steps_left // n_sub)
    return step_reward + terms[3], terminated, steps_left < n_sub and not terminated


@njit(cache=True, parallel=True)
def control_step(threads, n_sub, active, actions, noise_n, copies, obs, terms, reward, terminated, truncated, forces_out, status):
    """Advance every copy where ``active`` (n,) is true by one control period of ``n_sub`` physics steps.

    ``actions`` (n, n_c): clipped commands as fractions of the force limit; ``noise_n`` (n, n_p):
    sensor noise for the new observations; out: ``obs`` (n, n_obs) float32, ``terms`` (n, 4) =
    (force term, loss term, effort term, termination term), ``reward`` (n,) their sum,
    ``terminated`` and ``truncated`` (n,) bool, ``forces_out`` (n, 2, n_p) = (raw contact force at
    the last physics step, actuator force) in N, ``status`` (n,) STATUS_*; an inactive copy's rows
    are left as they are. If an active copy has less than a control period left in its pass,
    nothing moves and those copies' status is STATUS_PAST_END. ``threads``: spread the copies over
    numba's threads (else one after the other, same results).
    """
    n = len(copies)
    short = False
    for i in range(n):
        if active[i] and _steps_left(copies[i]) < n_sub:
            status[i] = STATUS_PAST_END
            short = True
    if short:
        return
    if threads:
        for i in prange(n):
            if active[i]:
                copy = copies[np.int64(i)]  # prange counts in uint64; the typed list wants a signed index
                status[i] = _control_step_one(n_sub, actions[i], noise_n[i], copy, obs[i], terms[i], forces_out[i])
                reward[i], terminated[i], truncated[i] = _episode_step(n_sub, copy, terms[i])
    else:
        for i in range(n):
            if active[i]:
                copy = copies[i]
                status[i] = _control_step_one(n_sub, actions[i], noise_n[i], copy, obs[i], terms[i], forces_out[i])
                reward[i], terminated[i], truncated[i] = _episode_step(n_sub, copy, terms[i])


@njit(cache=True)
def advance_realtime(n_steps, copies):
    """The real-time step of one simulator (:class:`pantogym.simulator.RealtimeStepper`):
    ``copies[0]`` = (forces (n_steps, n_p) N, sim_state, sim_params, sim_work, out, diagnostics,
    steps_total (1,)), the actuator forces and the simulator's kernel arrays with an ``out`` of
    ``n_steps`` columns; advances ``n_steps`` physics steps and returns a STATUS_* code,
    STATUS_PAST_END (nothing done) if the pass would leave the section. Every array travels in
    the typed list: an array passed from Python is unboxed into a new reference-counted wrapper
    at every call (an allocation each), and unboxing the simulator's fifty-odd arrays costs
    microseconds."""
    forces, sim_state, sim_params, sim_work, out, diagnostics, steps_total = copies[0]
    if n_steps == 0:
        return STATUS_OK
    if sim_state[SIM_INT_STATE][0] + n_steps > steps_total[0]:
        return STATUS_PAST_END
    return _advance(n_steps, forces, sim_state, sim_params, sim_work, out, diagnostics)


@njit(cache=True)
def new_copy_list(copy):
    """A typed list holding ``copy`` (one copy's tuple, as above). Built in a cached kernel because
    a typed list made and filled from Python compiles its methods anew in every process (about 2 s)."""
    copies = List()
    copies.append(copy)
    return copies


@njit(cache=True)
def append_copy(copies, copy):
    """Append one copy's tuple to a list made by :func:`new_copy_list` (cached, as that one)."""
    copies.append(copy)


@njit(cache=True)
def set_copy(copies, i, copy):
    """Replace copy ``i`` of a list made by :func:`new_copy_list` (cached, as that one)."""
    copies[i] = copy
