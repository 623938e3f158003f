"""The Gymnasium environments: API contract, determinism, errors, and the statistics they report."""

from __future__ import annotations

import pickle
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pantogym
from pantogym import ConfigError, simulate
from pantogym.envs import ENV_IDS, RANDOMIZATION_RANGES, register_envs


def _episode(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_gymnasium_env_checker_passes(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    # The only warnings: the observation Box is unbounded on purpose (scaled physical quantities
    # have no hard bounds; clipping them would hide what the pantograph does).
    unexplained = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not unexplained, unexplained


def test_registration_is_safe_twice_and_reachable_without_importing_pantogym():
    register_envs()
    register_envs()
    assert "pantogym/Pantograph-v1" in gym.registry
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('pantogym:pantogym/Pantograph-v1')\n"
        "obs, _ = env.reset(seed=1)\n"
        "assert obs.shape == (9,) and obs.dtype.name == 'float32'\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith("ok")


def test_same_seed_and_actions_give_bit_identical_episodes():
    env = gym.make("pantogym/Pantograph-v1")
    actions = np.random.default_rng(3).uniform(-1, 1, (300, 1)).astype(np.float32)
    obs_a, rew_a = _episode(env, actions, seed=7)
    obs_b, rew_b = _episode(env, actions, seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, _ = _episode(env, actions, seed=8)
    assert not np.array_equal(obs_a, obs_c)  # the seed drives the sensor noise


def test_bad_actions_are_refused_or_clipped():
    env = gym.make("pantogym/Pantograph-v1").unwrapped
    env.reset(seed=0)
    for bad in ([np.nan], [np.inf]):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array(bad, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, dtype=np.float32))
    # an action beyond the limit acts as the limit
    big = gym.make("pantogym/Pantograph-v1", sensor_noise_n=0.0).unwrapped
    one = gym.make("pantogym/Pantograph-v1", sensor_noise_n=0.0).unwrapped
    big.reset(seed=0)
    one.reset(seed=0)
    for _ in range(20):
        obs_big, *_ = big.step(np.array([5.0], dtype=np.float32))
        obs_one, *_ = one.step(np.array([1.0], dtype=np.float32))
    np.testing.assert_array_equal(obs_big, obs_one)
    assert obs_one[5] > 0.5  # the actuator force rose towards its limit


def test_check_actions_clips_a_copy_of_any_layout_and_names_a_bad_value():
    from pantogym.envs.pantograph_env import check_actions

    given = np.array([[3.0, 0.2], [-0.5, -7.0]]).T  # a Fortran-ordered view
    clipped = check_actions(given, (2, 2))
    np.testing.assert_array_equal(clipped, [[1.0, -0.5], [0.2, -1.0]])
    np.testing.assert_array_equal(given, [[3.0, -0.5], [0.2, -7.0]])  # the caller's array as given
    np.testing.assert_array_equal(check_actions([[2]], (1,)), [1.0])  # a nested single action, as an int
    with pytest.raises(ValueError, match=r"finite, got \[\[3.0, inf\]\]"):  # the values as given, none clipped
        check_actions([[3.0, np.inf]], (1, 2))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"control_period_s": 0.0033}, ValueError, "whole multiple"),
        ({"control_period_s": -1.0}, ValueError, "control_period_s"),
        ({"catenary": "no-such-line"}, ConfigError, "unknown catenary"),
        ({"speed_kmh": 470.0}, ValueError, "wave speed"),
        ({"controlled": "leading"}, ValueError, "controlled"),
        ({"sensor_noise_n": -1.0}, ValueError, "sensor_noise_n"),
        ({"model": "fast"}, ValueError, "model"),
        ({"actuator": "no-such-actuator"}, ConfigError, "unknown actuator"),
    ],
)
def test_bad_keyword_arguments_give_clear_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make("pantogym/Pantograph-v1", **kwargs)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_pickled_env_continues_identically(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=4)
    for _ in range(10):
        env.step(np.full(env.action_space.shape, 0.3, dtype=np.float32))
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        a = env.step(np.full(env.action_space.shape, -0.2, dtype=np.float32))
        b = copy.step(np.full(env.action_space.shape, -0.2, dtype=np.float32))
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]


