"""Catenary model layer: static state, linear FE matrices, disk cache."""

from .model import CatenaryModel, build_catenary_model

__all__ = ["CatenaryModel", "build_catenary_model"]
