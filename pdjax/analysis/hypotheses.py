"""Numbers for the paper's hypotheses, read from the results files of a horizon study.

``summarize(files)`` reads the HDF5 files of a study (``study.run_study``; layout in
``io.py``) and nothing else: no re-simulation.  ``format_table(summary)`` prints it as
Markdown.  The definitions below are those of the table.

Notation.  ``eps``: horizon; ``h``: grid spacing (node ``(i, j)`` at the cell centre
``(x0 + (i + 1/2) h, y0 + (j + 1/2) h)``, ``y0 = -height / 2``); ``l0``: the notch tip
(``notch_length``); ``l(t)``: the crack tip of ``diagnostics.py``, the largest ``x1`` over
softened nodes with ``|x2| < eps``, saved every ``save_every`` in ``series/crack_tip``;
``SZ(t)``: the softening zone of ``diagnostics.py`` (nodes with a bond at ``|S| >= S_c``,
broken bonds included), saved with the fields in ``snapshots/softening``.  A run of the
mirrored half (``symmetric``) holds the upper half ``x2 > 0``; it is mirrored to the full
body (``u1`` even, ``u2`` odd, ``SZ`` even) before anything is measured.  A quantity asked
for at time ``t`` uses the save nearest to ``t`` and reports the time it used (``t_used``);
a comparison of two runs uses the snapshot time common to both that is nearest to ``t``
(``pair_time``), so both fields are taken at the same time.

Per horizon:

* ``tip``: ``l(t)`` at 460 and 520 us.
* ``speed``: the crack speed ``V(t_k)``, the least-squares slope of ``l`` over the saves
  ``|t_j - t_k| <= w/2`` (``w = SPEED_WINDOW = 40 us``, 5 saves at 10 us; a smoothed
  central difference), at the saves whose window lies inside the run; ``V_max`` is its
  maximum and ``V_max / c_R`` its ratio to the Rayleigh speed.
* ``c_R``: the root of the Rayleigh equation ``(2 - xi)^2 = 4 sqrt(1 - xi) sqrt(1 - kappa
  xi)``, ``xi = c_R^2 / c_s^2``, ``kappa = c_s^2 / c_l^2``, ``c_s^2 = mu / rho``,
  ``c_l^2 = (lambda + 2 mu) / rho`` (plane strain, ``nu = 1/4``), with the Young modulus
  ``E_eff`` of the simulated lattice (``virtual_tests.measure`` of the run's ``c``,
  ``beta``, ``m``; about 2 E for the "paper" preset), or the attribute ``E`` where the
  virtual test is not available (``E_source`` says which).
* ``initiation``: the time at which ``l(t)`` first reaches ``l0 + INITIATION_ADVANCE h``
  (``2 h``), linearly interpolated between the two saves around the crossing;
  ``initiation_eps`` the same for an advance of one horizon ``eps`` (the tip creeps by a
  few ``h`` at the notch before it runs).
* ``thickness``: mean over the grid columns with ``l0 + eps <= x1 <= l(t) - eps`` (behind
  the tip, one horizon away from notch and tip) of the full-body ``x2``-extent of the run
  of ``SZ`` cells that contains the crack line: ``(n_up + n_down) h`` with ``n_up`` the
  number of consecutive ``SZ`` nodes upward from the first row above ``x2 = 0`` and
  ``n_down`` the same downward (0 if that row is not softened).  Reported over ``eps``;
  the paper expects ``2 eps``.  ``column_measure`` is the mean count of all ``SZ`` nodes of
  those columns times ``h`` (equal to the thickness unless softening is detached from the
  line), also reported over ``eps``.
* ``band_fraction`` (hypothesis 1: ``SZ`` lies in ``|x2| < eps``): the fraction of the
  ``SZ`` nodes with ``|x2| < eps``.
* ``opening`` (hypothesis 3, first part): among the nodes of the two rows adjacent to the
  crack line (``x2 = +-h/2``) with ``l0 < x1 <= l(t)``, the fraction whose ``u2`` points
  away from the line (``u2 sign(x2) > 0``); ``opening_mean`` is the mean jump
  ``u2(+h/2) - u2(-h/2)`` over those columns.  For a mirrored run the two rows are images
  of each other, so this is the fraction of the upper row with ``u2 > 0``.
* ``face`` (where the body actually separates): in each column with ``l0 < x1 <= l(t)``
  the line between two vertically adjacent nodes with the largest jump of ``u2``
  (``u2(j+1) - u2(j)``; the crack line ``x2 = 0`` is the one between ``x2 = -h/2`` and
  ``+h/2``); ``face_x2_over_eps`` is the mean ``|x2|`` of that line over ``eps`` (0: the
  crack opens on the crack line) and ``face_opening_mean`` the mean of that jump.

Per pair ``eps1 < eps2`` (all pairs):

* ``nesting`` (``SZ(eps1) subset SZ(eps2)``, paper Fig. "softzoneoverlap"): the fraction
  of ``SZ(eps1)`` nodes whose containing ``eps2``-grid cell holds an ``SZ(eps2)`` node;
  ``fraction_material`` the same among the ``SZ(eps1)`` nodes whose ``eps2`` cell holds a
  node at all (the notches, ``2 eps`` wide, differ: near the corners ``SZ(eps1)`` can lie
  in the coarser notch).
* ``tip_ahead`` (the larger horizon's tip ahead): over the saves common to both runs at
  which at least one tip has left the notch (``max(l1, l2) > l0``), the fraction where
  ``l1 <= l2 + h2/2`` (the finer tip is not beyond the cell of the coarser tip), and the
  largest violation ``max(l1 - l2 - h2/2, 0)``.

Per pair of successive horizons (convergence in ``eps``):

* ``distance``: ``||u(eps2) - R u(eps1)|| / ||u(eps2)||`` with ``R`` the restriction of
  the finer field to the coarser grid (mean of the ``r x r`` fine nodes of each coarse
  cell, ``r = h2 / h1``), ``||f||^2 = sum h2^2 |f|^2`` over the coarse cells where the
  coarse node and all ``r^2`` fine nodes exist (full body).
* ``rate``: for two successive distances ``d_a`` (coarser pair) and ``d_b``, with
  ``eps_a``, ``eps_b`` the finer horizons of the two pairs,
  ``log(d_a / d_b) / log(eps_a / eps_b)`` (``log2(d_a / d_b)`` for halved horizons): the
  observed order ``p`` of ``||u(eps) - u(eps/2)|| ~ eps^p``.

Hypothesis 2 (``SZ = F``) and the strain conditions of hypotheses 1 and 3 are measured on
the bond strains of the saved displacements by ``strains.strain_conditions``; the kinetic
relation by ``energy_release.kinetic_relation``.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

from ..io.hdf5 import FileSnapshots, open_results
from ..model.lefm import wave_speeds

#: Times of the paper's figures, s.
TIMES = (460e-6, 520e-6)
#: Width of the window of the crack-speed fit, s.
SPEED_WINDOW = 40e-6
#: Advance of the tip past the notch that defines initiation, in grid spacings.
INITIATION_ADVANCE = 2.0
#: A time used more than this far from the one asked for is flagged in the table, s.
TIME_TOLERANCE = 0.5e-6


# --------------------------------------------------------------------------- reading

class Run:
    """One results file (or an in-memory ``io.Result``), snapshots read on demand.

    Attributes:
        path: the file (None for a ``Result``).
        attrs: the root attributes.
        positions: ``(N, 2)`` node positions, m.
        series: dict of ``(F,)`` arrays (trimmed to a common length).
        snapshot_t: ``(S,)`` snapshot times, s (trimmed to the snapshots fully written).
        unlocked: the file was locked by a writer and was read without locking.
    """

    def __init__(self, source):
        from ..io.hdf5 import Result
        self._cache = {}
        self.unlocked = False
        if isinstance(source, Result) and isinstance(source.snapshots, FileSnapshots):
            source = source.snapshots.path  # a run written to a file: read it there, frame by frame
        if isinstance(source, Result):
            self.path, self._result = None, source
            self.attrs = dict(source.attrs)
            self.positions = np.asarray(source.positions, float)
            self.series = {k: np.asarray(v) for k, v in source.series.items()}
            snaps = source.snapshots
            n = min((len(snaps[k]) for k in ("t", "u", "softening") if k in snaps), default=0)
            self.snapshot_t = np.asarray(snaps.get("t", []), float)[:n]
        else:
            self.path, self._result = os.fspath(source), None
            f = open_results(self.path)
            self.unlocked = f.swmr_mode
            with f:
                self.attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
                self.positions = f["mesh/positions"][...]
                self.series = {k: f["series"][k][...] for k in f["series"]}
                g = f["snapshots"]
                n = min((g[k].shape[0] for k in ("t", "u", "softening") if k in g), default=0)
                self.snapshot_t = g["t"][:n] if "t" in g else np.zeros(0)
        if self.series:
            n = min(len(v) for v in self.series.values())
            self.series = {k: v[:n] for k, v in self.series.items()}

    # geometry -----------------------------------------------------------
    @property
    def horizon(self) -> float:
        return float(self.attrs["horizon"])

    @property
    def h(self) -> float:
        return float(self.attrs["h"])

    @property
    def notch_length(self) -> float:
        return float(self.attrs.get("notch_length", 0.025))

    @property
    def symmetric(self) -> bool:
        return bool(self.attrs.get("symmetric", False))

    @property
    def status(self) -> str:
        return str(self.attrs.get("status", "unknown"))

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    @property
    def origin(self) -> tuple:
        o = self.attrs.get("origin")
        if o is None:
            return 0.0, -float(self.attrs.get("height", 0.3)) / 2
        return float(o[0]), float(o[1])

    @property
    def shape(self) -> tuple:
        gs = self.attrs.get("grid_shape")
        if gs is not None:
            return int(gs[0]), int(gs[1])
        h = self.h
        return (int(round(float(self.attrs.get("width", 0.1)) / h)),
                int(round(float(self.attrs.get("height", 0.3)) / h)))

    # data ---------------------------------------------------------------
    def snapshot_index(self, t: float) -> int | None:
        """Index of the snapshot nearest to ``t`` (None if the file has none)."""
        if len(self.snapshot_t) == 0:
            return None
        return int(np.argmin(np.abs(self.snapshot_t - t)))

    def snapshot(self, k: int) -> dict:
        """``{"t", "u" (N, 2), "softening" (N,)}`` of snapshot ``k``."""
        if k not in self._cache:
            if self._result is not None:
                s = self._result.snapshots
                d = {"u": np.asarray(s["u"][k], float), "softening": np.asarray(s["softening"][k], bool)}
            else:
                f = open_results(self.path)
                with f:
                    d = {"u": f["snapshots/u"][k], "softening": f["snapshots/softening"][k].astype(bool)}
            d["t"] = float(self.snapshot_t[k])
            self._cache = {k: d}  # keep one: the finest files are large
        return self._cache[k]

    def image(self, t: float) -> "FieldImage | None":
        """The full-body ``FieldImage`` of the snapshot nearest to ``t``."""
        k = self.snapshot_index(t)
        if k is None:
            return None
        d = self.snapshot(k)
        return field_image(self.positions, d["u"], d["softening"], self.h, self.origin, self.shape,
                           self.symmetric, t=d["t"])

    def tip_at(self, t: float) -> tuple[float | None, float | None]:
        """``(l(t_used), t_used)`` from the series, nearest save to ``t``."""
        ts = self.series.get("t")
        if ts is None or len(ts) == 0:
            return None, None
        k = int(np.argmin(np.abs(ts - t)))
        return float(self.series["crack_tip"][k]), float(ts[k])


def open_run(source) -> Run:
    """A ``Run`` of a path or of an ``io.Result``."""
    return source if isinstance(source, Run) else Run(source)


# --------------------------------------------------------------------------- grid images

@dataclass
class FieldImage:
    """A snapshot on its full grid: cell ``(i, j)`` centred at ``(x0 + (i+1/2) h, y0 + (j+1/2) h)``.

    Attributes:
        h, x0, y0: spacing and lower-left corner of the grid, m.
        soft: ``(nx, ny)`` int8, 1 in ``SZ``, 0 outside it, -1 where there is no node.
        u: ``(nx, ny, 2)`` displacement, m, NaN where there is no node.
        t: the snapshot time, s.
    """

    h: float
    x0: float
    y0: float
    soft: np.ndarray
    u: np.ndarray
    t: float = float("nan")

    @property
    def xs(self) -> np.ndarray:
        return self.x0 + (np.arange(self.soft.shape[0]) + 0.5) * self.h

    @property
    def ys(self) -> np.ndarray:
        return self.y0 + (np.arange(self.soft.shape[1]) + 0.5) * self.h

    @property
    def line_row(self) -> int:
        """Index of the first row above ``x2 = 0``."""
        return int(round(-self.y0 / self.h))


def cell_indices(points, h: float, x0: float, y0: float) -> tuple[np.ndarray, np.ndarray]:
    """``(i, j)`` of the grid cells (spacing ``h``, corner ``(x0, y0)``) containing ``points``."""
    p = np.asarray(points, float)
    return (np.floor((p[:, 0] - x0) / h + 1e-9).astype(np.int64),
            np.floor((p[:, 1] - y0) / h + 1e-9).astype(np.int64))


def field_image(positions, u, softening, h: float, origin, shape, symmetric: bool, t: float = float("nan")):
    """Scatter node fields onto the full grid; a mirrored half is reflected across ``x2 = 0``
    (``u1`` even, ``u2`` odd, ``SZ`` even)."""
    x0, y0 = origin
    nx, ny = shape
    i, j = cell_indices(positions, h, x0, y0)
    soft = np.full((nx, ny), -1, np.int8)
    img = np.full((nx, ny, 2), np.nan)
    s = np.asarray(softening, bool).astype(np.int8)
    u = np.asarray(u, float)
    soft[i, j] = s
    img[i, j] = u
    if symmetric:
        jm = 2 * int(round(-y0 / h)) - 1 - j
        ok = (jm >= 0) & (jm < ny)
        soft[i[ok], jm[ok]] = s[ok]
        img[i[ok], jm[ok], 0] = u[ok, 0]
        img[i[ok], jm[ok], 1] = -u[ok, 1]
    return FieldImage(float(h), float(x0), float(y0), soft, img, float(t))


# --------------------------------------------------------------------------- metrics

def rayleigh_speed(E: float, rho: float, nu: float = 0.25) -> dict:
    """Plane-strain ``{"c_R", "c_s", "c_l"}`` in m/s (``model.lefm.wave_speeds``)."""
    w = wave_speeds(E, rho, nu)
    return {k: w[k] for k in ("c_R", "c_s", "c_l")}


@functools.lru_cache(maxsize=32)
def _lattice_young(c: float, beta: float, horizon: float, m: float, influence: str) -> tuple:
    from ..calibration.virtual_tests import measure
    mod = measure(c, beta, horizon, m, influence)
    return float(mod["E"]), float(mod["nu"])


def effective_young(attrs: dict) -> tuple[float, float, str]:
    """``(E, nu, source)``: the lattice's isotropic Young modulus and Poisson ratio from the
    elastic virtual test of the run's ``(c, beta, horizon, m, influence)``, or the attribute
    ``E`` with ``nu = 1/4`` when that test cannot be run."""
    try:
        E, nu = _lattice_young(float(attrs["c"]), float(attrs["beta"]), float(attrs["horizon"]),
                               float(attrs["m"]), str(attrs.get("influence", "normalized")))
        return E, nu, "lattice virtual test"
    except Exception as err:  # noqa: BLE001 - report, do not fail the table
        return float(attrs["E"]), 0.25, f"attribute E ({type(err).__name__})"


def crack_speed(t, tip, window: float = SPEED_WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed crack speed: the least-squares slope of ``tip`` over ``|t_j - t_k| <= window/2``.

    Only saves ``t_k`` whose whole window lies inside ``[t_0, t_last]`` are returned.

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
    """Full-body thickness of the ``SZ`` band on the crack line (module docstring).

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
    """Where each column opens: the line of the largest jump of ``u2`` (module docstring).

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


def restrict(fine_u: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean of the ``r x r`` fine cells of each coarse cell.

    Returns:
        ``(mean (nx/r, ny/r, 2), complete (nx/r, ny/r) bool)``: ``complete`` where all
        ``r^2`` fine cells hold a node.
    """
    nx, ny, c = fine_u.shape
    blocks = fine_u[: nx // r * r, : ny // r * r].reshape(nx // r, r, ny // r, r, c)
    finite = np.isfinite(blocks).all(axis=-1)
    complete = finite.all(axis=(1, 3))
    count = finite.sum(axis=(1, 3))[..., None]
    total = np.where(finite[..., None], blocks, 0.0).sum(axis=(1, 3))
    mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return mean, complete


def relative_l2_distance(fine: FieldImage, coarse: FieldImage) -> dict:
    """``||u_coarse - R u_fine|| / ||u_coarse||`` on the coarse cells (module docstring).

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


# --------------------------------------------------------------------------- summary

def _key(t: float) -> str:
    return f"{t * 1e6:g}us"


def json_safe(x):
    """JSON-safe: numpy scalars to floats, NaN to None."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def summarize_run(run: Run, times=TIMES, window: float = SPEED_WINDOW,
                  advance: float = INITIATION_ADVANCE) -> dict:
    """The per-horizon quantities of the module docstring for one run."""
    a = run.attrs
    eps, h, l0 = run.horizon, run.h, run.notch_length
    s = run.series
    ts, tips = s.get("t", np.zeros(0)), s.get("crack_tip", np.zeros(0))
    E, nu, source = effective_young(a)
    waves = rayleigh_speed(E, float(a["rho"]), nu)
    out = {"file": run.path, "horizon": eps, "h": h, "m": a.get("m"), "preset": a.get("preset"),
           "status": run.status, "complete": run.complete, "read_unlocked": run.unlocked,
           "t_last": float(ts[-1]) if len(ts) else None,
           "t_last_snapshot": float(run.snapshot_t[-1]) if len(run.snapshot_t) else None,
           "E_eff": E, "nu_eff": nu, "E_source": source, "E_attr": float(a["E"]),
           "c_R": waves["c_R"], "c_s": waves["c_s"], "c_l": waves["c_l"],
           "c_R_attr_E": rayleigh_speed(float(a["E"]), float(a["rho"]))["c_R"],
           "speed_window": window, "initiation_advance": advance * h,
           "initiation_time": initiation_time(ts, tips, l0, advance * h) if len(ts) else None,
           "initiation_time_eps": initiation_time(ts, tips, l0, eps) if len(ts) else None}
    tc, V = crack_speed(ts, tips, window) if len(ts) > 1 else (np.zeros(0), np.zeros(0))
    out["speed"] = {"t": tc.tolist(), "V": V.tolist()}
    if len(V):
        k = int(np.argmax(V))
        out.update(V_max=float(V[k]), t_V_max=float(tc[k]), V_max_over_c_R=float(V[k] / waves["c_R"]))
    else:
        out.update(V_max=None, t_V_max=None, V_max_over_c_R=None)
    out["at"] = {}
    for t in times:
        tip, t_tip = run.tip_at(t)
        row = {"t": t, "tip": tip, "t_used_tip": t_tip}
        img = run.image(t)
        if img is None or tip is None:
            row.update(t_used=None, thickness=None, thickness_over_eps=None, column_measure=None,
                       column_measure_over_eps=None,
                       n_columns=0, band_fraction=None, opening_fraction=None, opening_n=0, opening_mean=None,
                       face_x2_over_eps=None, face_opening_mean=None)
        else:
            tip_img = run.tip_at(img.t)[0]  # the tip at the snapshot's own time
            th = softening_thickness(img, l0 + eps, tip_img - eps)
            op = opening_direction(img, l0, tip_img)
            face = separation_line(img, l0, tip_img)
            row.update(t_used=img.t, tip_at_snapshot=tip_img, thickness=th["thickness"],
                       thickness_over_eps=None if th["thickness"] is None else th["thickness"] / eps,
                       column_measure=th["column_measure"], n_columns=th["n_columns"],
                       column_measure_over_eps=None if th["column_measure"] is None else th["column_measure"] / eps,
                       band_fraction=band_fraction(img, eps), opening_fraction=op["fraction"],
                       opening_n=op["n"], opening_mean=op["opening_mean"],
                       face_x2_over_eps=None if face["x2_abs_mean"] is None else face["x2_abs_mean"] / eps,
                       face_opening_mean=face["opening_mean"])
        out["at"][_key(t)] = row
    return out


