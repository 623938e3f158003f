"""The linear MPC on the LQG design: the LQG's command where no constraint acts, the actuator's
limits as the simulator applies them where they do, an episode on the env, refused options."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("osqp")
control = pytest.importorskip("control")  # the control extra; `make test` installs it

from pantogym.comparison import operating_point  # noqa: E402
from pantogym.controllers.base import PlantInfo  # noqa: E402
from pantogym.controllers.design import design_model  # noqa: E402
from pantogym.controllers.feedforward import authority_harmonics  # noqa: E402
from pantogym.controllers.lqr import LQGController, OperatingPoint  # noqa: E402
from pantogym.controllers.mpc import MPCController  # noqa: E402
from pantogym.kernels.signals import actuator_response  # noqa: E402
from pantogym.simulator import DEFAULT_DT_S  # noqa: E402

ENV_ID = "pantogym/Pantograph-v1"


@pytest.fixture(scope="module")
def plant():
    return PlantInfo.of(gym.make(ENV_ID))


@pytest.fixture(scope="module")
def model(plant):
    return design_model(plant.catenary, plant.pantograph, plant.speed_kmh, actuator=plant.actuator, control_period_s=plant.control_period_s)


@pytest.fixture(scope="module")
def harmonics(model):
    return authority_harmonics(model)


@pytest.fixture(scope="module")
def zero(model):
    return OperatingPoint(np.zeros((1, 2 * model.n_masses)), np.zeros(1))


def _state_asking(mpc, command_n, direction, actuator_force_n=0.0):
    """The augmented state along state ``direction`` whose LQR command is ``command_n``, with the
    actuator force at ``actuator_force_n``."""
    k = mpc.lqr_gain[0]
    x = np.zeros(mpc.a.shape[0])
    x[direction] = (command_n + k[mpc._force_state] * actuator_force_n) / -k[direction]
    x[mpc._force_state] = actuator_force_n
    return x


def _lqr_commands(mpc, x, steps):
    """The LQR loop's commands from x on the augmented model."""
    commands = []
    for _ in range(steps):
        commands.append(-(mpc.lqr_gain[0] @ x))
        x = mpc.a @ x + mpc.b[:, 0] * commands[-1]
    return np.array(commands)


@pytest.mark.parametrize("horizon", [1, 2, 10, 40])
def test_unconstrained_first_move_is_the_lqg_command(plant, model, harmonics, zero, horizon):
    mpc = MPCController(plant, model, zero, harmonics, horizon_steps=horizon)
    lqg = LQGController(plant, model, zero, harmonics)
    # decaying directions: the lower frame's displacement and velocity, the first harmonic's rate
    for command, direction in ((-30.0, 0), (5.0, 3), (40.0, model.continuous.nstates + 1)):
        x = _state_asking(mpc, command, direction)
        loop = _lqr_commands(mpc, x, horizon)
        assert np.abs(loop).max() < 0.5 * plant.force_limit_n  # no constraint acts on the LQR's own plan
        u = mpc.plan(x)
        assert mpc.last_status == "unconstrained"
        # the terminal cost is the Riccati solution: the plan is the LQR loop's, to round-off
        np.testing.assert_allclose(u[0], command, rtol=1e-10)
        np.testing.assert_allclose(u, loop, rtol=0.0, atol=1e-10 * abs(command))
        # the LQG's own gain, from the same Riccati solution: the same command to round-off
        assert abs(u[0] + lqg.gain[0] @ x) <= 1e-10 * np.abs(lqg.gain[0] * x).sum()
        mpc.exact_unconstrained = False  # OSQP on the same QP: the same move to its tolerance
        np.testing.assert_allclose(mpc.plan(x)[0], command, rtol=1e-4, atol=1e-3)
        assert mpc.last_status == "solved"
        mpc.exact_unconstrained = True


def test_unconstrained_mpc_runs_the_lqg_filter_and_commands(plant, model, harmonics, zero):
    mpc = MPCController(plant, model, zero, harmonics)
    lqg = LQGController(plant, model, zero, harmonics)
    rng = np.random.default_rng(1)
    for _ in range(30):
        obs = np.zeros(plant.block_size, dtype=np.float32)
        obs[:5] = rng.normal(size=5) * np.array([1e-4, 1e-3, 1e-4, 1e-3, 2e-3])  # small deviations: no limit acts
        obs[6:9] = (plant.speed_kmh / 360.0, 0.0, 1.0)
        expected = lqg.force_command_n(obs)
        scale = np.abs(lqg.gain[0] * lqg.estimate[0]).sum()
        np.testing.assert_allclose(mpc.force_command_n(obs), expected, rtol=0.0, atol=1e-9 * scale + 1e-12)
        np.testing.assert_allclose(mpc.estimate, lqg.estimate, rtol=1e-9, atol=1e-12)
    assert mpc.solve_times_s == [] and mpc.fallbacks == 0  # OSQP was never needed


