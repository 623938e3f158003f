"""Reproducible numerical studies: convergence in element length and time step, and speed.

``pantogym convergence`` and ``pantogym bench`` print what these functions return.
"""

from __future__ import annotations

import dataclasses
import statistics as pystats
import time
from dataclasses import dataclass

from .config import Mesh, load_catenary
from .metrics import STATISTIC_KEYS
from .simulator import DEFAULT_DT_S, Simulator, simulate

__all__ = ["CONVERGENCE_CASES", "convergence_study", "BenchRow", "bench_exact"]

# (catenary, pantograph, speed in km/h): the validation cases and the modern benchmark.
CONVERGENCE_CASES = (
    ("en50318-2002", "en50318-2002", 250.0),
    ("en50318-2002", "en50318-2002", 300.0),
    ("benchmark-2015", "benchmark-2015", 275.0),
    ("benchmark-2015", "benchmark-2015", 320.0),
)


def convergence_study(cases=CONVERGENCE_CASES, *, dt_s: float = DEFAULT_DT_S, progress: bool | None = None) -> list[dict]:
    """Statistics at the defaults, with half the element length, and with half the time step.

    Returns one row per case and variant with the statistics and, for the refined variants, the
    change of sigma (in %) and of the support uplift (in mm) from the defaults.
    """
    rows = []
    for catenary, pantograph, speed in cases:
        config = load_catenary(catenary)
        fine_mesh = dataclasses.replace(config, mesh=Mesh(element_length_m=config.mesh.element_length_m / 2))
        variants = (
            ("default", config, dt_s),
            ("elements / 2", fine_mesh, dt_s),
            ("dt / 2", config, dt_s / 2),
        )
        base = None
        for label, cat, dt in variants:
            stats = simulate(cat, pantograph, speed, dt_s=dt, progress=progress).statistics()[0]
            row = {
                "catenary": catenary,
                "pantograph": pantograph,
                "speed_kmh": speed,
                "variant": label,
                "element_length_m": cat.mesh.element_length_m,
                "dt_s": dt,
                **{k: stats[k] for k in STATISTIC_KEYS},
            }
            if base is None:
                base = stats
            else:
                row["sigma_change_pct"] = 100.0 * (stats["sigma"] - base["sigma"]) / base["sigma"]
                row["uplift_change_mm"] = stats["uplift_support_mm"] - base["uplift_support_mm"]
            rows.append(row)
    return rows


@dataclass(frozen=True)
class BenchRow:
    """Measured speed of one model on one case (wall times in s, over ``repeats`` runs)."""

    model: str
    catenary: str
    speed_kmh: float
    dt_s: float
    n_dofs: int
    physics_steps: int
    simulated_s: float
    first_call_s: float
    wall_s: list[float]

    @property
    def realtime_factors(self) -> list[float]:
        return [self.simulated_s / w for w in self.wall_s]

    @property
    def steps_per_s(self) -> list[float]:
        return [self.physics_steps / w for w in self.wall_s]

    def summary(self) -> dict:
        def mmm(values: list[float]) -> dict[str, float]:
            return {"min": min(values), "median": pystats.median(values), "max": max(values)}

        return {
            "model": self.model,
            "catenary": self.catenary,
            "speed_kmh": self.speed_kmh,
            "dt_s": self.dt_s,
            "n_dofs": self.n_dofs,
            "physics_steps": self.physics_steps,
            "simulated_s": self.simulated_s,
            "first_call_s": self.first_call_s,
            "wall_s": mmm(self.wall_s),
            "realtime_factor": mmm(self.realtime_factors),
            "steps_per_s": mmm(self.steps_per_s),
        }


def bench_exact(
    catenary: str = "en50318-2002",
    pantograph: str = "en50318-2002",
    speed_kmh: float = 300.0,
    *,
    dt_s: float = DEFAULT_DT_S,
    repeats: int = 5,
) -> BenchRow:
    """Time full passes of the exact model; the first call (numba load or compile) is timed apart.

    Each timed pass builds a fresh :class:`Simulator` (the catenary comes from the disk cache) and
    runs it with no history recorded, so the figure is the cost a training loop would see.
    """
    t0 = time.perf_counter()
    warm = Simulator(catenary, pantograph, speed_kmh, dt_s=dt_s, record=False)
    warm.step(0.0, 1)
    first_call = time.perf_counter() - t0
    walls = []
    steps = warm.n_steps_total
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim = Simulator(catenary, pantograph, speed_kmh, dt_s=dt_s, record=False)
        sim.step(0.0, sim.n_steps_total)
        walls.append(time.perf_counter() - t0)
    return BenchRow(
        model="exact",
        catenary=catenary,
        speed_kmh=speed_kmh,
        dt_s=dt_s,
        n_dofs=warm.catenary.n_dofs,
        physics_steps=steps,
        simulated_s=steps * dt_s,
        first_call_s=first_call,
        wall_s=walls,
    )
