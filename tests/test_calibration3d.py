"""The lattice calibration of (c, beta) in 3-D (``dim=3``), checked against independent
measurements on a 3-D body built with ``stencil_bonds`` (docs/calibration.md, "Three
dimensions").

The virtual tests (``virtual_tests``, ``dim=3``) are exact per-offset sums on the stencil of
an interior node of the cubic lattice; the body checks below compute the same quantities from
a displacement field through the layout (``bond_strain``, ``coef``, ``valid``) and
``energy.energy_from_strain``, with no per-offset formula of the virtual tests.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax.calibration import fit as calibration, virtual_tests as vt
from pdjax.cli import main
from pdjax.model import energy
from pdjax.model.geometry import box_grid
from pdjax.model.material import Material, continuum_constants, continuum_moduli, influence_moment
from pdjax.model.stencil import stencil_bonds

E0, GC0 = 3.24e9, 500.0  # the default targets of ``pdjax calibrate`` (and of the SEN scene)
HORIZON, M = 2.5e-3, 4
H = HORIZON / M


@pytest.fixture(scope="module")
def fit3():
    with jax.enable_x64(True):
        return calibration.calibrate(E0, GC0, HORIZON, M, dim=3)


def material(c, beta):
    return Material(jnp.asarray(c, jnp.float64), jnp.asarray(beta, jnp.float64), jnp.asarray(1200.0), HORIZON)


@pytest.fixture(scope="module")
def box():
    """A box of 10^3 cells of side ``H``, its stencil layout, and the mask of the nodes at
    least one horizon from every face (whose stencils are complete: 2^3 of them)."""
    grid = box_grid((10 * H,) * 3, H)
    bonds = stencil_bonds(grid, HORIZON, "normalized")
    points = grid.points
    interior = np.all((points >= HORIZON * (1 - 1e-12)) & (10 * H - points >= HORIZON * (1 - 1e-12)), axis=-1)
    return grid, bonds, interior


def test_fit_reproduces_E_and_Gc_on_the_3d_lattice(fit3):
    """The fit converges to the 2-D fit's tolerance (residuals below 1e-10; measured 2e-14),
    a fresh measurement gives E and Gc to 1e-9 and nu = 1/4 (the Cauchy relation C12 = C44,
    measured independently), and the fit is free of the horizon."""
    assert fit3.converged and fit3.iterations <= 10
    assert max(abs(fit3.residuals["E"]), abs(fit3.residuals["Gc"])) < 1e-10
    assert fit3.loss_history[-1] < 1e-6 * fit3.loss_history[0]
    assert fit3.start == pytest.approx(continuum_constants(E0, GC0, dim=3))
    assert fit3.targets["dim"] == 3
    mod = vt.measure(fit3.c, fit3.beta, HORIZON, M, dim=3)
    assert mod["E"] == pytest.approx(E0, rel=1e-9)
    assert mod["Gc"] == pytest.approx(GC0, rel=1e-9)
    assert mod["nu"] == pytest.approx(0.25, abs=1e-12)
    assert mod["C12"] == pytest.approx(mod["C44"], rel=1e-12)
    assert mod["mu"] == pytest.approx(mod["lambda"], rel=1e-12)
    assert abs(mod["zener"] - 1) > 1e-3  # the cubic lattice is anisotropic
    other = calibration.calibrate(E0, GC0, HORIZON / 2, M, dim=3)  # same stencil shape: no compile
    assert other.c == pytest.approx(fit3.c, rel=1e-10) and other.beta == pytest.approx(fit3.beta, rel=1e-10)
    # the scaled form that scenes read
    assert calibration.calibrated_constants(2 * E0, GC0 / 2, HORIZON, M, dim=3) == pytest.approx(
        (fit3.c / 2, fit3.beta * 4), rel=1e-9)


def test_uniaxial_strain_energy_of_a_body(fit3, box):
    """The box under ``u = A x``: the strain energy of the bonds whose first node lies at
    least one horizon from every face (each bond's ``coef`` counts both ordered pairs), per
    volume of those nodes, against the fitted constants' moduli (to 1e-8; measured 4e-11,
    the exp nonlinearity ``beta r S^2`` at strains of 1e-7).

    * Uniaxial strain along x1, ``A = e e1 e1``: ``C11 / 2 e^2``, C11 of the virtual test.
    * Uniaxial strain along ``n = (0, 1, phi) / |.|`` (an icosahedral axis,
      ``phi = (1 + sqrt 5) / 2``): ``(lambda + 2 mu) / 2 e^2`` with ``lambda = mu = 2 E / 5``
      of the targets, the orientation average that E is fitted to.  A cubic lattice's
      uniaxial modulus along ``n`` is ``C11 - 2 (C11 - C12 - 2 C44) (n1^2 n2^2 + n2^2 n3^2 +
      n3^2 n1^2)``, and on an icosahedral axis that sum is 1/5, its average over the sphere.
      It differs from ``C11`` by 0.6% (the cubic anisotropy), which the check resolves.
    * A general strain: the cubic quadratic form in ``C11, C12, C44`` (so the body has the
      cubic symmetry the Voigt average assumes).

    Each energy is computed eagerly (a compile of the 125-offset strain costs more than the
    three evaluations)."""
    grid, bonds, interior = box
    mat = material(fit3.c, fit3.beta)
    mod = fit3.moduli
    n_int = int(interior.sum())
    assert n_int == 8 and np.asarray(bonds.valid)[:, interior].all()
    x = jnp.asarray(grid.positions)
    first = bonds.valid & jnp.asarray(np.broadcast_to(interior, bonds.valid.shape))

    def density(A):
        S = bonds.bond_strain(bonds.to_state(x @ jnp.asarray(A).T))
        return float(energy.energy_from_strain(S, bonds, mat, first)) / (n_int * H**3)

    e = 1e-7
    w = density(np.diag([e, 0.0, 0.0]))
    assert w == pytest.approx(mod["C11"] / 2 * e**2, rel=1e-8)
    phi = (1 + math.sqrt(5)) / 2
    n = np.array([0.0, 1.0, phi]) / math.sqrt(1 + phi * phi)
    assert n[1] ** 2 * n[2] ** 2 == pytest.approx(0.2, rel=1e-14)
    iso = density(e * np.outer(n, n))
    lam = mu = 2 * E0 / 5
    assert iso == pytest.approx((lam + 2 * mu) / 2 * e**2, rel=1e-8)
    assert abs(w / iso - 1) > 5e-3
    A = 1e-7 * np.array([[1.0, 0.3, -0.2], [0.3, -0.6, 0.4], [-0.2, 0.4, 0.8]])
    quad = (0.5 * mod["C11"] * np.sum(np.diag(A) ** 2) + mod["C12"] * (A[0, 0] * A[1, 1] + A[0, 0] * A[2, 2]
            + A[1, 1] * A[2, 2]) + 2 * mod["C44"] * (A[0, 1] ** 2 + A[0, 2] ** 2 + A[1, 2] ** 2))
    assert density(A) == pytest.approx(quad, rel=1e-8)


def test_separation_across_a_lattice_plane(fit3, box):
    """The box cut by the plane ``x2 = y0`` between two node planes (0.3 h above the fifth):
    the upper part moved rigidly by ``delta = 1.6 h`` along x2, so every bond across the plane
    is stretched past ``g = c`` (``beta r S^2 > 200``) and no other bond is strained.  The
    energy of the bonds whose first node lies in a column at least one horizon from the x1
    and x3 faces, per area of those columns (``h^2`` each), is the virtual test's Gc (full
    separation) to 1e-12, and is the fit's Gc = 500 J/m^2.  The same bonds are the layout's
    plane crossing, wherever the plane lies between the two node planes."""
    grid, bonds, _ = box
    mat = material(fit3.c, fit3.beta)
    y0 = 4.8 * H  # nodes at (j + 1/2) h
    x = grid.positions
    u = bonds.to_state(jnp.asarray(np.where(x[:, 1:2] > y0, [0.0, 1.6 * H, 0.0], 0.0)))
    S = bonds.bond_strain(u)
    inside = lambda a: (a >= HORIZON * (1 - 1e-12)) & (10 * H - a >= HORIZON * (1 - 1e-12))
    cols = inside(grid.xs)[:, None] & inside(grid.zs)[None, :]  # (nx, nz)
    in_cols = np.broadcast_to(cols[:, None, :], bonds.valid.shape)
    n_cols = int(cols.sum())
    assert n_cols == 4
    total = float(energy.energy_from_strain(S, bonds, mat, bonds.valid & jnp.asarray(in_cols)))
    Gc = float(vt.fracture_energy(mat, M, dim=3))
    assert total / (n_cols * H**2) == pytest.approx(Gc, rel=1e-12)
    assert Gc == pytest.approx(GC0, rel=1e-9)
    coef = np.broadcast_to(np.asarray(bonds.coef), bonds.valid.shape)
    for y in (4.8 * H, 5.0 * H, 5.45 * H):  # between the node planes 4.5 h and 5.5 h
        crossing = np.broadcast_to(bonds.bonds_crossing(grid, y), bonds.valid.shape) & np.asarray(bonds.valid)
        assert np.sum(coef[crossing & in_cols]) * fit3.c / (n_cols * H**2) == pytest.approx(Gc, rel=1e-12)


def test_continuum_limit_3d():
    """As m grows the 3-D lattice tends to the closed forms ``E = 5/2 mu``, ``mu = lambda =
    2 c beta M_3 / 5`` and ``Gc = 3/2 c M_3``.  Measured (normalized J, the same for the paper's
    J = 1 - r): E -5.08%, -1.83%, -1.09% and Gc -10.70%, -5.12%, -2.61% at m = 3, 4, 6 (at
    m = 8: -0.57% and -1.43%)."""
    errs = {}
    for m in (3, 4, 6):
        mod = vt.measure(1.0, 1.0, 1.0, m, dim=3)
        M3 = influence_moment("normalized", dim=3)
        errs[m] = (mod["E"] / (2.5 * 2 * M3 / 5) - 1, mod["Gc"] / (1.5 * M3) - 1)
        lat = vt.lattice_errors(m, dim=3)
        assert lat["E"] == pytest.approx(errs[m][0], rel=1e-12) and lat["Gc"] == pytest.approx(errs[m][1], rel=1e-12)
        assert abs(lat["nu"]) < 1e-12
        paper = vt.lattice_errors(m, "paper", dim=3)
        assert paper["E"] == pytest.approx(lat["E"], rel=1e-10) and paper["Gc"] == pytest.approx(lat["Gc"], rel=1e-10)
    for i in range(2):
        e = [abs(errs[m][i]) for m in (3, 4, 6)]
        assert e[0] > e[1] > e[2]
        assert all(errs[m][i] < 0 for m in (3, 4, 6))  # softer and weaker
    assert abs(errs[6][0]) < 0.012 and abs(errs[6][1]) < 0.03
    expected = {3: (-0.0508, -0.1070), 4: (-0.0183, -0.0512), 6: (-0.0109, -0.0261)}
    for m, (eE, eG) in expected.items():
        assert errs[m][0] == pytest.approx(eE, abs=1e-4) and errs[m][1] == pytest.approx(eG, abs=1e-4)


def test_closed_forms_round_trip_3d():
    c, beta = continuum_constants(E0, GC0, dim=3)
    assert c == pytest.approx(2 * GC0 / (3 * 0.6), rel=1e-14)
    mod = continuum_moduli(c, beta, dim=3)
    assert mod["E"] == pytest.approx(E0, rel=1e-12) and mod["Gc"] == pytest.approx(GC0, rel=1e-12)
    assert mod["mu"] == pytest.approx(2 * c * beta * 0.6 / 5, rel=1e-14)
    with pytest.raises(ValueError):
        continuum_constants(E0, GC0, dim=4)


def test_cli_calibrate_3d(capsys, fit3):
    assert main(["calibrate", "--dim", "3"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("3-D lattice eps = 0.0025 m, m = 4")
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in out.splitlines()
            if line.split()[:1] in (["calibrated"], ["continuum"])}
    c, beta, E, nu, Gc = rows["calibrated"]
    assert E == pytest.approx(E0, rel=1e-5) and Gc == pytest.approx(GC0, rel=1e-5) and nu == 0.25
    assert c == pytest.approx(fit3.c, rel=1e-5) and beta == pytest.approx(fit3.beta, rel=1e-5)
    c, beta, E, nu, Gc = rows["continuum"]
    assert (c, beta) == pytest.approx(continuum_constants(E0, GC0, dim=3), rel=1e-5)
    assert E == pytest.approx(E0 * 0.98165, rel=1e-4) and Gc == pytest.approx(GC0 * 0.94882, rel=1e-4)


def test_3d_table_is_a_fresh_fit():
    """``fit._TABLE_3D`` (what 3-D scenes read, to skip a compile) equals a fresh fit."""
    with jax.enable_x64(True):
        for (m, influence), unit in sorted(calibration._TABLE_3D.items()):
            assert unit == pytest.approx(calibration._computed_unit_fit(m, influence, None, 3), rel=1e-10)
