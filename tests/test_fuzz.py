"""Property-based tests (hypothesis): the config loader, env actions and simulator keywords take any
input and either refuse it with a clear error or give finite numbers; and the soak benchmark's report.

Bounded for CI: a fixed number of examples per test, derandomized (the same examples every run),
no deadline (the first call of a numba kernel loads it from its cache).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import pantogym  # noqa: F401  (registers the ids)
from pantogym.catenary.model import build_catenary_model
from pantogym.config import (
    CONFIG_KINDS,
    ActuatorConfig,
    CatenaryConfig,
    ConfigError,
    DisturbanceConfig,
    NeighbourConfig,
    PantographConfig,
    load_actuator,
    load_catenary,
    load_disturbances,
    load_neighbour,
    load_pantograph,
    shipped_config_dir,
)
from pantogym.envs import PantographEnv
from pantogym.pantograph import build_pantograph_model
from pantogym.simulator import Simulator, simulate

# A deeper search locally: PANTOGYM_FUZZ_SCALE=20 multiplies every example count, PANTOGYM_FUZZ_RANDOM=1
# draws new examples each run (CI runs neither: the same bounded examples every time).
_SCALE = float(os.environ.get("PANTOGYM_FUZZ_SCALE", "1"))
_RANDOM = os.environ.get("PANTOGYM_FUZZ_RANDOM", "") == "1"


def _fuzz_settings(max_examples: int) -> settings:
    return settings(
        max_examples=max(1, round(max_examples * _SCALE)),
        deadline=None,
        derandomize=not _RANDOM,
        database=None,  # derandomized: nothing to replay, and no .hypothesis folder in the checkout
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    )


# en50318-2002 at 350 km/h: the cheapest physics of the shipped cases (as tests/test_vector_env.py)
SHORT = {"catenary": "en50318-2002", "pantograph": "en50318-2002", "speed_kmh": 350.0}

# ----------------------------------------------------------------------------------------------
# Config loader
# ----------------------------------------------------------------------------------------------

LOADERS = {
    "catenary": load_catenary, "pantograph": load_pantograph, "actuator": load_actuator, "disturbances": load_disturbances,
    "neighbour": load_neighbour,
}  # fmt: skip
SCHEMAS = {
    "catenary": CatenaryConfig, "pantograph": PantographConfig, "actuator": ActuatorConfig, "disturbances": DisturbanceConfig,
    "neighbour": NeighbourConfig,
}  # fmt: skip
# the shipped files themselves (available_configs would add a user's $PANTOGYM_CONFIG_DIR)
SHIPPED = [(kind, path.stem) for kind in CONFIG_KINDS for path in sorted((shipped_config_dir() / kind).glob("*.toml"))]


def _toml_value(value: Any) -> str:
    """``value`` as a TOML value: tables inline, so that any nesting the mutations make is writable."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML for {value!r}")


