"""The benchmark: its tasks, the paired evaluation, the leaderboards, training over seeds and the
command (pantogym.benchmark)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from pantogym.benchmark.evaluation import evaluate, resolve_method, scores
from pantogym.benchmark.leaderboard import leaderboard, leaderboard_markdown, load_results, save_results
from pantogym.benchmark.runner import median_run
from pantogym.benchmark.statistics import interquartile_mean
from pantogym.benchmark.tasks import TASKS, TRAINING_BUDGETS, get_task, resolve_tasks
from pantogym.comparison import EVALUATION_SEEDS, TRAINING_SEEDS

SEEDS = (1000, 1001)
ROOT = Path(__file__).resolve().parent.parent


def test_the_suite_covers_the_cases_and_its_seeds_are_held_out():
    assert {"default", "en50318-300", "randomized", "dual-trailing", "head-actuator"} <= set(TASKS)
    for task in TASKS.values():
        assert len(task.evaluation_seeds) >= 20 and len(set(task.evaluation_seeds)) == len(task.evaluation_seeds)
        assert set(task.evaluation_seeds) <= set(EVALUATION_SEEDS)
        assert not set(task.checkpoint_seeds) & (set(task.evaluation_seeds) | set(TRAINING_SEEDS))
        assert all(task.budget(a) > 0 for a in TRAINING_BUDGETS)
        assert "Hard" in task.summary
    assert get_task("dual-trailing").scored == 1 and get_task("dual-trailing").env_kwargs == {"controlled": "trailing"}
    with pytest.raises(ValueError, match="unknown task 'nope'; choose from"):
        get_task("nope")
    with pytest.raises(ValueError, match=r"tasks \['default'\] given more than once"):
        resolve_tasks(["default", "default"])


def test_passive_as_a_user_factory_scores_zero_on_every_episode_of_the_paired_design():
    result = evaluate("default", ["pantogym.controllers.base:PassiveController"], seeds=SEEDS)
    entry = result["methods"]["pantogym.controllers.base:PassiveController"]
    assert scores(entry).tolist() == [[0.0, 0.0]]
    episode = entry["runs"][0]["episodes"][0]
    assert not (episode["raises_max"] or episode["raises_loss"] or episode["harms_other"] or episode["terminated"])
    # the two seeds draw two lines: the passive sigma differs, the paired score does not
    sigmas = [e["pantographs"][0]["passive_sigma"] for e in result["passive"]]
    assert sigmas[0] != sigmas[1]


def test_a_controller_that_harms_is_flagged(tmp_path):
    # a constant push of the full force: sigma barely changes, the mean force and the maximum rise
    module = tmp_path / "pushing.py"
    module.write_text(
        "import numpy as np\nfrom pantogym.controllers.base import Controller\n"
        "class Push(Controller):\n    def force_command_n(self, obs):\n"
        "        return np.full(self.plant.n_controlled, self.plant.force_limit_n)\n"
    )
    sys.path.insert(0, str(tmp_path))
    try:
        result = evaluate("default", ["pushing:Push"], seeds=SEEDS)
    finally:
        sys.path.remove(str(tmp_path))
    episodes = result["methods"]["pushing:Push"]["runs"][0]["episodes"]
    assert all(e["raises_max"] and e["max_change_pct"] > 0 for e in episodes)


def test_bad_methods_are_named(tmp_path, monkeypatch):
    task = get_task("default")
    with pytest.raises(ValueError, match="unknown method 'nonsense'"):
        resolve_method("nonsense", task)
    with pytest.raises(ValueError, match="cannot import module 'no_such_module'"):
        resolve_method("no_such_module:factory", task)
    with pytest.raises(ValueError, match="has no callable 'missing'"):
        resolve_method("pantogym.controllers.base:missing", task)
    # without runs an RL method falls back only on a policy the benchmark shipped (its benchmark.json)
    import pantogym.benchmark.evaluation as evaluation

    shelf = tmp_path / "policies"
    monkeypatch.setattr(evaluation, "SHIPPED_POLICIES_DIR", shelf)
    with pytest.raises(ValueError, match="no runs in .*, and no shipped policy 'td3-default'"):
        resolve_method("td3", task, runs_dir=tmp_path)
    (shelf / "td3-default").mkdir(parents=True)
    (shelf / "td3-default" / "config.json").write_text("{}")
    with pytest.raises(ValueError, match="'td3-default' was shipped before the benchmark"):
        resolve_method("td3", task, runs_dir=tmp_path)
    monkeypatch.undo()
    # a policy is scored only on the plant it was trained for
    with pytest.raises(ValueError, match="was trained on pantogym/Pantograph-v1 .* not on task 'en50318-300'"):
        evaluate("en50318-300", ["ppo-default"], seeds=SEEDS)
    with pytest.raises(ValueError, match="training seeds"):
        evaluate("default", ["pantogym.controllers.base:PassiveController"], seeds=[3])


def _stored(task: str, method: str, matrix: list[list[float]]) -> dict:
    episodes = lambda row: [{"seed": 1000 + i, "score_pct": v, "max_change_pct": 0.0, "raises_max": False, "raises_loss": False,  # noqa: E731
                             "harms_other": False, "terminated": False,
                             "pantographs": [{"passive_sigma": 50.0, "loss_pct": 0.0, "passive_loss_pct": 0.0}]}
                            for i, v in enumerate(row)]  # fmt: skip
    return {"task": task, "method": method, "scored": 0, "passive": episodes([0.0] * len(matrix[0])),
            "runs": [{"run": f"seed-{k}", "info": {"timesteps": 100, "training_wall_s": 10.0}, "episodes": episodes(row)}
                     for k, row in enumerate(matrix)]}  # fmt: skip


def test_leaderboard_orders_by_iqm_aggregates_complete_methods_and_picks_the_median_run(tmp_path):
    results = {
        "default": {"a": _stored("default", "a", [[-30, -31, -29, -80], [-20, -21, -19, -20], [-25, -26, -24, -25]]),
                    "b": _stored("default", "b", [[-10, -11, -9, -10]])},
        "head-actuator": {"a": _stored("head-actuator", "a", [[-5, -6, -4, -5]])},
    }  # fmt: skip
    board = leaderboard(results, reps=500)
    rows = board["tasks"]["default"]["rows"]
    assert [r["method"] for r in rows] == ["a", "b"]
    assert rows[0]["low"] <= rows[0]["iqm"] <= rows[0]["high"]
    assert rows[0]["run_iqm"] == pytest.approx([-30.5, -20.0, -25.0])  # [-80, -31, -30, -29]: the middle two
    assert board["complete_methods"] == ["a"] and set(board["aggregate"]) == {"a"}
    assert board["probability_of_improvement"]["a > b"]["probability"] == pytest.approx(1.0)
    assert median_run(results["default"]["a"])["run"] == "seed-2"  # the middle one of -30.5, -20, -25
    text = leaderboard_markdown(board)
    assert "| a | -25.0 %" in text and "Aggregate over 2 tasks" in text
    # stored per task and method, loaded back the same
    for methods in results.values():
        for method, stored in methods.items():
            shared = {k: v for k, v in stored.items() if k not in ("method", "runs")}
            save_results({**shared, "methods": {method: {"runs": stored["runs"]}}}, tmp_path)
    loaded = load_results(tmp_path)
    assert leaderboard(loaded, reps=500)["tasks"]["default"]["rows"][0]["iqm"] == rows[0]["iqm"]


@pytest.mark.slow
def test_benchmark_train_reproduces_the_committed_ppo_row(tmp_path):
    """`pantogym benchmark --train` for PPO on the default task, seed 0, at the task's full budget
    (about 2 minutes here): its IQM lies within the committed row's interval, and close to the
    committed seed-0 run's."""
    pytest.importorskip("stable_baselines3")
    from pantogym.cli import main

    committed_path = ROOT / "agents" / "results" / "benchmark" / "runs" / "default" / "ppo.json"
    committed = json.loads(committed_path.read_text())
    row = next(r for r in leaderboard({"default": {"ppo": committed}})["tasks"]["default"]["rows"])
    seed_0 = next(r for r in committed["runs"] if r["run"] == "seed-0")
    out, runs = tmp_path / "results", tmp_path / "runs"
    argv = ["benchmark", "--train", "--methods", "ppo", "--tasks", "default", "--train-seeds", "0", "--runs-dir", str(runs),
            "--out", str(out), "--workers", "1", "--json"]  # fmt: skip
    assert main(argv) == 0
    assert (runs / "default" / "ppo" / "seed-0" / "best_model.zip").is_file() and (out / "leaderboard.md").is_file()
    mine = json.loads((out / "runs" / "default" / "ppo.json").read_text())
    assert mine["runs"][0]["info"]["timesteps"] >= get_task("default").budget("ppo")
    iqm = interquartile_mean(scores(mine))
    assert row["low"] <= iqm <= row["high"], (iqm, row["low"], row["high"])
    assert abs(iqm - interquartile_mean([e["score_pct"] for e in seed_0["episodes"]])) < 1.0


