"""The shipped reduced study (benchmarks/data/study: the default study at eps = 2.5, 1.25 and
0.625 mm, every series and the 460 / 520 us snapshots) read back into the README's tables,
and ``reduce_study`` itself.  No simulation: the files' series and snapshots only."""

import glob
import os
import shutil

import h5py
import numpy as np
import pytest

from pdjax.analysis.summary import summarize
from pdjax.analysis.energy_release import kinetic_relation
from pdjax.analysis.study import reduce_study

STUDY = os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks", "data", "study")
HORIZONS_MM = ("2.5", "1.25", "0.625")


def study_file(eps_mm: str) -> str:
    return os.path.join(STUDY, f"sen_eps{eps_mm}mm.h5")


def printed(x: float, digits: int) -> str:
    return f"{x:.{digits}f}"


@pytest.fixture(scope="module")
def kinetic():
    return [kinetic_relation(study_file(e)) for e in HORIZONS_MM]


def test_shipped_study_gives_the_readme_kinetic_relation(kinetic):
    """benchmarks/README.md, "The study at its defaults" (the kinetic relation table, made from
    the full files with the release rates measured after the ``energy_flux.box_mask`` fix;
    README "The study" and docs/sen.md print it rounded): G_box/Gc (3 eps box) 1.075 / 1.027
    / 1.070 (+- 0.157 / 0.214 / 0.149), the 2 / 4 eps boxes 0.870 / 1.022, 0.891 / 0.939,
    0.889 / 0.999, box spread 0.34 / 0.26 / 0.29, G_cod/Gc (2-5 eps) 1.292 / 1.248 / 1.224
    (+- 0.260 / 0.194 / 0.153), dD/dl / Gc 1.018 / 1.007 / 1.002, V/c_R 0.327 / 0.311 /
    0.305, over the propagation windows 320-520 / 310-540 / 310-560 us, Gc of the lattice
    500.0 J/m^2.  The reduced files keep every series, so each number is reproduced to the
    digits printed (the rounding of the value computed here equals the printed one)."""
    expected = {  # eps: window (us), saves, G_box mean, std, 2 / 4 eps boxes, V/c_R, dD/dl,
        # box spread, G_cod mean, std
        "2.5": ((320, 520), 21, "1.075", "0.157", "0.870", "1.022", "0.327", "1.018", "0.34", "1.292", "0.260"),
        "1.25": ((310, 540), 24, "1.027", "0.214", "0.891", "0.939", "0.311", "1.007", "0.26", "1.248", "0.194"),
        "0.625": ((310, 560), 24, "1.070", "0.149", "0.889", "0.999", "0.305", "1.002", "0.29", "1.224", "0.153"),
    }
    for eps, r in zip(HORIZONS_MM, kinetic):
        window, n, g, g_std, g2, g4, v, dd, spread, cod, cod_std = expected[eps]
        assert r["horizon"] == pytest.approx(float(eps) * 1e-3, rel=1e-12)
        assert r["m"] == 4 and r["preset"] == "calibrated"
        assert [round(x) for x in r["window_us"]] == list(window)
        assert r["G_box_over_Gc"]["n"] == n
        got = (r["G_box_over_Gc"]["mean"], r["G_box_over_Gc"]["std"], r["G_box2_over_Gc"]["mean"],
               r["G_box4_over_Gc"]["mean"], r["V_over_c_R"]["mean"], r["softened_energy_per_extension_over_Gc"])
        assert [printed(x, 3) for x in got] == [g, g_std, g2, g4, v, dd], eps
        assert printed(r["box_spread"]["mean"], 2) == spread, eps
        assert [printed(r["G_cod_over_Gc"][k], 3) for k in ("mean", "std")] == [cod, cod_std], eps
        # the lattice's Gc is the target 500 J/m^2: the calibrated constants, stored in float32
        # (rounding 3e-8), at k = 10 (exp(-50) below full separation)
        assert r["Gc_lattice"] == pytest.approx(500.0, rel=1e-7)
    # the excess of dD/dl over Gc shrinks by 2.5 to 3.5 per halving of eps (docs/sen.md)
    excess = [r["softened_energy_per_extension_over_Gc"] - 1 for r in kinetic]
    ratios = [excess[0] / excess[1], excess[1] / excess[2]]
    assert all(2.3 < q < 3.6 for q in ratios), ratios


