"""EN 50317 / EN 50318 statistics of a contact-force record and the EN 50367 checks.

The one metrics module of the package: the CLI, the tests and the environments call it.

Evaluation rules (shared/reference/validation-data.md §1):
* the contact force is low-pass filtered at 20 Hz (EN 50317 measurement band) before any statistic;
  here a 4th-order Butterworth filter applied forwards and backwards (zero phase) over the whole
  record [A: EN 50318 prescribes the band, not the filter], then cut to the evaluation section;
* statistics over the evaluation section only: mean Fm, standard deviation sigma, statistical
  maximum/minimum Fm +/- 3 sigma, actual maximum/minimum of the filtered force;
* loss of contact: share of samples in the section with raw (unfiltered) force <= 0, in %;
* uplift: the largest contact-wire uplift at a support bounding or inside the section, over the time
  the pantograph runs from half a span before the section to half a span after it [A: long enough
  to hold each support's peak, which comes as the pantograph passes].
"""

from __future__ import annotations

import numpy as np
import scipy.signal

__all__ = [
    "MEASUREMENT_BAND_HZ",
    "lowpass",
    "contact_statistics",
    "section_mask",
    "MIN_STATISTICS_SAMPLES",
    "en50367_target_mean_force_n",
    "en50367_checks",
    "STATISTIC_KEYS",
    "FORCE_BANDS_HZ",
    "band_shares",
]

MEASUREMENT_BAND_HZ = 20.0
STATISTIC_KEYS = ("fm", "sigma", "stat_max", "stat_min", "max", "min", "uplift_support_mm", "loss_pct")
# Bands of the contact-force variance split: below and around the span-passing frequency, between,
# and the dropper-passing band, up to the EN 50317 measurement band.
FORCE_BANDS_HZ = ((0.0, 2.0), (2.0, 5.0), (5.0, 10.0), (10.0, 20.0))


def lowpass(signal: np.ndarray, dt_s: float, cutoff_hz: float = MEASUREMENT_BAND_HZ) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass of a uniformly sampled record (last axis)."""
    nyquist_hz = 0.5 / dt_s
    if not 0.0 < cutoff_hz < nyquist_hz:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie between 0 and the Nyquist frequency {nyquist_hz:.1f} Hz")
    sos = scipy.signal.butter(4, cutoff_hz / nyquist_hz, output="sos")
    return scipy.signal.sosfiltfilt(sos, signal, axis=-1)


MIN_STATISTICS_SAMPLES = 2  # samples a record needs inside the evaluation section for its statistics


def section_mask(position_m: np.ndarray, evaluation_range_m: tuple[float, float]) -> np.ndarray:
    """Which samples of a record lie inside the evaluation section: position (m) within (start, end) in m."""
    start, end = evaluation_range_m
    return (position_m >= start) & (position_m <= end)


def contact_statistics(
    dt_s: float,
    position_m: np.ndarray,
    contact_force_n: np.ndarray,
    support_uplift_m: np.ndarray,
    support_x_m: np.ndarray,
    evaluation_range_m: tuple[float, float],
) -> dict[str, float]:
    """EN 50318 statistics of one pantograph's record (forces in N, uplift in mm, loss in %).

    Args:
        dt_s: sample interval of the records in s.
        position_m: (n_t,) pantograph position along the track in m.
        contact_force_n: (n_t,) raw contact force in N.
        support_uplift_m: (n_supports, n_t) contact-wire uplift at each support in m.
        support_x_m: (n_supports,) support positions in m.
        evaluation_range_m: (start, end) of the evaluation section in m.
    """
    force = np.asarray(contact_force_n, dtype=float)
    if not np.all(np.isfinite(force)):
        raise ValueError("contact-force record holds NaN or infinite values")
    start, end = evaluation_range_m
    inside = section_mask(position_m, evaluation_range_m)
    if inside.sum() < MIN_STATISTICS_SAMPLES:
        raise ValueError(
            f"the record covers too little of the evaluation section [{start}, {end}] m "
            f"(positions {position_m.min() if len(position_m) else 'none'}..{position_m.max() if len(position_m) else 'none'} m)"
        )
    filtered = lowpass(force, dt_s)[inside]
    fm = float(filtered.mean())
    sigma = float(filtered.std())
    supports = (support_x_m >= start - 1e-6) & (support_x_m <= end + 1e-6)
    half_span = 0.5 * float(np.min(np.diff(support_x_m)))
    window = (position_m >= start - half_span) & (position_m <= end + half_span)
    uplift = support_uplift_m[supports][:, window]
    return {
        "fm": fm,
        "sigma": sigma,
        "stat_max": fm + 3.0 * sigma,
        "stat_min": fm - 3.0 * sigma,
        "max": float(filtered.max()),
        "min": float(filtered.min()),
        "uplift_support_mm": float(uplift.max() * 1e3),
        "loss_pct": float(100.0 * np.mean(force[inside] <= 0.0)),
    }


def en50367_target_mean_force_n(speed_kmh: float) -> float:
    """EN 50367 / TSI target mean contact force for AC lines, in N (v in km/h) [T]."""
    if speed_kmh <= 200.0:
        return 0.00047 * speed_kmh**2 + 90.0
    return 0.00097 * speed_kmh**2 + 70.0


def en50367_checks(statistics: dict[str, float]) -> dict[str, bool]:
    """EN 50367 acceptance checks on the statistics from :func:`contact_statistics` (AC lines)."""
    return {
        "sigma <= 0.3 Fm": statistics["sigma"] <= 0.3 * statistics["fm"],
        "Fm - 3 sigma > 0": statistics["stat_min"] > 0.0,
        "max <= 350 N": statistics["max"] <= 350.0,
        "uplift <= 120 mm": statistics["uplift_support_mm"] <= 120.0,
    }


def band_shares(
    dt_s: float,
    position_m: np.ndarray,
    contact_force_n: np.ndarray,
    evaluation_range_m: tuple[float, float],
    bands_hz: tuple[tuple[float, float], ...] = FORCE_BANDS_HZ,
) -> list[float]:
    """Share of the variance of the 20 Hz filtered contact force over the evaluation section in each
    band (periodogram of the mean-free record; by Parseval the shares of all bands to Nyquist add
    to 1, so these add to 1 less the little the filter leaves above 20 Hz)."""
    filtered = lowpass(np.asarray(contact_force_n, dtype=float), dt_s)
    inside = section_mask(position_m, evaluation_range_m)
    if inside.sum() < 16:
        count = int(inside.sum())
        raise ValueError(f"the record has {count} samples in the evaluation section {evaluation_range_m} m; too few for a spectrum")
    deviation = filtered[inside] - filtered[inside].mean()
    power = np.abs(np.fft.rfft(deviation)) ** 2
    frequency = np.fft.rfftfreq(len(deviation), dt_s)
    total = power[1:].sum()
    if total <= 0.0:
        return [0.0 for _ in bands_hz]
    return [float(power[(frequency >= low) & (frequency < high) & (frequency > 0)].sum() / total) for low, high in bands_hz]
