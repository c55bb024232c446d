"""The single-edge-notch scene: loading, notch, geometry, input checks."""

import numpy as np
import pytest

import pdjax
from conftest import small_sen
from pdjax.model.geometry import Notch


def test_total_body_force_equals_traction_times_width(scene):
    V = scene.volumes[:, None]
    x = scene.positions
    for t in (100e-6, 350e-6, 500e-6):
        b = np.asarray(scene.body_force(t)) * V
        traction = 1e10 * min(t, 350e-6)
        top = x[:, 1] > 0
        assert b[top, 1].sum() == pytest.approx(traction * 0.1, rel=1e-12)
        assert b[~top, 1].sum() == pytest.approx(-traction * 0.1, rel=1e-12)
        assert np.abs(b[:, 0]).max() == 0
        loaded = np.abs(b[:, 1]) > 0
        assert np.all(np.abs(x[loaded, 1]) > 0.15 - scene.meta["horizon"])


def test_with_parameters_sets_a_load_by_its_name(scene):
    """``with_parameters(top=T)`` scales the top layer's traction only: its resultant is
    T x width x h(t) (the layer's body force T h(t) / eps over eps x width), exactly as for
    the scene's own 3.5 MPa, and the bottom layer keeps -3.5 MPa x width; the ramp is kept
    (f0 is then the first ramped load's rate: T / 350 us); attrs() reports the new value.
    A prescribed load is set by its name the same way (initial_state imposes it: its
    magnitude along the spec's direction (2, 0) m/s), a vector value and an unknown name are
    refused, named."""
    V = scene.volumes[:, None]
    top = scene.positions[:, 1] > 0
    new = scene.with_parameters(top=7e6)
    for t in (100e-6, 500e-6):
        ramp = min(t / 350e-6, 1.0)
        b = np.asarray(new.body_force(t)) * V
        assert b[top, 1].sum() == pytest.approx(7e6 * 0.1 * ramp, rel=1e-12)
        assert b[~top, 1].sum() == pytest.approx(-3.5e6 * 0.1 * ramp, rel=1e-12)
        np.testing.assert_array_equal(b[~top], np.asarray(scene.body_force(t))[~top] * V[~top])
    a = new.attrs()
    assert (a["load_top"], a["load_bottom"]) == (7e6, 3.5e6)
    assert a["ramp_time"] == pytest.approx(350e-6, rel=1e-15) and a["f0"] == pytest.approx(7e6 / 350e-6, rel=1e-12)
    assert scene.attrs()["load_top"] == 3.5e6  # the original is unchanged
    with pytest.raises(TypeError, match=r"unknown parameters \['topp'\]"):
        scene.with_parameters(topp=1.0)

    from pdjax.scenes.spec import Body, Load, MaterialSpec, Region, Run, SceneSpec
    spec = SceneSpec(horizon=4e-3, m=4, body=Body(0.04, 0.04, (0.0, -0.02)),
                     material=MaterialSpec(7.2e10, 4.0, 2440.0, failure=False), run=Run(2e-6, save_every=1e-6),
                     loads=(Load("velocity", Region("edge", edge="left", depth=2e-3), (2.0, 0.0), "hammer",
                                 components=(1,)),))
    plate = pdjax.build(spec)
    driven = plate.positions[:, 0] < 2e-3
    with pytest.raises(TypeError, match="load 'hammer': a load's value is its magnitude"):
        plate.with_parameters(hammer=(5.0, 0.0))  # the spec's vector: refused, not broadcast
    for s, speed in ((plate, 2.0), (plate.with_parameters(hammer=5.0), 5.0)):
        assert s.attrs()["load_hammer"] == speed
        v = np.asarray(plate.model.bonds.from_state(pdjax.initial_state(s.model).v))
        np.testing.assert_array_equal(v[driven, 0], speed)
        assert np.all(v[~driven] == 0.0) and np.all(v[:, 1] == 0.0)


def test_notch_nodes_removed():
    scene = small_sen(notch="rectangle")
    h, eps = scene.meta["h"], scene.meta["horizon"]
    nx, ny = scene.meta["grid_shape"]
    assert scene.n_nodes == nx * ny - round(0.025 / h) * round(2 * eps / h)
    x = scene.positions
    assert not np.any((x[:, 0] < 0.025) & (np.abs(x[:, 1]) < eps))


