"""Independent physics checks of the exact model: each compares with something it does not compute.

Analytic results (wave speed, string and beam frequencies, energy conservation), separate static
solves written here from scratch (elasticity, slack droppers), published figures, and relations
between runs (loss of contact, two pantographs, the mean contact force).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg
from conftest import damped_en50318, en50318_pantograph, free_string_catenary

from pantogym import Simulator, build_catenary_model, load_catenary, load_pantograph, simulate
from pantogym.catenary.fe import banded_to_dense
from pantogym.config import Damping, PantographMass


def _wire_dof(model, x_m: float) -> int:
    station = int(np.argmin(np.abs(model.station_x_m - x_m)))
    assert abs(model.station_x_m[station] - x_m) < 1e-9
    return int(model.contact_dofs[station, 0])


def test_wave_speed_of_the_contact_wire_matches_sqrt_tension_over_mass():
    """A force step at 200 m reaches 250 m and 300 m 50 m / c apart, c = sqrt(T / rho)."""
    catenary = free_string_catenary(400.0)
    sim = Simulator(catenary, "en50318-2002", 1.0, start_m=200.0, model="exact")
    model = sim.catenary
    dof_250, dof_300 = _wire_dof(model, 250.0), _wire_dof(model, 300.0)
    n_steps = int(2.2 / sim.dt_s)  # before the wave reflected at 400 m is back at 300 m (2.46 s)
    w250, w300 = np.empty(n_steps), np.empty(n_steps)
    for k in range(n_steps):
        sim.step(100.0)
        u, _ = sim.catenary_state
        w250[k], w300[k] = u[dof_250], u[dof_300]
    t = (np.arange(n_steps) + 1) * sim.dt_s
    threshold = 0.5 * w300[-1]
    assert threshold > 1e-4  # the wave has arrived and lifted the wire by more than 0.2 mm

    def crossing(w):
        k = int(np.argmax(w >= threshold))
        return t[k - 1] + (threshold - w[k - 1]) / (w[k] - w[k - 1]) * sim.dt_s

    measured = 50.0 / (crossing(w300) - crossing(w250))
    expected = math.sqrt(catenary.contact_wire.tension_n / catenary.contact_wire.linear_mass_kg_per_m)
    assert abs(measured / expected - 1.0) < 0.01, (measured, expected)


def _lowest_frequencies_hz(model, count: int) -> np.ndarray:
    k = banded_to_dense(model.stiffness_band)
    m = banded_to_dense(model.mass_band)
    eigenvalues = scipy.linalg.eigh(k, m, eigvals_only=True, subset_by_index=[0, count - 1])
    return np.sqrt(eigenvalues) / (2.0 * math.pi)


def test_single_span_frequencies_of_taut_strings():
    """Contact wire and messenger of one 60 m span: f_n = n c / (2 L) for each wire."""
    catenary = free_string_catenary(60.0)
    model = build_catenary_model(catenary)
    length = 60.0
    analytic = []
    for wire in (catenary.contact_wire, catenary.messenger):
        c = math.sqrt(wire.tension_n / wire.linear_mass_kg_per_m)
        analytic.extend(n * c / (2 * length) for n in range(1, 12))
    analytic = np.sort(analytic)[:8]
    measured = _lowest_frequencies_hz(model, 8)
    np.testing.assert_allclose(measured, analytic, rtol=2e-3)


def test_single_span_frequencies_of_tensioned_beams():
    """With bending stiffness, pinned ends: f_n = n c / (2 L) sqrt(1 + EI/T (n pi / L)^2)."""
    catenary = free_string_catenary(20.0, bending=True)  # short span: the bending term is visible
    model = build_catenary_model(catenary)
    length = 20.0
    analytic = []
    for wire in (catenary.contact_wire, catenary.messenger):
        c = math.sqrt(wire.tension_n / wire.linear_mass_kg_per_m)
        for n in range(1, 12):
            analytic.append(
                n * c / (2 * length) * math.sqrt(1 + wire.bending_stiffness_n_m2 / wire.tension_n * (n * math.pi / length) ** 2)
            )
    analytic = np.sort(analytic)[:10]
    measured = _lowest_frequencies_hz(model, 10)
    np.testing.assert_allclose(measured, analytic, rtol=2e-3)
    strings = np.sort(
        [
            n * math.sqrt(w.tension_n / w.linear_mass_kg_per_m) / (2 * length)
            for w in (catenary.contact_wire, catenary.messenger)
            for n in range(1, 12)
        ]
    )[:10]
    assert np.max(measured / strings) > 1.01  # the test can tell a beam from a string


def _independent_en50318_stiffness():
    """The EN 50318 catenary's static stiffness, assembled here on a uniform 0.25 m grid.

    Contact wire and messenger as taut strings, droppers as springs, steady arms as springs, the
    messenger fixed at every support and both wires fixed at the section's ends.
    """
    cfg = load_catenary("en50318-2002")
    h = 0.25
    n_nodes = int(round(cfg.section_length_m / h)) + 1
    x = np.arange(n_nodes) * h
    # unknowns: contact wire w at every node, messenger w at every node; fixed ones removed below
    n = 2 * n_nodes
    rows, cols, vals = [], [], []

    def add(i, j, v):
        rows.append(i)
        cols.append(j)
        vals.append(v)

    for offset, wire in ((0, cfg.contact_wire), (n_nodes, cfg.messenger)):
        k = wire.tension_n / h
        for e in range(n_nodes - 1):
            a, b = offset + e, offset + e + 1
            add(a, a, k)
            add(b, b, k)
            add(a, b, -k)
            add(b, a, -k)
    kd = cfg.droppers.stiffness_n_per_m
    for span_start in cfg.support_positions_m[:-1]:
        for xd in cfg.droppers.positions_m:
            i = int(round((span_start + xd) / h))
            c, m = i, n_nodes + i
            add(c, c, kd)
            add(m, m, kd)
            add(c, m, -kd)
            add(m, c, -kd)
    fixed = set()
    for xs in cfg.support_positions_m:
        i = int(round(xs / h))
        add(i, i, cfg.steady_arm.stiffness_n_per_m)
        fixed.add(n_nodes + i)
    fixed |= {0, n_nodes - 1}
    stiffness = scipy.sparse.csc_matrix((vals, (rows, cols)), shape=(n, n))
    free = np.array([i for i in range(n) if i not in fixed])
    return x, stiffness[free][:, free].tocsc(), {int(node): k for k, node in enumerate(free)}, n_nodes


def test_static_elasticity_matches_a_separate_static_solve_and_published_figures():
    model = build_catenary_model("en50318-2002")
    x_grid, stiffness, index, _ = _independent_en50318_stiffness()
    span5 = 240.0
    points = span5 + np.array([0.0, 5.0, 10.0, 17.0, 26.75, 30.0, 43.0, 55.0, 57.5])
    solver = scipy.sparse.linalg.splu(stiffness)
    expected = []
    for xp in points:
        node = int(round(xp / 0.25))
        rhs = np.zeros(stiffness.shape[0])
        rhs[index[node]] = 1.0
        expected.append(solver.solve(rhs)[index[node]] * 1e3)
    np.testing.assert_allclose(model.static_elasticity_mm_per_n(points), expected, rtol=1e-8)
    # Published figures for this model (validation-data.md §4): about 0.20 mm/N at the first
    # dropper and 0.46-0.49 mm/N at mid-span.
    first_dropper, mid_span = model.static_elasticity_mm_per_n([span5 + 5.0, span5 + 30.0])
    assert 0.18 <= first_dropper <= 0.22
    assert 0.44 <= mid_span <= 0.50


def test_static_state_carries_the_weight_and_keeps_the_design_profile():
    """Dropper and steady-arm forces carry the contact wire's weight; the wire is level at droppers."""
    for name in ("en50318-2002", "benchmark-2015"):
        cfg = load_catenary(name)
        model = build_catenary_model(name)
        g = 9.81
        d = cfg.droppers
        contact_weight = cfg.contact_wire.linear_mass_kg_per_m * cfg.section_length_m * g
        contact_weight += (d.clamp_mass_contact_kg + 0.5 * d.linear_mass_kg_per_m * model.dropper_length_m).sum() * g
        contact_weight += cfg.steady_arm.mass_kg * (cfg.spans.count - 1) * g
        # the two anchored ends carry the rest: half an end element's worth between support and first node
        carried = model.dropper_tension_n.sum() + model.steady_arm_force_n.sum()
        assert abs(carried - contact_weight) / contact_weight < 0.02, name
        assert np.all(model.dropper_tension_n > 0)
        design = model.contact_wire_height_m(model.dropper_x_m)
        span = np.searchsorted(model.support_x_m, model.dropper_x_m) - 1
        x_in_span = model.dropper_x_m - model.support_x_m[span]
        first, last = d.positions_m[0], d.positions_m[-1]
        xi = (x_in_span - first) / (last - first)
        np.testing.assert_allclose(design, -4 * cfg.presag.mid_span_m * xi * (1 - xi), atol=1e-9)