def test_shipped_study_gives_the_readme_hypotheses():
    """README's table: tip at 460 / 520 us 69.7 / 92.2, 66.7 / 89.2, 64.9 / 87.4 mm,
    V_max/c_R 0.43 / 0.41 / 0.41 (V_max 406 / 394 / 391 m/s), SZ thickness / eps 1.51 / 1.50 / 1.50 (at 460 us), crack
    start 285 us at every horizon.  A tip is a node coordinate, (i + 1/2) h with h = eps / 4,
    so it is checked exactly (to the float32 of the file): 111.5, 147.5 h at 2.5 mm; 213.5,
    285.5 h at 1.25 mm; 415.5, 559.5 h at 0.625 mm."""
    s = summarize([study_file(e) for e in HORIZONS_MM])
    cells = {"2.5": (111.5, 147.5), "1.25": (213.5, 285.5), "0.625": (415.5, 559.5)}
    readme = {"2.5": ("69.7", "92.2", "0.43", "1.51"), "1.25": ("66.7", "89.2", "0.41", "1.50"),
              "0.625": ("64.9", "87.4", "0.41", "1.50")}
    speeds = {"2.5": ("406", 450), "1.25": ("394", 460), "0.625": ("391", 450)}
    assert [r["horizon"] for r in s["runs"]] == pytest.approx([2.5e-3, 1.25e-3, 0.625e-3], rel=1e-12)
    for eps, r in zip(HORIZONS_MM, s["runs"]):
        h = float(eps) * 1e-3 / 4
        assert r["complete"]
        tips = (r["at"]["460us"]["tip"], r["at"]["520us"]["tip"])
        np.testing.assert_allclose(tips, np.array(cells[eps]) * h, rtol=0, atol=1e-8)  # float32 of 0.09 m: 7e-9
        got = (printed(tips[0] * 1e3, 1), printed(tips[1] * 1e3, 1), printed(r["V_max_over_c_R"], 2),
               printed(r["at"]["460us"]["thickness_over_eps"], 2))
        assert got == readme[eps]
        assert r["initiation_time"] == pytest.approx(285e-6, abs=5e-7)  # printed to the microsecond
        # table.format_table's V_max (m/s) [t, us]: 406 [450], 394 [460], 391 [450]
        assert (printed(r["V_max"], 0), round(r["t_V_max"] * 1e6)) == speeds[eps]
    for pair in s["pairs"]:  # nested softening zones, the larger horizon's tip ahead at every save
        assert pair["tip_ahead"]["fraction"] == 1.0
        assert all(n["fraction"] == 1.0 for n in pair["nesting"].values())


