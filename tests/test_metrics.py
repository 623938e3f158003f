"""EN 50317/50318 statistics and EN 50367 checks on synthetic records."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pantogym.metrics import STATISTIC_KEYS, contact_statistics, en50367_checks, en50367_target_mean_force_n, lowpass

DT_S = 5.0e-4
SPEED_M_PER_S = 60.0  # the 120 m evaluation section takes 2 s: exactly 10 periods of 5 Hz
EVALUATION_M = (240.0, 360.0)
SUPPORT_X_M = np.arange(0.0, 601.0, 60.0)  # 11 supports, 10 spans of 60 m


def _record() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time, position 0..600 m at 60 m/s and the force 100 N + 10 N sin(2 pi 5 Hz t)."""
    n = int(round(600.0 / SPEED_M_PER_S / DT_S)) + 1
    time = np.arange(n) * DT_S
    position = np.linspace(0.0, 600.0, n)
    force = 100.0 + 10.0 * np.sin(2.0 * np.pi * 5.0 * time)
    return time, position, force


def _no_uplift(n: int) -> np.ndarray:
    return np.zeros((len(SUPPORT_X_M), n))


def _inside(position: np.ndarray) -> np.ndarray:
    return (position >= EVALUATION_M[0]) & (position <= EVALUATION_M[1])