MODELS = pytest.mark.parametrize("model", ["exact", "modal"])


def _quasi_static_run(actuator_n: float, model: str, x_m: float = 270.0, seconds: float = 4.0):
    sim = Simulator(damped_en50318(), "en50318-2002", 0.01, start_m=x_m, record=False, model=model)
    sim.step(actuator_n, int(seconds / sim.dt_s))
    return sim


def _wire_uplift_at_contact(sim) -> float:
    x = float(sim.positions_m[0])
    dofs, values, _, _ = sim.catenary.contact_interpolation(x)
    u, _ = sim.catenary_state
    return float(sum(v * u[d] for d, v in zip(dofs, values) if d >= 0))


@MODELS
def test_slow_pantograph_lifts_the_wire_by_force_times_static_elasticity(model):
    sim = _quasi_static_run(0.0, model)
    force = float(sim.contact_force_n[0])
    elasticity = float(sim.catenary.static_elasticity_mm_per_n(float(sim.positions_m[0]))[0]) * 1e-3
    assert 100.0 < force < 121.0
    assert abs(_wire_uplift_at_contact(sim) / (force * elasticity) - 1) < 0.01
    assert not sim.slack_droppers.any()


def _static_solve_with_slack(model, x_m: float, force_n: float):
    """Nonlinear static solve written here: active set on droppers that cannot push."""
    k_band = model.stiffness_band
    k_dense = banded_to_dense(k_band)
    dofs, values, _, _ = model.contact_interpolation(x_m)
    load = np.zeros(model.n_dofs)
    for d, v in zip(dofs, values):
        if d >= 0:
            load[d] += force_n * v
    slack = np.zeros(len(model.dropper_x_m), dtype=bool)
    for _ in range(50):
        k = k_dense.copy()
        rhs = load.copy()
        for i in np.flatnonzero(slack):
            c, m, kd, t0 = (
                model.dropper_contact_dof[i],
                model.dropper_messenger_dof[i],
                model.dropper_stiffness_n_per_m[i],
                model.dropper_tension_n[i],
            )
            k[c, c] -= kd
            k[m, m] -= kd
            k[c, m] += kd
            k[m, c] += kd
            rhs[m] += t0
            rhs[c] -= t0
        u = np.linalg.solve(k, rhs)
        tension = model.dropper_tension_n + model.dropper_stiffness_n_per_m * (
            u[model.dropper_messenger_dof] - u[model.dropper_contact_dof]
        )
        new = tension < 0
        if np.array_equal(new, slack):
            break
        slack = new
    uplift = float(sum(v * u[d] for d, v in zip(dofs, values) if d >= 0))
    return uplift, slack, u


