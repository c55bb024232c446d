"""The bond-layout interface (``pdjax.model.layout``): every layout offers all of it, and no
code outside the layouts asks which layout, kernel or mask form it holds."""

import inspect
import os
import re

import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from conftest import small_sen
from pdjax.model.layout import BondLayout, PackedMask

PACKAGE = os.path.dirname(pdjax.__file__)
#: Members of the interface that one layout holds as a field and another as a property.
ATTRIBUTES = ("valid", "coef", "sqrt_r", "node_volume")


@pytest.mark.parametrize("layout", ["stencil", "padded"])
def test_every_layout_offers_the_whole_interface(layout):
    """Every abstract member is implemented, and the per-layout attributes exist with the
    documented shapes: ``coef`` and ``sqrt_r`` broadcast to the bond shape, ``node_volume``
    to the state shape, node arrays round-trip through ``to_nodes`` / ``node_values``."""
    scene = small_sen(layout=layout)
    b = scene.model.bonds
    assert isinstance(b, BondLayout) and not inspect.isabstract(type(b))
    for name in ATTRIBUTES:
        assert getattr(b, name) is not None, name
    bond_shape = b.valid.shape
    assert np.broadcast_shapes(np.shape(b.coef), bond_shape) == bond_shape
    assert np.broadcast_shapes(np.shape(b.sqrt_r), bond_shape) == bond_shape
    assert np.broadcast_shapes(np.shape(b.node_volume), b.state_shape) == b.state_shape
    ids = np.arange(scene.n_nodes, dtype=np.float64)
    assert np.array_equal(np.asarray(b.node_values(b.to_nodes(jnp.asarray(ids)))), ids)
    u = np.random.default_rng(0).normal(size=(scene.n_nodes, 2))
    s = b.to_state(jnp.asarray(u))
    for c in range(b.dim):
        assert np.array_equal(np.asarray(b.node_values(b.component(s, c))), u[:, c])


def test_both_layouts_give_the_same_physics():
    """The same body in the two layouts: the same number of bonds, the same energy of a
    random displacement (float64, to round-off), the same Gershgorin bound and the same
    crossing bonds of the crack line (counted as pairs)."""
    from pdjax.dynamics.probes import LineTip
    a, b = small_sen(), small_sen(layout="padded")
    assert a.meta["n_bonds"] == b.meta["n_bonds"] > 0
    u = np.random.default_rng(1).normal(size=(a.n_nodes, 2)) * 1e-5
    ea, eb = float(a.energy(u)), float(b.energy(u))
    assert ea == pytest.approx(eb, rel=1e-12)
    stiff = lambda w, inv_r: w * inv_r
    assert a.model.bonds.gershgorin_bound(stiff) == pytest.approx(b.model.bonds.gershgorin_bound(stiff), rel=1e-12)
    tips = [next(p for p in s.model.probes if isinstance(p, LineTip)) for s in (a, b)]
    count_a = int(np.sum(np.broadcast_to(tips[0].crossing, a.model.bonds.valid.shape) & np.asarray(a.model.bonds.valid)))
    count_b = int(np.sum(tips[1].crossing)) // 2  # the padded table holds each pair at both ends
    assert count_a == count_b > 0


def test_packed_mask_is_a_type_not_a_dtype():
    """The fused kernel carries ``alive`` as a ``PackedMask``; its array form is the words."""
    scene = small_sen()
    alive = scene.model.initial_alive() if scene.model.failure else scene.model.kernel.carry(
        scene.model.bonds, scene.model.bonds.valid)
    assert isinstance(alive, PackedMask)
    assert np.asarray(alive).dtype == np.uint32
    assert np.array_equal(np.asarray(scene.model.alive_mask(alive)), np.asarray(scene.model.bonds.valid))


def test_no_code_dispatches_on_layout_kernel_or_mask_dtype():
    """``hasattr`` on a layout, a kernel compared by name, or a mask told by its dtype would
    be a branch a new layout has to be added to (issue: one bond-layout interface)."""
    pattern = re.compile(r"hasattr\((b|bonds|model|layout)\b|dtype == jnp\.bool_|dtype != jnp\.bool_|"
                         r"kernel == \"|kernel != \"")
    found = []
    for root, _, files in os.walk(PACKAGE):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(root, name)
                for i, line in enumerate(open(path, encoding="utf-8"), 1):
                    if pattern.search(line):
                        found.append(f"{os.path.relpath(path, PACKAGE)}:{i}: {line.strip()}")
    assert not found, "\n".join(found)
