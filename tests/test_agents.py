"""The RL training program end to end: a short PPO run learns, and its policy acts through the
controller interface and joins the comparison of the case it was trained on."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")  # the rl extra; `make test` installs it
pytest.importorskip("control")

from pantogym.comparison import compare_case  # noqa: E402
from pantogym.controllers.base import PlantInfo  # noqa: E402
from pantogym.controllers.policy import SB3Policy  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def test_short_training_run_learns_and_the_policy_loads(tmp_path):
    out = tmp_path / "ppo"
    cmd = [sys.executable, str(ROOT / "agents" / "train.py"), "--config", "ppo", "--task", "default", "--total-timesteps", "4096",
           "--eval-every", "4096", "--n-envs", "4", "--out", str(out)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    with open(out / "learning_curve.csv") as fh:
        curve = list(csv.DictReader(fh))
    untrained, trained = curve[0], curve[-1]
    assert int(untrained["timesteps"]) <= 4 and int(trained["timesteps"]) >= 4096
    # learning happened: on the held-out seeds the return rose and sigma fell by a tenth at least
    assert float(trained["return"]) > float(untrained["return"])
    assert float(trained["sigma"]) < 0.9 * float(untrained["sigma"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["training_wall_s"] > 0
    env = gym.make("pantogym/Pantograph-v1")
    policy = SB3Policy.load(PlantInfo.of(env), out)
    obs, _ = env.reset(seed=1000)
    for _ in range(20):
        action = policy(obs)
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)
    # the policy joins the comparison of its own case only
    rows, _ = compare_case("pantogym/Pantograph-v1", {}, ["passive"], [1000], [0], policies=[str(out)])
    assert [r["controller"] for r in rows] == ["passive", "rl:ppo"]
    rows, _ = compare_case("pantogym/Pantograph-v1", {"speed_kmh": 300.0}, ["passive"], [1000], [0], policies=[str(out)])
    assert [r["controller"] for r in rows] == ["passive"]
    assert np.isfinite(rows[0]["sigma"])


def test_every_shipped_policy_loads_by_name_and_acts_in_its_env():
    from pantogym.comparison import shipped_policies

    shipped = shipped_policies()
    assert shipped, "agents/policies/ holds no policy"
    for directory in shipped:
        config = json.loads((Path(directory) / "config.json").read_text())
        env = gym.make(config["env_id"], **config["env_kwargs"])
        policy = SB3Policy.load(env, Path(directory).name)  # one line, by name
        assert policy.name == f"rl:{Path(directory).name}"
        obs, _ = env.reset(seed=1000)
        for _ in range(5):
            action = policy(obs)
            assert env.action_space.contains(action)
            obs, *_ = env.step(action)
        env.close()


def test_an_unknown_policy_name_says_what_is_shipped():
    env = gym.make("pantogym/Pantograph-v1")
    with pytest.raises(FileNotFoundError, match="shipped: .*ppo-default"):
        SB3Policy.load(env, "no-such-policy")


def _train(tmp_path, *flags):
    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "agents" / "train.py"), "--out", str(out), "--eval-seeds", "500", *flags]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_off_policy_training_runs_end_to_end(tmp_path, algo):
    out = _train(tmp_path, "--algo", algo, "--n-envs", "1", "--total-timesteps", "600", "--eval-every", "600", "--checkpoint-every", "300")
    for name in ("model.zip", "best_model.zip", "vecnormalize.pkl", "learning_curve.csv", "learning_curve.png", "summary.json"):
        assert (out / name).is_file(), name
    assert sorted(p.name for p in (out / "checkpoints").glob("model_*_steps.zip")) == ["model_300_steps.zip", "model_600_steps.zip"]
    env = gym.make("pantogym/Pantograph-v1")
    policy = SB3Policy.load(env, out)
    obs, _ = env.reset(seed=1000)
    assert env.action_space.contains(policy(obs))


def test_a_residual_policy_saves_its_base_and_acts_on_top_of_it(tmp_path):
    from pantogym.controllers.feedforward import SpanFeedforward

    out = _train(tmp_path, "--residual-on", "feedforward", "--n-envs", "2", "--total-timesteps", "512", "--eval-every", "512")
    assert (out / "base.json").is_file()
    env = gym.make("pantogym/Pantograph-v1")
    policy = SB3Policy.load(env, out)
    assert isinstance(policy._base_controller, SpanFeedforward)
    obs, _ = env.reset(seed=1000)
    policy.reset()
    base = policy.base.build(PlantInfo.of(env))
    # the action is the base's plus at most the residual's range
    gap = np.abs(policy(obs) - base(obs))
    assert np.all(gap <= policy.base.scale + 1e-6)


def test_the_ppo_env_share_benchmark_times_the_env_inside_training(capsys):
    # a benchmark, not a timed test: it must run and account for its time consistently
    from pantogym.cli import main

    assert main(["bench", "--ppo", "--ppo-steps", "2048", "--json"]) == 0
    share = json.loads(capsys.readouterr().out)
    assert share["n_envs"] == 8 and share["steps"] == 2048
    assert 0.0 < share["env_s"] < share["wall_s"] and 0.0 < share["env_share_pct"] < 100.0