def test_the_command_lists_tasks_reports_stored_results_and_names_bad_input(tmp_path, capsys):
    from pantogym.cli import main

    assert main(["benchmark", "--list"]) == 0
    listing = capsys.readouterr().out
    assert all(name in listing for name in TASKS) and "Hard because" in listing
    stored = _stored("default", "a", [[-30, -31, -29, -28]])
    shared = {k: v for k, v in stored.items() if k not in ("method", "runs")}
    save_results({**shared, "methods": {"a": {"runs": stored["runs"]}}}, tmp_path)
    assert main(["benchmark", "--report-only", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "leaderboard.md").read_text()
    assert "| a | -29.5 %" in report and "Probability of improvement" in report
    assert json.loads((tmp_path / "leaderboard.json").read_text())["complete_methods"] == ["a"]
    assert main(["benchmark", "--tasks", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown task 'nope'" in capsys.readouterr().err


def test_ship_median_copies_the_median_run_and_says_of_which(tmp_path):
    from pantogym.benchmark.runner import ship_median

    stored = _stored("default", "ppo", [[-30, -31, -29, -28], [-20, -21, -19, -20], [-25, -26, -24, -25]])
    for k, run in enumerate(stored["runs"]):
        folder = tmp_path / "runs" / f"seed-{k}"
        folder.mkdir(parents=True)
        (folder / "config.json").write_text(json.dumps({"seed": k}))
        (folder / "checkpoints").mkdir()  # not shipped
        run["info"]["directory"] = str(folder)
    target = ship_median(stored, tmp_path / "policies")
    assert target.name == "ppo-default"
    assert json.loads((target / "config.json").read_text()) == {"seed": 2}
    assert json.loads((target / "benchmark.json").read_text()) == {"median_of": ["seed-0", "seed-1", "seed-2"], "shipped": "seed-2"}
    assert not (target / "checkpoints").exists()