@MODELS
def test_slack_droppers_under_a_large_uplift_match_a_separate_static_solve(model):
    # 400 N more on the frame, the head between two droppers: the droppers near it go slack
    sim = _quasi_static_run(400.0, model, x_m=266.75)
    force = float(sim.contact_force_n[0])
    x = float(sim.positions_m[0])
    uplift, slack, _ = _static_solve_with_slack(sim.catenary, x, force)
    assert slack.sum() >= 1
    np.testing.assert_array_equal(sim.slack_droppers, slack)
    assert abs(_wire_uplift_at_contact(sim) / uplift - 1) < 0.01
    # droppers that could push would hold the wire lower by more than the 1 % tolerance above
    linear = force * float(sim.catenary.static_elasticity_mm_per_n(x)[0]) * 1e-3
    assert uplift / linear > 1.02
    # no taut dropper is in compression and no slack one in tension, by the kernel's own rule
    u, v = sim.catenary_state
    model = sim.catenary
    b_u = u[model.dropper_messenger_dof] - u[model.dropper_contact_dof]
    tension = model.dropper_tension_n + model.dropper_stiffness_n_per_m * b_u
    assert np.all(tension[~sim.slack_droppers] >= -1e-6)
    assert np.all(tension[sim.slack_droppers] <= 1e-6)


