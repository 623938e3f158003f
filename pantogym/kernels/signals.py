"""Small per-step signal kernels of the environments (numba): actuator response and filters."""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def actuator_response(force, target, decay, max_change, limit, out):
    """First-order lag towards ``target`` (exact over a step: factor ``decay``), each step's change
    clipped to +/-``max_change`` and the force to +/-``limit``; ``force`` is updated in place and
    ``out`` (n_steps, n) receives the force after each step."""
    for k in range(out.shape[0]):
        for p in range(force.shape[0]):
            change = (target[p] - force[p]) * (1.0 - decay)
            change = min(max(change, -max_change), max_change)
            f = min(max(force[p] + change, -limit), limit)
            force[p] = f
            out[k, p] = f


@njit(cache=True)
def filter_contact_forces(raw, sos, sos_state, sensor_state, sensor_decay, filtered):
    """Causal filters of the raw contact force (n_p, n_steps), in place on their states.

    ``sos`` (n_sections, 6) with ``sos_state`` (n_p, n_sections, 2): a second-order-sections IIR
    (direct form II transposed, as scipy.signal.sosfilt) into ``filtered``; ``sensor_state`` (n_p,):
    a first-order low-pass y <- x + (y - x) * sensor_decay (the force sensor).
    """
    n_p, n_steps = raw.shape
    for p in range(n_p):
        y_sensor = sensor_state[p]
        for k in range(n_steps):
            x = raw[p, k]
            y_sensor = x + (y_sensor - x) * sensor_decay
            for s in range(sos.shape[0]):
                b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
                y = b0 * x + sos_state[p, s, 0]
                sos_state[p, s, 0] = b1 * x - a1 * y + sos_state[p, s, 1]
                sos_state[p, s, 1] = b2 * x - a2 * y
                x = y
            filtered[p, k] = x
        sensor_state[p] = y_sensor