def pair_time(fine: Run, coarse: Run, t: float) -> tuple[float, float] | None:
    """Snapshot times ``(t_fine, t_coarse)`` at which to compare two runs asked at ``t``.

    The snapshot time common to both runs (to 1 ns) nearest to ``t``; without a common
    one, each run's nearest.  None if a run has no snapshot."""
    a, b = np.asarray(fine.snapshot_t, float), np.asarray(coarse.snapshot_t, float)
    if len(a) == 0 or len(b) == 0:
        return None
    common = a[np.min(np.abs(a[:, None] - b[None, :]), axis=1) <= 1e-9]
    if len(common):
        tc = float(common[np.argmin(np.abs(common - t))])
        return tc, tc
    return float(a[np.argmin(np.abs(a - t))]), float(b[np.argmin(np.abs(b - t))])


def summarize(files, times=TIMES, window: float = SPEED_WINDOW, advance: float = INITIATION_ADVANCE) -> dict:
    """Read a study's results files into the hypothesis numbers (module docstring).

    Args:
        files: paths of results files (or ``io.Result`` objects), any order, one per horizon.
        times: the times of the snapshot quantities, s (the paper's 460 and 520 us).
        window: width of the crack-speed fit, s.
        advance: tip advance past the notch that defines initiation, in grid spacings.

    Returns:
        ``{"runs": [per horizon, largest first], "pairs": [every eps1 < eps2],
        "convergence": {"pairs": [successive], "rates": [...]}, "times", "skipped"}``.
        Files that cannot be read are listed in ``skipped`` with the reason.
    """
    runs, skipped = [], []
    for f in files:
        try:
            runs.append(open_run(f))
        except Exception as err:  # noqa: BLE001 - a study in progress may hold a broken file
            skipped.append({"file": os.fspath(f) if isinstance(f, (str, os.PathLike)) else repr(f),
                            "reason": f"{type(err).__name__}: {err}"})
    runs.sort(key=lambda r: -r.horizon)
    summary = {"times": list(times), "runs": [summarize_run(r, times, window, advance) for r in runs],
               "pairs": [], "convergence": {"pairs": [], "rates": []}, "skipped": skipped}
    images = {}

    def image(idx, t):
        if (idx, t) not in images:
            images[(idx, t)] = runs[idx].image(t)
        return images[(idx, t)]

    def pair_images(fine, coarse, t):
        tp = pair_time(runs[fine], runs[coarse], t)
        return (None, None) if tp is None else (image(fine, tp[0]), image(coarse, tp[1]))

    for a in range(len(runs)):          # coarse
        for b in range(a + 1, len(runs)):  # fine
            co, fi = runs[a], runs[b]
            pair = {"eps_fine": fi.horizon, "eps_coarse": co.horizon, "nesting": {}}
            for t in times:
                imf, imc = pair_images(b, a, t)
                if imf is None or imc is None:
                    pair["nesting"][_key(t)] = {"fraction": None, "n": 0, "fraction_material": None, "n_material": 0,
                                                "t_used_fine": None, "t_used_coarse": None}
                    continue
                pair["nesting"][_key(t)] = {**nesting_fraction(imf, imc), "t_used_fine": imf.t, "t_used_coarse": imc.t}
            pair["tip_ahead"] = tip_ahead(fi.series.get("t", []), fi.series.get("crack_tip", []),
                                          co.series.get("t", []), co.series.get("crack_tip", []),
                                          co.h, min(fi.notch_length, co.notch_length))
            summary["pairs"].append(pair)
        images = {k: v for k, v in images.items() if k[0] > a}  # free the coarse images no longer needed
    images = {}
    for a in range(len(runs) - 1):
        co, fi = runs[a], runs[a + 1]
        entry = {"eps_fine": fi.horizon, "eps_coarse": co.horizon, "distance": {}}
        for t in times:
            imf, imc = pair_images(a + 1, a, t)
            if imf is None or imc is None:
                entry["distance"][_key(t)] = {"relative": None, "t_used_fine": None, "t_used_coarse": None}
                continue
            d = relative_l2_distance(imf, imc)
            d.update(t_used_fine=imf.t, t_used_coarse=imc.t)
            entry["distance"][_key(t)] = d
        images = {k: v for k, v in images.items() if k[0] > a}
        summary["convergence"]["pairs"].append(entry)
    cp = summary["convergence"]["pairs"]
    for p, q in zip(cp, cp[1:]):
        rate = {"pairs": [[p["eps_fine"], p["eps_coarse"]], [q["eps_fine"], q["eps_coarse"]]]}
        for t in times:
            da, db = p["distance"][_key(t)]["relative"], q["distance"][_key(t)]["relative"]
            ok = da is not None and db is not None and da > 0 and db > 0
            rate[_key(t)] = math.log(da / db) / math.log(p["eps_fine"] / q["eps_fine"]) if ok else None
        summary["convergence"]["rates"].append(rate)
    return json_safe(summary)