def _toml_document(table: dict[str, Any]) -> str:
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in table.items())


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path into a loaded TOML document (str keys of tables, int indices of lists)."""
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out.extend(_paths(v, (*prefix, k)))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out.extend(_paths(v, (*prefix, i)))
    return out


def _at(document: Any, path: tuple) -> Any:
    for p in path:
        document = document[p]
    return document


def _key_text(path: tuple) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


def _replacements(old: Any) -> st.SearchStrategy:
    """Values to put where ``old`` was: another type, NaN or inf, negative, zero, huge, tiny (both sides of the
    loader's magnitude limits 1e-12 and 1e12), nested wrongly, or a nearby valid value."""
    number = isinstance(old, (int, float)) and not isinstance(old, bool)
    nearby = st.floats(0.5, 2.0).map(lambda f: old * f) if number else st.nothing()
    return st.one_of(
        st.sampled_from([True, False, "", "x", "1.0", [], {}, [1.0], {"value": 1.0}]),  # another type
        st.sampled_from([math.nan, math.inf, -math.inf]),
        st.just(-old) if number else st.sampled_from([-1, -1.0]),
        st.sampled_from([0, 0.0, -0.0]),
        st.sampled_from([1e12, 1.5e12, 1e20, 1e300, -1e300, 2**63 - 1, -(2**63), 2**70]),  # huge
        st.sampled_from([1e-12, 5e-13, 2.2e-308, 5e-324]),  # tiny
        st.sampled_from([[old], {"value": old}]),  # nested one level too deep
        nearby,
        st.integers(-10, 20),
        st.floats(allow_nan=True, allow_infinity=True),
    )


@st.composite
def _mutated(draw: st.DrawFn, document: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """``document`` with one to three random mutations, and a description of each."""
    doc = copy.deepcopy(document)
    done = []
    for _ in range(draw(st.sampled_from([1, 1, 1, 2, 3]))):  # mostly one: a second often only repeats the first's error
        # numbers first: hypothesis favours the first entries of a list, and names or descriptions are least interesting
        paths = sorted(_paths(doc), key=lambda p: isinstance(_at(doc, p), (str, bool)))
        numbers = [p for p in paths if isinstance(_at(doc, p), (int, float)) and not isinstance(_at(doc, p), bool)]
        # "scale": a number times 0.5-2, which mostly stays valid, so that a fair share of the configs go on to build
        operations = ["scale", "replace", "scale", "delete", "scale", "resize", "replace", "unknown", "table_to_value"]
        operation = draw(st.sampled_from(operations))
        if operation == "scale" and not numbers:
            operation = "replace"
        if not paths:
            operation = "unknown"
        path = draw(st.sampled_from(numbers if operation == "scale" else paths)) if paths else ()
        parent = doc
        for p in path[:-1]:
            parent = parent[p]
        leaf = path[-1] if path else None
        if operation == "scale":
            parent[leaf] = parent[leaf] * draw(st.floats(0.5, 2.0))
        elif operation == "replace":
            parent[leaf] = draw(_replacements(parent[leaf]))
        elif operation == "delete":
            del parent[leaf]
        elif operation == "unknown":
            target = parent[leaf] if path and isinstance(parent[leaf], dict) else doc
            target[draw(st.sampled_from(["unknown_key", "tension", "length_m_", "Mass_kg"]))] = draw(st.sampled_from([1.0, "x", [1], {}]))
        elif operation == "resize":
            value = parent[leaf]
            if isinstance(value, list):
                how = draw(st.sampled_from(["drop", "append", "empty", "double"]))
                parent[leaf] = {
                    "drop": value[:-1], "append": value + value[-1:], "empty": [], "double": value + value,
                }[how]  # fmt: skip
            else:
                parent[leaf] = [value, value]
        else:  # a table (or any value) flattened to a number
            parent[leaf] = draw(st.sampled_from([1.0, 0, "x", [[1.0]]]))
        done.append(f"{operation} {_key_text(path) or '<top>'}")
    return doc, done


# Key paths a message may name: a dotted path with list indices, or a pair of fields ("first_span/last_span").
_FIELD = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\d+\])*(\.[A-Za-z_][A-Za-z0-9_/]*(\[\d+\])*)*$")


def _assert_names_file_field_rule(message: str, path: Path, kind: str, document: dict[str, Any]) -> None:
    prefix = f"{path}: "
    assert message.startswith(prefix), f"the message does not start with the file: {message!r}"
    field, sep, rule = message[len(prefix) :].partition(": ")
    assert sep and rule.strip(), f"no 'field: rule' after the file: {message!r}"
    assert _FIELD.match(field), f"{field!r} is not a key path: {message!r}"
    root = re.split(r"[.\[/]", field)[0]
    known = {f.name for f in dataclasses.fields(SCHEMAS[kind])} | set(document)
    assert root in known, f"{field!r} names no field of a {kind} config: {message!r}"


def _coarse(config: CatenaryConfig) -> CatenaryConfig:
    """The same line on a mesh of at most 40 elements per span: the static solve's cost grows with the
    element count and the property (no exception but ConfigError, finite numbers) does not depend on it."""
    element = max(config.mesh.element_length_m, max(config.span_lengths_m) / 40)
    return dataclasses.replace(config, mesh=dataclasses.replace(config.mesh, element_length_m=element))


