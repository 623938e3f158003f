"""pantogym.sweep and ``pantogym sweep``: the parameter space, the two backends giving the same rows,
resuming, retries after a dead worker, error rows.

Runs are short: the EN 50318 catenary cut to 6 spans (statistics over spans 3-4), about 0.05 s a run
once a process has its model and compiled kernel.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import pytest

from pantogym.cli import main
from pantogym.config import ConfigError, Evaluation, Spans, config_hash, load_catenary, load_pantograph
from pantogym.metrics import STATISTIC_KEYS
from pantogym.simulator import simulate
from pantogym.sweep import SweepError, SweepSpec, parse_grid, parse_random, plot_heatmap, sweep
from pantogym.sweep.run import KILL_ONCE_ENV, build_basis, install_basis
from pantogym.sweep.table import RunLog

TENSION = "catenary.contact_wire.tension_n"
GRID = {TENSION: [18000.0, 22000.0], "speed_kmh": [250.0, 300.0]}
TWO = {"n_pantographs": 2, "spacing_m": 100.0}  # the trailing pantograph passes the evaluation spans too

# One pytest-xdist worker runs the Ray tests of this module and tests/test_scaling.py (make test:
# --dist loadgroup): two local Ray instances at once would share the machine's two cores and its ports.
pytestmark = pytest.mark.xdist_group("ray")


def short_catenary():
    base = load_catenary("en50318-2002")
    return dataclasses.replace(base, spans=Spans(count=6, length_m=60.0), evaluation=Evaluation(first_span=3, last_span=4))


def stable(rows: list[dict]) -> list[dict]:
    """Rows without their wall times, the one column that differs between two runs of the same sweep."""
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[dict]:
    """The rows of the small sweep run in this process."""
    result = sweep(tmp_path_factory.mktemp("reference"), grid=GRID, catenary=short_catenary(), **TWO)
    assert (result.ran, result.reused, result.failed) == (4, 0, 0)
    return result.rows


# ----------------------------------------------------------------------------------------------
# The spec
# ----------------------------------------------------------------------------------------------


def test_dotted_paths_give_the_config_built_by_hand() -> None:
    grid = {
        TENSION: [21000.0],
        "catenary.droppers.stiffness_n_per_m": [50000],  # an int for a float field: converted as the loader does
        "catenary.messenger_support.rigid": [False],
        "pantograph.uplift.static_force_n": [90.0],
        "pantograph.masses[1].damping_n_s_per_m": [12.5],
    }
    spec = SweepSpec(grid, catenary=short_catenary(), speed_kmh=300)
    job = spec.job(spec.points[0])
    base, pan = short_catenary(), load_pantograph("en50318-2002")
    by_hand = dataclasses.replace(
        base,
        contact_wire=dataclasses.replace(base.contact_wire, tension_n=21000.0),
        droppers=dataclasses.replace(base.droppers, stiffness_n_per_m=50000.0),
        messenger_support=dataclasses.replace(base.messenger_support, rigid=False),
    )
    masses = list(pan.masses)
    masses[1] = dataclasses.replace(masses[1], damping_n_s_per_m=12.5)
    pan_by_hand = dataclasses.replace(pan, uplift=dataclasses.replace(pan.uplift, static_force_n=90.0), masses=tuple(masses))
    assert config_hash(job.catenary) == config_hash(by_hand) and config_hash(job.pantograph) == config_hash(pan_by_hand)
    assert isinstance(job.catenary.droppers.stiffness_n_per_m, float)
    assert "contact_wire.tension_n = 21000.0" in job.catenary.source  # messages about it name the overrides
    assert job.speed_kmh == 300.0 and job.model == "modal" and job.seed is None  # no disturbances: no seed
    assert spec.points[0].parameters[TENSION] == 21000.0 and list(spec.parameter_names[-5:]) == list(grid)


def test_command_line_values() -> None:
    assert parse_grid("speed_kmh=250:350:25") == ("speed_kmh", [250.0, 275.0, 300.0, 325.0, 350.0])
    assert parse_grid(f"{TENSION}=18000,21000") == (TENSION, [18000.0, 21000.0])
    assert parse_grid("catenary.spans.count=4,6") == ("catenary.spans.count", [4, 6])
    assert parse_grid("catenary.spans.length_m=55,60") == ("catenary.spans.length_m", [55.0, 60.0])
    assert parse_grid("catenary.messenger_support.rigid=true,False") == ("catenary.messenger_support.rigid", [True, False])
    assert parse_grid("model=modal,exact") == ("model", ["modal", "exact"])
    assert parse_random("catenary.spans.count=4:8") == ("catenary.spans.count", (4, 8))


def test_random_sample_is_seeded_and_crossed_with_the_grid() -> None:
    def spec(seed: int) -> SweepSpec:
        random = {TENSION: (18000.0, 24000.0), "catenary.spans.count": (5, 7)}
        return SweepSpec({"speed_kmh": [250.0, 300.0]}, random, samples=3, sample_seed=seed, catenary=short_catenary())

    a, b, c = spec(7), spec(7), spec(8)
    assert [p.run_id for p in a.points] == [p.run_id for p in b.points] != [p.run_id for p in c.points]
    assert len(a.points) == 6
    for p in a.points:
        assert 18000.0 <= p.parameters[TENSION] <= 24000.0 and p.parameters["catenary.spans.count"] in (5, 6, 7)
        assert isinstance(p.parameters["catenary.spans.count"], int)
    slow, fast = a.points[:3], a.points[3:]  # each speed meets the same three samples
    assert [p.parameters[TENSION] for p in slow] == [p.parameters[TENSION] for p in fast]


@pytest.mark.parametrize(
    ("grid", "kwargs", "expected"),
    [
        ({"catenary.contact_wire.tensio": [1.0]}, {}, ["catenary.contact_wire.tensio", "'tensio' is not a field", "tension_n"]),
        ({"catenry.contact_wire.tension_n": [1.0]}, {}, ["catenry.contact_wire.tension_n: unknown parameter", "speed_kmh"]),
        ({"catenary.contact_wire": [1.0]}, {}, ["is a table, not a value", "tension_n"]),
        ({"catenary.contact_wire.tension_n.x": [1.0]}, {}, ["catenary.contact_wire.tension_n is a value"]),
        ({"pantograph.masses.mass_kg": [1.0]}, {}, ["pantograph.masses is a list of tables", "masses[0]"]),
        ({"catenary.name": ["x"]}, {}, ["'name' is not a field"]),
        ({TENSION: ["a lot"]}, {}, [TENSION, "expected a number", "'a lot'"]),
        ({"catenary.spans.count": [4.5]}, {}, ["catenary.spans.count", "expected an integer"]),
        ({"speed_kmh": [math.nan]}, {}, ["speed_kmh", "finite"]),
        ({"speed_kmh": [250, 250.0]}, {}, ["speed_kmh", "250.0 given more than once"]),
        ({"model": ["fast"]}, {}, ["model", "'modal', 'exact'"]),
        ({"seed": [1, 2]}, {}, ["seed", "ideal line"]),
        ({"catenary": ["no-such-line"]}, {}, ["unknown catenary config 'no-such-line'"]),
        ({TENSION: [20000.0]}, {"speed_kmh": None}, ["speed_kmh: give a speed"]),
    ],
)
def test_bad_paths_and_values_are_named(grid: dict, kwargs: dict, expected: list[str]) -> None:
    with pytest.raises(SweepError) as error:
        SweepSpec(grid, **({"speed_kmh": 300.0} | kwargs))
    for text in expected:
        assert text in str(error.value)


def test_an_optional_table_is_swept_where_the_config_has_it() -> None:
    spec = SweepSpec({"catenary.stitch.tension_n": [3000.0, -1.0]}, catenary="re330", speed_kmh=300.0)
    job = spec.job(spec.points[0])
    assert job.catenary.stitch.tension_n == 3000.0 and job.catenary.stitch.length_m == load_catenary("re330").stitch.length_m
    with pytest.raises(ConfigError, match="catenary.stitch.tension_n: must be > 0, got -1.0"):
        spec.job(spec.points[1])
    spec = SweepSpec({"catenary.stitch.tension_n": [3000.0]}, speed_kmh=300.0)  # en50318-2002: no stitch wire
    with pytest.raises(SweepError, match=r"catenary.stitch.tension_n: the config has no \[stitch\] table"):
        spec.job(spec.points[0])


def test_structure_and_rule_errors_of_a_point() -> None:
    spec = SweepSpec({"pantograph.masses[7].mass_kg": [1.0]}, speed_kmh=300.0)
    with pytest.raises(SweepError, match=r"pantograph.masses\[7\].mass_kg: index 7: the config has 2 entries"):
        spec.job(spec.points[0])
    spec = SweepSpec({TENSION: [-1.0], "catenary.evaluation.last_span": [12]}, speed_kmh=300.0)
    with pytest.raises(ConfigError, match=f"{TENSION}: must be > 0, got -1.0"):
        spec.job(spec.points[0])
    spec = SweepSpec({"catenary.evaluation.last_span": [12]}, speed_kmh=300.0)
    with pytest.raises(ConfigError, match="with catenary.evaluation.last_span = 12: evaluation.first_span/last_span"):
        spec.job(spec.points[0])
    with pytest.raises(SweepError, match="its values are lists"):
        parse_grid("catenary.droppers.positions_m=1,2")
    with pytest.raises(SweepError, match="'x' is not a number"):
        parse_grid("speed_kmh=250:x:25")


# ----------------------------------------------------------------------------------------------
# Running
# ----------------------------------------------------------------------------------------------


def test_the_table_holds_every_run_and_pantograph(reference: list[dict]) -> None:
    assert len(reference) == 8 and [r["index"] for r in reference] == [0, 0, 1, 1, 2, 2, 3, 3]
    assert [r["pantograph_index"] for r in reference] == [0, 1] * 4
    assert {(r[TENSION], r["speed_kmh"]) for r in reference} == {(t, v) for t in GRID[TENSION] for v in GRID["speed_kmh"]}
    for r in reference:
        assert r["status"] == "ok" and r["error"] is None and r["catenary"] == "en50318-2002" and r["n_pantographs"] == 2
        assert all(math.isfinite(r[k]) for k in STATISTIC_KEYS) and 50.0 < r["fm"] < 200.0 and r["wall_s"] > 0.0
    # the numbers are simulate's, on the config built by hand
    short = short_catenary()
    by_hand = dataclasses.replace(short, contact_wire=dataclasses.replace(short.contact_wire, tension_n=18000.0))
    stats = simulate(by_hand, "en50318-2002", 300.0, n_pantographs=2, spacing_m=100.0, progress=False).statistics()
    rows = [r for r in reference if r[TENSION] == 18000.0 and r["speed_kmh"] == 300.0]
    assert [{k: r[k] for k in STATISTIC_KEYS} for r in rows] == [{k: s[k] for k in STATISTIC_KEYS} for s in stats]


def test_local_workers_give_the_same_rows(reference: list[dict], tmp_path: Path) -> None:
    result = sweep(tmp_path, grid=GRID, catenary=short_catenary(), workers=2, **TWO)
    assert stable(result.rows) == stable(reference)
    with (tmp_path / "sweep.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 8 and table[0]["error"] == "" and float(table[3]["sigma"]) == reference[3]["sigma"]
    if any(p.suffix == ".parquet" for p in result.files):
        import pyarrow.parquet

        assert stable(pyarrow.parquet.read_table(tmp_path / "sweep.parquet").to_pylist()) == stable(reference)


def test_an_interrupted_sweep_resumes_without_rerunning(reference: list[dict], tmp_path: Path) -> None:
    class Stop(Exception):
        pass

    done: list[str] = []

    def stop_after_two(record: dict) -> None:
        done.append(record["run_id"])
        if len(done) == 2:
            raise Stop

    with pytest.raises(Stop):
        sweep(tmp_path, grid=GRID, catenary=short_catenary(), progress=stop_after_two, **TWO)
    first = RunLog(tmp_path / "runs.jsonl").read()
    assert list(first) == done and not (tmp_path / "sweep.csv").exists()
    with (tmp_path / "runs.jsonl").open("a") as fh:
        fh.write('{"run_id": "cut-short", "stat')  # a stop in the middle of writing a record
    resumed: list[str] = []
    result = sweep(tmp_path, grid=GRID, catenary=short_catenary(), progress=lambda r: resumed.append(r["run_id"]), **TWO)
    assert (result.ran, result.reused) == (2, 2) and not set(resumed) & set(done)
    assert stable(result.rows) == stable(reference)
    for r in result.rows:  # the finished runs' records were kept, wall times and all
        if r["run_id"] in first:
            assert r["wall_s"] == first[r["run_id"]]["wall_s"]
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert sorted(json.loads(line)["run_id"] for line in lines) == sorted({r["run_id"] for r in reference})
    again = sweep(tmp_path, grid=GRID, catenary=short_catenary(), **TWO)
    assert (again.ran, again.reused) == (0, 4) and stable(again.rows) == stable(reference)


def test_failing_points_are_error_rows(tmp_path: Path) -> None:
    # 450 km/h is above this wire's wave speed (sqrt(20 kN / 1.35 kg/m) = 438 km/h); a negative tension breaks its rule
    result = sweep(tmp_path, grid={TENSION: [20000.0, -1.0], "speed_kmh": [250.0, 450.0]}, catenary=short_catenary())
    assert [r["status"] for r in result.rows] == ["ok", "error", "error", "error"] and result.failed == 3
    ok, fast, negative = result.rows[0], result.rows[1], result.rows[2:]
    assert ok["error"] is None and math.isfinite(ok["sigma"])
    assert "wave speed" in fast["error"] and fast["error"].startswith("ValueError")
    for r in negative:
        assert r["error"] == f"ConfigError: sweep: {TENSION}: must be > 0, got -1.0"
    for r in result.rows[1:]:
        assert r["pantograph_index"] is None and all(r[k] is None for k in STATISTIC_KEYS)
    with (tmp_path / "sweep.csv").open() as fh:
        assert [row["sigma"] == "" for row in csv.DictReader(fh)] == [False, True, True, True]


def test_disturbance_seeds_and_fields(tmp_path: Path) -> None:
    grid = {"seed": [1, 2], "disturbances.irregularity.rms_m": [0.0, 0.005]}
    rows = sweep(tmp_path, grid=grid, catenary=short_catenary(), disturbances="nominal", speed_kmh=300.0).rows
    assert [(r["seed"], r["disturbances.irregularity.rms_m"]) for r in rows] == [(1, 0.0), (1, 0.005), (2, 0.0), (2, 0.005)]
    assert {r["status"] for r in rows} == {"ok"} and len({r["sigma"] for r in rows}) == 4 and rows[0]["disturbances"] == "nominal"


def test_a_local_worker_killed_mid_run_is_replaced(reference: list[dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = SweepSpec(GRID, catenary=short_catenary(), **TWO)
    marker = tmp_path / "killed"
    monkeypatch.setenv(KILL_ONCE_ENV, f"{spec.points[1].run_id}:{marker}")  # spawned workers inherit it
    result = sweep(tmp_path / "out", grid=GRID, catenary=short_catenary(), workers=2, **TWO)
    assert marker.exists() and stable(result.rows) == stable(reference)


def test_heatmap_cells_hold_the_statistic(reference: list[dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    saved: list[Figure] = []
    savefig = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda fig, *a, **k: (saved.append(fig), savefig(fig, *a, **k))[1])
    path = plot_heatmap(reference, "speed_kmh", TENSION, tmp_path / "map.png", statistic="sigma", pantograph_index=1)
    assert Path(path).stat().st_size > 0
    image = saved[0].axes[0].images[0].get_array()
    for r in reference:
        if r["pantograph_index"] == 1:
            i, j = GRID[TENSION].index(r[TENSION]), GRID["speed_kmh"].index(r["speed_kmh"])
            assert image[i, j] == r["sigma"]
    with pytest.raises(ValueError, match="'spans' is not a column"):
        plot_heatmap(reference, "speed_kmh", "spans", tmp_path / "x.png")
    with pytest.raises(ValueError, match="statistic must be one of"):
        plot_heatmap(reference, "speed_kmh", TENSION, tmp_path / "x.png", statistic="rms")


def test_cli_sweep(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    short = ["--grid", "catenary.spans.count=6", "--grid", "catenary.evaluation.first_span=3", "--grid", "catenary.evaluation.last_span=4"]
    argv = ["sweep", *short, "--grid", "speed_kmh=250:300:50", "--grid", f"{TENSION}=18000,22000", "--out", str(tmp_path)]
    assert main([*argv, "--heatmap", "speed_kmh", TENSION]) == 0
    out = capsys.readouterr().out
    assert "4 runs: 4 run now, 0 found done" in out and (tmp_path / "sweep.csv").exists()
    assert (tmp_path / f"heatmap-sigma-speed_kmh-{TENSION}.png").exists()
    assert main([*argv, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    for bad, message in (
        (["--grid", "catenary.contact_wire.tensio=1"], "'tensio' is not a field of catenary.contact_wire (Wire); its fields"),
        (["--grid", "speed_kmh=fast"], "speed_kmh: 'fast' is not a number"),
        (["--random", "model=1:2", "--samples", "2", "--speed", "300"], "a random sample needs a number parameter"),
        (["--grid", "speed_kmh=300", "--heatmap", "speed_kmh", "seed"], "--heatmap seed: not a varied parameter of this sweep"),
        (["--grid", "speed_kmh=300", "--grid", "speed_kmh=250"], "--grid speed_kmh: given twice"),
        (["--grid", "controller=none,pid", "--speed", "300"], "controller 'pid': neither 'passive', a policy directory"),
        (["--grid", "actuator=head-fast", "--speed", "300"], "actuator: varies the actuator, but there is no controller"),
    ):
        assert main(["sweep", *bad, "--out", str(tmp_path / "bad")]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "bad" / "runs.jsonl").exists()


def test_shipped_model_files_spare_a_worker_the_build(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What the Ray backend sends a worker is what its cache needs: with the files installed, a run
    on an empty cache builds nothing."""
    import pantogym.catenary.modal as modal
    import pantogym.catenary.model as model

    config = dataclasses.replace(short_catenary(), droppers=dataclasses.replace(short_catenary().droppers, stiffness_n_per_m=90000.0))
    basis = build_basis(config, "modal")
    assert sorted(name.split("-")[0] for name in basis.files) == ["catenary", "modal"]
    monkeypatch.setenv("PANTOGYM_CACHE_DIR", str(tmp_path / "node"))
    install_basis(basis)

    def no_build(*args, **kwargs):
        raise AssertionError("built although the files were shipped")

    monkeypatch.setattr(model, "_build", no_build)
    monkeypatch.setattr(modal, "_reduce", no_build)
    assert simulate(config, "en50318-2002", 300.0, progress=False).statistics()[0]["sigma"] > 0.0
    assert build_basis(dataclasses.replace(config, presag=dataclasses.replace(config.presag, mid_span_m=5.0)), "modal").files == {}


