"""Explicit central-difference time stepping in ``lax.scan``, two levels deep.

Velocity-Verlet form of the central difference scheme of the paper (section 6) and of
NLMech, ``rho u_tt = L(u) + b``::

    v_{n+1/2} = v_n + dt/2 a_n
    u_{n+1}   = u_n + dt v_{n+1/2}
    a_{n+1}   = (L(u_{n+1}) + b(t_{n+1})) / rho
    v_{n+1}   = v_{n+1/2} + dt/2 a_{n+1}

NLMech writes the same leapfrog as ``u_{n+1} = u_n + dt v + dt^2 a_n`` with the half-step
velocity ``v = (u_n - u_{n-1}) / dt``; the displacements are identical, and here ``v_n`` is
also available at whole steps for the kinetic energy.  One force evaluation per step.  With failure on,
bonds are tested against ``k S_c`` at ``u_{n+1}`` before its force is computed.

Prescribed velocities are imposed on ``v_{n+1/2}`` and ``v_{n+1}``, prescribed
displacements on ``u_{n+1}`` (``stepper`` overwrites those components; ``loading.py``).
External work uses the trapezoid rule on the power,
``W += dt/2 (P_n + P_{n+1})``, ``P = sum V w . v`` with ``w = b`` on free components and the
reaction ``rho a - L(u)`` on prescribed ones, consistent with the scheme to ``O(dt^2)``.

``rollout`` runs ``n_outer`` blocks of ``n_inner`` steps and calls ``frame(model, state)``
after each block only (jax-cfd ``trajectory(repeated(step, n), m)``); ``checkpoint=True``
wraps the inner block in ``jax.checkpoint`` so that reverse-mode memory is bounded by
one block's carry per saved frame.
"""

from __future__ import annotations

from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp


class State(eqx.Module):
    """Attributes:
        u, v, a: displacement (m), velocity (m/s), acceleration (m/s^2), state shape.
        alive: bond-shaped mask of unbroken bonds, or None when failure is off.
        step: number of steps taken (int32); ``t = step * dt``.
        work: external work done on the body so far (body forces and the reactions of
            prescribed motions), J/m.
        power: the external power at this step, W/m (the trapezoid rule's last term).
        u_lo: Kahan compensation of ``u`` (the low-order bits lost by ``u += dt v``), or None.
    """

    u: jnp.ndarray
    v: jnp.ndarray
    a: jnp.ndarray
    alive: Any
    step: jnp.ndarray
    work: jnp.ndarray
    power: jnp.ndarray
    u_lo: Any = None


def external_power(model, v, a, f, b, material):
    """``P = sum_i V_i w_i . v_i`` with ``w = b`` on free components and the reaction plus
    load ``rho a - L(u)`` on prescribed ones, W/m."""
    w = b
    constrained = model.loading.constrained
    if constrained is not None:
        w = jnp.where(constrained, material.rho * a - f, w)
    return jnp.sum(w * v * model.bonds.node_volume)


def _imposed_acceleration(model, a, t, dt):
    """``a`` with prescribed components set to the rate of their prescribed velocity."""
    load = model.loading
    if not load.prescribed:
        return a
    zero = jnp.zeros_like(a)
    dv = load.impose_velocity(zero, t + 0.5 * dt) - load.impose_velocity(zero, t - 0.5 * dt)
    return jnp.where(load.constrained, dv / dt, a)