def _check_built(kind: str, config: Any) -> None:
    """A loaded config must also build, and give finite numbers (or raise the documented errors)."""
    if kind == "catenary":
        try:
            model = build_catenary_model(_coarse(config), use_cache=False)
        except ConfigError as exc:  # the static state is checked when it is solved (droppers in compression, ...)
            assert str(exc).startswith(f"{config.source}: "), str(exc)
            event("refused by the static solve")
            return
        for name in ("contact_height_m", "messenger_height_m", "dropper_length_m", "dropper_tension_n", "mass_band", "stiffness_band"):
            assert np.all(np.isfinite(getattr(model, name))), name
        assert np.all(np.isfinite(model.static_elasticity_mm_per_n(model.config.section_length_m / 2)))
    elif kind == "pantograph":
        model = build_pantograph_model(config, 300.0)
        assert all(np.all(np.isfinite(a)) for a in (model.mass, model.stiffness, model.damping, model.static_force_n))
        try:
            z, force = model.static_state(0.0)
        except ValueError as exc:  # documented: the uplift cannot reach the wire
            assert "does not reach the wire" in str(exc)
            return
        assert np.all(np.isfinite(z)) and math.isfinite(force)
    elif kind == "disturbances":  # draw a line with them and run the cheap case's pass a little
        try:
            sim = Simulator(SHORT["catenary"], SHORT["pantograph"], SHORT["speed_kmh"], disturbances=config, rng=0)
        except ValueError as exc:  # documented refusals of a draw (e.g. more broken droppers than the line has)
            assert config.source in str(exc) or "the line without droppers" in str(exc), str(exc)
            return
        sim.step(None, 200)
        assert np.all(np.isfinite(sim.contact_force_n))
    elif kind == "neighbour":  # the cheap case's pass a little, beside the other track and its train
        try:
            sim = Simulator(SHORT["catenary"], SHORT["pantograph"], SHORT["speed_kmh"], neighbour=config)
        except ValueError as exc:  # documented refusals (a ConfigError too): another line's stations, a supercritical train
            assert config.source in str(exc), str(exc)
            return
        sim.step(None, 200)
        assert np.all(np.isfinite(sim.contact_force_n))
    else:  # an actuator: drive the cheap env with it for a few steps at full command
        try:
            # The failure height out of reach: an absurd actuator throws the head off the wire at once,
            # and an episode that ends before the evaluation section has no statistics (a separate issue).
            env = PantographEnv(**SHORT, actuator=config, sensor_noise_n=0.0, failure_height_m=1e6)
        except ConfigError as exc:
            assert str(exc).startswith(f"{config.source}: "), str(exc)
            return
        obs, _ = env.reset(seed=0)
        assert np.all(np.isfinite(obs))
        for action in (1.0, -1.0, 0.0):
            obs, reward, terminated, truncated, _ = env.step(np.array([action], dtype=np.float32))
            assert np.all(np.isfinite(obs)) and math.isfinite(reward)
            if terminated or truncated:
                break


@pytest.mark.parametrize(("kind", "name"), SHIPPED, ids=[f"{k}-{n}" for k, n in SHIPPED])
def test_mutated_shipped_configs_load_or_fail_with_a_clear_config_error(kind, name, tmp_path_factory):
    source = shipped_config_dir() / kind / f"{name}.toml"
    with source.open("rb") as fh:
        document = tomllib.load(fh)
    folder = tmp_path_factory.mktemp(f"fuzz-{kind}-{name}")

    @_fuzz_settings(100 if kind == "catenary" else 150)
    @given(_mutated(document))
    def check(mutation):
        doc, done = mutation
        path = folder / f"mutated-{name}.toml"
        path.write_text(_toml_document(doc))
        assert _toml_document(tomllib.loads(path.read_text())) == _toml_document(doc)  # the writer round-trips (NaN too)
        try:
            config = LOADERS[kind](path)
        except ConfigError as exc:
            _assert_names_file_field_rule(str(exc), path, kind, doc)
            event("refused")
            return
        event("loaded")
        _check_built(kind, config)

    check()


