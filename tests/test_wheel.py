"""pantogym as a user installs it: the wheel and the sdist built with the standard front end
(``python -m build``), the wheel installed non-editable with the ``rl`` extra alone into a fresh
virtual environment, and used from a folder outside the checkout with ``PYTHONPATH`` unset.

The environment is set up once for the module (about a minute: torch's CPU build first, as the
Makefile does, then the wheel; pip's cache is reused), then each test checks one use in it. The
numba kernels compile in that venv on first use (it has no cache): the first episodes pay for it.
Each part's time is printed at the end of the module. The last test checks that ``[control]``
alone and ``[plot]`` alone are enough for what they enable, in this suite's environment with the
packages they do not bring made to fail on import.

The build runs on a copy of the source tree (so nothing is written into the checkout, and other
edits going on there do not race the build), without build isolation when this interpreter has
the backend (``setuptools>=77``, in the ``test`` extra): no network, and the backend the suite is
tested with; otherwise in build's own isolated environment.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import shutil
import subprocess
import sys
import tarfile
import time
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

import pantogym
from pantogym.config import CONFIG_KINDS
from pantogym.envs import ENV_IDS
from pantogym.metrics import STATISTIC_KEYS
from pantogym.validation import ACCEPTED_RANGES

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
TORCH = "torch==2.13.0"  # the CPU build: a bare torch requirement would pull a multi-GB CUDA one
COPY_IGNORE = shutil.ignore_patterns(
    ".venv", ".git", "__pycache__", "*.egg-info", "build", "dist", ".pytest_cache", ".ruff_cache", ".hypothesis", "site", "runs"
)
POLICY_SUFFIXES = (".json", ".zip", ".pkl")  # the package-data globs of pantogym/policies/
TIMINGS: dict[str, float] = {}  # printed when the module ends


def _shipped_files() -> dict[str, list[str]]:
    """The files the package data must carry, as found in the checkout (relative to pantogym/)."""
    package = ROOT / "pantogym"
    configs = sorted(str(p.relative_to(package)) for p in package.glob("configs/*/*.toml"))
    policies = sorted(
        str(p.relative_to(package))
        for directory in package.glob("policies/*")
        if (directory / "config.json").is_file()
        for p in directory.iterdir()
        if p.suffix in POLICY_SUFFIXES
    )
    return {"configs": configs, "policies": policies}


def _version_at_least(package: str, minimum: str) -> bool:
    from packaging.version import Version  # a dependency of build

    try:
        return Version(importlib.metadata.version(package)) >= Version(minimum)
    except importlib.metadata.PackageNotFoundError:
        return False


@dataclass
class Installed:
    """The fresh venv with ``pantogym[rl]`` installed from the wheel, and how to run in it."""

    venv: Path
    run_dir: Path  # outside the checkout
    env: dict[str, str]
    wheel: Path
    sdist: Path

    @property
    def python(self) -> Path:
        return self.venv / "bin" / "python"

    def run(
        self, args: list[str], *, label: str, extra_env: dict[str, str] | None = None, timeout: float = 600
    ) -> subprocess.CompletedProcess:
        started = time.perf_counter()
        proc = subprocess.run(
            [str(a) for a in args], cwd=self.run_dir, env={**self.env, **(extra_env or {})}, capture_output=True, text=True, timeout=timeout
        )
        TIMINGS[label] = time.perf_counter() - started
        return proc

    def script(self, name: str, code: str, *args: str, label: str, extra_env: dict[str, str] | None = None) -> dict:
        """Run ``code`` with the venv's python from the outside folder; its last stdout line is JSON."""
        path = self.run_dir / f"{name}.py"
        path.write_text(code)
        proc = self.run([self.python, path, *args], label=label, extra_env=extra_env)
        assert proc.returncode == 0, f"{name} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
        return json.loads(proc.stdout.strip().splitlines()[-1])


