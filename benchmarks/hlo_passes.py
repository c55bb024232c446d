"""What XLA emits for one explicit step: fusions, their sizes and the step's memory traffic.

    python -m benchmarks.hlo_passes [--horizon 2.5e-3] [--precision float32]

Compiles one velocity-Verlet step (failure on, the fused kernel, the default SEN scene) and
reads the optimised HLO: the number of top-level fusions (each is one pass over its
operands), the largest by instruction count, and XLA's own memory analysis (argument,
output and temporary bytes).  The bytes a step must move at the least (the state and the
bond mask read and written once) give the pass count ``traffic / minimum``.  No timing: the
numbers do not depend on the machine's load.  Writes ``benchmarks/results/hlo_passes.json``.
"""

from __future__ import annotations

import argparse
import re

import benchmarks  # noqa: F401  (x64 on)
from benchmarks.common import write_result


def analyse(horizon: float, precision: str) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import pdjax
    from pdjax.dynamics.stepper import initial_state, step

    scene = pdjax.sen(horizon=horizon, precision=precision, symmetric=True)
    model = scene.model
    state = initial_state(model)
    dt = jnp.asarray(1e-7, state.u.dtype)
    fn = jax.jit(lambda s: step(model, s, dt))
    compiled = fn.lower(state).compile()
    text = compiled.as_text()
    entry = text[text.index("ENTRY"):]
    fusions = re.findall(r"= \S+ fusion\(", entry)
    bodies = {}
    for m in re.finditer(r"^(%?fused_computation\S*|%?\S*fusion\S*) .*?\{\n(.*?)\n\}", text, re.S | re.M):
        bodies[m.group(1)] = m.group(2).count("\n") + 1
    mem = compiled.memory_analysis()
    B, nx, ny = np.asarray(model.bonds.valid).shape
    carried = [x for x in (state.u, state.v, state.a, state.alive, state.u_lo) if x is not None]
    minimum = 2 * sum(int(np.asarray(x).nbytes) for x in carried)  # the state (packed alive) in and out
    out = {"horizon": horizon, "precision": precision, "bonds_slots": int(B * nx * ny), "offsets": int(B),
           "entry_fusions": len(fusions), "largest_fusions": sorted(bodies.values(), reverse=True)[:5],
           "argument_bytes": int(mem.argument_size_in_bytes), "output_bytes": int(mem.output_size_in_bytes),
           "temp_bytes": int(mem.temp_size_in_bytes), "minimum_bytes": int(minimum),
           "unique_bonds": int(scene.meta["n_bonds"])}
    out["traffic_over_minimum"] = (out["argument_bytes"] + out["output_bytes"] + 2 * out["temp_bytes"]) / minimum
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--horizons", default="2.5e-3")
    p.add_argument("--precisions", default="float32,float64")
    args = p.parse_args(argv)
    rows = [analyse(float(h), prec) for h in args.horizons.split(",") for prec in args.precisions.split(",")]
    for r in rows:
        print(f"eps = {r['horizon'] * 1e3:g} mm {r['precision']}: {r['entry_fusions']} fusions in the step "
              f"(largest {r['largest_fusions']} instructions), arguments {r['argument_bytes'] / 1e6:.1f} MB, "
              f"outputs {r['output_bytes'] / 1e6:.1f} MB, temporaries {r['temp_bytes'] / 1e6:.1f} MB; "
              f"minimum {r['minimum_bytes'] / 1e6:.1f} MB; traffic bound {r['traffic_over_minimum']:.1f} x minimum")
    write_result("hlo_passes.json", rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
