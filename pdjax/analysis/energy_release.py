"""The energy release rate of the SEN's running tip, measured three ways, and the kinetic
relation ``G(V) = Gc`` that the paper's limit (classical dynamic fracture) asserts.

``release_rates(path)`` reads a results file (``u`` and ``v`` snapshots and the crack-tip
series; no re-simulation) and returns, per save (NaN where the save has no snapshot or the
tip does not move):

* ``energy_release_rate`` (J/m^2): the nonlocal energy flux into a square box of side
  ``3 eps`` centred on the tip and moving with it, ``G = (F_B + P_B)/V + Q_B``
  (``dynamics.energy_flux``); ``energy_release_rate_boxes`` (F, 3) for sides ``2, 3, 4 eps``
  (``BOX_SIDES``): their spread is the check that the measurement is right;
* ``energy_release_rate_cod`` (J/m^2): from the crack opening behind the tip.  The opening
  ``delta(x1)`` across ``x2 = 0`` (twice ``u2`` of the first node row for a mirrored
  half) is fitted, over ``r_lo <= l - x1 <= r_hi`` behind the tip ``l``, by
  ``delta^2 = A^2 (x_0 - x1)``: a straight line in ``x1`` whose slope gives ``A`` and whose
  root ``x_0`` is the effective tip of the opening (the softening zone's tip ``l`` runs
  ahead of it by the process zone).  ``K_I`` follows from ``A`` with the near-tip field of
  a running crack, and ``G = (1 - nu^2)/E A_I(V) K_I^2`` (``model.lefm``).  The window
  (``COD_WINDOW = (2, 5) eps``) and the other windows (``COD_WINDOWS``) are reported;
* ``softened_energy`` (J/m): the energy held in softened (and broken) bonds within the
  band ``|x2| < 2 eps + the largest box's half side`` of the crack line (the only rows the
  measurement evaluates), to set against ``Gc`` times the crack extension.

``V`` is the least-squares tip speed of ``metrics.windowed_speed`` (40 us window).  A
broken bond is not recorded in the snapshots; it is taken as a softened bond holding its
energy, which differs from the energy it held when it broke by less than ``exp(-k^2/2)``.

``kinetic_relation(path)`` averages ``G/Gc`` (``Gc`` of the lattice, the fracture virtual
test across ``x2 = 0`` of the run's constants) over the propagation window: the saves from
the time the tip is one horizon past the notch (``initiation_eps``) to the time it is
``4 eps`` from the far edge.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np

from ..model import lefm
from ..io.hdf5 import open_results
from .lattice import effective_young, lattice_toughness
from .metrics import SPEED_WINDOW, initiation_time, windowed_speed
from .runs import open_run

#: Box sides in horizons (squares centred on the tip).
BOX_SIDES = (2.0, 3.0, 4.0)
#: The box whose flux is ``/series/energy_release_rate``.
MAIN_BOX = 3.0
#: Fitting windows ``(r_lo, r_hi)`` behind the tip, in horizons.
COD_WINDOWS = ((1.0, 3.0), (2.0, 5.0), (3.0, 8.0))
COD_WINDOW = (2.0, 5.0)
#: The propagation window ends when the tip is this many horizons from the far edge.
EDGE_MARGIN = 4.0
#: The long-ligament part of the window: the tip below this (m), where the crack-opening fit
#: behind the tip is not yet biased by the finite plate ahead of it (issue 19, item 5).
LONG_LIGAMENT_TIP = 0.052

SERIES_KEYS = ("energy_release_rate", "energy_release_rate_boxes", "energy_release_rate_cod",
               "energy_release_rate_cod_windows", "stress_intensity_cod", "stress_intensity_cod_windows", "cod_tip", "energy_flux",
               "convective_flux", "softening_power", "softened_energy", "tip_speed")


def scene_of(attrs: dict):
    """The ``Scene`` a results file was run with (rebuilt from its ``spec`` attribute)."""
    from ..scenes.builder import build
    from ..scenes.deck import spec_from_tree

    if "spec" not in attrs:
        raise ValueError("the results file holds no scene spec (written by an older pdjax?)")
    return build(spec_from_tree(json.loads(attrs["spec"]), "spec"))


def opening_profile(positions, u, h: float, symmetric: bool, y_line: float = 0.0):
    """``(x1, delta)``: the opening ``u2(+h/2) - u2(-h/2)`` across the line ``x2 = y_line``
    per column, sorted by ``x1`` (``2 u2(+h/2)`` for a mirrored half), m."""
    positions, u = np.asarray(positions, float), np.asarray(u, float)
    dy = positions[:, 1] - y_line
    up = np.abs(dy - 0.5 * h) < 0.25 * h
    x_up, u_up = positions[up, 0], u[up, 1]
    order = np.argsort(x_up)
    x_up, u_up = x_up[order], u_up[order]
    if symmetric:
        return x_up, 2.0 * u_up
    down = np.abs(dy + 0.5 * h) < 0.25 * h
    x_dn, u_dn = positions[down, 0], u[down, 1]
    u_dn = u_dn[np.argsort(x_dn)]
    if len(u_dn) != len(u_up):
        raise ValueError("the rows on both sides of the crack line differ in length")
    return x_up, u_up - u_dn


def fit_opening(x1, delta, tip: float, r_lo: float, r_hi: float) -> dict:
    """Fit ``delta^2 = A^2 (x_0 - x1)`` over ``r_lo <= tip - x1 <= r_hi``.

    Returns ``{"A" (m^1/2), "x0" (m), "n"}``; NaN with fewer than 3 points or a profile that
    does not close towards the tip."""
    x1, delta = np.asarray(x1, float), np.asarray(delta, float)
    r = tip - x1
    sel = (r >= r_lo - 1e-12) & (r <= r_hi + 1e-12)
    n = int(sel.sum())
    if n < 3:
        return {"A": math.nan, "x0": math.nan, "n": n}
    slope, intercept = np.polyfit(x1[sel], delta[sel] ** 2, 1)
    if slope >= 0:
        return {"A": math.nan, "x0": math.nan, "n": n}
    return {"A": math.sqrt(-slope), "x0": intercept / -slope, "n": n}


def _state_of(bonds, u):
    """``bonds.to_state(u)`` as one compiled program (op by op it took 3 ms a frame)."""
    import equinox as eqx

    return eqx.filter_jit(type(bonds).to_state)(bonds, u)


def release_rates(path, boxes=BOX_SIDES, windows=COD_WINDOWS, log=None, scene=None) -> dict:
    """The series of the module docstring for the results file ``path`` (a SEN run with
    ``u`` and ``v`` snapshots); ``scene``: the run's scene if at hand (else rebuilt from the
    file's spec).

    Returns:
        ``{name: (F,) or (F, k) array}`` aligned with ``/series/t``, plus ``"attrs"`` (the
        settings: box sides, windows, E, nu, rho, c_R used)."""
    import jax.numpy as jnp

    from ..dynamics.energy_flux import band_rows, box_balance, grid_coordinates

    run = open_run(path)
    a = run.attrs
    scene = scene_of(a) if scene is None else scene
    model = scene.model
    eps, h = run.horizon, run.h
    E, nu, _ = effective_young(a)
    rho = float(a["rho"])
    waves = lefm.wave_speeds(E, rho, nu)
    s = run.series
    t, tip = s["t"].astype(float), s["crack_tip"].astype(float)
    F = len(t)
    tc, Vc = windowed_speed(t, tip, SPEED_WINDOW) if F > 1 else (np.zeros(0), np.zeros(0))
    V = np.full(F, np.nan)
    for tk, vk in zip(tc, Vc):
        V[int(np.argmin(np.abs(t - tk)))] = vk
    coords = grid_coordinates(model, scene.positions)
    half = tuple(0.5 * side * eps for side in boxes)
    band = band_rows(model, coords, 0.0, max(half) + 2 * eps)  # rows the boxes need, and the softened band
    nb, nw = len(boxes), len(windows)
    out = {"energy_release_rate_boxes": np.full((F, nb), np.nan), "energy_flux": np.full((F, nb), np.nan),
           "convective_flux": np.full((F, nb), np.nan), "softening_power": np.full((F, nb), np.nan),
           "energy_release_rate_cod_windows": np.full((F, nw), np.nan),
           "stress_intensity_cod_windows": np.full((F, nw), np.nan), "cod_tip": np.full(F, np.nan),
           "softened_energy": np.full(F, np.nan), "tip_speed": V}
    dtype = jnp.asarray(model.material.c).dtype
    moving = V > 1e-3 * waves["c_R"]

    def measure_frame(i, u, v):  # save i's box balance and opening fits into out
        bal = box_balance(model, _state_of(model.bonds, jnp.asarray(u, dtype)), _state_of(model.bonds, jnp.asarray(v, dtype)),
                          jnp.asarray(t[i], dtype), coords, jnp.asarray(tip[i], dtype), half, band=band)
        bal = {key: np.asarray(val, float) for key, val in bal.items()}
        out["energy_flux"][i] = bal["flux"] + bal["power"]
        out["convective_flux"][i] = bal["convective"]
        out["softening_power"][i] = bal["softened_rate"]
        out["softened_energy"][i] = bal["softened_energy"]
        if moving[i]:
            out["energy_release_rate_boxes"][i] = out["energy_flux"][i] / V[i] + bal["convective"]
        x1, delta = opening_profile(scene.positions, u, h, run.symmetric)
        for w, (lo, hi) in enumerate(windows):
            fit = fit_opening(x1, delta, tip[i], lo * eps, hi * eps)
            if (lo, hi) == COD_WINDOW:
                out["cod_tip"][i] = fit["x0"]
            if moving[i] and math.isfinite(fit["A"]):
                K = float(lefm.stress_intensity_from_opening(fit["A"], V[i], E, rho, nu))
                out["stress_intensity_cod_windows"][i, w] = K
                out["energy_release_rate_cod_windows"][i, w] = float(lefm.energy_release_rate(K, V[i], E, rho, nu))
        if log is not None:
            log(f"t = {t[i] * 1e6:.0f} us: G_box = {out['energy_release_rate_boxes'][i]} J/m^2")

    f = open_results(run.path)
    with f:
        snaps = f["snapshots"]
        if "u" not in snaps or "v" not in snaps:
            raise ValueError(f"{run.path} holds no u and v snapshots: run with fields including u and v")
        for k, ts in enumerate(run.snapshot_t):
            i = int(np.argmin(np.abs(t - ts)))
            if abs(t[i] - ts) <= 1e-9:
                measure_frame(i, snaps["u"][k], snaps["v"][k])
    main = list(boxes).index(MAIN_BOX) if MAIN_BOX in boxes else nb // 2
    cw = list(windows).index(COD_WINDOW) if COD_WINDOW in windows else nw // 2
    out["energy_release_rate"] = out["energy_release_rate_boxes"][:, main]
    out["energy_release_rate_cod"] = out["energy_release_rate_cod_windows"][:, cw]
    out["stress_intensity_cod"] = out["stress_intensity_cod_windows"][:, cw]
    out["attrs"] = {"box_sides_eps": list(boxes), "main_box_eps": boxes[main],
                    "cod_windows_eps": [list(x) for x in windows], "cod_window_eps": list(windows[cw]),
                    "E": E, "nu": nu, "rho": rho, "c_R": waves["c_R"], "speed_window": SPEED_WINDOW}
    return out


def write_release_rates(path, rates: dict) -> None:
    """Store ``rates`` (``release_rates``) as ``/series/<name>`` in the results file, with the
    settings as attributes of ``/series/energy_release_rate``."""
    from ..io.hdf5 import write_series

    write_series(path, {k: v for k, v in rates.items() if k != "attrs"}, rates["attrs"], "energy_release_rate")


def propagation_window(t, tip, l0: float, eps: float, width: float, margin: float = EDGE_MARGIN):
    """Save mask of the running crack: from the tip one horizon past the notch ``l0`` until it
    is ``margin`` horizons from the far edge ``x1 = width``."""
    t, tip = np.asarray(t, float), np.asarray(tip, float)
    t0 = initiation_time(t, tip, l0, eps)
    if t0 is None:
        return np.zeros(len(t), bool)
    far = np.nonzero(tip >= width - margin * eps)[0]
    t1 = t[far[0]] if len(far) else t[-1]
    return (t >= t0) & (t <= t1)


def kinetic_relation(path, rates: dict | None = None) -> dict:
    """``G/Gc`` over the propagation window for each method (mean, std, min, max), the
    speeds, and the energy in softened bonds per unit crack extension."""
    run = open_run(path)
    if rates is None:
        rates = {k: run.series[k] for k in SERIES_KEYS if k in run.series}
        if "energy_release_rate" not in rates:
            rates = release_rates(path)
    a = run.attrs
    eps = run.horizon
    Gc = lattice_toughness(a)
    t, tip = run.series["t"].astype(float), run.series["crack_tip"].astype(float)
    window = propagation_window(t, tip, run.notch_length, eps, float(a.get("width", 0.1)))
    E, nu, _ = effective_young(a)
    c_R = lefm.wave_speeds(E, float(a["rho"]), nu)["c_R"]

    def stats(x, within=window):
        x = np.asarray(x, float)[within]
        x = x[np.isfinite(x)]
        if not len(x):
            return {"mean": None, "std": None, "min": None, "max": None, "n": 0}
        return {"mean": float(x.mean()), "std": float(x.std()), "min": float(x.min()), "max": float(x.max()),
                "n": int(len(x))}

    boxes = np.asarray(rates["energy_release_rate_boxes"], float)
    with warnings.catch_warnings():  # saves without a moving tip are all-NaN rows
        warnings.simplefilter("ignore", RuntimeWarning)
        spread = (np.nanmax(boxes, axis=1) - np.nanmin(boxes, axis=1)) / np.abs(np.nanmean(boxes, axis=1))
    V = np.asarray(rates["tip_speed"], float)
    D = np.asarray(rates["softened_energy"], float)
    sel = window & np.isfinite(D)
    slope = float(np.polyfit(tip[sel], D[sel], 1)[0]) if sel.sum() >= 3 else None
    out = {"file": run.path, "horizon": eps, "m": a.get("m"), "preset": a.get("preset"), "Gc_lattice": Gc, "c_R": c_R,
           "window_us": [float(t[window][0] * 1e6), float(t[window][-1] * 1e6)] if window.any() else None,
           "G_box_over_Gc": stats(rates["energy_release_rate"] / Gc),
           "G_cod_over_Gc": stats(rates["energy_release_rate_cod"] / Gc),
           "G_cod_long_ligament_over_Gc": stats(rates["energy_release_rate_cod"] / Gc, window & (tip < LONG_LIGAMENT_TIP)),
           "box_spread": stats(spread),
           "V_over_c_R": stats(V / c_R),
           "softened_energy_per_extension_over_Gc": None if slope is None else slope / Gc}
    for j, side in enumerate(BOX_SIDES[:boxes.shape[1]]):
        out[f"G_box{side:g}_over_Gc"] = stats(boxes[:, j] / Gc)
    cods = np.asarray(rates["energy_release_rate_cod_windows"], float)
    for j, (lo, hi) in enumerate(COD_WINDOWS[:cods.shape[1]]):
        out[f"G_cod{lo:g}-{hi:g}_over_Gc"] = stats(cods[:, j] / Gc)
    out["series"] = {"t": t[window].tolist(), "V_over_c_R": (V / c_R)[window].tolist(),
                     "G_box_over_Gc": (rates["energy_release_rate"] / Gc)[window].tolist(),
                     "G_cod_over_Gc": (rates["energy_release_rate_cod"] / Gc)[window].tolist()}
    return out


def add_release_rates(path, log=None, scene=None) -> dict | None:
    """Measure and store the release-rate series of a SEN results file that has ``u`` and
    ``v`` snapshots and none yet; returns them (None for a file without a crack line or
    without those snapshots).  ``scene``: the run's scene, if at hand."""
    f = open_results(path)
    with f:
        if "energy_release_rate" in f["series"]:
            return None
        usable = "crack_tip" in f["series"] and {"u", "v"} <= set(f["snapshots"])
    if not usable:
        return None
    rates = release_rates(path, log=log, scene=scene)
    write_release_rates(path, rates)
    return rates


