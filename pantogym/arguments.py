"""Checks of numeric arguments given in code (configs have their own rules in :mod:`pantogym.config`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["positive_number", "non_negative_number", "NotANumberError"]


class NotANumberError(TypeError, ValueError):
    """A number argument given something else: a TypeError by Python's convention, and a ValueError
    like every other refused argument value, so that one ``except ValueError`` catches them all."""


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise NotANumberError(f"{name} must be a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:  # an int beyond the float range
        number = math.inf
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return number


def positive_number(name: str, value: Any) -> float:
    """``value`` as a float if it is a finite number > 0; else a ValueError (NotANumberError for a non-number) naming ``name``."""
    number = _number(name, value)
    if number <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return number


def non_negative_number(name: str, value: Any) -> float:
    """``value`` as a float if it is a finite number >= 0; else a ValueError (NotANumberError for a non-number) naming ``name``."""
    number = _number(name, value)
    if number < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return number
