"""The benchmark's leaderboards: per task and over tasks, with intervals, from evaluation results.

Results are stored one file per task and method (``<out>/runs/<task>/<method>.json``, each an entry
of :func:`pantogym.benchmark.evaluation.evaluate` with its task's passive episodes), so that a
method evaluated later joins the leaderboard without rerunning the others.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .evaluation import scores
from .statistics import aggregate_interval, interquartile_mean, performance_profile, probability_of_improvement_interval, task_interval
from .tasks import TASKS

__all__ = ["BOOTSTRAP_REPS", "BOOTSTRAP_SEED", "save_results", "load_results", "leaderboard", "leaderboard_markdown",
           "improvement_markdown", "bands_markdown", "PROFILE_THRESHOLDS_PCT"]  # fmt: skip

BOOTSTRAP_REPS = 5000
BOOTSTRAP_SEED = 0  # the intervals are a fixed function of the scores: the same results give the same leaderboard
PROFILE_THRESHOLDS_PCT = np.linspace(-80.0, 20.0, 101)


def save_results(result: Mapping[str, Any], out: str | Path) -> list[Path]:
    """Write each method of one task's ``evaluate`` result to ``out/runs/<task>/<method>.json``."""
    written = []
    folder = Path(out) / "runs" / result["task"]
    folder.mkdir(parents=True, exist_ok=True)
    shared = {k: v for k, v in result.items() if k != "methods"}
    for method, entry in result["methods"].items():
        path = folder / f"{method.replace('/', '_').replace(':', '_')}.json"
        path.write_text(json.dumps({**shared, "method": method, **entry}, indent=1))
        written.append(path)
    return written


def load_results(out: str | Path) -> dict[str, dict[str, dict[str, Any]]]:
    """{task: {method: stored result}} of everything under ``out/runs``."""
    loaded: dict[str, dict[str, dict[str, Any]]] = {}
    for path in sorted(Path(out).glob("runs/*/*.json")):
        stored = json.loads(path.read_text())
        loaded.setdefault(stored["task"], {})[stored["method"]] = stored
    return loaded


def _band_sigma(episodes: Sequence[Mapping[str, Any]], scored: int) -> list[float] | None:
    """RMS of the scored pantograph's force in each of pantogym.metrics.FORCE_BANDS_HZ (N), the
    episodes' mean: sigma times the square root of the band's share of the variance."""
    pantographs = [e["pantographs"][scored] for e in episodes]
    if not all("band_share" in p for p in pantographs):
        return None
    return np.mean([p["sigma"] * np.sqrt(np.asarray(p["band_share"])) for p in pantographs], axis=0).tolist()


def _flags(stored: Mapping[str, Any]) -> dict[str, Any]:
    episodes = [e for run in stored["runs"] for e in run["episodes"]]
    return {
        "band_sigma_n": _band_sigma(episodes, stored["scored"]),
        "episodes_raising_max": int(sum(e["raises_max"] for e in episodes)),
        "episodes_raising_loss": int(sum(e["raises_loss"] for e in episodes)),
        "episodes_harming_other": int(sum(e["harms_other"] for e in episodes)),
        "terminated_episodes": int(sum(e["terminated"] for e in episodes)),
        "max_change_pct_mean": float(np.mean([e["max_change_pct"] for e in episodes])),
        "loss_pct_mean": float(np.mean([e["pantographs"][stored["scored"]]["loss_pct"] for e in episodes])),
        "passive_loss_pct_mean": float(np.mean([e["pantographs"][stored["scored"]]["passive_loss_pct"] for e in episodes])),
        "n_samples": len(episodes),
    }


def leaderboard(results: Mapping[str, Mapping[str, Mapping[str, Any]]], *, reps: int = BOOTSTRAP_REPS) -> dict[str, Any]:
    """Per task: every method's IQM score with its 95 % interval, mean, per-run IQMs, flags and cost;
    the aggregate over the tasks every listed method has; the probability of improvement of each
    method over each other on the tasks both have; performance profiles."""
    board: dict[str, Any] = {"tasks": {}, "aggregate": {}, "probability_of_improvement": {}, "profiles": {}}
    ordered = [t for t in TASKS if t in results] + sorted(t for t in results if t not in TASKS)
    by_method: dict[str, dict[str, np.ndarray]] = {}
    for task in ordered:
        rows = []
        for method, stored in results[task].items():
            matrix = scores(stored)
            by_method.setdefault(method, {})[task] = matrix
            interval = task_interval(matrix, reps=reps, rng=BOOTSTRAP_SEED)
            per_run = [interquartile_mean(row) for row in matrix]
            infos = [run["info"] for run in stored["runs"]]
            cost = {"timesteps": [i.get("timesteps") for i in infos], "training_wall_s": [i.get("training_wall_s") for i in infos]}
            rows.append({"method": method, **interval, "run_iqm": per_run, "runs": [r["run"] for r in stored["runs"]], **_flags(stored),
                         **cost, "passive_fallback": any(i.get("passive_fallback", False) for i in infos)})  # fmt: skip
        rows.sort(key=lambda r: r["iqm"])
        first = next(iter(results[task].values()))  # every method of a task stores the same passive episodes
        passive_sigma = [e["pantographs"][first["scored"]]["passive_sigma"] for e in first["passive"]]
        board["tasks"][task] = {"rows": rows, "passive_sigma_mean": float(np.mean(passive_sigma)), "n_episodes": len(passive_sigma),
                                "passive_band_sigma_n": _band_sigma(first["passive"], first["scored"])}  # fmt: skip
    complete = sorted(m for m, tasks in by_method.items() if set(tasks) == set(ordered))
    for method in complete:
        board["aggregate"][method] = aggregate_interval(by_method[method], reps=reps, rng=BOOTSTRAP_SEED)
    methods = sorted(by_method)
    for x in methods:
        for y in methods:
            if x != y and set(by_method[x]) & set(by_method[y]):
                common = sorted(set(by_method[x]) & set(by_method[y]))
                board["probability_of_improvement"][f"{x} > {y}"] = {
                    **probability_of_improvement_interval({t: by_method[x][t] for t in common}, {t: by_method[y][t] for t in common},
                                                          reps=min(reps, 2000), rng=BOOTSTRAP_SEED),
                    "tasks": common,
                }  # fmt: skip
    for task in ordered:
        board["profiles"][task] = {m: performance_profile(by_method[m][task], PROFILE_THRESHOLDS_PCT).tolist()
                                   for m in methods if task in by_method[m]}  # fmt: skip
    board["profile_thresholds_pct"] = PROFILE_THRESHOLDS_PCT.tolist()
    board["complete_methods"] = complete
    return board


