"""observe in 3-D: trilinear interpolation and gradients in c, beta, rho against central
differences through a 3-D run (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdjax.inverse.observe import grad_check, interpolation, observe_fn
from pdjax.scenes.builder import build
from pdjax.scenes.deck import parse_deck

BLOCK = """
name = "block"
dim = 3
horizon = 3.0e-3
m = 2
precision = "float64"

[body]
width = 0.012
height = 0.012
depth = 0.012
origin = [0.0, -0.006, 0.0]

[material]
E = 3.24e9
Gc = 500.0
rho = 1200.0
failure = false

[[loads]]
name = "pull"
kind = "traction"
region = { shape = "face", face = "right" }
value = [1.0e6, 0.0, 5.0e5]
time = { kind = "ramp_hold", ramp_time = 2e-6 }

[[loads]]
name = "clamp"
kind = "displacement"
region = { shape = "face", face = "left", depth = 1.5e-3 }
value = [0.0, 0.0, 0.0]

[run]
t_end = 4e-6
save_every = 1e-6
"""

POINTS = np.array([[0.011, 0.001, 0.006], [0.0075, -0.004, 0.0101], [0.0094, 0.0052, 0.0023]])


@pytest.fixture(scope="module")
def scene():
    return build(parse_deck(BLOCK))


def test_trilinear_interpolation_is_exact_for_a_linear_field(scene):
    rng = np.random.default_rng(1)
    h = scene.meta["h"]
    pts = rng.uniform([h / 2, -0.006 + h / 2, h / 2], [0.012 - h / 2, 0.006 - h / 2, 0.012 - h / 2], (40, 3))
    A = np.array([[1.0, -2.0, 0.5], [0.5, 3.0, -1.0], [2.0, 0.1, 0.3]])
    u = scene.positions @ A.T
    interp = interpolation(scene, pts)
    assert interp.index.shape == (40, 8)
    np.testing.assert_allclose(np.asarray(interp(jnp.asarray(u))), pts @ A.T, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match=r"finite \(P, 3\) array"):
        interpolation(scene, [[0.01, 0.0]])


@pytest.mark.long  # the 3-D reverse pass compiles for a minute or two on 2 cores
def test_gradient_of_observe_3d_matches_central_differences(scene):
    """d(sum of the observed displacements)/d(c, beta, rho) by reverse mode equals central
    differences (relative step 1e-4: truncation error ~1e-8) to 1e-6."""
    fn = observe_fn(scene, POINTS, 4e-6, dt=2e-8, save_every=1e-6)
    params = {"c": scene.material.c, "beta": scene.material.beta, "rho": scene.material.rho}
    grads = jax.grad(lambda p: jnp.sum(fn(p)))(params)
    for key in params:
        _, fd = grad_check(fn, params, key, gradient=grads[key])
        assert float(grads[key]) != 0.0
        assert float(grads[key]) == pytest.approx(fd, rel=1e-6), key