def format_kinetic_table(rows) -> str:
    """``kinetic_relation`` rows (one per run) as a Markdown table."""
    def ms(d, spec="{:.3f}"):
        return "-" if not d or d.get("mean") is None else f"{spec.format(d['mean'])} +- {spec.format(d['std'])}"

    head = ["eps (mm)", "m", "preset", "window (us)", "V/c_R", "G_box/Gc (3 eps)", "G_box/Gc 2 / 4 eps",
            "box spread", "G_cod/Gc (2-5 eps)", "G_cod/Gc, tip < 52 mm", "G_cod/Gc 1-3 / 3-8 eps", "dD/dl / Gc",
            "Gc lattice (J/m^2)"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        w = r.get("window_us")
        mean = lambda key: "-" if not r.get(key) or r[key].get("mean") is None else f"{r[key]['mean']:.3f}"
        d = r.get("softened_energy_per_extension_over_Gc")
        out.append("| " + " | ".join([
            f"{r['horizon'] * 1e3:g}", f"{r['m']:g}", str(r.get("preset")), "-" if not w else f"{w[0]:.0f}-{w[1]:.0f}",
            ms(r["V_over_c_R"]), ms(r["G_box_over_Gc"]), f"{mean('G_box2_over_Gc')} / {mean('G_box4_over_Gc')}",
            ms(r["box_spread"], "{:.2f}"), ms(r["G_cod_over_Gc"]), ms(r.get("G_cod_long_ligament_over_Gc")),
            f"{mean('G_cod1-3_over_Gc')} / {mean('G_cod3-8_over_Gc')}",
            "-" if d is None else f"{d:.3f}", f"{r['Gc_lattice']:.1f}"]) + " |")
    return "\n".join(out)
