"""3-D decks: regions, planar pre-cracks, face loads, the mirror, the results file, and the
errors for keys of the wrong dimension (float64, coarse grids)."""

import dataclasses

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from pdjax.model.geometry import PlanarCrack, stencil_offsets
from pdjax.scenes.deck import DeckError, parse_deck
from pdjax.scenes.builder import build

H = 1e-3  # horizon 3 mm, m = 3

PLATE = """
name = "plate3d"
dim = 3
horizon = 3.0e-3
m = 3
precision = "float64"

[body]
width = 0.024
height = 0.018
depth = 0.012
origin = [0.0, -0.009, 0.0]

[[body.holes]]
shape = "sphere"
center = [0.018, 0.0, 0.006]
radius = 2.5e-3

[[body.precracks]]        # a planar rectangle in x2 = 0 from the left face, through the depth
vertices = [[0.0, 0.0, 0.0], [0.008, 0.0, 0.0], [0.008, 0.0, 0.012], [0.0, 0.0, 0.012]]

[material]
E = 3.24e9
Gc = 500.0
rho = 1200.0
failure = true

[[loads]]
name = "pull"
kind = "traction"
region = { shape = "face", face = "top" }
value = [0.0, 2.0e6, 0.0]
time = { kind = "ramp_hold", ramp_time = 1e-6 }

[[loads]]
name = "pull_down"
kind = "traction"
region = { shape = "face", face = "bottom" }
value = [0.0, -2.0e6, 0.0]
time = { kind = "ramp_hold", ramp_time = 1e-6 }

[[probes]]
name = "mouth"
at = [0.0005, 0.0005, 0.006]

[run]
t_end = 2.0e-6
save_every = 5.0e-7
"""


def plate(*lines):
    """The deck with ``lines`` appended (``dim = ...`` replaces the deck's own)."""
    top = [x for x in lines if x.startswith("dim")]
    text = PLATE.replace("dim = 3", top[0]) if top else PLATE
    return parse_deck(text + "\n".join(x for x in lines if x not in top))


def test_3d_deck_builds_the_box_with_its_hole_and_precrack():
    scene = build(plate())
    meta = scene.meta
    assert meta["dim"] == 3 and meta["grid_shape"] == (24, 18, 12)
    pos = scene.positions
    assert pos.shape[1] == 3
    assert not hole_mask(pos).any()
    bonds = scene.model.bonds
    assert bonds.state_shape == (3, 24, 18, 12)
    # every removed bond of a node pair with both ends in the body crosses the pre-crack or the hole
    crack = PlanarCrack(((0.0, 0.0, 0.0), (0.008, 0.0, 0.0), (0.008, 0.0, 0.012), (0.0, 0.0, 0.012)))
    offsets = np.asarray(bonds.offsets)
    valid = np.asarray(bonds.valid)
    grid_pts = np.stack(np.meshgrid(*[(np.arange(n) + 0.5) * H + o for n, o in
                                      zip((24, 18, 12), (0.0, -0.009, 0.0))], indexing="ij"), -1)
    b = int(np.nonzero((offsets == [0, 1, 0]).all(1))[0][0])  # the bond straight across x2 = 0
    p = grid_pts[:, 8, :]  # the row just below the crack plane
    q = p + [0.0, H, 0.0]
    expect = ~crack.cuts(p, q) & ~hole_mask(p) & ~hole_mask(q)
    assert np.array_equal(valid[b][:, 8, :], expect)
    assert not valid[b][:8, 8, :].any() and valid[b][8:14, 8, :].all()  # cut under the crack only


def hole_mask(p):
    return np.sum((p - [0.018, 0.0, 0.006]) ** 2, axis=-1) < 2.5e-3**2


def test_face_layer_and_traction_resultant():
    """A traction on a face acts as a body force in the layer one horizon deep: its resultant is
    the traction times the face's area (the layer is whole cells: 3 of 18 rows)."""
    scene = build(plate())
    f = scene.body_force(2e-6)
    vol = scene.volumes
    up = f[:, 1] > 0
    assert np.all(scene.positions[up, 1] > 0.006) and up.sum() == 3 * 24 * 12
    assert np.sum(f[up, 1] * vol[up]) == pytest.approx(2.0e6 * 0.024 * 0.012, rel=1e-12)
    assert scene.volumes[0] == pytest.approx(H**3, rel=1e-12)


