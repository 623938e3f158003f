"""Files installed with the package: the named configs and the shipped policies.

They live inside the package (``pantogym/configs``, ``pantogym/policies``) so that a wheel carries
them; the source tree's top-level ``configs/`` and ``agents/policies/`` are symlinks to these
folders, the one copy, so a reader finds them where the project's layout says.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["package_path"]


def package_path(*parts: str) -> Path:
    """Path of a folder or file installed with pantogym (``package_path("configs", "catenary")``)."""
    root = resources.files("pantogym")
    if not isinstance(root, Path):  # a zip import: the loaders below need real files
        raise RuntimeError(f"pantogym is installed as {root!r}, not as files on disk; install it from a wheel into a folder")
    return root.joinpath(*parts)
