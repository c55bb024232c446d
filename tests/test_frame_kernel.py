"""The fused kernel's one-pass frame (``fused.fused_frame``) against the generic frame (the
bond strains, ``energy.softened_bonds``, ``energy_from_strain``): the same softened bonds
bit for bit (every count, tip and node flag equal), the same energies to round-off."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from pdjax.dynamics import diagnostics
from pdjax.dynamics.stepper import initial_state, rollout
from pdjax.model.kernels import GradKernel

EXACT = ("step", "failed_bonds", "softened_nodes", "finite", "crack_tip", "centreline_tip", "t",
         "kinetic_energy", "external_work")
#: float64 sums of ~1e4 terms of one sign in another order: relative 1e-13 (n eps = 1e4 x 1.1e-16 = 1e-12 bound)
ROUND_OFF = 1e-12


@pytest.fixture(scope="module", params=[True, False], ids=["mirrored", "full"])
def broken_state(request):
    """The coarse SEN loaded fast enough that bonds break (eps = 10 mm, m = 3, 60 us)."""
    scene = pdjax.sen(horizon=0.01, m=3, f0=3e11, ramp_time=50e-6, precision="float64",
                      symmetric=request.param)
    model = scene.model
    dt = 0.5 * pdjax.critical_time_step(model)
    state, _ = jax.jit(lambda s: rollout(model, s, dt, int(60e-6 / dt), 1))(initial_state(model))
    return model, state, dt


def test_one_pass_frame_equals_the_generic_frame(broken_state):
    model, state, dt = broken_state
    generic = eqx.tree_at(lambda m: m.kernel, model, GradKernel())  # same bonds and state, generic path
    fields = ("u", "damage", "softening", "failed")
    (fs, fn), (gs, gn) = (jax.jit(lambda s, m=m: diagnostics.frame(m, s, dt, True, fields))(state)
                          for m in (model, generic))
    assert int(fs["failed_bonds"]) > 0 and int(fs["softened_nodes"]) > int(fs["failed_bonds"]) / 50
    assert set(fs) == set(gs)
    for key in EXACT:
        assert np.asarray(fs[key]) == np.asarray(gs[key]), key
    for key in ("strain_energy", "fracture_energy", "energy_residual"):
        assert float(fs[key]) == pytest.approx(float(gs[key]), rel=ROUND_OFF, abs=ROUND_OFF * float(gs["external_work"])), key
    assert set(fn) == set(gn) and "softening" in fn and "damage" in fn
    assert 0 < np.count_nonzero(np.asarray(fn["damage"])) < np.size(fn["damage"])
    for key in fn:
        assert np.array_equal(np.asarray(fn[key]), np.asarray(gn[key])), key


def test_series_frames_take_one_pass(broken_state):
    """A series-only frame of the fused kernel writes no bond-shaped array: no intermediate
    of its compiled program is as large as the (B, nx, ny) strains of the generic path."""
    model, state, dt = broken_state
    b = model.bonds
    lowered = jax.jit(lambda s: diagnostics.frame(model, s, dt, False, ())).lower(state).compile()
    text = lowered.as_text()
    B, nx, ny = b.valid.shape
    bond_shaped = [f"f64[{B},{nx},{ny}]", f"pred[{B},{nx},{ny}]"]
    assert not any(shape in text for shape in bond_shaped), [s for s in bond_shaped if s in text]


def _random_broken(model, amplitude, seed=0):
    """A random displacement of ``amplitude`` (m), which softens bonds here and there, and
    one bond in 500 broken at random (in the packed form the kernel carries)."""
    b = model.bonds
    rng = np.random.default_rng(seed)
    n = len(b.from_state(jnp.zeros(b.state_shape, b.dtype)))
    state = initial_state(model, u0=amplitude * rng.normal(size=(n, b.dim)))
    alive = np.asarray(b.valid) & (rng.random(b.valid.shape) > 0.002)
    return eqx.tree_at(lambda s: s.alive, state, b.pack(jnp.asarray(alive)))


def _block_3d(mirror):
    """A 10 x 8 x 6 block at m = 3 (46 offsets, 138 terms: grouped), float64."""
    from pdjax.dynamics.model import Model
    from pdjax.model.geometry import box_grid
    from pdjax.model.kernels import FusedKernel
    from pdjax.model.material import Material
    from pdjax.model.stencil import stencil_bonds

    h = 1e-3
    grid = box_grid((10 * h, 8 * h, 6 * h), h, origin=(0.0, -4 * h, 0.0))
    mat = Material(jnp.asarray(400.0), jnp.asarray(1.3e7), jnp.asarray(1200.0), 3 * h)
    bonds = stencil_bonds(grid, mat.horizon, "normalized", dtype=jnp.float64, mirror=mirror)
    return Model(bonds=bonds, material=mat, kernel=FusedKernel(), failure=True, k=1.0)


#: the 3-D mirrored block in the default run (50 s under load, load average 35 on 2 cores,
#: where this file's older tests took 20-35 s each: three compiles), the other two cases by
#: .ci/run (-m long: 47 and 68 s under that load)
LONG = pytest.mark.long


@pytest.mark.parametrize("case", ["3d_mirrored", pytest.param("3d_full", marks=LONG),
                                  pytest.param("2d_m6_sen", marks=LONG)])
def test_grouped_frame_equals_the_generic_frame(case):
    """Past ``MAX_FUSED_TERMS`` the one-pass frame sums its offsets in groups: a 3-D block
    (mirrored and whole) and the mirrored SEN at m = 6 (its crack-line probe's bond masks
    too) give the generic frame's counts and flags bit for bit, its energies to round-off
    (the softened nodes, the failed bonds, the energies and the damage field all come from
    the one pass)."""
    from pdjax.model.fused import MAX_FUSED_TERMS

    if case == "2d_m6_sen":
        model = pdjax.sen(horizon=0.01, m=6, precision="float64").model
        amplitude = 4e-6  # a quarter of the nodes have a bond past the inflection point
    else:
        model = _block_3d(case == "3d_mirrored")
        amplitude = 2e-6  # a fifth of the nodes have a bond past the inflection point
    b = model.bonds
    assert b.dim * len(b.offsets) > MAX_FUSED_TERMS  # the grouped path
    state = _random_broken(model, amplitude)
    generic = eqx.tree_at(lambda m: m.kernel, model, GradKernel())
    (fs, fn), (gs, gn) = (jax.jit(lambda s, m=m: diagnostics.frame(m, s, 1e-9, True, ("damage",)))(state)
                          for m in (model, generic))
    assert 0 < int(fs["failed_bonds"]) < b.n_bonds and 0 < int(fs["softened_nodes"]) < b.valid[0].size
    assert set(fs) == set(gs)
    for key in EXACT:
        if key in gs:
            assert np.array_equal(np.asarray(fs[key]), np.asarray(gs[key])), key
    for key in ("strain_energy", "fracture_energy"):
        assert float(gs[key]) > 0
        assert float(fs[key]) == pytest.approx(float(gs[key]), rel=ROUND_OFF), key
    assert set(fn) == set(gn) and "softening" in fn and "damage" in fn
    assert 0 < np.count_nonzero(np.asarray(fn["damage"])) < np.size(fn["damage"])
    for key in fn:
        assert np.array_equal(np.asarray(fn[key]), np.asarray(gn[key])), key
