"""Stress tests of the explicit scheme's numerical stability.

    python -m benchmarks.stability [--quick]

1. Empirical critical dt, per horizon, failure on and off: random initial velocities on a
   small plate of the SEN material (2 x 2 cm with a notch: the limit is local, set by the
   stencil and the constants, not by the body's size), bisected between a dt that keeps
   the energy bounded over 600 steps and one that blows it up (total energy > 10x the
   initial), against the Gershgorin bound (used to refuse a user's dt) and the power
   iteration estimate.
2. Energy drift over 1e5 steps with no load, float32 and float64 (eps = 10 mm plate).
3. Harsh loads at eps = 2.5 mm (mirrored half domain, dt = auto): a ramp ten times
   steeper (f0 = 1e11), a step load (3.5 MPa at once), and the paper's load with random
   initial velocity noise (0.1 m/s per node): no NaN, energy balance kept.
4. Past full fracture: the ramp x10 to T = 1.5 ms, after the plate is cut through and the
   halves fly apart: no NaN, energy bounded by the work done.
5. The coarsest mesh ratio m = 2 with the paper's load to 560 us.

Writes benchmarks/results/stability.json and prints the findings.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def critical_dt(horizon: float, failure: bool, steps: int = 600, seed: int = 0) -> dict:
    import jax
    import jax.numpy as jnp

    import pdjax
    from pdjax.dynamics import diagnostics
    from pdjax.dynamics.stepper import initial_state, rollout

    scene = pdjax.sen(notch="rectangle", horizon=horizon, m=4, width=0.02, height=0.02, notch_length=0.005,
                      failure=failure).with_parameters(f0=0.0)
    model = scene.model
    v0 = np.random.default_rng(seed).normal(size=(scene.n_nodes, 2)) * 1e-3
    state0 = initial_state(model, v0=v0)

    @jax.jit
    def final_energy(dt):
        end, _ = rollout(model, state0, dt, steps, 1)
        f = diagnostics.frame(model, end, dt, snapshot=False)[0]
        return f["kinetic_energy"] + f["strain_energy"] + f["fracture_energy"]

    e0 = float(diagnostics.frame(model, state0, 1.0, snapshot=False)[0]["kinetic_energy"])
    gersh = pdjax.critical_time_step(model)
    power = pdjax.critical_time_step(model, "power", iterations=2000)

    def unstable(dt):
        e = float(final_energy(jnp.asarray(dt)))
        return not np.isfinite(e) or e > 10 * e0

    lo, hi = 0.5 * power, 1.5 * power
    assert not unstable(lo) and unstable(hi), "bracket failed"
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return {"horizon": horizon, "failure": failure, "nodes": scene.n_nodes, "empirical_dt": lo,
            "gershgorin_dt": gersh, "power_dt": power, "empirical_over_gershgorin": lo / gersh,
            "empirical_over_power": lo / power}


def energy_drift(precision: str, steps: int = 100_000) -> dict:
    import jax
    import jax.numpy as jnp

    import pdjax
    from pdjax.dynamics import diagnostics
    from pdjax.dynamics.stepper import initial_state, rollout

    scene = pdjax.sen(notch="rectangle", horizon=0.01, m=4, precision=precision, failure=False).with_parameters(f0=0.0)
    model = scene.model
    x = scene.positions
    u0 = 1e-5 * np.stack([np.sin(np.pi * x[:, 0] / 0.1) * np.cos(np.pi * x[:, 1] / 0.3),
                          np.cos(np.pi * x[:, 0] / 0.1) * np.sin(2 * np.pi * x[:, 1] / 0.3)], axis=1)
    state = initial_state(model, u0=u0)
    dt = 0.1 * pdjax.critical_time_step(model)
    dta = jnp.asarray(dt, state.u.dtype)
    frame = lambda m, s: diagnostics.frame(m, s, dta, snapshot=False)[0]
    e0 = float(diagnostics.frame(model, state, dta, snapshot=False)[0]["strain_energy"])
    t0 = time.perf_counter()
    _, frames = jax.jit(lambda s: rollout(model, s, dta, steps // 100, 100, frame))(state)
    total = np.asarray(frames["kinetic_energy"] + frames["strain_energy"], np.float64)
    rel = total / e0 - 1
    return {"precision": precision, "steps": steps, "dt": dt, "wall_s": time.perf_counter() - t0,
            "max_rel_energy_error": float(np.abs(rel).max()),
            "drift_last_vs_first_tenth": float(rel[-10:].mean() - rel[:10].mean())}


def harsh_run(name: str, t_end: float = 560e-6, m: float = 4, **kw) -> dict:
    import pdjax

    v_noise = kw.pop("v_noise", 0.0)
    symmetric = kw.pop("symmetric", True) and not v_noise  # noise breaks the mirror symmetry
    scene = pdjax.sen(notch="rectangle", horizon=2.5e-3, m=m, symmetric=symmetric, **kw)
    state = None
    if v_noise:
        from pdjax.dynamics.stepper import initial_state
        v0 = np.random.default_rng(1).normal(size=(scene.n_nodes, 2)) * v_noise
        state = initial_state(scene.model, v0=v0)
    t0 = time.perf_counter()
    try:
        res = pdjax.simulate(scene, t_end=t_end, dt="auto", save_every=10e-6, snapshot_every=1000,
                             progress=False, state=state)
        err = None
    except pdjax.SimulationError as e:
        return {"name": name, "ok": False, "error": str(e)}
    s = res.series
    total = s["kinetic_energy"] + s["strain_energy"] + s["fracture_energy"]
    scale = max(float(np.abs(s["external_work"]).max()), float(total[0]), 1e-30)
    return {"name": name, "ok": err is None and bool(np.all(np.isfinite(total))), "wall_s": time.perf_counter() - t0,
            "symmetric": symmetric, "crack_tip_end_mm": float(s["crack_tip"][-1] * 1e3),
            "failed_bonds_end": int(s["failed_bonds"][-1]),
            "max_energy_over_input": float((total / np.maximum(s["external_work"] + total[0], 1e-30))[1:].max()),
            "max_rel_energy_residual": float(np.abs(s["energy_residual"]).max() / scale),
            "kinetic_energy_end": float(s["kinetic_energy"][-1])}


def main(argv) -> None:
    from benchmarks.common import machine

    quick = "--quick" in argv
    out = {"machine": machine(), "critical_dt": [], "energy_drift": [], "harsh": []}
    for eps in ((2.5e-3,) if quick else (2.5e-3, 1.25e-3, 0.625e-3)):
        for failure in (False, True):
            r = critical_dt(eps, failure)
            out["critical_dt"].append(r)
            print(json.dumps(r), flush=True)
    for precision in ("float64", "float32"):
        r = energy_drift(precision, 10_000 if quick else 100_000)
        out["energy_drift"].append(r)
        print(json.dumps(r), flush=True)
    harsh = [("ramp x10", dict(f0=1e11)), ("step load", dict(f0=3.5e15, ramp_time=1e-9)),
             ("velocity noise 0.1 m/s", dict(v_noise=0.1)),
             ("ramp x10 past full fracture", dict(f0=1e11, t_end=1.5e-3)),
             ("m = 2", dict(m=2))]
    for name, kw in (harsh[:2] if quick else harsh):
        r = harsh_run(name, **kw)
        out["harsh"].append(r)
        print(json.dumps(r), flush=True)
    with open(os.path.join(HERE, "results", "stability.json"), "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1:])
