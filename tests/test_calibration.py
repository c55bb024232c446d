"""Virtual tests on the discrete model and the lattice calibration of (c, beta)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from pdjax.calibration import fit as calibration, virtual_tests as vt
from pdjax.model.bonds import padded_bonds
from pdjax.cli import main
from pdjax.model.geometry import rectangle_grid
from pdjax.model.material import Material, continuum_constants, continuum_moduli, influence_moment, paper_constants
from pdjax.scenes.sen import PAPER_CONSTANTS

E0, GC0 = 3.24e9, 500.0
HORIZONS = (2.5e-3, 1.25e-3, 0.625e-3)


def material(c=411.0, beta=6.4e6, horizon=2.5e-3, influence="normalized"):
    return Material(jnp.asarray(c), jnp.asarray(beta), jnp.asarray(1200.0), horizon, influence)


def patch(m, horizon=2.5e-3, influence="normalized", cols=None):
    """A grid as in the SEN scene (rows at y = (j + 1/2) h about x2 = 0) and its padded bonds."""
    h = horizon / m
    R = int(np.ceil(m))
    nx = cols or 2 * R + 1
    ny = 2 * (2 * R + 1)
    grid = rectangle_grid(nx * h, ny * h, h, 0.0, -ny * h / 2)
    return grid, padded_bonds(grid, horizon, influence)


@pytest.mark.parametrize("m", [3, 4.5])
def test_elastic_test_matches_a_simulation_lattice(m):
    """The stencil sum equals the energy density of the centre node of a real padded-bond
    patch under u = eps x (same offsets, weights, partial areas), at a finite strain."""
    grid, bonds = patch(m)
    mat = material()
    F = np.array([[3e-4, 1e-4], [1e-4, -2e-4]])
    x = grid.positions
    u = x @ F.T
    S = bonds.bond_strain(jnp.asarray(u))
    w = np.sum(np.asarray(bonds.coef) * np.where(np.asarray(bonds.valid), np.asarray(mat.g(bonds.sqrt_r * S)), 0.0),
               axis=1) / grid.h**2
    centre = np.argmin(np.linalg.norm(x - x.mean(axis=0), axis=1))
    assert np.asarray(bonds.valid)[centre].all()
    assert w[centre] == pytest.approx(float(vt.energy_density(F, mat, m)), rel=1e-12)


@pytest.mark.parametrize("m", [3, 4])
def test_fracture_test_matches_a_simulation_lattice(m):
    """Gc = energy of the bonds that the SEN layout marks as crossing x2 = 0, per unit length,
    counted over the columns far from the patch's left and right edges."""
    R = int(np.ceil(m))
    grid, bonds = patch(m, cols=6 * R)
    mat = material()
    x = grid.positions[:, 0]
    inner = (x > 2 * R * grid.h) & (x < 4 * R * grid.h)
    cols = len(np.unique(np.floor(x[inner] / grid.h)))
    crossing = bonds.bonds_crossing(grid, 0.0)
    energy = np.sum(np.asarray(bonds.coef)[inner] * crossing[inner]) * float(mat.c)
    assert energy / (cols * grid.h) == pytest.approx(float(vt.fracture_energy(mat, m)), rel=1e-12)


def test_hessian_is_the_small_strain_limit():
    """w(eps) at strains of 1e-7 equals the quadratic form of the exact Hessian (the quartic
    term is beta r eps^2 ~ 1e-10 smaller)."""
    mat = material()
    mod = vt.measure(float(mat.c), float(mat.beta), 2.5e-3, 4)
    C11, C12, C66 = mod["C11"], mod["C12"], mod["C66"]
    w = jax.jit(lambda F: vt.energy_density(F, mat, 4))
    for e11, e22, e12 in np.random.default_rng(0).normal(size=(4, 3)) * 1e-7:
        quad = 0.5 * C11 * (e11**2 + e22**2) + C12 * e11 * e22 + 2 * C66 * e12**2
        F = np.array([[e11, e12], [e12, e22]])
        assert float(w(F)) == pytest.approx(quad, rel=1e-8)


