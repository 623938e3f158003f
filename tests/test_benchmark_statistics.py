"""pantogym.benchmark.statistics: against hand-worked values, against rliable 1.2, and by the coverage of its intervals."""

from __future__ import annotations

import numpy as np
import pytest

from pantogym.benchmark.statistics import (
    aggregate_interval,
    interquartile_mean,
    performance_profile,
    probability_of_improvement,
    probability_of_improvement_interval,
    stratified_bootstrap_ci,
    task_interval,
)

# Bootstrap bounds against rliable's, as a share of rliable's interval width. Both are Monte Carlo estimates of the same
# quantiles (ours with OUR_REPS, rliable with its reps), so they differ by sampling error only. Observed over 20 data
# sets and seeds each (40 bounds): IQM intervals (rliable 5000 reps) rms 0.011-0.012, max 0.026; probability of
# improvement (rliable 2000 reps, its Mann-Whitney per task per replicate is slow) over 10 seeds rms 0.015, max 0.032.
# The tolerances are about 4 rms; a 90 % interval in place of the 95 % one moves a bound by >= 0.074 of the width on
# these data, and a bootstrap not stratified by run (or stratified by episode) by > 0.6.
IQM_BOUND_TOL = 0.05
POI_BOUND_TOL = 0.06
OUR_REPS = 20_000


@pytest.fixture
def numpy_global_seed():
    """Seed numpy's global generator and restore it afterwards: rliable's bootstraps draw from np.random, ignoring
    their random_state."""
    state = np.random.get_state()
    yield np.random.seed
    np.random.set_state(state)


def _rliable_iqm(matrix):
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(matrix)])


# --- interquartile mean -------------------------------------------------------------------------------------------


def test_iqm_hand_worked():
    # 8 values: sorted -50 -3 | 1 2 4 7 | 10 100; 2 cut from each end
    assert interquartile_mean(np.array([10.0, -3.0, 7.0, 1.0, 100.0, 4.0, -50.0, 2.0])) == pytest.approx(3.5)
    # 10 values (0.25 n = 2.5): floor(2.5) = 2 cut from each end -> 1 2 3 4 5 6
    ten = np.array([[5.0, -100.0, 3.0, 1000.0, 0.0], [1.0, 6.0, 50.0, 2.0, 4.0]])
    assert interquartile_mean(ten) == pytest.approx(3.5)
    # 7 values (1.75): 1 cut from each end -> mean of 2 3 4 5 9 = 4.6
    assert interquartile_mean([9.0, 2.0, -7.0, 3.0, 4.0, 5.0, 80.0]) == pytest.approx(4.6)
    # fewer than 4 values: nothing cut
    assert interquartile_mean([1.0, 2.0, 6.0]) == pytest.approx(3.0)
    assert interquartile_mean([[-12.5]]) == -12.5


@pytest.mark.parametrize("shape", [(1, 7), (7, 1), (2, 5), (3, 4), (5, 13), (10, 30), (1, 1), (1, 2), (3, 1)])
def test_iqm_matches_rliable(shape):
    pytest.importorskip("rliable")
    scores = np.random.default_rng(sum(shape)).normal(-25.0, 10.0, size=shape)
    np.testing.assert_allclose(interquartile_mean(scores), _rliable_iqm(scores)[0], rtol=1e-12, atol=1e-12)


# --- probability of improvement -----------------------------------------------------------------------------------


def test_probability_of_improvement_hand_worked():
    # pairs (x, y): (1,2) (1,3) (2,3) x lower, (2,2) a tie -> 3.5 / 4
    assert probability_of_improvement({"t": np.array([1.0, 2.0])}, {"t": np.array([2.0, 3.0])}) == pytest.approx(0.875)
    x = {"a": np.array([[-40.0, -35.0], [-30.0, -38.0]]), "b": np.array([[1.0, 2.0, 3.0]])}
    y = {"a": np.array([[-10.0, -5.0, 0.0]]), "b": np.array([[10.0, 20.0]])}
    assert probability_of_improvement(x, y) == 1.0  # every x lower
    assert probability_of_improvement(y, x) == 0.0
    assert probability_of_improvement(x, x) == 0.5
    # a task only one method has is left out
    assert probability_of_improvement({**x, "c": np.array([99.0])}, y) == 1.0
    mixed = {"a": np.array([0.0, 1.0]), "b": np.array([5.0])}
    assert probability_of_improvement(mixed, {"a": np.array([0.5]), "b": np.array([5.0])}) == pytest.approx((0.5 + 0.5) / 2)


