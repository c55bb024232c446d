"""The hypothesis metrics (pdjax.analysis: images, metrics, summary, table) on inputs with known
answers, and on a study."""

import math

import numpy as np
import pytest

from pdjax.analysis.images import FieldImage, field_image
from pdjax.analysis.metrics import (band_fraction, initiation_time, nesting_fraction, opening_direction,
                                    rayleigh_speed, relative_l2_distance, separation_line, softening_thickness,
                                    tip_ahead, windowed_speed)
from pdjax.analysis.summary import summarize
from pdjax.analysis.table import format_table
from pdjax.io.hdf5 import Result

L0 = 0.025  # notch tip, m


def grid_nodes(h, width=0.1, height=0.3, upper=True, hole=None):
    """Cell-centred nodes of ``[0, width] x [-height/2, height/2]`` (upper half if asked)."""
    xs = (np.arange(round(width / h)) + 0.5) * h
    ys = -height / 2 + (np.arange(round(height / h)) + 0.5) * h
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    keep = (Y > 0) if upper else np.ones_like(X, bool)
    if hole is not None:
        keep &= ~hole(X, Y)
    return np.stack([X[keep], Y[keep]], axis=1), (len(xs), len(ys))


def image(positions, shape, h, soft, u=None, symmetric=True):
    u = np.zeros((len(positions), 2)) if u is None else u
    return field_image(positions, u, soft, h, (0.0, -0.15), shape, symmetric)


# ---------------------------------------------------------------- waves

def test_rayleigh_speed_of_a_poisson_solid():
    # nu = 1/4 (lambda = mu): c_R^2 / c_s^2 = 2 - 2/sqrt(3), the classical closed form.
    w = rayleigh_speed(3.24e9, 1200.0, 0.25)
    mu = 3.24e9 / 2.5
    assert w["c_s"] == pytest.approx(math.sqrt(mu / 1200.0), rel=1e-12)
    assert w["c_l"] == pytest.approx(math.sqrt(3.0) * w["c_s"], rel=1e-12)
    assert w["c_R"] / w["c_s"] == pytest.approx(math.sqrt(2 - 2 / math.sqrt(3)), rel=1e-9)
    assert 950 < w["c_R"] < 960


def test_rayleigh_speed_scales_as_sqrt_E():
    a, b = rayleigh_speed(3.24e9, 1200.0), rayleigh_speed(4 * 3.24e9, 1200.0)
    assert b["c_R"] == pytest.approx(2 * a["c_R"], rel=1e-9)


def test_lattice_constants_follow_each_input_of_their_cache_key():
    """``lattice.effective_young`` and ``lattice_toughness`` are cached on the exact inputs;
    each input that changes the answer changes it by its closed form, so a cache key that
    missed one would hand back another input's value (a ratio of 1).

    ``E = f_E c beta`` (``g''(0) = 2 c beta``; ``virtual_tests.lattice_factors``): doubling
    ``c`` or ``beta`` doubles ``E`` and leaves ``nu``.  ``Gc = c sum w`` without failure, free
    of ``beta``; with bonds breaking at ``|S| = k S_c``, ``S_c = r_c / sqrt(r)``,
    ``r_c = 1/sqrt(2 beta)``, each crossing bond loses ``g(k r_c) = c (1 - exp(-k^2/2))``, so
    ``Gc(k) = (1 - exp(-k^2/2)) Gc``.  All to round-off of float64 sums (1e-12).
    """
    from pdjax.analysis.lattice import effective_young, lattice_toughness

    base = {"c": 411.9644361969724, "beta": 6447422.067487023, "horizon": 10e-3, "m": 4.0,
            "influence": "normalized", "E": 3.24e9, "failure": False}
    E0, nu0, source = effective_young(base)
    assert source == "lattice virtual test"
    for key in ("c", "beta"):
        E, nu, _ = effective_young({**base, key: 2 * base[key]})
        assert E == pytest.approx(2 * E0, rel=1e-12) and nu == pytest.approx(nu0, rel=1e-12)
    G0 = lattice_toughness(base)
    assert lattice_toughness({**base, "c": 2 * base["c"]}) == pytest.approx(2 * G0, rel=1e-12)
    assert lattice_toughness({**base, "beta": 2 * base["beta"]}) == pytest.approx(G0, rel=1e-12)
    for k in (2.0, 3.0):
        assert lattice_toughness({**base, "failure": True, "k": k}) == pytest.approx(-math.expm1(-k * k / 2) * G0,
                                                                                     rel=1e-12)


