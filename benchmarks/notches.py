"""The SEN's three notch shapes at eps = 2.5 mm: where the crack runs and how thick its
softening zone is.

    .venv/bin/python -m benchmarks.notches [--horizon 2.5e-3] [--out-dir benchmarks/results/notches]

Runs ``pdjax sen --notch {slit,rectangle,rounded}`` (the default run's settings: mirrored
half, dt = auto, calibrated, T = 560 us), then reads each file with ``pdjax.analysis.summary``:
the crack tip at 460 and 520 us, the softening zone's thickness across the crack line (over
``x1`` from one horizon past the notch to one horizon behind the tip), the fraction of the
softening zone within one horizon of the line, the mean ``|x2|`` of the line where the body
opens (``separation_line``: 0 for a centre-line crack), and the maximum crack speed.  Prints
a table and writes ``notches.json`` (the HDF5 files stay in the folder, untracked).
"""

from __future__ import annotations

import argparse
import json
import os
import time

OUT = os.path.join(os.path.dirname(__file__), "results", "notches")


def main(argv=None) -> int:
    import pdjax
    from pdjax.analysis.runs import open_run
    from pdjax.analysis.summary import summarize_run

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizon", type=float, default=2.5e-3)
    p.add_argument("--out-dir", default=OUT)
    args = p.parse_args(argv)
    os.makedirs(args.out_dir, exist_ok=True)
    rows = {}
    for notch in ("slit", "rectangle", "rounded"):
        path = os.path.join(args.out_dir, f"sen_{notch}.h5")
        t0 = time.perf_counter()
        load = os.getloadavg()[0]
        scene = pdjax.sen(horizon=args.horizon, notch=notch, symmetric=True)
        pdjax.simulate(scene, t_end=560e-6, dt="auto", save_every=10e-6, out=path, progress=False)
        wall = time.perf_counter() - t0
        summary = summarize_run(open_run(path))
        eps = args.horizon
        row = {"notch": notch, "nodes": scene.n_nodes, "bonds": scene.meta["n_bonds"], "wall_s": wall,
               "load_before": load, "load_after": os.getloadavg()[0], "V_max_over_c_R": summary["V_max_over_c_R"],
               "initiation_us": None if summary["initiation_time"] is None else summary["initiation_time"] * 1e6}
        for key, at in summary["at"].items():
            row[key] = {k: at.get(k) for k in ("tip", "thickness_over_eps", "band_fraction", "face_x2_over_eps")}
        rows[notch] = row
        print(json.dumps(row))
    with open(os.path.join(args.out_dir, "notches.json"), "w") as f:
        json.dump({"horizon": args.horizon, "runs": rows}, f, indent=1)
    print(f"\n{'notch':10s} {'t (us)':>7s} {'tip (mm)':>9s} {'SZ thickness / eps':>19s} "
          f"{'SZ within eps':>14s} {'|x2| opening / eps':>19s}")
    for notch, row in rows.items():
        for key, at in row.items():
            if isinstance(at, dict):
                fmt = lambda x, s="{:.2f}": "-" if x is None else s.format(x)
                print(f"{notch:10s} {key:>7s} {fmt(at['tip'] and at['tip'] * 1e3, '{:.1f}'):>9s} "
                      f"{fmt(at['thickness_over_eps']):>19s} {fmt(at['band_fraction']):>14s} "
                      f"{fmt(at['face_x2_over_eps']):>19s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
