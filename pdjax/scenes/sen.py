"""The single edge notch in tension (paper, section 6; docs/sen.md), one instance of the
scene model (``spec.py``).

Domain ``[0, 0.1] x [-0.15, 0.15]`` m, a notch from ``(0, 0)`` of length 0.025 m, body force
``f0 h(t) / eps`` in layers of thickness ``eps`` at top and bottom (the traction ``f0 h(t)``),
``f0 = 1e10`` Pa/s ramped to 350 us and held.  Material: ``rho = 1200``, ``E = 3.24 GPa``,
``Gc = 500 J/m^2``, ``nu = 1/4``.  Notches:

* ``"slit"`` (default): a pre-crack line on ``x2 = 0``, only the bonds crossing it removed
  (NLMech's pre-cracks); it gives the paper's single centre-line crack;
* ``"rectangle"``: width ``2 eps``, its nodes removed (the paper's figure of the domain);
* ``"rounded"``: width ``2 eps`` with a semicircular tip of radius ``eps`` (paper, section 2).

Presets of the potential constants:

* ``"calibrated"`` (default): constants fitted (``pdjax.calibrate``) so that virtual tests on
  the simulated lattice (m, influence, partial areas) give ``E`` and ``Gc``: the paper's
  stated material.  At m = 4: c = 411.96, beta = 6.4474e6 for E = 3.24 GPa, Gc = 500;
* ``"paper"``: the published ``c = 392.7``, ``beta = 1.3201e7`` (``E_eff`` about 2 E).
"""

from __future__ import annotations

import math

from ..model.precision import default_precision
from .builder import build
from .scene import Scene
from .spec import Body, CrackLine, Load, MaterialSpec, PreCrack, Region, Run, SceneSpec, Symmetry

PAPER_CONSTANTS = (392.7, 1.3201e7)
NOTCHES = ("slit", "rectangle", "rounded")


def sen_spec(horizon: float = 2.5e-3, m: float = 4, preset: str = "calibrated", *,
             influence: str = "normalized", failure: bool = True, k: float = 10.0,
             E: float = 3.24e9, Gc: float = 500.0, rho: float = 1200.0,
             c: float | None = None, beta: float | None = None,
             f0: float = 1e10, ramp_time: float = 350e-6, notch_length: float = 0.025,
             width: float = 0.1, height: float = 0.3, layout: str = "stencil",
             precision: str | None = None, symmetric: bool = False, notch: str = "slit",
             t_end: float = 560e-6, dt="auto", save_every: float = 10e-6) -> SceneSpec:
    """The ``SceneSpec`` of the single edge notch (arguments as ``sen``)."""
    for name, value, unit in (("f0", f0, "Pa/s"), ("ramp_time", ramp_time, "s"),
                              ("notch_length", notch_length, "m")):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a positive finite number in {unit}, got {value!r}")
    if not isinstance(horizon, (int, float)) or not math.isfinite(horizon) or horizon <= 0:
        raise ValueError(f"horizon must be a positive finite number in m, got {horizon!r}")
    if horizon > min(width, height) / 4:
        raise ValueError(f"horizon = {horizon!r} m is implausibly large (lengths are in metres: 2.5 mm is 2.5e-3)")
    if not isinstance(m, (int, float)) or not math.isfinite(m) or m < 2:
        raise ValueError(f"m = horizon / h must be a number >= 2, got {m!r}")
    if notch not in NOTCHES:
        raise ValueError(f"unknown notch {notch!r}; choose one of {NOTCHES}")
    if notch_length >= width:
        raise ValueError("the notch must be shorter than the plate")
    if preset == "paper" and c is None and beta is None:
        c, beta = PAPER_CONSTANTS
    y0 = -height / 2
    holes, cracks = (), ()
    if notch == "slit":
        cracks = (PreCrack((0.0, 0.0), (notch_length, 0.0)),)
    elif notch == "rectangle":
        holes = (Region("rectangle", x=(-1.0, notch_length), y=(-horizon, horizon)),)
    else:
        if notch_length <= horizon:
            raise ValueError("a rounded notch must be longer than its radius (the horizon)")
        holes = (Region("rectangle", x=(-1.0, notch_length - horizon), y=(-horizon, horizon)),
                 Region("disc", center=(notch_length - horizon, 0.0), radius=horizon))
    traction = f0 * ramp_time
    ramp = {"kind": "ramp_hold", "ramp_time": ramp_time}
    loads = (Load("traction", Region("edge", edge="top"), (0.0, traction), "top", ramp),
             Load("traction", Region("edge", edge="bottom"), (0.0, -traction), "bottom", ramp))
    return SceneSpec(
        horizon=horizon, m=m, name="sen",
        body=Body(width, height, (0.0, y0), holes, cracks),
        material=MaterialSpec(E, Gc, rho, influence, bool(failure), k, preset, c, beta),
        run=Run(t_end, dt, save_every), loads=loads,
        symmetry=Symmetry(0.0 if symmetric else None), crack_line=CrackLine(0.0, notch_length),
        layout=layout, precision=default_precision() if precision is None else precision)