def test_reduce_study_keeps_every_series_and_the_nearest_snapshot_to_10_nm(tmp_path):
    """``reduce_study`` on a copy of the 2.5 mm file whose displacements are moved off the
    10 nm grid by up to 40 nm: every attribute (but ``reduced_from_snapshots``, the source's
    snapshot count) and series is copied exactly, the snapshot nearest 470 us (460 us) alone
    is kept, ``softening`` exactly, ``u`` to the scale-offset quantum of 1e-8 m, and ``v``
    (asked for, absent from the source) is not written.  HDF5's D-scaling rounds to that
    quantum, but about the rounded minimum, so the largest error is a whole quantum, not
    half (measured 9.96e-9 m on 2e5 random float64 values); the error of a typical value is
    that of rounding, uniform on +-5e-9 m: its median 2.5e-9 m (76,800 values: 2% holds it
    with a margin of 5 standard errors)."""
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    path = src / "sen_eps2.5mm.h5"
    shutil.copy(study_file("2.5"), path)
    with h5py.File(path, "r+") as f:
        u = f["snapshots/u"][...]
        noise = np.random.default_rng(5).uniform(-4e-8, 4e-8, u.shape)
        del f["snapshots/u"]
        f["snapshots/u"] = (u + noise).astype(u.dtype)
    (out,) = reduce_study(str(src), str(dst), times=(470e-6,), fields=("u", "softening", "v"))
    assert os.path.basename(out) == "sen_eps2.5mm.h5" and os.path.dirname(out) == str(dst)
    with h5py.File(path, "r") as a, h5py.File(out, "r") as b:
        assert b.attrs["reduced_from_snapshots"] == 2
        assert set(b.attrs) == set(a.attrs)  # the source is itself reduced: it has the key too
        for k, v in a.attrs.items():
            if k != "reduced_from_snapshots":
                np.testing.assert_array_equal(b.attrs[k], v, err_msg=k)
        assert set(b["series"]) == set(a["series"]) and set(b["mesh"]) == set(a["mesh"])
        for group in ("series", "mesh"):
            for k in a[group]:
                np.testing.assert_array_equal(b[group][k][...], a[group][k][...], err_msg=k)
        np.testing.assert_array_equal(b["snapshots/t"][...], [a["snapshots/t"][0]])
        assert set(b["snapshots"]) == {"t", "u", "softening"}
        np.testing.assert_array_equal(b["snapshots/softening"][...], a["snapshots/softening"][:1])
        err = np.abs(b["snapshots/u"][0].astype(float) - a["snapshots/u"][0].astype(float))
        assert err.max() < 1e-8  # kept to 10 nm, as documented
        assert np.median(err) == pytest.approx(2.5e-9, rel=0.02)  # rounding: uniform on +-5e-9


