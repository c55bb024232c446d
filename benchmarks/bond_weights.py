"""Per-offset bond weights derived on the fly (a boolean mask times compile-time constants,
the fused kernel) against precomputed per-bond float weight arrays, eps = 2.5 mm, force and
failure pass only, best of 6 x 10 calls in the same process.

    python -m benchmarks.bond_weights
"""
import time

import jax
import jax.numpy as jnp
import numpy as np

import pdjax
from pdjax.model.fused import fused_force, bond_force_magnitude
for prec in ("float32", "float64"):
    s = pdjax.sen(notch="rectangle", precision=prec); m = s.model; b = m.bonds; mat = m.material
    u = b.to_state(jnp.asarray(np.random.default_rng(0).normal(size=(s.n_nodes, 2)) * 1e-6, prec))
    W = jnp.stack([b.valid[i].astype(prec) * (w / b.node_volume) for i, w in enumerate(b.offset_weight)])  # precomputed per-bond weights
    def precomputed(u, W, alive, k=10.0):
        views = b.neighbour_views(u); fx = 0.; fy = 0.; surv = []
        for i, (v, (ex, ey), ir, sr) in enumerate(zip(views, b.offset_unit, b.offset_inv_r, b.offset_sqrt_r)):
            S = ((v[0] - u[0]) * ex + (v[1] - u[1]) * ey) * ir
            live = alive[i] & (jnp.abs(S) <= k * mat.critical_strain(sr))
            surv.append(live)
            t = jnp.where(live, W[i] * bond_force_magnitude(S, sr, ir, 1.0, mat), 0.0)
            net = t - b.shift_back(t, i)
            fx = fx + ex * net; fy = fy + ey * net
        return jnp.stack([fx, fy]), jnp.stack(surv)
    on_the_fly = jax.jit(lambda u, W, a: fused_force(u, b, mat, a, k=10.0))
    pre = jax.jit(precomputed)
    best = {"on_the_fly": 1e9, "precomputed": 1e9}
    for f in (on_the_fly, pre): jax.block_until_ready(f(u, W, b.valid))
    for rep in range(6):
        for name, f in (("on_the_fly", on_the_fly), ("precomputed", pre)):
            t = time.time()
            for i in range(10): r = f(u, W, b.valid)
            jax.block_until_ready(r); best[name] = min(best[name], (time.time() - t) / 10 * 1e3)
    print(prec, {k: round(v, 2) for k, v in best.items()})