def _check(proc: subprocess.CompletedProcess, what: str) -> None:
    assert proc.returncode == 0, f"{what} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> Iterator[Installed]:
    started = time.perf_counter()
    base = tmp_path_factory.mktemp("wheel")
    assert not base.resolve().is_relative_to(ROOT), "the test's folders must lie outside the checkout"

    # build: sdist, then the wheel from that sdist (python -m build without --sdist/--wheel does both, in that order)
    source = base / "source"
    shutil.copytree(ROOT, source, symlinks=True, ignore=COPY_IGNORE)
    dist = base / "dist"
    isolation = ["--no-isolation"] if _version_at_least("setuptools", "77") else []  # see the module docstring
    t = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "build", *isolation, "--outdir", str(dist), str(source)], capture_output=True, text=True, timeout=600
    )
    TIMINGS["build sdist + wheel" + (" (no isolation)" if isolation else " (isolated)")] = time.perf_counter() - t
    _check(proc, "python -m build (needs the test extra: pip install -e '.[test]')")
    (wheel,) = dist.glob("pantogym-*.whl")
    (sdist,) = dist.glob("pantogym-*.tar.gz")

    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PANTOGYM_CONFIG_DIR", "NUMBA_CACHE_DIR")
    }
    venv = base / "venv"
    env.update(VIRTUAL_ENV=str(venv), PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}", PANTOGYM_CACHE_DIR=str(base / "model-cache"))
    t = time.perf_counter()
    _check(subprocess.run([sys.executable, "-m", "venv", str(venv)], capture_output=True, text=True, timeout=300), "python -m venv")
    TIMINGS["create venv"] = time.perf_counter() - t
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]  # pip's cache is kept
    t = time.perf_counter()
    _check(subprocess.run([*pip, TORCH], capture_output=True, text=True, timeout=900, env=env, cwd=base), f"pip install {TORCH}")
    TIMINGS[f"pip install {TORCH}"] = time.perf_counter() - t
    t = time.perf_counter()
    _check(
        subprocess.run([*pip, f"{wheel}[rl]"], capture_output=True, text=True, timeout=900, env=env, cwd=base), "pip install <wheel>[rl]"
    )
    TIMINGS["pip install <wheel>[rl]"] = time.perf_counter() - t

    run_dir = base / "outside"
    run_dir.mkdir()
    result = Installed(venv=venv, run_dir=run_dir, env=env, wheel=wheel, sdist=sdist)
    TIMINGS["set-up total"] = time.perf_counter() - started
    yield result

    TIMINGS["module total"] = time.perf_counter() - started
    lines = ["", "test_wheel timings (s):", *(f"  {value:7.1f}  {key}" for key, value in TIMINGS.items())]
    capture = request.config.pluginmanager.getplugin("capturemanager")
    if capture is not None:
        with capture.global_and_fixture_disabled():
            print("\n".join(lines))
    else:
        print("\n".join(lines))
    shutil.rmtree(venv, ignore_errors=True)  # about 1 GB (torch); pytest keeps the rest of its last three runs' folders


def test_wheel_and_sdist_carry_the_package_data(installed: Installed) -> None:
    expected = _shipped_files()
    assert expected["configs"] and expected["policies"]
    assert any(p.startswith("policies/ppo-default/") for p in expected["policies"])
    with zipfile.ZipFile(installed.wheel) as wheel:
        names = set(wheel.namelist())
        metadata = next(n for n in names if n.endswith(".dist-info/METADATA"))
        requires = [
            line.split(":", 1)[1].strip() for line in wheel.read(metadata).decode().splitlines() if line.startswith("Requires-Dist:")
        ]
    for relative in expected["configs"] + expected["policies"] + ["py.typed"]:
        assert f"pantogym/{relative}" in names, f"the wheel lacks pantogym/{relative}"
    assert not any("__pycache__" in n or n.endswith((".nbi", ".nbc", ".pyc")) for n in names)  # no caches of this machine
    assert not any(n.startswith(("agents/", "tests/", "configs/")) for n in names)  # only the package

    from packaging.requirements import Requirement  # a dependency of build

    def extra(name: str) -> set[str]:
        parsed = [Requirement(r) for r in requires]
        return {r.name.lower() for r in parsed if r.marker is not None and r.marker.evaluate({"extra": name})}

    assert extra("none-such") == set()  # the base dependencies carry no marker

    assert extra("rl") == {"torch", "stable-baselines3", "tqdm", "rich"}  # no python-control: a shipped policy loads without it
    assert extra("control") == {"control"} and extra("plot") == {"matplotlib"}

    with tarfile.open(installed.sdist) as sdist:
        members = {m.name.split("/", 1)[1] for m in sdist.getmembers() if "/" in m.name}
    for relative in expected["configs"] + expected["policies"]:
        assert f"pantogym/{relative}" in members, f"the sdist lacks pantogym/{relative}"
    assert {"pyproject.toml", "README.md", "LICENSE", "pantogym/__init__.py"} <= members


