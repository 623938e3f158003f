"""The mixed-sensitivity H-infinity controller: the synthesised loop on the design model against an
independent frequency sweep, the Tustin discretisation against the continuous controller, one episode, bad weights."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest

control = pytest.importorskip("control")  # the control extra
pytest.importorskip("slycot")  # hinfsyn and balred

from pantogym.controllers.base import PlantInfo  # noqa: E402
from pantogym.controllers.design import design_model  # noqa: E402
from pantogym.controllers.hinf import HInfinityController, HInfWeights, synthesise, weighting_functions  # noqa: E402

warnings.filterwarnings("ignore", category=FutureWarning)  # augw uses python-control's deprecated connect()


@pytest.fixture(scope="module")
def env():
    environment = gym.make("pantogym/Pantograph-v1")
    yield environment
    environment.close()


@pytest.fixture(scope="module")
def plant(env):
    return PlantInfo.of(env)


@pytest.fixture(scope="module")
def model(plant):
    return design_model(plant.catenary, plant.pantograph, plant.speed_kmh, actuator=plant.actuator, control_period_s=plant.control_period_s)


@pytest.fixture(scope="module")
def design(model, plant):
    return synthesise(model, HInfWeights(), plant.control_period_s)  # in a worker process, time-limited


def _command_to_force(model):
    sys = model.continuous
    return control.ss(sys.A, sys.B[:, :1], sys.C[:1, :], sys.D[:1, :1])  # not the balanced one the design uses


def _stack_peak(g, k, model, weights):
    """max over a sweep of the 2-norm of [W1 S; W2 K S; W3 T], each closed loop built by python-control's feedback."""
    w1, w2, w3 = weighting_functions(weights, model.force_limit_n, model.span_frequency_hz)
    sens = control.feedback(control.ss([], [], [], 1.0), g * k)
    ks = control.feedback(k, g)
    comp = control.feedback(g * k, 1)
    # a dense sweep with points at the design model's and the span peak's resonances
    poles = np.abs(np.concatenate([g.poles(), [2 * np.pi * model.span_frequency_hz]]))
    w = np.unique(np.concatenate([np.logspace(-3, 4, 6000), poles, poles * 0.999, poles * 1.001]))
    stack = [control.frequency_response(w_i * c, w).magnitude.ravel() for w_i, c in ((w1, sens), (w2, ks), (w3, comp))]
    return float(np.max(np.sqrt(sum(m**2 for m in stack))))


def test_the_loop_on_the_design_model_is_stable_and_meets_the_reported_gamma(design, model):
    g = _command_to_force(model)
    for k, bound in ((design.full, design.gamma), (design.continuous, design.gamma_reduced)):
        assert np.all(control.feedback(g * k, 1).poles().real < 0)
        peak = _stack_peak(g, k, model, design.weights)
        assert peak <= bound * (1 + 1e-3)
        assert peak >= 0.5 * bound  # the sweep sees the peak, not a flat far-off stretch
    assert design.gamma_reduced <= 1.05 * design.gamma  # the reduction costs little
    margins = design.margins()
    assert margins["stability_margin"] > 0.3 and margins["gain_margin"] > 1.5


def test_the_tustin_controller_matches_the_continuous_one_below_a_tenth_of_nyquist(design, plant):
    nyquist_hz = 0.5 / plant.control_period_s
    f = np.linspace(0.05, 0.1 * nyquist_hz, 400)
    w = 2 * np.pi * f
    continuous = control.frequency_response(design.continuous, w).complex.ravel()
    z = np.exp(1j * w * plant.control_period_s)
    discrete = np.array([complex(design.discrete(zi)) for zi in z])
    # Tustin warps frequency by tan(w T / 2) / (w T / 2): under 1 % here
    assert np.max(np.abs(discrete - continuous) / np.abs(continuous)) < 0.1
    assert np.median(np.abs(discrete - continuous) / np.abs(continuous)) < 0.02


def test_a_short_episode_runs_with_finite_actions_and_reset_zeroes_the_state(env, plant, model, design):
    controller = HInfinityController(plant, model, None, design.weights)  # the cached design
    assert controller.order == design.continuous.nstates
    obs, _ = env.reset(seed=0)
    controller.reset()
    for _ in range(300):
        action = controller(obs)
        assert action.shape == (plant.n_controlled,) and np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert np.any(controller.state != 0.0)
    controller.reset()
    assert np.all(controller.state == 0.0)


@pytest.mark.parametrize(
    "field, value",
    [("performance_gain", 0.0), ("performance_gain", 1.0), ("peak_sensitivity", -2.0), ("force_deviation_rms_n", 0.0),
     ("roll_off_hz", float("nan")), ("span_peak_gain", 0.5), ("effort_rolloff_hz", True)],
)  # fmt: skip
def test_bad_weights_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        HInfWeights(**{field: value})


@pytest.mark.parametrize("field", ["performance_crossover_hz", "effort_rolloff_hz", "roll_off_hz"])
def test_a_corner_at_or_above_nyquist_raises_naming_the_field(field, model, plant):
    weights = dataclasses.replace(HInfWeights(), **{field: 0.5 / plant.control_period_s})
    with pytest.raises(ValueError, match=field):
        synthesise(model, weights, plant.control_period_s)
