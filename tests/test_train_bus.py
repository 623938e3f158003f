"""The train bus: the trailing pantograph's observation of the leading one (env option ``train_bus``),
its decoder, and the controllers that use it."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
import scipy.signal
from gymnasium.utils.env_checker import check_env

import pantogym  # noqa: F401  (registers the ids)
from pantogym.controllers.base import Measurements, PlantInfo, TrainBus
from pantogym.controllers.train_bus import LeaderFIRController, LeaderPreviewController, fit_leader_fir, tune_leader_preview
from pantogym.envs.pantograph_env import DEFAULT_TRAIN_BUS_PREVIEW_M

DUAL = "pantogym/DualPantograph-v1"  # benchmark-2015, 320 km/h, 200 m apart: 1 237 control steps a pass
SPACING_STEPS = 450  # 200 m at 320 km/h in 5 ms steps: the trailer is where the leader was 450 steps ago
PREVIEW = (0.0, 2.0, 5.0, 10.0)


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, n).astype(np.float32)


def test_default_off_leaves_the_observations_unchanged():
    for env_id, kwargs in ((DUAL, {"controlled": "trailing"}), (DUAL, {"controlled": "all", "preview_m": (0.0, 5.0)}),
                           ("pantogym/Pantograph-v1", {"observation": "pantograph"})):  # fmt: skip
        default, off = gym.make(env_id, **kwargs), gym.make(env_id, train_bus=False, **kwargs)
        assert default.observation_space == off.observation_space
        a, _ = default.reset(seed=21)
        b, _ = off.reset(seed=21)
        np.testing.assert_array_equal(a, b)
        actions = np.random.default_rng(1).uniform(-1, 1, (300, *default.action_space.shape)).astype(np.float32)
        for step, action in enumerate(actions):
            ra, rb = default.step(action), off.step(action)
            np.testing.assert_array_equal(ra[0], rb[0], err_msg=f"{env_id} {kwargs} step {step}")
            assert ra[1] == rb[1]
    assert gym.make(DUAL, controlled="trailing").observation_space.shape == (9,)


def test_train_bus_holds_the_leaders_own_measurements_now():
    """(a): against the leader's own block in an env controlling both (same seed: same line and the
    same sensor noise; its command 0), and against the simulator's state and force record."""
    bus = gym.make(DUAL, controlled="trailing", train_bus=True).unwrapped
    both = gym.make(DUAL, controlled="all").unwrapped
    assert bus.observation_space.shape == (9 + 6 + len(DEFAULT_TRAIN_BUS_PREVIEW_M),)
    obs, _ = bus.reset(seed=5)
    ref, _ = both.reset(seed=5)
    for step, action in enumerate(_actions(700)):
        np.testing.assert_array_equal(obs[:9], ref[9:], err_msg=f"own block, step {step}")
        np.testing.assert_array_equal(obs[9:15], ref[:6], err_msg=f"train bus, step {step}")
        obs, *_ = bus.step(action[None])
        ref, *_ = both.step(np.array([0.0, action], dtype=np.float32))
    # independently: the leader's head and frame relative to its roof, from the simulator's state
    sim = bus.simulator
    z, zv = sim.pantograph_state
    roof = sim.disturbances.roof_displacement_m[sim.step_index, 0], sim.disturbances.roof_velocity_m_per_s[sim.step_index, 0]
    frame = sim.pantograph.frame_mass
    expected = [(z[0, -1] - roof[0]) / 0.1, zv[0, -1] - roof[1], (z[0, frame] - roof[0]) / 0.1, zv[0, frame] - roof[1]]
    np.testing.assert_allclose(obs[9:13], expected, rtol=1e-6, atol=1e-7)
    assert obs[14] == 0.0  # the leader is not controlled: no actuator force


