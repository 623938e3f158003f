"""Aggregate statistics of benchmark scores, after Agarwal et al. (NeurIPS 2021) and their ``rliable`` library.

A score is one episode's contact-force sigma change against a passive pantograph on the same seed, in %; lower is
better. The sample unit is one episode of one run (a training seed; a classical controller has one run), so the
scores of one method on one task form an array of shape (n_runs, n_episodes).

Implemented here in numpy/scipy so that pantogym does not depend on rliable (which pins an old pandas); the tests
check these functions against rliable 1.2. Intervals are percentile intervals of a stratified bootstrap: the strata
(the runs of a task, or the (task, run) pairs of a suite) are held fixed and the episodes resampled within each, so
an interval reflects the episode-to-episode spread of the runs at hand, not what other training seeds would give.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import scipy.stats

__all__ = [
    "interquartile_mean",
    "stratified_bootstrap_ci",
    "task_interval",
    "aggregate_interval",
    "probability_of_improvement",
    "probability_of_improvement_interval",
    "performance_profile",
]

IQM_CUT = 0.25  # proportion trimmed from each end: the IQM is the mean of the middle 50 %
# Bootstrap draws are made this many values at a time at most (reps x samples), so memory stays bounded (~32 MB of
# float64) however many samples a suite pools.
_CHUNK_VALUES = 1 << 22


def _samples(values: object, name: str) -> np.ndarray:
    """``values`` as a flat float array, refused if empty or not finite."""
    flat = np.asarray(values, dtype=float).ravel()
    if flat.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(flat)):
        raise ValueError(f"{name} holds NaN or infinite values")
    return flat


def _score_matrix(scores: object, name: str) -> np.ndarray:
    """``scores`` as a finite float array of shape (n_runs, n_episodes), both at least 1."""
    matrix = np.asarray(scores, dtype=float)
    if matrix.ndim != 2:
        raise ValueError(f"{name} must have shape (n_runs, n_episodes), got shape {matrix.shape}")
    _samples(matrix, name)  # refuses a (0, n) or (n, 0) matrix and non-finite values
    return matrix


def _check_bootstrap_arguments(reps: int, confidence: float, rng: np.random.Generator | int) -> np.random.Generator:
    """Refuse bad ``reps`` and ``confidence``; return ``rng`` as a Generator."""
    if isinstance(reps, bool) or not isinstance(reps, int | np.integer) or reps < 1:
        raise ValueError(f"reps must be a positive integer, got {reps!r}")
    if not (isinstance(confidence, int | float | np.floating) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must lie strictly between 0 and 1, got {confidence!r}")
    # no unseeded default: a benchmark interval must be reproducible
    if isinstance(rng, bool) or not isinstance(rng, np.random.Generator | int | np.integer):
        raise TypeError(f"rng must be a numpy Generator or an integer seed, got {type(rng).__name__}")
    return np.random.default_rng(rng)


def _iqm_rows(values: np.ndarray) -> np.ndarray:
    """IQM of each row of a 2-D array: scipy.stats.trim_mean(row, 0.25) without its per-call overhead (~0.3 ms)."""
    n = values.shape[1]
    cut = int(IQM_CUT * n)  # trim_mean's floor(0.25 n) from each end; < n - cut for every n >= 1
    middle = np.partition(values, (cut, n - cut - 1), axis=1)[:, cut : n - cut]
    return middle.mean(axis=1)


def _improvement_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X < Y) + P(X = Y) / 2 over all pairs, for each row of x (reps, n_x) and y (reps, n_y)."""
    n_x, n_y = x.shape[1], y.shape[1]
    # Mann-Whitney through mid-ranks of the pooled row: the y rank sum less its minimum counts the pairs with y > x,
    # ties as 1/2; O(n log n) per row where comparing all pairs is O(n_x n_y).
    ranks = scipy.stats.rankdata(np.concatenate([x, y], axis=1), method="average", axis=1)
    u_y = ranks[:, n_x:].sum(axis=1) - n_y * (n_y + 1) / 2
    return u_y / (n_x * n_y)


def interquartile_mean(scores: np.ndarray) -> float:
    """Interquartile mean (IQM) of all values of ``scores``.

    The mean of the middle 50 % of the values: ``scipy.stats.trim_mean(flat, 0.25)``, which drops
    ``floor(0.25 n)`` values from each end (rliable's ``metrics.aggregate_iqm``).

    Parameters
    ----------
    scores : array_like
        Scores of any shape, pooled.

    Returns
    -------
    float
        The IQM.

    Raises
    ------
    ValueError
        If ``scores`` is empty or holds NaN or infinite values.
    """
    return float(_iqm_rows(_samples(scores, "scores")[np.newaxis, :])[0])


