"""The simulated lattice's constants for a results file: its isotropic Young modulus and
Poisson ratio (``effective_young``) and its toughness across ``x2 = 0``
(``lattice_toughness``), from the virtual tests (``calibration.virtual_tests.measure``) of
the run's ``(c, beta, horizon, m, influence)`` and, for ``Gc``, the failure stretch ``k``.
"""

from __future__ import annotations

import functools


def _exact_key(c, beta, horizon, m, influence, k) -> tuple:
    """The cache key of a virtual test: ``float.hex`` of each number (exact: two keys are
    equal only for the same doubles), the influence's name, and ``k`` (None without failure)."""
    return (float(c).hex(), float(beta).hex(), float(horizon).hex(), float(m).hex(), str(influence),
            None if k is None else float(k).hex())


@functools.lru_cache(maxsize=64)
def _measured(key: tuple) -> tuple[float, float, float]:
    """``(E, nu, Gc)`` of the virtual tests of ``key`` (``_exact_key``: every input that
    changes the answer, exactly); the last 64 keys are kept."""
    from ..calibration.virtual_tests import measure

    c, beta, horizon, m = (float.fromhex(x) for x in key[:4])
    influence, k = key[4], None if key[5] is None else float.fromhex(key[5])
    mod = measure(c, beta, horizon, m, influence, k)
    return float(mod["E"]), float(mod["nu"]), float(mod["Gc"])


def effective_young(attrs: dict) -> tuple[float, float, str]:
    """``(E, nu, source)``: the lattice's isotropic Young modulus and Poisson ratio from the
    elastic virtual test of the run's ``(c, beta, horizon, m, influence)``, or the attribute
    ``E`` with ``nu = 1/4`` when that test cannot be run."""
    try:
        E, nu, _ = _measured(_exact_key(attrs["c"], attrs["beta"], attrs["horizon"], attrs["m"],
                                        attrs.get("influence", "normalized"), None))
        return E, nu, "lattice virtual test"
    except Exception as err:  # noqa: BLE001 - report, do not fail the table
        return float(attrs["E"]), 0.25, f"attribute E ({type(err).__name__})"


def lattice_toughness(attrs: dict) -> float:
    """``Gc`` of the simulated lattice across ``x2 = 0`` (fracture virtual test), J/m^2."""
    k = float(attrs["k"]) if attrs.get("failure") else None
    return _measured(_exact_key(attrs["c"], attrs["beta"], attrs["horizon"], attrs["m"],
                                attrs.get("influence", "normalized"), k))[2]
