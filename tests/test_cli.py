"""The ``pantogym`` command in-process: simulate, static, errors, plots (validate/convergence/bench are tested elsewhere)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from pantogym.cli import main
from pantogym.config import config_dir, load_catenary
from pantogym.metrics import STATISTIC_KEYS

REFERENCE = "en50318-2002"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep the catenary model cache out of the user's home."""
    monkeypatch.setenv("PANTOGYM_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "pantogym-cache"))


def test_simulate_json(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["simulate", "--catenary", REFERENCE, "--pantograph", REFERENCE, "--speed", "250", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(out)
    assert "pantographs" in data
    assert isinstance(data["pantographs"], list) and len(data["pantographs"]) == 1
    stats = data["pantographs"][0]
    assert set(stats) == {"fm", "sigma", "stat_max", "stat_min", "max", "min", "uplift_support_mm", "loss_pct"}
    assert set(stats) == set(STATISTIC_KEYS)
    assert all(isinstance(v, float) and math.isfinite(v) for v in stats.values())
    # The EN 50318:2002 reference model at 250 km/h: mean near the 120 N static force, a real spread.
    assert 105.0 < stats["fm"] < 125.0
    assert 15.0 < stats["sigma"] < 40.0
    assert stats["stat_max"] == pytest.approx(stats["fm"] + 3 * stats["sigma"], rel=1e-9)
    assert stats["stat_min"] == pytest.approx(stats["fm"] - 3 * stats["sigma"], rel=1e-9)
    assert stats["min"] < stats["fm"] < stats["max"]
    assert 20.0 < stats["uplift_support_mm"] < 100.0
    assert stats["loss_pct"] == 0.0
    assert "diagnostics" in data


def test_simulate_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plot = tmp_path / "run.png"
    code = main(["simulate", "--catenary", REFERENCE, "--pantograph", REFERENCE, "--speed", "250", "--plot", str(plot)])
    out = capsys.readouterr().out
    assert code == 0
    assert plot.is_file()
    data = plot.read_bytes()
    assert len(data) > 1000
    assert data.startswith(PNG_MAGIC)
    assert str(plot) in out  # the text report says where the plot went
    assert "EN 50367 checks" in out


def test_static_json(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["static", "--catenary", REFERENCE, "--json"])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(out)
    config = load_catenary(REFERENCE)
    assert data["catenary"] == REFERENCE
    assert data["span"] == 5
    lengths = data["dropper_length_m"]
    assert len(lengths) == 9
    assert data["dropper_position_in_span_m"] == pytest.approx(list(config.droppers.positions_m), abs=1e-9)
    # Level contact wire under a sagging messenger: all droppers shorter than the encumbrance,
    # the shortest one at mid-span, and the span's dropper lengths symmetric enough.
    assert all(0.0 < length < config.encumbrance_m for length in lengths)
    assert min(lengths) == lengths[4]
    assert lengths[0] == pytest.approx(lengths[-1], abs=0.01)
    assert all(t > 0.0 for t in data["dropper_tension_n"])


def test_static_text(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["static", "--catenary", REFERENCE, "--span", "3"])
    out = capsys.readouterr().out
    assert code == 0
    assert "static state of span 3" in out
    assert "mean stiffness" in out


def test_bad_config_path_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing-catenary.toml"
    code = main(["simulate", "--catenary", str(missing), "--speed", "250", "--json"])
    captured = capsys.readouterr()
    assert code == 2
    assert str(missing) in captured.err
    assert "error" in captured.err
    assert captured.out == ""


def test_invalid_config_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (config_dir() / "catenary" / f"{REFERENCE}.toml").read_text()
    bad = tmp_path / "negative-tension.toml"
    bad.write_text(text.replace("tension_n = 20000.0", "tension_n = -20000.0", 1))
    code = main(["static", "--catenary", str(bad), "--json"])
    captured = capsys.readouterr()
    assert code == 2
    assert str(bad) in captured.err
    assert "contact_wire.tension_n" in captured.err
    assert "must be > 0" in captured.err


def test_bad_span_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["static", "--catenary", REFERENCE, "--span", "11"])
    captured = capsys.readouterr()
    assert code == 2
    assert "--span 11" in captured.err


def test_supercritical_speed_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["simulate", "--catenary", REFERENCE, "--pantograph", REFERENCE, "--speed", "450", "--json"])
    captured = capsys.readouterr()
    assert code == 2
    assert "wave speed" in captured.err