def _measured_record(env, seed: int, n_steps: int, actions: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
    """Observations of ``n_steps`` and, rebuilt from the simulator's raw force record alone (no sensor
    noise), the leader's measured force (N) and position (m) at each observation."""
    obs, _ = env.reset(seed=seed)
    sim = env.simulator
    initial = sim.contact_force_n[0]  # the sensor starts settled on the static force
    observations = [obs]
    for action in actions[:n_steps]:
        observations.append(env.step(action[None])[0])
    result = sim.result()
    decay = np.exp(-2.0 * np.pi * env.sensor_bandwidth_hz * sim.dt_s)
    sensed = scipy.signal.lfilter([1.0 - decay], [1.0, -decay], result.contact_force_n[0], zi=[decay * initial])[0]
    at = np.arange(1, n_steps + 1) * env.substeps - 1  # the physics sample closing each control period
    force = np.concatenate([[initial], sensed[at]])
    position = np.concatenate([[sim.start_x_m[0]], result.position_m[0, at]])
    return observations, force, position


def test_train_bus_preview_is_the_leaders_measured_force_where_the_trailer_will_be():
    """(b): against the leader's measured force rebuilt from the raw trace, interpolated at the
    trailer's position plus each distance (F_ref before the leader's record starts)."""
    preview = (0.0, 1.0, 2.0, 5.0, 10.0)  # 1 m: between two records (0.44 m apart)
    env = gym.make(DUAL, controlled="trailing", train_bus=True, train_bus_preview_m=preview, sensor_noise_n=0.0).unwrapped
    n = 800
    observations, force, position = _measured_record(env, 8, n, _actions(n, 3))
    reference = env.force_reference_n
    sim = env.simulator
    trailer = sim.start_x_m[1] + sim.speed_m_per_s * (np.arange(n + 1) * env.substeps * sim.dt_s)  # as the env reckons it
    for k in (0, 100, SPACING_STEPS - 30, SPACING_STEPS, SPACING_STEPS + 1, 600, n):
        for b, d in enumerate(preview):
            target = trailer[k] + d
            recorded = position[: k + 1]
            expected = np.interp(target, recorded, force[: k + 1]) if target >= recorded[0] else reference
            assert observations[k][15 + b] == pytest.approx(expected / reference, rel=1e-6), (k, d)
    # at 0 m, from step 450 on: exactly the leader's measurement 450 steps before (the same point)
    later = np.array([o[15] for o in observations[SPACING_STEPS:]])
    now = np.array([o[13] for o in observations[: n + 1 - SPACING_STEPS]])
    np.testing.assert_allclose(later, now, rtol=1e-6)
    assert all(o[15] == 1.0 for o in observations[: SPACING_STEPS - 1])  # no record yet: F_ref


def test_train_bus_preview_carries_the_sensor_noise_and_starts_anew_at_reset():
    bus = gym.make(DUAL, controlled="trailing", train_bus=True).unwrapped
    both = gym.make(DUAL, controlled="all").unwrapped
    actions = _actions(600, 4)
    first = [bus.reset(seed=2)[0]] + [bus.step(a[None])[0] for a in actions]
    leader = [both.reset(seed=2)[0][4]] + [both.step(np.array([0.0, a], dtype=np.float32))[0][4] for a in actions]
    # the measured force with its noise, recorded: at 0 m ahead, the leader's entry 450 steps before
    np.testing.assert_allclose([o[15] for o in first[SPACING_STEPS:]], leader[: len(first) - SPACING_STEPS], rtol=1e-6)
    again = [bus.reset(seed=2)[0]] + [bus.step(a[None])[0] for a in actions]  # a reset mid-pass restarts the record
    np.testing.assert_array_equal(np.array(first), np.array(again))
    copy = pickle.loads(pickle.dumps(bus))  # the record travels with a pickled env
    for a in _actions(20, 9):
        np.testing.assert_array_equal(bus.step(a[None])[0], copy.step(a[None])[0])


def test_vector_env_keeps_a_train_bus_record_per_copy_as_single_envs_do():
    kwargs = dict(controlled="trailing", train_bus=True, train_bus_preview_m=(0.0, 3.0))
    vector = gym.make_vec(DUAL, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(DUAL, num_envs=2, vectorization_mode="sync", **kwargs)
    assert vector.single_observation_space == sync.single_observation_space
    np.testing.assert_array_equal(vector.reset(seed=30)[0], sync.reset(seed=30)[0])
    actions = np.random.default_rng(2).uniform(-1, 1, (1300, 2, 1)).astype(np.float32)
    ended = False
    for step, action in enumerate(actions):  # through the end of the pass and the autoreset after it
        rv, rs = vector.step(action), sync.step(action)
        for name, mine, theirs in zip(("obs", "reward", "terminated", "truncated"), rv[:4], rs[:4]):
            np.testing.assert_array_equal(mine, theirs, err_msg=f"{name} at step {step}")
        ended |= bool(rs[3].any())
    assert ended
    assert not np.array_equal(rv[0][0], rv[0][1])  # two lines, two records


def test_env_checker_passes_with_the_train_bus():
    for kwargs in ({"controlled": "trailing"}, {"controlled": "all", "preview_m": (1.0,)}):
        env = gym.make(DUAL, train_bus=True, **kwargs)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped, skip_render_check=True)
        unexplained = [str(w.message) for w in caught if "infinity" not in str(w.message)]
        assert not unexplained, unexplained


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"train_bus_preview_m": (0.0, -2.0)}, r"train_bus_preview_m\[1\]"),
        ({"train_bus_preview_m": (200.0,)}, "shorter than spacing_m"),
        ({"train_bus_preview_m": 5.0}, "sequence"),
        ({"train_bus_preview_m": ("far",)}, r"train_bus_preview_m\[0\]"),
        ({"n_pantographs": 1}, "n_pantographs must be at least 2"),
        ({"train_bus": "yes"}, "train_bus must be True or False"),
        ({"train_bus": False, "train_bus_preview_m": (1.0,)}, "train_bus=True"),
    ],
)
def test_bad_train_bus_arguments_give_clear_errors(kwargs, match):
    kwargs = {"train_bus": True, "controlled": "trailing", **kwargs}
    with pytest.raises(ValueError, match=match):
        gym.make(DUAL, **kwargs)