def test_strain_conditions_of_the_shipped_study_and_of_an_opening_jump(tmp_path):
    """``strains.strain_conditions`` (hypotheses 1 to 3 from the bond strains).

    On the shipped 2.5 mm file at 460 us: the full file's row (benchmarks/results/study_auto/
    table.md; the regenerated full run gives the same row).  The reduced u is kept to 10 nm,
    which moves a bond strain by at most 2e-8 / (h = 0.625 mm) = 3e-5: the fractions of
    softened bonds are the full file's to their 4 printed digits; the mean strains are known
    to the bound in the comment below.

    On a copy whose 460 us snapshot is a pure opening jump (u = (0, delta/2) on the
    mirrored upper half: an opening delta across x2 = 0 and no strain anywhere else), a zone
    SZ of rows 0 and 1 over 25 < x1 < 60 mm and F = its row 0, the closed forms:

    * delta = 1 mm: every crossing bond has S = delta |d2| / (|d|^2 h) >= 0.1 >> S_c, every
      same-side bond S = 0, so all four hypothesis-1 fractions are exactly 1;
    * hypothesis 2: |F & SZ| / |SZ| = |F| / |SZ| = 1/2 (two rows of equal length);
    * hypothesis 3: every first-row node between l0 + eps and the tip - eps sees the same
      crossing bonds, so min = mean, and the continuum's mean strain at height a = h/2 over
      the jump is s = delta / (pi eps^3) int_a^eps 24 (1 - r/eps) sqrt(r^2 - a^2) dr =
      3.5735 delta / (pi eps) at m = 4 (a = eps/8).  The lattice's sum (partial areas) is
      0.45% above it: 1% is the quadrature error of an m = 4 lattice, well inside the lattice
      errors of E (2.4%) and Gc (4.7%) of the virtual tests; u2 > 0 on the line: away 1;
    * delta = 20 nm (two quanta of the shipped u): S <= 3.2e-5 < S_c, no crossing bond
      softens (fraction 0), and s is linear in delta (float32 strains: rel 1e-5).
    """
    import math

    from pdjax.analysis.strains import strain_conditions

    c = strain_conditions(study_file("2.5"), 460e-6)
    row = {"crossing_softened": 0.9714, "same_side_elastic": 0.9954, "crossing_softened_behind": 0.9992,
           "same_side_elastic_behind": 0.9979, "failed_in_sz": 0.8805, "away_fraction": 1.0}
    assert c["t_used"] == pytest.approx(460e-6, abs=3e-11)  # the float32 of 460 us: +1.0e-11
    assert {k: float(f"{c[k]:.4g}") for k in row} == row
    # the mean strain s = sum_j w_j S_j moves by at most 2e-8 sum_j w_j / r_j = 2e-8 x 4 / eps
    # (the continuum's (1/(eps^3 pi)) int J dA = 4 / eps) = 3.2e-5 when u moves by 1e-8: the
    # printed digits of the full file (half a unit of the last) widened by that
    ds = 2e-8 * 4 / 2.5e-3
    for key, value, unit in (("mean_strain_min", 0.03099, 1e-5), ("mean_strain_mean", 0.1029, 1e-4),
                             ("alpha_min", 7.749e-05, 1e-8), ("alpha_mean", 0.0002572, 1e-7)):
        scale = 2.5e-3 if key.startswith("alpha") else 1.0
        assert c[key] == pytest.approx(value, abs=unit / 2 + scale * ds), key

    path = tmp_path / "sen_eps2.5mm.h5"
    shutil.copy(study_file("2.5"), path)
    eps = 2.5e-3
    h = eps / 4
    a = 1 / 8  # the first row's height over eps
    F = lambda r: 24 * (0.5 * (r * math.sqrt(r * r - a * a) - a * a * math.log(r + math.sqrt(r * r - a * a)))
                        - (r * r - a * a) ** 1.5 / 3)
    got = {}
    for delta in (1e-3, 2e-8):
        with h5py.File(path, "r+") as f:
            x = f["mesh/positions"][...]
            row_of = np.round(x[:, 1] / h - 0.5).astype(int)
            sz = (row_of <= 1) & (x[:, 0] > 0.025) & (x[:, 0] < 0.06)
            # written unfiltered in float64: the shipped u is float32 under HDF5's scale-offset
            # filter, which reads a constant 1e-8 m back as 0 (one quantum, within its 10 nm)
            u = f["snapshots/u"][...].astype(float)
            u[0] = 0.0
            u[0, :, 1] = delta / 2
            del f["snapshots/u"]
            f["snapshots/u"] = u
            f["snapshots/softening"][0] = sz
            f["snapshots/failed"][0] = sz & (row_of == 0)
        got[delta] = g = strain_conditions(path, 460e-6)
        assert g["failed_in_sz"] == g["failed_over_sz"] == 0.5
        assert g["same_side_elastic"] == g["same_side_elastic_behind"] == 1.0
        assert g["away_fraction"] == 1.0
        assert g["mean_strain_min"] == pytest.approx(g["mean_strain_mean"], rel=1e-6)
        assert g["alpha_mean"] == pytest.approx(eps * g["mean_strain_mean"], rel=1e-12)
        # the first-row SZ nodes (i + 1/2) h from l0 + eps = 27.5 mm to 60 mm (before tip - eps)
        assert g["n_line"] == round((0.06 - 0.0275) / h) == 52
    big, small = got[1e-3], got[2e-8]
    assert big["crossing_softened"] == big["crossing_softened_behind"] == 1.0
    assert small["crossing_softened"] == small["crossing_softened_behind"] == 0.0
    assert big["mean_strain_mean"] == pytest.approx(1e-3 / (math.pi * eps) * (F(1) - F(a)), rel=0.01)
    assert small["mean_strain_mean"] / big["mean_strain_mean"] == pytest.approx(2e-5, rel=1e-5)
