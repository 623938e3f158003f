"""The documentation cannot rot: every ```python block of README.md and docs/*.md runs, and every
figure of pantogym.plotting holds only the data it should.

Each file's blocks run in order in one namespace, in a temporary working directory (nothing is
written to the repository), with matplotlib's Agg backend. A block that is not meant to run must
not use the python fence (use text, toml or bash).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

import pantogym

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pantogym import plotting  # noqa: E402

# extras a block may need; without one installed, that file's blocks are skipped, not failed
OPTIONAL_MODULES = ("torch", "stable_baselines3", "control", "ray", "tree")  # tree: dm-tree, one of RLlib's dependencies

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```[ \t]*(\S*)[^\n]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def fenced_blocks(path: Path) -> list[tuple[str, int, str]]:
    """(language, line of the block's first code line, code) of every fenced block of a Markdown file."""
    text = path.read_text()
    return [(m.group(1), text.count("\n", 0, m.start(2)) + 1, m.group(2)) for m in FENCE.finditer(text)]


def python_blocks(path: Path) -> list[tuple[int, str]]:
    return [(line, code) for language, line, code in fenced_blocks(path) if language == "python"]


def test_the_docs_exist_and_hold_examples() -> None:
    names = {p.name for p in DOC_FILES}
    pages = ("index", "model", "validation", "environments", "controllers", "rl", "performance", "configs", "api")
    assert {"README.md", *(f"{page}.md" for page in pages)} <= names
    assert sum(len(python_blocks(p)) for p in DOC_FILES) >= 20


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_block_hides_python_under_another_fence(path: Path) -> None:
    """Python examples use the python fence, so that they run here; no unnamed or look-alike fences."""
    for language, line, _ in fenced_blocks(path):
        assert language in ("python", "bash", "text", "toml"), f"{path.name}:{line}: fence {language!r}"


@pytest.mark.filterwarnings("ignore:.*Pantograph-v0 is out of date:DeprecationWarning")  # environments.md makes v0 on purpose
@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_python_blocks_run(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = python_blocks(path)
    if not blocks:
        pytest.skip(f"{path.name} has no python blocks")
    monkeypatch.chdir(tmp_path)
    environ = dict(os.environ)  # a block may set variables (e.g. PANTOGYM_CONFIG_DIR)
    namespace: dict = {"__name__": f"docs.{path.stem}"}
    try:
        for line, code in blocks:
            # padded so that a traceback names the Markdown file and its line
            exec(compile("\n" * (line - 1) + code, str(path), "exec"), namespace)
    except ModuleNotFoundError as error:
        if error.name not in OPTIONAL_MODULES:
            raise
        pytest.skip(f"{path.name} needs {error.name} (an optional extra)")
    finally:
        os.environ.clear()
        os.environ.update(environ)
        plt.close("all")


def test_readme_is_a_five_minute_read() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) < 250
    quick_start = fenced_blocks(ROOT / "README.md")[0]
    assert quick_start[0] == "bash" and quick_start[2].split() == ["make", "test", "make", "run"]
    assert "make test" in (ROOT / ".ci" / "run").read_text()  # CI runs the README's test command
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", readme):
        if "://" not in target:
            assert (ROOT / target).exists(), f"README links to a missing file: {target}"


# ----------------------------------------------------------------------------------------------
# Figures: every line numeric and finite, no categorical axis, the lines each axes should hold
# ----------------------------------------------------------------------------------------------


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> dict[str, Figure]:
    """Every figure pantogym.plotting closes, by the file name it was saved to (``"closed-<n>"``
    for one that was not saved, such as a rendered frame)."""
    captured: dict[str, Figure] = {}
    savefig, close = Figure.savefig, plt.close

    def record_save(fig, fname, *args, **kwargs):
        captured[os.path.basename(os.fspath(fname))] = fig
        return savefig(fig, fname, *args, **kwargs)

    def record_close(fig=None):
        if isinstance(fig, Figure) and fig not in captured.values():
            captured[f"closed-{len(captured)}"] = fig
        return close(fig)

    monkeypatch.setattr(Figure, "savefig", record_save)
    monkeypatch.setattr(plt, "close", record_close)
    return captured


def data_lines(ax) -> list:
    """The lines drawn in data coordinates (not axhline / axvline)."""
    return [line for line in ax.get_lines() if line.get_transform() == ax.transData]


def check_axes_hold_numbers(fig: Figure) -> None:
    for ax in fig.axes:
        assert ax.xaxis.get_units() is None and ax.yaxis.get_units() is None, f"{ax.get_title()!r}: a categorical axis"
        for line in ax.get_lines():
            for data in (line.get_xdata(), line.get_ydata()):
                values = np.asarray(data)
                assert values.dtype.kind in "fiu", f"{ax.get_title()!r}, {line.get_label()!r}: non-numeric data {values!r}"
                assert values.size and np.all(np.isfinite(values)), f"{ax.get_title()!r}, {line.get_label()!r}: empty or not finite"


def _row(controller: str, catenary: str, speed: float, sigma: float, **changes) -> dict:
    row = {"controller": controller, "catenary": catenary, "speed_kmh": speed, "sigma": sigma, "bound_sigma": 0.6 * sigma,
           "plant": "nominal", "env": "pantogym/Pantograph-v1", "actuator": "frame-20ms", "pantograph": 0,
           "sigma_change_pct": -10.0}  # fmt: skip
    return {**row, **changes}


def _trace(n: int = 400) -> dict:
    x = np.linspace(0.0, 400.0, n)
    return {"position_m": x[None], "contact_force_n": (150.0 + 30.0 * np.sin(x / 9.0))[None], "dt_s": 0.001,
            "evaluation_range_m": (100.0, 300.0)}  # fmt: skip


def synthetic_comparison() -> dict:
    """Two catenaries at two speeds; a policy with rows on benchmark-2015 at 320 km/h only (the
    committed en50318-2002 panel broke on such a controller); rows the sigma figure must leave out
    (dual env, off-design plant); a randomised block; traces of one case."""
    rows = []
    for catenary in ("en50318-2002", "benchmark-2015"):
        for speed in (300.0, 320.0):
            for k, controller in enumerate(("passive", "pid", "lqr")):
                rows.append(_row(controller, catenary, speed, 50.0 - 5.0 * k + speed / 100.0))
    rows.append(_row("rl:policy", "benchmark-2015", 320.0, 20.0))
    rows.append(_row("pid", "benchmark-2015", 320.0, 99.0, env="pantogym/DualPantograph-v1", pantograph=1))
    rows.append(_row("pid", "benchmark-2015", 320.0, 98.0, plant="tension -10 %"))
    plants = [{"speed_kmh": s} for s in (210.0, 260.0, 330.0)]
    for controller, scale in (("passive", 1.0), ("pid", 0.9), ("rl:policy", 0.7)):
        rows.append(_row(controller, "benchmark-2015", 320.0, 40.0 * scale, plant="randomised",
                         episode_sigma=[40.0 * scale, 35.0 * scale, 30.0 * scale], episode_plant=plants))  # fmt: skip
    case = "Pantograph-v1 benchmark-2015 320 km/h frame-20ms"
    traces = {f"{case} {name}": _trace() for name in ("passive", "pid", "lqr", "rl:policy")}
    return {"rows": rows, "cases": {}, "traces": traces}


def test_sigma_vs_speed_panels_hold_only_the_controllers_with_rows_there(figures: dict, tmp_path: Path) -> None:
    comparison = synthetic_comparison()
    paths = plotting.plot_comparison(comparison, tmp_path)
    assert [os.path.basename(p) for p in paths] == ["force_along_track.png", "sigma_vs_speed.png", "randomized_plants.png"]
    fig = figures["sigma_vs_speed.png"]
    check_axes_hold_numbers(fig)
    panels = {ax.get_title(): ax for ax in fig.axes}
    assert set(panels) == {"en50318-2002", "benchmark-2015"}
    for catenary, ax in panels.items():
        mine = [r for r in comparison["rows"] if r["catenary"] == catenary and r["plant"] == "nominal" and "Dual" not in r["env"]]
        expected = list(dict.fromkeys(r["controller"] for r in mine))
        lines = {line.get_label(): line for line in data_lines(ax)}
        assert list(lines) == [*expected, "linear bound"], catenary  # one line per controller with rows here, and the bound
        for controller in expected:
            points = sorted((r["speed_kmh"], r["sigma"]) for r in mine if r["controller"] == controller)
            assert np.allclose(np.column_stack([lines[controller].get_xdata(), lines[controller].get_ydata()]), points)
    assert "rl:policy" not in {line.get_label() for line in data_lines(panels["en50318-2002"])}
    assert 99.0 not in np.concatenate([line.get_ydata() for line in data_lines(panels["benchmark-2015"])])  # dual row left out
    assert 98.0 not in np.concatenate([line.get_ydata() for line in data_lines(panels["benchmark-2015"])])  # off-design left out


def test_comparison_figures_force_and_randomised(figures: dict, tmp_path: Path) -> None:
    comparison = synthetic_comparison()
    plotting.plot_comparison(comparison, tmp_path)
    force = figures["force_along_track.png"]
    check_axes_hold_numbers(force)
    assert len(force.axes) == 3  # one panel per controlled run
    for ax, controller in zip(force.axes, ("pid", "lqr", "rl:policy")):
        assert [line.get_label() for line in data_lines(ax)] == ["passive", controller]
        for line in data_lines(ax):  # only the evaluation section
            assert 100.0 <= line.get_xdata().min() and line.get_xdata().max() <= 300.0
    randomised = figures["randomized_plants.png"]
    check_axes_hold_numbers(randomised)
    (ax,) = randomised.axes
    lines = data_lines(ax)
    assert [line.get_label().split(" ")[0] for line in lines] == ["pid", "rl:policy"]
    for line in lines:
        assert list(line.get_xdata()) == [210.0, 260.0, 330.0]
    assert np.allclose(lines[0].get_ydata(), -10.0) and np.allclose(lines[1].get_ydata(), -30.0)  # % against passive, per plant
    # a controller has one colour in every figure
    sigma_colors = {line.get_label(): line.get_color() for a in figures["sigma_vs_speed.png"].axes for line in data_lines(a)}
    assert sigma_colors["pid"] == lines[0].get_color() and sigma_colors["rl:policy"] == lines[1].get_color()


def test_sigma_vs_speed_with_two_actuators_has_a_panel_per_actuator(figures: dict, tmp_path: Path) -> None:
    rows = [_row(c, "en50318-2002", s, 30.0 + k, actuator=a) for a in ("frame-20ms", "head-fast") for s in (300.0, 320.0)
            for k, c in enumerate(("passive", "pid"))]  # fmt: skip
    plotting.plot_comparison({"rows": rows, "traces": {}}, tmp_path)
    fig = figures["sigma_vs_speed.png"]
    check_axes_hold_numbers(fig)
    assert sorted(ax.get_title() for ax in fig.axes) == ["en50318-2002, frame-20ms", "en50318-2002, head-fast"]
    for ax in fig.axes:
        for line in data_lines(ax):
            assert len(line.get_xdata()) == 2  # one point per speed, not the two actuators mixed


def test_a_comparison_of_passive_alone_writes_no_empty_figure(figures: dict, tmp_path: Path) -> None:
    comparison = {
        "rows": [_row("passive", "en50318-2002", 300.0, 30.0)],
        "traces": {"Pantograph-v1 en50318-2002 300 km/h frame-20ms passive": _trace()},
    }
    paths = plotting.plot_comparison(comparison, tmp_path)
    assert [os.path.basename(p) for p in paths] == ["sigma_vs_speed.png"]
    check_axes_hold_numbers(figures["sigma_vs_speed.png"])


COMMITTED = sorted((ROOT / "agents" / "results").glob("**/comparison.json"))


@pytest.mark.parametrize("path", COMMITTED, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_committed_comparison_figures_hold_only_their_data(path: Path, figures: dict, tmp_path: Path) -> None:
    import json

    comparison = json.loads(path.read_text())
    plotting.plot_comparison(comparison, tmp_path)
    assert "sigma_vs_speed.png" in figures
    for fig in figures.values():
        check_axes_hold_numbers(fig)
    rows = [r for r in comparison["rows"] if r["plant"] == "nominal" and plotting._env_name(r["env"]) == "pantogym/Pantograph"]
    several = len({r["actuator"] for r in rows}) > 1
    for ax in figures["sigma_vs_speed.png"].axes:
        here = [r for r in rows if (f"{r['catenary']}, {r['actuator']}" if several else r["catenary"]) == ax.get_title()]
        assert [line.get_label() for line in data_lines(ax)] == [*dict.fromkeys(r["controller"] for r in here), "linear bound"]


def test_plot_result_holds_the_force_of_each_pantograph_and_the_section_supports(figures: dict, tmp_path: Path) -> None:
    result = pantogym.simulate("en50318-2002", "en50318-2002", speed_kmh=250, n_pantographs=2, spacing_m=200)
    plotting.plot_result(result, tmp_path / "result.png")
    fig = figures["result.png"]
    check_axes_hold_numbers(fig)
    assert len(fig.axes) == 3
    start, end = result.evaluation_range_m
    for p, ax in enumerate(fig.axes[:2]):
        lines = data_lines(ax)
        assert [line.get_label() for line in lines] == ["raw", "0-20 Hz"]
        assert np.array_equal(lines[0].get_xdata(), result.position_m[p])
        assert np.array_equal(lines[0].get_ydata(), result.contact_force_n[p])
        assert len(ax.get_lines()) - len(lines) == len(result.support_x_m)  # a vertical line per support
    inside = [x for x in result.support_x_m if start - 1e-6 <= x <= end + 1e-6]
    assert len(data_lines(fig.axes[2])) == len(inside) > 0


def test_plot_elasticity_and_learning_curve(figures: dict, tmp_path: Path) -> None:
    x = np.linspace(0.0, 60.0, 121)
    plotting.plot_elasticity(x, 0.3 + 0.1 * np.sin(x / 10.0), np.array([0.0, 60.0]), "span", tmp_path / "elasticity.png")
    fig = figures["elasticity.png"]
    check_axes_hold_numbers(fig)
    (ax,) = fig.axes
    assert len(data_lines(ax)) == 1 and len(ax.get_lines()) == 3
    curve = [{"timesteps": t, "wall_s": 0.1 * t, "return": -100.0 + t / 100.0, "sigma": 50.0 - t / 1000.0} for t in (0, 2000, 4000)]
    plotting.plot_learning_curve(curve, 50.5, "PPO", tmp_path / "curve.png")
    fig = figures["curve.png"]
    check_axes_hold_numbers(fig)
    returns, sigma = fig.axes
    assert list(data_lines(returns)[0].get_ydata()) == [row["return"] for row in curve]
    assert [line.get_label() for line in data_lines(sigma)] == ["policy"] and len(sigma.get_lines()) == 2  # and the passive line


def test_render_frame_holds_the_wire_the_heads_and_the_force(figures: dict) -> None:
    sim = pantogym.Simulator("en50318-2002", "en50318-2002", 300.0, n_pantographs=2, spacing_m=30.0)
    sim.step(0.0, 300)
    frame = plotting.render_frame(sim, 120.0)
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    (fig,) = figures.values()
    check_axes_hold_numbers(fig)
    wire, force = fig.axes
    assert [line.get_label() for line in data_lines(wire)] == ["contact wire", "pantograph head"]
    assert len(data_lines(wire)[1].get_xdata()) == 2  # a marker per head
    assert [line.get_label() for line in data_lines(force)] == ["pantograph 0", "pantograph 1"]