def sen(horizon: float = 2.5e-3, m: float = 4, preset: str = "calibrated", *,
        kernel: str | None = None, allow_large: bool = False, **kwargs) -> Scene:
    """Build the single-edge-notch scene.

    Args:
        horizon: ``eps`` in m (the paper: 2.5e-3, 1.25e-3, 0.625e-3).
        m: horizon over grid spacing, ``h = eps / m`` (the paper: 4).
        preset: ``"calibrated"`` or ``"paper"`` constants; ``c``/``beta`` override it.
        influence: ``"normalized"`` (``J = 12(1-r)``) or ``"paper"`` (``J = 1-r``).
        failure: irreversible bond failure at ``|S| > k S_c``; off gives the smooth model.
        E, Gc, rho: target Young modulus (Pa), toughness (J/m^2), density (kg/m^3).
        f0, ramp_time: load rate (Pa/s) and ramp end (s).
        notch_length, width, height: m.
        layout: ``"stencil"`` (grid shifts, fused kernel) or ``"padded"`` (neighbour table,
            ``-grad PD``).
        kernel: ``"fused"`` (stencil only) or ``"grad"``; default by layout.
        allow_large: build even a scene estimated past this machine's memory
            (``dynamics.resources.check_scene``; default: refused before allocating).
        precision: ``"float64"`` (needs JAX's x64 mode on) or ``"float32"``; default: JAX's
            mode when called, ``"float64"`` if ``jax_enable_x64`` is on, else ``"float32"``.
        notch: ``"slit"`` (default), ``"rectangle"`` or ``"rounded"`` (module docstring).
        symmetric: integrate the upper half only, mirrored across ``x2 = 0`` (``u1`` even,
            ``u2`` odd); stencil layout only.  Positions and fields are the upper half's;
            energies in the diagnostics are the whole body's.

    Returns:
        A ``Scene``; ``scene.meta["spec"]`` is its ``SceneSpec`` as JSON.
    """
    layout = kwargs.get("layout", "stencil")
    if kwargs.get("symmetric") and layout != "stencil":
        raise ValueError("the mirrored half domain (symmetric=True) needs the stencil layout; "
                         "use the full domain (--full-domain) with the padded layout")
    from ..model.kernels import KERNELS
    if kernel is not None and (kernel not in KERNELS or layout not in KERNELS[kernel].layouts):
        raise ValueError(f"kernel {kernel!r} is not available for layout {layout!r}")
    spec = sen_spec(horizon, m, preset, **kwargs)
    scene = build(spec, allow_large=allow_large)
    meta = {**scene.meta, "notch": kwargs.get("notch", "slit"),
            "notch_length": float(kwargs.get("notch_length", 0.025))}
    model = scene.model
    if kernel is not None and kernel != model.kernel.name:
        import equinox as eqx
        model = eqx.tree_at(lambda t: t.kernel, model, KERNELS[kernel]())
    return Scene(model, scene.positions, meta)
