"""The native vector environment against Gymnasium's SyncVectorEnv of single envs, its options,
the observation options, rendering, and the stable-baselines3 adapter."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import pantogym  # noqa: F401  (registers the ids)
from pantogym.envs import PantographEnv, PantographVectorEnv

# en50318-2002 at 350 km/h: the cheapest physics of the shipped cases, 1 234 control steps a pass;
# the tests run through an episode's end and the autoreset after it
ENV = "pantogym/Pantograph-v1"
SHORT = {"catenary": "en50318-2002", "pantograph": "en50318-2002", "speed_kmh": 350.0}


def _compare_step(vector_result, sync_result, step):
    for name, mine, theirs in zip(("obs", "reward", "terminated", "truncated"), vector_result[:4], sync_result[:4]):
        np.testing.assert_array_equal(mine, theirs, err_msg=f"{name} at step {step}")
    mine, theirs = vector_result[4], sync_result[4]
    for key in ("reward_force", "reward_loss", "reward_effort", "reward_termination", "contact_force_n", "actuator_force_n"):
        assert (key in mine) == (key in theirs), (key, step)
        if key in theirs:
            np.testing.assert_array_equal(mine[f"_{key}"], theirs[f"_{key}"])
            np.testing.assert_array_equal(mine[key], theirs[key], err_msg=f"{key} at step {step}")
    assert ("statistics" in mine) == ("statistics" in theirs)
    if "statistics" in theirs:
        np.testing.assert_array_equal(mine["_statistics"], theirs["_statistics"])
        for a, b in zip(mine["statistics"][theirs["_statistics"]], theirs["statistics"][theirs["_statistics"]]):
            assert a == b


def test_vector_env_charges_a_terminated_episode_as_the_single_env_does():
    import dataclasses

    from pantogym.config import load_pantograph

    pantograph = load_pantograph("en50318-2002")  # uplift 70 N: the actuator's -100 N pulls the head off the wire
    weak = dataclasses.replace(pantograph, uplift=dataclasses.replace(pantograph.uplift, static_force_n=70.0))
    kwargs = {**SHORT, "pantograph": weak}
    vector = gym.make_vec(ENV, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(ENV, num_envs=2, vectorization_mode="sync", **kwargs)
    vector.reset(seed=3)
    sync.reset(seed=3)
    actions = np.array([[-1.0], [0.0]], dtype=np.float32)  # copy 0 leaves the wire, copy 1 stays on it
    for step in range(1240):
        result_v, result_s = vector.step(actions), sync.step(actions)
        _compare_step(result_v, result_s, step)
        if result_s[2][0]:
            assert result_v[4]["reward_termination"][0] < 0.0 and result_v[4]["reward_termination"][1] == 0.0
            return
    raise AssertionError("copy 0 did not leave the wire")


@pytest.mark.parametrize("autoreset_mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_env_agrees_step_for_step_with_single_envs(autoreset_mode):
    n = 3
    vector = gym.make_vec(ENV, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=autoreset_mode, **SHORT)
    sync = gym.make_vec(ENV, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": autoreset_mode}, **SHORT)
    assert isinstance(vector, PantographVectorEnv)
    assert vector.metadata["autoreset_mode"] == autoreset_mode
    assert vector.single_observation_space == sync.single_observation_space
    assert vector.action_space == sync.action_space
    obs_v, _ = vector.reset(seed=11)
    obs_s, _ = sync.reset(seed=11)
    np.testing.assert_array_equal(obs_v, obs_s)
    rng = np.random.default_rng(0)
    ended_at = None
    for step in range(1240):
        actions = rng.uniform(-1.2, 1.2, (n, 1)).astype(np.float32)  # beyond the limit too: clipped alike
        result_v, result_s = vector.step(actions), sync.step(actions)
        _compare_step(result_v, result_s, step)
        if np.any(result_s[2] | result_s[3]):
            ended_at = step
        if "final_obs" in result_s[4]:  # same-step autoreset: the ended episode's last obs and info
            ended = result_s[4]["_final_obs"]
            np.testing.assert_array_equal(result_v[4]["_final_obs"], ended)
            for a, b in zip(result_v[4]["final_obs"][ended], result_s[4]["final_obs"][ended]):
                np.testing.assert_array_equal(a, b)
            mine, theirs = result_v[4]["final_info"], result_s[4]["final_info"]
            assert sorted(mine) == sorted(theirs) and "statistics" in theirs
            for key in theirs:
                assert [mine[key][i] for i in np.flatnonzero(ended)] == [theirs[key][i] for i in np.flatnonzero(ended)], key
    assert ended_at is not None and ended_at < 1238  # the test went past an episode's end and the reset after it


def test_threads_do_not_change_the_results_and_dual_pantograph_vectorises():
    kwargs = dict(num_envs=4, vectorization_mode="vector_entry_point")
    threaded = gym.make_vec("pantogym/DualPantograph-v1", threads=True, **kwargs)
    serial = gym.make_vec("pantogym/DualPantograph-v1", threads=False, **kwargs)
    assert threaded.action_space.shape == (4, 2)
    a, _ = threaded.reset(seed=3)
    b, _ = serial.reset(seed=3)
    np.testing.assert_array_equal(a, b)
    actions = np.random.default_rng(1).uniform(-1, 1, (60, 4, 2))
    for act in actions:
        ra, rb = threaded.step(act), serial.step(act)
        for x, y in zip(ra[:4], rb[:4]):
            np.testing.assert_array_equal(x, y)
    assert not np.array_equal(ra[0][0], ra[0][1])  # the copies' sensor noise differs (seeds 3, 4)


def test_vector_env_reset_options_and_errors():
    vector = gym.make_vec("pantogym/Pantograph-v1", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(RuntimeError, match="reset"):
        vector.step(np.zeros((2, 1)))
    first, _ = vector.reset(seed=[5, None])
    for _ in range(3):
        vector.step(np.zeros((2, 1)))
    partly, _ = vector.reset(seed=[5, None], options={"reset_mask": np.array([True, False])})
    np.testing.assert_array_equal(partly[0], first[0])  # copy 0 restarted from the same seed
    assert not np.array_equal(partly[1], first[1])  # copy 1 kept running
    with pytest.raises(ValueError, match="finite"):
        vector.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="shape"):
        vector.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="reset_mask"):
        vector.reset(options={"reset_mask": [1, 0]})
    with pytest.raises(ValueError, match="unknown reset options"):
        vector.reset(options={"speed": 1})
    with pytest.raises(ValueError, match="num_envs"):
        PantographVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        PantographVectorEnv(num_envs=2, autoreset_mode="disabled")
    with pytest.raises(ValueError, match="speed_kmh"):
        gym.make_vec("pantogym/Pantograph-v1", num_envs=2, vectorization_mode="vector_entry_point", speed_kmh=-1.0)


def test_preview_observation_holds_the_static_height_and_elasticity_ahead():
    preview = (0.0, 7.5, 20.0)
    env = gym.make("pantogym/Pantograph-v1", preview_m=preview, sensor_noise_n=0.0).unwrapped
    obs, _ = env.reset(seed=0)
    assert obs.shape == (9 + 2 * len(preview),)
    for _ in range(400):  # 2 s in: 178 m along the track
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    sim = env.simulator
    x = sim.positions_m[0] + np.array(preview)
    station_x, height = sim.static_contact_height_m
    np.testing.assert_allclose(obs[9::2] * 0.1, np.interp(x, station_x, height), atol=2e-4)  # m, float32 and a 0.5 m table
    # elasticity: an independent static solve at the exact points (the observation reads a 0.5 m table)
    np.testing.assert_allclose(obs[10::2], sim.catenary.static_elasticity_mm_per_n(x), rtol=0.02)
    with pytest.raises(ValueError, match=r"preview_m\[1\]"):
        gym.make("pantogym/Pantograph-v1", preview_m=(1.0, -2.0))


def test_full_state_observation_is_the_simulator_state():
    env = gym.make("pantogym/Pantograph-v1", model="exact", observation="full", sensor_noise_n=0.0).unwrapped
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.array([0.5], dtype=np.float32))
    sim = env.simulator
    z, zv = sim.pantograph_state
    u, v = sim.catenary_state
    n_m = z.shape[1]
    masses = obs[9 : 9 + 2 * n_m].reshape(n_m, 2)
    # the pantograph's displacements as a sensor on the moving roof sees them
    roof, roof_velocity = sim.disturbances.roof_displacement_m[sim.step_index, 0], sim.disturbances.roof_velocity_m_per_s[sim.step_index, 0]
    assert abs(roof) > 1e-5
    np.testing.assert_allclose(masses[:, 0] * 0.1, z[0] - roof, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(masses[:, 1], zv[0] - roof_velocity, rtol=1e-5, atol=1e-7)
    catenary = obs[9 + 2 * n_m :]
    assert catenary.shape == (2 * len(u),)
    np.testing.assert_allclose(catenary[: len(u)] * 0.1, u, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(catenary[len(u) :], v, rtol=1e-5, atol=1e-7)
    pantograph_only = gym.make("pantogym/Pantograph-v1", model="exact", observation="pantograph", sensor_noise_n=0.0).unwrapped
    obs_p, _ = pantograph_only.reset(seed=0)
    for _ in range(30):
        obs_p, *_ = pantograph_only.step(np.array([0.5], dtype=np.float32))
    np.testing.assert_array_equal(obs_p, obs[: 9 + 2 * n_m])  # the masses without the catenary
    with pytest.raises(ValueError, match="observation"):
        gym.make("pantogym/Pantograph-v1", observation="everything")
    with pytest.raises(ValueError, match="state size changes"):
        gym.make("pantogym/PantographRandomized-v1", observation="full")


def test_rgb_array_render_draws_the_wire_and_the_force():
    pytest.importorskip("matplotlib")
    env = gym.make("pantogym/DualPantograph-v1", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 10  # not a blank canvas
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("pantogym/Pantograph-v1", render_mode="rgb_array").unwrapped)  # renders and checks the frame
    assert not [str(w.message) for w in caught if "infinity" not in str(w.message)]  # unbounded Box: see test_envs
    with pytest.raises(ValueError, match="render_mode"):
        PantographEnv(render_mode="ansi")


def test_sb3_adapter_reports_episode_ends_and_ppo_trains_through_it():
    sb3 = pytest.importorskip("stable_baselines3")
    torch = pytest.importorskip("torch")
    from stable_baselines3.common.vec_env import VecMonitor

    from pantogym.envs.sb3 import SB3VecEnv, make_sb3_vec_env

    env = make_sb3_vec_env("pantogym/Pantograph-v1", n_envs=2, seed=0, **SHORT)
    reference = gym.make_vec(ENV, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="same_step", **SHORT)
    obs = env.reset()
    np.testing.assert_array_equal(obs, reference.reset(seed=0)[0])
    for _ in range(1240):
        env.step_async(np.zeros((2, 1)))
        obs, rewards, dones, infos = env.step_wait()
        ref_obs, ref_rewards, terminated, truncated, ref_infos = reference.step(np.zeros((2, 1)))
        np.testing.assert_array_equal(obs, ref_obs)
        np.testing.assert_array_equal(rewards, ref_rewards.astype(np.float32))
        if dones.any():
            break
    assert dones.all() and truncated.all()
    for i in range(2):
        np.testing.assert_array_equal(infos[i]["terminal_observation"], ref_infos["final_obs"][i])
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["statistics"][0]["sigma"] > 0
    with pytest.raises(ValueError, match="same_step"):
        SB3VecEnv(gym.make_vec("pantogym/Pantograph-v1", num_envs=2, vectorization_mode="vector_entry_point"))

    torch.set_num_threads(1)
    train = VecMonitor(make_sb3_vec_env("pantogym/Pantograph-v1", n_envs=4, seed=0, **SHORT))
    model = sb3.PPO("MlpPolicy", train, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=512)
    assert model.num_timesteps >= 512


def test_a_batch_refuses_a_period_past_the_end_of_a_pass_and_moves_no_copy():
    from pantogym.simulator import SimulationError

    env = PantographEnv(catenary="en50318-2002", pantograph="en50318-2002", speed_kmh=300.0, disturbances=None)
    fresh, spent = env.simulator, env._new_simulator()
    batch = env._new_batch([fresh, spent])
    spent.step(0.0, spent.steps_left - batch.substeps + 1)  # less than a control period left
    before = [s.step_index for s in (fresh, spent)]
    with pytest.raises(SimulationError, match="copy 1 reached the end of its pass; reset it before stepping"):
        batch.step(np.zeros((2, 1)), np.zeros((2, 1)), threads=False)
    assert [s.step_index for s in (fresh, spent)] == before  # the copy with periods left did not move either
    # the last whole period ends the pass: truncated there, with the steps of the pass all run
    spent.reset()
    spent.step(0.0, spent.steps_left - batch.substeps)
    report = batch.step(np.zeros((2, 1)), np.zeros((2, 1)), threads=False)
    assert report.truncated.tolist() == [False, True] and not report.terminated.any()
    assert spent.steps_left == 0
