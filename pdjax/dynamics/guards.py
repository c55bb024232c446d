"""Checks of every saved frame: a run that leaves physics stops (or warns) with a message.

* NaN/Inf in the state stops the run (the driver names the first bad step);
* ``K + PD + fracture`` above ``ENERGY_BLOWUP_FACTOR`` times the energy put in, or not
  finite, stops it;
* a displacement larger than ``DISPLACEMENT_WARN_FRACTION`` of the body's smallest side
  warns once (a load in the wrong unit, or a layer torn off by too large a traction).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

#: A run stops when ``K + PD + fracture`` exceeds this multiple of the energy put in.
ENERGY_BLOWUP_FACTOR = 2.0
#: A displacement above this fraction of the body's smallest side warns.
DISPLACEMENT_WARN_FRACTION = 0.1


class SimulationError(RuntimeError):
    """A run stopped: non-finite state or energy blow-up."""


class UnphysicalDisplacementWarning(RuntimeWarning):
    """A displacement larger than a tenth of the body: the small-strain model no longer applies."""


def check_energy(row: dict, e0: float) -> None:
    """Stop on energy blow-up: ``K + PD + fracture`` above ``ENERGY_BLOWUP_FACTOR`` times the
    energy put in (``e0`` at rest plus the external work), or any of them not finite."""
    total = row["kinetic_energy"] + row["strain_energy"] + row["fracture_energy"]
    budget = ENERGY_BLOWUP_FACTOR * max(abs(row["external_work"]) + e0, 1e-12)
    where = f"at step {row['step']} (t = {row['t'] * 1e6:.4f} us)"
    if not (math.isfinite(total) and math.isfinite(row["external_work"])):
        raise SimulationError(f"the energies are not finite {where}: K + PD + fracture = {total:.4g} J/m, "
                              f"external work {row['external_work']:.4g} J/m")
    if total > budget:
        raise SimulationError(f"energy blow-up {where}: K + PD + fracture = {total:.4g} J/m exceeds "
                              f"{ENERGY_BLOWUP_FACTOR} x the energy put in ({budget / ENERGY_BLOWUP_FACTOR:.4g} J/m)")


def body_size(positions, h: float) -> float:
    """The smallest side of the nodes' bounding box, cells included (m)."""
    p = np.asarray(positions)
    return float(np.min(p.max(axis=0) - p.min(axis=0)) + h)


def check_displacement(u, size: float, t: float) -> bool:
    """Warn (``UnphysicalDisplacementWarning``) when ``max |u|`` exceeds
    ``DISPLACEMENT_WARN_FRACTION`` of ``size``; True when it warned."""
    largest = float(np.sqrt(np.max(np.sum(np.square(np.asarray(u, np.float64)), axis=-1))))
    if largest > DISPLACEMENT_WARN_FRACTION * size:
        warnings.warn(f"max |u| = {largest:.3g} m at t = {t * 1e6:.2f} us exceeds {DISPLACEMENT_WARN_FRACTION:g} x "
                      f"the body's smallest side ({size:.3g} m): far outside the small-displacement model; "
                      f"check the loads' units and size", UnphysicalDisplacementWarning, stacklevel=3)
        return True
    return False
