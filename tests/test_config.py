"""Config loading and validation, Simulator argument checks, config_hash."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pantogym.config import (
    CatenaryConfig,
    ConfigError,
    PantographConfig,
    available_configs,
    config_hash,
    load_actuator,
    load_catenary,
    load_pantograph,
    shipped_config_dir,
)
from pantogym.simulator import Simulator

REFERENCE = "en50318-2002"


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep the catenary model cache of the Simulator tests out of the user's home."""
    monkeypatch.setenv("PANTOGYM_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "pantogym-cache"))


def _shipped_text(kind: str, name: str = REFERENCE) -> str:
    return (shipped_config_dir() / kind / f"{name}.toml").read_text()


def _edited(tmp_path: Path, kind: str, old: str, new: str, name: str = REFERENCE) -> Path:
    """Copy of a shipped config with the first ``old`` replaced by ``new`` (which must be there)."""
    text = _shipped_text(kind, name)
    assert old in text, f"{old!r} is not in the shipped {kind} config {name}"
    path = tmp_path / f"bad-{kind}.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def _error(loader, path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        loader(path)
    return str(info.value)


def _assert_names(message: str, path: Path, *fragments: str) -> None:
    """The message names the file and holds every fragment (plain text or a compiled regex)."""
    assert str(path) in message, message
    rest = message.replace(str(path), "")  # the fragments must not match the file name (it holds the test's name)
    for fragment in fragments:
        if isinstance(fragment, re.Pattern):
            assert fragment.search(rest), f"{fragment.pattern!r} not in {message!r}"
        else:
            assert fragment in rest, f"{fragment!r} not in {message!r}"


# ----------------------------------------------------------------------------------------------
# Shipped configs
# ----------------------------------------------------------------------------------------------


def test_shipped_configs_are_listed() -> None:
    catenaries = available_configs("catenary")
    pantographs = available_configs("pantograph")
    assert {"en50318-2002", "benchmark-2015", "cn-ctmh120"} <= set(catenaries)
    assert {"en50318-2002", "benchmark-2015"} <= set(pantographs)
    assert catenaries == sorted(catenaries)


@pytest.mark.parametrize("name", available_configs("catenary"))
def test_every_shipped_catenary_loads_by_name_and_path(name: str) -> None:
    by_name = load_catenary(name)
    path = shipped_config_dir() / "catenary" / f"{name}.toml"
    by_path = load_catenary(path)
    by_str_path = load_catenary(str(path))
    for config in (by_name, by_path, by_str_path):
        assert isinstance(config, CatenaryConfig)
        assert config.name == name
        assert Path(config.source).resolve() == path.resolve()
    assert config_hash(by_name) == config_hash(by_path) == config_hash(by_str_path)
    assert by_name == by_path
    # Derived geometry is consistent with the spans.
    assert len(by_name.span_lengths_m) == by_name.spans.count
    assert len(by_name.support_positions_m) == by_name.spans.count + 1
    assert by_name.section_length_m == pytest.approx(sum(by_name.span_lengths_m))
    start, end = by_name.evaluation_range_m
    assert 0.0 < start < end < by_name.section_length_m
    # A loaded config passes through the loader unchanged.
    assert load_catenary(by_name) is by_name


@pytest.mark.parametrize("name", available_configs("pantograph"))
def test_every_shipped_pantograph_loads_by_name_and_path(name: str) -> None:
    by_name = load_pantograph(name)
    path = shipped_config_dir() / "pantograph" / f"{name}.toml"
    by_path = load_pantograph(path)
    for config in (by_name, by_path):
        assert isinstance(config, PantographConfig)
        assert config.name == name
        assert len(config.masses) >= 1
        assert config.mass_index(config.uplift.applied_to) >= 0
        assert config.mass_index(config.actuator_applied_to) >= 0
    assert by_name == by_path
    assert load_pantograph(by_name) is by_name


def test_reference_catenary_values() -> None:
    config = load_catenary(REFERENCE)
    assert config.spans.count == 10
    assert config.span_lengths_m == (60.0,) * 10
    assert config.evaluation_range_m == (240.0, 360.0)
    assert config.contact_wire.tension_n == 20000.0
    assert config.droppers.positions_m == (5.0, 10.5, 17.0, 23.5, 30.0, 36.5, 43.0, 49.5, 55.0)
    assert config.wave_speed_m_per_s == pytest.approx(math.sqrt(20000.0 / 1.35))
    assert config.wave_speed_m_per_s * 3.6 == pytest.approx(438.2, abs=0.1)


def test_benchmark_pantograph_uplift_is_the_en50367_target() -> None:
    config = load_pantograph("benchmark-2015")
    assert [m.name for m in config.masses] == ["lower_frame", "upper_frame", "head"]
    assert config.uplift_force_n(320.0) == pytest.approx(169.3, abs=0.1)
    assert config.uplift_force_n(275.0) == pytest.approx(143.4, abs=0.1)


# ----------------------------------------------------------------------------------------------
# Unknown names and files
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("loader", "kind"), [(load_catenary, "catenary"), (load_pantograph, "pantograph")])
def test_unknown_name_lists_the_available_ones(loader, kind: str) -> None:
    with pytest.raises(ConfigError) as info:
        loader("no-such-config")
    message = str(info.value)
    assert "no-such-config" in message
    assert kind in message
    for name in available_configs(kind):
        assert name in message