def _interval(row: Mapping[str, Any]) -> str:
    return f"{row['iqm']:+.1f} % [{row['low']:+.1f}, {row['high']:+.1f}]"


def _cost(row: Mapping[str, Any]) -> str:
    steps = [s for s in row["timesteps"] if s]
    walls = [w for w in row["training_wall_s"] if w]
    if not steps:
        return "designed on training seeds"
    return f"{int(np.median(steps)):,} steps, {np.median(walls) / 60:.1f} min (median of {len(walls)})"


def leaderboard_markdown(board: Mapping[str, Any], methods: Sequence[str] | None = None) -> str:
    """The leaderboard as Markdown: a table per task, the aggregate, the probabilities of improvement."""
    out = []
    for task, entry in board["tasks"].items():
        description = TASKS[task].summary if task in TASKS else ""
        out.append(f"### {task}\n")
        out.append(f"{description} Passive: sigma {entry['passive_sigma_mean']:.2f} N (mean of {entry['n_episodes']} episodes).\n")
        out.append("| method | IQM sigma change [95 % CI] | mean | runs x episodes | per-run IQM | max change (mean) | "
                   "loss % (passive) | flags | training |")  # fmt: skip
        out.append("|---|---|---|---|---|---|---|---|---|")
        for r in entry["rows"]:
            if methods is not None and r["method"] not in methods:
                continue
            flags = [f"{label} in {r[key]} of {r['n_samples']}" for key, label in (
                ("episodes_raising_max", "raises max"), ("episodes_raising_loss", "raises loss"),
                ("episodes_harming_other", "harms the other pantograph"), ("terminated_episodes", "left the wire")) if r[key]]  # fmt: skip
            if r["passive_fallback"]:
                flags.append("passive (no design beat passive in training)")
            runs = " / ".join(f"{v:+.1f}" for v in r["run_iqm"]) if len(r["run_iqm"]) > 1 else ""
            out.append(f"| {r['method']} | {_interval(r)} | {r['mean']:+.1f} % | {r['n_runs']} x {r['n_episodes']} | {runs} | "
                       f"{r['max_change_pct_mean']:+.1f} % | {r['loss_pct_mean']:.2f} ({r['passive_loss_pct_mean']:.2f}) | "
                       f"{', '.join(flags)} | {_cost(r)} |")  # fmt: skip
        out.append("")
    if board["aggregate"]:
        out.append(f"### Aggregate over {len(board['tasks'])} tasks\n")
        out.append("IQM over every episode of every run of every task; the interval stratified by task and run.\n")
        out.append("| method | IQM sigma change [95 % CI] | mean | samples |")
        out.append("|---|---|---|---|")
        for method, r in sorted(board["aggregate"].items(), key=lambda kv: kv[1]["iqm"]):
            out.append(f"| {method} | {_interval(r)} | {r['mean']:+.1f} % | {r['n_episodes']} |")
        out.append("")
    return "\n".join(out)


def bands_markdown(board: Mapping[str, Any], task: str) -> str:
    """What remains of the force on ``task``, band by band (RMS per band, N), passive first."""
    from ..metrics import FORCE_BANDS_HZ

    entry = board["tasks"][task]
    heads = " | ".join(f"{lo:g}-{hi:g} Hz" for lo, hi in FORCE_BANDS_HZ)
    lines = [f"| method | {heads} |", "|---|" + "---|" * len(FORCE_BANDS_HZ)]
    if entry.get("passive_band_sigma_n"):
        lines.append("| passive | " + " | ".join(f"{v:.1f}" for v in entry["passive_band_sigma_n"]) + " |")
    for r in entry["rows"]:
        if r.get("band_sigma_n"):
            lines.append(f"| {r['method']} | " + " | ".join(f"{v:.1f}" for v in r["band_sigma_n"]) + " |")
    return "\n".join(lines) + "\n"


def improvement_markdown(board: Mapping[str, Any], methods: Sequence[str]) -> str:
    """P(row method better than column method) on the tasks both have, as a matrix (the 95 %
    intervals and the tasks are in the leaderboard's JSON)."""
    pairs = board["probability_of_improvement"]
    lines = ["| X \\ Y | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for x in methods:
        cells = [f"{pairs[f'{x} > {y}']['probability']:.2f}" if f"{x} > {y}" in pairs else "" for y in methods]
        lines.append(f"| {x} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
