"""The 2-D step at large m: one loop fusion for the force against offsets in groups.

XLA's CPU backend emits a loop fusion of more than about 48 (component, offset) terms as
scalar code; ``model.fused`` then sums the offsets in groups of at most
``fused.MAX_FUSED_TERMS`` terms, one fusion per group.  This script times the whole step
(``stepper.step`` with the fused kernel and failure on, a 300 x 300 square, h = 1 mm, no
loads, a small random displacement) both ways in one process, alternating: ``single``
raises ``MAX_FUSED_TERMS`` so that the program keeps one fusion, ``grouped`` is the default.
Warm-up, 5 rounds of 20 steps, median.

    python -m benchmarks.fusion_groups [--m 4,5,6,8] [--precision float32] [--n 300]

Results: ``results/fusion_groups_<precision>.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

H = 1e-3


def step_time(m: float, n: int, precision: str, max_terms: int, steps: int = 20, rounds: int = 5) -> dict:
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    from pdjax.dynamics.model import Model
    from pdjax.dynamics.stepper import initial_state, step
    from pdjax.model import fused
    from pdjax.model.geometry import rectangle_grid
    from pdjax.model.kernels import FusedKernel
    from pdjax.model.material import Material
    from pdjax.model.stencil import stencil_bonds

    dtype = jnp.dtype(precision)
    grid = rectangle_grid(n * H, n * H, H)
    bonds = stencil_bonds(grid, m * H, "normalized", dtype=dtype)
    f = lambda x: jnp.asarray(x, dtype)
    model = Model(bonds=bonds, material=Material(f(400.0), f(1.3e7), f(1200.0), m * H), kernel=FusedKernel(),
                  failure=True, k=10.0)
    s0 = initial_state(model, u0=np.random.default_rng(0).normal(size=(len(grid.positions), 2)) * 1e-9)
    default = fused.MAX_FUSED_TERMS
    fused.MAX_FUSED_TERMS = max_terms
    try:
        run = eqx.filter_jit(lambda model, s: jax.lax.scan(lambda s, _: (step(model, s, 1e-8), None), s, None,
                                                            length=steps)[0])
        jax.block_until_ready(run(model, s0).u)  # traced with max_terms
    finally:
        fused.MAX_FUSED_TERMS = default
    times = []
    for _ in range(rounds):
        t = time.perf_counter()
        jax.block_until_ready(run(model, s0).u)
        times.append(time.perf_counter() - t)
    med = statistics.median(times) / steps
    return {"m": m, "nodes": n * n, "offsets": len(bonds.offsets), "bonds": bonds.n_bonds, "precision": precision,
            "terms": 2 * len(bonds.offsets), "step_ms": med * 1e3, "rate": bonds.n_bonds / med}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--m", default="4,5,6,8")
    p.add_argument("--precision", default="float32", choices=["float32", "float64"])
    p.add_argument("--n", type=int, default=300)
    args = p.parse_args(argv)
    import jax
    if args.precision == "float64":
        jax.config.update("jax_enable_x64", True)
    rows = []
    for m in (float(x) for x in args.m.split(",")):
        single = step_time(m, args.n, args.precision, 10**9)
        grouped = step_time(m, args.n, args.precision, 48)
        rows.append({"single": single, "grouped": grouped, "speedup": single["step_ms"] / grouped["step_ms"]})
        print(f"m = {m:g}: {single['offsets']} offsets ({single['terms']} terms), {single['bonds']} bonds: "
              f"single {single['step_ms']:.2f} ms ({single['rate']:.3g}/s), grouped {grouped['step_ms']:.2f} ms "
              f"({grouped['rate']:.3g}/s), {rows[-1]['speedup']:.2f}x", flush=True)
    out = os.path.join(os.path.dirname(__file__), "results", f"fusion_groups_{args.precision}.json")
    with open(out, "w") as fh:
        json.dump({"load": os.getloadavg(), "precision": args.precision, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