def test_missing_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    message = _error(load_catenary, path)
    _assert_names(message, path, "no such catenary config file")


def test_invalid_toml_is_named(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\n[spans\ncount = 3\n')
    message = _error(load_catenary, path)
    _assert_names(message, path, "not valid TOML")


# ----------------------------------------------------------------------------------------------
# Catenary rules
# ----------------------------------------------------------------------------------------------


def test_negative_tension(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "tension_n = 20000.0", "tension_n = -20000.0")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: contact_wire.tension_n: must be > 0")):
        load_catenary(path)
    _assert_names(_error(load_catenary, path), path, "-20000")


def test_negative_messenger_tension_names_the_messenger(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "tension_n = 16000.0", "tension_n = -1.0")
    _assert_names(_error(load_catenary, path), path, "messenger.tension_n", "must be > 0")


def test_zero_dropper_stiffness(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "stiffness_n_per_m = 100000.0", "stiffness_n_per_m = 0.0")
    _assert_names(_error(load_catenary, path), path, "droppers.stiffness_n_per_m", "must be > 0")


def test_negative_damping(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "beta_s = 1.0e-4", "beta_s = -1.0e-4")
    _assert_names(_error(load_catenary, path), path, "damping.beta_s", "must be >= 0")


def test_dropper_outside_its_span(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "49.5, 55.0]", "49.5, 70.0]")
    message = _error(load_catenary, path)
    _assert_names(message, path, re.compile(r"droppers\]? ?\.?positions_m"), "70.0 m", "outside", "span 1", "60.0 m")


def test_droppers_out_of_order(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "[5.0, 10.5,", "[10.5, 5.0,")
    _assert_names(_error(load_catenary, path), path, "positions_m", "strictly increasing")


def test_per_span_dropper_lists_of_the_wrong_count(tmp_path: Path) -> None:
    path = _edited(
        tmp_path, "catenary", "positions_m = [5.0, 10.5, 17.0, 23.5, 30.0, 36.5, 43.0, 49.5, 55.0]", "positions_m = [[30.0], [30.0]]"
    )
    _assert_names(_error(load_catenary, path), path, "positions_m", "one list per span", "count = 10", "got 2")


@pytest.mark.parametrize(
    ("removed", "field"),
    [
        ("linear_mass_kg_per_m = 1.35                # [S] seed 004\n", "contact_wire.linear_mass_kg_per_m"),
        ("encumbrance_m = 1.2                        # [S] seed 004\n", "encumbrance_m"),
        ("count = 10                                 # [T] 10 spans, results read on the central ones\n", "spans.count"),
    ],
)
def test_missing_required_field(tmp_path: Path, removed: str, field: str) -> None:
    path = _edited(tmp_path, "catenary", removed, "")
    message = _error(load_catenary, path)
    _assert_names(message, path, f"{field}: missing required field")


def test_missing_required_table(tmp_path: Path) -> None:
    text = _shipped_text("catenary")
    start = text.index("[evaluation]")
    end = text.index("[mesh]")
    path = tmp_path / "no-evaluation.toml"
    path.write_text(text[:start] + text[end:])
    _assert_names(_error(load_catenary, path), path, "evaluation: missing required table", "evaluation section")


def test_unknown_top_level_key(tmp_path: Path) -> None:
    path = tmp_path / "unknown-top.toml"
    path.write_text('colour = "red"\n' + _shipped_text("catenary"))
    message = _error(load_catenary, path)
    _assert_names(message, path, "colour", "unknown key", "encumbrance_m")  # the known keys are listed


def test_unknown_key_inside_a_table(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "[contact_wire]\n", "[contact_wire]\ntension_kn = 20.0\n")
    message = _error(load_catenary, path)
    _assert_names(message, path, re.compile(r"(contact_wire\.tension_kn|\[contact_wire\] tension_kn)"), "unknown key", "tension_n")


@pytest.mark.parametrize(
    ("old", "new", "field", "rule"),
    [
        ("tension_n = 20000.0", 'tension_n = "20000"', "contact_wire.tension_n", "expected a number"),
        ("tension_n = 20000.0", "tension_n = true", "contact_wire.tension_n", "expected a number"),
        ("count = 10", "count = 10.0", "spans.count", "expected an integer"),
        ("rigid = true", "rigid = 1", "messenger_support.rigid", "expected bool"),
        ('name = "en50318-2002"', "name = 5", "name", "expected str"),
    ],
)
def test_wrong_type(tmp_path: Path, old: str, new: str, field: str, rule: str) -> None:
    path = _edited(tmp_path, "catenary", old, new)
    _assert_names(_error(load_catenary, path), path, f"{field}: {rule}")


@pytest.mark.parametrize("value", ["inf", "-inf", "nan"])
def test_non_finite_number(tmp_path: Path, value: str) -> None:
    path = _edited(tmp_path, "catenary", "tension_n = 20000.0", f"tension_n = {value}")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: contact_wire.tension_n: must be finite")):
        load_catenary(path)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("length_m = 60.0", "length_m = inf", "spans.length_m"),
        ("length_m = 60.0", "length_m = nan", "spans.length_m"),
        ("[5.0, 10.5,", "[5.0, nan,", "droppers.positions_m"),
    ],
)
def test_non_finite_number_in_a_union_field(tmp_path: Path, old: str, new: str, field: str) -> None:
    path = _edited(tmp_path, "catenary", old, new)
    _assert_names(_error(load_catenary, path), path, field, "finite")