# What the search found, pinned (the derandomized CI examples need not meet each again).
_FOUND_CONFIGS = [
    ("catenary", "en50318-2002", ("spans", "count"), 2**63 - 1, "spans.count"),  # MemoryError building the span list
    ("catenary", "en50318-2002", ("spans", "count"), 2**70, "spans.count"),  # OverflowError
    ("catenary", "en50318-2002", ("spans", "length_m"), 1e20, "spans.length_m"),  # AssertionError in the mesh
    ("catenary", "en50318-2002", ("mesh", "element_length_m"), 1e-9, "mesh.element_length_m"),  # 6e11 elements
    ("catenary", "en50318-2002", ("contact_wire", "tension_n"), 5e-324, "contact_wire.tension_n"),  # NaN static state
    ("catenary", "en50318-2002", ("droppers", "stiffness_n_per_m"), 1e20, "droppers.stiffness_n_per_m"),  # LinAlgError
    ("catenary", "en50318-2002", ("droppers", "linear_mass_kg_per_m"), 1e300, "droppers.linear_mass_kg_per_m"),  # inf
    ("pantograph", "benchmark-2015", ("masses", 2, "stiffness_n_per_m"), 0.0, "masses[2].stiffness_n_per_m"),  # with masses[1]'s
]


@pytest.mark.parametrize(("kind", "name", "key", "value", "field"), _FOUND_CONFIGS, ids=[f[4] for f in _FOUND_CONFIGS])
def test_configs_the_search_found_are_refused_with_a_config_error(kind, name, key, value, field, tmp_path):
    with (shipped_config_dir() / kind / f"{name}.toml").open("rb") as fh:
        document = tomllib.load(fh)
    _at(document, key[:-1])[key[-1]] = value
    if kind == "pantograph":
        document["masses"][1]["stiffness_n_per_m"] = 0.0  # two zero springs: masses[1] hangs free
    path = tmp_path / f"{name}.toml"
    path.write_text(_toml_document(document))
    with pytest.raises(ConfigError) as info:
        LOADERS[kind](path)
    assert str(info.value).startswith(f"{path}: {field}: "), str(info.value)


def test_an_actuator_delay_longer_than_the_pass_is_a_config_error():
    actuator = dataclasses.replace(load_actuator("frame-20ms"), delay_s=1e300)  # was: ValueError "Maximum allowed dimension exceeded"
    with pytest.raises(ConfigError, match="delay_s: must be shorter than the pass"):
        PantographEnv(**SHORT, actuator=actuator)


# ----------------------------------------------------------------------------------------------
# Env actions
# ----------------------------------------------------------------------------------------------

_REAL_DTYPES = [np.float32, np.float64, np.float16, np.int8, np.int32, np.int64, np.uint8, np.uint64]
_OTHER_DTYPES = [np.bool_, np.complex64, np.complex128, np.dtype("U3"), np.dtype("S3"), np.dtype("M8[s]"), np.dtype("m8[s]"), object]


def _float32s() -> st.SearchStrategy:
    return st.floats(width=32, allow_nan=True, allow_infinity=True, allow_subnormal=True)


def _actions(shape: tuple[int, ...]) -> st.SearchStrategy:
    """Any action: float32 arrays of the right shape most often (NaN, inf, +-huge, subnormals), then
    wrong shapes, other dtypes, lists, scalars and things that are not numbers at all."""
    near = [shape, (*shape, 1), (1, *shape), shape[:-1] + (shape[-1] + 1,), (), (0,), (int(np.prod(shape)),)]
    return st.one_of(
        hnp.arrays(np.float32, st.just(shape), elements=_float32s()),
        hnp.arrays(np.float32, st.just(shape), elements=st.sampled_from([np.float32(3.4e38), np.float32(-3.4e38), np.float32(1e-45)])),
        hnp.arrays(np.float32, st.sampled_from(near) | hnp.array_shapes(min_dims=0, max_dims=3, min_side=0), elements=_float32s()),
        hnp.arrays(st.sampled_from(_REAL_DTYPES), st.sampled_from(near)),
        hnp.arrays(st.sampled_from(_OTHER_DTYPES), st.just(shape)),
        st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.integers(-(2**70), 2**70), max_size=3),
        st.lists(st.lists(st.floats(-2, 2), max_size=2), max_size=3),  # nested, ragged
        st.floats(allow_nan=True, allow_infinity=True) | st.integers(-5, 5),
        st.sampled_from([None, "0.5", b"1", {}, {"action": 0.0}, object(), 1 + 2j, [None], ["x"], [[0.1, 0.2], [0.3]]]),
    )


def _not_numbers(action: Any) -> bool:
    """Whether ``action`` holds anything but real numbers (which must be refused, never cast)."""
    try:
        return np.asarray(action).dtype.kind not in "fiu"
    except ValueError:  # ragged
        return True