EPISODES = """
import json, math, sys, time
import gymnasium as gym
import numpy as np
assert "pantogym" not in sys.modules  # reached through the "pantogym:" prefix only
rows = []
for env_id in sys.argv[1:]:
    started = time.perf_counter()
    env = gym.make("pantogym:" + env_id)
    obs, _ = env.reset(seed=0)
    made = time.perf_counter()
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    steps, total, terminated, truncated = 0, 0.0, False, False
    while not (terminated or truncated) and steps < 100_000:
        obs, reward, terminated, truncated, info = env.step(zero)
        steps += 1
        total += float(reward)
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
    env.close()
    rows.append({"id": env_id, "steps": steps, "terminated": bool(terminated), "truncated": bool(truncated), "return": total,
                 "make_reset_s": made - started, "s": time.perf_counter() - started})
import pantogym
from pantogym.envs import ENV_IDS
print(json.dumps({"rows": rows, "file": pantogym.__file__, "ids": sorted(ENV_IDS)}))
"""


def test_every_id_runs_an_episode_through_the_prefix(installed: Installed) -> None:
    out = installed.script("episodes", EPISODES, *ENV_IDS, label="(a) one zero-action episode of every id")
    assert out["ids"] == sorted(ENV_IDS)
    assert Path(out["file"]).is_relative_to(installed.venv), out["file"]  # the installed copy, not the checkout
    for row in out["rows"]:
        TIMINGS[f"    {row['id']}: {row['steps']} steps"] = row["s"]
        assert row["terminated"] or row["truncated"], row
        assert row["steps"] > 100 and math.isfinite(row["return"]) and row["return"] < 0.0, row
    assert [row["id"] for row in out["rows"]] == list(ENV_IDS)


def test_validate_json_passes_16_of_16(installed: Installed) -> None:
    proc = installed.run([installed.venv / "bin" / "pantogym", "validate", "--json"], label="(b) pantogym validate --json")
    _check(proc, "pantogym validate --json")
    results = json.loads(proc.stdout)
    assert set(results) == {str(speed) for speed in ACCEPTED_RANGES}
    passed = []
    for speed, ranges in ACCEPTED_RANGES.items():
        assert set(results[str(speed)]) == set(STATISTIC_KEYS)
        passed += [ranges[k][0] <= results[str(speed)][k] <= ranges[k][1] for k in STATISTIC_KEYS]
    assert len(passed) == 16 and all(passed), results


