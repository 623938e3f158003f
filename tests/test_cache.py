"""The disk cache of built catenary models (PANTOGYM_CACHE_DIR)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import pantogym.catenary.model as model_module
from pantogym.catenary.model import build_catenary_model, cache_dir
from pantogym.config import load_catenary

REFERENCE = "en50318-2002"
ARRAYS = ("mass_band", "stiffness_band", "dropper_tension_n", "dropper_length_m", "contact_height_m", "station_x_m")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PANTOGYM_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    return tmp_path


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file())


def _assert_same_model(a, b) -> None:
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.contact_is_beam == b.contact_is_beam


def _refuse_build(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(config):  # pragma: no cover - only runs if the cache is not used
        raise AssertionError("the model was rebuilt instead of loaded from the cache")

    monkeypatch.setattr(model_module, "_build", fail)


def test_first_build_writes_one_file(cache: Path) -> None:
    model = build_catenary_model(REFERENCE)
    files = _files(cache)
    assert len(files) == 1
    assert files[0].suffix == ".npz"
    assert files[0].stat().st_size > 0
    assert model.n_dofs > 0
    assert len(model.dropper_tension_n) == 90  # 9 droppers in each of 10 spans
    assert np.all(model.dropper_tension_n > 0.0)


def test_second_build_loads_the_cache(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = build_catenary_model(REFERENCE)
    (path,) = _files(cache)
    stamp = path.stat().st_mtime_ns
    _refuse_build(monkeypatch)
    second = build_catenary_model(REFERENCE)
    _assert_same_model(first, second)
    assert _files(cache) == [path]
    assert path.stat().st_mtime_ns == stamp
    for name in ARRAYS:
        assert not getattr(second, name).flags.writeable, name


def test_cached_model_equals_an_uncached_build(cache: Path) -> None:
    build_catenary_model(REFERENCE)
    cached = build_catenary_model(REFERENCE)
    fresh = build_catenary_model(REFERENCE, use_cache=False)
    _assert_same_model(cached, fresh)


def test_garbage_cache_file_is_rebuilt(cache: Path) -> None:
    good = build_catenary_model(REFERENCE)
    (path,) = _files(cache)
    path.write_bytes(b"this is not a numpy archive\x00\x01\x02" * 64)
    rebuilt = build_catenary_model(REFERENCE)
    _assert_same_model(good, rebuilt)
    # The damaged file was replaced by a good one.
    assert _files(cache) == [path]
    with np.load(path) as data:
        assert np.array_equal(data["mass_band"], good.mass_band)


@pytest.mark.parametrize("damage", ["truncated", "zip-magic", "bad-crc", "missing-arrays"])
def test_damaged_zip_cache_file_is_rebuilt(cache: Path, damage: str) -> None:
    good = build_catenary_model(REFERENCE)
    (path,) = _files(cache)
    data = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "zip-magic":
        path.write_bytes(b"PK\x03\x04" + b"\xff" * 1000)
    elif damage == "bad-crc":
        path.write_bytes(data[:200] + bytes(200) + data[400:])
    else:
        np.savez(path, something_else=np.zeros(3))
    rebuilt = build_catenary_model(REFERENCE)
    _assert_same_model(good, rebuilt)


def test_changed_physics_gets_its_own_file(cache: Path) -> None:
    config = load_catenary(REFERENCE)
    base = build_catenary_model(config)
    (base_path,) = _files(cache)
    tighter = dataclasses.replace(config, contact_wire=dataclasses.replace(config.contact_wire, tension_n=22000.0))
    other = build_catenary_model(tighter)
    files = _files(cache)
    assert len(files) == 2
    assert base_path in files
    assert other.config.contact_wire.tension_n == 22000.0
    assert not np.array_equal(other.stiffness_band, base.stiffness_band)
    # Each config still finds its own file.
    _assert_same_model(build_catenary_model(config), base)
    _assert_same_model(build_catenary_model(tighter), other)
    assert len(_files(cache)) == 2


def test_description_change_shares_the_file(cache: Path) -> None:
    config = load_catenary(REFERENCE)
    build_catenary_model(config)
    build_catenary_model(dataclasses.replace(config, description="same physics, other words"))
    assert len(_files(cache)) == 1


def test_use_cache_false_writes_nothing(cache: Path) -> None:
    model = build_catenary_model(REFERENCE, use_cache=False)
    assert model.n_dofs > 0
    assert _files(cache) == []