def test_saturating_state_gives_a_command_within_the_limits_the_simulator_follows(plant, model, harmonics, zero):
    mpc = MPCController(plant, model, zero, harmonics, horizon_steps=20)
    limit = plant.force_limit_n
    act = plant.actuator
    # along the first harmonic of the wire's height, which asks for a force up over the horizon, at
    # 8 x the limit; the actuator at full force down
    x = _state_asking(mpc, 8.0 * limit, model.continuous.nstates, -limit)
    assert np.all(_lqr_commands(mpc, x, 10) > limit)
    np.testing.assert_allclose(-(mpc.lqr_gain[0] @ x), 8.0 * limit, rtol=1e-9)
    plan = mpc.plan(x)
    assert mpc.last_status == "solved" and mpc.fallbacks == 0
    assert np.all(np.abs(plan) <= limit * (1.0 + 1e-6))
    # the rate bound as the simulator's law gives it on the modal model's step
    dt = DEFAULT_DT_S["modal"]
    decay = math.exp(-dt / act.time_constant_s)
    bound = act.rate_limit_n_per_s * dt / (1.0 - decay)
    np.testing.assert_allclose(mpc.rate_bound_n, bound, rtol=1e-12)
    assert plan[0] == pytest.approx(-limit + bound, abs=1e-3)  # the first move goes up as fast as the rate limit lets it
    # the simulator's own actuator kernel, with its rate limit and without: the limit never acts
    n_sub = round(plant.control_period_s / dt)
    limited, free = np.array([-limit]), np.array([-limit])
    ends = []
    for u in plan:
        out_limited, out_free = np.empty((n_sub, 1)), np.empty((n_sub, 1))
        actuator_response(limited, np.array([u]), decay, act.rate_limit_n_per_s * dt, limit, out_limited)
        actuator_response(free, np.array([u]), decay, np.inf, np.inf, out_free)
        np.testing.assert_allclose(out_limited, out_free, rtol=0.0, atol=1e-6)
        ends.append(limited[0])
    # and the MPC's predicted actuator force is the force the simulator's actuator reaches
    predicted = mpc.predict(x, plan)[:, mpc._force_state]
    np.testing.assert_allclose(predicted, ends, rtol=0.0, atol=1e-9)
    # the LQG's clipped command would have been rate-limited: the constraint was needed
    assert np.clip(-(mpc.gain[0] @ x), -limit, limit) - (-limit) > bound


@pytest.fixture(scope="module")
def op():
    return operating_point(lambda **kw: gym.make(ENV_ID, **kw), 0)


@pytest.mark.parametrize("preview", [(), (0.0, 3.0, 6.0, 9.0)])
def test_an_episode_runs_with_no_fallback(model, harmonics, op, preview):
    env = gym.make(ENV_ID, preview_m=preview)
    mpc = MPCController(PlantInfo.of(env), model, op, harmonics, horizon_steps=10, preview=preview)
    assert mpc.env_kwargs == ({"preview_m": preview} if preview else {})
    obs, _ = env.reset(seed=0)
    mpc.reset()
    terminated = truncated = False
    while not (terminated or truncated):
        action = mpc(obs)
        assert np.all(np.isfinite(action)) and env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(mpc.estimate))
    assert not terminated
    assert mpc.fallbacks == 0
    assert len(mpc.solve_times_s) > 0  # the constraints acted, and OSQP solved those steps
    assert all(np.isfinite(s["sigma"]) for s in info["statistics"])


@pytest.mark.parametrize(
    "options, option",
    [
        ({"horizon_steps": 0}, "horizon_steps"),
        ({"horizon_steps": 2.5}, "horizon_steps"),
        ({"horizon_steps": True}, "horizon_steps"),
        ({"force_share": 0.0}, "force_share"),
        ({"force_share": float("nan")}, "force_share"),
        ({"physics_step_s": -1e-3}, "physics_step_s"),
        ({"physics_step_s": 3e-3}, "physics_step_s"),  # does not divide the 5 ms control period
        ({"preview": "5 m"}, "preview"),
        ({"preview": (5.0,)}, "preview"),  # the env previews nothing
    ],
)
def test_bad_options_are_refused_by_name(plant, model, harmonics, zero, options, option):
    with pytest.raises(ValueError, match=option):
        MPCController(plant, model, zero, harmonics, **options)


def test_a_negative_preview_distance_is_refused(model, harmonics, zero):
    plant = PlantInfo.of(gym.make(ENV_ID, preview_m=(1.0, 2.0)))
    with pytest.raises(ValueError, match=r"preview\[1\]"):
        MPCController(plant, model, zero, harmonics, preview=(1.0, -2.0))


def test_the_mpc_takes_the_lqgs_force_share_from_its_design(monkeypatch):
    # the MPC is the LQG with constraints: design_case gives it the LQG's share (designing the LQG
    # when only the MPC is asked for) and only checks it against passive
    import pantogym.comparison as comparison

    monkeypatch.setattr(comparison, "SELECTION_SEEDS", 1)
    monkeypatch.setattr(comparison, "FORCE_SHARE_TRIALS", (0.05, 0.4))
    design = comparison.design_case(ENV_ID, {}, ["mpc"], [0, 1])
    record = design.record
    assert record["lqg_force_share"] in (0.05, 0.4)  # on seed 0 both beat passive by far (sigma 48 and 38 N of 55)
    assert record["mpc_force_share"] == record["lqg_force_share"]
    assert list(record["mpc_tuning"]["scores"]) == [str(record["lqg_force_share"])]
    assert set(record["lqg_tuning"]["scores"]) == {"0.05", "0.4"}
