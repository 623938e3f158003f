"""Shared helpers: catenary and pantograph variants built from the shipped configs."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from pantogym.config import Damping, Droppers, Evaluation, PreSag, Spans, SteadyArm, load_catenary, load_pantograph


def free_string_catenary(span_length_m: float = 400.0, *, bending: bool = False, damping_alpha_per_s: float = 0.0):
    """One span whose contact wire is, dynamically, a free string (or beam) with fixed ends.

    The droppers (every 25 m, or a quarter of a short span) are so soft (1e-3 N/m) that they only set the static shape; the
    contact wire and messenger then vibrate independently, which analytic results describe.
    The messenger is tensioned to 2 MN so that it does not sag below the contact wire.
    """
    base = load_catenary("benchmark-2015" if bending else "en50318-2002")
    spacing = min(25.0, span_length_m / 4)
    positions = tuple(float(x) for x in np.arange(spacing, span_length_m - 0.5 * spacing, spacing))
    return dataclasses.replace(
        base,
        name="free-string",
        spans=Spans(count=1, length_m=span_length_m),
        droppers=Droppers(positions_m=positions, stiffness_n_per_m=1e-3),
        steady_arm=SteadyArm(mass_kg=0.0, stiffness_n_per_m=300.0),
        presag=PreSag(mid_span_m=0.0),
        # a messenger this taut sags only ~0.2 m over one long span, so the droppers keep a length
        messenger=dataclasses.replace(base.messenger, tension_n=2.0e6),
        damping=Damping(alpha_per_s=damping_alpha_per_s, beta_s=0.0),
        evaluation=Evaluation(first_span=1, last_span=1),
    )


def damped_en50318(alpha_per_s: float = 5.0):
    """The EN 50318 catenary with strong mass-proportional damping, for quasi-static checks."""
    base = load_catenary("en50318-2002")
    return dataclasses.replace(base, damping=Damping(alpha_per_s=alpha_per_s, beta_s=0.0))


def en50318_pantograph(**uplift_changes):
    base = load_pantograph("en50318-2002")
    if not uplift_changes:
        return base
    return dataclasses.replace(base, uplift=dataclasses.replace(base.uplift, **uplift_changes))


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Every test session builds its catenary models into its own cache folder, shared by the
    session's pytest-xdist workers (their base folders are siblings; the cache writes each file
    whole, pantogym.catenary.model), so that a model is built once per session, not per worker."""
    base = tmp_path_factory.getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "pantogym-cache"
    folder.mkdir(exist_ok=True)
    mp = pytest.MonkeyPatch()
    mp.setenv("PANTOGYM_CACHE_DIR", str(folder))
    yield
    mp.undo()
