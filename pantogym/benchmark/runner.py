"""The whole benchmark: training the RL methods over seeds, evaluating every method on every task,
shipping each RL method's median run. What ``pantogym benchmark`` runs."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..controllers.policy import SHIPPED_POLICIES_DIR
from ..pool import check_backend, map_jobs, read_tree, write_tree
from .evaluation import CLASSICAL_METHODS, RL_METHODS, RUNS_DIR, evaluate, resolve_method, scores
from .leaderboard import save_results
from .statistics import interquartile_mean
from .tasks import Task, resolve_tasks

__all__ = ["DEFAULT_TRAINING_SEEDS", "TRAIN_BUS_METHODS", "train_runs", "run_benchmark", "median_run", "ship_median"]

DEFAULT_TRAINING_SEEDS = (0, 1, 2)  # three runs per method and task: the protocol's least
TRAIN_BUS_METHODS = ("leader-fir", "leader-fir+lqg", "ppo-bus")  # they observe the pantograph ahead: only tasks scoring a trailing one


def run_directory(runs_dir: str | Path, task: Task, method: str, seed: int) -> Path:
    return Path(runs_dir) / task.name / method / f"seed-{seed}"


def _train_job(job: tuple) -> dict[str, Any]:
    """One training run. ``send_files``: the worker may not share the driver's disk (Ray): it trains
    into a folder of its own and returns the run's files (``"files"``) for the driver to write."""
    method, task_name, seed, runs_dir, total_timesteps, send_files = job
    from .tasks import get_task
    from .training import resolve_args, train  # torch and SB3: only where training runs

    task = get_task(task_name)
    out = run_directory(runs_dir, task, method, seed)
    given: dict[str, Any] = {"config": method, "task": task.name, "seed": int(seed), "out": str(out)}
    if total_timesteps is not None:
        given.update(total_timesteps=int(total_timesteps), eval_every=max(1, int(total_timesteps) // 2))
    result: dict[str, Any] = {"method": method, "task": task.name, "seed": int(seed), "directory": str(out)}
    if not send_files:
        return {**result, **train(resolve_args(given))}
    with tempfile.TemporaryDirectory(prefix="pantogym-run-") as folder:
        summary = train(resolve_args({**given, "out": folder}))
        files = read_tree(folder)
    # the run's config names where the run lives (the driver's directory), as a local run's does
    config = json.loads(files["config.json"])
    files["config.json"] = json.dumps({**config, "out": str(out)}, indent=2).encode()
    return {**result, **summary, "files": files}


def train_runs(
    methods: Sequence[str], tasks: Sequence[str] | None = None, seeds: Sequence[int] = DEFAULT_TRAINING_SEEDS, *,
    runs_dir: str | Path = RUNS_DIR, total_timesteps: int | None = None, workers: int = 1,
    progress: Callable[[dict[str, Any]], None] | None = None, backend: str = "local", address: str | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Train every RL method of ``methods`` on every task over ``seeds`` into
    ``runs_dir/<task>/<method>/seed-<k>`` with the task's budget (or ``total_timesteps``: a short
    run for a test). A run whose summary.json exists is done and skipped: an interrupted training
    resumes where it stopped. ``workers``, ``backend``, ``address``: see :func:`pantogym.pool.run_jobs`
    (with Ray, each run is a task of one CPU that trains on its node's disk and returns the run's
    files, which this process writes into ``runs_dir`` as each run finishes, summary.json last)."""
    check_backend(backend, workers, address, 0, caller="train_runs")
    unknown = sorted(set(methods) - set(RL_METHODS))
    if unknown:
        raise ValueError(f"methods {unknown} are not RL methods; train one of {list(RL_METHODS)}")
    if not seeds or any(isinstance(s, bool) or int(s) != s or s < 0 for s in seeds):
        raise ValueError(f"training seeds must be non-negative integers, got {list(seeds)}")
    jobs = []
    for task in resolve_tasks(tasks):
        for method in [m for m in methods if task.scored > 0 or m not in TRAIN_BUS_METHODS]:
            for seed in seeds:
                if not (run_directory(runs_dir, task, method, seed) / "summary.json").exists():
                    jobs.append((method, task.name, int(seed), str(runs_dir), total_timesteps, backend == "ray"))

    def finished(result: dict[str, Any]) -> None:
        files = result.pop("files", None)
        if files is not None:  # a Ray run's files: written here, summary.json (the mark of a finished run) last
            write_tree(result["directory"], files, last=("summary.json",))
        if progress is not None:
            progress(result)

    return map_jobs(_train_job, jobs, workers, progress=finished, backend=backend, address=address)


def _evaluate_job(job: tuple) -> dict[str, Any]:
    task_name, methods, seeds, runs_dir = job
    return evaluate(task_name, methods, seeds=seeds, runs_dir=runs_dir)


def run_benchmark(
    methods: Sequence[str], tasks: Sequence[str] | None = None, *, seeds: Sequence[int] | None = None,
    runs_dir: str | Path = RUNS_DIR, out: str | Path | None = None, workers: int = 1,
    progress: Callable[[dict[str, Any]], None] | None = None, backend: str = "local", address: str | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Evaluate ``methods`` on ``tasks`` (on each task's seeds, or ``seeds``); with ``out``, store
    each (task, method) result under ``out/runs`` as its job finishes. The classical methods of a task share one job
    (one design); every other method is a job of its own. ``workers``, ``backend``, ``address``:
    see :func:`pantogym.pool.run_jobs` (with Ray, the policies the jobs load are sent to the workers)."""
    if not methods:
        raise ValueError("methods: give at least one method")
    check_backend(backend, workers, address, 0, caller="run_benchmark")
    jobs, policies = [], set()
    for task in resolve_tasks(tasks):
        # the train bus's methods need a pantograph ahead of the scored one: elsewhere they do not apply
        applicable = [m for m in methods if task.scored > 0 or m not in TRAIN_BUS_METHODS]
        classical = [m for m in applicable if m in CLASSICAL_METHODS]
        if classical:
            jobs.append((task.name, classical, seeds, str(runs_dir)))
        jobs.extend((task.name, [m], seeds, str(runs_dir)) for m in applicable if m not in CLASSICAL_METHODS)
        if backend == "ray":  # what the jobs load by path (trained runs, shipped policies, policy directories) goes to the workers
            for method in applicable:
                policies.update(run.info["directory"] for run in resolve_method(method, task, runs_dir) if "directory" in run.info)
    # the designs take longest: their jobs start first
    first = sorted(range(len(jobs)), key=lambda i: not any(m in CLASSICAL_METHODS for m in jobs[i][1]))

    def finished(result: dict[str, Any]) -> None:
        if out is not None:  # stored as soon as it is done, by this process: a later job's failure loses nothing
            save_results(result, out)
        if progress is not None:
            progress(result)

    return map_jobs(_evaluate_job, jobs, workers, progress=finished, start_order=first, backend=backend, address=address,
                    files=sorted(policies))  # fmt: skip


def median_run(stored: dict[str, Any]) -> dict[str, Any]:
    """The run whose IQM is the median of the method's runs (the lower one of the middle two for an
    even count): the typical run, not the lucky one."""
    matrix = scores(stored)
    ranked = sorted(range(len(matrix)), key=lambda i: interquartile_mean(matrix[i]))
    return stored["runs"][ranked[(len(ranked) - 1) // 2]]


def ship_median(stored: dict[str, Any], destination: str | Path = SHIPPED_POLICIES_DIR) -> Path:
    """Copy the median run's policy of a stored (task, method) result to ``destination/<method>-<task>``."""
    run = median_run(stored)
    source = Path(run["info"]["directory"])
    if not (source / "config.json").is_file():
        raise ValueError(f"{stored['method']} on {stored['task']}: the median run's directory {source} holds no policy")
    target = Path(destination) / f"{stored['method']}-{stored['task']}"
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(source, target, ignore=shutil.ignore_patterns("checkpoints", "tb"))
    (target / "benchmark.json").write_text(json.dumps({"median_of": [r["run"] for r in stored["runs"]], "shipped": run["run"]}, indent=1))
    return target