def test_single_pantograph_env_refuses_the_train_bus():
    with pytest.raises(ValueError, match="n_pantographs"):
        gym.make("pantogym/Pantograph-v1", train_bus=True)


def test_decoders_read_the_layout_with_the_leader_controlled_too():
    """controlled="all": the leader has none ahead, so its block keeps 9 entries and the trailer's has 19."""
    env = gym.make(DUAL, controlled="all", train_bus=True).unwrapped
    plain = gym.make(DUAL, controlled="all").unwrapped
    plant = PlantInfo.of(env)
    assert plant.block_sizes == (9, 19) and plant.block_offsets == (0, 9) and plant.train_bus_ahead == (-1, 0)
    with pytest.raises(ValueError, match="block_sizes"):
        _ = plant.block_size
    assert PlantInfo.of(plain).block_size == 9 and PlantInfo.of(plain).train_bus_ahead == ()
    obs, _ = env.reset(seed=6)
    ref, _ = plain.reset(seed=6)
    for action in np.random.default_rng(5).uniform(-1, 1, (500, 2)).astype(np.float32):
        obs, *_ = env.step(action)
        ref, *_ = plain.step(action)
    np.testing.assert_array_equal(obs[:9], ref[:9])
    np.testing.assert_array_equal(obs[9:18], ref[9:])
    np.testing.assert_array_equal(obs[18:24], ref[:6])
    mine, theirs = Measurements.decode(obs, plant), Measurements.decode(ref, PlantInfo.of(plain))
    np.testing.assert_array_equal(mine.contact_force_n, theirs.contact_force_n)
    bus = TrainBus.decode(obs, plant)
    assert bus.has_leader.tolist() == [False, True] and np.isnan(bus.contact_force_n[0])
    assert bus.contact_force_n[1] == pytest.approx(theirs.contact_force_n[0])
    assert bus.actuator_force_n[1] == pytest.approx(theirs.actuator_force_n[0])
    assert bus.head_m[1] == pytest.approx(theirs.head_m[0])
    assert bus.preview_force_n[1] == pytest.approx(obs[24:28] * plant.force_reference_n)
    between = bus.preview_force_at(3.5)[1]  # linear between the 2 m and 5 m entries
    assert between == pytest.approx(0.5 * (bus.preview_force_n[1, 1] + bus.preview_force_n[1, 2]))
    with pytest.raises(ValueError, match="outside"):
        bus.preview_force_at(11.0)
    with pytest.raises(ValueError, match="train_bus=True"):
        TrainBus.decode(ref, PlantInfo.of(plain))


