"""Initiation of the SEN crack against LEFM: quasi-static estimate, the stress-wave-loaded
elastic plate, and the cohesive runs of the study.

    python -m benchmarks.initiation [--study runs/study] [--horizons 2.5e-3,1.25e-3]

1. Quasi-static: ``K_I(t) = F sigma(t) sqrt(pi a)`` with Tada's factor and the ramp
   ``sigma = f0 t``; initiation when ``K_I = K_Ic = sqrt(E Gc/(1 - nu^2))``.
2. Stress waves: the same plate, load and slit, but elastic (``c`` times 1e6 and ``beta``
   times 1e-6: the same ``c beta``, so the same lattice E, and a softening strain 1000
   times larger that the run never reaches).  ``K_I(t)`` of the stationary slit from its
   opening (``energy_release.fit_opening`` behind the slit tip, static near-tip field);
   initiation when it reaches ``K_Ic``.  The ratio of that ``K_I(t)`` to the quasi-static
   one measures what inertia does to the load on the tip.
3. The study's runs: the time the tip has moved ``2 h`` and ``eps`` past the slit tip.

Writes ``benchmarks/results/initiation.json``.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import benchmarks  # noqa: F401  (the benchmarks package turns x64 on)
from benchmarks.common import write_result



def crossing_time(t, K, level):
    """First time ``K(t)`` reaches ``level`` (linear interpolation), or None."""
    t, K = np.asarray(t, float), np.asarray(K, float)
    idx = np.nonzero(np.isfinite(K) & (K >= level))[0]
    if not len(idx) or idx[0] == 0:
        return None
    i = idx[0]
    return float(t[i - 1] + (level - K[i - 1]) * (t[i] - t[i - 1]) / (K[i] - K[i - 1]))


def elastic_companion(eps: float, t_end: float, out_dir: str) -> dict:
    import pdjax
    from pdjax.analysis.energy_release import COD_WINDOWS, fit_opening, opening_profile
    from pdjax.model import lefm

    base = pdjax.sen(horizon=eps, precision="float32", symmetric=True)
    a = base.attrs()
    scene = pdjax.sen(horizon=eps, precision="float32", symmetric=True, c=a["c"] * 1e6, beta=a["beta"] * 1e-6)
    path = os.path.join(out_dir, f"elastic_eps{eps * 1e3:g}mm.h5")
    t0 = time.perf_counter()
    res = pdjax.simulate(scene, t_end=t_end, dt="auto", save_every=10e-6, out=path, fields=("u", "softening"),
                         progress=False, xdmf=False)
    wall = time.perf_counter() - t0
    E, nu, rho = a["E"], 0.25, a["rho"]
    l0, h = a["notch_length"], a["h"]
    ts = np.asarray(res.snapshots["t"], float)
    K = {f"{lo:g}-{hi:g}": [] for lo, hi in COD_WINDOWS}
    for k in range(len(ts)):
        x1, delta = opening_profile(np.asarray(scene.positions), np.asarray(res.snapshots["u"][k], float), h, True)
        for lo, hi in COD_WINDOWS:
            fit = fit_opening(x1, delta, l0, lo * eps, hi * eps)
            K[f"{lo:g}-{hi:g}"].append(float(lefm.stress_intensity_from_opening(fit["A"], 0.0, E, rho, nu))
                                       if math.isfinite(fit["A"]) else math.nan)
    softened = int(np.asarray(res.series["softened_nodes"]).max())
    return {"horizon": eps, "path": path, "wall_s": wall, "t": ts.tolist(), "K": K, "softened_nodes_max": softened}


def main(argv=None) -> int:
    from pdjax.analysis.metrics import initiation_time
    from pdjax.analysis.runs import open_run
    from pdjax.analysis.study import run_file
    from pdjax.model import lefm

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", default="runs/study", help="folder of the study's results files")
    p.add_argument("--horizons", default="2.5e-3,1.25e-3", help="horizons of the elastic companion runs")
    p.add_argument("--out-dir", default="runs/initiation")
    p.add_argument("--t-end", type=float, default=400e-6)
    args = p.parse_args(argv)
    os.makedirs(args.out_dir, exist_ok=True)
    E, Gc, nu, a, W, f0, ramp = 3.24e9, 500.0, 0.25, 0.025, 0.1, 1e10, 350e-6
    qs = lefm.quasi_static_initiation(E, Gc, a, W, f0, nu)
    print(f"quasi-static: K_Ic = {qs['K_Ic'] / 1e6:.4f} MPa m^1/2, F = {qs['F']:.4f}, sigma_c = "
          f"{qs['sigma_c'] / 1e6:.3f} MPa, t_c = {qs['t_c'] * 1e6:.1f} us")
    K_qs = lambda t: qs["F"] * f0 * np.minimum(t, ramp) * math.sqrt(math.pi * a)
    out = {"quasi_static": qs, "load": {"f0": f0, "ramp_time": ramp, "a": a, "width": W}, "elastic": [], "study": []}
    for eps in [float(x) for x in args.horizons.split(",") if x.strip()]:
        el = elastic_companion(eps, args.t_end, args.out_dir)
        t = np.asarray(el["t"])
        el["t_K_Ic"] = {w: crossing_time(t, K, qs["K_Ic"]) for w, K in el["K"].items()}
        late = (t >= 250e-6) & (t <= 330e-6)
        el["K_over_quasi_static_250_330us"] = {w: float(np.nanmean(np.asarray(K)[late] / K_qs(t[late])))
                                               for w, K in el["K"].items()}
        out["elastic"].append(el)
        print(f"elastic eps = {eps * 1e3:g} mm ({el['wall_s']:.0f} s, softened nodes {el['softened_nodes_max']}): "
              f"K reaches K_Ic at {', '.join(f'{w} eps: ' + ('-' if v is None else f'{v * 1e6:.0f} us') for w, v in el['t_K_Ic'].items())}; "
              f"K / K_quasi-static over 250-330 us: {el['K_over_quasi_static_250_330us']}")
    for eps in (2.5e-3, 1.25e-3, 0.625e-3):
        path = run_file(args.study, eps)
        if not os.path.exists(path):
            continue
        run = open_run(path)
        s = run.series
        row = {"horizon": eps, "initiation_2h": initiation_time(s["t"], s["crack_tip"], run.notch_length, 2 * run.h),
               "initiation_eps": initiation_time(s["t"], s["crack_tip"], run.notch_length, eps),
               "first_softening": float(s["t"][np.nonzero(s["softened_nodes"] > 0)[0][0]])
               if np.any(s["softened_nodes"] > 0) else None}
        out["study"].append(row)
        print(f"cohesive eps = {eps * 1e3:g} mm: first softening {row['first_softening'] * 1e6:.0f} us, tip + 2h at "
              f"{row['initiation_2h'] * 1e6:.0f} us, tip + eps at {row['initiation_eps'] * 1e6:.0f} us")
    write_result("initiation.json", out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
