"""Search PPO's hyperparameters for a benchmark task with Ray Tune and the ASHA scheduler.

    python agents/tune_ppo.py --task default --num-samples 16
    python agents/tune_ppo.py --task default --num-samples 2 --total-timesteps 4096 --eval-every 2048 --name try

Each trial is one training run of ``pantogym.benchmark.training`` (the method config ``--method``
on the task, its hyperparameters overridden by the trial's draw from ``search_space()``), one Ray
task of one CPU. Every evaluation of the run on the task's checkpoint seeds (held out from the
benchmark's evaluation seeds and from training) is reported to Tune: ``sigma`` (mean contact-force
standard deviation, N), ``return`` and ``timesteps``. ASHA stops the trials whose ``--metric`` is
worst at each rung (``--grace-period`` env steps first, then rungs ``--reduction-factor`` times apart).

Seeds: every trial trains with ``--seed`` (the trials differ by their hyperparameters, not by their
luck [A: one seed per trial; confirm a pick over seeds with `pantogym benchmark --train`]); the
search space is sampled from ``--seed`` too. Written to ``--storage-path/--name``: Tune's experiment
(one folder per trial; the trial's run, with its ``best_model.zip``, in ``run/`` there) and
``best.json``: the hyperparameters and last report of the best trial among those that ran their
whole budget. On a cluster (``--address``),
``--storage-path`` must be storage every node reaches (NFS, ``s3://...``): Tune's rule.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import ray
from ray import tune
from ray.tune.schedulers import ASHAScheduler
from ray.tune.search.basic_variant import BasicVariantGenerator

from pantogym.benchmark.training import dataclass_arguments, resolve_args, train


@dataclass
class Args:
    task: str = "default"
    """A benchmark task (pantogym.benchmark.TASKS): the env, the plant and the checkpoint seeds."""
    method: str = "ppo"
    """The method config (pantogym/configs/agents/) whose hyperparameters are searched; its others stay."""
    seed: int = 0
    """Seed of every trial's training and of the search space's draws."""
    num_samples: int = 8
    """Trials (draws from the search space)."""
    total_timesteps: int = 0
    """Env steps per trial (0: the task's budget for PPO)."""
    eval_every: int = 20_000
    """Env steps between evaluations (each one a report to Tune)."""
    metric: str = "sigma"
    """What ASHA and the pick of the best trial go by: sigma (lower is better) or return (higher is better)."""
    grace_period: int = 40_000
    """Env steps every trial runs before ASHA may stop it."""
    reduction_factor: int = 3
    """ASHA's rungs: a trial goes on past a rung if its metric is in the best 1/reduction_factor."""
    max_concurrent_trials: int = 0
    """Trials running at once (0: as many as the cluster's CPUs allow)."""
    address: str = ""
    """Ray cluster to join (auto, HOST:6379, ray://HOST:10001); empty: a local instance of --cpus CPUs."""
    cpus: int = 2
    """CPUs of the local Ray instance started without --address."""
    storage_path: str = "agents/runs/tune"
    """Where Tune keeps the experiment: a folder (made absolute) or a URI such as s3://bucket/path."""
    name: str = "ppo-default"
    """The experiment's folder under --storage-path."""


MODES = {"sigma": "min", "return": "max"}


def search_space() -> dict[str, Any]:
    """PPO's hyperparameters searched [A: around SB3's defaults and the method config's values;
    n_steps x n_envs (8) stays a multiple of the config's batch size 256]."""
    return {
        "learning_rate": tune.loguniform(1e-4, 1e-3),
        "n_steps": tune.choice([128, 256, 512]),
        "gamma": tune.choice([0.98, 0.99, 0.995]),
        "gae_lambda": tune.choice([0.9, 0.95, 0.98]),
        "ent_coef": tune.choice([0.0, 1e-3, 1e-2]),
    }


def run_trial(config: dict[str, Any], args: Args) -> None:
    """One trial: a training run reporting each of its evaluations to Tune."""
    base = resolve_args({"config": args.method, "task": args.task})
    given: dict[str, Any] = {
        "config": args.method, "task": args.task, "seed": args.seed, "eval_every": args.eval_every,
        "out": str(Path(tune.get_context().get_trial_dir()) / "run"), "hyperparameters": {**base.hyperparameters, **config},
    }  # fmt: skip
    if args.total_timesteps:
        given["total_timesteps"] = args.total_timesteps
    train(resolve_args(given), on_evaluation=lambda row: tune.report({k: row[k] for k in ("sigma", "return", "timesteps")}))


def main(args: Args) -> tune.ResultGrid:
    if args.metric not in MODES:
        raise SystemExit(f"--metric must be one of {list(MODES)}, got {args.metric!r}")
    budget = args.total_timesteps or resolve_args({"config": args.method, "task": args.task}).total_timesteps
    if not 0 < args.grace_period <= budget:
        raise SystemExit(f"--grace-period must be between 1 and the trial's budget {budget} env steps, got {args.grace_period}")
    if not ray.is_initialized():
        ray.init(address=args.address or None, num_cpus=None if args.address else args.cpus, include_dashboard=False)
    storage = args.storage_path if "://" in args.storage_path else str(Path(args.storage_path).absolute())
    # stop_last_trials=False: a trial that reaches the budget ends by itself, after its run's files are written
    scheduler = ASHAScheduler(
        time_attr="timesteps", max_t=budget, grace_period=args.grace_period, reduction_factor=args.reduction_factor, stop_last_trials=False
    )
    tuner = tune.Tuner(
        tune.with_resources(tune.with_parameters(run_trial, args=args), {"cpu": 1}),
        param_space=search_space(),
        tune_config=tune.TuneConfig(
            metric=args.metric,
            mode=MODES[args.metric],
            scheduler=scheduler,
            num_samples=args.num_samples,
            search_alg=BasicVariantGenerator(random_state=args.seed),
            max_concurrent_trials=args.max_concurrent_trials or None,
        ),
        run_config=tune.RunConfig(name=args.name, storage_path=storage, sync_config=tune.SyncConfig(sync_artifacts=True)),
    )
    results = tuner.fit()
    # the best of the trials that ran their whole budget (ASHA stopped the others at a rung, where the
    # metric of a shorter training is not comparable); Tune's own pick if none did
    finished = [r for r in results if r.error is None and r.metrics.get("timesteps", 0) >= budget]
    sign = 1.0 if MODES[args.metric] == "min" else -1.0
    best = min(finished, key=lambda r: sign * r.metrics[args.metric]) if finished else results.get_best_result()
    summary = {"args": asdict(args), "hyperparameters": best.config, "last_report": best.metrics, "path": best.path}
    with results.filesystem.open_output_stream(f"{results.experiment_path}/best.json") as fh:  # a folder or s3://...
        fh.write(json.dumps(summary, indent=1, default=str).encode())
    print(json.dumps({"hyperparameters": best.config, args.metric: best.metrics[args.metric]}, indent=1))
    return results


if __name__ == "__main__":
    parsed = dataclass_arguments(Args, __doc__.splitlines()[0]).parse_args()
    main(Args(**{k: v for k, v in vars(parsed).items() if v is not None}))
    sys.exit(0)
