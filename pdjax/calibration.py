"""Calibration of the potential constants (c, beta) to a target E and Gc.

For now the closed form of the model as written (``material.continuum_constants``).
"""

from __future__ import annotations

from .material import continuum_constants


def calibrated_constants(E: float, Gc: float, horizon: float, m: float, influence: str = "normalized"):
    """``(c, beta)`` that give ``E`` and ``Gc``."""
    return continuum_constants(E, Gc, influence)