@pytest.mark.parametrize("m", [2, 3, 4, 8])
def test_cauchy_relation_gives_nu_one_quarter(m):
    """C12 and C66 are measured independently (mixed and shear second derivatives); a pair
    potential has C12 = C66, so the isotropic part has mu = lambda, nu = 1/4.  The lattice
    itself is anisotropic (Zener ratio != 1), less so as m grows."""
    mod = vt.measure(411.0, 6.4e6, 2.5e-3, m)
    assert mod["C12"] == pytest.approx(mod["C66"], rel=1e-12)
    assert mod["nu"] == pytest.approx(0.25, abs=1e-12)
    assert mod["mu"] == pytest.approx(mod["lambda"], rel=1e-12)
    assert abs(mod["zener"] - 1) > 1e-4


def test_continuum_limit_recovers_closed_forms():
    """E and Gc of the lattice tend to the closed forms (mu = M c beta / 2, Gc = 4 c M / pi)
    as m grows, about second order in h = eps / m; at m = 32 within 0.1%."""
    errs = {m: vt.lattice_errors(m) for m in (4, 8, 16, 32)}
    for key in ("E", "Gc", "C11", "C66"):
        e = [abs(errs[m][key]) for m in (4, 8, 16, 32)]
        assert e[0] > e[1] > e[2] > e[3], key
        assert abs(errs[32][key]) < 1e-3, key
        assert math.log(e[1] / e[3]) / math.log(4) > 1.5, key
    for m in (4, 8, 16, 32):
        assert errs[m]["E"] < 0 and errs[m]["Gc"] < 0  # the lattice is softer and weaker


def test_lattice_errors_for_the_paper_influence_are_the_same():
    """J = 1 - r is J = 12 (1 - r) / 12: the relative lattice errors do not change."""
    a, b = vt.lattice_errors(4), vt.lattice_errors(4, "paper")
    for key in ("E", "Gc"):
        assert a[key] == pytest.approx(b[key], rel=1e-10)


def test_virtual_tests_are_free_of_h():
    """At fixed m the measured moduli do not depend on the horizon (so nor does the fit)."""
    mods = [vt.measure(411.0, 6.4e6, eps, 4) for eps in HORIZONS]
    for key in ("E", "Gc", "C11", "C66"):
        for mod in mods[1:]:
            assert mod[key] == pytest.approx(mods[0][key], rel=1e-12)


def test_gradients_match_finite_differences():
    """d(E, Gc)/d(c, beta) of the virtual tests by jax against central differences, with and
    without failure (with failure at k S_c, Gc does not depend on beta)."""
    arrays = vt.stencil_arrays(2.5e-3, 4)
    c, beta = 411.0, 6.4e6
    for k in (None, 3.0):
        f = lambda p: jnp.stack([vt.moduli_on(p[0], p[1], arrays, k)[q] for q in ("E", "Gc")])
        J = np.asarray(jax.jacfwd(f)(jnp.array([c, beta])))
        for i, step in enumerate((1e-3 * c, 1e-3 * beta)):
            dp = np.zeros(2)
            dp[i] = step
            fd = (np.asarray(f(jnp.array([c, beta]) + dp)) - np.asarray(f(jnp.array([c, beta]) - dp))) / (2 * step)
            np.testing.assert_allclose(J[:, i], fd, rtol=1e-8, atol=1e-12 * np.abs(J).max())
        assert abs(J[1, 1]) < 1e-14 * abs(J[1, 0]) * c / beta


def test_gradient_of_finite_strain_energy_matches_finite_differences():
    """A nonlinear virtual test: the energy density at a strain near S_c, d/d(c, beta)."""
    F = np.diag([4e-4, 1e-4])

    def w(p):
        mat = Material(p[0], p[1], jnp.asarray(1.0), 2.5e-3, "normalized")
        return vt.energy_density(F, mat, 4)

    p0 = jnp.array([411.0, 6.4e6])
    g = np.asarray(jax.grad(w)(p0))
    for i in range(2):
        dp = np.zeros(2)
        dp[i] = 1e-5 * float(p0[i])
        fd = (float(w(p0 + dp)) - float(w(p0 - dp))) / (2 * dp[i])
        assert g[i] == pytest.approx(fd, rel=1e-7)


