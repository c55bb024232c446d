"""The cost and the accuracy of gradients through the whole SEN run.

    .venv/bin/python -m benchmarks.inverse [--horizon 2.5e-3] [--t-end 5.6e-4] [--failure off,on]
        [--modes forward,reverse] [--reps 3] [--reverse-reps 1]

For the default scene (mirrored half, dt = auto, calibrated, float64) observed at 16 points
around the crack path every 10 us: the wall time of one forward ``observe`` and of one value
and gradient of ``sum(u)`` in ``(c, beta)`` (``observe_fn(...).value_and_grad``) in each
``--modes`` (forward: one JVP of the run per constant; reverse: ``jax.value_and_grad``
through the checkpointed run; ``pdjax/inverse/gradient.py``), both compiled, timed as
back-to-back pairs (forward run, then gradient) so that the ratio of each pair sees the same
load on a shared machine; the median ratio is reported.  The peak resident memory is taken
after each mode (the modes run in the order given, so list the cheaper first), and the
gradient is checked against central differences of relative steps ``--fd-steps``, with
failure off (exact) and on (the broken-bond mask held fixed).  Writes ``results/inverse.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import time

OUT = os.path.join(os.path.dirname(__file__), "results", "inverse.json")


def peak_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def timed(f, *args):
    import jax
    t0 = time.perf_counter()
    out = jax.block_until_ready(f(*args))
    return time.perf_counter() - t0, out


def main(argv=None) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import pdjax
    from pdjax.inverse.observe import observe_fn

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizon", type=float, default=2.5e-3)
    p.add_argument("--t-end", type=float, default=560e-6)
    p.add_argument("--failure", default="off,on")
    p.add_argument("--modes", default="forward,reverse")
    p.add_argument("--reps", type=int, default=3, help="timed (forward, gradient) pairs per mode")
    p.add_argument("--reverse-reps", type=int, default=1, help="timed pairs of the reverse mode (minutes each)")
    p.add_argument("--fd-steps", default="1e-6,1e-7",
                   help="relative steps of the central differences (the run softens: large steps "
                        "carry a truncation error)")
    p.add_argument("--out", default=OUT)
    args = p.parse_args(argv)
    xs, ys = np.linspace(0.03, 0.09, 4), np.linspace(0.003, 0.015, 4)
    points = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    rows = {}
    for failure in args.failure.split(","):
        scene = pdjax.sen(horizon=args.horizon, symmetric=True, failure=failure == "on")
        fn = observe_fn(scene, points, args.t_end, save_every=10e-6)
        params = {"c": scene.material.c, "beta": scene.material.beta}
        total = jax.jit(lambda q: jnp.sum(fn(q)))
        row = {"failure": failure, "nodes": scene.n_nodes, "bonds": scene.meta["n_bonds"],
               "frames": len(fn.times), "steps": fn.per_save * fn.n_outer, "load_before": os.getloadavg()[0]}
        row["forward_first_s"], value = timed(total, params)
        row["peak_gb_after_forward"] = peak_gb()
        for mode in args.modes.split(","):
            vg = lambda q, mode=mode: fn.value_and_grad(q, mode=mode)
            r = row[mode] = {}
            r["gradient_first_s"], (v, grads) = timed(vg, params)
            pairs = []
            for _ in range(args.reverse_reps if mode == "reverse" else args.reps):
                tf, _ = timed(total, params)
                tg, _ = timed(vg, params)
                pairs.append((tf, tg))
            r["forward_s"] = [a for a, _ in pairs]
            r["gradient_s"] = [b for _, b in pairs]
            r["gradient_over_forward"] = statistics.median(b / a for a, b in pairs)
            r["peak_gb_after_gradient"] = peak_gb()
            r["value_minus_forward"] = float(v) - float(value)
            for key in params:
                r[f"d_{key}"] = {"gradient": float(grads[key])}
            r["load_after"] = os.getloadavg()[0]
            print(mode, json.dumps(r), flush=True)
        first = row[args.modes.split(",")[0]]
        for key in params:
            g = first[f"d_{key}"]["gradient"]
            for rel in (float(x) for x in args.fd_steps.split(",")):
                step = rel * abs(float(params[key]))
                up = float(total({**params, key: params[key] + step}))
                down = float(total({**params, key: params[key] - step}))
                fd = (up - down) / (2 * step)
                first[f"d_{key}"][f"fd_{rel:g}"] = fd
                first[f"d_{key}"][f"relative_error_{rel:g}"] = abs(g / fd - 1) if fd else None
        row["sum_u"] = float(value)
        row["load_after"] = os.getloadavg()[0]
        rows[failure] = row
        print(json.dumps(row, indent=1), flush=True)
    from .common import machine
    with open(args.out, "w") as f:
        json.dump({"horizon": args.horizon, "t_end": args.t_end, "machine": machine(),
                   "command": "python -m benchmarks.inverse " + " ".join(argv if argv is not None else
                                                                          __import__("sys").argv[1:]),
                   "runs": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
