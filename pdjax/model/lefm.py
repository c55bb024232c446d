"""Linear elastic fracture mechanics of a running mode-I crack, plane strain (Freund 1990,
chapter 5; docs/sen.md, "Reference numbers").

For an isotropic solid (``mu``, ``nu``, ``rho``) and a crack running straight at speed
``V``, with ``alpha_l^2 = 1 - V^2/c_l^2``, ``alpha_s^2 = 1 - V^2/c_s^2`` and the Rayleigh
function ``D(V) = 4 alpha_l alpha_s - (1 + alpha_s^2)^2``:

* the energy release rate ``G = (1 - nu^2)/E A_I(V) K_I^2`` with Freund's universal
  function ``A_I(V) = V^2 alpha_l / ((1 - nu) c_s^2 D(V))``; ``A_I(0) = 1``, and ``A_I``
  diverges at the Rayleigh speed ``c_R`` (the root of ``D``);
* the crack-face displacement a distance ``r`` behind the tip,
  ``u_2(r, pi) = K_I/mu sqrt(2 r/pi) (1 - alpha_s^2) alpha_l / D(V)``, so the opening is
  ``delta(r) = 2 u_2 = A sqrt(r)`` with ``A = 2 K_I/mu sqrt(2/pi) V_I(V)``,
  ``V_I(V) = (1 - alpha_s^2) alpha_l / D(V)`` (``V_I(0) = 1 - nu``: the static
  ``delta = 8 (1 - nu^2) K_I / E sqrt(r / (2 pi))``).

At small ``V`` the quotients are 0/0; below ``V = 1e-3 c_s`` their static limits are used.
"""

from __future__ import annotations

import functools
import math

import numpy as np


def wave_speeds(E: float, rho: float, nu: float = 0.25) -> dict:
    """Plane-strain ``{"c_R", "c_s", "c_l", "mu", "lambda"}`` (m/s, Pa) of an isotropic solid:
    ``c_s^2 = mu/rho``, ``c_l^2 = (lambda + 2 mu)/rho``, ``c_R`` the root of ``D`` in
    ``(0, c_s)`` (bisection to round-off; each set of constants bisected once per process:
    the release rate asks for it twice per frame)."""
    return dict(_wave_speeds(float(E), float(rho), float(nu)))


@functools.lru_cache(maxsize=64)
def _wave_speeds(E: float, rho: float, nu: float) -> tuple:
    mu = E / (2 * (1 + nu))
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    cs, cl = math.sqrt(mu / rho), math.sqrt((lam + 2 * mu) / rho)
    # D > 0 on (0, c_R) (D ~ 2 (1 - c_s^2/c_l^2) V^2/c_s^2 near 0), D(c_s) = -1: bisect its sign
    lo, hi = 1e-6 * cs, cs
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rayleigh_function(mid, cs, cl) > 0 else (lo, mid)
    return (("c_R", 0.5 * (lo + hi)), ("c_s", cs), ("c_l", cl), ("mu", mu), ("lambda", lam))


def rayleigh_function(V, c_s: float, c_l: float):
    """``D(V) = 4 alpha_l alpha_s - (1 + alpha_s^2)^2`` for ``0 <= V < c_s``."""
    V = np.asarray(V, float)
    a_l = np.sqrt(1 - (V / c_l) ** 2)
    a_s2 = 1 - (V / c_s) ** 2
    return 4 * a_l * np.sqrt(a_s2) - (1 + a_s2) ** 2


def _small(V, c_s):
    return np.abs(np.asarray(V, float)) < 1e-3 * c_s


def universal_function(V, c_s: float, c_l: float, nu: float):
    """Freund's ``A_I(V)`` (1 at rest, infinite at ``c_R``; NaN at or above ``c_R``)."""
    V = np.asarray(V, float)
    Vs = np.where(_small(V, c_s), 0.5 * c_s, V)
    D = rayleigh_function(Vs, c_s, c_l)
    a_l = np.sqrt(1 - (Vs / c_l) ** 2)
    A = np.where(D > 0, Vs**2 * a_l / ((1 - nu) * c_s**2 * np.where(D > 0, D, 1.0)), np.nan)
    return np.where(_small(V, c_s), 1.0, A)


def opening_function(V, c_s: float, c_l: float, nu: float):
    """``V_I(V) = (1 - alpha_s^2) alpha_l / D(V)`` of the crack-face opening (``1 - nu`` at rest)."""
    V = np.asarray(V, float)
    Vs = np.where(_small(V, c_s), 0.5 * c_s, V)
    D = rayleigh_function(Vs, c_s, c_l)
    a_l = np.sqrt(1 - (Vs / c_l) ** 2)
    out = np.where(D > 0, (Vs / c_s) ** 2 * a_l / np.where(D > 0, D, 1.0), np.nan)
    return np.where(_small(V, c_s), 1.0 - nu, out)


def stress_intensity_from_opening(A, V, E: float, rho: float, nu: float = 0.25):
    """``K_I`` (Pa m^1/2) of a crack whose opening is ``delta = A sqrt(r)`` (A in m^1/2)."""
    w = wave_speeds(E, rho, nu)
    return np.asarray(A, float) * w["mu"] / (2 * math.sqrt(2 / math.pi) * opening_function(V, w["c_s"], w["c_l"], nu))


def energy_release_rate(K, V, E: float, rho: float, nu: float = 0.25):
    """``G = (1 - nu^2)/E A_I(V) K_I^2`` (J/m^2)."""
    w = wave_speeds(E, rho, nu)
    return (1 - nu**2) / E * universal_function(V, w["c_s"], w["c_l"], nu) * np.asarray(K, float) ** 2


def edge_crack_factor(a_over_w: float) -> float:
    """Tada's geometry factor of a single edge crack in a strip under remote tension,
    ``K_I = F sigma sqrt(pi a)`` (0.5% for ``a/W <= 0.6``)."""
    s = float(a_over_w)
    return 1.12 - 0.231 * s + 10.55 * s**2 - 21.72 * s**3 + 30.39 * s**4


def quasi_static_initiation(E: float, Gc: float, a: float, width: float, stress_rate: float,
                            nu: float = 0.25) -> dict:
    """The quasi-static LEFM estimate of initiation under a remote stress ``sigma = rate t``:
    ``K_Ic = sqrt(E Gc/(1 - nu^2))``, ``sigma_c = K_Ic/(F sqrt(pi a))``, ``t_c = sigma_c/rate``."""
    K_Ic = math.sqrt(E * Gc / (1 - nu**2))
    F = edge_crack_factor(a / width)
    sigma_c = K_Ic / (F * math.sqrt(math.pi * a))
    return {"K_Ic": K_Ic, "F": F, "sigma_c": sigma_c, "t_c": sigma_c / stress_rate}