def _well_formed(action: Any, shape: tuple[int, ...]) -> bool:
    """Whether ``action`` is a finite array of real numbers of ``shape`` (what must always step)."""
    if not isinstance(action, np.ndarray) or action.dtype.kind not in "fiu":
        return False
    return action.shape == shape and bool(np.all(np.isfinite(action.astype(float))))


def _assert_clear_action_error(exc: ValueError) -> None:
    assert "action" in str(exc), f"the error does not say it is about the action: {exc!r}"


def _assert_valid_step(space: gym.Space, obs: np.ndarray, reward: Any) -> None:
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs)), obs
    assert space.contains(obs)
    assert np.all(np.isfinite(reward))


@pytest.mark.parametrize(
    "action",
    [["0.5"], np.array([True]), np.array([1 + 2j]), [[0.1, 0.2], [0.3]], [2**70], [None], None, {}, np.array(["x"])],
    ids=["str", "bool", "complex", "ragged", "big-int", "none-in-list", "none", "dict", "str-array"],
)
def test_actions_the_search_found_are_refused(action):
    # were: parsed ("0.5", True -> 1.0), cast with a warning (complex), or refused without naming the action
    env = PantographEnv(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def _step_or_refusal(env, action, shape):
    """``env.step(action)``'s result, checked finite and inside the observation space, or None when
    the action was refused: then it must have been malformed, and the error must say so."""
    try:
        step = env.step(action)
    except ValueError as exc:
        assert not _well_formed(action, shape), f"a well-formed action was refused: {exc}"
        _assert_clear_action_error(exc)
        return None
    assert not _not_numbers(action), f"{action!r} was taken as an action"
    _assert_valid_step(env.observation_space, step[0], step[1])
    return step


def test_any_action_is_refused_clearly_or_gives_a_finite_step():
    env = PantographEnv(**SHORT)
    env.reset(seed=0)
    shape = env.action_space.shape

    @_fuzz_settings(200)
    @given(_actions(shape))
    def check(action):
        if env.simulator.steps_left < 2 * env.substeps:  # keep within the pass
            env.reset(seed=0)
        step = _step_or_refusal(env, action, shape)
        if step is not None:
            assert isinstance(step[1], float)

    check()


def test_any_action_batch_is_refused_clearly_or_gives_a_finite_step_of_the_native_vector_env():
    env = gym.make_vec("pantogym/Pantograph-v1", num_envs=2, vectorization_mode="vector_entry_point", **SHORT)
    env.reset(seed=0)
    shape = env.action_space.shape

    @_fuzz_settings(200)
    @given(_actions(shape))
    def check(action):
        # steps past the end of a pass reset that copy (next-step autoreset), so no reset here
        step = _step_or_refusal(env, action, shape)
        if step is not None:
            _, reward, terminated, truncated, _ = step
            assert reward.shape == (2,) and terminated.shape == truncated.shape == (2,)

    check()
    env.close()


# ----------------------------------------------------------------------------------------------
# Simulator keywords
# ----------------------------------------------------------------------------------------------

_NOT_NUMBERS = [None, True, "1", [1.0], (1.0, 2.0), {}]
_NON_POSITIVE = [0, 0.0, -0.0, -1.0, -1e300, -(10**400), math.nan, math.inf, -math.inf]

# keyword -> (valid values, invalid values); the section is en50318-2002's (600 m, wave speed 438.2 km/h)
_KEYWORDS: dict[str, tuple[st.SearchStrategy, st.SearchStrategy]] = {
    "speed_kmh": (
        st.floats(1e-3, 430.0),
        st.sampled_from([*_NOT_NUMBERS, *_NON_POSITIVE, 5e-324, 438.2, 1e4, 1e154, 1e300, 10**400]),  # 5e-324 km/h is 0 m/s
    ),
    "n_pantographs": (st.integers(1, 3) | st.just(np.int64(2)), st.sampled_from([0, -1, 101, 10**4, 10**9, 2**63, 2.0, True, "2", None])),
    "spacing_m": (st.floats(1e-3, 1e300), st.sampled_from([*_NOT_NUMBERS, *_NON_POSITIVE])),
    "start_m": (st.floats(0.0, 590.0), st.sampled_from([*_NOT_NUMBERS, -1.0, -1e-300, 600.0, 1e300, 10**400, math.nan, math.inf])),
    "dt_s": (
        st.none() | st.floats(1e-9, 1e-2),
        st.sampled_from([*_NOT_NUMBERS[1:], *_NON_POSITIVE, 5e-324, 1e-300, 1e3, 1e300]),  # None is the default; 1e3 s: no step in the pass
    ),
    "model": (st.sampled_from(["modal", "exact"]), st.sampled_from(["MODAL", "", None, 1, ["modal"]])),
    # the default basis only: every other valid basis costs a modal reduction of its own
    "cutoff_hz": (
        st.sampled_from([None, (100.0, 60.0), [100.0, 60.0]]),
        st.sampled_from([-1.0, 0.0, math.nan, "100", (1.0, 2.0, 3.0), (100.0,), True, [None, 60.0], {}]),
    ),
    "record": (st.booleans() | st.just(np.bool_(True)), st.sampled_from([None, "no", 0, 1, []])),
    "allow_supercritical": (st.booleans(), st.sampled_from([None, "yes", 0])),
    "actuator_on": (st.sampled_from(["frame", "head"]), st.sampled_from(["tail", "", None, 1])),
}


@st.composite
def _simulator_keywords(
    draw: st.DrawFn, names: tuple[str, ...], valid: dict[str, st.SearchStrategy] | None = None
) -> tuple[dict[str, Any], str | None]:
    """Valid values for a random subset of ``names`` (speed_kmh always; ``valid`` replaces some valid
    ranges), and in half the draws one of them invalid; returns the keywords and the name of the
    invalid one (None if all are valid)."""
    valid = {name: _KEYWORDS[name][0] for name in names} | (valid or {})
    chosen = ["speed_kmh", *draw(st.lists(st.sampled_from([n for n in names if n != "speed_kmh"]), unique=True))]
    kwargs = {name: draw(valid[name]) for name in chosen}
    bad = draw(st.none() | st.sampled_from(chosen))
    if bad is not None:
        kwargs[bad] = draw(_KEYWORDS[bad][1])
        if bad == "speed_kmh" and kwargs[bad] in (438.2, 1e4) and kwargs.get("allow_supercritical") is True:
            bad = None  # at or above the wave speed, which the opt-in allows
    return kwargs, bad


def _assert_refusal(exc: Exception, kwargs: dict[str, Any], bad: str | None) -> None:
    """A refusal names the argument that was invalid; without one, only a pass too short for a step is refused."""
    message = str(exc)
    if bad is None:
        assert "at least one" in message and "start_m" in message, f"valid keywords {kwargs} were refused: {message!r}"
        event("refused: valid keywords with no step left in the pass")
        return
    assert bad in message, f"{type(exc).__name__} does not name {bad} = {kwargs[bad]!r}: {message!r}"
    event(f"refused: {type(exc).__name__} naming {bad}")  # pytest --hypothesis-show-statistics


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"speed_kmh": 5e-324}, "speed_kmh"),  # OverflowError: 0 m/s, an infinite pass
        ({"speed_kmh": 1e154, "allow_supercritical": True}, "speed_kmh"),  # OverflowError in the uplift force
        ({"speed_kmh": 300.0, "dt_s": 1e3}, "dt_s"),  # no step in the pass
        ({"speed_kmh": 300.0, "start_m": 599.99}, "start_m"),  # no step in the pass
        ({"speed_kmh": 300.0, "n_pantographs": 10**9}, "n_pantographs"),  # MemoryError
        ({"speed_kmh": 300.0, "cutoff_hz": True}, "cutoff_hz"),  # taken as 1 Hz
        ({"speed_kmh": 300.0, "model": "exact", "cutoff_hz": -1.0}, "cutoff_hz"),  # ignored by the exact model
        ({"speed_kmh": 300.0, "record": "no"}, "record"),  # counted as true
        ({"speed_kmh": 300.0, "spacing_m": None}, "spacing_m"),  # ignored with one pantograph
        ({"speed_kmh": 300.0, "start_m": True}, "start_m"),  # taken as 1 m
        ({"speed_kmh": 10**400}, "speed_kmh"),  # OverflowError converting the int
    ],
)
def test_simulator_keywords_the_search_found_are_refused(kwargs, name):
    speed = kwargs.pop("speed_kmh")
    with pytest.raises(ValueError, match=name):
        Simulator("en50318-2002", "en50318-2002", speed, **kwargs)


