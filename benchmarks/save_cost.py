"""The cost of a save, in steps: a frame of series only, and a frame with a snapshot.

For the mirrored SEN in float32 at three sizes (about 1e4, 1e5 and 1e6 integrated nodes),
each written to a results file:

* ``step``: wall time per step of a run with one save at its end (the step alone);
* ``series``: the extra wall time per save of the same run saving series every block of
  ``BLOCK`` steps and a snapshot only at its end, in steps; with the series frames batched
  (``driver.BATCH_FRAMES`` frames per compiled program, one flush per batch) and frame by
  frame (``BATCH_FRAMES = 1``, the dispatch of pdjax 0.3);
* ``snapshot``: the same with a snapshot (u, v, damage, softening, failed) at every save;
* the same three in CPU time (``*_cpu_steps``: the process's user + system time, all its
  threads, in CPU time per step), which other jobs on a shared machine disturb less than
  the wall time.

Each configuration runs once to compile, then ``--repeats`` times (default 1); the fastest
timed run counts (on a shared machine, the least disturbed).

    python -m benchmarks.save_cost [--sizes 5e-3,1.25e-3,0.5e-3] [--saves 48] [--repeats 1] [--out save_cost.json]
    python -m benchmarks.save_cost --m 6 --sizes 5e-3 ...                 # the SEN at m = 6 (grouped offsets)
    python -m benchmarks.save_cost --deck benchmarks/data/plate3d_mirrored.toml \
        --set 'precision="float32"' --sizes 1.5e-3 ...                    # a 3-D deck at m = 3

``--deck`` runs a deck (a file or a bundled name) instead of the SEN, ``--sizes`` setting its
horizon and each ``--set`` overriding a key as ``pdjax run --set`` does.

To compare with another checkout, run this script with that checkout's package first on the
path (``PYTHONPATH=<checkout> python -m benchmarks.save_cost --out <name>.json``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

from .common import machine, package_commit, write_result

BLOCK = 4          # steps per save
SAVES = 48         # saves of the saving runs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="5e-3,1.25e-3,0.5e-3", help="horizons, m (m = 4)")
    parser.add_argument("--saves", type=int, default=SAVES, help="saves of the saving runs")
    parser.add_argument("--repeats", type=int, default=1, help="timed runs of each configuration (the fastest counts)")
    parser.add_argument("--out", default="save_cost.json", help="results file in benchmarks/results, or a path")
    parser.add_argument("--m", type=float, default=4.0, help="the SEN's horizon over grid spacing")
    parser.add_argument("--deck", help="a deck (file or bundled name) instead of the SEN; --sizes set its horizon")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a deck override (repeatable)")
    args = parser.parse_args(argv)
    saves = args.saves
    import pdjax
    import pdjax.driver as driver

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for horizon in (float(x) for x in args.sizes.split(",")):
            if args.deck:
                from pdjax.scenes.deck import load_deck
                scene = load_deck(args.deck, [f"horizon={horizon!r}", *args.set])
            else:
                scene = pdjax.sen(horizon=horizon, m=args.m, precision="float32", symmetric=True)
            dt = pdjax.driver.resolve_time_step(scene, "auto")
            t_end = BLOCK * saves * dt

            def timed(save_every, snapshot_every, batch):
                driver.BATCH_FRAMES = batch
                best, cpu = float("inf"), float("inf")
                for attempt in range(1 + args.repeats):  # the first compiles
                    out = os.path.join(tmp, f"r{attempt}.h5")
                    t0, c0 = time.perf_counter(), time.process_time()
                    pdjax.simulate(scene, t_end=t_end, dt=dt, save_every=save_every, out=out, overwrite=True,
                                   snapshot_every=snapshot_every, progress=False, xdmf=False)
                    if attempt:
                        best, cpu = min(best, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
                return best, cpu

            alone, alone_cpu = timed(t_end, 1, 64)
            step, step_cpu = alone / (BLOCK * saves), alone_cpu / (BLOCK * saves)
            row = {"horizon": horizon, "m": scene.meta.get("m", args.m),
                   "dim": scene.model.bonds.dim, "nodes": scene.n_nodes, "bonds": scene.meta["n_bonds"],
                   "step_ms": 1e3 * step, "step_cpu_ms": 1e3 * step_cpu}
            for name, snapshot_every, batch in (("series_batched", saves + 1, 64), ("series_per_frame", saves + 1, 1),
                                               ("snapshot", 1, 64)):
                wall, cpu = timed(BLOCK * dt, snapshot_every, batch)
                row[f"{name}_steps"] = (wall - alone) / (saves - 1) / step
                row[f"{name}_cpu_steps"] = (cpu - alone_cpu) / (saves - 1) / step_cpu
            driver.BATCH_FRAMES = 64
            rows.append(row)
            print(f"eps = {horizon * 1e3:g} mm, {row['nodes']:,} nodes: step {row['step_ms']:.2f} ms; a save costs "
                  f"{row['series_batched_steps']:.2f} steps (series, batched), {row['series_per_frame_steps']:.2f} "
                  f"(series, frame by frame), {row['snapshot_steps']:.2f} (snapshot); in CPU time (all threads) "
                  f"{row['series_batched_cpu_steps']:.2f}, {row['series_per_frame_cpu_steps']:.2f}, "
                  f"{row['snapshot_cpu_steps']:.2f} steps of {row['step_cpu_ms']:.2f} CPU ms", flush=True)
    data = {"machine": machine(), "block": BLOCK, "saves": saves, "repeats": args.repeats,
            "scene": args.deck or f"sen m = {args.m:g}", "set": args.set, "load": os.getloadavg(),
            "pdjax": package_commit(pdjax),
            "rows": rows}
    if os.sep in args.out:
        import json
        with open(args.out, "w") as f:
            json.dump(data, f, indent=1)
        path = args.out
    else:
        path = write_result(args.out, data)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
