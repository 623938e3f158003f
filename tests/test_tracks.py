"""Neighbouring tracks on shared supports (issue 13, part 1): the coupled model's matrices and statics."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from pantogym.catenary.model import build_catenary_model
from pantogym.catenary.tracks import couple_modal, couple_tracks, track_models
from pantogym.config import ConfigError, load_catenary, load_neighbour
from pantogym.simulator import simulate
from pantogym.studies import agreement_tolerance

CATENARY = "en50318-2002"


@pytest.fixture(scope="module")
def own():
    return build_catenary_model(CATENARY)


def _sparse(band: np.ndarray) -> scipy.sparse.csr_matrix:
    """The full symmetric matrix of a lower band, assembled here on its own."""
    p, n = band.shape[0] - 1, band.shape[1]
    diagonals = [band[k, : n - k] for k in range(p + 1)]
    lower = scipy.sparse.diags(diagonals, [-k for k in range(p + 1)], shape=(n, n))
    return (lower + scipy.sparse.triu(lower.T, 1)).tocsr()


def _with_supports(name: str, **changes) -> object:
    config = load_neighbour(name)
    return dataclasses.replace(config, supports=dataclasses.replace(config.supports, **changes))


def test_rigid_supports_leave_two_single_tracks(own):
    coupled = couple_tracks(own, _with_supports("portal", rigid=True))
    assert np.all(coupled.structure_dof == -1)
    assert coupled.n_dofs == 2 * own.n_dofs
    m, k = _sparse(coupled.mass_band), _sparse(coupled.stiffness_band)
    for t in range(2):
        dofs = coupled.track_dof[t]
        assert np.all(dofs >= 0) and len(np.unique(dofs)) == own.n_dofs
        assert (abs(m[dofs][:, dofs] - _sparse(own.mass_band)) > 0).nnz == 0
        assert (abs(k[dofs][:, dofs] - _sparse(own.stiffness_band)) > 0).nnz == 0
    cross = np.ix_(coupled.track_dof[0], coupled.track_dof[1])
    assert k[cross[0], cross[1]].nnz == 0 and m[cross[0], cross[1]].nnz == 0


def _track_reaction(model, on_structure: bool, k_sa: float, load: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Force (N, upwards on the structures) that one track, alone, applies to the structures at the
    inner supports when they sit at heights ``delta`` and the track carries the FE load ``load``:
    a static solve of that track with its messenger supports (when they rest on the structures)
    prescribed and its steady arms' ground ends moved."""
    k = _sparse(model.stiffness_band).tolil()
    s_sup = np.searchsorted(model.station_x_m, model.support_x_m - 1e-9)[1:-1]
    contact = model.contact_dofs[s_sup, 0]
    messenger = model.messenger_dofs[s_sup, 0]
    if on_structure:
        for d in messenger:
            k[d, d] -= 1.0  # the rebuild's support spring (track_models)
    k = k.tocsr()
    n = model.n_dofs
    f = load + np.bincount(contact, weights=k_sa * delta, minlength=n)  # K holds the steady arms' k_sa u_c; their ground ends move
    u = np.zeros(n)
    fixed = messenger if on_structure else np.array([], dtype=np.int64)
    u[fixed] = delta
    free = np.setdiff1d(np.arange(n), fixed)
    u[free] = scipy.sparse.linalg.spsolve(k[free][:, free].tocsc(), f[free] - k[free][:, fixed] @ u[fixed])
    reaction = k_sa * (u[contact] - delta)  # the steady arm pulls the structure towards the wire
    if on_structure:
        reaction = reaction - (k @ u - f)[messenger]  # the force the messenger exerts on its support
    else:
        spring = model.config.messenger_support.stiffness_n_per_m
        reaction = reaction + spring * (u[messenger] - delta)
    return reaction