def stratified_bootstrap_ci(
    strata: Sequence[np.ndarray],
    statistic: Callable[[Sequence[np.ndarray]], float],
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int,
    vectorized: bool = False,
) -> tuple[float, float, float]:
    """Percentile confidence interval of ``statistic`` from a stratified bootstrap.

    Each replicate resamples every stratum independently, with replacement, to its own size.

    Parameters
    ----------
    strata : sequence of 1-D arrays
        The samples of each stratum.
    statistic : callable
        Maps a sequence of strata (in the order given) to a float. With ``vectorized``, it is given a sequence of
        arrays of shape (m, n_k), one row per replicate, and must return an array of shape (m,).
    reps : int
        Number of bootstrap replicates, at least 1.
    confidence : float
        Coverage of the interval, in (0, 1).
    rng : numpy.random.Generator or int
        Random generator, or a seed for one.
    vectorized : bool
        Whether ``statistic`` takes a batch of replicates at once (much faster for many replicates).

    Returns
    -------
    point, low, high : float
        ``statistic(strata)`` and the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles of the
        replicates (linear interpolation, as ``numpy.percentile`` and rliable's percentile method).

    Raises
    ------
    ValueError
        If there are no strata, a stratum is empty, not 1-D or not finite, ``reps < 1`` or ``confidence`` lies
        outside (0, 1).
    """
    generator = _check_bootstrap_arguments(reps, confidence, rng)
    if len(strata) == 0:
        raise ValueError("strata is empty: need at least one stratum")
    arrays = []
    for k, stratum in enumerate(strata):
        array = np.asarray(stratum, dtype=float)
        if array.ndim != 1:
            raise ValueError(f"strata[{k}] must be 1-D, got shape {array.shape}")
        arrays.append(_samples(array, f"strata[{k}]"))
    if vectorized:
        point = float(np.asarray(statistic([a[np.newaxis, :] for a in arrays])).reshape(-1)[0])
    else:
        point = float(statistic(arrays))

    n_total = sum(a.size for a in arrays)
    chunk = max(1, _CHUNK_VALUES // n_total)
    replicates = np.empty(reps)
    for start in range(0, reps, chunk):
        m = min(chunk, reps - start)
        # all m replicates of a stratum in one draw
        resampled = [a[generator.integers(0, a.size, size=(m, a.size))] for a in arrays]
        if vectorized:
            replicates[start : start + m] = np.asarray(statistic(resampled), dtype=float).reshape(m)
        else:
            for r in range(m):
                replicates[start + r] = statistic([batch[r] for batch in resampled])
    alpha = 0.5 * (1.0 - confidence)
    low, high = np.quantile(replicates, [alpha, 1.0 - alpha])
    return point, float(low), float(high)


def task_interval(
    scores: np.ndarray,
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int,
) -> dict[str, float | int]:
    """IQM of one method on one task, with its stratified-bootstrap interval.

    Parameters
    ----------
    scores : array_like, shape (n_runs, n_episodes)
        Scores of each run on each evaluation episode.
    reps, confidence, rng
        As in :func:`stratified_bootstrap_ci`.

    Returns
    -------
    dict
        ``iqm`` over all samples; ``low``, ``high``: the interval, each run's episodes resampled within that run (a
        plain bootstrap for a single run); ``mean`` over all samples; ``n_runs``; ``n_episodes`` per run.

    Raises
    ------
    ValueError
        On a non-2-D, empty or non-finite ``scores``, or bad ``reps`` or ``confidence``.
    """
    matrix = _score_matrix(scores, "scores")
    point, low, high = stratified_bootstrap_ci(
        list(matrix), lambda s: _iqm_rows(np.concatenate(s, axis=1)), reps=reps, confidence=confidence, rng=rng, vectorized=True
    )
    return {
        "iqm": point,
        "low": low,
        "high": high,
        "mean": float(matrix.mean()),
        "n_runs": int(matrix.shape[0]),
        "n_episodes": int(matrix.shape[1]),
    }


def aggregate_interval(
    scores_by_task: Mapping[str, np.ndarray],
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int,
) -> dict[str, float | int]:
    """IQM of one method over a suite of tasks, with its stratified-bootstrap interval.

    Parameters
    ----------
    scores_by_task : mapping of str to array_like, each of shape (n_runs, n_episodes)
        Scores on each task; tasks may differ in n_runs and n_episodes.
    reps, confidence, rng
        As in :func:`stratified_bootstrap_ci`.

    Returns
    -------
    dict
        ``iqm`` over all samples of all tasks pooled; ``low``, ``high``: the interval, episodes resampled within each
        (task, run) pair (stratified over tasks as rliable does, the tasks held fixed); ``mean`` over the pooled
        samples; ``n_runs``: runs summed over the tasks (the number of strata); ``n_episodes``: episodes summed over
        all runs (the number of samples); ``n_tasks``.

    Raises
    ------
    ValueError
        If there are no tasks, a task's scores are not 2-D, empty or not finite, or on bad ``reps`` or ``confidence``.
    """
    if len(scores_by_task) == 0:
        raise ValueError("scores_by_task is empty: need at least one task")
    matrices = [_score_matrix(s, f"scores_by_task[{task!r}]") for task, s in scores_by_task.items()]
    strata = [run for matrix in matrices for run in matrix]
    point, low, high = stratified_bootstrap_ci(
        strata, lambda s: _iqm_rows(np.concatenate(s, axis=1)), reps=reps, confidence=confidence, rng=rng, vectorized=True
    )
    pooled = np.concatenate(strata)
    return {
        "iqm": point,
        "low": low,
        "high": high,
        "mean": float(pooled.mean()),
        "n_runs": len(strata),
        "n_episodes": int(pooled.size),
        "n_tasks": len(matrices),
    }


def _paired_tasks(x_by_task: Mapping[str, np.ndarray], y_by_task: Mapping[str, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Flat (x, y) samples of each task both methods have, in the order of ``x_by_task``."""
    tasks = [task for task in x_by_task if task in y_by_task]
    if not tasks:
        raise ValueError(f"x_by_task and y_by_task share no task (x: {sorted(x_by_task)}, y: {sorted(y_by_task)})")
    return [(_samples(x_by_task[t], f"x_by_task[{t!r}]"), _samples(y_by_task[t], f"y_by_task[{t!r}]")) for t in tasks]


def probability_of_improvement(x_by_task: Mapping[str, np.ndarray], y_by_task: Mapping[str, np.ndarray]) -> float:
    """Probability that method X scores lower (better) than method Y, averaged over tasks.

    rliable's ``metrics.probability_of_improvement`` with lower scores better: on each task, P(X < Y) with ties
    counted 1/2 over all pairs of an X sample and a Y sample (the Mann-Whitney U over ``n_x n_y``); then the mean
    over the tasks both mappings hold (tasks only one holds are left out).

    Parameters
    ----------
    x_by_task, y_by_task : mapping of str to array_like
        Scores of X and Y on each task, any shape (e.g. (n_runs, n_episodes)), pooled within a task.

    Returns
    -------
    float
        The probability, in [0, 1]; 0.5 when X and Y are alike.

    Raises
    ------
    ValueError
        If the mappings share no task or a shared task's scores are empty or not finite.
    """
    pairs = _paired_tasks(x_by_task, y_by_task)
    return float(np.mean([_improvement_rows(x[np.newaxis, :], y[np.newaxis, :])[0] for x, y in pairs]))


def probability_of_improvement_interval(
    x_by_task: Mapping[str, np.ndarray],
    y_by_task: Mapping[str, np.ndarray],
    *,
    reps: int = 2000,
    confidence: float = 0.95,
    rng: np.random.Generator | int,
) -> dict[str, float | int]:
    """:func:`probability_of_improvement` with its stratified-bootstrap interval.

    Each replicate resamples, on each shared task, the X samples and the Y samples independently (rliable's
    ``StratifiedIndependentBootstrap``).

    Parameters
    ----------
    x_by_task, y_by_task
        As in :func:`probability_of_improvement`.
    reps, confidence, rng
        As in :func:`stratified_bootstrap_ci`.

    Returns
    -------
    dict
        ``probability``, ``low``, ``high`` and ``n_tasks`` (the number of shared tasks).

    Raises
    ------
    ValueError
        As :func:`probability_of_improvement`, or on bad ``reps`` or ``confidence``.
    """
    pairs = _paired_tasks(x_by_task, y_by_task)
    strata = [s for pair in pairs for s in pair]  # x0, y0, x1, y1, ...

    def statistic(s: Sequence[np.ndarray]) -> np.ndarray:
        return np.mean([_improvement_rows(s[2 * k], s[2 * k + 1]) for k in range(len(pairs))], axis=0)

    point, low, high = stratified_bootstrap_ci(strata, statistic, reps=reps, confidence=confidence, rng=rng, vectorized=True)
    return {"probability": point, "low": low, "high": high, "n_tasks": len(pairs)}


def performance_profile(scores: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Share of samples scoring at or below each threshold (lower is better).

    For a sigma change in %, the share of episodes that cut sigma by at least ``-threshold`` percent. rliable's
    score distribution (share above a threshold) is one minus this.

    Parameters
    ----------
    scores : array_like
        Scores of any shape, pooled.
    thresholds : array_like
        Thresholds, any shape; NaN refused, infinities allowed.

    Returns
    -------
    numpy.ndarray
        Shares in [0, 1], of the shape of ``thresholds``.

    Raises
    ------
    ValueError
        If ``scores`` is empty or not finite, or ``thresholds`` holds NaN.
    """
    ordered = np.sort(_samples(scores, "scores"))
    levels = np.asarray(thresholds, dtype=float)
    if np.any(np.isnan(levels)):
        raise ValueError("thresholds holds NaN")
    return np.searchsorted(ordered, levels, side="right") / ordered.size
