"""Scaling of the sharded run (``pdjax.parallel``) over devices.

* strong scaling: the default SEN (mirrored half, float64, m = 4, failure on) at eps = 2.5
  and 1.25 mm (0.625 mm with ``--fine``) on 1, 2, 4, 8 devices, and the unsharded step;
* weak scaling: the plate widened with the device count (160 columns per device at
  eps = 2.5 mm), 1, 2, 4 devices;
* the default run itself (``pdjax sen``, T = 560 us, compile included, no compilation
  cache) on 1 and on 2 devices;
* 1 against 2 devices interleaved (1, 2, 1, 2, 1, 2 at eps = 2.5 mm), so that a change
  of the machine's load hits both alike (``--pair`` runs only this and updates the file);
* bytes exchanged per step: each shard sends its ``R`` edge columns of ``u`` to each
  neighbour, ``2 (n - 1) R ny 2 itemsize`` bytes per step in all.

Each figure runs in a fresh process: on a CPU the device count is set when JAX starts
(``jax_num_cpu_devices``); on GPUs the same script takes the first N GPUs (a count above
the GPUs present is skipped).  Every figure carries the device kind and
``os.getloadavg()`` before and after it; a figure whose 1-minute load average exceeded the
core count is marked ``loaded`` (another job shared the machine).  Times: ms per step of a
``lax.scan`` of steps inside ``shard_map``, after a compile run, best of two.

    python -m benchmarks.scaling [--quick] [--fine] [--pair]

Results: benchmarks/results/scaling.json.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "benchmarks", "results", "scaling.json")


def child(args: dict) -> dict:
    import jax
    if args["devices"]:
        jax.config.update("jax_num_cpu_devices", max(args["devices"], 1))
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import pdjax
    from pdjax import parallel
    from pdjax.dynamics.stepper import initial_state, rollout

    if args["devices"] and args["devices"] > len(jax.devices()):
        return {**args, "skipped": f"{len(jax.devices())} {jax.devices()[0].platform} devices"}
    scene = pdjax.sen(horizon=args["horizon"], symmetric=True, width=args.get("width", 0.1))
    model = scene.model
    dt = jnp.asarray(0.4 * pdjax.critical_time_step(model))
    n = args["steps"]
    if args["devices"]:
        plan = parallel.ShardPlan(model, args["devices"])
        state = parallel.initial_state(plan)
        run = lambda s: parallel.advance(plan, s, dt, n, False, ())[0]
        kind = plan.mesh.devices.flat[0].device_kind
    else:
        state = initial_state(model)
        run = jax.jit(lambda s: rollout(model, s, dt, n, 1)[0])
        kind = jax.devices()[0].device_kind
    t0 = time.perf_counter()
    state = jax.block_until_ready(run(state))
    first = time.perf_counter() - t0
    from benchmarks.common import cpu_seconds
    times, cpus = [], []
    for _ in range(2):
        t0, c0 = time.perf_counter(), cpu_seconds()
        state = jax.block_until_ready(run(state))
        times.append(time.perf_counter() - t0)
        cpus.append(cpu_seconds() - c0)
    best = min(times)
    b = model.bonds
    ny = b.ny - b.ghost_rows
    itemsize = np.dtype(b.dtype).itemsize
    d = args["devices"] or 1
    return {**args, "device_kind": kind, "nodes": scene.n_nodes, "grid": [b.nx, ny], "halo_columns": b.reach,
            "compile_s": round(max(first - best, 0.0), 2), "ms_per_step": round(best / n * 1e3, 4),
            "cpu_ms_per_step": round(min(cpus) / n * 1e3, 4),
            "bytes_per_step": 2 * (d - 1) * b.reach * ny * 2 * itemsize,
            "bytes_per_step_per_device": (2 if d > 2 else d - 1) * b.reach * ny * 2 * itemsize}


def default_run(devices) -> dict:
    """``pdjax sen`` (the default run) timed end to end in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "pdjax.cli", "sen", "--quiet", "--no-plot", "--out", os.path.join(tmp, "sen.h5")]
        if devices:
            cmd += ["--devices", str(devices)]
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PDJAX_CACHE": "off"})
        wall = time.perf_counter() - t0
        if out.returncode:
            return {"devices": devices, "error": out.stderr.strip().splitlines()[-1]}
        import h5py
        with h5py.File(os.path.join(tmp, "sen.h5"), "r") as f:
            kind = str(f.attrs.get("device_kind", "unsharded"))
            steps = int(f["series/step"][-1])
            tip = float(f["series/crack_tip"][-1])
    return {"devices": devices, "command": " ".join(["pdjax"] + cmd[3:4] + (["--devices", str(devices)] if devices else [])),
            "wall_s": round(wall, 1), "steps": steps, "crack_tip_mm": round(tip * 1e3, 3), "device_kind": kind}