@pytest.mark.parametrize("name", ["c", "beta", "horizon", "m", "k"])
def test_lattice_cache_is_keyed_on_the_exact_numbers(name):
    """Each number of the lattice's virtual test a few floats up (``np.nextafter``, at most 4
    times: the first that changes the answer) is another key: the two answers computed
    without the cache differ (so a rounded key would mix them up), and each cached call
    returns its own, bit for bit (same inputs, same float64 arithmetic)."""
    from pdjax.analysis import lattice

    base = {"c": 411.9644361969724, "beta": 6447422.067487023, "horizon": 10e-3, "m": 4.0,
            "influence": "normalized", "E": 3.24e9, "failure": True, "k": 1.0}

    def uncached(a):
        return lattice._measured.__wrapped__(lattice._exact_key(a["c"], a["beta"], a["horizon"], a["m"],
                                                                a["influence"], a["k"]))

    nudged = dict(base)
    fresh = [uncached(base), uncached(base)]
    for _ in range(4):
        nudged[name] = float(np.nextafter(nudged[name], np.inf))
        fresh[1] = uncached(nudged)
        if fresh[1] != fresh[0]:
            break
    assert fresh[0] != fresh[1]
    for _ in range(2):  # the first pass fills the cache, the second reads it
        for a, (E, nu, Gc) in zip((base, nudged), fresh):
            assert lattice.lattice_toughness(a) == Gc
            assert lattice.effective_young({**a, "failure": False})[:2] == uncached({**a, "k": None})[:2]


# ---------------------------------------------------------------- tip history

def running_tip(t, t0, V, l0=L0):
    return l0 + V * np.clip(t - t0, 0, None)


def test_windowed_speed_of_a_steady_crack_is_exact():
    t = np.arange(57) * 10e-6
    tc, V = windowed_speed(t, L0 + 400.0 * t, 40e-6)
    assert np.allclose(V, 400.0, rtol=1e-9)
    # windows must lie inside the run: the first and last two saves have none
    assert tc[0] == pytest.approx(20e-6) and tc[-1] == pytest.approx(t[-3])


def test_windowed_speed_after_initiation_and_its_maximum():
    t = np.arange(57) * 10e-6
    tc, V = windowed_speed(t, running_tip(t, 300e-6, 500.0), 40e-6)
    assert V.max() == pytest.approx(500.0, rel=1e-9)
    assert np.allclose(V[tc <= 280e-6], 0.0)


def test_windowed_speed_of_a_tip_on_nodes_is_within_the_quantisation_bound():
    # The saved tip is a node coordinate: floor to the grid (h = 0.625 mm).  The least-
    # squares slope over 5 saves 10 us apart errs by at most h sum|dt| / sum dt^2.
    h, V0 = 0.625e-3, 400.0
    t = np.arange(57) * 10e-6
    exact = running_tip(t, 0.0, V0)
    tip = L0 + np.floor((exact - L0) / h) * h
    _, V = windowed_speed(t, tip, 40e-6)
    dts = np.arange(-2, 3) * 10e-6
    bound = h * np.abs(dts).sum() / (dts**2).sum()
    assert np.all(np.abs(V - V0) <= bound)