@pytest.mark.parametrize("name", ["portal", "headspan"])
def test_static_load_on_one_track_moves_the_other_tracks_support(own, name):
    """An upward 100 N at mid-span of span 5 of track 0's contact wire: the coupled model's static
    solve against an independent one (each track solved alone for its force on the structures,
    the structures' equilibrium solved for their heights)."""
    neighbour = load_neighbour(name)
    coupled = couple_tracks(own, neighbour)
    models, on_structure = track_models(own, neighbour)
    x = own.support_x_m[4] + 0.5 * (own.support_x_m[5] - own.support_x_m[4])
    dofs, values, _, _ = models[0].contact_interpolation(x)
    load = np.zeros(models[0].n_dofs)
    load[dofs[dofs >= 0]] = 100.0 * values[dofs >= 0]
    composite_load = np.zeros(coupled.n_dofs)
    composite_load[coupled.track_dof[0]] = load
    u = scipy.linalg.solveh_banded(coupled.stiffness_band, composite_load, lower=True)
    inner = coupled.structure_dof[1:-1]
    delta_coupled = u[inner]

    # independent: the structures' heights from k_s delta + sum_t (R_t delta + f_t0) = 0, with each
    # track's reaction R_t found column by column from its own solves
    n_s = len(inner)
    k_sa = [m.config.steady_arm.stiffness_n_per_m for m in models]
    loads = [load, np.zeros(models[1].n_dofs)]

    def reaction(delta: np.ndarray) -> np.ndarray:
        return sum(_track_reaction(models[t], on_structure[t], k_sa[t], loads[t], delta) for t in range(2))

    f0 = reaction(np.zeros(n_s))
    columns = np.column_stack([reaction(np.eye(n_s)[i]) - f0 for i in range(n_s)])
    delta = np.linalg.solve(neighbour.supports.stiffness_n_per_m * np.eye(n_s) - columns, f0)
    np.testing.assert_allclose(delta_coupled, delta, rtol=1e-7, atol=1e-12)
    # the pull goes up through the structures next to the loaded span, and the other track follows
    assert delta[3] > 0 and delta[4] > 0
    other_contact = coupled.support_contact_dof[len(own.support_x_m) :][1:-1]
    assert u[other_contact[3]] > 0


def test_softer_supports_couple_more(own):
    """The other track's lift grows as the structures soften, by less than their stiffness ratio:
    the structure's lift is F_s / (k_s + k_tracks), with the tracks' own stiffness the same in both."""
    lifts, stiffness = {}, {}
    for name in ("portal", "headspan"):
        neighbour = load_neighbour(name)
        stiffness[name] = neighbour.supports.stiffness_n_per_m
        coupled = couple_tracks(own, neighbour)
        f = np.zeros(coupled.n_dofs)
        f[coupled.support_contact_dof[5]] = 100.0  # at the own track's steady arm 5
        u = scipy.linalg.solveh_banded(coupled.stiffness_band, f, lower=True)
        lifts[name] = u[coupled.support_contact_dof[len(own.support_x_m) + 5]]
    assert lifts["portal"] > 0
    assert 1.0 < lifts["headspan"] / lifts["portal"] < stiffness["portal"] / stiffness["headspan"]


def test_modal_composition_is_exact_with_every_mode(own):
    """With every mode kept the two reductions are exact, and so is their composition: its static
    response equals the coupled FE model's."""
    coupled = couple_tracks(own, load_neighbour("headspan"))
    modal = couple_modal(coupled, cutoff_hz=np.inf)
    f_fe = np.zeros(coupled.tracks[0].n_dofs)
    f_fe[coupled.tracks[0].support_contact_dof[5] - 3] = 50.0  # a contact-wire DOF inside span 5
    u_fe = scipy.linalg.solveh_banded(coupled.stiffness_band, np.bincount(coupled.track_dof[0], f_fe, coupled.n_dofs), lower=True)
    rows, _, values = modal.tracks[0].project(np.flatnonzero(f_fe), np.zeros(1, dtype=np.int64), f_fe[f_fe != 0], 1)
    own_b = modal.tracks[0].n_boundary
    reduced = np.zeros(modal.n_dofs)
    boundary = rows < own_b
    np.add.at(reduced, modal.boundary_dof[0][rows[boundary]], values[boundary])
    np.add.at(reduced, modal.n_boundary + rows[~boundary] - own_b, values[~boundary])
    u_red = np.zeros(modal.n_dofs)
    u_red[: modal.n_boundary] = scipy.linalg.solveh_banded(modal.boundary_stiffness_band, reduced[: modal.n_boundary], lower=True)
    u_red[modal.n_boundary :] = reduced[modal.n_boundary :] / modal.mode_eigenvalue  # the modes do not couple statically
    np.testing.assert_allclose(modal.to_full(u_red), u_fe, rtol=0.0, atol=1e-9 * np.abs(u_fe).max())


def test_tracks_must_share_stations(own, tmp_path):
    other = tmp_path / "other.toml"
    text = (own.config.source and open(own.config.source).read()).replace("count = 10", "count = 8")
    other.write_text(text)
    neighbour = dataclasses.replace(load_neighbour("portal"), catenary=str(other))
    with pytest.raises(ConfigError, match="FE stations differ"):
        couple_tracks(own, neighbour)