def test_per_span_lengths_of_the_wrong_size(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "length_m = 60.0", "length_m = [60.0, 60.0, 60.0]")
    message = _error(load_catenary, path)
    _assert_names(message, path, re.compile(r"spans\]? ?\.?length_m"), "one value per span", "count = 10", "got 3")


def test_per_span_lengths_of_the_right_size_load(tmp_path: Path) -> None:
    lengths = "[" + ", ".join(["60.0"] * 9 + ["62.0"]) + "]"
    path = _edited(tmp_path, "catenary", "length_m = 60.0", f"length_m = {lengths}")
    config = load_catenary(path)
    assert config.span_lengths_m == (60.0,) * 9 + (62.0,)
    assert config.section_length_m == pytest.approx(602.0)


def test_evaluation_span_beyond_the_count(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "last_span = 6", "last_span = 11")
    message = _error(load_catenary, path)
    _assert_names(message, path, "evaluation", "last_span", "spans.count = 10", "5..11")


def test_evaluation_first_span_after_last(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "first_span = 5", "first_span = 7")
    _assert_names(_error(load_catenary, path), path, "evaluation", "first_span", "7..6")


def test_evaluation_span_zero(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "first_span = 5", "first_span = 0")
    _assert_names(_error(load_catenary, path), path, "evaluation.first_span", "must be >= 1")