def initial_state(model, u0=None, v0=None, material=None, compensated: bool | None = None) -> State:
    """Rest (or the given ``u0``, ``v0`` node arrays, or the scene's initial velocity) at
    ``t = 0``, all bonds intact, prescribed motions imposed.

    ``compensated`` (default: on in float32) keeps a Kahan compensation of ``u``: in float32
    an increment ``dt v`` of 2e-8 m on ``u`` of 1e-4 m keeps only 3 significant digits, and
    over 1e5 steps the lost bits add up to the size of the strains' own displacements."""
    b = model.bonds
    dtype = jnp.asarray(model.material.c).dtype
    zeros = jnp.zeros(b.state_shape, dtype)
    u = zeros if u0 is None else b.to_state(jnp.asarray(u0, dtype))
    if v0 is not None:
        v = b.to_state(jnp.asarray(v0, dtype))
    elif model.initial_velocity is not None:
        v = jnp.asarray(model.initial_velocity, dtype)
    else:
        v = zeros
    alive = _initial_alive(model) if model.failure else None
    if compensated is None:
        compensated = jnp.dtype(dtype) == jnp.float32
    u_lo = jnp.zeros_like(u) if compensated else None
    rest = u0 is None and not model.loading.prescribed  # no displacement: no internal force
    return state_from(model, u, v, alive, material or model.material, u_lo, rest)


#: The intact bonds in the carried form, one compiled program (packing is ~70 small operations).
_initial_alive = eqx.filter_jit(lambda model: model.initial_alive())


@eqx.filter_jit
def state_from(model, u, v, alive, material, u_lo, rest: bool = False):
    """The ``State`` at ``t = 0`` of displacement ``u`` and velocity ``v`` (state layout), the
    prescribed motions imposed and the acceleration from the forces.  ``rest``: ``u`` is zero
    and nothing is prescribed, so the internal force is zero, exactly (every bond's strain is
    0), and its kernel is not compiled (1 s of the SEN's first run on 2 cores)."""
    t = jnp.zeros((), u.dtype)
    u = model.loading.impose_displacement(u, t)
    v = model.loading.impose_velocity(v, t)
    f = jnp.zeros_like(u) if rest else model.internal_force(u, alive, material)
    b = model.body_force(t)
    a = _imposed_acceleration(model, (f + b) / material.rho, t, jnp.asarray(1e-9, u.dtype))
    p = external_power(model, v, a, f, b, material)
    return State(u, v, a, alive, jnp.zeros((), jnp.int32), jnp.zeros((), u.dtype), p, u_lo)


def step(model, state: State, dt, material=None) -> State:
    """One velocity-Verlet step of size ``dt`` (s)."""
    material = material or model.material
    load = model.loading
    dt = jnp.asarray(dt, state.u.dtype)
    n = state.step + 1
    t0, t1 = state.step * dt, n * dt
    v_half = state.v + 0.5 * dt * state.a
    if load.prescribed:
        v_half = load.impose_velocity(v_half, t0 + 0.5 * dt)
    du = dt * v_half
    u_lo = state.u_lo
    if u_lo is None:
        u = state.u + du
    else:  # Kahan summation of u += du
        y = du - u_lo
        u = state.u + y
        u_lo = (u - state.u) - y
    if load.prescribed:
        u = load.impose_displacement(u, t1)
    f, alive = model.force_and_failure(u, state.alive, material)
    b = model.body_force(t1)
    a = (f + b) / material.rho
    v = v_half + 0.5 * dt * a
    if load.prescribed:
        v = load.impose_velocity(v, t1)
        a = _imposed_acceleration(model, a, t1, dt)
    p = external_power(model, v, a, f, b, material)
    work = state.work + 0.5 * dt * (state.power + p)
    return State(u, v, a, alive, n, work, p, u_lo)


def steps(model, state: State, dt, n) -> State:
    """``n`` steps (a traced count: one program for any number of steps, 0 included)."""
    return jax.lax.fori_loop(0, n, lambda _, s: step(model, s, dt), state)


def rollout(model, state: State, dt, n_inner: int, n_outer: int,
            frame: Callable | None = None, material=None, checkpoint: bool = False):
    """``n_outer`` blocks of ``n_inner`` steps; returns ``(state, frames)`` where ``frames``
    stacks ``frame(model, state)`` after each block (None if no ``frame``)."""

    def inner(s, _):
        return step(model, s, dt, material), None

    def block(s):
        return jax.lax.scan(inner, s, None, length=n_inner)[0]

    if checkpoint:
        block = jax.checkpoint(block)

    def outer(s, _):
        s = block(s)
        return s, (frame(model, s) if frame is not None else None)

    return jax.lax.scan(outer, state, None, length=n_outer)