@pytest.mark.parametrize("m", [3, 4])
def test_no_bond_crosses_the_notch(m):
    scene = small_sen(m=m, layout="padded", notch="rectangle")
    b = scene.model.bonds
    x = scene.positions
    nbr, valid = np.asarray(b.neighbours), np.asarray(b.valid)
    i, k = np.nonzero(valid)
    p, q = x[i], x[nbr[i, k]]
    ts = np.linspace(0, 1, 101)[:, None, None]
    seg = p[None] + ts * (q - p)[None]
    eps = scene.meta["horizon"]
    inside = (seg[..., 0] < 0.025 - 1e-12) & (np.abs(seg[..., 1]) < eps - 1e-12)
    assert not inside.any()
    # and some pairs within the horizon were removed because the notch cuts them
    notch = Notch(-1.0, 0.025, -eps, eps)
    cut = 0
    for (dx, dy) in [(1, 1), (1, 2), (2, 1)]:
        pts = x + np.array([dx, dy]) * scene.meta["h"]
        cut += int(notch.cuts(x, pts).sum())
    assert cut > 0


def test_crossing_flags_match_positions(padded_scene):
    """The SEN's crack-tip probe marks exactly the bonds whose ends lie on two sides of x2 = 0."""
    from pdjax.dynamics.probes import LineTip
    b = padded_scene.model.bonds
    y = padded_scene.positions[:, 1]
    tip, = [p for p in padded_scene.model.probes if isinstance(p, LineTip)]
    nbr, valid, crossing = (np.asarray(a) for a in (b.neighbours, b.valid, tip.crossing))
    expect = valid & (np.sign(y)[:, None] != np.sign(y[nbr]))
    assert np.array_equal(crossing, expect) and crossing.any()


def test_stencil_and_padded_count_the_same_bonds(scene, padded_scene):
    assert scene.meta["n_bonds"] == padded_scene.meta["n_bonds"] > 0


@pytest.mark.parametrize("kwargs,match", [
    (dict(horizon=-1e-3), "horizon"), (dict(horizon=float("nan")), "horizon"),
    (dict(horizon=0.0), "horizon"), (dict(horizon=2.5), "metres"),
    (dict(m=1), "m = "), (dict(preset="nope"), "preset"), (dict(E=3.24), "Pa"),
    (dict(influence="gauss"), "influence"), (dict(layout="tree"), "layout"),
    (dict(precision="float16"), "precision"), (dict(m=3.33), "divide"),
])
def test_bad_scene_input_raises(kwargs, match):
    args = dict(horizon=0.01)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        pdjax.sen(**args)


def test_presets():
    cal = small_sen()
    pap = small_sen(preset="paper")
    assert float(pap.material.c) == 392.7  # the published constants, as printed
    assert float(pap.material.beta) == 1.3201e7
    # the calibrated preset is the lattice fit (pdjax.calibrate, rtol 1e-10 on E and Gc; E is
    # proportional to c beta, Gc to c, so c and beta are known to ~2e-10) at m = 4, the same at
    # every horizon.  Against the closed forms c0 = pi Gc / (4 M) = 392.70 (the paper's c) and
    # beta0 = 6.6005e6 (half the paper's): c / c0 = 1.0491 makes up the lattice's Gc deficit
    # (4.7%), c beta / (c0 beta0) = 1.0247 its E deficit (2.4%).
    assert float(cal.material.c) == pytest.approx(411.9644361969724, rel=1e-9)
    assert float(cal.material.beta) == pytest.approx(6447422.067487023, rel=1e-9)
    assert float(small_sen(c=100.0).material.c) == 100.0


def test_slit_notch_removes_only_crossing_bonds():
    slit = small_sen(notch="slit", layout="padded")
    x = slit.positions
    nx, ny = slit.meta["grid_shape"]
    assert slit.n_nodes == nx * ny
    b = slit.model.bonds
    nbr, valid = np.asarray(b.neighbours), np.asarray(b.valid)
    i, k = np.nonzero(valid)
    p, q = x[i], x[nbr[i, k]]
    across = (p[:, 1] * q[:, 1]) < 0
    xc = p[:, 0] - p[:, 1] / (q[:, 1] - p[:, 1]) * (q[:, 0] - p[:, 0])
    assert not np.any(across & (xc < 0.025))
    assert np.any(across & (xc > 0.025))  # bonds ahead of the slit tip stay
    full = small_sen(notch="slit", notch_length=1e-6, layout="padded")
    assert full.meta["n_bonds"] > slit.meta["n_bonds"]
    mirrored = small_sen(notch="slit", symmetric=True)
    u = np.random.default_rng(0).normal(size=(mirrored.n_nodes, 2)) * 1e-6
    assert np.isfinite(float(mirrored.energy(u)))