POLICY = """
import json, sys, time
import gymnasium as gym
import numpy as np
from pantogym.controllers.policy import SB3Policy

def episode(env, act, seed):
    obs, _ = env.reset(seed=seed)
    total, steps, done = 0.0, 0, False
    while not done:
        action = act(obs)
        assert env.action_space.contains(action), action
        obs, reward, terminated, truncated, _ = env.step(action)
        total, steps, done = total + float(reward), steps + 1, terminated or truncated
    return total, steps

env = gym.make("pantogym:pantogym/Pantograph-v1")
started = time.perf_counter()
passive, _ = episode(env, lambda obs: np.zeros(env.action_space.shape, dtype=env.action_space.dtype), 1000)
passive_s = time.perf_counter() - started
started = time.perf_counter()
policy = SB3Policy.load(env, "ppo-default")
policy.reset()
load_s = time.perf_counter() - started
started = time.perf_counter()
ret, steps = episode(env, policy, 1000)
print(json.dumps({"passive": passive, "return": ret, "steps": steps, "name": policy.name, "control": "control" in sys.modules,
                  "torch": "torch" in sys.modules, "passive_episode_s": passive_s, "load_s": load_s,
                  "policy_episode_s": time.perf_counter() - started}))
"""


def test_shipped_policy_loads_and_acts(installed: Installed) -> None:
    out = installed.script("policy", POLICY, label="(c) SB3Policy.load(env, 'ppo-default') and one episode")
    TIMINGS["    warm passive episode of Pantograph-v1 (numba cached by (a))"] = out["passive_episode_s"]
    TIMINGS["    SB3Policy.load"] = out["load_s"]
    TIMINGS[f"    policy episode, {out['steps']} steps"] = out["policy_episode_s"]
    assert out["name"] == "rl:ppo-default" and out["torch"] and not out["control"]
    assert out["steps"] > 100
    # the policy's weights and normalisation came along: it does far better than passive (about -38 against -242)
    assert out["return"] > 0.5 * out["passive"], out


def test_version_and_configs_commands(installed: Installed, tmp_path: Path) -> None:
    pantogym_bin = installed.venv / "bin" / "pantogym"
    proc = installed.run([pantogym_bin, "--version"], label="(d) pantogym --version")
    _check(proc, "pantogym --version")
    assert proc.stdout == f"pantogym {pantogym.__version__}\n"

    proc = installed.run([pantogym_bin, "configs"], label="(d) pantogym configs")
    _check(proc, "pantogym configs")
    assert "catenary configs" in proc.stdout and "frame-20ms" in proc.stdout and "shipped" in proc.stdout

    user = tmp_path / "my-configs"
    (user / "actuator").mkdir(parents=True)
    shipped = (ROOT / "pantogym" / "configs" / "actuator" / "frame-20ms.toml").read_text()
    (user / "actuator" / "slow-frame.toml").write_text(shipped.replace('description = "', 'description = "my slower frame: ', 1))
    proc = installed.run(
        [pantogym_bin, "configs", "--json"], label="(d) pantogym configs --json, user folder", extra_env={"PANTOGYM_CONFIG_DIR": str(user)}
    )
    _check(proc, "pantogym configs --json")
    data = json.loads(proc.stdout)
    assert [f["source"] for f in data["search_path"]] == ["user", "shipped"]
    assert Path(data["search_path"][1]["dir"]).is_relative_to(installed.venv)  # the shipped configs are the installed ones
    for kind in CONFIG_KINDS:
        names = {e["name"] for e in data["configs"][kind] if e["source"] == "shipped"}
        assert names == {Path(p).stem for p in _shipped_files()["configs"] if p.startswith(f"configs/{kind}/")}
    mine = {e["name"]: e for e in data["configs"]["actuator"]}["slow-frame"]
    assert mine["source"] == "user" and mine["description"].startswith("my slower frame: ")


RESOURCES = """
import importlib.metadata, importlib.util, json, sys
from importlib import resources
root = resources.files("pantogym")
files = sorted(f"{top}/{d.name}/{f.name}" for top in ("configs", "policies") for d in (root / top).iterdir() if d.is_dir()
               for f in d.iterdir() if f.is_file())
try:
    import control  # noqa: F401
    control_imports = True
except ModuleNotFoundError:
    control_imports = False
direct_url = json.loads(importlib.metadata.distribution("pantogym").read_text("direct_url.json") or "{}")
from pantogym.config import shipped_config_dir
from pantogym.controllers.policy import SHIPPED_POLICIES_DIR
print(json.dumps({"files": files, "typed": (root / "py.typed").is_file(), "control": control_imports, "direct_url": direct_url,
                  "spec": importlib.util.find_spec("control") is not None, "configs_dir": str(shipped_config_dir()),
                  "policies_dir": str(SHIPPED_POLICIES_DIR), "version": importlib.metadata.version("pantogym")}))
"""


