"""The nonlocal energy flux of a box, the running-crack LEFM functions and the opening fit."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from conftest import small_sen
from pdjax.analysis.energy_release import fit_opening, opening_profile
from pdjax.dynamics.energy_flux import box_balance, grid_coordinates
from pdjax.dynamics.stepper import initial_state, step
from pdjax.model import lefm


@pytest.fixture(scope="module")
def scenes():
    return small_sen(symmetric=True), small_sen(symmetric=False)


def elastic_field(positions, amplitude=2e-5, t=0.0):
    """A smooth displacement and velocity field, even in x2 for u1 and odd for u2, small
    enough that no bond softens."""
    x, y = positions[:, 0], positions[:, 1]
    u = np.stack([amplitude * np.sin(40 * x) * np.cos(15 * y), amplitude * np.cos(30 * x) * np.sin(20 * y)], 1)
    v = np.stack([3.0 * np.cos(25 * x + 1) * np.cos(10 * y), -2.0 * np.sin(35 * x) * np.sin(12 * y)], 1)
    return u, v


#: Box half widths (m): three inside the plate and one holding all of it.
BOXES = (0.02, 0.03, 0.04, 1.0)


def balance(scene, u, v, t, center, half_widths):
    model = scene.model
    b = model.bonds
    return {k: np.asarray(x) for k, x in box_balance(
        model, b.to_state(jnp.asarray(u)), b.to_state(jnp.asarray(v)), jnp.asarray(t), grid_coordinates(model, scene.positions),
        jnp.asarray(center), tuple(half_widths)).items()}


def test_box_without_softening_dissipates_nothing(scenes):
    """F_B + P_B = dE_el,B/dt for any field without softened bonds (the flux identity)."""
    for scene in scenes:
        u, v = elastic_field(np.asarray(scene.positions))
        bal = balance(scene, u, v, 100e-6, 0.05, BOXES)
        assert np.all(bal["softened_rate"] == 0) and bal["softened_energy"] == 0
        assert np.all(np.abs(bal["flux"][:-1]) > 1e4)  # a real flux crosses the inner boxes
        assert np.allclose(bal["dissipation"], 0.0, atol=1e-10 * np.abs(bal["flux"]).max())


def test_mirrored_half_gives_the_full_body_balance(scenes):
    """The same symmetric field on the mirrored half and on the whole plate: equal flux,
    rates and convective term for boxes straddling the mirror line."""
    half, full = scenes
    u, v = elastic_field(np.asarray(full.positions), amplitude=4e-4)  # large enough to soften bonds
    uh, vh = elastic_field(np.asarray(half.positions), amplitude=4e-4)
    a = balance(half, uh, vh, 200e-6, 0.055, BOXES)
    b = balance(full, u, v, 200e-6, 0.055, BOXES)
    assert b["softened_energy"] > 0
    for key in ("flux", "power", "elastic_rate", "softened_rate", "convective", "dissipation"):
        assert np.allclose(a[key], b[key], rtol=1e-9, atol=1e-9 * np.abs(b["flux"]).max()), key
    assert np.allclose(a["dissipation"], a["softened_rate"], rtol=1e-9)


def test_whole_body_box_gives_external_power_minus_energy_rate(scenes):
    """A box holding the whole body: no flux, no convective term, and its dissipation is the
    external power minus the rate of change of K + PD_el (central differences of three
    consecutive states of the stepper)."""
    dt = 1e-7
    for scene in scenes:
        model = scene.model
        states = [initial_state(model)]
        for _ in range(42):
            states.append(step(model, states[-1], dt))
        s0, s1, s2 = states[-3:]
        whole = [balance(scene, model.bonds.from_state(s.u), model.bonds.from_state(s.v), float(s.step) * dt,
                         0.05, BOXES) for s in (s0, s1, s2)]
        mid = whole[1]
        rate = (whole[2]["elastic_energy"] - whole[0]["elastic_energy"]) / (2 * dt)
        P = mid["power"][-1]
        assert P > 0 and abs(mid["flux"][-1]) < 1e-9 * P and abs(mid["convective"][-1]) < 1e-9 * P
        assert P == pytest.approx(model.bonds.energy_scale * float(s1.power), rel=1e-9)
        assert abs(mid["dissipation"][-1]) < 1e-3 * P  # no bond has softened yet
        assert mid["dissipation"][-1] == pytest.approx(P - rate, abs=1e-3 * P)


def test_rigid_translation_carries_no_flux(scenes):
    """u = U + V t: no bond strains, no flux, the same kinetic energy on both faces (a mirrored
    half can only translate along the mirror line)."""
    for scene, (U, V) in zip(scenes, (([3e-4, 0.0], [5.0, 0.0]), ([3e-4, -2e-4], [5.0, 2.0]))):
        n = len(scene.positions)
        u, v = np.tile(U, (n, 1)), np.tile(V, (n, 1))
        bal = balance(scene, u, v, 0.0, 0.05, BOXES)
        kinetic = 0.5 * 1200.0 * np.dot(V, V)
        assert np.all(bal["flux"] == 0) and np.all(bal["softened_rate"] == 0)
        assert np.allclose(bal["convective"], 0.0, atol=1e-12 * kinetic)


def test_lefm_functions_at_rest_and_at_the_rayleigh_speed():
    w = lefm.wave_speeds(3.24e9, 1200.0, 0.25)
    cs, cl = w["c_s"], w["c_l"]
    assert w["c_R"] / cs == pytest.approx(math.sqrt(2 - 2 / math.sqrt(3)), rel=1e-12)  # nu = 1/4
    assert abs(lefm.rayleigh_function(w["c_R"], cs, cl)) < 1e-9
    # the 0/0 limits join the formula continuously
    assert lefm.universal_function(1e-3 * cs * 1.0001, cs, cl, 0.25) == pytest.approx(1.0, abs=1e-5)
    assert lefm.opening_function(1e-3 * cs * 1.0001, cs, cl, 0.25) == pytest.approx(0.75, abs=1e-5)
    V = np.linspace(0.05, 0.99, 30) * w["c_R"]
    A = lefm.universal_function(V, cs, cl, 0.25)
    assert np.all(np.diff(A) > 0) and A[-1] > 20  # grows without bound towards c_R
    assert np.isnan(lefm.universal_function(1.01 * w["c_R"], cs, cl, 0.25))
    # static opening: delta = 8 (1 - nu^2) K / E sqrt(r / (2 pi))
    K, E, nu = 1.3e6, 3.24e9, 0.25
    A_open = 8 * (1 - nu**2) * K / E / math.sqrt(2 * math.pi)
    assert lefm.stress_intensity_from_opening(A_open, 0.0, E, 1200.0, nu) == pytest.approx(K, rel=1e-12)
    assert lefm.energy_release_rate(K, 0.0, E, 1200.0, nu) == pytest.approx((1 - nu**2) * K**2 / E, rel=1e-12)


def test_dynamic_opening_and_energy_release_rate_agree_with_freund():
    """``(1 - nu^2)/E A_I(V) K^2`` equals the paper's form of the dynamic flux, eq. (5.11),
    ``(1 + nu)/E V^2/(c_s^2 D) alpha_l K^2`` (``(1 + nu)/E = 1/(2 mu)``), and the opening
    of the running-crack field, written out here, gives back ``K``."""
    E, rho, nu = 3.24e9, 1200.0, 0.25
    w = lefm.wave_speeds(E, rho, nu)
    for frac in (0.1, 0.4, 0.8):
        V = frac * w["c_R"]
        a_l = math.sqrt(1 - (V / w["c_l"]) ** 2)
        a_s2 = 1 - (V / w["c_s"]) ** 2
        D = 4 * a_l * math.sqrt(a_s2) - (1 + a_s2) ** 2
        K = 1e6
        G_direct = V**2 * a_l / (2 * w["mu"] * w["c_s"] ** 2 * D) * K**2
        assert lefm.energy_release_rate(K, V, E, rho, nu) == pytest.approx(G_direct, rel=1e-12)
        A_open = 2 * K / w["mu"] * math.sqrt(2 / math.pi) * (1 - a_s2) * a_l / D
        assert lefm.stress_intensity_from_opening(A_open, V, E, rho, nu) == pytest.approx(K, rel=1e-12)


def test_opening_fit_recovers_a_square_root_profile():
    h = 0.5e-3
    x = np.arange(0, 0.1, h) + h / 2
    A, x0 = 3e-3, 0.0612
    delta = A * np.sqrt(np.clip(x0 - x, 0, None))
    fit = fit_opening(x, delta, tip=0.0635, r_lo=0.005, r_hi=0.0125)
    assert fit["A"] == pytest.approx(A, rel=1e-10) and fit["x0"] == pytest.approx(x0, rel=1e-10)
    assert fit["n"] == 15  # x1 = 51.25 ... 58.25 mm
    # a profile that opens towards the tip is refused
    assert math.isnan(fit_opening(x, x, 0.0635, 0.005, 0.0125)["A"])


def test_opening_profile_of_a_mirrored_half_doubles_u2():
    h = 1e-3
    xs = np.arange(5) * h + h / 2
    pos = np.array([[x, y] for x in xs for y in (h / 2, 3 * h / 2)])
    u = np.zeros_like(pos)
    u[:, 1] = np.where(pos[:, 1] < h, 1e-5 * (1 + pos[:, 0] / h), 7.0)
    x1, delta = opening_profile(pos, u, h, symmetric=True)
    assert np.allclose(x1, xs) and np.allclose(delta, 2e-5 * (1 + xs / h))
    full = np.concatenate([pos, pos * [1, -1]])
    uf = np.concatenate([u, u * [1, -1]])
    x1f, deltaf = opening_profile(full, uf, h, symmetric=False)
    assert np.allclose(deltaf, delta)


def test_band_of_rows_gives_the_whole_grid_balance(scenes):
    """Evaluating only the rows near the crack line (``band_rows``) changes no box term."""
    from pdjax.dynamics.energy_flux import band_rows
    for scene in scenes:
        model, b = scene.model, scene.model.bonds
        u, v = elastic_field(np.asarray(scene.positions), amplitude=4e-4)
        coords = grid_coordinates(model, scene.positions)
        inner = BOXES[:-1]
        band = band_rows(model, coords, 0.0, max(inner) + 0.02)
        assert band[1] - band[0] < b.ny
        args = (model, b.to_state(jnp.asarray(u)), b.to_state(jnp.asarray(v)), jnp.asarray(200e-6), coords,
                jnp.asarray(0.055), inner)
        whole, part = box_balance(*args), box_balance(*args, band=band)
        for key in ("flux", "power", "elastic_rate", "softened_rate", "convective"):
            np.testing.assert_allclose(np.asarray(part[key]), np.asarray(whole[key]), rtol=1e-9,
                                       atol=1e-12 * float(np.abs(np.asarray(whole[key])).max()))
