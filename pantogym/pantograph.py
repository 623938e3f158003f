"""Lumped-mass pantograph model: the chain of masses, springs and dampers from the roof up.

Coordinates are the masses' vertical displacements in m, positive upwards, measured from the
contact wire's design height at the supports. Every spring is unstretched at zero displacement, and
the uplift force is the net static force (weight included), as in the EN 50318 reference model [A].
So the mean contact force is the uplift force less the mean force of the spring to the roof.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .config import PantographConfig, load_pantograph

__all__ = ["PantographModel", "build_pantograph_model", "CONTACTS"]

CONTACTS = ("penalty", "constraint")  # the contact formulations (docs/contact.md)


@dataclass(frozen=True, eq=False)
class PantographModel:
    """Matrices of one pantograph (n_m masses, the last is the head) at a given speed.

    Attributes:
        mass, stiffness, damping: (n_m, n_m) matrices in kg, N/m, N s/m.
        static_force_n: (n_m,) uplift force (static + aerodynamic at the speed) on its mass, in N.
        actuator_mass: index of the mass the actuator force acts on.
        frame_mass: index of the frame mass the config names for the actuator (what the envs observe
            as the frame, wherever the actuator acts).
        contact_stiffness_n_per_m: penalty contact spring in N/m; inf: the constraint contact (the
            head follows the wire while pressed against it).
    """

    config: PantographConfig
    mass: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    static_force_n: np.ndarray
    actuator_mass: int
    frame_mass: int
    contact_stiffness_n_per_m: float

    @property
    def n_masses(self) -> int:
        return self.mass.shape[0]

    def static_state(self, wire_height_m: float, *, extra_force_n: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Equilibrium against a rigid wire at ``wire_height_m``: displacements (m) and contact force
        (N); ``extra_force_n`` (n_m,) adds forces on the masses (a disturbance's value at the start)."""
        n_m = self.n_masses
        k_c = self.contact_stiffness_n_per_m
        if k_c == math.inf:  # the head at the wire; F is what holds it there: (f - K z)_head
            rhs = self.static_force_n.copy() if extra_force_n is None else self.static_force_n + extra_force_n
            z = np.full(n_m, wire_height_m)
            if n_m > 1:
                lower = slice(0, n_m - 1)
                z[lower] = np.linalg.solve(self.stiffness[lower, lower], rhs[lower] - self.stiffness[lower, n_m - 1] * wire_height_m)
            force = float(rhs[n_m - 1] - self.stiffness[n_m - 1] @ z)
            if force <= 0.0:
                raise ValueError("the pantograph does not reach the wire in its static state (uplift force too small)")
            return z, force
        # K z + k_c (z_head - y) e_head = f: solve for z, then F = k_c (z_head - y).
        system = self.stiffness.copy()
        system[-1, -1] += k_c
        rhs = self.static_force_n.copy()
        if extra_force_n is not None:
            rhs += extra_force_n
        rhs[-1] += k_c * wire_height_m
        z = np.linalg.solve(system, rhs)
        force = k_c * (z[n_m - 1] - wire_height_m)
        if force <= 0.0:
            raise ValueError("the pantograph does not reach the wire in its static state (uplift force too small)")
        return z, float(force)


def build_pantograph_model(
    pantograph: str | os.PathLike[str] | PantographConfig, speed_kmh: float, *, actuator_on: str = "frame", contact: str = "penalty"
) -> PantographModel:
    """Matrices of the pantograph chain and its uplift force at ``speed_kmh``; the actuator acts on
    the mass the config names (``actuator_on="frame"``) or on the head (``"head"``); ``contact``:
    ``"penalty"`` (the config's contact spring) or ``"constraint"`` (an infinitely stiff one)."""
    if contact not in CONTACTS:
        raise ValueError(f"contact must be one of {CONTACTS}, got {contact!r}")
    config = load_pantograph(pantograph)
    n_m = len(config.masses)
    mass = np.diag([m.mass_kg for m in config.masses])
    stiffness = np.zeros((n_m, n_m))
    damping = np.zeros((n_m, n_m))
    for i, m in enumerate(config.masses):
        for matrix, value in ((stiffness, m.stiffness_n_per_m), (damping, m.damping_n_s_per_m)):
            matrix[i, i] += value
            if i > 0:  # element between mass i and the one below it
                matrix[i - 1, i - 1] += value
                matrix[i - 1, i] -= value
                matrix[i, i - 1] -= value
    static_force = np.zeros(n_m)
    static_force[config.mass_index(config.uplift.applied_to)] = config.uplift_force_n(speed_kmh)
    return PantographModel(
        config=config,
        mass=mass,
        stiffness=stiffness,
        damping=damping,
        static_force_n=static_force,
        actuator_mass=n_m - 1 if actuator_on == "head" else config.mass_index(config.actuator_applied_to),
        frame_mass=config.mass_index(config.actuator_applied_to),
        contact_stiffness_n_per_m=math.inf if contact == "constraint" else config.contact_stiffness_n_per_m,
    )
