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
    for key in fields:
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
