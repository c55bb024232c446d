"""Measurements of one run or of a pair of runs: on a run's crack-tip series (the windowed
tip speed, the initiation time), on its full-grid images (softening thickness, band
fraction, opening direction, separation line), and across two horizons (nesting of the
softening zones, which tip is ahead, the relative L2 distance of the displacements).

The definitions are those of the study's table, in ``analysis.summary``'s docstring;
the notation (``eps``, ``h``, ``l0``, ``l(t)``, ``SZ(t)``) is set there too.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.lefm import wave_speeds
from .images import FieldImage, cell_indices, restrict

#: Width of the window of the tip-speed fit, s.
SPEED_WINDOW = 40e-6
#: Advance of the tip past the notch that defines initiation, in grid spacings.
INITIATION_ADVANCE = 2.0


def rayleigh_speed(E: float, rho: float, nu: float = 0.25) -> dict:
    """Plane-strain ``{"c_R", "c_s", "c_l"}`` in m/s (``model.lefm.wave_speeds``)."""
    w = wave_speeds(E, rho, nu)
    return {k: w[k] for k in ("c_R", "c_s", "c_l")}




def windowed_speed(t, tip, window: float = SPEED_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed speed of the crack tip ``l(t)``: the least-squares slope of ``tip`` over
    ``|t_j - t_k| <= window/2``.

    Only saves ``t_k`` whose whole window lies inside ``[t_0, t_last]`` are returned (the
    results file's ``crack_speed`` series, ``dynamics.cracks.crack_speed``, is another
    quantity: the rate of the longest crack's path length at every save).

    Returns:
        ``(t_k, V(t_k))`` arrays (s, m/s).
    """
    t, tip = np.asarray(t, float), np.asarray(tip, float)
    half = 0.5 * window
    tol = 1e-9 * max(window, 1e-30) + 1e-12 * (abs(t[-1]) if len(t) else 0)
    out_t, out_v = [], []
    for k in range(len(t)):
        if t[k] - half < t[0] - tol or t[k] + half > t[-1] + tol:
            continue
        sel = np.abs(t - t[k]) <= half + tol
        if sel.sum() < 2:
            continue
        ts, ls = t[sel], tip[sel]
        dt = ts - ts.mean()
        out_t.append(t[k])
        out_v.append(float(np.sum(dt * (ls - ls.mean())) / np.sum(dt * dt)))
    return np.asarray(out_t), np.asarray(out_v)


def initiation_time(t, tip, l0: float, advance: float) -> float | None:
    """First time ``tip`` reaches ``l0 + advance``, linear between saves (None if never)."""
    t, tip = np.asarray(t, float), np.asarray(tip, float)
    thr = l0 + advance - 1e-12
    hit = np.nonzero(tip >= thr)[0]
    if len(hit) == 0:
        return None
    k = int(hit[0])
    if k == 0 or tip[k] == tip[k - 1]:
        return float(t[k])
    return float(t[k - 1] + (thr - tip[k - 1]) / (tip[k] - tip[k - 1]) * (t[k] - t[k - 1]))


def softening_thickness(img: FieldImage, x_from: float, x_to: float) -> dict:
    """Full-body thickness of the ``SZ`` band on the crack line (``summary`` docstring).

    Returns:
        ``{"thickness": mean (n_up + n_down) h, "column_measure": mean SZ count * h,
        "n_columns"}`` over the columns with ``x_from <= x1 <= x_to`` (None if none).
    """
    xs = img.xs
    cols = np.nonzero((xs >= x_from - 1e-12) & (xs <= x_to + 1e-12))[0]
    if len(cols) == 0:
        return {"thickness": None, "column_measure": None, "n_columns": 0}
    jl = img.line_row
    sz = img.soft[cols] == 1
    up = sz[:, jl:]
    down = sz[:, :jl][:, ::-1]
    n_up = np.where(up.all(axis=1), up.shape[1], np.argmin(up, axis=1))
    n_down = np.where(down.all(axis=1), down.shape[1], np.argmin(down, axis=1))
    thick = (n_up + n_down) * img.h
    return {"thickness": float(thick.mean()), "column_measure": float(sz.sum(axis=1).mean() * img.h),
            "n_columns": int(len(cols))}


def band_fraction(img: FieldImage, horizon: float) -> float | None:
    """Fraction of the ``SZ`` nodes with ``|x2| < horizon`` (None if ``SZ`` is empty)."""
    sz = img.soft == 1
    n = int(sz.sum())
    if n == 0:
        return None
    inside = np.abs(img.ys) < horizon
    return float(sz[:, inside].sum() / n)


def opening_direction(img: FieldImage, x_from: float, x_to: float) -> dict:
    """Hypothesis 3: displacement of the rows ``x2 = +-h/2`` directed away from the line.

    Returns:
        ``{"fraction": share of nodes with u2 sign(x2) > 0, "n": nodes counted,
        "opening_mean": mean u2(+h/2) - u2(-h/2) over the columns (m)}`` over
        ``x_from < x1 <= x_to``; fraction None if no node.
    """
    xs = img.xs
    cols = (xs > x_from + 1e-12) & (xs <= x_to + 1e-12)
    jl = img.line_row
    u_up = img.u[cols, jl, 1]
    u_dn = img.u[cols, jl - 1, 1] if jl >= 1 else np.full(int(cols.sum()), np.nan)
    away = np.concatenate([u_up[np.isfinite(u_up)] > 0, u_dn[np.isfinite(u_dn)] < 0])
    jump = (u_up - u_dn)[np.isfinite(u_up) & np.isfinite(u_dn)]
    return {"fraction": float(away.mean()) if away.size else None, "n": int(away.size),
            "opening_mean": float(jump.mean()) if jump.size else None}