@pytest.mark.long  # two 3-D compiles and runs, 80 s alone on 2 cores (the kernel-level mirror test in test_dim3 stays)
def test_mirrored_3d_run_equals_the_full_body():
    """``mirror_y = 0``: the integrated upper half equals the whole body on its nodes (20 steps,
    float64, failure on)."""
    full = build(plate())
    half = build(plate("[symmetry]", "mirror_y = 0.0"))
    r_full = pdjax.simulate(full, t_end=1e-6, save_every=5e-7, dt=2e-8, progress=False)
    r_half = pdjax.simulate(half, t_end=1e-6, save_every=5e-7, dt=2e-8, progress=False)
    upper = full.positions[:, 1] > 0
    order_full = np.lexsort(full.positions[upper].T)
    order_half = np.lexsort(half.positions.T)
    u_full = np.asarray(r_full.snapshots["u"][-1])[upper][order_full]
    u_half = np.asarray(r_half.snapshots["u"][-1])[order_half]
    scale = np.abs(u_full).max()
    assert scale > 0
    np.testing.assert_allclose(u_half, u_full, rtol=0, atol=1e-10 * scale)
    for k in ("strain_energy", "kinetic_energy", "external_work"):
        np.testing.assert_allclose(r_half.series[k], r_full.series[k], rtol=1e-10, atol=1e-30)


def test_3d_results_file_and_xdmf(tmp_path):
    scene = build(plate())
    out = tmp_path / "plate.h5"
    pdjax.simulate(scene, t_end=1e-6, save_every=5e-7, dt=2e-8, out=out, progress=False)
    with h5py.File(out, "r") as f:
        assert f["mesh/positions"].shape == (scene.n_nodes, 3)
        assert f["snapshots/u"].shape == (3, scene.n_nodes, 3)
        assert f["series/crack_tips"].shape == (3, 8, 3)
        assert np.isfinite(f["series/mouth_u3"][...]).all()
    from pdjax.io.xdmf import write_xdmf
    path = write_xdmf(out)
    text = open(path).read()
    assert 'Dimensions="13 19 25"' in text  # points: (nz + 1, ny + 1, nx + 1)
    with h5py.File(path + ".h5", "r") as g:
        assert g["snapshots/u/0"].shape == (12, 18, 24, 3)


@pytest.mark.parametrize("lines, message", [
    (("dim = 2",), r"body\.depth: a 2-D body \(dim = 2\) has no depth"),
    (("[[body.holes]]", 'shape = "disc"', "center = [0.01, 0.0]", "radius = 1e-3"),
     r"body\.holes\.1\.shape: 'disc' is a 2-D region but the deck is 3-D"),
    (("[[probes]]", 'name = "flat"', "at = [0.01, 0.0]"), r"probes\.1\.at: expected 3 coordinates"),
    (("[[body.precracks]]", "start = [0.0, 0.0]", "end = [0.01, 0.0]"),
     r"body\.precracks\.1\.vertices: a 3-D pre-crack is a planar polygon"),
    (("[[body.precracks]]", "vertices = [[0.01, 0.0, 0.0], [0.02, 0.0, 0.0], [0.02, 0.001, 0.012]]",),
     None),  # three points are always planar: accepted
    (("[[body.precracks]]", "vertices = [[0.01, 0.0, 0.0], [0.02, 0.0, 0.0], [0.02, 0.001, 0.012], "
      "[0.01, -0.001, 0.012]]"), r"body\.precracks\.1\.vertices: the polygon is not planar"),
    (("[[body.precracks]]", "vertices = [[0.01, 0.0, 0.0], [0.03, 0.0, 0.0], [0.03, 0.0, 0.012]]"),
     r"body\.precracks\.1\.vertices\.1: \[0\.03, 0\.0, 0\.0\] lies outside the body"),
    (("[[loads]]", 'kind = "velocity"', 'region = { shape = "edge", edge = "left" }', "value = [1.0, 0.0]"),
     r"loads\.2\.region\.shape: 'edge' is a 2-D region but the deck is 3-D"),
    (("[[loads]]", 'kind = "velocity"', 'region = { shape = "face", face = "left" }', "value = [1.0, 0.0]"),
     r"loads\.2\.value: a load on a 3-D region \(face\) has 3 components"),
])
def test_keys_of_the_wrong_dimension_are_refused(lines, message):
    if message is None:
        build(plate(*lines))
        return
    with pytest.raises((DeckError, ValueError), match=message):
        build(plate(*lines))


def test_a_3d_key_in_a_2d_deck():
    deck = pdjax.scenes.deck.deck_path("sen")
    text = open(deck).read()
    with pytest.raises(DeckError, match=r"body\.origin: a 2-D body has a 2-D origin"):
        parse_deck(text.replace("origin = [0.0, -0.15]", "origin = [0.0, -0.15, 0.0]", 1))
    with pytest.raises(DeckError, match=r"body\.depth: a 2-D body \(dim = 2\) has no depth"):
        parse_deck(text.replace("[body]", "[body]\ndepth = 0.01", 1))


def test_3d_memory_estimate_refuses_before_allocating():
    from pdjax.dynamics.resources import ResourceError, count_offsets
    assert count_offsets(3, True, 3) == len(stencil_offsets(3, True, 3))
    with pytest.raises(ResourceError, match=r"horizon, m: the scene needs about .* refused before allocating"):
        build(dataclasses.replace(plate(), m=60.0))