def test_free_vibration_conserves_energy_with_damping_off():
    """Undamped catenary and pantograph: wire + pantograph + contact energy stays constant."""
    catenary = dataclasses.replace(load_catenary("en50318-2002"), damping=Damping(alpha_per_s=0.0, beta_s=0.0))
    base = load_pantograph("en50318-2002")
    pantograph = dataclasses.replace(base, masses=tuple(dataclasses.replace(m, damping_n_s_per_m=0.0) for m in base.masses))
    sim = Simulator(catenary, pantograph, 0.01, start_m=200.25, record=False, model="exact")  # midway between two droppers
    model, pan = sim.catenary, sim.pantograph
    mass, stiffness = banded_to_dense(model.mass_band), banded_to_dense(model.stiffness_band)
    k_c = pan.contact_stiffness_n_per_m

    def energy() -> float:
        u, v = sim.catenary_state
        z, zv = sim.pantograph_state
        x = float(sim.positions_m[0])
        dofs, values, _, _ = model.contact_interpolation(x)
        wire = float(model.contact_wire_height_m(x)[0]) + sum(val * u[d] for d, val in zip(dofs, values) if d >= 0)
        gap = max(0.0, z[0, -1] - wire)
        return (
            0.5 * v @ mass @ v
            + 0.5 * u @ stiffness @ u
            + 0.5 * zv[0] @ pan.mass @ zv[0]
            + 0.5 * z[0] @ pan.stiffness @ z[0]
            - pan.static_force_n @ z[0]
            + 0.5 * k_c * gap**2
        )

    e0 = energy()
    energies, kinetic = [], []
    for _ in range(40):
        sim.step(0.0, 50)
        energies.append(energy())
        _, v = sim.catenary_state
        kinetic.append(0.5 * v @ mass @ v)
    assert max(kinetic) > 0.05  # things move: the pantograph's sudden load sets the wire vibrating
    drift = max(abs(e - e0) for e in energies)
    assert drift < 1e-3 * max(kinetic), (drift, max(kinetic))
    assert not sim.slack_droppers.any()


@MODELS
def test_too_small_uplift_force_loses_contact_and_never_pulls(model):
    weak = simulate("en50318-2002", en50318_pantograph(static_force_n=40.0), 300.0, model=model)
    stats = weak.statistics()[0]
    assert stats["loss_pct"] > 0.5
    assert weak.contact_force_n.min() == 0.0  # separated, never negative (no adhesion)
    nominal = simulate("en50318-2002", "en50318-2002", 300.0, model=model).statistics()[0]
    assert nominal["loss_pct"] == 0.0


@MODELS
def test_two_pantographs_interact_through_the_wire(model):
    dual = simulate("en50318-2002", "en50318-2002", 250.0, n_pantographs=2, spacing_m=200.0, model=model)
    lead, trail = dual.statistics()
    assert abs(trail["sigma"] - lead["sigma"]) > 1.0  # the trailing one meets the leading one's waves
    # The trailing pantograph enters the section 200 m / v after the leading one; its waves close
    # on the leader at c - v. Until then the leader's record equals a solo run.
    solo = simulate("en50318-2002", "en50318-2002", 250.0, model=model)
    c = load_catenary("en50318-2002").wave_speed_m_per_s
    v = 250.0 / 3.6
    enters = int(200.0 / v / dual.dt_s)
    horizon = int((200.0 / v + 0.8 * 200.0 / (c - v)) / dual.dt_s)
    np.testing.assert_array_equal(dual.contact_force_n[0, :enters], solo.contact_force_n[0, :enters])
    np.testing.assert_allclose(dual.contact_force_n[0, :horizon], solo.contact_force_n[0, :horizon], atol=0.5)
    later = slice(horizon, solo.contact_force_n.shape[1])
    assert np.max(np.abs(dual.contact_force_n[0, later] - solo.contact_force_n[0, later])) > 2.0


@MODELS
def test_mean_contact_force_is_uplift_less_the_mean_roof_spring_force(model):
    """Momentum balance of the pantograph over the evaluation section (time T).

    mean(F) = F_up - k_roof mean(z_frame) - c_roof (z_frame(T) - z_frame(0)) / T - sum_i m_i (v_i(T) - v_i(0)) / T
    """
    sim = Simulator("en50318-2002", "en50318-2002", 250.0, record=False, model=model)
    start, end = sim.catenary.config.evaluation_range_m
    forces, frames, states = [], [], []
    while sim.steps_left:
        force = sim.step(0.0)[0]
        if start <= sim.positions_m[0] <= end:
            forces.append(force)
            z, zv = sim.pantograph_state
            frames.append(z[0, 0])
            states.append((z[0], zv[0]))
    duration = (len(forces) - 1) * sim.dt_s
    (z0, v0), (z1, v1) = states[0], states[-1]
    roof: PantographMass = sim.pantograph.config.masses[0]
    masses = np.array([m.mass_kg for m in sim.pantograph.config.masses])
    uplift = sim.pantograph.config.uplift_force_n(250.0)
    spring = roof.stiffness_n_per_m * np.trapezoid(frames, dx=sim.dt_s) / duration
    expected = uplift - spring - roof.damping_n_s_per_m * (z1[0] - z0[0]) / duration - masses @ (v1 - v0) / duration
    measured = np.trapezoid(forces, dx=sim.dt_s) / duration
    assert abs(measured - expected) < 0.05
    assert 1.0 < spring < 5.0  # the frame spring's share: Fm sits 2-4 N below the uplift force
