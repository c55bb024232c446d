"""The 3-D step against the 2-D step: unique bond updates per second and memory per node.

Cubes ``n^3`` and squares ``n^2`` of about 1e4, 1e5 and 1e6 nodes (h = 1 mm, m = 3, no notch,
no loads), float32 and float64.  A step is the whole velocity-Verlet step with failure on
(``stepper.step``: ``Model(kernel=FusedKernel(), failure=True)``, the packed alive mask,
the Kahan term in float32), from a small random displacement (no bond breaks), timed as a
``lax.scan`` of steps after a warm-up, ``block_until_ready``.

Rates: one fresh process per size and precision builds both models and alternates the two
timings (2-D, 3-D, 2-D, ...; 5 rounds each, median), so the 3-D/2-D ratio of a row is
taken under the same machine load.  The rate is unique bonds (``n_bonds``) times steps per
wall second; ``slot rate`` counts every stencil slot of the grid (``offsets x nodes``),
which is the work the kernel does (boundary slots are masked, not skipped).  CPU time per
step is recorded beside wall time.

Memory: one more fresh process per dimension, size and precision, which builds the model,
compiles and runs a few steps: the peak RSS increase over the process after ``import jax``
(``resource.getrusage``), per node; and XLA's own account of the compiled step
(``memory_analysis``: arguments, outputs and temporaries; the state, the packed mask and
the layout's bond-shaped ``valid`` and ``share``), per node.

    python -m benchmarks.kernel3d [--quick] [--sizes 1e4,1e5,1e6]

Results: ``results/kernel3d.json``.
"""

from __future__ import annotations

import json
import os
import statistics
import time

H = 1e-3
M = 3.0
SIZES = [1e4, 1e5, 1e6]
ROUNDS = 5


def side(nodes: float, dim: int) -> int:
    return int(round(nodes ** (1.0 / dim)))


def build(dim: int, nodes: float, precision: str):
    """``(model, state, dt)`` of an ``n^dim`` block at m = 3, fused kernel, failure on."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from pdjax.dynamics.model import Model
    from pdjax.dynamics.stepper import initial_state
    from pdjax.model.geometry import box_grid, rectangle_grid
    from pdjax.model.kernels import FusedKernel
    from pdjax.model.material import Material
    from pdjax.model.stencil import stencil_bonds

    dtype = jnp.dtype(precision)
    n = side(nodes, dim)
    grid = rectangle_grid(n * H, n * H, H) if dim == 2 else box_grid((n * H,) * 3, H)
    f = lambda x: jnp.asarray(x, dtype)
    mat = Material(f(400.0), f(1.3e7), f(1200.0), M * H)
    bonds = stencil_bonds(grid, mat.horizon, "normalized", dtype=dtype)
    model = Model(bonds=bonds, material=mat, kernel=FusedKernel(), failure=True, k=1.0)
    u0 = 1e-7 * np.random.default_rng(0).normal(size=(int(grid.active.sum()), dim))
    state = initial_state(model, u0=u0)
    jax.block_until_ready(state)
    return model, state, jnp.asarray(1e-8, dtype)


def _rss_mb() -> float:
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _describe(model, state, dim, nodes):
    b = model.bonds
    return {"dim": dim, "side": side(nodes, dim), "nodes": int(b.index.shape[1]),
            "offsets": len(b.offsets), "bonds": b.n_bonds,
            "bonds_per_node": b.n_bonds / int(b.index.shape[1])}


def measure_rate(args: dict) -> dict:
    """Both dimensions at one size and precision, timings alternated."""
    import jax

    if args["precision"] == "float64":
        jax.config.update("jax_enable_x64", True)
    from benchmarks.common import cpu_seconds
    from pdjax.dynamics.stepper import rollout

    load0 = os.getloadavg()[0]
    runs = {}
    for dim in (2, 3):
        model, state, dt = build(dim, args["size"], args["precision"])
        info = _describe(model, state, dim, args["size"])
        steps = max(2, int(args.get("bond_updates", 4e7) / info["bonds"]))
        fn = jax.jit(lambda s, model=model, dt=dt, steps=steps: rollout(model, s, dt, steps, 1)[0])
        t0 = time.perf_counter()
        compiled = fn.lower(state).compile()
        info["compile_s"] = time.perf_counter() - t0
        info["fusions"] = compiled.as_text().count(" fusion(")
        jax.block_until_ready(compiled(state))  # warm-up
        runs[dim] = dict(info=info, fn=compiled, state=state, steps=steps, wall=[], cpu=[])
    for _ in range(args.get("rounds", ROUNDS)):
        for dim in (2, 3):
            r = runs[dim]
            t0, c0 = time.perf_counter(), cpu_seconds()
            out = r["fn"](r["state"])
            jax.block_until_ready(out)
            r["wall"].append((time.perf_counter() - t0) / r["steps"])
            r["cpu"].append((cpu_seconds() - c0) / r["steps"])
            assert not bool(jax.numpy.isnan(out.u).any())
    rows = {}
    for dim, r in runs.items():
        info, wall, cpu = r["info"], statistics.median(r["wall"]), statistics.median(r["cpu"])
        rows[str(dim)] = {**info, "steps_per_call": r["steps"], "step_ms": wall * 1e3, "step_cpu_ms": cpu * 1e3,
                          "step_ms_all": [w * 1e3 for w in r["wall"]],
                          "rate": info["bonds"] / wall, "slot_rate": info["offsets"] * info["nodes"] / wall,
                          "cpu_rate": info["bonds"] / cpu, "cpu_util": cpu / wall}
    return {**args, "rows": rows, "ratio": rows["3"]["rate"] / rows["2"]["rate"],
            "cpu_ratio": rows["3"]["cpu_rate"] / rows["2"]["cpu_rate"],
            "load_before": load0, "load_after": os.getloadavg()[0]}


def measure_memory(args: dict) -> dict:
    """One dimension: peak RSS over the post-import baseline, and XLA's account of the step."""
    import jax

    if args["precision"] == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from pdjax.dynamics.stepper import step

    jnp.zeros(1).block_until_ready()
    base = _rss_mb()
    model, state, dt = build(args["dim"], args["size"], args["precision"])
    info = _describe(model, state, args["dim"], args["size"])
    fn = jax.jit(lambda s: step(model, s, dt))
    compiled = fn.lower(state).compile()
    for _ in range(3):
        state = compiled(state)
    jax.block_until_ready(state)
    peak = _rss_mb()
    ma = compiled.memory_analysis()
    n = info["nodes"]
    xla = {"argument": ma.argument_size_in_bytes, "output": ma.output_size_in_bytes,
           "temp": ma.temp_size_in_bytes, "alias": ma.alias_size_in_bytes}
    b = model.bonds
    carried = sum(x.nbytes for x in jax.tree_util.tree_leaves(state))
    layout = b.valid.nbytes + b.share.nbytes
    return {**args, **info, "rss_base_mb": base, "rss_peak_mb": peak,
            "rss_bytes_per_node": (peak - base) * 2**20 / n,
            "state_bytes_per_node": carried / n, "layout_bytes_per_node": layout / n,
            "xla_bytes": xla, "xla_bytes_per_node": (xla["argument"] + xla["output"] + xla["temp"] - xla["alias"]) / n}