# --------------------------------------------------------------------------- table

def _fmt(x, spec="{:.3g}", scale=1.0):
    return "-" if x is None else spec.format(x * scale)


def _at(value, t_used, t, spec="{:.3g}", scale=1.0):
    """A value, with the time it was taken at when that is not the time asked for."""
    s = _fmt(value, spec, scale)
    if value is not None and t_used is not None and abs(t_used - t) > TIME_TOLERANCE:
        s += f" (at {t_used * 1e6:.0f} us)"
    return s


def format_table(summary: dict) -> str:
    """The summary as Markdown tables: per horizon, per pair of horizons, and the rates."""
    times = summary.get("times", list(TIMES))
    keys = [_key(t) for t in times]
    tl = [f"{t * 1e6:g}" for t in times]
    out = []
    runs = summary.get("runs", [])
    head = (["eps (mm)", "status (t_last, us)"] + [f"tip {x} us (mm)" for x in tl]
            + ["initiation 2h (us)", "tip at notch + eps (us)", "V_max (m/s) [t, us]", "c_R (m/s)", "V_max/c_R"])
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        st = r["status"] if r["complete"] else f"{str(r['status'])[:24]}"
        row = [f"{r['horizon'] * 1e3:g}", f"{st} ({_fmt(r['t_last'], '{:.0f}', 1e6)})"]
        row += [_at(r["at"][k]["tip"], r["at"][k]["t_used_tip"], t, "{:.2f}", 1e3) for k, t in zip(keys, times)]
        row += [_fmt(r["initiation_time"], "{:.0f}", 1e6), _fmt(r.get("initiation_time_eps"), "{:.0f}", 1e6),
                "-" if r["V_max"] is None else f"{r['V_max']:.0f} [{r['t_V_max'] * 1e6:.0f}]",
                f"{r['c_R']:.0f}", _fmt(r["V_max_over_c_R"], "{:.2f}")]
        out.append("| " + " | ".join(row) + " |")
    cols = (("thickness_over_eps", "SZ thickness/eps", "{:.2f}", 1.0),
            ("column_measure_over_eps", "SZ nodes per column x h/eps", "{:.2f}", 1.0),
            ("band_fraction", "SZ in abs(x2)<eps", "{:.3f}", 1.0),
            ("opening_fraction", "u2 away", "{:.3f}", 1.0),
            ("opening_mean", "opening on x2=0 (um)", "{:.3g}", 1e6),
            ("face_x2_over_eps", "crack face abs(x2)/eps", "{:.2f}", 1.0),
            ("face_opening_mean", "face opening (um)", "{:.3g}", 1e6))
    if runs:
        head = ["eps (mm)", "t (us)"] + [c[1] for c in cols]
        out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in runs:
            for k, t in zip(keys, times):
                a = r["at"][k]
                tu = f"{t * 1e6:g}"
                if a["t_used"] is not None and abs(a["t_used"] - t) > TIME_TOLERANCE:
                    tu += f" (used {a['t_used'] * 1e6:.0f})"
                row = [f"{r['horizon'] * 1e3:g}", tu] + [_fmt(a.get(c[0]), c[2], c[3]) for c in cols]
                out.append("| " + " | ".join(row) + " |")
    if summary.get("runs"):
        srcs = sorted({r["E_source"] for r in summary["runs"]})
        out.append("")
        out.append(f"c_R from E_eff ({', '.join(srcs)}); V from a {summary['runs'][0]['speed_window'] * 1e6:g} us "
                   f"least-squares window; initiation: tip at notch + {INITIATION_ADVANCE:g} h.")
    pairs = summary.get("pairs", [])
    if pairs:
        dist = {(p["eps_fine"], p["eps_coarse"]): p for p in summary["convergence"]["pairs"]}
        head = (["eps1 < eps2 (mm)"] + [f"SZ1 in SZ2 {x} us [outside notch2]" for x in tl]
                + ["tip2 ahead (saves)", "largest violation (mm)"]
                + [f"L2 rel. distance {x} us" for x in tl])
        out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for p in pairs:
            row = [f"{p['eps_fine'] * 1e3:g} < {p['eps_coarse'] * 1e3:g}"]
            for k, t in zip(keys, times):
                n = p["nesting"][k]
                tu = n["t_used_fine"] if n["t_used_fine"] is not None and abs(n["t_used_fine"] - t) > TIME_TOLERANCE \
                    else n["t_used_coarse"]
                row.append(_at(n["fraction"], tu, t, "{:.3f}") + f" [{_fmt(n.get('fraction_material'), '{:.3f}')}]")
            ta = p["tip_ahead"]
            row += ["-" if ta["fraction"] is None else f"{ta['fraction']:.3f} of {ta['n_saves']}",
                    _fmt(ta["largest_violation"], "{:.2f}", 1e3)]
            d = dist.get((p["eps_fine"], p["eps_coarse"]))
            for k, t in zip(keys, times):
                if d is None:
                    row.append("-")
                else:
                    e = d["distance"][k]
                    tu = e.get("t_used_fine") if e.get("t_used_fine") is not None and \
                        abs(e["t_used_fine"] - t) > TIME_TOLERANCE else e.get("t_used_coarse")
                    row.append(_at(e["relative"], tu, t, "{:.3g}"))
            out.append("| " + " | ".join(row) + " |")
    rates = summary.get("convergence", {}).get("rates", [])
    if rates:
        head = ["pairs (mm)"] + [f"observed rate {x} us" for x in tl]
        out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rates:
            (f1, c1), (f2, c2) = r["pairs"]
            row = [f"({f1 * 1e3:g},{c1 * 1e3:g}) / ({f2 * 1e3:g},{c2 * 1e3:g})"]
            row += [_fmt(r[k], "{:.2f}") for k in keys]
            out.append("| " + " | ".join(row) + " |")
    for s in summary.get("skipped", []):
        out.append(f"\nskipped {s['file']}: {s['reason']}")
    return "\n".join(out)
