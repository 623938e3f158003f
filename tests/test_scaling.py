"""The same engine for the rest (issue 15): the comparison and the benchmark on Ray give what the local
backend gives, training over seeds on Ray returns its runs to the driver's disk, the envs train
under RLlib, and the Tune example searches PPO's hyperparameters.

Everything on a local Ray instance of two CPUs whose workers have a model cache of their own (as a
cluster node's disk is its own). Kept cheap: passive and a shipped policy on one evaluation seed or
two, training runs of one rollout.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pantogym.controllers.policy import SHIPPED_POLICIES_DIR
from pantogym.pool import DriverFiles, map_jobs, read_tree

ROOT = Path(__file__).resolve().parent.parent
PASSIVE = "pantogym.controllers.base:PassiveController"  # a user factory every worker can import

# One pytest-xdist worker runs the Ray tests of this module and tests/test_sweep.py (make test:
# --dist loadgroup): two local Ray instances at once would share the machine's two cores and its ports.
pytestmark = pytest.mark.xdist_group("ray")


def without_wall_times(value):
    """``value`` without the keys that hold wall times (the one thing that differs between backends)."""
    if isinstance(value, dict):
        return {k: without_wall_times(v) for k, v in value.items() if not k.endswith("wall_s")}
    if isinstance(value, list):
        return [without_wall_times(v) for v in value]
    return value


def test_driver_files_are_put_where_missing_and_never_overwritten(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.json").write_text("{}")
    (run / "checkpoints" / "model_8.zip").write_bytes(b"skipped")
    packed = DriverFiles.pack([run, tmp_path / "run" / "config.json"])
    assert packed.trees == {str(run): {"config.json": b"{}"}}  # the checkpoints are not read by any job
    (run / "config.json").unlink()
    packed.ensure()  # a node without the file: written at the driver's path
    assert (run / "config.json").read_text() == "{}"
    (run / "config.json").write_text('{"other": 1}')
    with pytest.raises(FileExistsError, match="differs from the driver's file"):
        packed.ensure()
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        DriverFiles.pack([tmp_path / "missing"])
    with pytest.raises(ValueError, match="backend: must be one of"):
        map_jobs(len, [], backend="dask")
    with pytest.raises(ValueError, match="address 'auto' is for the Ray backend"):
        map_jobs(len, [], address="auto")


@pytest.fixture(scope="module")
def ray_instance(tmp_path_factory):
    ray = pytest.importorskip("ray")
    cache = tmp_path_factory.mktemp("ray-worker-cache")
    ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": {"PANTOGYM_CACHE_DIR": str(cache)}})
    yield ray
    ray.shutdown()


def test_ray_tasks_see_the_driver_files_and_config_dir(ray_instance, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pantogym.config import load_actuator
    from pantogym.package_data import package_path

    configs = tmp_path / "configs"
    (configs / "actuator").mkdir(parents=True)
    (configs / "actuator" / "mine.toml").write_text((package_path("configs", "actuator", "frame-20ms.toml")).read_text())
    monkeypatch.setenv("PANTOGYM_CONFIG_DIR", str(configs))
    # the driver's user configs resolve by name in the tasks, and results come back in the jobs' order
    local = map_jobs(load_actuator, ["mine", "frame-20ms"])
    assert map_jobs(load_actuator, ["mine", "frame-20ms"], backend="ray") == local
    data = tmp_path / "data.bin"
    data.write_bytes(b"driver")
    assert map_jobs(Path.read_bytes, [data], backend="ray", files=[data]) == [b"driver"]


def test_comparison_gives_the_same_rows_on_ray(ray_instance) -> None:
    pytest.importorskip("stable_baselines3")
    from pantogym.comparison import run_comparison

    # passive at two speeds and the shipped PPO policy on the case it was trained on (320 km/h): its
    # directory reaches the workers through the object store
    kwargs = {"controllers": ["passive"], "speeds_kmh": [300.0, 320.0], "catenaries": ["benchmark-2015"], "seeds": [1000],
              "dual": False, "robustness": False, "policies": [str(SHIPPED_POLICIES_DIR / "ppo-default")]}  # fmt: skip
    local = run_comparison(**kwargs)
    on_ray = run_comparison(**kwargs, backend="ray", workers=2)
    assert [r["controller"] for r in local["rows"]] == ["passive", "passive", "rl:ppo-default"]
    assert on_ray["rows"] == local["rows"]
    assert without_wall_times(on_ray["cases"]) == without_wall_times(local["cases"])


def test_benchmark_evaluation_gives_the_same_results_on_ray(ray_instance, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("stable_baselines3")
    from pantogym.benchmark.leaderboard import load_results
    from pantogym.benchmark.runner import run_benchmark

    # a user factory, an RL method with no runs here (the shipped ppo-default policy: files the jobs
    # read), and a policy directory by a path relative to the driver's working directory, which the
    # Ray workers (started elsewhere) do not share unless they are given it
    shutil.copytree(SHIPPED_POLICIES_DIR / "ppo-default", tmp_path / "mine")
    monkeypatch.chdir(tmp_path)
    methods = [PASSIVE, "ppo", "mine"]
    common = {"seeds": [1000, 1001], "runs_dir": "runs"}
    local = run_benchmark(methods, ["default"], out="local", **common)
    on_ray = run_benchmark(methods, ["default"], out="ray", backend="ray", **common)
    assert without_wall_times(on_ray) == without_wall_times(local)
    assert without_wall_times(load_results("ray")) == without_wall_times(load_results("local"))
    assert sorted(load_results("ray")["default"]) == sorted(methods)


def test_the_commands_take_the_backend(ray_instance, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from pantogym.cli import main

    argv = ["benchmark", "--methods", PASSIVE, "--tasks", "default", "--seeds", "1000", "--runs-dir", str(tmp_path / "runs"),
            "--out", str(tmp_path / "out"), "--json"]  # fmt: skip
    assert main([*argv, "--backend", "ray"]) == 0  # on the instance this process is connected to
    assert [r["method"] for r in json.loads(capsys.readouterr().out)["tasks"]["default"]["rows"]] == [PASSIVE]
    assert main(["compare", "--speeds", "300", "--no-dual", "--no-robustness", "--address", "auto"]) == 2
    assert "run_comparison: address 'auto' is for the Ray backend (backend='ray')" in capsys.readouterr().err
    assert main([*argv, "--backend", "ray", "--address", "auto"]) == 2  # this process is connected to Ray already
    assert "already connected to Ray" in capsys.readouterr().err


def test_training_on_ray_writes_the_runs_on_the_driver(ray_instance, tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from pantogym.benchmark.runner import train_runs

    runs = tmp_path / "runs"
    done = train_runs(["ppo"], ["default"], [0], runs_dir=runs, total_timesteps=256, backend="ray")
    run = runs / "default" / "ppo" / "seed-0"
    assert [(r["seed"], r["directory"]) for r in done] == [(0, str(run))] and "files" not in done[0]
    assert {"best_model.zip", "model.zip", "vecnormalize.pkl", "config.json", "learning_curve.csv", "summary.json"} <= set(read_tree(run))
    assert json.loads((run / "config.json").read_text())["out"] == str(run)  # where the run lives, as a local run records it
    assert json.loads((run / "summary.json").read_text())["timesteps"] == done[0]["timesteps"] >= 256
    assert train_runs(["ppo"], ["default"], [0], runs_dir=runs, total_timesteps=256, backend="ray") == []  # done: not rerun


def test_rllib_ppo_trains_on_the_registered_env(ray_instance) -> None:
    pytest.importorskip("tree", reason="RLlib's dependencies (the ray extra)")
    from ray.rllib.algorithms.ppo import PPOConfig

    from pantogym.envs.rllib import register_rllib_envs

    assert register_rllib_envs() == register_rllib_envs()  # safe to call twice
    config = (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)  # the new API stack
        .environment("pantogym/Pantograph-v1", env_config={"speed_kmh": 300.0, "max_episode_steps": 100})
        .env_runners(num_env_runners=1, num_envs_per_env_runner=1)  # a remote env runner: the env comes through Ray's registry
        .training(train_batch_size_per_learner=200, minibatch_size=100, num_epochs=1)
        .debugging(seed=0)
    )
    algo = config.build_algo()
    try:
        results = [algo.train() for _ in range(2)]
    finally:
        algo.stop()
    for result in results:
        assert result["env_runners"]["num_episodes"] >= 1 and math.isfinite(result["env_runners"]["episode_return_mean"])


def test_tune_example_runs_its_trials_and_gets_the_metrics(ray_instance, tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    address = ray_instance.get_runtime_context().gcs_address  # the script joins this instance, as it would a cluster
    cmd = [sys.executable, str(ROOT / "agents" / "tune_ppo.py"), "--num-samples", "2", "--total-timesteps", "2048", "--eval-every",
           "1024", "--grace-period", "1024", "--address", address, "--storage-path", str(tmp_path), "--name", "smoke"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    trials = sorted(p.parent for p in (tmp_path / "smoke").glob("*/result.json"))
    assert len(trials) == 2
    for trial in trials:
        reports = [json.loads(line) for line in (trial / "result.json").read_text().splitlines()]
        assert reports and all(math.isfinite(r["sigma"]) and math.isfinite(r["return"]) for r in reports)
        assert reports[0]["timesteps"] < 1024 <= reports[-1]["timesteps"]  # the untrained evaluation first, then the trained ones
        assert (trial / "run" / "best_model.zip").is_file()  # the trial's training run, in its folder
    best = json.loads((tmp_path / "smoke" / "best.json").read_text())
    assert set(best["hyperparameters"]) == {"learning_rate", "n_steps", "gamma", "gae_lambda", "ent_coef"}
    assert math.isfinite(best["last_report"]["sigma"])