def test_initiation_time_interpolates_the_crossing():
    t = np.arange(57) * 10e-6
    tip = running_tip(t, 300e-6, 500.0)
    h = 0.625e-3
    assert initiation_time(t, tip, L0, 2 * h) == pytest.approx(300e-6 + 2 * h / 500.0, rel=1e-9)
    assert initiation_time(t, np.full_like(t, L0), L0, 2 * h) is None


def test_tip_ahead_fraction_and_violation():
    t = np.arange(50) * 10e-6
    fine = running_tip(t, 300e-6, 300.0)
    coarse = running_tip(t, 290e-6, 300.0)  # ahead by 3 mm once running
    h2 = 2e-3
    r = tip_ahead(t, fine, t, coarse, h2, L0)
    moving = int(np.sum(np.maximum(fine, coarse) > L0))
    assert r["fraction"] == 1.0 and r["n_saves"] == moving and r["largest_violation"] == 0.0
    bad = fine.copy()
    bad[40] = coarse[40] + 0.5 * h2 + 1e-3  # one save with the fine tip 1 mm past the coarse cell
    r = tip_ahead(t, bad, t, coarse, h2, L0)
    assert r["fraction"] == pytest.approx(1 - 1 / moving)
    assert r["largest_violation"] == pytest.approx(1e-3)
    # saves matched by time: a coarse series at twice the spacing
    r = tip_ahead(t, fine, t[::2], coarse[::2], h2, L0)
    assert r["n_saves"] == int(np.sum(np.maximum(fine[::2], coarse[::2]) > L0))


# ---------------------------------------------------------------- softening zone

def test_field_image_mirrors_the_upper_half():
    h = 0.01
    pos, shape = grid_nodes(h)
    u = np.stack([pos[:, 0], pos[:, 1] ** 2 + 1.0], axis=1)
    img = image(pos, shape, h, pos[:, 1] < 0.03, u)
    assert np.all(img.soft >= 0)  # every cell holds a node
    X, Y = np.meshgrid(img.xs, img.ys, indexing="ij")
    assert np.allclose(img.u[..., 0], X)
    assert np.allclose(img.u[..., 1], np.sign(Y) * (Y**2 + 1.0))
    assert np.array_equal(img.soft == 1, np.abs(Y) < 0.03)


@pytest.mark.parametrize("rows", [2, 3, 6])
def test_thickness_of_a_band_of_known_width(rows):
    # SZ: |x2| < rows h behind the tip (full body 2 rows h), plus a detached blob.
    h, eps, tip = 0.625e-3, 2.5e-3, 0.06
    hole = lambda X, Y: (X < L0) & (np.abs(Y) < eps)
    pos, shape = grid_nodes(h, hole=hole)
    x, y = pos[:, 0], pos[:, 1]
    soft = (x <= tip) & (x > L0) & (y < rows * h)
    blob = (np.abs(x - 72.5 * h) < 0.5 * h) & (np.abs(y - 32.5 * h) < 1.6 * h)  # 3 nodes of one column
    img = image(pos, shape, h, soft | blob)
    r = softening_thickness(img, L0 + eps, tip - eps)
    assert r["thickness"] == pytest.approx(2 * rows * h, rel=1e-12)
    ncol = int(np.sum((img.xs >= L0 + eps) & (img.xs <= tip - eps)))
    assert r["n_columns"] == ncol
    assert r["column_measure"] == pytest.approx(2 * rows * h + 2 * 3 * h / ncol, rel=1e-12)
    inside = 2 * rows * np.sum((img.xs > L0) & (img.xs <= tip)) if rows * h < eps else None
    if inside is not None:
        assert band_fraction(img, eps) == pytest.approx(inside / (inside + 6), rel=1e-12)


def test_thickness_is_zero_where_the_line_is_not_softened():
    h = 1e-3
    pos, shape = grid_nodes(h)
    img = image(pos, shape, h, (pos[:, 1] > 2e-3) & (pos[:, 1] < 5e-3))
    assert softening_thickness(img, 0.03, 0.06)["thickness"] == 0.0
    assert softening_thickness(img, 0.2, 0.3)["thickness"] is None


