"""Constraint contact beside the penalty contact (issue 13, part 2), and the dissipative Newmark
family it needs: each check against something computed here on its own (the textbook Newmark
recurrence, a closed-form static state, the records' own energy and geometry)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.linalg.blas import dsbmv

from pantogym.cli import main
from pantogym.config import load_catenary, load_pantograph
from pantogym.kernels.common import newmark_advance, newmark_coefficients
from pantogym.pantograph import build_pantograph_model
from pantogym.simulator import CONSTRAINT_NUMERICAL_DAMPING, Simulator, simulate
from pantogym.studies import agreement_tolerance, contact_study

# a contact wire with bending stiffness (the constraint contact refuses strings)
LINE, SPEED_KMH = "benchmark-2015", 320.0


@pytest.mark.parametrize("dt", [5e-4, 1e-3, 3.7e-4])
def test_newmark_coefficients_are_average_acceleration_exactly_at_gamma_one_half(dt):
    # the kernels' results with the default options must not move by a bit
    a0, a1, a2, a3, a4, a5, c1, c2 = newmark_coefficients(dt, 0.5)
    assert (a0, a1, a2, a3, a4, a5) == (4.0 / (dt * dt), 2.0 / dt, 4.0 / dt, 1.0, 1.0, 0.0)
    assert (c1, c2) == (4.0 * (4.0 / (dt * dt)), 2.0 * (2.0 / dt))


def _kernel_amplification(omega_dt: float, alpha_n: float) -> np.ndarray:
    """One undamped unit-mass oscillator (dt = 1) stepped in the kernels' (u, q1, q2) form:
    S u+ = M q1 with S = K + a0 M, then common.newmark_advance; the matrix of the map."""
    a0, a1, a2, a3, a4, a5, c1, c2 = newmark_coefficients(1.0, 0.5 + alpha_n)
    columns = []
    for e in np.eye(3):
        u, q1, q2 = e[:1].copy(), e[1:2].copy(), e[2:].copy()
        u_new = q1 / (omega_dt**2 + a0)
        newmark_advance(u, q1, q2, u_new, c1, c2, a2, a3, a4, a5, 0, 1)
        columns.append([u[0], q1[0], q2[0]])
    return np.array(columns).T


def _textbook_amplification(omega_dt: float, alpha_n: float) -> np.ndarray:
    """The same oscillator in Newmark's own (u, v, a) recurrence (Newmark 1959; Hughes 1987, ch. 9)."""
    gamma = 0.5 + alpha_n
    beta = (gamma + 0.5) ** 2 / 4
    w2 = omega_dt**2
    columns = []
    for u, v, a in np.eye(3):
        a_new = -w2 * (u + v + (0.5 - beta) * a) / (1.0 + beta * w2)
        columns.append([u + v + (0.5 - beta) * a + beta * a_new, v + (1.0 - gamma) * a + gamma * a_new, a_new])
    return np.array(columns).T


@pytest.mark.parametrize("alpha_n", [0.0, 0.05, 0.1, 0.3])
def test_kernel_state_update_is_newmarks_recurrence(alpha_n):
    for omega_dt in (0.01, 0.3, 2.0, 1e4):
        kernel = np.sort_complex(np.linalg.eigvals(_kernel_amplification(omega_dt, alpha_n)))
        textbook = np.sort_complex(np.linalg.eigvals(_textbook_amplification(omega_dt, alpha_n)))
        np.testing.assert_allclose(kernel, textbook, atol=1e-7)
    # the family's high-frequency spectral radius, (1 - alpha_N) / (1 + alpha_N)
    radius = max(abs(np.linalg.eigvals(_textbook_amplification(1e5, alpha_n))))
    assert radius == pytest.approx((1 - alpha_n) / (1 + alpha_n), abs=1e-6)
    assert CONSTRAINT_NUMERICAL_DAMPING > 0.0  # the constraint's default damps the highest frequencies


def test_rigid_head_static_state_is_the_closed_form():
    # EN 50318 pantograph: frame (k2 to the roof, k1 to the head), head pinned at the wire height h
    config = load_pantograph("en50318-2002")
    pan = build_pantograph_model(config, 300.0, contact="constraint")
    frame, head = config.masses
    h = 0.012
    z, force = pan.static_state(h)
    k1, k2 = head.stiffness_n_per_m, frame.stiffness_n_per_m
    f_frame = pan.static_force_n[0]
    z_frame = (f_frame + k1 * h) / (k1 + k2)
    assert z[1] == h
    assert z[0] == pytest.approx(z_frame, rel=1e-12)
    assert force == pytest.approx(f_frame + pan.static_force_n[1] - k2 * z_frame, rel=1e-12)  # what the roof spring leaves
    stiff = dataclasses.replace(config, contact_stiffness_n_per_m=1e12)
    assert force == pytest.approx(build_pantograph_model(stiff, 300.0).static_state(h)[1], abs=1e-6)


