"""Classical controllers and the design model: against hand-derived values, python-control's own
simulation, closed-loop stability, and episodes in every registered env; the comparison's JSON."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

control = pytest.importorskip("control")  # the control extra; `make test` installs it

from pantogym.comparison import operating_point  # noqa: E402
from pantogym.controllers.base import PassiveController, PlantInfo  # noqa: E402
from pantogym.controllers.design import design_model  # noqa: E402
from pantogym.controllers.feedforward import SpanFeedforward, authority_harmonics  # noqa: E402
from pantogym.controllers.lqr import LQGController, LQRController, ScheduledLQRController, lqr_gain  # noqa: E402
from pantogym.controllers.pid import DiscreteFilter, PIDController, PIDGains  # noqa: E402
from pantogym.envs import ENV_IDS  # noqa: E402
from pantogym.pantograph import build_pantograph_model  # noqa: E402

warnings.filterwarnings("ignore", message="Badly conditioned filter coefficients")


@pytest.fixture(scope="module")
def model():
    return design_model("benchmark-2015", "benchmark-2015", 320.0)


def test_design_model_static_gains_match_the_series_springs_by_hand(model):
    pan = build_pantograph_model("benchmark-2015", 320.0)
    springs = [m.stiffness_n_per_m for m in pan.config.masses]  # roof to lower frame, then up the chain
    k_eq = model.equivalent_stiffness_n_per_m
    # a force on the lower frame: the roof spring and the chain above (springs in series with the
    # wire) share it, so F = u k_s / (k_roof + k_s), k_s = (1/k_2 + 1/k_3 + 1/k_eq)^-1
    k_s = 1.0 / (1.0 / springs[1] + 1.0 / springs[2] + 1.0 / k_eq)
    gains = control.dcgain(model.continuous)
    np.testing.assert_allclose(gains[0, 0], k_s / (springs[0] + k_s), rtol=1e-9)
    # the wire's height: F = -w (chain in series with k_eq)
    k_chain = 1.0 / sum(1.0 / k for k in springs)
    np.testing.assert_allclose(gains[0, 1], -k_eq * k_chain / (k_eq + k_chain), rtol=1e-9)
    # the wire spring is the simulator's static stiffness (1 / elasticity) averaged over the span
    x, k = model.stiffness_along_span
    assert 0.5 * k.max() < model.wire_stiffness_n_per_m < k.max()
    assert 1.0 / (k.max() * 1e-3) == pytest.approx(min(1e3 / k), rel=1e-12)  # N/m against mm/N
    assert model.stiffness_variation() > 0.3  # the published range a = 0.3-0.5 (control-literature.md)
    with pytest.raises(ValueError, match="wire_stiffness_n_per_m"):
        model.at_wire_stiffness(-1.0)


def test_discrete_filter_matches_python_control_simulation():
    rng = np.random.default_rng(0)
    tf = control.c2d(control.tf([0.08, 0.0], [0.02, 1.0]), 0.005, method="tustin")
    u = rng.normal(size=200)
    expected = control.forced_response(tf, T=np.arange(200) * 0.005, U=u).outputs
    f = DiscreteFilter(tf, channels=1)
    got = []
    for x in u:
        got.append(f.output(np.array([x]))[0])
        f.advance(np.array([x]))
    np.testing.assert_allclose(got, expected, atol=1e-12)


def test_lqr_and_lqg_close_stable_loops_on_the_design_model(model):
    env = gym.make("pantogym/Pantograph-v1")
    plant = PlantInfo.of(env)
    a, b = np.asarray(model.discrete.A), np.asarray(model.discrete.B)[:, :1]
    assert np.all(np.abs(np.linalg.eigvals(a - b @ lqr_gain(model, plant))) < 1.0)
    zero = type("OP", (), {"states": np.zeros((1, 6)), "contact_force_n": np.zeros(1)})()
    lqg = LQGController(plant, model, zero, authority_harmonics(model))
    # separation: the loop of the augmented model is stable if controller and estimator are
    assert np.all(np.abs(np.linalg.eigvals(lqg.a - lqg.b @ lqg.gain)) < 1.0)
    assert np.all(np.abs(np.linalg.eigvals(lqg.a - lqg.kalman @ lqg.c)) < 1.0)


def test_pid_integral_stops_at_the_force_limit():
    env = gym.make("pantogym/Pantograph-v1")
    plant = PlantInfo.of(env)
    pid = PIDController(plant, PIDGains(kp=0.0, ki_per_s=50.0, kd_s=0.0))
    obs = np.zeros(9, dtype=np.float32)  # measured force 0: a large positive error
    obs[8] = 1.0
    commands = [pid.force_command_n(obs)[0] for _ in range(200)]
    assert commands[-1] > plant.force_limit_n  # saturated
    assert commands[-1] < plant.force_limit_n + 50.0 * plant.force_reference_n * plant.control_period_s  # and no further
    assert pid(obs)[0] == 1.0


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_every_controller_runs_an_episode_in_every_env(env_id, model):
    # fixed gains and coefficients: this checks the controllers' plumbing, not their tuning
    make = lambda **kw: gym.make(env_id, **kw)  # noqa: E731
    op = operating_point(make, 0)
    controllers = [
        (PassiveController, {}),
        (lambda p: PIDController(p, PIDGains(0.3, 0.0, 0.08, 0.05)), {}),
        (lambda p: LQRController(p, model, op), {"observation": "pantograph"}),
        (lambda p: ScheduledLQRController(p, model, op), {"observation": "pantograph"}),
        (lambda p: LQGController(p, model, op, 3), {}),
        (lambda p: SpanFeedforward(p, np.full((p.n_controlled, 2), 5.0 + 0j)), {}),
    ]
    for factory, kwargs in controllers:
        env = make(**kwargs)
        controller = factory(PlantInfo.of(env))
        obs, _ = env.reset(seed=0)
        controller.reset()
        terminated = truncated = False
        while not (terminated or truncated):
            action = controller(obs)
            assert env.action_space.contains(action), (controller.name, action)
            obs, _, terminated, truncated, info = env.step(action)
        assert not terminated, controller.name
        assert all(np.isfinite(s["sigma"]) for s in info["statistics"])


def test_comparison_json_has_every_row():
    cmd = [sys.executable, "-m", "pantogym.cli", "compare", "--controllers", "passive", "lqr", "lqg", "--speeds", "300",
           "--catenaries", "en50318-2002", "--seeds", "4242", "--no-robustness", "--policies", "--json"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)
    # no policies (--policies with none); single env: 3 controllers;
    # dual cases (both controlled, trailing only): 3 controllers x 2 pantographs each
    assert len(rows) == 3 + 6 + 6
    assert {r["controlled"] for r in rows if "Dual" in r["env"]} == {"all", "trailing"}
    required = {"controller", "catenary", "speed_kmh", "actuator", "seeds", "sigma", "fm", "stat_min", "max", "loss_pct",
                "rms_actuator_n", "sigma_change_pct", "band_share", "bound_sigma"}  # fmt: skip
    for row in rows:
        assert required <= set(row), required - set(row)
        assert set(row["band_share"]) == {"0-2 Hz", "2-5 Hz", "5-10 Hz", "10-20 Hz"}
        assert 0.9 < sum(row["band_share"].values()) <= 1.0 + 1e-9
        assert row["seeds"] == [4242]  # the user's seed, not the first evaluation seed
    passive = [r for r in rows if r["controller"] == "passive"]
    assert all(r["sigma_change_pct"] == 0.0 for r in passive)
    assert all(0 < r["bound_sigma"] < r["sigma"] for r in passive)


@pytest.mark.parametrize(
    "seeds, rule",
    [([], "at least one"), ([1000, 1000], "more than once"), ([1000, 5], "training seeds"), ([-1], "non-negative"), ([1.5], "integer")],
)
def test_user_evaluation_seeds_are_checked(seeds, rule):
    from pantogym.comparison import check_evaluation_seeds, run_comparison

    with pytest.raises(ValueError, match=rule):
        check_evaluation_seeds(seeds)
    with pytest.raises(ValueError, match=rule):
        run_comparison(seeds=seeds, speeds_kmh=[300.0])
    assert check_evaluation_seeds(np.array([2000, 1000])) == (2000, 1000)  # the user's order is kept


def test_randomized_block_runs_the_nominal_designs_on_plants_drawn_by_the_seeds():
    from pantogym.comparison import RANDOMIZED_PLANT, compare_case
    from pantogym.envs import RANDOMIZATION_RANGES

    seeds = [1000, 1001]
    rows, _ = compare_case("pantogym/Pantograph-v1", {}, ["passive"], [1000], [0], randomized_seeds=seeds)
    randomized = [r for r in rows if r["plant"] == RANDOMIZED_PLANT]
    assert len(randomized) == 1 and randomized[0]["seeds"] == seeds
    row = randomized[0]
    low, high = RANDOMIZATION_RANGES["speed_kmh"]
    assert all(low <= plant["speed_kmh"] <= high for plant in row["episode_plant"])
    # a separate passive run of the randomised env on the same seeds gives the same episodes
    env = gym.make("pantogym/PantographRandomized-v1")
    for seed, sigma, plant in zip(seeds, row["episode_sigma"], row["episode_plant"]):
        _, info = env.reset(seed=seed)
        assert info["plant"] == plant
        done = False
        while not done:
            _, _, terminated, truncated, step_info = env.step(np.zeros(1, dtype=np.float32))
            done = terminated or truncated
        assert step_info["statistics"][0]["sigma"] == pytest.approx(sigma, rel=1e-12)
    assert row["sigma"] == pytest.approx(np.mean(row["episode_sigma"]))
    assert row["worse_than_passive_episodes"] == 0


def test_a_controller_factory_is_built_for_the_plant_drawn_at_the_reset():
    from pantogym.comparison import run_episode

    env = gym.make("pantogym/PantographRandomized-v1")
    built = []

    def factory(plant):
        built.append(plant)
        return PassiveController(plant)

    result = run_episode(env, factory, 1003)
    assert len(built) == 1
    assert built[0].speed_kmh == pytest.approx(result.plant["speed_kmh"])
    assert built[0].force_reference_n == pytest.approx(result.plant["uplift_force_n"])


def _hand_base(scale=0.25):
    from pantogym.controllers.residual import BaseDesign

    gains = {"kp": 0.5, "ki_per_s": 0.0, "kd_s": 0.04, "tf_s": 0.01}
    return BaseDesign("pid+feedforward", scale, gains, [[10.0 + 5.0j, 3.0 - 2.0j]])


def test_base_design_round_trips_through_its_file(tmp_path):
    from pantogym.controllers.residual import BaseDesign

    base = _hand_base()
    base.save(tmp_path)
    loaded = BaseDesign.load(tmp_path)
    assert loaded == base
    controller = loaded.build(PlantInfo.of(gym.make("pantogym/Pantograph-v1")))
    assert isinstance(controller, SpanFeedforward) and isinstance(controller.feedback, PIDController)
    np.testing.assert_array_equal(controller.coefficients, [[10.0 + 5.0j, 3.0 - 2.0j]])
    with pytest.raises(ValueError, match="needs feedforward_coefficients"):
        BaseDesign("feedforward", 0.25)
    with pytest.raises(ValueError, match="residual scale"):
        BaseDesign("pid", 0.0, base.pid_gains)


def test_a_zero_residual_runs_exactly_the_base_controller():
    from pantogym.comparison import run_episode
    from pantogym.controllers.residual import ResidualActionWrapper

    base = _hand_base()
    direct = run_episode(gym.make("pantogym/Pantograph-v1"), base.build, 1000)
    wrapped = ResidualActionWrapper(gym.make("pantogym/Pantograph-v1"), base)
    obs, _ = wrapped.reset(seed=1000)
    done = False
    while not done:
        obs, _, terminated, truncated, info = wrapped.step(np.zeros(1, dtype=np.float32))
        done = terminated or truncated
    assert info["statistics"][0] == direct.statistics[0]
    passive = run_episode(gym.make("pantogym/Pantograph-v1"), PassiveController, 1000)
    assert direct.statistics[0]["sigma"] != passive.statistics[0]["sigma"]  # the base acts
