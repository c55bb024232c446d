"""Stability of the explicit scheme: estimates of the critical dt against blow-up."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from pdjax.dynamics import diagnostics
from pdjax.dynamics.stepper import initial_state, rollout


def noisy_plate(horizon=2.5e-3, failure=False):
    scene = pdjax.sen(horizon=horizon, m=4, width=0.02, height=0.02, notch_length=0.005,
                      failure=failure).with_parameters(f0=0.0)
    v0 = np.random.default_rng(0).normal(size=(scene.n_nodes, 2)) * 1e-3
    return scene, initial_state(scene.model, v0=v0)


def growth(scene, state, dt, steps=600):
    model = scene.model
    end, _ = jax.jit(lambda s: rollout(model, s, jnp.asarray(dt), steps, 1))(state)
    e = lambda s: diagnostics.frame(model, s, dt, snapshot=False)
    e1, e0 = e(end), e(state)
    return float(e1["kinetic_energy"] + e1["strain_energy"]) / float(e0["kinetic_energy"])


def test_gershgorin_bound_is_below_the_power_estimate():
    scene, _ = noisy_plate()
    g = pdjax.critical_time_step(scene.model)
    p = pdjax.critical_time_step(scene.model, "power", iterations=2000)
    assert g < p < 1.6 * g  # measured ratio 1.45


@pytest.mark.parametrize("failure", [False, True])
def test_power_estimate_is_the_empirical_limit(failure):
    """Random velocities: bounded energy at 0.98 x the power-iteration limit, blow-up at
    1.03 x (the bisected empirical limit is 0.9998 x the estimate, benchmarks/stability.py)."""
    scene, state = noisy_plate(failure=failure)
    p = pdjax.critical_time_step(scene.model, "power", iterations=2000)
    assert growth(scene, state, 0.98 * p) < 10.0  # bounded (Verlet energy swings near the limit: ~3x)
    g = growth(scene, state, 1.03 * p)
    assert not np.isfinite(g) or g > 1e3


def test_blow_up_stops_the_run_with_a_message():
    """A dt past the limit (forced past the input check) ends in SimulationError, not NaN output."""
    import sys
    scene, _ = noisy_plate()
    sim = sys.modules["pdjax.driver"]
    limit = pdjax.critical_time_step(scene.model, "power", iterations=2000)
    original = sim.resolve_time_step
    sim.resolve_time_step = lambda scene, dt, *args, **kw: dt
    try:
        with pytest.raises(pdjax.SimulationError, match="blow-up|NaN"):
            pdjax.simulate(scene.with_parameters(f0=1e10), t_end=2000 * 1.2 * limit, dt=1.2 * limit,
                           save_every=100 * 1.2 * limit, progress=False)
    finally:
        sim.resolve_time_step = original