def test_nesting_fraction_of_masks_with_a_known_overlap():
    # coarse h2 = 2 h1 (each coarse cell holds 2x2 fine nodes, as in the study).
    h1, h2 = 1e-3, 2e-3
    fpos, fshape = grid_nodes(h1)
    cpos, cshape = grid_nodes(h2)
    coarse = image(cpos, cshape, h2, (cpos[:, 0] < 0.05) & (cpos[:, 1] < 4e-3))
    # fine SZ: x1 < 0.07, x2 < 4 mm; the part with x1 < 0.05 lies in the coarse SZ: 5/7.
    fine = image(fpos, fshape, h1, (fpos[:, 0] < 0.07) & (fpos[:, 1] < 4e-3))
    r = nesting_fraction(fine, coarse)
    assert r["n"] == 2 * 70 * 4 and r["fraction"] == pytest.approx(5 / 7, rel=1e-12)
    assert r["fraction_material"] == r["fraction"]  # every coarse cell holds a node
    assert nesting_fraction(coarse, coarse)["fraction"] == 1.0
    # a fine SZ one fine row thicker than the coarse cells pokes out: the 5th fine row
    fine = image(fpos, fshape, h1, (fpos[:, 0] < 0.05) & (fpos[:, 1] < 5e-3))
    assert nesting_fraction(fine, coarse)["fraction"] == pytest.approx(4 / 5, rel=1e-12)
    empty = image(fpos, fshape, h1, np.zeros(len(fpos), bool))
    assert nesting_fraction(empty, coarse)["fraction"] is None


def test_nesting_fraction_counts_fine_nodes_inside_the_coarse_notch_apart():
    # notches of half-width 2 h1 (fine) and 2 h2 = 4 h1 (coarse), as eps1 < eps2 at fixed m
    h1, h2, l0 = 1e-3, 2e-3, 0.02
    fpos, fshape = grid_nodes(h1, hole=lambda X, Y: (X < l0) & (np.abs(Y) < 2 * h1))
    cpos, cshape = grid_nodes(h2, hole=lambda X, Y: (X < l0) & (np.abs(Y) < 2 * h2))
    coarse = image(cpos, cshape, h2, (cpos[:, 0] > l0) & (cpos[:, 0] < 0.03) & (cpos[:, 1] < 4e-3))
    # fine SZ: around the notch corner, 10 columns x 4 rows ahead of it and 4 x 2 above it
    fsz = ((fpos[:, 0] > l0) & (fpos[:, 0] < 0.03) & (fpos[:, 1] < 4e-3)) | \
          ((fpos[:, 0] > l0 - 4e-3) & (fpos[:, 0] < l0) & (fpos[:, 1] < 4e-3))
    r = nesting_fraction(image(fpos, fshape, h1, fsz), coarse)
    assert r["n"] == 2 * (10 * 4 + 4 * 2) and r["n_material"] == 2 * 10 * 4
    assert r["fraction"] == pytest.approx(40 / 48, rel=1e-12) and r["fraction_material"] == 1.0


def test_opening_direction_counts_nodes_moving_away_from_the_line():
    h, tip = 1e-3, 0.06
    pos, shape = grid_nodes(h)
    x, y = pos[:, 0], pos[:, 1]
    u2 = np.full(len(pos), 1e-5)
    first = np.abs(y - 0.5 * h) < 1e-9
    behind = first & (x > L0) & (x <= tip)
    towards = behind & (np.floor(x / h) % 5 == 0)  # every 5th column moves towards the line
    u2[towards] = -1e-6
    img = image(pos, shape, h, np.zeros(len(pos), bool), np.stack([np.zeros(len(pos)), u2], axis=1))
    r = opening_direction(img, L0, tip)
    assert r["n"] == 2 * behind.sum()
    assert r["fraction"] == pytest.approx(1 - towards.sum() / behind.sum(), rel=1e-12)
    expected_jump = 2 * np.mean(u2[behind])
    assert r["opening_mean"] == pytest.approx(expected_jump, rel=1e-12)