def test_neighbour_config_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[train]\ndirection = "backwards"\n')
    with pytest.raises(ConfigError, match="train.direction: must be one of"):
        load_neighbour(bad)
    bad.write_text('name = "bad"\n[supports]\nstiffness_n_per_m = -1.0\n')
    with pytest.raises(ConfigError, match="supports.stiffness_n_per_m: must be > 0"):
        load_neighbour(bad)


# -- the coupled system in the simulator and the environment ------------------------------------

SPEED_KMH = 300.0


def _neighbour(name: str, **train) -> object:
    config = load_neighbour(name)
    return dataclasses.replace(config, train=dataclasses.replace(config.train, **train))


@pytest.fixture(scope="module")
def single_runs():
    return {model: simulate(CATENARY, CATENARY, SPEED_KMH, model=model, progress=False) for model in ("modal", "exact")}


@pytest.mark.parametrize("model", ["modal", "exact"])
def test_rigid_supports_reproduce_the_single_track_on_both(single_runs, model):
    """Uncoupled, each track runs as alone: the own train as the single-track run, and the train on
    the other track, entering at the far end the opposite way, as its mirror image (the EN 50318
    section is symmetric). To round-off: the coupled system's band is wider, so its solves add in
    another order (measured 2e-9 N modal, 5e-9 N exact)."""
    single = single_runs[model]
    both = simulate(CATENARY, CATENARY, SPEED_KMH, model=model, progress=False, neighbour=_with_supports("portal", rigid=True))
    assert both.contact_force_n.shape == (2, single.contact_force_n.shape[1])
    np.testing.assert_allclose(both.contact_force_n[0], single.contact_force_n[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(both.head_displacement_m[0], single.head_displacement_m[0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(both.contact_force_n[1], single.contact_force_n[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(both.position_m[1], load_catenary(CATENARY).section_length_m - single.position_m[0], rtol=0, atol=1e-9)
    assert list(both.pantograph_track) == [0, 1]
    own, other = both.statistics()
    assert own == pytest.approx(single.statistics()[0], abs=1e-6)
    assert other["uplift_support_mm"] == pytest.approx(own["uplift_support_mm"], abs=1e-3)  # its own track's supports


def test_a_passing_train_reaches_the_own_track_through_soft_supports():
    """Headspans: the other train changes the own contact force (it passes at mid-section); on rigid
    supports it does not, to round-off."""
    runs = {}
    for supports in ("headspan", "rigid"):
        base = load_neighbour("headspan") if supports == "headspan" else _with_supports("headspan", rigid=True)
        for n in (0, 1):
            config = dataclasses.replace(base, train=dataclasses.replace(base.train, n_pantographs=n))
            runs[supports, n] = simulate(CATENARY, CATENARY, SPEED_KMH, progress=False, neighbour=config).contact_force_n[0]
    coupled = np.abs(runs["headspan", 1] - runs["headspan", 0]).max()
    uncoupled = np.abs(runs["rigid", 1] - runs["rigid", 0]).max()
    assert coupled > 5.0 and uncoupled < 1e-9, (coupled, uncoupled)


def test_modal_agrees_with_exact_on_coupled_tracks():
    """The modal issue's agreement tolerances (2 %, 1 N below 50 N, 1 mm uplift) on the strongly
    coupled case, both trains' statistics."""
    stats = {
        model: simulate(CATENARY, CATENARY, SPEED_KMH, model=model, progress=False, neighbour="headspan").statistics()
        for model in ("modal", "exact")
    }
    for p in range(2):
        for key, exact in stats["exact"][p].items():
            assert abs(stats["modal"][p][key] - exact) <= agreement_tolerance(key, exact) + 1e-12, (p, key, stats["modal"][p][key], exact)


def test_env_with_a_neighbouring_train():
    """The agent's plant gains the other track and train; its observation, actions, reward and
    statistics stay its own train's, and a passive pass equals the simulator's run."""
    kwargs = dict(disturbances=None, sensor_noise_n=0.0)
    env = gym.make("pantogym/Pantograph-v1", neighbour="headspan", **kwargs)
    alone = gym.make("pantogym/Pantograph-v1", **kwargs)
    obs, _ = env.reset(seed=3)
    assert env.observation_space == alone.observation_space and env.action_space == alone.action_space
    assert obs.shape == alone.reset(seed=3)[0].shape
    done, info = False, {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        done = terminated or truncated
    assert truncated and not terminated
    assert len(info["statistics"]) == 1
    sim = env.unwrapped.simulator
    assert sim.n_simulated_pantographs == 2
    reference = simulate("benchmark-2015", "benchmark-2015", 320.0, progress=False, neighbour="headspan")
    np.testing.assert_allclose(sim.result().contact_force_n, reference.contact_force_n[:, : sim.step_index], rtol=0, atol=1e-9)
