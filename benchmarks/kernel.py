"""The fused kernel against its previous form, and its rate against grid size.

Full SEN plates from 7.5e3 to 1.2e6 nodes (m = 4, eps from 8 to 0.625 mm), one fresh process
per configuration, timing:

* ``stored``: the previous fused kernel (each bond once at its first node; its force
  stored per offset and shifted onto the second node; ``g'`` from ``jax.grad``, which XLA
  evaluates through ``expm1``).  XLA compiles it to about three loop fusions per offset.
* ``stored, closed g'``: the same with ``Material.dg`` (one ``exp`` per bond);
* ``single-pass``: ``pdjax.model.fused.fused_force`` (each bond at both of its nodes,
  ``alive`` as packed bits, the closed-form ``g'``): one loop fusion for the force and one
  for the failure bits.
* ``step``: a whole velocity-Verlet step with failure (the single-pass kernel, the SEN's
  loads, ``lax.scan`` of steps).

The kernels alternate in one process (best of 7 rounds), so each pair of figures saw the
same machine.  ``--vector-width 256`` repeats the sweep with XLA's default preferred SIMD
width (the command line sets 512, ``pdjax.cli``).  Each row records the fusions in the
compiled program, CPU utilisation (CPU time over wall time, 2.0 = both cores busy) and the
load average before and after.  Results: ``results/kernel.json``.

    python -m benchmarks.kernel [--quick] [--vector-width 256]
"""

from __future__ import annotations

import json
import os
import sys
import time

#: horizons (m) of the size sweep: full plates of 7.5e3 ... 1.2e6 nodes at m = 4 (h = eps / 4
#: must divide the 0.1 x 0.3 m plate).
SIZES = [8e-3, 5e-3, 4e-3, 2.5e-3, 2e-3, 1.25e-3, 1e-3, 0.625e-3]
FLOAT64 = [2.5e-3, 1.25e-3, 0.625e-3]


def stored_kernel(u, bonds, material, alive, k, closed_form=False):
    """The previous fused kernel (pdjax 0.2): bond force stored per offset, then shifted;
    ``g'`` by ``jax.grad`` (or ``Material.dg`` with ``closed_form``)."""
    import jax
    import jax.numpy as jnp

    from pdjax.model.energy import within_failure_strain

    dg = material.dg if closed_form else jnp.vectorize(jax.grad(material.g))
    views = bonds.neighbour_views(u)
    fx, fy, survivors = jnp.zeros_like(u[0]), jnp.zeros_like(u[1]), []
    scale = 1.0 / bonds.node_volume
    for b, (v, (ex, ey), ir, sr, w) in enumerate(zip(views, bonds.offset_unit, bonds.offset_inv_r, bonds.offset_sqrt_r,
                                                         bonds.offset_weight)):
        S = ((v[0] - u[0]) * ex + (v[1] - u[1]) * ey) * ir
        live = alive[b] & within_failure_strain(S, sr, material, k)
        survivors.append(live)
        t = jnp.where(live, w * scale * sr * ir * dg(sr * S), 0.0)
        net = t - bonds.shift_back(t, b)
        fx, fy = fx + ex * net, fy + ey * net
    return jnp.stack([fx, fy]), jnp.stack(survivors)


def _fusions(compiled) -> int:
    return compiled.as_text().count(" fusion(")