def test_probability_of_improvement_identical_is_half():
    scores = {t: np.random.default_rng(k).normal(size=(3, 11)).round(1) for k, t in enumerate("abc")}  # with ties
    assert probability_of_improvement(scores, {t: s.copy() for t, s in scores.items()}) == pytest.approx(0.5, abs=1e-15)


def _rliable_layout(x_by_task, y_by_task):
    """rliable's (runs, tasks) matrices, higher is better: each task's samples (runs x episodes, flattened) as a
    column, negated."""
    tasks = list(x_by_task)
    return np.stack([-np.ravel(x_by_task[t]) for t in tasks], axis=1), np.stack([-np.ravel(y_by_task[t]) for t in tasks], axis=1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_probability_of_improvement_matches_rliable(seed):
    pytest.importorskip("rliable")
    from rliable import metrics

    g = np.random.default_rng(seed)
    # rounded to whole percent, so ties occur; X and Y differ in runs and episodes, equal samples across tasks
    x = {t: g.normal(m, 8.0, size=(3, 10)).round() for t, m in (("a", -30.0), ("b", -10.0), ("c", -22.0))}
    y = {t: g.normal(m, 8.0, size=(2, 12)).round() for t, m in (("a", -27.0), ("b", -12.0), ("c", -22.0))}
    x_matrix, y_matrix = _rliable_layout(x, y)
    np.testing.assert_allclose(probability_of_improvement(x, y), metrics.probability_of_improvement(x_matrix, y_matrix), rtol=1e-12)
    np.testing.assert_allclose(probability_of_improvement(y, x), metrics.probability_of_improvement(y_matrix, x_matrix), rtol=1e-12)


def _poi_data(seed):
    g = np.random.default_rng(300 + seed)
    x = {"a": g.normal(-30.0, 8.0, size=(2, 20)), "b": g.normal(-20.0, 5.0, size=(2, 20))}
    y = {"a": g.normal(-27.0, 8.0, size=(1, 30)), "b": g.normal(-21.0, 5.0, size=(1, 30))}
    return x, y


@pytest.mark.parametrize("seed", [0])
def test_probability_of_improvement_interval_matches_rliable(seed, numpy_global_seed):
    pytest.importorskip("rliable")
    from rliable import library as rly
    from rliable import metrics

    x, y = _poi_data(seed)
    ours = probability_of_improvement_interval(x, y, reps=OUR_REPS, rng=seed)
    numpy_global_seed(seed)
    points, intervals = rly.get_interval_estimates(
        {"m": list(_rliable_layout(x, y))}, lambda a, b: np.array([metrics.probability_of_improvement(a, b)]), reps=2000
    )
    low, high = intervals["m"][:, 0]
    assert ours["n_tasks"] == 2
    np.testing.assert_allclose(ours["probability"], points["m"][0], rtol=1e-12)
    assert abs(ours["low"] - low) <= POI_BOUND_TOL * (high - low)
    assert abs(ours["high"] - high) <= POI_BOUND_TOL * (high - low)


# --- bootstrap intervals ------------------------------------------------------------------------------------------


def _task_data(seed):
    """4 runs with distinct levels (so stratifying by run matters) and skewed episode scatter, (4, 30)."""
    g = np.random.default_rng(100 + seed)
    return np.array([[-45.0], [-30.0], [-20.0], [-5.0]]) + g.gamma(2.0, 4.0, size=(4, 30))


def _suite_data(seed):
    """Two tasks with 3 and 5 runs of 25 episodes."""
    g = np.random.default_rng(200 + seed)
    return {
        "a": np.array([[-40.0], [-25.0], [-10.0]]) + g.gamma(2.0, 4.0, size=(3, 25)),
        "b": np.array([[-20.0], [-15.0], [-5.0], [0.0], [5.0]]) + g.normal(0.0, 6.0, size=(5, 25)),
    }


def _rliable_interval(matrix, seed, numpy_global_seed):
    from rliable import library as rly

    numpy_global_seed(seed)
    points, intervals = rly.get_interval_estimates({"m": matrix}, _rliable_iqm, reps=5000)
    return points["m"][0], intervals["m"][0, 0], intervals["m"][1, 0]


@pytest.mark.parametrize("seed", [0])
def test_task_interval_matches_rliable(seed, numpy_global_seed):
    pytest.importorskip("rliable")
    scores = _task_data(seed)
    ours = task_interval(scores, reps=OUR_REPS, rng=seed)
    # rliable resamples its "runs" (rows) within each of its "tasks" (columns): our episodes within each of our runs
    point, low, high = _rliable_interval(scores.T, seed, numpy_global_seed)
    np.testing.assert_allclose(ours["iqm"], point, rtol=1e-12)
    assert abs(ours["low"] - low) <= IQM_BOUND_TOL * (high - low)
    assert abs(ours["high"] - high) <= IQM_BOUND_TOL * (high - low)
    assert ours["mean"] == pytest.approx(scores.mean())
    assert (ours["n_runs"], ours["n_episodes"]) == (4, 30)


@pytest.mark.parametrize("seed", [0])
def test_aggregate_interval_matches_rliable(seed, numpy_global_seed):
    pytest.importorskip("rliable")
    by_task = _suite_data(seed)
    ours = aggregate_interval(by_task, reps=OUR_REPS, rng=seed)
    # rliable's columns: one per (task, run) pair, holding that run's episodes
    point, low, high = _rliable_interval(np.concatenate([s.T for s in by_task.values()], axis=1), seed, numpy_global_seed)
    np.testing.assert_allclose(ours["iqm"], point, rtol=1e-12)
    assert abs(ours["low"] - low) <= IQM_BOUND_TOL * (high - low)
    assert abs(ours["high"] - high) <= IQM_BOUND_TOL * (high - low)
    pooled = np.concatenate([s.ravel() for s in by_task.values()])
    assert ours["mean"] == pytest.approx(pooled.mean())
    assert (ours["n_tasks"], ours["n_runs"], ours["n_episodes"]) == (2, 8, 200)


def test_bootstrap_resamples_within_strata():
    # each stratum constant: a stratified resample never changes the pooled mean, a pooled resample would
    point, low, high = stratified_bootstrap_ci([np.zeros(10), np.ones(10)], lambda s: np.concatenate(s).mean(), reps=200, rng=0)
    assert point == low == high == 0.5
    result = task_interval(np.array([[-40.0] * 8, [-10.0] * 8]), reps=200, rng=0)
    assert result["iqm"] == result["low"] == result["high"] == -25.0


def test_bootstrap_vectorized_and_reproducible():
    scores = _task_data(3)

    def per_replicate(strata):
        return interquartile_mean(np.concatenate(strata))

    plain = stratified_bootstrap_ci(list(scores), per_replicate, reps=300, rng=7)
    # the same draws from the same seed, whether or not the statistic takes them in a batch
    np.testing.assert_allclose(plain, (lambda r: (r["iqm"], r["low"], r["high"]))(task_interval(scores, reps=300, rng=7)), rtol=1e-12)
    assert stratified_bootstrap_ci(list(scores), per_replicate, reps=300, rng=np.random.default_rng(7)) == plain
    assert stratified_bootstrap_ci(list(scores), per_replicate, reps=300, rng=8) != plain
    # a single run is a plain bootstrap over its episodes
    single = task_interval(scores[:1], reps=300, rng=7)
    assert single["low"] < single["iqm"] < single["high"]
    assert single["n_runs"] == 1


def test_bootstrap_confidence_narrows_interval():
    scores = _task_data(4)
    wide = task_interval(scores, reps=2000, confidence=0.99, rng=1)
    narrow = task_interval(scores, reps=2000, confidence=0.5, rng=1)
    assert wide["low"] < narrow["low"] < narrow["iqm"] < narrow["high"] < wide["high"]


@pytest.mark.parametrize("which", ["task", "aggregate"])
def test_interval_coverage(which):
    # The IQM of N(mu, s) is mu by symmetry. Coverage of 300 nominal 95 % intervals: binomial sd 0.013, so the band
    # 0.88-0.99 is about -5 / +3 sd wide (the percentile bootstrap tends to cover a little less than nominal). Seeds
    # 0-5 gave 0.92-0.97 (task) and 0.91-0.95 (aggregate).
    mu, sd, draws = -30.0, 10.0, 300
    g = np.random.default_rng(2021)
    covered = 0
    for _ in range(draws):
        if which == "task":
            result = task_interval(g.normal(mu, sd, size=(3, 20)), reps=500, rng=g)
        else:
            result = aggregate_interval({"a": g.normal(mu, sd, size=(2, 15)), "b": g.normal(mu, sd, size=(4, 15))}, reps=500, rng=g)
        covered += result["low"] <= mu <= result["high"]
    assert 0.88 <= covered / draws <= 0.99


# --- performance profile ------------------------------------------------------------------------------------------


def test_performance_profile_hand_worked():
    scores = np.array([[-40.0, -30.0, -30.0], [-10.0, 0.0, 5.0]])
    profile = performance_profile(scores, [-50.0, -40.0, -30.0, -20.0, 0.0, 5.0, np.inf])
    np.testing.assert_allclose(profile, [0.0, 1 / 6, 3 / 6, 3 / 6, 5 / 6, 1.0, 1.0])
    assert performance_profile(scores, -30.0).shape == ()


def test_performance_profile_matches_rliable():
    pytest.importorskip("rliable")
    from rliable import library as rly

    scores = np.random.default_rng(5).normal(-20.0, 15.0, size=(4, 25)).round()  # ties with the thresholds
    thresholds = np.arange(-60.0, 21.0, 5.0)
    # rliable's score distribution is the share above each threshold
    expected = 1.0 - rly.score_distributions(scores, thresholds)
    np.testing.assert_allclose(performance_profile(scores, thresholds), expected, rtol=0, atol=1e-15)


# --- bad input ----------------------------------------------------------------------------------------------------


def _iqm_statistic(strata):
    return interquartile_mean(np.concatenate(strata))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: interquartile_mean([]), "scores is empty"),
        (lambda: interquartile_mean([1.0, np.nan]), "scores holds NaN"),
        (lambda: interquartile_mean([1.0, np.inf]), "scores holds NaN or infinite"),
        (lambda: stratified_bootstrap_ci([], _iqm_statistic, rng=0), "strata is empty"),
        (lambda: stratified_bootstrap_ci([np.ones(3), np.array([])], _iqm_statistic, rng=0), r"strata\[1\] is empty"),
        (lambda: stratified_bootstrap_ci([np.ones((2, 3))], _iqm_statistic, rng=0), r"strata\[0\] must be 1-D"),
        (lambda: stratified_bootstrap_ci([np.array([1.0, np.nan])], _iqm_statistic, rng=0), r"strata\[0\] holds NaN"),
        (lambda: stratified_bootstrap_ci([np.ones(3)], _iqm_statistic, reps=0, rng=0), "reps must be a positive integer"),
        (lambda: stratified_bootstrap_ci([np.ones(3)], _iqm_statistic, reps=2.5, rng=0), "reps must be a positive integer"),
        (lambda: stratified_bootstrap_ci([np.ones(3)], _iqm_statistic, confidence=0.0, rng=0), "confidence must lie"),
        (lambda: stratified_bootstrap_ci([np.ones(3)], _iqm_statistic, confidence=1.0, rng=0), "confidence must lie"),
        (lambda: stratified_bootstrap_ci([np.ones(3)], _iqm_statistic, confidence=95, rng=0), "confidence must lie"),
        (lambda: task_interval(np.ones(5), rng=0), r"scores must have shape \(n_runs, n_episodes\)"),
        (lambda: task_interval(np.ones((2, 0)), rng=0), "scores is empty"),
        (lambda: task_interval(np.array([[1.0, np.nan]]), rng=0), "scores holds NaN"),
        (lambda: task_interval(np.ones((2, 3)), reps=-1, rng=0), "reps must be a positive integer"),
        (lambda: task_interval(np.ones((2, 3)), confidence=-0.5, rng=0), "confidence must lie"),
        (lambda: aggregate_interval({}, rng=0), "scores_by_task is empty"),
        (lambda: aggregate_interval({"a": np.ones((1, 3)), "b": np.ones((0, 3))}, rng=0), r"scores_by_task\['b'\] is empty"),
        (lambda: aggregate_interval({"a": np.full((1, 3), np.nan)}, rng=0), r"scores_by_task\['a'\] holds NaN"),
        (lambda: aggregate_interval({"a": np.ones((1, 3))}, reps=0, rng=0), "reps must be a positive integer"),
        (lambda: probability_of_improvement({"a": [1.0]}, {"b": [1.0]}), "share no task"),
        (lambda: probability_of_improvement({"a": []}, {"a": [1.0]}), r"x_by_task\['a'\] is empty"),
        (lambda: probability_of_improvement({"a": [1.0]}, {"a": [np.nan]}), r"y_by_task\['a'\] holds NaN"),
        (lambda: probability_of_improvement_interval({"a": [1.0]}, {"a": [2.0]}, confidence=1.5, rng=0), "confidence must lie"),
        (lambda: performance_profile([], [0.0]), "scores is empty"),
        (lambda: performance_profile([1.0], [np.nan]), "thresholds holds NaN"),
    ],
)
def test_bad_input_raises(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_rng_must_be_given():
    with pytest.raises(TypeError, match="rng must be"):
        task_interval(np.ones((2, 3)), rng=None)
