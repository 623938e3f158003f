"""EN 50318:2002 conformity: the reference model at 250 and 300 km/h against its accepted ranges.

Ranges from shared/reference/validation-data.md §1 ([S], seed 004, which reproduces the standard's
table). One parameter set for both speeds: the configs ``en50318-2002`` (catenary and pantograph),
whose [A] choices are documented next to each value.
"""

from __future__ import annotations

from dataclasses import dataclass

from .metrics import STATISTIC_KEYS
from .simulator import simulate

__all__ = ["ACCEPTED_RANGES", "VALIDATION_SPEEDS_KMH", "QuantityCheck", "validate_en50318"]

VALIDATION_SPEEDS_KMH = (250, 300)

# (low, high) per quantity and speed; forces in N, uplift in mm, loss of contact in %.
ACCEPTED_RANGES: dict[int, dict[str, tuple[float, float]]] = {
    250: {
        "fm": (110.0, 120.0),
        "sigma": (26.0, 31.0),
        "stat_max": (190.0, 210.0),
        "stat_min": (20.0, 40.0),
        "max": (175.0, 210.0),
        "min": (50.0, 75.0),
        "uplift_support_mm": (48.0, 55.0),
        "loss_pct": (0.0, 0.0),
    },
    300: {
        "fm": (110.0, 120.0),
        "sigma": (32.0, 40.0),
        "stat_max": (210.0, 230.0),
        "stat_min": (-5.0, 20.0),
        "max": (190.0, 225.0),
        "min": (30.0, 55.0),
        "uplift_support_mm": (55.0, 65.0),
        "loss_pct": (0.0, 0.0),
    },
}


@dataclass(frozen=True)
class QuantityCheck:
    speed_kmh: int
    quantity: str
    value: float
    low: float
    high: float

    @property
    def passed(self) -> bool:
        return self.low <= self.value <= self.high


def validate_en50318(*, model: str = "modal", progress: bool | None = None) -> tuple[dict[str, dict[str, float]], list[QuantityCheck]]:
    """Run the EN 50318:2002 reference model at both speeds with ``model`` at its default settings.

    Returns the statistics per speed (keys as strings, as in ``pantogym validate --json``) and one
    check per quantity and speed.
    """
    results: dict[str, dict[str, float]] = {}
    checks: list[QuantityCheck] = []
    for speed in VALIDATION_SPEEDS_KMH:
        stats = simulate("en50318-2002", "en50318-2002", speed, model=model, progress=progress).statistics()[0]
        results[str(speed)] = stats
        for key in STATISTIC_KEYS:
            low, high = ACCEPTED_RANGES[speed][key]
            checks.append(QuantityCheck(speed, key, stats[key], low, high))
    return results, checks