@pytest.mark.parametrize("disturbances", ["nominal", None])
def test_passive_episode_reports_the_statistics_pantogym_simulate_computes(disturbances):
    # the realistic world: simulate() on the disturbances the env drew; without any, the ideal line's statistics exactly
    env = gym.make(
        "pantogym/Pantograph-v1", catenary="en50318-2002", pantograph="en50318-2002", speed_kmh=300.0, disturbances=disturbances
    ).unwrapped
    _, reset_info = env.reset(seed=0)
    drawn = env.simulator.disturbances
    assert (drawn is None) == (disturbances is None) and ("disturbances" in reset_info) == (disturbances is not None)
    zero = np.zeros(1, dtype=np.float32)
    steps, rewards = 0, []
    while True:
        _, reward, terminated, truncated, info = env.step(zero)
        steps += 1
        rewards.append(reward)
        assert {"reward_force", "reward_loss", "reward_effort"} <= set(info)
        assert abs(info["reward_force"] + info["reward_loss"] + info["reward_effort"] - reward) < 1e-12
        if terminated or truncated:
            break
    assert truncated and not terminated
    stats = info["statistics"][0]
    reference = simulate("en50318-2002", "en50318-2002", 300.0, disturbances=drawn).statistics()[0]
    for key, value in reference.items():
        assert stats[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
    assert stats["rms_actuator_n"] == 0.0
    physics_steps = int(600.0 / (300.0 / 3.6) / 0.001 - 1e-9)  # 1 ms modal steps before the section's end
    assert steps == physics_steps // 5
    assert max(rewards) <= 0.0


def test_dual_pantograph_env_controls_both_or_only_the_trailing_one():
    both = gym.make("pantogym/DualPantograph-v1")
    trailing = gym.make("pantogym/DualPantograph-v1", controlled="trailing")
    assert both.action_space.shape == (2,)
    assert trailing.action_space.shape == (1,)
    obs, _ = trailing.reset(seed=0)
    assert obs.shape == (9,)
    obs, *_ = trailing.step(np.array([1.0], dtype=np.float32))
    assert trailing.unwrapped.actuator_force_n[0] == 0.0  # the leading one is passive
    assert trailing.unwrapped.actuator_force_n[1] > 0.0


def test_import_pantogym_does_not_import_heavy_optional_packages():
    code = "import sys, pantogym\nprint(sorted(m for m in ('control', 'torch', 'stable_baselines3', 'matplotlib') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
    assert pantogym.__version__


def test_randomized_env_draws_its_plant_from_the_seed_within_the_documented_ranges():
    env = gym.make("pantogym/PantographRandomized-v1")
    plants = [env.reset(seed=s)[1]["plant"] for s in range(6)]
    assert env.reset(seed=2)[1]["plant"] == plants[2]  # the seed alone fixes the plant
    assert len({p["speed_kmh"] for p in plants}) == 6
    low, high = RANDOMIZATION_RANGES["speed_kmh"]
    for plant in plants:
        assert low <= plant["speed_kmh"] <= high
        assert 0.0 <= plant["irregularity_amplitude_m"] <= RANDOMIZATION_RANGES["irregularity_amplitude_m"][1]
        assert 0.0 <= plant["sensor_noise_n"] <= RANDOMIZATION_RANGES["sensor_noise_n"][1]
    actions = np.random.default_rng(5).uniform(-1, 1, (200, 1)).astype(np.float32)
    obs_a, rew_a = _episode(env, actions, seed=11)
    obs_b, rew_b = _episode(env, actions, seed=11)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    with pytest.raises(ValueError, match="speed_kmh is drawn"):
        gym.make("pantogym/PantographRandomized-v1", speed_kmh=300.0)


def test_height_irregularity_changes_the_contact_force():
    smooth = simulate("en50318-2002", "en50318-2002", 250.0).statistics()[0]
    rough = simulate(
        "en50318-2002", "en50318-2002", 250.0, height_irregularity=lambda x: 0.005 * np.sin(2 * np.pi * x / 13.0)
    ).statistics()[0]
    assert rough["sigma"] > smooth["sigma"] + 1.0
    with pytest.raises(ValueError, match="height_irregularity"):
        simulate("en50318-2002", "en50318-2002", 250.0, height_irregularity=lambda x: np.full(3, np.nan))


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_stable_baselines3_env_checker_passes_without_warnings(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")  # `make test` installs the rl extra
    with warnings.catch_warnings(record=True) as made:
        warnings.simplefilter("always")
        env = gym.make(env_id).unwrapped
    # the only warning of making one: Gymnasium points a v0 id to its newer version
    assert [str(w.message) for w in made if "out of date" not in str(w.message) or not env_id.endswith("-v0")] == []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env, warn=True)
    assert not [str(w.message) for w in caught]


def test_ppo_runs_on_the_env():
    sb3 = pytest.importorskip("stable_baselines3")
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    env = gym.make("pantogym/Pantograph-v1", catenary="en50318-2002", pantograph="en50318-2002", speed_kmh=300.0)
    model = sb3.PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)