def test_leader_preview_controller_commands_against_the_previewed_deviation():
    env = gym.make(DUAL, controlled="trailing", train_bus=True).unwrapped
    plant = PlantInfo.of(env)
    obs, _ = env.reset(seed=1)
    for _ in range(500):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    controller = LeaderPreviewController(plant, gain=0.5, lead_m=2.0)
    previewed = obs[16] * plant.force_reference_n  # the 2 m entry
    assert controller.force_command_n(obs)[0] == pytest.approx(-0.5 * (previewed - plant.force_reference_n))
    with pytest.raises(ValueError, match="lead_m"):
        LeaderPreviewController(plant, gain=0.5, lead_m=12.0)
    with pytest.raises(ValueError, match="train bus"):
        LeaderPreviewController(PlantInfo.of(gym.make(DUAL, controlled="trailing")), gain=0.5, lead_m=2.0)
    # the FIR's first tap is the farthest entry now; its second, that entry one step ago
    fir = LeaderFIRController(plant, [0.0, 1.0])
    fir.reset()
    fir.force_command_n(obs)
    following, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert fir.force_command_n(following)[0] == pytest.approx(-(obs[18] - 1.0) * plant.force_reference_n, rel=1e-6)
    np.testing.assert_allclose(fir.tap_distances_m, [10.0, 10.0 - 320.0 / 3.6 * 0.005])


def test_tune_leader_preview_scores_the_grid_on_the_given_seeds():
    best, record = tune_leader_preview(lambda: gym.make(DUAL, controlled="trailing", train_bus=True), [0], gains=(0.25, 0.5),
                                       leads_m=(2.0,))  # fmt: skip
    assert [(r["gain"], r["lead_m"]) for r in record["searched"]] == [(0.25, 2.0), (0.5, 2.0)]
    assert record["seeds"] == [0] and record["passive_trailing_sigma"] > 0
    if best is not None:
        assert record["best_trailing_sigma"] < record["passive_trailing_sigma"]
    with pytest.raises(ValueError, match="train_bus=True"):
        tune_leader_preview(lambda: gym.make(DUAL, controlled="trailing"), [0])


def test_fit_leader_fir_fits_taps_that_predict_their_own_effect():
    make = lambda: gym.make(DUAL, controlled="trailing", train_bus=True)  # noqa: E731
    taps, record = fit_leader_fir(make, [0], 3, effort_weights=(0.1,))
    assert len(record["taps"][0.1]) == 3 and record["rms_command_n"][0.1] > 0
    assert 0.0 < record["predicted_sigma_ratio"][0.1] < 1.0  # the fit lowers the force's variance on its own data
    if taps is not None:
        assert record["trailing_sigma"][0.1] < record["passive_trailing_sigma"]
    with pytest.raises(ValueError, match="controlled='trailing'"):
        fit_leader_fir(lambda: gym.make(DUAL, controlled="all", train_bus=True), [0], 2)


def test_leader_fir_on_the_lqg_is_fitted_on_the_lqg_loop(monkeypatch):
    # design_case's leader-fir+lqg fits the FIR with the LQG of the trailer closed: the fit's
    # feedback-alone sigma is that of an LQG run on its own, made here independently
    pytest.importorskip("control")
    import pantogym.comparison as comparison
    from pantogym.controllers.lqr import LQGController

    monkeypatch.setattr(comparison, "SELECTION_SEEDS", 1)
    monkeypatch.setattr(comparison, "FORCE_SHARE_TRIALS", (0.4,))
    monkeypatch.setattr(comparison, "LEADER_FIR_TAPS", 3)
    design = comparison.design_case(DUAL, {"controlled": "trailing"}, ["leader-fir+lqg"], [0, 1])
    fit = design.record["leader-fir+lqg_fit"]
    assert fit["seeds"] == [1] and fit["n_taps"] == 3
    env = gym.make(DUAL, controlled="trailing")
    plant = PlantInfo.of(env)
    lqg = LQGController(plant, design.model, comparison.operating_point(lambda **kw: gym.make(DUAL, controlled="trailing", **kw), 0),
                        comparison.authority_harmonics(design.model), 0.4)  # fmt: skip
    alone = comparison.run_episode(env, lqg, 1).statistics[1]["sigma"]
    assert fit["feedback_trailing_sigma"] == pytest.approx(alone, rel=1e-12)
    factory, env_kwargs = design.factories["leader-fir+lqg"]
    if "leader-fir+lqg" in design.record["fallbacks"]:
        assert factory is comparison.PassiveController and env_kwargs == {}
    else:
        controller = factory(PlantInfo.of(gym.make(DUAL, controlled="trailing", **env_kwargs)))
        assert isinstance(controller, LeaderFIRController) and isinstance(controller.feedback, LQGController)
    # on a single pantograph there is no one ahead: passive, recorded as a fallback
    single = comparison.design_case("pantogym/Pantograph-v1", {}, ["leader-fir+lqg"], [0, 1])
    assert "leader-fir+lqg" in single.record["fallbacks"] and single.factories["leader-fir+lqg"][0] is comparison.PassiveController