@pytest.mark.parametrize("model", ["modal", "exact"])
def test_penalty_contact_converges_to_the_constraint_contact(model):
    rows = contact_study(LINE, LINE, SPEED_KMH, model=model)
    penalty, constraint = rows[:-1], rows[-1]
    assert constraint["contact"] == "constraint" and len(penalty) >= 4
    differences = [r["max_force_difference_n"] for r in penalty]
    # the exact model's rigid head is sensitive to round-off near the limit (builds of the same code
    # differ by 0.4 N in max |dF| at 1e7-1e8 N/m: lift-offs at the curvature jumps), so there the
    # decades must fall only until 1e6 N/m
    falling = differences if model == "modal" else differences[:3]
    assert all(b < a for a, b in zip(falling, falling[1:])), differences
    assert differences[-1] < differences[0] / 20
    for key in ("fm", "sigma", "max", "min"):  # the 20 Hz-filtered statistics
        changes = [abs(r[f"{key}_change"]) for r in penalty]
        assert changes[-1] < 0.05 * changes[0] + 0.05, (key, changes)
        assert changes[-1] <= 0.01 * abs(constraint[key]) + 0.05, (key, changes)
    # the EN 50318 contact spring is 4 N softer in sigma than the rigid head on this line
    assert penalty[0]["sigma_change"] > 2.0


def test_constraint_contact_agrees_between_the_models():
    stats = {m: simulate(LINE, LINE, SPEED_KMH, model=m, contact="constraint", progress=False).statistics()[0] for m in ("modal", "exact")}
    for key in ("fm", "sigma", "stat_max", "stat_min", "max", "min", "uplift_support_mm"):
        exact = stats["exact"][key]
        assert abs(stats["modal"][key] - exact) <= agreement_tolerance(key, exact), (key, stats["modal"][key], exact)


def _undamped() -> tuple:
    cat = load_catenary(LINE)
    cat = dataclasses.replace(cat, damping=dataclasses.replace(cat.damping, alpha_per_s=0.0, beta_s=0.0))
    pan = load_pantograph(LINE)
    pan = dataclasses.replace(pan, masses=tuple(dataclasses.replace(m, damping_n_s_per_m=0.0) for m in pan.masses))
    return cat, pan


def _wire_height_m(sim: Simulator, x: float, u: np.ndarray) -> float:
    """The contact wire's height at x from the FE state (static plus dynamic)."""
    dofs, values, _, _ = sim.catenary.contact_interpolation(x)
    return float(sum(v * u[d] for d, v in zip(dofs, values) if d >= 0) + sim.catenary.contact_wire_height_m(x)[0])


