"""Files installed with the package: the named configs and the shipped policies.

They live inside the package (``pantogym/configs``, ``pantogym/policies``) so that a wheel carries
them; the source tree's top-level ``configs/`` and ``agents/policies/`` are symlinks to these
folders, the one copy, so a reader finds them where the project's layout says.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["package_path", "OPTIONAL_MODULES", "missing_extra"]

# top-level module -> the extra of pyproject.toml that installs it
OPTIONAL_MODULES = {"control": "control", "stable_baselines3": "rl", "torch": "rl", "matplotlib": "plot", "osqp": "benchmark",
                    "sb3_contrib": "benchmark", "slycot": "benchmark", "ray": "ray"}  # fmt: skip


def package_path(*parts: str) -> Path:
    """Path of a folder or file installed with pantogym (``package_path("configs", "catenary")``)."""
    root = resources.files("pantogym")
    if not isinstance(root, Path):  # a zip import: the loaders below need real files
        raise RuntimeError(f"pantogym is installed as {root!r}, not as files on disk; install it from a wheel into a folder")
    return root.joinpath(*parts)


def missing_extra(exc: ModuleNotFoundError, what: str) -> ModuleNotFoundError | None:
    """For an optional dependency that failed to import, the error that says which extra to install
    for ``what``; None for any other missing module (a real bug, to be raised as it is)."""
    module = (exc.name or "").split(".")[0]
    extra = OPTIONAL_MODULES.get(module)
    if extra is None:
        return None
    return ModuleNotFoundError(f"{what} needs {module}, which is not installed: pip install 'pantogym[{extra}]'", name=exc.name)