def test_separation_line_finds_the_row_where_the_body_opens():
    h, eps = 1e-3, 4e-3
    pos, shape = grid_nodes(h)
    y = pos[:, 1]
    # rigid halves separated at |x2| = 3 h: u2 = 1e-4 above 3 h, a small linear field below
    u2 = np.where(y > 3 * h, 1e-4, 1e-6 * y / h)
    img = image(pos, shape, h, np.zeros(len(pos), bool), np.stack([0 * y, u2], axis=1))
    r = separation_line(img, L0, 0.06)
    assert r["x2_abs_mean"] / eps == pytest.approx(0.75, rel=1e-12)
    assert r["opening_mean"] == pytest.approx(1e-4 - 2.5e-6, rel=1e-9)


# ---------------------------------------------------------------- convergence

def test_restriction_and_l2_distance_of_fields_with_known_difference():
    h1, h2 = 1e-3, 2e-3
    fpos, fshape = grid_nodes(h1)
    cpos, cshape = grid_nodes(h2)
    smooth = lambda p: np.stack([np.sin(40 * p[:, 0]), np.cos(20 * p[:, 1]) * np.sign(p[:, 1])], axis=1)
    # fine = the coarse cell value of the field, plus a zero-mean pattern inside each cell
    ci = np.floor(fpos / h2)
    centre = (ci + 0.5) * h2
    centre[:, 1] = -0.15 + (np.floor((fpos[:, 1] + 0.15) / h2) + 0.5) * h2
    checker = ((np.floor(fpos[:, 0] / h1) + np.floor((fpos[:, 1] + 0.15) / h1)) % 2) * 2 - 1
    uf = smooth(centre) + 1e-3 * checker[:, None]
    fine = image(fpos, fshape, h1, np.zeros(len(fpos), bool), uf)
    uc = smooth(cpos)
    coarse = image(cpos, cshape, h2, np.zeros(len(cpos), bool), uc)
    d = relative_l2_distance(fine, coarse)
    assert d["relative"] == pytest.approx(0.0, abs=1e-12)
    # adding a constant 0.1 to the coarse u1: ||delta|| = 0.1 sqrt(area)
    shifted = image(cpos, cshape, h2, np.zeros(len(cpos), bool), uc + np.array([0.1, 0.0]))
    d = relative_l2_distance(fine, shifted)
    norm = np.sqrt(np.sum(shifted.u**2) * h2**2)
    assert d["absolute"] == pytest.approx(0.1 * np.sqrt(0.1 * 0.3), rel=1e-9)
    assert d["relative"] == pytest.approx(d["absolute"] / norm, rel=1e-12)
    assert d["n_cells"] == cshape[0] * cshape[1]


def test_l2_distance_skips_cells_without_all_fine_nodes():
    # fine nodes removed for x1, x2 < 9 mm (9 fine columns and rows): the coarse cells of
    # [0, 10) x [0, 10) mm (5 x 5, one column and row of them only half filled) are skipped,
    # in both halves of the mirrored body.
    h1, h2 = 1e-3, 2e-3
    fpos, fshape = grid_nodes(h1, hole=lambda X, Y: (X < 0.0091) & (Y < 0.0091))
    cpos, cshape = grid_nodes(h2)
    fine = image(fpos, fshape, h1, np.zeros(len(fpos), bool), np.ones((len(fpos), 2)))
    coarse = image(cpos, cshape, h2, np.zeros(len(cpos), bool), np.ones((len(cpos), 2)))
    d = relative_l2_distance(fine, coarse)
    assert d["relative"] == 0.0
    assert d["n_cells"] == cshape[0] * cshape[1] - 2 * 5 * 5


