"""``pantogym bench --phases``: where a modal physics step's time goes, phase by phase."""

from __future__ import annotations

import json

import pytest


def test_bench_phases_times_each_phase_and_counts_its_calls(capsys):
    from pantogym.cli import main

    assert main(["bench", "--phases", "--repeats", "1", "--json"]) == 0
    realistic, ideal = json.loads(capsys.readouterr().out)
    assert "nominal line" in realistic["case"] and "ideal line" in ideal["case"]
    for r in (realistic, ideal):
        assert (r["boundary_dofs"], r["modes"]) == (400, 2080)  # the default case's reduced model
        assert r["slack_rounds_per_step"] >= 1.0  # every step solves at least once
        assert 0.0 <= r["refactorisations_per_step"] <= r["slack_rounds_per_step"]
        phases = {p["phase"].strip(): p for p in r["phases"]}
        timed = [p for p in phases.values() if p["us_per_call"] is not None]
        for p in timed:
            assert 0.0 < p["us_per_call"]["min"] <= p["us_per_call"]["median"] <= p["us_per_call"]["max"]
        assert phases["banded solve with the factor"]["calls_per_step"] == r["slack_rounds_per_step"]
        counted = sum(p["us_per_step"] for p in r["phases"] if p["us_per_step"] is not None and p["us_per_call"] is not None)
        assert phases["the rest (step less the phases)"]["us_per_step"] == pytest.approx(r["step_us"]["median"] - counted)
    assert "wire loads" in {p["phase"] for p in realistic["phases"]}
    assert "wire loads" not in {p["phase"] for p in ideal["phases"]}  # the ideal line has none