@_fuzz_settings(150)
@given(_simulator_keywords(tuple(_KEYWORDS)))
def test_simulator_keywords_are_refused_clearly_or_give_finite_steps(case):
    kwargs, bad = case
    speed = kwargs.pop("speed_kmh")
    try:
        sim = Simulator("en50318-2002", "en50318-2002", speed, **kwargs)
    except ValueError as exc:  # ConfigError is one, and so is NotANumberError (a TypeError too)
        _assert_refusal(exc, {"speed_kmh": speed, **kwargs}, bad)
        return
    assert bad is None, f"{bad} = {kwargs.get(bad, speed)!r} was accepted"
    assert sim.steps_left >= 1
    event(f"ran: {sim.model}, {sim.n_pantographs} pantograph(s)")
    n_steps = min(3, sim.steps_left)
    force = sim.step(0.0, n_steps)
    assert force.shape == (sim.n_pantographs,) and np.all(np.isfinite(force))
    displacement, velocity = sim.pantograph_state
    assert np.all(np.isfinite(displacement)) and np.all(np.isfinite(velocity))
    if sim.record:
        result = sim.result()
        assert result.contact_force_n.shape == (sim.n_pantographs, n_steps)
        for name in ("time_s", "position_m", "contact_force_n", "head_displacement_m", "support_uplift_m"):
            assert np.all(np.isfinite(getattr(result, name))), name


