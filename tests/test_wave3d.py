"""Plane waves through the time stepper in 3-D (issue 21): the periodic cell of the cubic
lattice, its long-wave moduli against the 3-D static virtual test, and the P-wave speed
against the isotropic closed form."""

import math
from types import SimpleNamespace

import jax
import numpy as np
import pytest

from pdjax.calibration import virtual_tests as vt, wave
from pdjax.model.geometry import stencil_offsets

E0, GC0, RHO, EPS, M = 3.24e9, 500.0, 1200.0, 2.5e-3, 4.0
# A short pulse (half-width 2 horizons, 2 horizons of travel, a cell of 28 horizons): the
# moment identity is exact for any pulse, so a small cell keeps the file fast.
RUN = dict(width=2.0, travel=2.0, dim=3)


# The 3-D calibration of the default material at m = 4 (``pdjax.calibrate(E0, GC0, EPS, M,
# dim=3)``, docs/calibration.md; its fit is tests/test_calibration3d.py's, and its L-BFGS
# compile alone would take this file's budget): ``static`` checks that these constants give
# E0 and GC0 on the lattice.
FIT = SimpleNamespace(c=585.5204785906, beta=9394945.746945871)


@pytest.fixture(scope="module")
def fit():
    return FIT


@pytest.fixture(scope="module")
def static(fit):
    st = vt.measure(fit.c, fit.beta, EPS, M, dim=3)
    assert st["E"] == pytest.approx(E0, rel=1e-10) and st["Gc"] == pytest.approx(GC0, rel=1e-10)
    return st


@pytest.fixture(scope="module")
def setup(fit):
    return wave.wave_setup(EPS, M, c=fit.c, beta=fit.beta, rho=RHO, directions=("x",), **RUN)


@pytest.fixture(scope="module")
def moduli(fit, setup):
    pols = ("longitudinal", "transverse")
    f = jax.jit(lambda c, b: wave.wave_moduli(c, b, setup, RHO, polarisations=pols))
    return {k: float(v) for k, v in f(fit.c, fit.beta).items()}


def test_periodic_3d_cell_is_a_lattice_of_the_simulation(setup):
    """Along x and along the face diagonal [1, 1, 0] every node has the full 3-D stencil of
    distinct neighbours, the bond from a node's neighbour back along -d returns to the node,
    and each bond joins classes ``d . n h`` apart along the normal (``u = f(s)`` is a plane
    wave of the infinite lattice)."""
    offsets = stencil_offsets(M, half=False, dim=3)
    back = {tuple(d): k for k, d in enumerate(offsets)}
    h = EPS / M
    diagonal = wave.wave_cell(EPS, M, "diagonal", 2 * (RUN["travel"] + 6 * RUN["width"]) * EPS, dim=3)
    for cell in (setup.cells["x"], diagonal):
        b = cell.model.bonds
        nbr = np.asarray(b.neighbours)
        assert nbr.shape[1] == len(offsets) and b.dim == 3
        srt = np.sort(nbr, axis=1)
        assert not np.any(srt[:, 1:] == srt[:, :-1])
        assert not np.any(nbr == np.arange(len(nbr))[:, None])
        for k, d in enumerate(offsets):
            assert np.array_equal(nbr[nbr[:, k], back[tuple(-d)]], np.arange(len(nbr)))
        assert np.asarray(b.valid).all()
        assert np.allclose(np.asarray(b.node_volume), h**3, rtol=1e-15)
        jump = (cell.s[nbr] - cell.s[:, None] - (offsets @ cell.normal) * h) / cell.length
        assert np.abs(jump - np.round(jump)).max() < 1e-9
        assert np.allclose(np.stack([cell.normal, cell.tangent, cell.binormal]) @ np.stack(
            [cell.normal, cell.tangent, cell.binormal]).T, np.eye(3))


def test_wave_moduli_equal_the_3d_static_virtual_test(moduli, static):
    """rho c^2 along x equals the cubic lattice's C11 (longitudinal) and C44 (transverse)
    from the static virtual test (measured: agreement to 2e-13 and 7e-14)."""
    assert moduli["L_x"] == pytest.approx(static["C11"], rel=1e-9)
    assert moduli["T_x"] == pytest.approx(static["C44"], rel=1e-9)
    assert static["E"] == pytest.approx(E0, rel=1e-9) and static["nu"] == pytest.approx(0.25, abs=1e-12)


def test_p_wave_speed_against_the_isotropic_closed_form(moduli, static):
    """The x-direction P speed is the isotropic sqrt((lambda + 2 mu)/rho) = sqrt(E (1 - nu) /
    (rho (1 + nu)(1 - 2 nu))) = sqrt(1.2 E / rho) = 1800 m/s (nu = 1/4) times exactly the
    lattice's cubic anisotropy sqrt(C11 / (lambda + 2 mu)), measured 1.00301 at m = 4
    (C11 is 0.60% above lambda + 2 mu): 1805.42 m/s.  The closed form alone is therefore
    good to 0.3% along a lattice axis, the tolerance of a test without the factor."""
    nu = 0.25
    closed = math.sqrt(E0 * (1 - nu) / (RHO * (1 + nu) * (1 - 2 * nu)))
    assert closed == pytest.approx(math.sqrt(1.2 * E0 / RHO), rel=1e-15)
    factor = math.sqrt(static["C11"] / (static["lambda"] + 2 * static["mu"]))
    speed = math.sqrt(moduli["L_x"] / RHO)
    assert speed == pytest.approx(closed * factor, rel=1e-9)
    assert abs(factor - 1) < 0.01
    assert factor == pytest.approx(1.00301, abs=1e-5)
    assert abs(speed / closed - 1) < 0.0035


@pytest.mark.long  # about a minute of compiles and runs on 2 cores: run by .ci/run (-m long)
def test_six_waves_give_the_isotropic_moduli(fit, static):
    """Along x and [1, 1, 0], all three polarisations: rho c^2 = C11, C44, C44 and
    (C11 + C12 + 2 C44)/2, (C11 - C12)/2, C44; the Voigt averages (L_x + 4 L_diagonal)/5 =
    lambda + 2 mu and (3 T_x + 2 T_diagonal)/5 = mu give the static E, nu = 1/4 and c_l =
    sqrt(1.2 E / rho) = 1800 m/s from the dynamics (measured: agreement to 6e-13)."""
    setup = wave.wave_setup(EPS, M, c=fit.c, beta=fit.beta, rho=RHO, **RUN)
    mod = {k: float(v) for k, v in jax.jit(lambda c, b: wave.wave_moduli(c, b, setup, RHO))(fit.c, fit.beta).items()}
    C11, C12, C44 = static["C11"], static["C12"], static["C44"]
    expect = {"L_x": C11, "T_x": C44, "Tz_x": C44, "L_diagonal": (C11 + C12 + 2 * C44) / 2,
              "T_diagonal": (C11 - C12) / 2, "Tz_diagonal": C44, "mu": static["mu"],
              "lambda": static["lambda"], "E": E0, "c_l": math.sqrt(1.2 * E0 / RHO)}
    for key, value in expect.items():
        assert mod[key] == pytest.approx(value, rel=1e-9), key
    assert mod["nu"] == pytest.approx(0.25, abs=1e-9)
