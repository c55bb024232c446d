"""Closed forms of the material and the homogeneous-strain patch test."""

import math

import numpy as np
import pytest

import pdjax
from conftest import small_sen
from pdjax.model.material import continuum_constants, continuum_moduli, influence_moment, paper_constants


def test_paper_constants_reproduce_published_numbers():
    c, beta = paper_constants(3.24e9, 500.0)
    assert c == pytest.approx(392.699, rel=1e-6)
    assert beta == pytest.approx(1.32009e7, rel=1e-5)


def test_influence_moments():
    r = np.linspace(0, 1, 200001)
    for name in ("normalized", "paper"):
        J = pdjax.model.material.influence_value(name, r)
        assert np.trapezoid(r**2 * J, r) == pytest.approx(influence_moment(name), rel=1e-8)


def test_continuum_constants_round_trip():
    c, beta = continuum_constants(3.24e9, 500.0)
    mod = continuum_moduli(c, beta)
    assert mod["E"] == pytest.approx(3.24e9, rel=1e-12)
    assert mod["Gc"] == pytest.approx(500.0, rel=1e-12)
    # the published constants are twice as stiff (docs/calibration.md)
    assert continuum_moduli(*paper_constants(3.24e9, 500.0))["E"] == pytest.approx(6.48e9, rel=1e-5)


def interior_energy_density(scene, F):
    """Energy density (J/m^3) at interior nodes under u = F x, from the padded layout."""
    x = scene.positions
    u = x @ F.T
    b = scene.model.bonds
    mat = scene.material
    S = np.asarray(b.bond_strain(b.to_state(u)))
    w = np.sum(np.asarray(b.coef) * np.where(np.asarray(b.valid), np.asarray(mat.g(np.asarray(b.sqrt_r) * S)), 0),
               axis=1) / scene.volumes
    eps = scene.meta["horizon"]
    far = ((x[:, 0] > 2 * eps) & (x[:, 0] < 0.1 - 2 * eps) & (np.abs(x[:, 1]) > 3 * eps)
           & (np.abs(x[:, 1]) < 0.15 - 2 * eps))
    return w[far], far, u


@pytest.mark.parametrize("m,tol", [(2, 0.15), (4, 0.04), (8, 0.015)])
def test_homogeneous_strain_energy_density(m, tol):
    """Interior nodes: zero force, and the energy density mu|E|^2 + lambda/2 tr(E)^2 with
    mu = lambda = M c beta / 2 up to the lattice error (measured: m=2 -9.6%, m=4 -2.2%,
    m=8 -0.5%; the lattice is softer)."""
    scene = small_sen(m=m, layout="padded", failure=False)
    F = np.array([[2e-6, 0.7e-6], [0.7e-6, -1e-6]])
    w, far, u = interior_energy_density(scene, F)
    mu = continuum_moduli(float(scene.material.c), float(scene.material.beta))["mu"]
    closed = mu * np.sum(F * F) + mu / 2 * np.trace(F) ** 2
    assert np.ptp(w) <= 1e-9 * closed  # all interior nodes see the same lattice
    err = w[0] / closed - 1
    assert -tol < err < 0
    f = scene.force(u)
    typical = np.abs(scene.force(u * np.random.default_rng(0).normal(size=u.shape))).max()
    assert np.abs(f[far]).max() <= 1e-9 * typical


def test_lattice_error_decreases_with_m():
    F = np.diag([1e-6, 1e-6])
    errs = []
    for m in (2, 4, 8):
        scene = small_sen(m=m, layout="padded", failure=False)
        w, _, _ = interior_energy_density(scene, F)
        mu = continuum_moduli(float(scene.material.c), float(scene.material.beta))["mu"]
        errs.append(abs(w[0] / (mu * 2e-12 + mu / 2 * 4e-12) - 1))
    assert errs[0] > errs[1] > errs[2]
    # roughly second order in h = eps/m
    assert math.log(errs[0] / errs[2]) / math.log(4) > 1.5


@pytest.mark.parametrize("compression", ["cohesive", "elastic"])
def test_closed_form_slope_is_the_gradient_of_g(compression):
    """``dg`` (the kernels' ``g'``) equals ``jax.grad(g)``; ``well_slope`` is the same
    function in the scaled variable ``z = sqrt(beta) r``; ``surviving_z`` is the failure test
    ``|S| <= k S_c`` in that variable."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from pdjax.model.energy import within_failure_strain

    mat = dataclasses.replace(small_sen().material, compression=compression)
    r_c = 1.0 / math.sqrt(2.0 * float(mat.beta))
    r = jnp.linspace(-12 * r_c, 12 * r_c, 2001)
    grad = jax.vmap(jax.grad(mat.g))(r)
    assert float(jnp.max(jnp.abs(mat.dg(r) - grad))) <= 1e-13 * float(jnp.max(jnp.abs(grad)))
    z = jnp.sqrt(mat.beta) * r
    np.testing.assert_allclose(2 * mat.c * jnp.sqrt(mat.beta) * mat.well_slope(z), grad, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(grad))))
    sqrt_r = 0.03  # any bond length: sqrt(r) S = r
    S = r / sqrt_r
    k = 10.0
    keep = within_failure_strain(S, sqrt_r, mat, k)
    near = jnp.abs(jnp.abs(z) - k / math.sqrt(2)) < 1e-9  # round-off at the threshold itself
    assert bool(jnp.all((mat.surviving_z(z, k) == keep) | near))
    assert not bool(jnp.all(keep))