@_fuzz_settings(50)
@given(
    # simulate has no record or actuator_on; start_m puts the pass's end close (drawn below). A whole
    # pass runs: valid speeds and steps that keep it short (a valid 1e-9 s step would run for minutes).
    _simulator_keywords(
        tuple(k for k in _KEYWORDS if k not in ("record", "actuator_on", "start_m")),
        {"speed_kmh": st.floats(200.0, 430.0), "dt_s": st.sampled_from([None, 5e-4, 1e-3, 2e-3])},
    ),
    st.floats(0.2, 2.0),
)
def test_simulate_keywords_are_refused_clearly_or_give_a_finite_record(case, left_m):
    kwargs, bad = case
    kwargs["start_m"] = 600.0 - left_m  # the leading pantograph starts ``left_m`` before the section's end
    speed = kwargs.pop("speed_kmh")
    try:
        result = simulate("en50318-2002", "en50318-2002", speed, progress=False, **kwargs)
    except ValueError as exc:
        _assert_refusal(exc, {"speed_kmh": speed, **kwargs}, bad)
        return
    assert bad is None, f"{bad} = {kwargs.get(bad, speed)!r} was accepted"
    assert result.contact_force_n.shape[1] >= 1
    event(f"ran: {result.contact_force_n.shape[1]} steps")
    for name in ("time_s", "position_m", "contact_force_n", "head_displacement_m", "support_uplift_m"):
        assert np.all(np.isfinite(getattr(result, name))), name


# ----------------------------------------------------------------------------------------------
# Soak benchmark (pantogym bench --soak): its report, on tiny settings
# ----------------------------------------------------------------------------------------------


def test_soak_report_has_finite_figures():
    from pantogym.studies import soak_vector_env

    report = soak_vector_env("pantogym/Pantograph-v1", 2, episodes=2, samples=2, threads=False, **SHORT)  # no thread launch: CI may be busy
    for key in ("rss_start_mb", "rss_end_mb", "rss_growth_mb", "rss_peak_mb", "rss_slope_mb_per_100_episodes", "traced_start_mb",
                "traced_end_mb", "traced_growth_mb", "traced_peak_mb", "duration_s", "steps_per_s"):  # fmt: skip
        assert math.isfinite(report[key]), key
    assert report["num_envs"] == 2 and report["episodes_per_copy"] == 2
    assert report["steps_per_episode"] == 1234  # en50318-2002 at 350 km/h
    assert report["env_steps"] >= 2 * 2 * 1234
    assert [s["episodes"] for s in report["samples"]] == [1, 2]
    assert report["rss_peak_mb"] >= report["rss_end_mb"] > 0.0
    assert report["top_growth"] and all("where" in g and "kib" in g for g in report["top_growth"])