def test_l2_distance_refuses_grids_that_are_not_nested():
    pos, shape = grid_nodes(1e-3)
    a = image(pos, shape, 1e-3, np.zeros(len(pos), bool))
    b = FieldImage(2.5e-3, 0.0, -0.15, np.zeros((40, 120), np.int8), np.zeros((40, 120, 2)))
    assert relative_l2_distance(a, b)["relative"] is None


# ---------------------------------------------------------------- summary from files

def synthetic_run(horizon, t_snap, tip_t0, V, status="complete", t_last=560e-6):
    """A mirrored-half Result with a band SZ of thickness 2 * 0.75 eps behind a steady tip."""
    m = 4
    h = horizon / m
    hole = lambda X, Y: (X < L0) & (np.abs(Y) < horizon)
    pos, shape = grid_nodes(h, hole=hole)
    t = np.arange(0, t_last + 1e-9, 10e-6)
    tip = np.floor(running_tip(t, tip_t0, V) / h) * h + 0.5 * h
    tip[t < tip_t0] = L0
    snaps = {"t": [], "u": [], "softening": []}
    for ts in t_snap:
        k = int(np.argmin(np.abs(t - ts)))
        soft = (pos[:, 0] > L0) & (pos[:, 0] <= tip[k]) & (pos[:, 1] < 0.75 * horizon)
        u = np.stack([np.zeros(len(pos)), np.where(soft, 1e-5, 1e-6)], axis=1)
        snaps["t"].append(t[k]), snaps["u"].append(u), snaps["softening"].append(soft)
    attrs = {"horizon": horizon, "h": h, "m": float(m), "notch_length": L0, "symmetric": True,
             "origin": np.array([0.0, -0.15]), "grid_shape": np.array(shape), "E": 3.24e9, "rho": 1200.0,
             "c": 411.9644361969724, "beta": 6447422.067487023, "influence": "normalized",
             "preset": "calibrated", "status": status, "width": 0.1, "height": 0.3}
    series = {"t": t, "crack_tip": tip}
    return Result(attrs, pos, np.full(len(pos), h * h), series, {k: np.asarray(v) for k, v in snaps.items()})


def test_summarize_synthetic_study_with_a_missing_snapshot_and_an_incomplete_run():
    coarse = synthetic_run(10e-3, (440e-6, 460e-6, 500e-6, 520e-6), 300e-6, 300.0)
    fine = synthetic_run(5e-3, (440e-6, 500e-6), 310e-6, 300.0, status="running", t_last=500e-6)
    s = summarize([fine, coarse])
    assert [r["horizon"] for r in s["runs"]] == [10e-3, 5e-3]
    rc, rf = s["runs"]
    assert rc["complete"] and not rf["complete"] and rf["t_last"] == pytest.approx(500e-6)
    # fine run: no snapshot at 460 or 520 us -> nearest (440 / 500 us), reported
    assert rf["at"]["460us"]["t_used"] == pytest.approx(460e-6 - 20e-6)
    assert rf["at"]["520us"]["t_used"] == pytest.approx(500e-6)
    dts = np.arange(-2, 3) * 10e-6
    for r in s["runs"]:
        # a steady 300 m/s on a tip quantised to h: within the bound of the window fit
        assert abs(r["V_max"] - 300.0) <= r["h"] * np.abs(dts).sum() / (dts**2).sum()
        assert 0 < r["V_max_over_c_R"] < 1
        # the lattice E of the calibrated constants is the target to the calibration's rtol
        # (1e-10; measured 1.6e-15), and a bond-based lattice has nu = 1/4.  c_R then has the
        # closed form of a Poisson solid, c_s sqrt(2 - 2/sqrt(3)) with c_s^2 = E / (2 (1 + nu) rho)
        # = 955.470 m/s (not the root solve the code uses), to half E's error: rel 1e-10.
        assert r["E_source"] == "lattice virtual test"
        assert r["E_eff"] == pytest.approx(3.24e9, rel=1e-10)
        assert r["nu_eff"] == pytest.approx(0.25, rel=1e-10)
        c_R = math.sqrt(3.24e9 / (2 * 1.25 * 1200.0)) * math.sqrt(2 - 2 / math.sqrt(3))
        assert r["c_R"] == pytest.approx(c_R, rel=1e-10)
        for a in r["at"].values():
            assert a["thickness_over_eps"] == pytest.approx(1.5, rel=1e-9)
            assert a["band_fraction"] == 1.0 and a["opening_fraction"] == 1.0
    pair = s["pairs"][0]
    assert pair["nesting"]["460us"]["fraction"] == 1.0
    # the fine run has no 460 us snapshot: both compared at a common time (440 us)
    assert pair["nesting"]["460us"]["t_used_fine"] == pair["nesting"]["460us"]["t_used_coarse"] == pytest.approx(440e-6)
    assert rc["at"]["460us"]["t_used"] == pytest.approx(460e-6)
    assert pair["tip_ahead"]["fraction"] == 1.0
    table = format_table(s)
    assert "(used 440)" in table and "running" in table