def measure(args: dict) -> dict:
    import jax

    if args["precision"] == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import pdjax
    from benchmarks.common import cpu_seconds
    from pdjax.dynamics.stepper import initial_state, rollout
    from pdjax.model.fused import fused_force

    load0 = os.getloadavg()[0]
    scene = pdjax.sen(horizon=args["horizon"], m=4, precision=args["precision"])
    model, bonds, mat = scene.model, scene.model.bonds, scene.material
    dtype = jnp.dtype(args["precision"])
    rng = np.random.default_rng(0)
    u = jnp.asarray(rng.normal(size=bonds.state_shape) * 1e-7, dtype)
    words = bonds.pack(bonds.valid)
    stored = jax.jit(lambda u, a: stored_kernel(u, bonds, mat, a, model.k))
    closed = jax.jit(lambda u, a: stored_kernel(u, bonds, mat, a, model.k, closed_form=True))
    single = jax.jit(lambda u, a: fused_force(u, bonds, mat, a, k=model.k))
    ref, new = stored(u, bonds.valid)[0], single(u, words)[0]
    rel = float(jnp.max(jnp.abs(ref - new)) / jnp.max(jnp.abs(ref)))
    nb = scene.meta["n_bonds"]
    n = max(3, int(2e7 / nb))
    best = {"stored": 1e9, "closed": 1e9, "single": 1e9}
    cpu = {"stored": 0.0, "closed": 0.0, "single": 0.0}
    for _ in range(7):
        for name, fn, a in (("stored", stored, bonds.valid), ("closed", closed, bonds.valid), ("single", single, words)):
            jax.block_until_ready(fn(u, a))
            t0, c0 = time.perf_counter(), cpu_seconds()
            for _ in range(n):
                r = fn(u, a)
            jax.block_until_ready(r)
            wall = (time.perf_counter() - t0) / n
            if wall < best[name]:
                best[name], cpu[name] = wall, (cpu_seconds() - c0) / n
    state = initial_state(model)
    dt = jnp.asarray(0.02e-6, dtype)
    steps = max(5, int(2e7 / nb))
    run = jax.jit(lambda s: rollout(model, s, dt, steps, 1)[0])
    jax.block_until_ready(run(state))
    step_best, step_cpu = 1e9, 0.0
    for _ in range(3):
        t0, c0 = time.perf_counter(), cpu_seconds()
        jax.block_until_ready(run(state))
        wall = (time.perf_counter() - t0) / steps
        if wall < step_best:
            step_best, step_cpu = wall, (cpu_seconds() - c0) / steps
    return {**args, "nodes": scene.n_nodes, "bonds": nb, "max_rel_diff": rel,
            "stored_ms": best["stored"] * 1e3, "closed_ms": best["closed"] * 1e3, "single_ms": best["single"] * 1e3, "step_ms": step_best * 1e3,
            "stored_rate": nb / best["stored"], "single_rate": nb / best["single"], "step_rate": nb / step_best,
            "stored_cpu_util": cpu["stored"] / best["stored"], "single_cpu_util": cpu["single"] / best["single"],
            "step_cpu_util": step_cpu / step_best,
            "stored_fusions": _fusions(stored.lower(u, bonds.valid).compile()),
            "single_fusions": _fusions(single.lower(u, words).compile()),
            "step_fusions": _fusions(run.lower(state).compile()),
            "load_before": load0, "load_after": os.getloadavg()[0]}


def main(argv) -> None:
    from benchmarks.common import machine, run_child, write_result

    width = argv[argv.index("--vector-width") + 1] if "--vector-width" in argv else "512"
    env = {"XLA_FLAGS": f"--xla_cpu_prefer_vector_width={width}"}
    sizes = [2.5e-3, 0.625e-3] if "--quick" in argv else SIZES
    rows = []
    for precision in ("float32", "float64"):
        for eps in sizes if precision == "float32" else [e for e in sizes if e in FLOAT64]:
            row = run_child("benchmarks.kernel", dict(horizon=eps, precision=precision, vector_width=int(width)), env=env)
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = {"machine": machine(), "vector_width": int(width), "rows": rows}
    name = "kernel.json" if width == "512" else f"kernel_width{width}.json"
    write_result(name, out)
    print_table(out)


def print_table(out) -> None:
    print(f"\nmachine: {out['machine']['cpu']}, {out['machine']['cores']} cores; XLA vector width {out['vector_width']}")
    print("| eps (mm) | precision | nodes | unique bonds | stored ms | stored, closed g' ms | single-pass ms | speed-up | stored rate (/s) "
          "| single-pass rate (/s) | step ms | step rate (/s) | step CPU util | fusions stored / single / step | load before, after |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in out["rows"]:
        if "error" in r:
            print(f"| {r['horizon'] * 1e3:g} | {r['precision']} | error: {r['error']} |")
            continue
        print(f"| {r['horizon'] * 1e3:g} | {r['precision']} | {r['nodes']} | {r['bonds']} | {r['stored_ms']:.2f} "
              f"| {r.get('closed_ms', float('nan')):.2f} | {r['single_ms']:.2f} | {r['stored_ms'] / r['single_ms']:.2f}x | {r['stored_rate']:.3g} "
              f"| {r['single_rate']:.3g} | {r['step_ms']:.2f} | {r['step_rate']:.3g} | {r['step_cpu_util']:.2f} "
              f"| {r['stored_fusions']} / {r['single_fusions']} / {r['step_fusions']} "
              f"| {r['load_before']:.2f}, {r['load_after']:.2f} |")


if __name__ == "__main__":
    from benchmarks.common import entry
    entry(measure, main)
