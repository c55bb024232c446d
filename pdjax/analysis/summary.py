"""The study summary: numbers for the paper's hypotheses, read from the results files of a
horizon study.

``summarize(files)`` reads the HDF5 files of a study (``study.run_study``; layout in
``io/hdf5.py``) and nothing else: no re-simulation.  ``table.format_table(summary)`` prints
it as Markdown.  The definitions below are those of the table; ``metrics`` measures them,
``lattice`` gives ``E_eff``, ``runs`` reads the files and ``images`` puts the snapshots on
the full grid.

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
  ``|t_j - t_k| <= w/2`` (``metrics.windowed_speed``, ``w = SPEED_WINDOW = 40 us``, 5 saves
  at 10 us; a smoothed central difference), at the saves whose window lies inside the run; ``V_max`` is its
  maximum and ``V_max / c_R`` its ratio to the Rayleigh speed.
* ``c_R``: the root of the Rayleigh equation ``(2 - xi)^2 = 4 sqrt(1 - xi) sqrt(1 - kappa
  xi)``, ``xi = c_R^2 / c_s^2``, ``kappa = c_s^2 / c_l^2``, ``c_s^2 = mu / rho``,
  ``c_l^2 = (lambda + 2 mu) / rho`` (plane strain, ``nu = 1/4``), with the Young modulus
  ``E_eff`` of the simulated lattice (``lattice.effective_young``: the virtual test of the
  run's ``c``, ``beta``, ``m``; about 2 E for the "paper" preset), or the attribute ``E`` where the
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

import math
import os

import numpy as np

from .lattice import effective_young
from .metrics import (INITIATION_ADVANCE, SPEED_WINDOW, band_fraction, initiation_time, nesting_fraction,
                      opening_direction, rayleigh_speed, relative_l2_distance, separation_line,
                      softening_thickness, tip_ahead, windowed_speed)
from .runs import RunFile, open_run

#: Times of the paper's figures, s.
TIMES = (460e-6, 520e-6)
#: A time used more than this far from the one asked for is flagged in the table, s.
TIME_TOLERANCE = 0.5e-6


def time_key(t: float) -> str:
    """The key of time ``t`` (s) in the summary: ``"460us"``."""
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


def summarize_run(run: RunFile, times=TIMES, window: float = SPEED_WINDOW,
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
    tc, V = windowed_speed(ts, tips, window) if len(ts) > 1 else (np.zeros(0), np.zeros(0))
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
        out["at"][time_key(t)] = row
    return out


def pair_time(fine: RunFile, coarse: RunFile, t: float) -> tuple[float, float] | None:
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
    images = {}  # (run index, snapshot time asked) -> FieldImage; the times are exact saved floats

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
                    pair["nesting"][time_key(t)] = {"fraction": None, "n": 0, "fraction_material": None, "n_material": 0,
                                                "t_used_fine": None, "t_used_coarse": None}
                    continue
                pair["nesting"][time_key(t)] = {**nesting_fraction(imf, imc), "t_used_fine": imf.t, "t_used_coarse": imc.t}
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
                entry["distance"][time_key(t)] = {"relative": None, "t_used_fine": None, "t_used_coarse": None}
                continue
            d = relative_l2_distance(imf, imc)
            d.update(t_used_fine=imf.t, t_used_coarse=imc.t)
            entry["distance"][time_key(t)] = d
        images = {k: v for k, v in images.items() if k[0] > a}
        summary["convergence"]["pairs"].append(entry)
    cp = summary["convergence"]["pairs"]
    for p, q in zip(cp, cp[1:]):
        rate = {"pairs": [[p["eps_fine"], p["eps_coarse"]], [q["eps_fine"], q["eps_coarse"]]]}
        for t in times:
            da, db = p["distance"][time_key(t)]["relative"], q["distance"][time_key(t)]["relative"]
            ok = da is not None and db is not None and da > 0 and db > 0
            rate[time_key(t)] = math.log(da / db) / math.log(p["eps_fine"] / q["eps_fine"]) if ok else None
        summary["convergence"]["rates"].append(rate)
    return json_safe(summary)
