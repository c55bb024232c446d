"""Results of two checkouts compared, series by series (a refactor must not change them).

    PYTHONPATH=<old checkout> python -m benchmarks.compare_checkouts run old.npz
    PYTHONPATH=<new checkout> python -m benchmarks.compare_checkouts run new.npz
    python -m benchmarks.compare_checkouts compare old.npz new.npz

``run`` runs the scenes below with the pdjax found first on the path and saves every series
and the last snapshot's fields; ``compare`` prints every array that differs, with its
largest difference and its scale (nothing printed but the count: bit-identical).
Scenes: ``pdjax.sen()`` in float32 (the full plate, 560 us), the padded SEN and the full SEN
in float64, and the bundled decks capped at 40 us (float64: x64 is on).
"""

from __future__ import annotations

import sys

import numpy as np

SCENES = ("sen", "sen_padded", "sen_full", "kalthoff_winkler", "crack_branching")


def run(out: str, scenes=SCENES) -> None:
    import jax
    jax.config.update("jax_enable_x64", True)
    import pdjax
    from pdjax.scenes.deck import load_deck, read_deck

    res = {}
    for name in scenes:
        if name == "sen":
            r = pdjax.simulate(pdjax.sen(precision="float32"), t_end=560e-6, save_every=10e-6, progress=False)
        elif name == "sen_padded":
            r = pdjax.simulate(pdjax.sen(horizon=0.01, m=3, layout="padded", precision="float64"),
                               t_end=100e-6, save_every=10e-6, progress=False)
        elif name == "sen_full":
            r = pdjax.simulate(pdjax.sen(horizon=0.005, m=3, symmetric=False, precision="float64"),
                               t_end=200e-6, save_every=10e-6, progress=False)
        else:
            spec = read_deck(name)
            t_end = min(spec.run.t_end, 40e-6)
            r = pdjax.simulate(load_deck(name), t_end=t_end, dt=spec.run.dt, save_every=min(spec.run.save_every, t_end),
                               progress=False, fields=spec.run.fields)
        res.update({f"{name}/{k}": np.asarray(v) for k, v in r.series.items()})
        for k in ("u", "softening", "damage"):
            if k in r.snapshots and len(r.snapshots[k]):
                res[f"{name}/snap_{k}"] = np.asarray(r.snapshots[k][-1])
    np.savez(out, **res)
    print(f"saved {len(res)} arrays to {out}")


def compare(a_path: str, b_path: str) -> int:
    a, b = np.load(a_path), np.load(b_path)
    differ = 0
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b:
            print(f"only in one: {k}")
            differ += 1
            continue
        x, y = a[k], b[k]
        if x.shape != y.shape:
            print(f"shape {k}: {x.shape} against {y.shape}")
            differ += 1
        elif not np.array_equal(x, y, equal_nan=x.dtype.kind in "fc"):
            d = np.abs(x.astype(float) - y.astype(float))
            print(f"differs {k}: max |d| {np.nanmax(d):.3g} (scale {np.nanmax(np.abs(x.astype(float))):.3g})")
            differ += 1
    print(f"compared {len(set(a) | set(b))} arrays, {differ} differ")
    return 0


if __name__ == "__main__":
    cmd, *args = sys.argv[1:]
    sys.exit(run(*args) if cmd == "run" else compare(*args))