def _energy_record(contact: str, numerical_damping: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Mechanical energy change and the contact's work on the train's path, damping off.

    E = 1/2 v'Mv + 1/2 u'Ku (less what slack droppers do not store) + the pantograph's kinetic and
    spring energy - the uplift's potential (+ the contact spring's 1/2 F^2/k). With a frictionless
    vertical contact moving at V, dE/dt = -F V dw/dx at the contact point: the only work done on
    the system (the uplift is in E)."""
    cat, pan = _undamped()
    sim = Simulator(cat, pan, 250.0, model="exact", contact=contact, numerical_damping=numerical_damping, record=False, start_m=110.0)
    fe, p = sim.catenary, sim.pantograph
    dc, dm, kd, t0 = fe.dropper_contact_dof, fe.dropper_messenger_dof, fe.dropper_stiffness_n_per_m, fe.dropper_tension_n

    def sbmv(band, x):
        return dsbmv(band.shape[0] - 1, 1.0, band, x, lower=1)

    def state() -> tuple[float, float]:
        u, v = sim.catenary_state
        z, zv = (a[0] for a in sim.pantograph_state)
        force = float(sim.contact_force_n[0])
        stretch = np.where(dm >= 0, u[dm], 0.0) - np.where(dc >= 0, u[dc], 0.0) + t0 / kd
        energy = 0.5 * v @ sbmv(fe.mass_band, v) + 0.5 * u @ sbmv(fe.stiffness_band, u) - 0.5 * np.sum(kd * np.minimum(stretch, 0.0) ** 2)
        energy += 0.5 * zv @ p.mass @ zv + 0.5 * z @ p.stiffness @ z - p.static_force_n @ z
        if math.isfinite(p.contact_stiffness_n_per_m):
            energy += 0.5 * force**2 / p.contact_stiffness_n_per_m
        x, d = float(sim.positions_m[0]), 1e-5
        slope = (_wire_height_m(sim, x + d, u) - _wire_height_m(sim, x - d, u)) / (2 * d)
        return energy, -force * sim.speed_m_per_s * slope

    energy, power = np.zeros(n_steps + 1), np.zeros(n_steps + 1)
    energy[0], power[0] = state()
    for i in range(n_steps):
        sim.step()
        energy[i + 1], power[i + 1] = state()
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * sim.dt_s)])
    return energy - energy[0], work


def test_energy_balance_with_damping_off():
    # penalty, average acceleration: the balance holds (measured: 0.03 J of 13 J over 1 s)
    change, work = _energy_record("penalty", 0.0, 2000)
    assert np.abs(change).max() > 5.0  # the pass does move energy
    assert np.abs(change - work).max() < 0.01 * np.abs(change).max()
    # constraint, its default Newmark damping: a rigid unilateral contact lands without rebound and the
    # damping takes the step-to-step force error out, so energy can be lost but never made
    change, work = _energy_record("constraint", CONSTRAINT_NUMERICAL_DAMPING, 2000)
    assert np.abs(change).max() > 5.0
    assert (change - work).max() < 1e-3 * np.abs(change).max()
    assert (work - change)[-1] < 0.25 * np.abs(change).max()  # measured 2.2 J of 11.3 J


def test_rigid_head_follows_the_wire_and_lifts_off_at_low_uplift():
    pan = load_pantograph(LINE)
    # 70 N less static uplift: the aerodynamic uplift alone holds the head up (Fm 158 -> 95 N)
    low = dataclasses.replace(pan, uplift=dataclasses.replace(pan.uplift, static_force_n=pan.uplift.static_force_n - 70.0))
    sim = Simulator(LINE, low, SPEED_KMH, model="exact", contact="constraint", record=False, start_m=220.0)
    pressed, lifted = [], []
    for _ in range(2000):
        sim.step()
        u, _ = sim.catenary_state
        head = float(sim.pantograph_state[0][0, -1])
        gap = head - _wire_height_m(sim, float(sim.positions_m[0]), u)
        (pressed if sim.contact_force_n[0] > 0.0 else lifted).append(gap)
    assert len(lifted) > 20 and len(pressed) > 1000  # contact is lost for a while, then found again
    assert np.abs(pressed).max() < 1e-9  # pressed, the head is on the wire (m)
    assert np.max(lifted) <= 1e-12 and np.min(lifted) < -5e-4  # lifted, below it (measured: by up to 1.4 mm)
    # on the modal model, whose loss of contact is not the exact model's mesh artefact (docs/contact.md)
    nominal = simulate(LINE, LINE, SPEED_KMH, contact="constraint", progress=False).statistics()[0]["loss_pct"]
    weak = simulate(LINE, low, SPEED_KMH, contact="constraint", progress=False).statistics()[0]["loss_pct"]
    assert weak > nominal + 3.0  # measured: 10.0 % against 4.2 % (the penalty spring: 1.5 % against 0 %)


def test_constraint_contact_is_refused_on_a_string_and_bad_options_are_named():
    with pytest.raises(ValueError, match="bending stiffness.*en50318-2002"):
        Simulator("en50318-2002", "en50318-2002", 300.0, contact="constraint")
    for bad in ("rigid", "", None):
        with pytest.raises(ValueError, match="contact must be one of"):
            Simulator(LINE, LINE, SPEED_KMH, contact=bad)
    for bad in (-0.1, 0.6, math.nan, math.inf, True, "0.1"):
        with pytest.raises(ValueError, match="numerical_damping"):
            Simulator(LINE, LINE, SPEED_KMH, numerical_damping=bad)


def test_cli_simulate_with_the_constraint_contact(capsys):
    assert main(["simulate", "--catenary", LINE, "--pantograph", LINE, "--speed", "320", "--contact", "constraint", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"loss_pct"' in out and '"sigma"' in out


def test_cli_contact_prints_the_convergence_table(capsys):
    assert main(["contact"]) == 0
    out = capsys.readouterr().out
    assert "modal model" in out and out.count("penalty ") == 5 and "constraint  inf" in out
    assert main(["contact", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["contact"] for r in rows] == ["penalty"] * 5 + ["constraint"] and rows[-1]["dt_s"] == 5e-4
