"""Plane waves through the time stepper: moduli, gradients, checkpointing, beta fit."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from pdjax.calibration import virtual_tests as vt, wave
from pdjax.model.material import Material, continuum_constants

E0, GC0, RHO, EPS, M = 3.24e9, 500.0, 1200.0, 2.5e-3, 4.0


@pytest.fixture(scope="module")
def fit():
    return pdjax.calibrate(E0, GC0, EPS, M)


@pytest.fixture(scope="module")
def setup(fit):
    return wave.wave_setup(EPS, M, c=fit.c, beta=fit.beta, rho=RHO)


def material(c, beta):
    return Material(jnp.asarray(c), jnp.asarray(beta), jnp.asarray(RHO), EPS, "normalized")


def test_periodic_cell_is_a_lattice_of_the_simulation(setup):
    """Every node has the full stencil of distinct neighbours, and the bond from a node's
    neighbour back along -d returns to the node (pairs appear in both rows)."""
    for cell in setup.cells.values():
        b = cell.model.bonds
        nbr = np.asarray(b.neighbours)
        offsets = pdjax.model.geometry.stencil_offsets(M, half=False)
        back = {tuple(d): k for k, d in enumerate(offsets)}
        for k, d in enumerate(offsets):
            kb = back[tuple(-d)]
            assert np.array_equal(nbr[nbr[:, k], kb], np.arange(len(nbr)))
        assert np.asarray(b.valid).all()


def test_wave_moduli_equal_the_static_virtual_test(fit, setup):
    """rho c^2 of the four long waves equal the static lattice stiffness (C11, C66 along x;
    (C11 + C12 + 2 C66)/2 and (C11 - C12)/2 along the diagonal); the direction means give the
    static E and nu = 1/4 from the dynamics (measured: agreement to 1e-13)."""
    mod = {k: float(v) for k, v in jax.jit(lambda c, b: wave.wave_moduli(c, b, setup, RHO))(fit.c, fit.beta).items()}
    st = vt.measure(fit.c, fit.beta, EPS, M)
    C11, C12, C66 = st["C11"], st["C12"], st["C66"]
    expect = {"L_x": C11, "T_x": C66, "L_diagonal": (C11 + C12 + 2 * C66) / 2, "T_diagonal": (C11 - C12) / 2,
              "mu": st["mu"], "lambda": st["lambda"], "E": E0}
    for key, value in expect.items():
        assert mod[key] == pytest.approx(value, rel=1e-9), key
    assert mod["nu"] == pytest.approx(0.25, abs=1e-9)
    assert mod["c_l"] == pytest.approx(math.sqrt(1.2 * E0 / RHO), rel=1e-9)  # 1800 m/s
    assert abs(mod["L_x"] / mod["L_diagonal"] - 1) > 1e-3  # the lattice is anisotropic


def test_pulse_spread_is_exactly_quadratic_in_time(fit, setup):
    """M2(t) - M2(0) = c^2 t^2 M0 at every frame, not only in a least-squares sense: the
    second moment sees the long-wave speed only, whatever the dispersion."""
    cell = setup.cells["diagonal"]
    t, M2, M0, M2_0 = jax.jit(lambda mat: wave.pulse_moments(
        cell, mat, width=setup.width, dt=setup.dt, n_inner=setup.n_inner, n_outer=setup.n_outer))(
        material(fit.c, fit.beta))
    c2 = np.asarray((M2 - M2_0) / (t * t * M0))
    assert np.ptp(c2) < 1e-10 * c2.mean()
    assert float(M2[-1] - M2_0) > 2 * float(M2_0)  # the pulse has moved well beyond its width


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_gradient_through_the_stepper_matches_finite_differences(fit, setup):
    """d(c^2)/d(c, beta) by reverse mode through the checkpointed lax.scan, at a strain of
    1e-3 (a fifth of S_c: the nonlinearity shifts c^2 by 0.14%), against central
    differences; and the checkpointed gradient equals the plain one."""
    cell = setup.cells["x"]
    kw = dict(width=setup.width, dt=setup.dt, n_inner=setup.n_inner, n_outer=setup.n_outer)

    def c2(p, amplitude=1e-3, checkpoint=True):
        return wave.wave_speed_squared(cell, material(p[0], p[1]), checkpoint=checkpoint, amplitude=amplitude, **kw)

    p0 = jnp.array([fit.c, fit.beta])
    f = jax.jit(c2)
    assert abs(float(f(p0)) / float(f(p0, 1e-8)) - 1) > 1e-3
    g = np.asarray(jax.jit(jax.grad(c2))(p0))
    g_plain = np.asarray(jax.jit(jax.grad(lambda p: c2(p, checkpoint=False)))(p0))
    np.testing.assert_allclose(g, g_plain, rtol=1e-12)
    for i in range(2):
        dp = 1e-4 * float(p0[i])
        fd = (float(f(p0.at[i].add(dp))) - float(f(p0.at[i].add(-dp)))) / (2 * dp)
        assert g[i] == pytest.approx(fd, rel=1e-6)
    assert abs(g[0] / g[1] * fit.c / fit.beta - 1) > 1e-4  # no longer a function of c beta only


def test_checkpoint_bounds_reverse_mode_memory(fit, setup):
    """With checkpoint=True the compiled gradient of a 1000-step run keeps one carry per
    frame plus one block: its temporary memory is far below the plain scan's (measured
    0.2 GB against 4 GB for 20 x 50 steps)."""
    cell = setup.cells["x"]

    def temp_bytes(checkpoint):
        def c2(p):
            return wave.wave_speed_squared(cell, material(p[0], p[1]), width=setup.width, dt=setup.dt,
                                           n_inner=50, n_outer=20, checkpoint=checkpoint)
        stats = jax.jit(jax.grad(c2)).lower(jnp.array([fit.c, fit.beta])).compile().memory_analysis()
        if stats is None:
            pytest.skip("no memory analysis on this backend")
        return stats.temp_size_in_bytes

    assert temp_bytes(True) < 0.2 * temp_bytes(False)


def test_wave_speed_fit_agrees_with_the_static_fit(fit, setup):
    """beta fitted (at the static c) to the target c_l = sqrt((lambda + 2 mu)/rho) = 1800 m/s,
    measured by the waves from the closed-form start, equals the static fit's beta to 1e-9
    (measured 1.4e-13)."""
    target = math.sqrt(1.2 * E0 / RHO)
    beta0 = continuum_constants(E0, GC0)[1]
    wf = wave.fit_beta_to_wave_speed(target, fit.c, beta0, setup, RHO)
    assert abs(wf.speeds[0] / target - 1) > 1e-3  # the closed form misses the target
    assert abs(wf.residual) < 1e-10
    assert wf.beta == pytest.approx(fit.beta, rel=1e-9)
