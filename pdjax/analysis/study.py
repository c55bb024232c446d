"""The paper's study: the single edge notch at several horizons (paper, section 6).

``run_study`` runs one resumable HDF5 file per horizon (``sen_eps<mm>.h5`` in ``out_dir``)
with checkpoints after every frame: run the same command again and it continues where it
stopped.  Each file then gets its energy release rate series (``energy_release``).
``summary.summarize`` reads the files (no re-simulation) into the table of the paper's
hypotheses and ``energy_release.kinetic_relation`` into the kinetic relation ``G/Gc``,
both written as ``summary.json`` beside them.

Default settings (see README, "The study"): m = 4, T = 560 us, saves and fields every 10 us
(the energy release rate is measured from the saved ``u`` and ``v``), the mirrored half
domain (the problem is symmetric about ``x2 = 0``; a full domain loses that symmetry to
round-off once bonds soften, docs/sen.md), float32 and ``dt = "auto"`` (0.4 x the
Gershgorin stability limit): the fastest settings of the accuracy sweep
(benchmarks/accuracy.py), checked at every horizon against a run at half the time step
(benchmarks/study_check.py).  The paper's settings: ``precision="float64", dt=2e-8``.
"""

from __future__ import annotations

import json
import os
import time

PAPER_HORIZONS = (2.5e-3, 1.25e-3, 0.625e-3)


def run_file(out_dir: str, horizon: float) -> str:
    return os.path.join(out_dir, f"sen_eps{horizon * 1e3:g}mm.h5")


def run_study(horizons=PAPER_HORIZONS, preset: str = "calibrated", out_dir: str = "study",
              dt="auto", t_end: float = 560e-6, save_every: float = 10e-6,
              snapshot_every: int = 1, symmetric: bool = True, precision: str = "float32",
              m: float = 4, progress: bool = True, log=print, notch: str = "slit") -> dict:
    """Run (or resume) the SEN problem at each horizon, then summarise.

    Returns:
        The summary dictionary (also written to ``out_dir/summary.json``).
    """
    import pdjax
    from .energy_release import add_release_rates, kinetic_relation
    from .summary import json_safe, summarize

    os.makedirs(out_dir, exist_ok=True)
    files, walls = [], {}
    for eps in horizons:
        path = run_file(out_dir, eps)
        scene = pdjax.sen(horizon=eps, m=m, preset=preset, precision=precision, symmetric=symmetric,
                          notch=notch)
        log(f"eps = {eps * 1e3:g} mm: {scene.n_nodes} nodes, {scene.meta['n_bonds']} bonds -> {path}")
        t0 = time.perf_counter()
        pdjax.simulate(scene, t_end=t_end, dt=dt, save_every=save_every, out=path,
                       snapshot_every=snapshot_every, progress=progress, checkpoint_every=1, resume=True)
        walls[f"{eps:g}"] = time.perf_counter() - t0
        if add_release_rates(path, scene=scene) is not None:
            log(f"eps = {eps * 1e3:g} mm: energy release rate measured ({time.perf_counter() - t0 - walls[f'{eps:g}']:.0f} s)")
        files.append(path)
    summary = summarize(files)
    summary["kinetic_relation"] = json_safe([kinetic_relation(f) for f in files])
    summary["wall_s_this_call"] = walls
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    return summary


def reduce_study(src_dir: str, dst_dir: str, times=None, fields=("u", "softening", "failed")) -> list:
    """Copy a study's files with every series but only the snapshots nearest ``times``
    (default: the paper's 460 and 520 us) and the given ``fields``, compressed: a study small
    enough to ship (``notebooks/study.ipynb`` reads it like the full one).  Displacements are
    kept to 10 nm (HDF5 scale-offset filter): a bond strain changes by at most 1e-4 at
    eps = 0.625 mm, against critical strains of 2e-2.  Returns the paths written."""
    import glob

    import numpy as np

    from ..io.hdf5 import open_results, write_reduced
    from .summary import TIMES

    times = TIMES if times is None else tuple(times)
    os.makedirs(dst_dir, exist_ok=True)
    out = []
    for src in sorted(glob.glob(os.path.join(src_dir, "sen_eps*mm.h5"))):
        dst = os.path.join(dst_dir, os.path.basename(src))
        with open_results(src) as f:
            ts = f["snapshots/t"][...]
        keep = {int(np.argmin(np.abs(ts - t))) for t in times} if len(ts) else set()
        write_reduced(src, dst, keep, fields, digits=8)  # 10 nm steps of u
        out.append(dst)
    return out