def test_presag_not_below_encumbrance(tmp_path: Path) -> None:
    path = _edited(tmp_path, "catenary", "mid_span_m = 0.0", "mid_span_m = 1.5")
    _assert_names(_error(load_catenary, path), path, "mid_span_m", "encumbrance_m")


# ----------------------------------------------------------------------------------------------
# Pantograph rules
# ----------------------------------------------------------------------------------------------


def test_uplift_applied_to_no_mass(tmp_path: Path) -> None:
    path = _edited(tmp_path, "pantograph", '\napplied_to = "frame"', '\napplied_to = "roof"')
    message = _error(load_pantograph, path)
    _assert_names(message, path, "uplift.applied_to", "must name one of the masses", "frame", "head", "roof")


def test_actuator_applied_to_no_mass(tmp_path: Path) -> None:
    path = _edited(tmp_path, "pantograph", 'actuator_applied_to = "frame"', 'actuator_applied_to = "bogie"')
    _assert_names(_error(load_pantograph, path), path, "actuator_applied_to", "must name one of the masses", "bogie")


def test_actuator_target_must_be_frame_or_head(tmp_path: Path) -> None:
    path = _edited(tmp_path, "actuator", 'applied_to = "frame"', 'applied_to = "roof"', name="frame-20ms")
    _assert_names(_error(load_actuator, path), path, "applied_to", "must be one of", "roof")


def test_duplicate_mass_names(tmp_path: Path) -> None:
    path = _edited(tmp_path, "pantograph", 'name = "head"', 'name = "frame"')
    message = _error(load_pantograph, path)
    _assert_names(message, path, "masses", "name", "unique", "'frame', 'frame'")


def test_negative_pantograph_mass(tmp_path: Path) -> None:
    path = _edited(tmp_path, "pantograph", "mass_kg = 7.2", "mass_kg = -7.2")
    _assert_names(_error(load_pantograph, path), path, "masses[1].mass_kg", "must be > 0")


def test_unknown_key_inside_a_mass(tmp_path: Path) -> None:
    path = _edited(tmp_path, "pantograph", "mass_kg = 7.2", "mass_kg = 7.2\ninertia = 1.0")
    _assert_names(_error(load_pantograph, path), path, "inertia", "unknown key", "masses")


def test_pantograph_missing_required_field(tmp_path: Path) -> None:
    path = _edited(tmp_path, "pantograph", "static_force_n = 120.0", "")
    _assert_names(_error(load_pantograph, path), path, "uplift.static_force_n: missing required field")


# ----------------------------------------------------------------------------------------------
# Simulator arguments
# ----------------------------------------------------------------------------------------------


def test_supercritical_speed_is_refused() -> None:
    wave_kmh = load_catenary(REFERENCE).wave_speed_m_per_s * 3.6
    assert wave_kmh == pytest.approx(438.2, abs=0.1)
    for speed in (wave_kmh, 440.0, 500.0):
        with pytest.raises(ValueError) as info:
            Simulator(REFERENCE, REFERENCE, speed)
        message = str(info.value)
        assert "438.2" in message, message
        assert "wave speed" in message
        assert "allow_supercritical" in message


def test_supercritical_speed_with_the_opt_in_runs() -> None:
    sim = Simulator(REFERENCE, REFERENCE, 440.0, allow_supercritical=True)
    force = sim.step(0.0, 5)
    assert force.shape == (1,)
    assert np.all(np.isfinite(force))
    assert sim.step_index == 5