def _weak_pantograph_env(**kwargs):
    """EN 50318 plant on which a pantograph can leave the wire: the static uplift cut from 120 to
    70 N, so the frame actuator's full -100 N pulls the frame (50 N/m to the roof) towards
    (70 - 100) / 50 = -0.6 m, past the 0.5 m failure height."""
    import dataclasses

    from pantogym.config import load_pantograph
    from pantogym.envs import PantographEnv

    pantograph = load_pantograph("en50318-2002")
    weak = dataclasses.replace(pantograph, uplift=dataclasses.replace(pantograph.uplift, static_force_n=70.0))
    return PantographEnv("en50318-2002", weak, 300.0, sensor_noise_n=0.0, **kwargs)


def _return_of(env, action, seed=0):
    env.reset(seed=seed)
    total, charged = 0.0, 0.0
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([action], dtype=np.float32))
        total += reward
        charged += info["reward_termination"]
        assert abs(info["reward_force"] + info["reward_loss"] + info["reward_effort"] + info["reward_termination"] - reward) < 1e-9
        if terminated or truncated:
            return total, charged, terminated


def test_leaving_the_wire_returns_less_than_staying_on_it_to_the_end():
    pulled_down, charged, terminated = _return_of(_weak_pantograph_env(), -1.0)
    assert terminated and charged < 0.0  # the charge comes with the termination
    passive, passive_charge, passive_terminated = _return_of(_weak_pantograph_env(), 0.0)
    assert not passive_terminated and passive_charge == 0.0
    assert pulled_down < passive  # the same plant and seed, run to the end on the wire
    # the same actions with the failure bound out of reach: the pass runs to its end, the head off
    # the wire; the charge stands for exactly those steps, so the terminated episode pays no less
    to_the_end, _, reached = _return_of(_weak_pantograph_env(failure_height_m=100.0), -1.0)
    assert not reached
    assert pulled_down <= to_the_end + 1e-9 * abs(to_the_end)
    # v0's reward (no charge) paid the agent for leaving: what v1 mends
    uncharged, _, _ = _return_of(_weak_pantograph_env(charge_termination=False), -1.0)
    assert uncharged > pulled_down and abs(uncharged + charged - pulled_down) < 1e-9 * abs(pulled_down)


def test_the_v0_ids_keep_the_uncharged_reward_and_v1_charges():
    for version, charge in (("v0", False), ("v1", True)):
        for name in ("Pantograph", "PantographRandomized", "DualPantograph"):
            env = gym.make(f"pantogym/{name}-{version}").unwrapped
            assert env._batch.charge_termination is charge, (name, version)


def test_a_pass_terminated_before_the_evaluation_section_reports_no_section_statistics():
    env = _weak_pantograph_env(failure_height_m=1e-3)  # the head moves 1 mm within the run-in: terminated there
    env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.array([-1.0], dtype=np.float32))
    assert terminated
    (statistics,) = info["statistics"]
    assert set(statistics) == {"rms_actuator_n"} and statistics["rms_actuator_n"] > 0.0
    pytest.importorskip("control")  # pantogym.comparison designs controllers with python-control
    from pantogym.comparison import run_episode
    from pantogym.controllers.base import Controller
    from pantogym.simulator import SimulationError

    class PullDown(Controller):
        def __call__(self, obs):
            return np.full(self.plant.n_controlled, -1.0, dtype=np.float32)

    with pytest.raises(SimulationError, match="before pantograph 0 reached the evaluation section"):
        run_episode(env, PullDown, 0)