@pytest.mark.parametrize("influence", ["normalized", "paper"])
@pytest.mark.parametrize("E,Gc", [(E0, GC0), (70e9, 20.0)])
def test_calibration_recovers_its_targets(E, Gc, influence):
    fit = pdjax.calibrate(E=E, Gc=Gc, horizon=2.5e-3, m=4, influence=influence)
    assert fit.converged and fit.iterations <= 10
    assert max(abs(fit.residuals["E"]), abs(fit.residuals["Gc"])) < 1e-10
    assert fit.loss_history[-1] < 1e-6 * fit.loss_history[0]
    mod = vt.measure(fit.c, fit.beta, 2.5e-3, 4, influence)  # a fresh measurement
    assert mod["E"] == pytest.approx(E, rel=1e-9)
    assert mod["Gc"] == pytest.approx(Gc, rel=1e-9)
    assert mod["nu"] == pytest.approx(0.25, abs=1e-12)
    assert fit.start == pytest.approx(continuum_constants(E, Gc, influence))


def test_calibration_with_failure():
    """Bonds that break at k S_c give up g(k r_c) = c (1 - exp(-k^2/2)) each: the fit raises c
    by exactly 1 / (1 - exp(-k^2/2)) and keeps c beta; at k = 10 that factor is 1 in float64."""
    free = pdjax.calibrate(E0, GC0, 2.5e-3, 4)
    for k in (3.0, 10.0):
        fit = pdjax.calibrate(E0, GC0, 2.5e-3, 4, failure_k=k)
        assert fit.converged
        assert vt.measure(fit.c, fit.beta, 2.5e-3, 4, k=k)["Gc"] == pytest.approx(GC0, rel=1e-9)
        assert fit.c == pytest.approx(free.c / -math.expm1(-k * k / 2), rel=1e-9)
        assert fit.c * fit.beta == pytest.approx(free.c * free.beta, rel=1e-9)


def test_fit_is_the_same_for_every_horizon():
    fits = [pdjax.calibrate(E0, GC0, eps, 4) for eps in HORIZONS]
    for fit in fits[1:]:
        assert fit.c == pytest.approx(fits[0].c, rel=1e-10)
        assert fit.beta == pytest.approx(fits[0].beta, rel=1e-10)


def test_calibration_tends_to_the_closed_form():
    """As m grows, the lattice fit tends to continuum_constants (0.3% off at m = 16)."""
    c0, b0 = continuum_constants(E0, GC0)
    dev = []
    for m in (4, 16):
        fit = pdjax.calibrate(E0, GC0, 2.5e-3, m)
        dev.append(max(abs(fit.c / c0 - 1), abs(fit.c * fit.beta / (c0 * b0) - 1)))
    assert dev[1] < dev[0] / 4
    assert dev[1] < 5e-3


def test_paper_constants_give_about_twice_E():
    """The published (c, beta) give E_eff = 2 E (1 + lattice error): in the continuum limit
    exactly 2 E (docs/calibration.md), on the m = 4 lattice 2 E (1 - 2.4%), within 3% of 2 E; and Gc
    (1 - 4.7%) within 6% of the intended 500 J/m^2."""
    assert continuum_moduli(*paper_constants(E0, GC0))["E"] == pytest.approx(2 * E0, rel=1e-5)
    err = vt.lattice_errors(4)
    for eps in HORIZONS:
        mod = vt.measure(*PAPER_CONSTANTS, eps, 4)
        assert mod["E"] / (2 * E0) == pytest.approx(1 + err["E"], rel=1e-4)  # 392.7 is rounded
        assert abs(mod["E"] / (2 * E0) - 1) < 0.03
        assert abs(mod["Gc"] / GC0 - 1) < 0.06
    assert vt.measure(*PAPER_CONSTANTS, 2.5e-3, 32)["E"] / (2 * E0) == pytest.approx(1, abs=1e-3)