# ----------------------------------------------------------------------------------------------
# Controllers and dropper layouts
# ----------------------------------------------------------------------------------------------

CONTROLLED = {"speed_kmh": 300.0, "seed": 3}  # the ideal line: the seed draws the sensor noise


@pytest.fixture(scope="module")
def controlled_rows(tmp_path_factory) -> list[dict]:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("control")
    grid = {"controller": [None, "passive", "ppo-default"]}
    return sweep(tmp_path_factory.mktemp("controlled"), grid=grid, catenary=short_catenary(), **CONTROLLED).rows


def test_a_controller_runs_an_env_episode(controlled_rows: list[dict]) -> None:
    from pantogym.comparison import run_episode
    from pantogym.controllers import SB3Policy
    from pantogym.envs.pantograph_env import PantographEnv

    none, passive, policy = controlled_rows
    assert [r["status"] for r in controlled_rows] == ["ok"] * 3
    # no controller: the simulator's run, without actuator, seed or control figures
    assert (none["controller"], none["actuator"], none["seed"], none["rms_actuator_n"], none["terminated"]) == (None,) * 5
    # passive: the actuator is there but still; the line is the simulator's (no disturbances: none drawn)
    assert (passive["actuator"], passive["seed"], passive["rms_actuator_n"], passive["terminated"]) == ("frame-20ms", 3, 0.0, False)
    for key in STATISTIC_KEYS:
        assert passive[key] == pytest.approx(none[key], rel=1e-12, abs=1e-9), key
    # the policy: the episode built by hand gives the row's numbers
    env = PantographEnv(short_catenary(), "en50318-2002", 300.0, disturbances=None)
    by_hand = run_episode(env, lambda plant: SB3Policy.load(plant, "ppo-default"), 3).statistics[0]
    assert {k: policy[k] for k in (*STATISTIC_KEYS, "rms_actuator_n")} == {k: by_hand[k] for k in (*STATISTIC_KEYS, "rms_actuator_n")}
    assert policy["rms_actuator_n"] > 1.0 and policy["sigma"] != passive["sigma"]


