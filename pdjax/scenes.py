"""The single edge notch in tension (paper, section 8; NOTES.md).

Domain ``[0, 0.1] x [-0.15, 0.15]`` m, notch from ``(0, 0)`` of length 0.025 m and width
``2 eps`` (its nodes removed, bonds through it dropped), body force in layers of thickness
``eps`` at top and bottom, ``f0 = 1e10`` Pa/s ramped to 350 us and held.
Material: ``rho = 1200``, ``E = 3.24 GPa``, ``Gc = 500 J/m^2``, ``nu = 1/4``.

Presets of the potential constants:

* ``"calibrated"`` (default): constants fitted (``pdjax.calibrate``) so that virtual tests on
  the simulated lattice (m, influence, partial areas) give ``E`` and ``Gc``: the paper's
  stated material.  At m = 4: c = 411.96, beta = 6.4474e6 for E = 3.24 GPa, Gc = 500;
* ``"paper"``: the published ``c = 392.7``, ``beta = 1.3201e7`` (``E_eff`` about 2 E).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from . import __version__
from .bonds import padded_bonds
from .geometry import Notch, Slit, rectangle_grid
from .loading import Loading
from .material import INFLUENCES, Material, continuum_constants
from .scene import Model, Scene
from .stencil import stencil_bonds

PRESETS = ("calibrated", "paper")
PAPER_CONSTANTS = (392.7, 1.3201e7)
LAYOUTS = ("stencil", "padded")
PRECISIONS = ("float64", "float32")


def _check_positive(name, value, unit, upper=None, hint=""):
    if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number in {unit}, got {value!r}")
    if upper is not None and value > upper:
        raise ValueError(f"{name} = {value!r} {unit} is implausibly large{hint}")


def preset_constants(preset: str, E: float, Gc: float, influence: str, horizon: float, m: float):
    """``(c, beta)`` of a preset."""
    if preset == "paper":
        return PAPER_CONSTANTS
    if preset == "calibrated":
        from .calibration import calibrated_constants
        return calibrated_constants(E, Gc, horizon, m, influence)
    raise ValueError(f"unknown preset {preset!r}; choose one of {PRESETS}")


def sen(horizon: float = 2.5e-3, m: float = 4, preset: str = "calibrated", *,
        influence: str = "normalized", failure: bool = True, k: float = 10.0,
        E: float = 3.24e9, Gc: float = 500.0, rho: float = 1200.0,
        c: float | None = None, beta: float | None = None,
        f0: float = 1e10, ramp_time: float = 350e-6, notch_length: float = 0.025,
        width: float = 0.1, height: float = 0.3, layout: str = "stencil",
        kernel: str | None = None, precision: str = "float64", symmetric: bool = False,
        notch: str = "rectangle") -> Scene:
    """Build the single-edge-notch scene.

    Args:
        horizon: ``eps`` in m (the paper: 2.5e-3, 1.25e-3, 0.625e-3).
        m: horizon over grid spacing, ``h = eps / m`` (the paper: 4).
        preset: ``"calibrated"`` or ``"paper"`` constants; ``c``/``beta`` override it.
        influence: ``"normalized"`` (``J = 12(1-r)``) or ``"paper"`` (``J = 1-r``).
        failure: irreversible bond failure at ``|S| > k S_c``; off gives the smooth model.
        E, Gc, rho: target Young modulus (Pa), toughness (J/m^2), density (kg/m^3).
        f0, ramp_time: load rate (Pa/s) and ramp end (s).
        layout: ``"stencil"`` (grid shifts) or ``"padded"`` (neighbour table).
        kernel: ``"fused"`` or ``"grad"``; default fused for the stencil layout.
        precision: ``"float64"`` or ``"float32"``.
        notch: ``"rectangle"`` (the paper's notch of width ``2 eps``, its nodes removed) or
            ``"slit"`` (a pre-crack line on ``x2 = 0``: only the bonds crossing it removed, as
            NLMech models pre-cracks).
        symmetric: integrate the upper half only, mirrored across ``x2 = 0`` (``u1`` even,
            ``u2`` odd); stencil layout only.  Positions and fields are the upper half's;
            energies in the diagnostics are the whole body's.

    Returns:
        A ``Scene``.
    """
    _check_positive("horizon", horizon, "m", upper=min(width, height) / 4,
                    hint=" (lengths are in metres: 2.5 mm is 2.5e-3)")
    if not isinstance(m, (int, float)) or not math.isfinite(m) or m < 2:
        raise ValueError(f"m = horizon / h must be a number >= 2, got {m!r}")
    for name, value, unit in (("E", E, "Pa"), ("Gc", Gc, "J/m^2"), ("rho", rho, "kg/m^3"),
                              ("f0", f0, "Pa/s"), ("ramp_time", ramp_time, "s"),
                              ("notch_length", notch_length, "m"), ("width", width, "m"),
                              ("height", height, "m"), ("k", k, "")):
        _check_positive(name, value, unit)
    if E < 1e5:
        raise ValueError(f"E = {E!r} looks like it is not in Pa (the paper's is 3.24e9)")
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {PRESETS}")
    if influence not in INFLUENCES:
        raise ValueError(f"unknown influence {influence!r}; choose one of {INFLUENCES}")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose one of {LAYOUTS}")
    kernel = kernel or ("fused" if layout == "stencil" else "grad")
    if kernel not in ("fused", "grad") or (kernel == "fused" and layout != "stencil"):
        raise ValueError(f"kernel {kernel!r} is not available for layout {layout!r}")
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose one of {PRECISIONS}")
    if symmetric and layout != "stencil":
        raise ValueError("the mirrored half domain (symmetric=True) needs the stencil layout; "
                         "use the full domain (--full-domain) with the padded layout")
    if notch not in ("rectangle", "slit"):
        raise ValueError(f"unknown notch {notch!r}; choose 'rectangle' or 'slit'")
    if notch_length >= width:
        raise ValueError("the notch must be shorter than the plate")

    h = horizon / m
    dtype = jnp.float64 if precision == "float64" else jnp.float32
    cut = Notch(-1.0, notch_length, -horizon, horizon) if notch == "rectangle" else Slit(-1.0, notch_length)
    grid = rectangle_grid(width, height, h, 0.0, -height / 2, notches=(cut,))
    if layout == "stencil":
        bonds = stencil_bonds(grid, horizon, influence, (cut,), dtype, mirror=symmetric)
    else:
        bonds = padded_bonds(grid, horizon, influence, (cut,), dtype)

    c0, beta0 = preset_constants(preset, E, Gc, influence, horizon, m)
    c = c0 if c is None else c
    beta = beta0 if beta is None else beta
    _check_positive("c", c, "J/m^2")
    _check_positive("beta", beta, "1/m")
    material = Material(jnp.asarray(c, dtype), jnp.asarray(beta, dtype), jnp.asarray(rho, dtype),
                        horizon, influence)

    pts = grid.points
    top = pts[..., 1] > height / 2 - horizon
    bottom = pts[..., 1] < -height / 2 + horizon
    prof = np.zeros(pts.shape)
    prof[..., 1] = (top.astype(float) - bottom.astype(float)) * grid.active / horizon
    upper = pts[..., 1] > 0
    keep = grid.active & upper if symmetric else grid.active
    positions = pts[keep]
    profile = bonds.to_state(jnp.asarray(prof[keep], dtype))
    loading = Loading(jnp.asarray(f0, dtype), jnp.asarray(ramp_time, dtype), profile)

    model = Model(bonds, material, loading, bool(failure), float(k), kernel, float(notch_length))
    meta = {"scene": "sen", "horizon": float(horizon), "m": float(m), "h": float(h),
            "E": float(E), "Gc": float(Gc), "influence": influence, "preset": preset,
            "layout": layout, "precision": precision, "notch_length": float(notch_length), "notch": notch,
            "width": float(width), "height": float(height), "origin": (0.0, -height / 2),
            "grid_shape": (grid.nx, grid.ny), "n_nodes": len(positions), "symmetric": bool(symmetric),
            "n_bonds": bonds.n_bonds, "pdjax_version": __version__}
    return Scene(model, positions, meta)