def test_lattice_factors_are_exact_scalings():
    """E_lattice = f_E c beta and Gc_lattice = f_G c, so a fit for any target is a scaling of
    one fit: calibrated_constants (cached, scaled) equals a fresh calibrate."""
    fE, fG = vt.lattice_factors(4)
    mod = vt.measure(411.0, 6.4e6, 2.5e-3, 4)
    assert mod["E"] == pytest.approx(fE * 411.0 * 6.4e6, rel=1e-12)
    assert mod["Gc"] == pytest.approx(fG * 411.0, rel=1e-12)
    for E, Gc, m in ((E0, GC0, 4), (1.1e10, 73.0, 4), (2e9, 900.0, 4.5)):
        c, beta = calibration.calibrated_constants(E, Gc, 1e-3, m)
        fit = pdjax.calibrate(E, Gc, 1e-3, m)
        assert c == pytest.approx(fit.c, rel=1e-9)
        assert beta == pytest.approx(fit.beta, rel=1e-9)


def check_table(keys):
    for key in keys:
        assert calibration._TABLE[key] == pytest.approx(calibration._computed_unit_fit(*key, None), rel=1e-10)


def test_table_is_a_cache_of_the_fit():
    check_table([(4.0, "normalized"), (4.0, "paper")])


def test_every_table_entry_gives_the_targets_on_its_lattice():
    """The fit a table entry caches is the unique (c, beta) whose virtual tests return the
    targets (E_lattice = f_E c beta, Gc_lattice = f_G c: one root), so an entry is right iff
    its constants give E and Gc on its lattice to the fit's rtol, 1e-10 (measured: 2e-14).
    The virtual tests at every m cost one compile each (about 1 s), the fits (the slow test
    below) a few seconds each.  And a pair potential has nu = 1/4 (Cauchy relation)."""
    for (m, influence), (c_unit, beta_unit) in sorted(calibration._TABLE.items()):
        c, beta = c_unit * GC0, beta_unit * E0 / GC0
        mod = vt.measure(c, beta, 1e-3, m, influence)
        assert mod["E"] == pytest.approx(E0, rel=1e-10), (m, influence)
        assert mod["Gc"] == pytest.approx(GC0, rel=1e-10), (m, influence)
        assert mod["nu"] == pytest.approx(0.25, abs=1e-12), (m, influence)


@pytest.mark.slow
def test_whole_table_is_a_cache_of_the_fit():
    check_table(sorted(calibration._TABLE))


def test_sen_calibrated_preset_uses_the_lattice_fit(scene):
    c, beta = calibration.calibrated_constants(E0, GC0, scene.meta["horizon"], scene.meta["m"])
    assert float(scene.material.c) == c and float(scene.material.beta) == beta
    mod = vt.measure(c, beta, scene.meta["horizon"], scene.meta["m"])
    assert mod["E"] == pytest.approx(E0, rel=1e-9) and mod["Gc"] == pytest.approx(GC0, rel=1e-9)


def test_cli_calibrate(capsys):
    assert main(["calibrate", "--E", "3.24e9", "--Gc", "500", "--horizon", "2.5e-3", "--m", "4"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line.split()[:1] in (["calibrated"], ["paper"])}
    c, beta, E, nu, Gc = (float(v) for v in rows["calibrated"])
    assert E == pytest.approx(E0, rel=1e-5) and Gc == pytest.approx(GC0, rel=1e-5) and nu == 0.25
    fit = pdjax.calibrate(E0, GC0, 2.5e-3, 4)
    assert c == pytest.approx(fit.c, rel=1e-5) and beta == pytest.approx(fit.beta, rel=1e-5)
    c, beta, E, nu, Gc = (float(v) for v in rows["paper"])
    assert (c, beta) == PAPER_CONSTANTS
    assert E == pytest.approx(vt.measure(*PAPER_CONSTANTS, 2.5e-3, 4)["E"], rel=1e-5)


def test_influence_moment_enters_as_expected():
    """Sanity of the closed forms used above: f_E -> 5 M / 4 and f_G -> 4 M / pi."""
    for influence in ("normalized", "paper"):
        fE, fG = vt.lattice_factors(32, influence)
        M = influence_moment(influence)
        assert fE == pytest.approx(5 * M / 4, rel=1e-3)
        assert fG == pytest.approx(4 * M / math.pi, rel=1e-3)
