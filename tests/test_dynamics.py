"""Time stepping: energy conservation, energy balance under load, compile-once."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pdjax
from conftest import small_sen
from pdjax.dynamics import diagnostics
from pdjax.dynamics.stepper import initial_state, rollout, state_from


def smooth_field(x, amplitude):
    """A smooth displacement with strains ~ amplitude / 0.1 m."""
    ux = amplitude * np.sin(np.pi * x[:, 0] / 0.1) * np.cos(np.pi * x[:, 1] / 0.3)
    uy = amplitude * np.cos(np.pi * x[:, 0] / 0.1) * np.sin(2 * np.pi * x[:, 1] / 0.3)
    return np.stack([ux, uy], axis=1)


def energy_history(scene, u0, dt, n_inner, n_outer):
    model = scene.model
    state = initial_state(model, u0=u0)
    frame = lambda m, s: diagnostics.frame(m, s, dt, snapshot=False)[0]
    run = jax.jit(lambda st: rollout(model, st, dt, n_inner, n_outer, frame))
    _, frames = run(state)
    e0 = float(diagnostics.frame(model, state, dt, False)[0]["strain_energy"])
    total = np.asarray(frames["kinetic_energy"] + frames["strain_energy"])
    return e0, total


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_free_vibration_conserves_energy():
    """No load, no failure, smooth initial strain ~1e-4, 4,000 steps at dt = 0.1 x the
    stable limit (about 2x the paper's dt/limit ratio): the total energy stays within 2e-4
    of its initial value (measured 1.1e-4, an O(dt^2) offset of velocity Verlet) and does
    not drift (last fifth against first fifth of the run: < 1e-5)."""
    scene = small_sen(failure=False).with_parameters(f0=0.0)
    dt = 0.1 * pdjax.critical_time_step(scene.model)
    e0, total = energy_history(scene, smooth_field(scene.positions, 1e-5), dt, 100, 40)
    assert e0 > 0
    rel = total / e0 - 1
    assert np.max(np.abs(rel)) < 2e-4
    assert abs(rel[-8:].mean() - rel[:8].mean()) < 1e-5


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_energy_error_is_second_order_in_dt():
    scene = small_sen(failure=False).with_parameters(f0=0.0)
    dt = 0.4 * pdjax.critical_time_step(scene.model)
    u0 = smooth_field(scene.positions, 1e-5)
    errs = []
    for k in (1, 2):
        e0, total = energy_history(scene, u0, dt / k, 50 * k, 20)
        errs.append(np.max(np.abs(total / e0 - 1)))
    assert 3.0 < errs[0] / errs[1] < 5.0


def test_energy_balance_under_load():
    scene = small_sen(failure=True)
    # saves every 100 steps (the block length other tests compile); the frames at t = 0, 20,
    # 40, 60 us are the ones checked
    res = pdjax.simulate(scene, t_end=60e-6, dt=0.05e-6, save_every=5e-6, progress=False)
    s = {k: np.asarray(v)[::4] for k, v in res.series.items()}
    np.testing.assert_allclose(s["t"], np.arange(4) * 20e-6, rtol=1e-12)
    assert s["external_work"][-1] > 0
    assert np.max(np.abs(s["energy_residual"][1:] / s["external_work"][1:])) < 1e-4


def test_new_constants_and_loads_do_not_recompile():
    compiles = []
    listener = lambda name, *a, **k: compiles.append(name) if "backend_compile" in name else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        scene = small_sen()
        # snapshot fields no other test asks for (the block length is an argument of the
        # program, not part of it), so the first run must compile
        kw = dict(t_end=2.7e-6, dt=0.05e-6, save_every=1.35e-6, progress=False, fields=("failed", "v"))
        # with_parameters' eager arithmetic on the constants may compile tiny ops once per
        # session: done before counting, it is not the simulation recompiling
        other = scene.with_parameters(c=300.0, beta=5e6, f0=2e10)
        start = len(compiles)
        pdjax.simulate(scene, **kw)
        first = len(compiles)
        pdjax.simulate(other, **kw)
        assert len(compiles) == first
        assert first > start
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_stencil_and_padded_runs_agree():
    # 100 steps a save: the block length of other tests' runs of this scene (one compile less)
    kw = dict(t_end=30e-6, dt=0.05e-6, save_every=5e-6, progress=False)
    a = pdjax.simulate(small_sen(), **kw)
    b = pdjax.simulate(small_sen(layout="padded"), **kw)
    ua, ub = a.snapshots["u"][-1], b.snapshots["u"][-1]
    assert np.max(np.abs(ua - ub)) <= 1e-10 * np.max(np.abs(ub))


def test_energy_balance_with_fracture_converges_at_second_order():
    """The balance ``K + PD + fracture - W`` through bond failure, at three time steps.

    Scene: eps = 10 mm, m = 3 (2,700 nodes), f0 = 3e11 Pa/s ramped to 50 us (a traction of
    15 MPa): the plate tears along the inner edge of both load layers (x2 = +-0.14 m), 864
    bonds broken between 40 and 80 us (8 by 60 us), holding 97.2 J/m, 1.7% of the work W = 5,701 J/m.

    Velocity Verlet with the trapezoid rule on the external power is second order, and a bond
    breaks at ``|S| > k S_c`` (k = 10) where its energy has saturated (within exp(-50) of
    ``c (1 - exp(-k^2/2))``, the value the fracture term books), so breaking adds no error of
    its own: the residual is C dt^2 and halving dt divides it by 4.  Measured ratios at
    t = 20, 40, ..., 100 us: 3.995 to 4.002 (dt = 0.8 / 0.4 / 0.2 us, i.e. 0.39 / 0.19 / 0.1
    of the stability limit 2.06 us); the next term of a time-symmetric scheme is O(dt^4),
    1e-3 of the ratio here, so the bound is 4 +- 0.05.  A fracture term that booked the wrong
    energy (or none: the residual would be -97 J/m, 1.7% of W, whatever dt) leaves a part that
    does not shrink with dt and the ratio falls towards 1.  The residual itself is at most
    9.2e-4 of W (t = 20 us, dt = 0.8 us), 1.1e-3 with a 20% margin on the measured value.

    One compile: 25 steps per frame at every dt (dt is an argument of the compiled block).
    """
    scene = pdjax.sen(horizon=0.01, m=3, f0=3e11, ramp_time=50e-6)
    runs = {}
    for dt in (0.8e-6, 0.4e-6, 0.2e-6):
        s = pdjax.simulate(scene, t_end=100e-6, dt=dt, save_every=25 * dt, progress=False).series
        every = round(20e-6 / (25 * dt))  # the frames at t = 0, 20, ..., 100 us
        runs[dt] = {k: np.asarray(v)[::every] for k, v in s.items()}
    coarse, mid, fine = runs.values()
    np.testing.assert_allclose(fine["t"], np.arange(6) * 20e-6, rtol=1e-12)
    for r in runs.values():  # the same bonds break at every dt, from 40 us on
        np.testing.assert_array_equal(r["failed_bonds"][[2, 3, 5]], [0, 8, 864])
        assert r["fracture_energy"][-1] == pytest.approx(97.2154637, rel=1e-8)
        assert r["fracture_energy"][-1] == pytest.approx(0.017 * r["external_work"][-1], rel=0.01)
    W = fine["external_work"][1:]
    res = {dt: r["energy_residual"][1:] for dt, r in runs.items()}
    # the balance as the series states it, from its parts
    np.testing.assert_allclose(fine["kinetic_energy"] + fine["strain_energy"] + fine["fracture_energy"]
                               - fine["external_work"], fine["energy_residual"], rtol=0, atol=1e-12 * W[-1])
    assert np.max(np.abs(res[0.8e-6] / W)) < 1.1e-3
    for big, small in ((0.8e-6, 0.4e-6), (0.4e-6, 0.2e-6)):
        np.testing.assert_allclose(res[big] / res[small], 4.0, atol=0.05)


def test_initial_state_at_rest_is_the_state_with_its_force_evaluated():
    """At rest with nothing prescribed ``initial_state`` skips the force kernel: its state
    equals bit for bit (signs of zeros too) the one whose force was evaluated; with a
    displacement the force is evaluated and the acceleration is not zero."""
    model = small_sen().model
    rest = initial_state(model)
    full = state_from(model, rest.u, rest.v, rest.alive, model.material, rest.u_lo)
    for name in ("u", "v", "a", "power", "work"):
        x, y = np.asarray(getattr(rest, name)), np.asarray(getattr(full, name))
        assert np.array_equal(x, y) and np.array_equal(np.signbit(x), np.signbit(y)), name
    n = len(model.bonds.from_state(rest.u))
    moved = initial_state(model, u0=1e-6 * np.random.default_rng(0).normal(size=(n, 2)))
    assert float(jnp.max(jnp.abs(moved.a))) > 0
