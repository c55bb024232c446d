"""The energy PD^eps and its force, on both bond layouts."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import small_sen
from pdjax.model.energy import internal_force, strain_energy
from pdjax.model.layout import PackedMask
from pdjax.model.fused import fused_force
from pdjax.model.geometry import partial_area
from pdjax.model.material import influence_value


def brute_force_energy(scene, u):
    """PD = sum_i sum_j |xj-xi| W(S) V_i V_j Vbar by direct double loop over node pairs."""
    x = scene.positions
    eps, h = scene.meta["horizon"], scene.meta["h"]
    c, beta = float(scene.material.c), float(scene.material.beta)
    notch = scene.meta["notch_length"]
    total = 0.0
    for i in range(len(x)):
        d = x - x[i]
        r = np.linalg.norm(d, axis=1)
        j = np.nonzero((r > 0) & (r < eps))[0]
        # drop bonds whose segment passes through the notch: sample the segment densely
        ts = np.linspace(0, 1, 201)[:, None, None]
        seg = x[i] + ts * d[j][None]
        through = np.any((seg[..., 0] < notch) & (np.abs(seg[..., 1]) < eps - 1e-12), axis=0)
        j, rj = j[~through], r[j][~through]
        S = np.einsum("kd,kd->k", u[j] - u[i], d[j]) / rj**2
        J = influence_value("normalized", rj / eps)
        g = c * (1 - np.exp(-beta * rj * S**2))
        total += np.sum(J / (eps**3 * np.pi) * g * h**4 * partial_area(rj, eps, h))
    return total


def test_energy_matches_brute_force_double_sum(rng):
    scene = small_sen(horizon=0.02, m=3, width=0.1, height=0.12, notch_length=0.04, notch="rectangle")
    u = rng.normal(size=(scene.n_nodes, 2)) * 3e-5
    ref = brute_force_energy(scene, u)
    assert float(scene.energy(u)) == pytest.approx(ref, rel=1e-12)
    padded = small_sen(horizon=0.02, m=3, width=0.1, height=0.12, notch_length=0.04, layout="padded",
                    notch="rectangle")
    assert float(padded.energy(u)) == pytest.approx(ref, rel=1e-12)


def test_layouts_agree(scene, padded_scene, rng):
    u = rng.normal(size=(scene.n_nodes, 2)) * 1e-5
    assert float(scene.energy(u)) == pytest.approx(float(padded_scene.energy(u)), rel=1e-12)
    fs, fp = scene.force(u), padded_scene.force(u)
    assert np.max(np.abs(fs - fp)) <= 1e-10 * np.max(np.abs(fp))


@pytest.mark.parametrize("layout", ["stencil", "padded"])
def test_force_is_minus_gradient_of_energy(layout, rng):
    """Directional derivative of PD (central finite difference) against -f . w V."""
    scene = small_sen(layout=layout)
    u = rng.normal(size=(scene.n_nodes, 2)) * 2e-5
    w = rng.normal(size=u.shape)
    f = np.asarray(scene.force(u))
    V = scene.volumes[:, None]
    exact = -np.sum(f * w * V)
    eta = 2e-9  # strains ~1e-2 sit past S_c: keep the O(eta^2) truncation below 1e-8
    fd = (float(scene.energy(u + eta * w)) - float(scene.energy(u - eta * w))) / (2 * eta)
    assert fd == pytest.approx(exact, rel=1e-7)


@pytest.mark.parametrize("failure", [True, False])
def test_fused_force_equals_grad_force(failure, rng):
    scene = small_sen(failure=failure)
    b, mat = scene.model.bonds, scene.material
    u = b.to_state(rng.normal(size=(scene.n_nodes, 2)) * 2e-4)  # deep into softening
    alive = b.valid & (jax.random.uniform(jax.random.PRNGKey(0), b.valid.shape) > 0.2) if failure else None
    ref = internal_force(u, b, mat, alive)
    fast = fused_force(u, b, mat, alive)
    assert float(jnp.max(jnp.abs(fast - ref))) <= 1e-10 * float(jnp.max(jnp.abs(ref)))


def test_grouped_fused_force_at_large_m_equals_grad_force(rng):
    """At m = 6 (54 offsets, 108 terms > ``MAX_FUSED_TERMS``) the kernel sums its offsets in
    groups: the force is still ``-grad PD / V`` and the failure bits are the generic ones."""
    from pdjax.model import energy
    from pdjax.model.fused import MAX_FUSED_TERMS
    scene = small_sen(m=6, failure=True)
    b, mat = scene.model.bonds, scene.material
    assert 2 * len(b.offsets) > MAX_FUSED_TERMS
    u = b.to_state(rng.normal(size=(scene.n_nodes, 2)) * 2e-4)
    ref = internal_force(u, b, mat)
    assert float(jnp.max(jnp.abs(fused_force(u, b, mat) - ref))) <= 1e-10 * float(jnp.max(jnp.abs(ref)))
    alive = energy.surviving_bonds(b.bond_strain(u), b, mat, b.valid, 1.5)
    assert int((b.valid & ~alive).sum()) > 0
    f, packed = fused_force(u, b, mat, b.pack(b.valid), k=1.5)
    np.testing.assert_array_equal(np.asarray(b.unpack(packed)), np.asarray(alive))
    ref = internal_force(u, b, mat, alive)
    assert float(jnp.max(jnp.abs(f - ref))) <= 1e-10 * float(jnp.max(jnp.abs(ref)))


def test_rigid_motions_give_zero_force(scene, rng):
    x = scene.positions
    scale = np.abs(scene.force(rng.normal(size=x.shape) * 1e-6)).max()
    translation = np.broadcast_to(np.array([3e-4, -2e-4]), x.shape)
    assert np.abs(scene.force(translation)).max() <= 1e-12 * scale
    theta = 1e-6  # infinitesimal rotation u = W x, W antisymmetric: S = 0 exactly
    rotation = theta * np.stack([-x[:, 1], x[:, 0]], axis=1)
    assert np.abs(scene.force(rotation)).max() <= 1e-9 * scale
    assert float(scene.energy(rotation)) <= 1e-12 * float(scene.energy(rng.normal(size=x.shape) * 1e-6))


def test_energy_is_smooth_double_well(scene):
    """Under a uniform stretch the energy is quadratic for small strain and saturates at the
    sum of c J / (eps^3 pi) V V Vbar for large strain (g -> c)."""
    x = scene.positions
    def stretch(e):
        return np.stack([np.zeros(len(x)), e * x[:, 1]], axis=1)
    e1, e2 = 1e-6, 2e-6
    assert float(scene.energy(stretch(e2))) / float(scene.energy(stretch(e1))) == pytest.approx(4.0, rel=1e-5)
    b = scene.model.bonds
    bonds_with_strain = np.abs(np.array(b.offset_unit)[:, 1]) > 0
    plateau = float(scene.material.c) * sum(
        w * float(np.asarray(b.valid[i]).sum()) for i, w in enumerate(b.offset_weight) if bonds_with_strain[i])
    assert float(scene.energy(stretch(1.0))) == pytest.approx(plateau, rel=1e-9)


def test_fused_failure_pass_matches_separate_update(rng):
    from pdjax.model.energy import surviving_bonds
    scene = small_sen()
    b, mat = scene.model.bonds, scene.material
    u = b.to_state(rng.normal(size=(scene.n_nodes, 2)) * 2e-4)
    alive0 = b.valid & (jax.random.uniform(jax.random.PRNGKey(1), b.valid.shape) > 0.1)
    expect_alive = surviving_bonds(b.bond_strain(u), b, mat, alive0, 10.0)
    f, alive = fused_force(u, b, mat, alive0, k=10.0)
    assert bool(jnp.all(alive == expect_alive))
    assert int(jnp.sum(alive0 & ~alive)) > 0  # some bonds do break in this state
    ref = internal_force(u, b, mat, expect_alive)
    assert float(jnp.max(jnp.abs(f - ref))) <= 1e-10 * float(jnp.max(jnp.abs(ref)))


def test_packed_alive_round_trips_and_steps_as_the_boolean_mask(rng):
    """``pack``/``unpack`` are inverse; the fused kernel given packed bits returns packed
    bits of the same survivors and the same force as given the boolean mask; bonds outside
    ``breakable`` survive any strain."""
    scene = small_sen()
    b, mat = scene.model.bonds, scene.material
    mask = b.valid & (jax.random.uniform(jax.random.PRNGKey(2), b.valid.shape) > 0.3)
    words = b.pack(mask)
    assert isinstance(words, PackedMask)
    assert words.words.dtype == jnp.uint32 and words.words.shape == (b.n_words,) + b.valid.shape[1:]
    assert bool(jnp.all(b.unpack(words) == mask))
    u = b.to_state(rng.normal(size=(scene.n_nodes, 2)) * 2e-4)
    f_bool, alive_bool = fused_force(u, b, mat, mask, k=10.0)
    f_bits, alive_bits = fused_force(u, b, mat, words, k=10.0)
    assert isinstance(alive_bits, PackedMask) and bool(jnp.all(b.unpack(alive_bits) == alive_bool))
    assert bool(jnp.all(f_bits == f_bool))
    breakable = jax.random.uniform(jax.random.PRNGKey(3), b.valid.shape) > 0.5
    from pdjax.model.energy import surviving_bonds
    expect = surviving_bonds(b.bond_strain(u), b, mat, mask, 10.0, breakable)
    f, alive = fused_force(u, b, mat, words, k=10.0, breakable=breakable)
    assert bool(jnp.all(b.unpack(alive) == expect))
    assert int(jnp.sum(mask & ~expect)) > 0 and bool(jnp.all(expect | breakable | ~mask))
    ref = internal_force(u, b, mat, expect)
    assert float(jnp.max(jnp.abs(f - ref))) <= 1e-10 * float(jnp.max(jnp.abs(ref)))


def test_fused_force_is_antisymmetric_in_each_bond(rng):
    """Each bond is evaluated at both of its nodes: the two evaluations must cancel, so the
    total internal force of a free body vanishes to round-off."""
    scene = small_sen()
    b, mat = scene.model.bonds, scene.material
    u = b.to_state(rng.normal(size=(scene.n_nodes, 2)) * 2e-4)
    f, _ = fused_force(u, b, mat, b.valid, k=10.0)
    total = jnp.abs(jnp.sum(f, axis=(1, 2)))
    assert float(jnp.max(total)) <= 1e-12 * float(jnp.sum(jnp.abs(f)))