def measured(fn, *a) -> dict:
    before = os.getloadavg()
    row = fn(*a)
    after = os.getloadavg()
    row["loadavg_before"] = [round(x, 2) for x in before]
    row["loadavg_after"] = [round(x, 2) for x in after]
    row["loaded"] = max(before[0], after[0]) > (os.cpu_count() or 1)
    return row


def run_child(args: dict) -> dict:
    out = subprocess.run([sys.executable, "-m", "benchmarks.scaling", json.dumps(args)], capture_output=True,
                         text=True, cwd=ROOT, timeout=1800)
    if out.returncode:
        return {**args, "error": out.stderr.strip().splitlines()[-1] if out.stderr.strip() else "failed"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def show(row: dict, label: str) -> None:
    load = f"load {row['loadavg_before'][0]:.1f}->{row['loadavg_after'][0]:.1f}" + (" LOADED" if row["loaded"] else "")
    if "error" in row or "skipped" in row:
        print(f"{label}: {row.get('error', row.get('skipped'))} [{load}]", flush=True)
        return
    if "ms_per_step" in row:
        dev = row["devices"] or "unsharded"
        print(f"{label}: eps {row['horizon'] * 1e3:g} mm, grid {row['grid'][0]}x{row['grid'][1]}, devices {dev}: "
              f"{row['ms_per_step']:.3f} ms/step ({row.get('cpu_ms_per_step', float('nan')):.3f} CPU), halo {row['bytes_per_step'] / 1024:.1f} KiB/step "
              f"(compile {row['compile_s']} s) on {row['device_kind']} [{load}]", flush=True)
    else:
        print(f"{label}: {row['command']}: {row['wall_s']} s for {row['steps']} steps, crack tip "
              f"{row['crack_tip_mm']} mm, on {row['device_kind']} [{load}]", flush=True)


def pair(results: dict) -> None:
    results["pair"] = []
    for _ in range(3):
        for d in (1, 2):
            row = measured(run_child, {"horizon": 2.5e-3, "devices": d, "steps": 200})
            show(row, "pair")
            results["pair"].append(row)


def main(argv) -> None:
    if "--pair" in argv:
        with open(OUT) as f:
            results = json.load(f)
        pair(results)
        with open(OUT, "w") as f:
            json.dump(results, f, indent=1)
        print(f"wrote {OUT}")
        return
    quick, fine = "--quick" in argv, "--fine" in argv
    counts = (1, 2) if quick else (1, 2, 4, 8)
    horizons = {2.5e-3: 200, 1.25e-3: 30}
    if fine:
        horizons[0.625e-3] = 10
    import jax
    print(f"host: {os.cpu_count()} cores, JAX {jax.__version__}", flush=True)
    results = {"cores": os.cpu_count(), "jax": jax.__version__, "strong": [], "weak": [], "default_run": []}
    for horizon, steps in horizons.items():
        for d in (0,) + counts:
            row = measured(run_child, {"horizon": horizon, "devices": d, "steps": steps})
            show(row, "strong")
            results["strong"].append(row)
    for d in counts[:3]:
        row = measured(run_child, {"horizon": 2.5e-3, "devices": d, "steps": 100, "width": 0.1 * d})
        show(row, "weak")
        results["weak"].append(row)
    for d in (1, 2):
        row = measured(default_run, d)
        show(row, "default run")
        results["default_run"].append(row)
    pair(results)
    os.makedirs(os.path.dirname(OUT), exist_ok=True)
    with open(OUT, "w") as f:
        json.dump(results, f, indent=1)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1].startswith("{"):
        print(json.dumps(child(json.loads(sys.argv[1]))))
    else:
        main(sys.argv[1:])