def test_subcritical_speed_needs_no_opt_in() -> None:
    sim = Simulator(REFERENCE, REFERENCE, 430.0)
    assert sim.speed_m_per_s == pytest.approx(430.0 / 3.6)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_step_refuses_non_finite_actuator_force(bad: float) -> None:
    sim = Simulator(REFERENCE, REFERENCE, 250.0)
    with pytest.raises(ValueError, match="finite"):
        sim.step(bad)
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([bad]))
    assert sim.step_index == 0  # nothing was advanced


def test_step_refuses_a_wrong_shape() -> None:
    sim = Simulator(REFERENCE, REFERENCE, 250.0)
    with pytest.raises(ValueError, match=r"shape.*\(1,\).*\(2,\)"):
        sim.step(np.zeros(2))
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((2, 1)), n_steps=1)  # per-step forces must have one row per step
    assert sim.step_index == 0
    sim.step(np.zeros((3, 1)), n_steps=3)  # one row per step and pantograph is accepted
    assert sim.step_index == 3


@pytest.mark.parametrize("speed", [0.0, -250.0, float("nan"), float("inf")])
def test_invalid_speed(speed: float) -> None:
    with pytest.raises(ValueError, match="speed_kmh"):
        Simulator(REFERENCE, REFERENCE, speed)


def test_zero_pantographs() -> None:
    with pytest.raises(ValueError, match="n_pantographs"):
        Simulator(REFERENCE, REFERENCE, 250.0, n_pantographs=0)


# ----------------------------------------------------------------------------------------------
# config_hash
# ----------------------------------------------------------------------------------------------


def test_config_hash_follows_physical_values_only() -> None:
    config = load_catenary(REFERENCE)
    base = config_hash(config)
    assert base == config_hash(load_catenary(REFERENCE))  # stable
    tighter = dataclasses.replace(config, contact_wire=dataclasses.replace(config.contact_wire, tension_n=21000.0))
    assert config_hash(tighter) != base
    other_evaluation = dataclasses.replace(config, evaluation=dataclasses.replace(config.evaluation, last_span=7))
    assert config_hash(other_evaluation) != base
    assert config_hash(dataclasses.replace(config, description="something else entirely")) == base
    assert config_hash(dataclasses.replace(config, name="renamed", source="elsewhere.toml")) == base


def test_config_hash_from_edited_files(tmp_path: Path) -> None:
    base = config_hash(load_catenary(REFERENCE))
    described = _edited(tmp_path, "catenary", 'description = "', 'description = "edited: ')
    assert config_hash(load_catenary(described)) == base
    heavier = _edited(tmp_path, "catenary", "linear_mass_kg_per_m = 1.35", "linear_mass_kg_per_m = 1.36")
    assert config_hash(load_catenary(heavier)) != base


def test_pantograph_config_hash() -> None:
    config = load_pantograph(REFERENCE)
    base = config_hash(config)
    stronger = dataclasses.replace(config, uplift=dataclasses.replace(config.uplift, static_force_n=130.0))
    assert config_hash(stronger) != base
    assert config_hash(dataclasses.replace(config, description="")) == base


def test_a_scaled_catenary_changes_only_the_tension_and_damping() -> None:
    base = load_catenary("benchmark-2015")
    variant = base.scaled(contact_tension_scale=1.1, damping_scale=2.0)
    assert variant.contact_wire.tension_n == pytest.approx(1.1 * base.contact_wire.tension_n)
    assert variant.damping.alpha_per_s == pytest.approx(2.0 * base.damping.alpha_per_s)
    assert variant.damping.beta_s == pytest.approx(2.0 * base.damping.beta_s)
    restored = dataclasses.replace(variant, contact_wire=base.contact_wire, damping=base.damping)
    assert restored == base  # nothing else moved
    assert base.scaled() == base
    with pytest.raises(ConfigError, match="contact_tension_scale"):
        base.scaled(contact_tension_scale=0.0)
    with pytest.raises(ConfigError, match="damping_scale"):
        base.scaled(damping_scale=math.nan)
