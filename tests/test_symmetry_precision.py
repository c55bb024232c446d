"""Mirror symmetry (upper half only) against the full body, and float32 accuracy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from conftest import small_sen
from pdjax.model.energy import internal_force
from pdjax.dynamics.stepper import initial_state, rollout


def symmetric_field(x):
    """u1 even and u2 odd in x2."""
    u1 = 1e-5 * np.sin(30 * x[:, 0]) * np.cos(20 * x[:, 1]) + 3e-5 * x[:, 1] ** 2
    u2 = 1e-5 * np.sin(25 * x[:, 1]) * np.cos(7 * x[:, 0]) + 1e-3 * x[:, 1] * x[:, 0]
    return np.stack([u1, u2], axis=1)


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
@pytest.mark.parametrize("failure", [True, False])
def test_half_domain_energy_and_force_match_full(failure):
    full, half = small_sen(failure=failure), small_sen(symmetric=True, failure=failure)
    x, xh = full.positions, half.positions
    assert len(xh) * 2 == len(x)
    u, uh = symmetric_field(x), symmetric_field(xh)
    assert 2 * float(half.energy(uh)) == pytest.approx(float(full.energy(u)), rel=1e-13)
    f, fh = full.force(u), half.force(uh)
    upper = x[:, 1] > 0
    assert np.abs(f[upper] - fh).max() <= 1e-13 * np.abs(f).max()
    b = half.model.bonds  # the fused kernel against -grad of the mirrored energy
    g = b.from_state(internal_force(b.to_state(uh), b, half.material))
    assert np.abs(g - fh).max() <= 1e-13 * np.abs(fh).max()


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_half_domain_run_matches_full_run():
    # saves every 100 steps (the block length other tests compile for this scene), compared
    # at t = 0, 50, 100, 150 us
    kw = dict(t_end=150e-6, dt=0.05e-6, save_every=5e-6, progress=False)
    full = pdjax.simulate(small_sen(), **kw)
    half = pdjax.simulate(small_sen(symmetric=True), **kw)
    np.testing.assert_allclose(full.series["t"][::10], np.arange(4) * 50e-6, rtol=1e-12)
    upper = full.positions[:, 1] > 0
    uf, uh = full.snapshots["u"][-1][upper], half.snapshots["u"][-1]
    assert np.abs(uf - uh).max() <= 1e-9 * np.abs(uf).max()
    for k in ("strain_energy", "kinetic_energy", "external_work"):
        np.testing.assert_allclose(half.series[k][::10], full.series[k][::10], rtol=1e-9, atol=1e-14)
    np.testing.assert_array_equal(half.series["crack_tip"][::10], full.series["crack_tip"][::10])


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_float32_kahan_compensation_of_displacement():
    """4,000 steps without failure: float32 displacements against float64.  Kahan
    summation of u += dt v cuts the error several-fold (measured at 20,000 steps:
    1.9e-6 -> 1.5e-7 relative L2)."""
    dt, n = 0.02e-6, 4000
    out = {}
    for prec, comp in (("float64", False), ("float32", False), ("float32", True)):
        sc = small_sen(precision=prec, failure=False)
        m = sc.model
        st = initial_state(m, compensated=comp)
        st = jax.jit(lambda s: rollout(m, s, jnp.asarray(dt, s.u.dtype), n, 1)[0])(st)
        out[(prec, comp)] = np.asarray(m.bonds.from_state(st.u), np.float64)
    ref = out[("float64", False)]
    err = {k: np.linalg.norm(v - ref) / np.linalg.norm(ref) for k, v in out.items()}
    assert err[("float32", True)] < 1e-6
    assert err[("float32", True)] < 0.5 * err[("float32", False)]