def test_controller_errors_are_named(tmp_path: Path) -> None:
    with pytest.raises(SweepError, match="controller 'pid': neither 'passive', a policy directory"):
        SweepSpec({"controller": ["passive", "pid"]}, speed_kmh=300.0)
    with pytest.raises(SweepError, match="cannot import module 'no_such_module'"):
        SweepSpec(speed_kmh=300.0, controller="no_such_module:factory")
    with pytest.raises(SweepError, match="actuator: varies the actuator, but there is no controller"):
        SweepSpec({"actuator": ["frame-20ms", "head-fast"]}, speed_kmh=300.0)
    with pytest.raises(SweepError, match="unknown actuator config 'no-such-actuator'"):
        SweepSpec(speed_kmh=300.0, controller="passive", actuator="no-such-actuator")
    # a policy that cannot drive the point's plant is that run's error, not the sweep's
    pytest.importorskip("stable_baselines3")
    rows = sweep(tmp_path, catenary=short_catenary(), speed_kmh=300.0, n_pantographs=2, spacing_m=100.0, controller="ppo-default").rows
    assert rows[0]["status"] == "error" and "ppo-default" in rows[0]["error"]


def test_runs_without_a_controller_keep_their_run_ids() -> None:
    """A sweep from before the controller axis finds its runs done: their ids leave the empty
    controller columns out, and only those."""
    plain = SweepSpec(GRID, catenary=short_catenary(), **TWO).points[0]
    beside = SweepSpec({"controller": [None, "passive"], **GRID}, catenary=short_catenary(), **TWO).points
    assert beside[0].run_id == plain.run_id and beside[len(beside) // 2].run_id != plain.run_id


def test_droppers_per_span_lay_out_an_even_span(tmp_path: Path) -> None:
    short = short_catenary()
    five = short.with_evenly_spaced_droppers(5)
    for span in range(short.spans.count):
        design, even = short.dropper_positions_in_span_m(span), five.dropper_positions_in_span_m(span)
        assert (even[0], even[-1]) == (design[0], design[-1]) and len(even) == 5
        assert [b - a for a, b in zip(even, even[1:])] == pytest.approx([(design[-1] - design[0]) / 4] * 4, abs=1e-12)
    with pytest.raises(ConfigError, match="droppers per span: expected an integer >= 2"):
        short.with_evenly_spaced_droppers(1)
    name = "catenary.droppers.per_span"
    result = sweep(tmp_path, grid={name: [1, 5, 13]}, catenary=short, speed_kmh=300.0)
    bad, ok5, ok13 = result.rows
    assert bad["status"] == "error" and "expected an integer >= 2 (a first and a last dropper), got 1" in bad["error"]
    stats = simulate(five, "en50318-2002", 300.0, progress=False).statistics()[0]
    assert {k: ok5[k] for k in STATISTIC_KEYS} == {k: stats[k] for k in STATISTIC_KEYS}
    assert ok13["status"] == "ok" and ok13["sigma"] != ok5["sigma"]
    assert parse_grid(f"{name}=5,9") == (name, [5, 9])
    with pytest.raises(SweepError, match=f"{name}: expected an integer"):
        SweepSpec({name: [6.5]}, speed_kmh=300.0)


# ----------------------------------------------------------------------------------------------
# Ray
# ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ray_workers(tmp_path_factory):
    """A local Ray instance whose workers have a model cache of their own, as a cluster node's disk
    is its own: the sweep must ship them what they need. Yields that cache folder."""
    ray = pytest.importorskip("ray")
    cache = tmp_path_factory.mktemp("ray-worker-cache")
    ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": {"PANTOGYM_CACHE_DIR": str(cache)}})
    yield cache
    ray.shutdown()


def test_ray_gives_the_same_rows(ray_workers: Path, reference: list[dict], tmp_path: Path) -> None:
    result = sweep(tmp_path, grid=GRID, catenary=short_catenary(), backend="ray", **TWO)
    assert stable(result.rows) == stable(reference)
    # the model files each distinct catenary needs came through the object store into the workers' own cache
    assert len(list(ray_workers.glob("catenary-*.npz"))) == 2 and len(list(ray_workers.glob("modal-*.npz"))) == 2


def test_ray_runs_controllers_as_locally(ray_workers: Path, controlled_rows: list[dict], tmp_path: Path) -> None:
    """A policy outside the package, in a directory of the driver's, reaches the workers with the job."""
    import shutil

    from pantogym.controllers.policy import policy_directory

    copy = tmp_path / "my-policy"
    shutil.copytree(policy_directory("ppo-default"), copy)
    grid = {"controller": ["passive", str(copy)]}
    result = sweep(tmp_path / "out", grid=grid, catenary=short_catenary(), backend="ray", **CONTROLLED)

    def outcome(row: dict) -> dict:  # what the run found, without where the sweep put it or how the policy was named
        return {k: v for k, v in row.items() if k not in ("index", "run_id", "controller", "wall_s")}

    assert stable(result.rows)[0] == stable(controlled_rows)[1] | {"index": 0}
    assert outcome(result.rows[1]) == outcome(controlled_rows[2])


def test_ray_retries_a_run_whose_worker_died(ray_workers: Path, reference: list[dict], tmp_path: Path) -> None:
    spec = SweepSpec(GRID, catenary=short_catenary(), **TWO)
    marker = tmp_path / "killed"
    env = {KILL_ONCE_ENV: f"{spec.points[2].run_id}:{marker}", "PANTOGYM_CACHE_DIR": str(ray_workers)}
    result = sweep(tmp_path / "out", grid=GRID, catenary=short_catenary(), backend="ray", runtime_env={"env_vars": env}, **TWO)
    assert marker.exists() and stable(result.rows) == stable(reference)
