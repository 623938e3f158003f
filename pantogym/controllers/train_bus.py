"""Classical control of a trailing pantograph from the leading one's measurements (the train bus).

The trailing pantograph reaches a point of the wire ``spacing_m`` / speed after the leading one
(2.25 s at 200 m and 320 km/h), on the same static line: the stiffness along the span, the
contact wire's irregularity, the dropper errors. The contact force the leader measured at a point
is therefore a preview of what the trailer will meet there, and the env's train bus
(``train_bus=True``, see :class:`pantogym.envs.PantographEnv`) observes it at
``train_bus_preview_m`` ahead of the trailer's contact point.

:class:`LeaderPreviewController` acts on it with one gain: the actuator lags the command (first
order, 20 ms by default), so acting on the force the leader saw a little ahead of the contact
point offsets the lag. :func:`tune_leader_preview` picks the gain and the lead on training seeds.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from .base import Controller, PassiveController, PlantInfo, TrainBus

__all__ = ["LeaderPreviewController", "LeaderFIRController", "tune_leader_preview", "fit_leader_fir", "TUNING_GAINS"]

# The gain grid of the tuning, N of command per N of the leader's force deviation [A: a gain of 1
# cancels the deviation statically if the command reached the contact force one to one; the design
# model's static command-to-force gain is close to 1, so the useful gains lie around it].
TUNING_GAINS = (0.25, 0.5, 1.0, 1.5)


class LeaderPreviewController(Controller):
    """Actuator command (N) = ``-gain`` times the leading pantograph's measured contact-force deviation
    from F_ref where it passed the point ``lead_m`` ahead of this pantograph's contact point (linear
    between the train bus's preview distances), plus ``feedback``'s command if given (a controller
    built for the same env, e.g. a PID or an LQG of the trailing pantograph).

    Args:
        plant: of an env with ``train_bus=True``.
        gain: N of command per N of force deviation (>= 0).
        lead_m: distance ahead (m) within the env's ``train_bus_preview_m``.
        feedback: optional controller added to the preview command.

    A controlled pantograph with no pantograph ahead (the leader with ``controlled="all"``) gets the
    feedback's command alone.
    """

    name = "leader-preview"
    env_kwargs: dict[str, Any] = {"train_bus": True}

    def __init__(self, plant: PlantInfo, gain: float, lead_m: float, feedback: Controller | None = None) -> None:
        super().__init__(plant)
        if not plant.train_bus_ahead or not any(a >= 0 for a in plant.train_bus_ahead):
            raise ValueError("LeaderPreviewController needs the train bus: make the env with train_bus=True and at least two pantographs")
        distances = plant.train_bus_preview_m
        if not distances or not min(distances) <= lead_m <= max(distances):
            raise ValueError(f"lead_m = {lead_m!r} m must lie within the env's train_bus_preview_m {distances} m")
        if not np.isfinite(gain) or gain < 0:
            raise ValueError(f"gain must be a finite number >= 0, got {gain!r}")
        self.gain, self.lead_m, self.feedback = float(gain), float(lead_m), feedback

    def reset(self) -> None:
        if self.feedback is not None:
            self.feedback.reset()

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        bus = TrainBus.decode(obs, self.plant)
        deviation = bus.preview_force_at(self.lead_m) - self.plant.force_reference_n
        command = np.where(bus.has_leader, -self.gain * np.nan_to_num(deviation), 0.0)
        if self.feedback is not None:
            command = command + self.feedback.force_command_n(obs)
        return command


def _trailing_sigma(results: Sequence[Any], plant: PlantInfo) -> float:
    """Mean sigma (N) over the runs of the controlled pantographs that have one ahead."""
    trailing = [c for c, a in zip(plant.controlled, plant.train_bus_ahead) if a >= 0]
    return float(np.mean([np.mean([r.statistics[p]["sigma"] for p in trailing]) for r in results]))


def tune_leader_preview(
    make_env: Callable[[], gym.Env],
    seeds: Sequence[int],
    feedback: Controller | Callable[[PlantInfo], Controller] | None = None,
    *,
    gains: Sequence[float] = TUNING_GAINS,
    leads_m: Sequence[float] | None = None,
) -> tuple[tuple[float, float] | None, dict[str, Any]]:
    """(gain, lead_m) of :class:`LeaderPreviewController` by a grid search on training ``seeds``.

    ``make_env()`` builds the env (with ``train_bus=True``); ``feedback`` (a controller or a factory
    of the plant) is added to every candidate; ``leads_m`` default: the env's preview distances.
    Score: the mean sigma of the trailing pantographs (those with one ahead) over the seeds,
    infinite where :func:`pantogym.comparison._score` rejects the runs (an episode ended early, the
    mean loss of contact of any pantograph rose, the mean maximum of a controlled one did not fall
    by its margin or that of another one rose, against passive on the same seeds).

    Returns the best (gain, lead_m), or None if none beats passive's trailing sigma, and the record:
    seeds, passive's trailing and leading sigma, the feedback alone's score, and every candidate's.
    """
    from ..comparison import _score, run_episode  # the comparison needs python-control; the controller does not

    env = make_env()
    plant = PlantInfo.of(env)
    if not plant.train_bus_ahead or not any(a >= 0 for a in plant.train_bus_ahead):
        env.close()
        raise ValueError("tune_leader_preview needs an env with train_bus=True and a controlled pantograph behind another")
    leads = tuple(plant.train_bus_preview_m if leads_m is None else leads_m)
    base = feedback(plant) if feedback is not None and not isinstance(feedback, Controller) else feedback

    def score(controller: Controller) -> tuple[float, list[Any]]:
        runs = [run_episode(env, controller, int(s)) for s in seeds]
        accepted = np.isfinite(_score(runs, passives, plant.controlled))
        return (_trailing_sigma(runs, plant) if accepted else float("inf")), runs

    passives = [run_episode(env, PassiveController(plant), int(s)) for s in seeds]
    passive_sigma = _trailing_sigma(passives, plant)
    record: dict[str, Any] = {
        "seeds": [int(s) for s in seeds],
        "passive_trailing_sigma": passive_sigma,
        "passive_sigma_per_pantograph": [float(np.mean([r.statistics[p]["sigma"] for r in passives])) for p in range(plant.n_pantographs)],
    }
    reference = passive_sigma
    if base is not None:
        record["feedback_sigma"] = reference = score(base)[0]
    scores: dict[tuple[float, float], float] = {}
    for gain, lead in itertools.product(gains, leads):
        scores[(float(gain), float(lead))] = score(LeaderPreviewController(plant, gain, lead, base))[0]
    env.close()
    record["searched"] = [{"gain": g, "lead_m": d, "trailing_sigma": v} for (g, d), v in scores.items()]
    best = min(scores, key=scores.get)
    record["best_trailing_sigma"] = scores[best]
    # with a feedback the preview must improve on the feedback alone, else on passive
    return (best if scores[best] < min(reference, passive_sigma) else None), record


class LeaderFIRController(Controller):
    """Actuator command (N) = ``-sum_j taps[j] (F_lead(x + d_j) - F_ref)`` plus ``feedback``'s
    command: an FIR filter on the leading pantograph's measured contact force F_lead along the
    track, at ``d_j = D - j dx`` ahead of the contact point x (m), where D is the env's farthest
    train-bus preview distance and dx the distance run in a control period (speed times period).

    The controller keeps the farthest preview entry of its last ``len(taps)`` steps: the entry read
    ``j`` steps ago is the leader's force at ``D - j dx`` ahead of the contact point now, so taps may
    reach behind the contact point too (the leader's record there). Before a step has been seen the
    deviation counts as 0. ``taps`` in N of command per N of force deviation (:func:`fit_leader_fir`
    fits them).
    """

    name = "leader-fir"
    env_kwargs: dict[str, Any] = {"train_bus": True}

    def __init__(self, plant: PlantInfo, taps: np.ndarray | Sequence[float], feedback: Controller | None = None) -> None:
        super().__init__(plant)
        if not plant.train_bus_ahead or not any(a >= 0 for a in plant.train_bus_ahead) or not plant.train_bus_preview_m:
            raise ValueError("LeaderFIRController needs the train bus with a preview distance: make the env with train_bus=True")
        self.taps = np.asarray(taps, dtype=float).ravel()
        if not len(self.taps) or not np.all(np.isfinite(self.taps)):
            raise ValueError("taps must be a non-empty sequence of finite gains (N/N)")
        self.feedback = feedback
        self._farthest = int(np.argmax(plant.train_bus_preview_m))
        self._history = np.zeros((plant.n_controlled, len(self.taps)))  # newest first

    @property
    def tap_distances_m(self) -> np.ndarray:
        """d_j (m ahead of the contact point) of each tap."""
        step_m = self.plant.speed_kmh / 3.6 * self.plant.control_period_s
        return max(self.plant.train_bus_preview_m) - step_m * np.arange(len(self.taps))

    def reset(self) -> None:
        self._history[:] = 0.0
        if self.feedback is not None:
            self.feedback.reset()

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        bus = TrainBus.decode(obs, self.plant)
        newest = np.nan_to_num(bus.preview_force_n[:, self._farthest] - self.plant.force_reference_n)
        self._history[:, 1:] = self._history[:, :-1]
        self._history[:, 0] = newest
        command = np.where(bus.has_leader, -(self._history @ self.taps), 0.0)
        if self.feedback is not None:
            command = command + self.feedback.force_command_n(obs)
        return command


class _RecordingFIR(LeaderFIRController):
    """The FIR with its newest deviation (N) logged at every step (what the fit's command penalty needs)."""

    def reset(self) -> None:
        super().reset()
        self.log: list[float] = []

    def force_command_n(self, obs: np.ndarray) -> np.ndarray:
        command = super().force_command_n(obs)
        self.log.append(float(self._history[0, 0]))
        return command


def _section_force(result: Any, pantograph: int) -> np.ndarray:
    """The pantograph's contact force (N) as its sigma sees it: 20 Hz low-passed, inside the evaluation section."""
    from ..metrics import lowpass, section_mask

    trace = result.trace
    inside = section_mask(trace["position_m"][pantograph], trace["evaluation_range_m"])
    return lowpass(trace["contact_force_n"][pantograph], trace["dt_s"])[inside]


# Weights of the command's mean square against the force's in the FIR fit (N^2 of force per N^2 of
# command) [A: from an almost free fit, which asks for commands far beyond the actuator's force and
# rate limits where the command barely reaches the force, to one that keeps the command small].
FIR_EFFORT_WEIGHTS = (0.003, 0.01, 0.03, 0.1, 0.3, 1.0)


def fit_leader_fir(
    make_env: Callable[[], gym.Env],
    seeds: Sequence[int],
    n_taps: int,
    feedback: Controller | Callable[[PlantInfo], Controller] | None = None,
    *,
    probe_gain: float = 0.1,
    effort_weights: Sequence[float] = FIR_EFFORT_WEIGHTS,
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Taps of :class:`LeaderFIRController` by least squares on training ``seeds``.

    For every seed one run with ``feedback`` alone (passive if None) and one per tap with that tap
    alone at ``probe_gain`` give the trailing pantograph's section force (as its sigma sees it) and
    each tap's effect on it, by difference [A: the plant answers the small probe commands linearly,
    so that the effects add; the actuator's force and rate limits are where this breaks, hence the
    command penalty]. For each weight w of ``effort_weights`` the taps minimise, over the seeds,
    the force's mean square deviation from each run's mean plus w times the FIR command's mean
    square over the pass. Each fit is then scored as :func:`tune_leader_preview` scores; the best
    accepted one is returned (None if none beats the feedback alone, or passive), with the record.
    """
    from ..comparison import _score, run_episode

    env = make_env()
    plant = PlantInfo.of(env)
    trailing = [c for c, a in zip(plant.controlled, plant.train_bus_ahead) if a >= 0] if plant.train_bus_ahead else []
    if len(trailing) != 1 or plant.n_controlled != 1:
        env.close()
        raise ValueError("fit_leader_fir fits one controlled pantograph behind another: controlled='trailing' with train_bus=True")
    p = trailing[0]
    base = feedback(plant) if feedback is not None and not isinstance(feedback, Controller) else feedback
    passives = [run_episode(env, PassiveController(plant), int(s)) for s in seeds]
    recorder = _RecordingFIR(plant, np.zeros(n_taps), base)
    bases, deviations = [], []
    for seed in seeds:
        bases.append(run_episode(env, recorder, int(seed), keep_trace=True))
        deviations.append(np.array(recorder.log))
    f0 = [_section_force(r, p) for r in bases]
    columns = []
    for j in range(n_taps):
        taps = np.zeros(n_taps)
        taps[j] = probe_gain
        probe = LeaderFIRController(plant, taps, base)
        runs = [run_episode(env, probe, int(s), keep_trace=True) for s in seeds]
        columns.append([(_section_force(r, p) - f) / probe_gain for r, f in zip(runs, f0)])
    # centred per seed: sigma is the deviation from each run's own mean
    a = np.vstack([np.column_stack([c[i] - c[i].mean() for c in columns]) for i in range(len(seeds))])
    y = np.concatenate([f - f.mean() for f in f0])
    # the FIR's command is -S h: S[k, j] the deviation j steps before step k
    s_matrix = np.vstack([np.column_stack([np.concatenate([np.zeros(j), d[: len(d) - j]]) for j in range(n_taps)]) for d in deviations])
    force_normal, force_right = a.T @ a / len(y), -a.T @ y / len(y)
    command_normal = s_matrix.T @ s_matrix / len(s_matrix)
    base_sigma = _trailing_sigma(bases, plant)
    passive_sigma = _trailing_sigma(passives, plant)
    fits, scored = {}, {}
    for weight in effort_weights:
        taps = np.linalg.solve(force_normal + weight * command_normal, force_right)
        runs = [run_episode(env, LeaderFIRController(plant, taps, base), int(s)) for s in seeds]
        accepted = np.isfinite(_score(runs, passives, plant.controlled))
        fits[float(weight)] = taps
        scored[float(weight)] = _trailing_sigma(runs, plant) if accepted else float("inf")
    env.close()
    best = min(scored, key=scored.get)
    predicted = {w: float(np.std(y + a @ t) / np.std(y)) for w, t in fits.items()}
    record = {
        "seeds": [int(s) for s in seeds], "n_taps": n_taps, "probe_gain": probe_gain,
        "passive_trailing_sigma": passive_sigma, "feedback_trailing_sigma": base_sigma if base is not None else None,
        "predicted_sigma_ratio": predicted, "rms_command_n": {w: float(np.sqrt(t @ command_normal @ t)) for w, t in fits.items()},
        "trailing_sigma": scored, "best_effort_weight": best, "taps": {w: t.tolist() for w, t in fits.items()},
    }  # fmt: skip
    if scored[best] >= min(base_sigma, passive_sigma):
        return None, record
    return fits[best], record