def child(args: dict) -> dict:
    return measure_rate(args) if args["kind"] == "rate" else measure_memory(args)


def main(argv) -> None:
    from benchmarks.common import machine, run_child, write_result

    sizes = SIZES
    if "--sizes" in argv:
        sizes = [float(x) for x in argv[argv.index("--sizes") + 1].split(",")]
    if "--quick" in argv:
        sizes = [1e4]
    env = {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=512"}
    rates, memory = [], []
    for nodes in sizes:
        for precision in ("float32", "float64"):
            row = run_child("benchmarks.kernel3d", dict(kind="rate", size=nodes, precision=precision), env=env)
            rates.append(row)
            print(json.dumps(row), flush=True)
            for dim in (2, 3):
                row = run_child("benchmarks.kernel3d", dict(kind="memory", dim=dim, size=nodes, precision=precision),
                                env=env)
                memory.append(row)
                print(json.dumps(row), flush=True)
    out = {"machine": machine(), "m": M, "h": H, "vector_width": 512, "rates": rates, "memory": memory}
    write_result("kernel3d.json", out)
    print_table(out)


def print_table(out) -> None:
    mem = {(r["dim"], r["size"], r["precision"]): r for r in out["memory"] if "error" not in r}
    print(f"\nmachine: {out['machine']['cpu']}, {out['machine']['cores']} cores; m = {out['m']:g}")
    print("| size | precision | nodes 2-D / 3-D | unique bonds 2-D / 3-D | step ms 2-D / 3-D | rate 2-D (/s) "
          "| rate 3-D (/s) | 3-D / 2-D | CPU-time ratio | slot rate 2-D / 3-D | RSS B/node 2-D / 3-D "
          "| XLA B/node 2-D / 3-D | load before, after |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in out["rates"]:
        if "error" in r:
            print(f"| {r['size']:g} | {r['precision']} | error: {r['error']} |")
            continue
        a, b = r["rows"]["2"], r["rows"]["3"]
        m2, m3 = mem.get((2, r["size"], r["precision"]), {}), mem.get((3, r["size"], r["precision"]), {})
        fmt = lambda d, k: f"{d[k]:.0f}" if k in d else "-"
        print(f"| {r['size']:.0e} | {r['precision']} | {a['nodes']} / {b['nodes']} | {a['bonds']} / {b['bonds']} "
              f"| {a['step_ms']:.2f} / {b['step_ms']:.2f} | {a['rate']:.3g} | {b['rate']:.3g} | {r['ratio']:.2f} "
              f"| {r['cpu_ratio']:.2f} | {a['slot_rate']:.3g} / {b['slot_rate']:.3g} "
              f"| {fmt(m2, 'rss_bytes_per_node')} / {fmt(m3, 'rss_bytes_per_node')} "
              f"| {fmt(m2, 'xla_bytes_per_node')} / {fmt(m3, 'xla_bytes_per_node')} "
              f"| {r['load_before']:.2f}, {r['load_after']:.2f} |")


if __name__ == "__main__":
    from benchmarks.common import entry
    entry(child, main)
