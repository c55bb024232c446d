"""observe and identify: gradients through the run against finite differences, the
interpolation, the mirror, and an identification with a known answer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from pdjax.inverse.observe import grad_check, interpolation, observe_fn


def small(**kw):
    """A 4 x 4 cm SEN plate at eps = 1 cm (m = 4): 256 nodes, a 20 us ramp."""
    args = dict(horizon=0.01, m=4, width=0.04, height=0.04, notch_length=0.01, failure=False,
                ramp_time=20e-6, symmetric=True)
    args.update(kw)
    return pdjax.sen(**args)


POINTS = np.array([[0.02, 0.003], [0.035, -0.01], [0.011, 0.0191], [0.004, -0.017]])


@pytest.fixture(scope="module")
def scene():
    return small()


@pytest.mark.long  # the reverse pass of observe at m = 4 compiles for a minute (the failure-on gradient below stays)
def test_gradient_of_observe_matches_central_differences(scene):
    fn = observe_fn(scene, POINTS, 60e-6, save_every=5e-6)
    params = {"c": scene.material.c, "beta": scene.material.beta, "rho": scene.material.rho, "f0": 1e10}
    grads = jax.grad(lambda p: jnp.sum(fn(p)))(params)  # every parameter from one reverse pass
    for key in params:
        _, fd = grad_check(fn, params, key, gradient=grads[key])
        assert float(grads[key]) != 0.0
        assert float(grads[key]) == pytest.approx(fd, rel=1e-6), key


def test_interpolation_is_exact_for_a_linear_field_and_at_nodes(scene, rng):
    full = small(symmetric=False)
    pts = np.column_stack([rng.uniform(0.0, 0.04, 50), rng.uniform(-0.02, 0.02, 50)])
    A, b = np.array([[1.0, -2.0], [0.5, 3.0]]), np.array([0.1, -0.2])
    interp = interpolation(full, pts)
    u = full.positions @ A.T + b
    inside = (np.abs(pts[:, 0] - 0.02) < 0.02 - full.meta["h"] / 2) & (np.abs(pts[:, 1]) < 0.02 - full.meta["h"] / 2)
    np.testing.assert_allclose(np.asarray(interp(jnp.asarray(u)))[inside], (pts @ A.T + b)[inside], rtol=1e-12, atol=1e-14)
    at_nodes = interpolation(full, full.positions[:7])
    np.testing.assert_allclose(np.asarray(at_nodes(jnp.asarray(u))), u[:7], rtol=1e-12)
    with pytest.raises(ValueError, match="outside the body"):
        interpolation(full, [[0.05, 0.0]])


def test_mirrored_observation_equals_the_full_plate(scene):
    full = small(symmetric=False)
    a = np.asarray(pdjax.observe(scene, POINTS, 40e-6, save_every=10e-6))
    b = np.asarray(pdjax.observe(full, POINTS, 40e-6, save_every=10e-6))
    assert a.shape == (5, len(POINTS), 2)
    np.testing.assert_allclose(a, b, atol=1e-10 * np.abs(b).max())
    below = POINTS[:, 1] < 0
    assert np.all(np.sign(a[-1, below, 1]) == -1)  # the lower half moves down


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_identify_recovers_c_and_beta_from_a_start_25_percent_off():
    """On the m = 2 plate (32 nodes): identify's compile of its loss's gradient is a few
    times shorter than at m = 4; the fit's answer is known exactly on any grid (the record is
    the scene's own run at the true constants)."""
    scene = small(m=2)
    xs, ys = np.linspace(0.005, 0.035, 3), np.linspace(-0.015, 0.015, 3)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    true = {"c": 1.1 * float(scene.material.c), "beta": 0.9 * float(scene.material.beta)}
    observed = pdjax.observe(scene, pts, 50e-6, save_every=10e-6, params=true)
    fit = pdjax.identify(scene, pts, observed, start={"c": 1.25 * true["c"], "beta": 0.75 * true["beta"]},
                         steps=60, save_every=10e-6)
    assert fit.converged
    for k in true:
        assert fit.params[k] == pytest.approx(true[k], rel=1e-6)
    assert fit.loss_history[-1] < 1e-12 * fit.loss_history[0]
    E_true = pdjax.calibration.virtual_tests.measure(true["c"], true["beta"], 0.01, 2)["E"]
    assert fit.moduli["E"] == pytest.approx(E_true, rel=1e-6)


def test_end_time_cap_shortens_observe_and_identify(monkeypatch):
    """``$PDJAX_T_END_MAX`` caps ``observe`` and ``identify`` as it caps ``simulate``: the
    capped observation is the first frames of the full one, and ``identify`` fits a full-length
    record on those frames.  On the m = 2 plate (32 nodes): what is checked is the cap, not
    the grid, and identify's compile of its loss's gradient is a few times shorter there."""
    scene = small(m=2)
    full = pdjax.observe(scene, POINTS, 30e-6, save_every=5e-6)
    monkeypatch.setenv("PDJAX_T_END_MAX", "1e-5")
    capped = pdjax.observe(scene, POINTS, 30e-6, save_every=5e-6)
    assert capped.shape == (3,) + full.shape[1:] and full.shape[0] == 7
    np.testing.assert_array_equal(np.asarray(capped), np.asarray(full)[:3])
    fit = pdjax.identify(scene, POINTS, full, params=("c",), save_every=5e-6, steps=0)
    assert fit.loss_history[0] < 1e-12  # the scene's own c on the frames up to the cap


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_gradient_with_failure_on_is_the_fixed_mask_derivative():
    """Failure on, loaded hard enough (f0 = 1e12 Pa/s to 20 us, m = 2: 32 nodes) that 19
    bonds break by 40 us (measured with simulate).  ``observe``'s gradient holds the
    broken-bond mask fixed, and here that is the derivative of the run itself: a bond breaks
    at |S| = k S_c = 10 S_c, where its force is exp(-k^2/2) = exp(-50) of the scale of its
    peak, so even a break moved by a step would change nothing a finite difference resolves
    (and at this loading rate the perturbations of up to 1e-3 move none: the same holds at
    k = 1.5).  The central difference's error is then its truncation error alone, ~ step^2:
    going from a relative step of 1e-3 to 1e-4 divides the gap |grad/fd - 1| by 100
    (measured 0.99985 to 1.00002 x 100; the gap is 1e-5 to 1e-7 at 1e-3), within 1% (the
    step^4 term and the round-off, 1e-16 / (1e-4 |fd|), are below 1e-3 of it).  A gradient
    off by a part the step does not control (a term lost with failure on: the bonds
    p - d -> p without their derivative give a gap of 1.16 at both steps) fails."""
    sc = small(failure=True, f0=1e12, m=2)
    fn = observe_fn(sc, POINTS, 40e-6, save_every=10e-6)
    params = {"c": sc.material.c, "beta": sc.material.beta, "rho": sc.material.rho, "f0": 1e12}
    grads = jax.grad(lambda p: jnp.sum(fn(p)))(params)
    for key in ("c", "f0"):
        gap = []
        for step in (1e-3, 1e-4):
            g, fd = grad_check(fn, params, key, rel_step=step, gradient=grads[key])
            gap.append(g / fd - 1)
        assert float(grads[key]) != 0.0 and 1e-7 < abs(gap[0]) < 1e-4, (key, gap)
        assert gap[1] / gap[0] == pytest.approx(0.01, rel=0.01), (key, gap)