def _amplitude(signal: np.ndarray) -> float:
    """Half the peak-to-peak of the central half of a record (away from the filter's ends)."""
    n = len(signal)
    middle = signal[n // 4 : 3 * n // 4]
    return 0.5 * float(middle.max() - middle.min())


# ----------------------------------------------------------------------------------------------
# lowpass
# ----------------------------------------------------------------------------------------------


def test_lowpass_keeps_2_hz() -> None:
    time = np.arange(8000) * DT_S
    signal = np.sin(2.0 * np.pi * 2.0 * time)
    filtered = lowpass(signal, DT_S)
    assert filtered.shape == signal.shape
    assert _amplitude(filtered) == pytest.approx(1.0, rel=0.01)
    # Zero phase: the filtered sine lies on the original one.
    n = len(signal)
    assert np.max(np.abs(filtered - signal)[n // 4 : 3 * n // 4]) < 0.01


def test_lowpass_removes_60_hz() -> None:
    time = np.arange(8000) * DT_S
    filtered = lowpass(np.sin(2.0 * np.pi * 60.0 * time), DT_S)
    assert _amplitude(filtered) < 0.02


def test_lowpass_separates_a_mix() -> None:
    time = np.arange(8000) * DT_S
    slow = 3.0 * np.sin(2.0 * np.pi * 2.0 * time)
    filtered = lowpass(slow + np.sin(2.0 * np.pi * 60.0 * time), DT_S)
    n = len(time)
    assert np.max(np.abs(filtered - slow)[n // 4 : 3 * n // 4]) < 0.05


def test_lowpass_rejects_a_cutoff_above_nyquist() -> None:
    with pytest.raises(ValueError, match="Nyquist"):
        lowpass(np.zeros(100), 0.05)  # Nyquist 10 Hz < 20 Hz


# ----------------------------------------------------------------------------------------------
# contact_statistics
# ----------------------------------------------------------------------------------------------


def test_statistics_of_a_sine_on_a_constant() -> None:
    _, position, force = _record()
    stats = contact_statistics(DT_S, position, force, _no_uplift(len(position)), SUPPORT_X_M, EVALUATION_M)
    assert set(stats) == set(STATISTIC_KEYS)
    assert stats["fm"] == pytest.approx(100.0, abs=1e-2)
    assert stats["sigma"] == pytest.approx(10.0 / math.sqrt(2.0), rel=0.01)
    assert stats["stat_max"] == pytest.approx(stats["fm"] + 3.0 * stats["sigma"], abs=1e-9)
    assert stats["stat_min"] == pytest.approx(stats["fm"] - 3.0 * stats["sigma"], abs=1e-9)
    assert stats["stat_max"] == pytest.approx(100.0 + 30.0 / math.sqrt(2.0), rel=0.01)
    assert stats["max"] == pytest.approx(110.0, abs=0.5)
    assert stats["min"] == pytest.approx(90.0, abs=0.5)
    assert stats["loss_pct"] == 0.0
    assert stats["uplift_support_mm"] == 0.0


def test_statistics_read_the_evaluation_section_only() -> None:
    """A different force outside the section must not change the statistics."""
    _, position, force = _record()
    # Far from the section (20 m margin, so the zero-phase filter's reach does not matter) the
    # force is replaced by a large, mostly negative one.
    far = (position < EVALUATION_M[0] - 20.0) | (position > EVALUATION_M[1] + 20.0)
    disturbed = force.copy()
    disturbed[far] = 500.0 * np.cos(position[far]) - 100.0
    uplift = _no_uplift(len(position))
    clean = contact_statistics(DT_S, position, force, uplift, SUPPORT_X_M, EVALUATION_M)
    stats = contact_statistics(DT_S, position, disturbed, uplift, SUPPORT_X_M, EVALUATION_M)
    for key in ("fm", "sigma", "max", "min", "loss_pct"):
        assert stats[key] == pytest.approx(clean[key], abs=0.05), key


def test_loss_of_contact_share() -> None:
    _, position, force = _record()
    inside_index = np.flatnonzero(_inside(position))
    n_inside = len(inside_index)
    assert n_inside == 4001  # 240..360 m every 0.03 m, both ends included
    force = force.copy()
    # 400 samples inside the section lose contact (negative or exactly zero force) ...
    lost = inside_index[100:500]
    force[lost[:300]] = -20.0
    force[lost[300:]] = 0.0
    # ... and samples outside it do too, which must not count.
    force[(position > 50.0) & (position < 150.0)] = -50.0
    stats = contact_statistics(DT_S, position, force, _no_uplift(len(position)), SUPPORT_X_M, EVALUATION_M)
    assert stats["loss_pct"] == pytest.approx(100.0 * 400 / 4001, rel=1e-12)
    assert stats["loss_pct"] == pytest.approx(9.9975, abs=1e-3)


def test_loss_of_contact_uses_the_raw_force() -> None:
    """One raw sample at -50 N is a loss, although the 20 Hz force stays well above zero."""
    _, position, force = _record()
    force = force.copy()
    force[np.flatnonzero(_inside(position))[2000]] = -50.0
    stats = contact_statistics(DT_S, position, force, _no_uplift(len(position)), SUPPORT_X_M, EVALUATION_M)
    assert stats["min"] > 50.0
    assert stats["loss_pct"] == pytest.approx(100.0 / 4001, rel=1e-12)


def _bump_uplift(position: np.ndarray, peaks_m: np.ndarray) -> np.ndarray:
    """Each support rises to its peak as the pantograph passes it (a 5 m wide bump)."""
    return peaks_m[:, None] * np.exp(-(((position[None, :] - SUPPORT_X_M[:, None]) / 5.0) ** 2))


@pytest.mark.parametrize("highest", [4, 5, 6])  # supports at 240 m (bounding), 300 m (inside), 360 m (bounding)
def test_uplift_reads_only_supports_of_the_section(highest: int) -> None:
    _, position, force = _record()
    peaks = np.zeros(len(SUPPORT_X_M))
    peaks[[4, 5, 6]] = 0.040
    peaks[highest] = 0.065
    uplift = _bump_uplift(position, peaks)
    # Every support outside the section is lifted 200 mm all the time: to be ignored.
    outside = (SUPPORT_X_M < EVALUATION_M[0]) | (SUPPORT_X_M > EVALUATION_M[1])
    assert outside.sum() == 8
    uplift[outside] = 0.200
    stats = contact_statistics(DT_S, position, force, uplift, SUPPORT_X_M, EVALUATION_M)
    assert stats["uplift_support_mm"] == pytest.approx(65.0, rel=1e-6)


def test_uplift_outside_the_time_window_is_ignored() -> None:
    """A support of the section lifted while the pantograph is far away (before the half span ahead) is ignored."""
    _, position, force = _record()
    peaks = np.zeros(len(SUPPORT_X_M))
    peaks[5] = 0.050
    uplift = _bump_uplift(position, peaks)
    uplift[5, position < 100.0] = 0.300  # long before the pantograph reaches the section
    stats = contact_statistics(DT_S, position, force, uplift, SUPPORT_X_M, EVALUATION_M)
    assert stats["uplift_support_mm"] == pytest.approx(50.0, rel=1e-6)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_force_is_refused(bad: float) -> None:
    _, position, force = _record()
    force = force.copy()
    force[12345] = bad
    with pytest.raises(ValueError, match="NaN"):
        contact_statistics(DT_S, position, force, _no_uplift(len(position)), SUPPORT_X_M, EVALUATION_M)


def test_record_missing_the_section_is_refused() -> None:
    _, position, force = _record()
    short = position < 200.0
    with pytest.raises(ValueError, match="evaluation section"):
        contact_statistics(DT_S, position[short], force[short], _no_uplift(int(short.sum())), SUPPORT_X_M, EVALUATION_M)


# ----------------------------------------------------------------------------------------------
# EN 50367
# ----------------------------------------------------------------------------------------------


def test_en50367_target_mean_force() -> None:
    assert en50367_target_mean_force_n(320.0) == pytest.approx(169.3, abs=0.1)
    assert en50367_target_mean_force_n(275.0) == pytest.approx(143.4, abs=0.1)
    assert en50367_target_mean_force_n(320.0) == pytest.approx(0.00097 * 320.0**2 + 70.0, rel=1e-12)
    assert en50367_target_mean_force_n(160.0) == pytest.approx(0.00047 * 160.0**2 + 90.0, rel=1e-12)


def _stats(fm: float, sigma: float, *, max_n: float | None = None, uplift_mm: float = 50.0) -> dict[str, float]:
    return {
        "fm": fm,
        "sigma": sigma,
        "stat_max": fm + 3.0 * sigma,
        "stat_min": fm - 3.0 * sigma,
        "max": fm + 3.0 * sigma if max_n is None else max_n,
        "min": fm - 3.0 * sigma,
        "uplift_support_mm": uplift_mm,
        "loss_pct": 0.0,
    }


def test_en50367_checks_flag_a_large_sigma() -> None:
    good = en50367_checks(_stats(150.0, 0.29 * 150.0))
    assert good["sigma <= 0.3 Fm"] is True
    assert all(good.values())
    bad = en50367_checks(_stats(150.0, 0.31 * 150.0))
    assert bad["sigma <= 0.3 Fm"] is False
    assert bad["Fm - 3 sigma > 0"] is True  # 150 - 3 * 46.5 = 10.5 N
    assert en50367_checks(_stats(150.0, 0.34 * 150.0))["Fm - 3 sigma > 0"] is False


def test_en50367_checks_flag_max_force_and_uplift() -> None:
    assert en50367_checks(_stats(150.0, 30.0, max_n=351.0))["max <= 350 N"] is False
    assert en50367_checks(_stats(150.0, 30.0, max_n=349.0))["max <= 350 N"] is True
    assert en50367_checks(_stats(150.0, 30.0, uplift_mm=121.0))["uplift <= 120 mm"] is False
    assert en50367_checks(_stats(150.0, 30.0, uplift_mm=119.0))["uplift <= 120 mm"] is True