def test_installed_package_holds_its_data_and_not_control(installed: Installed) -> None:
    out = installed.script("resources", RESOURCES, label="(e) package data through importlib.resources, no python-control")
    expected = _shipped_files()
    assert set(expected["configs"] + expected["policies"]) <= set(out["files"])
    assert out["typed"]
    assert Path(out["configs_dir"]).is_relative_to(installed.venv) and Path(out["policies_dir"]).is_relative_to(installed.venv)
    assert not out["control"] and not out["spec"], "python-control is installed by [rl]: it must not be needed there"
    assert "archive_info" in out["direct_url"] and not out["direct_url"].get("dir_info", {}).get("editable")  # from the wheel, not editable
    assert out["version"] == pantogym.__version__


# Each other extra alone, emulated in this suite's environment (which has them all) by making the packages the extra does not
# bring fail to import, as they do where they are not installed. Checked for real, in fresh venvs with `pip install
# "<wheel>[control]"` and `"<wheel>[plot]"` alone, when this was written; a venv each would add two minutes of numba compiling.
BLOCK = """
import sys
BLOCKED = set(sys.argv[1].split(","))

class Missing:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, Missing())
"""

CONTROL_ALONE = """
import json
import gymnasium as gym
import numpy as np
import pantogym
from pantogym.comparison import operating_point
from pantogym.controllers import LQRController, PIDController, PIDGains, PlantInfo

model = pantogym.design_model()  # Pantograph-v1's plant: benchmark-2015, 320 km/h, frame-20ms
make = lambda **kw: gym.make("pantogym/Pantograph-v1", **kw)
op = operating_point(make, 0)
names = []
for factory, kwargs in ((lambda p: PIDController(p, PIDGains(0.3, 0.0, 0.08, 0.05)), {}),
                        (lambda p: LQRController(p, model, op), {"observation": "pantograph"})):
    env = make(**kwargs)
    controller = factory(PlantInfo.of(env))
    obs, _ = env.reset(seed=1000)
    controller.reset()
    for _ in range(200):
        action = controller(obs)
        assert env.action_space.contains(action) and np.all(np.isfinite(action)), action
        obs, *_ = env.step(action)
    names.append(controller.name)
print(json.dumps({"names": names, "model": type(model.continuous).__name__}))
"""

PLOT_ALONE = """
import json
import gymnasium as gym
import numpy as np

env = gym.make("pantogym:pantogym/Pantograph-v1", render_mode="rgb_array")
env.reset(seed=0)
for _ in range(50):
    env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
frame = env.render()
print(json.dumps({"shape": list(frame.shape), "dtype": str(frame.dtype), "std": float(frame.std())}))
"""


@pytest.mark.parametrize(
    ("extra", "code", "missing"),
    [("control", CONTROL_ALONE, ("torch", "stable_baselines3")), ("plot", PLOT_ALONE, ("control", "torch", "stable_baselines3"))],
)
def test_each_other_extra_is_enough(extra: str, code: str, missing: tuple[str, ...], tmp_path: Path) -> None:
    script = tmp_path / f"{extra}_alone.py"
    script.write_text(BLOCK + code)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    args = [sys.executable, str(script), ",".join(missing)]
    started = time.perf_counter()
    proc = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    TIMINGS[f"[{extra}] alone (emulated in this suite's environment)"] = time.perf_counter() - started
    _check(proc, f"[{extra}] alone")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    if extra == "control":
        assert out == {"names": ["pid", "lqr"], "model": "StateSpace"}
    else:
        assert out["shape"][2] == 3 and out["dtype"] == "uint8" and out["std"] > 0.0
