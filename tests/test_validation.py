"""EN 50318:2002 conformity and the convergence of the exact model in element length and time step."""

from __future__ import annotations

import dataclasses

import pytest

from pantogym.config import Mesh, load_catenary
from pantogym.metrics import STATISTIC_KEYS
from pantogym.simulator import DEFAULT_DT_S, simulate
from pantogym.validation import ACCEPTED_RANGES, validate_en50318


@pytest.fixture(scope="module", params=["exact", "modal"])
def validation(request):
    return validate_en50318(model=request.param, progress=False)


def test_all_sixteen_en50318_quantities_inside_the_accepted_ranges(validation):
    results, checks = validation
    assert set(results) == {"250", "300"}
    assert len(checks) == 16
    failed = [f"{c.speed_kmh} km/h {c.quantity} = {c.value:.2f} not in [{c.low}, {c.high}]" for c in checks if not c.passed]
    assert not failed, failed


def test_validation_output_has_the_documented_keys(validation):
    results, _ = validation
    for speed, stats in results.items():
        assert tuple(stats) == STATISTIC_KEYS
        assert set(ACCEPTED_RANGES[int(speed)]) == set(STATISTIC_KEYS)


@pytest.mark.parametrize("speed_kmh", [250.0, 300.0])
def test_halving_element_length_and_time_step_changes_sigma_below_one_percent(speed_kmh):
    config = load_catenary("en50318-2002")
    fine_mesh = dataclasses.replace(config, mesh=Mesh(element_length_m=config.mesh.element_length_m / 2))
    base = simulate(config, "en50318-2002", speed_kmh, model="exact").statistics()[0]
    for variant in (
        simulate(fine_mesh, "en50318-2002", speed_kmh, model="exact").statistics()[0],
        simulate(config, "en50318-2002", speed_kmh, model="exact", dt_s=DEFAULT_DT_S["exact"] / 2).statistics()[0],
    ):
        assert abs(variant["sigma"] - base["sigma"]) / base["sigma"] < 0.01
        assert abs(variant["uplift_support_mm"] - base["uplift_support_mm"]) < 1.0