@pytest.mark.slow
def test_study_of_two_coarse_horizons(tmp_path):
    """eps = 20 and 10 mm (m = 4, mirrored half) to 560 us: the hypotheses on a real run."""
    from pdjax.analysis.study import run_study

    s = run_study((20e-3, 10e-3), out_dir=str(tmp_path), progress=False, log=lambda *a: None)
    assert (tmp_path / "summary.json").exists()
    coarse, fine = s["runs"]
    for r in s["runs"]:
        assert r["complete"]
        assert r["initiation_time"] is not None and r["at"]["520us"]["tip"] > L0 + r["horizon"]
        assert 0 < r["V_max"] < r["c_R"]
        for a in r["at"].values():
            for key in ("band_fraction", "opening_fraction"):
                assert 0.0 <= a[key] <= 1.0
            assert a["opening_fraction"] > 0.5
            assert 1.0 < a["thickness_over_eps"] < 4.0
    pair = s["pairs"][0]
    for n in pair["nesting"].values():
        assert n["fraction"] > 0.9
    assert pair["tip_ahead"]["fraction"] > 0.9
    assert pair["tip_ahead"]["largest_violation"] <= coarse["h"]
    # the larger horizon's tip is ahead, up to its own cell (at 520 us both reach the far edge,
    # where the coarse grid's last node is half a coarse cell from it)
    assert all(coarse["at"][k]["tip"] + coarse["h"] / 2 >= fine["at"][k]["tip"] for k in ("460us", "520us"))
    d = s["convergence"]["pairs"][0]["distance"]
    assert all(0 < v["relative"] < 1 for v in d.values())
    # the run's energy accounting holds up: the softened-bond energy per unit crack extension
    # is of the order of the lattice's Gc even on these coarse grids
    # (eps = 20 mm has no propagation window: it ends 4 eps = 80 mm from the far edge)
    fine_k = s["kinetic_relation"][1]
    assert fine_k["horizon"] == 10e-3 and 0.5 < fine_k["softened_energy_per_extension_over_Gc"] < 2.0
    from pdjax.analysis.plotting import plot_study
    paths = plot_study(str(tmp_path))
    assert len(paths) >= 5 and all(p.endswith(".png") for p in paths)
    # the reduced study reads back with the same table at the snapshot times it keeps
    from pdjax.analysis.study import reduce_study
    small = reduce_study(str(tmp_path), str(tmp_path / "reduced"))
    r = summarize(small)
    for a, b in zip(s["runs"], r["runs"]):
        assert b["at"]["520us"]["tip"] == a["at"]["520us"]["tip"]
        assert b["at"]["520us"]["thickness_over_eps"] == pytest.approx(a["at"]["520us"]["thickness_over_eps"], abs=1e-9)
        assert b["V_max"] == a["V_max"]