def separation_line(img: FieldImage, x_from: float, x_to: float) -> dict:
    """Where each column opens: the line of the largest jump of ``u2`` (``summary`` docstring).

    Returns:
        ``{"x2_abs_mean": mean |x2| of the line (m), "opening_mean": mean jump (m),
        "n_columns"}`` over ``x_from < x1 <= x_to``; None values if no column.
    """
    xs = img.xs
    cols = np.nonzero((xs > x_from + 1e-12) & (xs <= x_to + 1e-12))[0]
    if len(cols) == 0:
        return {"x2_abs_mean": None, "opening_mean": None, "n_columns": 0}
    jump = np.diff(img.u[cols, :, 1], axis=1)  # (columns, ny - 1): line between rows j and j+1
    ok = np.isfinite(jump).any(axis=1)
    if not ok.any():
        return {"x2_abs_mean": None, "opening_mean": None, "n_columns": 0}
    jump = np.where(np.isfinite(jump[ok]), jump[ok], -np.inf)
    jj = np.argmax(jump, axis=1)
    line = img.y0 + (jj + 1) * img.h
    return {"x2_abs_mean": float(np.mean(np.abs(line))), "opening_mean": float(np.mean(jump.max(axis=1))),
            "n_columns": int(ok.sum())}


def nesting_fraction(fine: FieldImage, coarse: FieldImage) -> dict:
    """Fraction of the fine ``SZ`` nodes whose containing coarse cell is in the coarse ``SZ``.

    Returns:
        ``{"fraction", "n": fine SZ nodes, "fraction_material": the same among the fine SZ
        nodes whose coarse cell holds a node, "n_material"}``; fractions None where the
        count is 0.  The notch is ``2 eps`` wide, so near its corners a fine ``SZ`` node can
        lie in the coarse notch, where the coarse model has no material.
    """
    I, J = np.nonzero(fine.soft == 1)
    if len(I) == 0:
        return {"fraction": None, "n": 0, "fraction_material": None, "n_material": 0}
    pts = np.stack([fine.xs[I], fine.ys[J]], axis=1)
    i, j = cell_indices(pts, coarse.h, coarse.x0, coarse.y0)
    nx, ny = coarse.soft.shape
    ok = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    state = np.full(len(I), -1, np.int8)
    state[ok] = coarse.soft[i[ok], j[ok]]
    inside, material = state == 1, state >= 0
    return {"fraction": float(inside.mean()), "n": int(len(I)),
            "fraction_material": float(inside.sum() / material.sum()) if material.any() else None,
            "n_material": int(material.sum())}


def tip_ahead(t1, tip1, t2, tip2, h2: float, l0: float) -> dict:
    """The coarser run's (2) tip ahead of the finer run's (1), save by save.

    Saves are matched by time (within a tenth of the smaller save spacing); counted are
    those where ``max(l1, l2) > l0``.

    Returns:
        ``{"fraction": share with l1 <= l2 + h2/2, "n_saves", "largest_violation":
        max(l1 - l2 - h2/2, 0) in m}``; fraction None if no save counts.
    """
    t1, tip1, t2, tip2 = (np.asarray(a, float) for a in (t1, tip1, t2, tip2))
    if len(t1) == 0 or len(t2) == 0:
        return {"fraction": None, "n_saves": 0, "largest_violation": None}
    k = np.argmin(np.abs(t2[None, :] - t1[:, None]), axis=1)
    spacing = min(np.min(np.diff(t1)) if len(t1) > 1 else np.inf, np.min(np.diff(t2)) if len(t2) > 1 else np.inf)
    tol = 0.1 * spacing if np.isfinite(spacing) else 1e-12
    match = np.abs(t2[k] - t1) <= tol
    l1, l2 = tip1[match], tip2[k[match]]
    moved = np.maximum(l1, l2) > l0 + 1e-12
    l1, l2 = l1[moved], l2[moved]
    if len(l1) == 0:
        return {"fraction": None, "n_saves": 0, "largest_violation": None}
    excess = l1 - l2 - 0.5 * h2
    return {"fraction": float(np.mean(excess <= 1e-12)), "n_saves": int(len(l1)),
            "largest_violation": float(max(excess.max(), 0.0))}



def relative_l2_distance(fine: FieldImage, coarse: FieldImage) -> dict:
    """``||u_coarse - R u_fine|| / ||u_coarse||`` on the coarse cells (``summary`` docstring).

    Returns:
        ``{"relative", "absolute" (m^2), "n_cells"}``, or ``{"relative": None, "reason"}``
        when the grids are not nested.
    """
    r = coarse.h / fine.h
    if abs(r - round(r)) > 1e-6 or round(r) < 1 or abs(fine.x0 - coarse.x0) > 1e-9 or abs(fine.y0 - coarse.y0) > 1e-9:
        return {"relative": None, "reason": "grids not nested"}
    r = int(round(r))
    mean, complete = restrict(fine.u, r)
    nx, ny = coarse.soft.shape
    mean, complete = mean[:nx, :ny], complete[:nx, :ny]
    ok = complete & (coarse.soft >= 0) & np.isfinite(coarse.u).all(axis=-1)
    if not ok.any():
        return {"relative": None, "reason": "no common cells"}
    diff = coarse.u[ok] - mean[ok]
    num = math.sqrt(float(np.sum(diff * diff)) * coarse.h ** 2)
    den = math.sqrt(float(np.sum(coarse.u[ok] ** 2)) * coarse.h ** 2)
    return {"relative": num / den if den > 0 else None, "absolute": num, "n_cells": int(ok.sum())}
