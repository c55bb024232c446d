"""Explicit central-difference time stepping in ``lax.scan``, two levels deep.

Velocity-Verlet form of the central difference scheme of the paper (section 8) and of
NLMech, ``rho u_tt = L(u) + b``::

    v_{n+1/2} = v_n + dt/2 a_n
    u_{n+1}   = u_n + dt v_{n+1/2}
    a_{n+1}   = (L(u_{n+1}) + b(t_{n+1})) / rho
    v_{n+1}   = v_{n+1/2} + dt/2 a_{n+1}

NLMech writes the same leapfrog as ``u_{n+1} = u_n + dt v + dt^2 a_n`` with the half-step
velocity ``v = (u_n - u_{n-1}) / dt``; the displacements are identical, and here ``v_n`` is
also available at whole steps for the kinetic energy.  One force evaluation per step.  With failure on,
bonds are tested against ``k S_c`` at ``u_{n+1}`` before its force is computed.

External work uses the trapezoid rule on the power,
``W += dt/2 (P_n + P_{n+1})``, ``P = sum b . v V``, consistent with the scheme to
``O(dt^2)``.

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

from .energy import surviving_bonds
from .fused import fused_force


class State(eqx.Module):
    """Attributes:
        u, v, a: displacement (m), velocity (m/s), acceleration (m/s^2), state shape.
        alive: bond-shaped mask of unbroken bonds, or None when failure is off.
        step: number of steps taken (int32); ``t = step * dt``.
        work: external work done by the body force so far, J/m.
        u_lo: Kahan compensation of ``u`` (the low-order bits lost by ``u += dt v``), or None.
    """

    u: jnp.ndarray
    v: jnp.ndarray
    a: jnp.ndarray
    alive: Any
    step: jnp.ndarray
    work: jnp.ndarray
    u_lo: Any = None


def acceleration(model, u, alive, t, material=None):
    material = material or model.material
    f = model.internal_force(u, alive, material)
    return (f + model.loading.body_force(t)) / material.rho


def power(model, v, t):
    """``P = sum_i b(x_i, t) . v_i V_i``, W/m."""
    load = model.loading
    return load.f0 * load.ramp(t) * jnp.sum(load.profile * v * model.bonds.node_volume)


def initial_state(model, u0=None, v0=None, material=None, compensated: bool | None = None) -> State:
    """Rest (or the given ``u0``, ``v0`` node arrays) at ``t = 0``, all bonds intact.

    ``compensated`` (default: on in float32) keeps a Kahan compensation of ``u``: in float32
    an increment ``dt v`` of 2e-8 m on ``u`` of 1e-4 m keeps only 3 significant digits, and
    over 1e5 steps the lost bits add up to the size of the strains' own displacements."""
    b = model.bonds
    dtype = jnp.asarray(model.material.c).dtype
    zeros = jnp.zeros(b.state_shape, dtype)
    u = zeros if u0 is None else b.to_state(jnp.asarray(u0, dtype))
    v = zeros if v0 is None else b.to_state(jnp.asarray(v0, dtype))
    alive = b.valid if model.failure else None
    a = _initial_acceleration(model, u, alive, material or model.material)
    if compensated is None:
        compensated = jnp.dtype(dtype) == jnp.float32
    u_lo = jnp.zeros_like(u) if compensated else None
    return State(u, v, a, alive, jnp.zeros((), jnp.int32), jnp.zeros((), dtype), u_lo)


@eqx.filter_jit
def _initial_acceleration(model, u, alive, material):
    return acceleration(model, u, alive, jnp.zeros((), u.dtype), material)


def step(model, state: State, dt, material=None) -> State:
    """One velocity-Verlet step of size ``dt`` (s)."""
    material = material or model.material
    dt = jnp.asarray(dt, state.u.dtype)
    v_half = state.v + 0.5 * dt * state.a
    du = dt * v_half
    u_lo = state.u_lo
    if u_lo is None:
        u = state.u + du
    else:  # Kahan summation of u += du
        y = du - u_lo
        u = state.u + y
        u_lo = (u - state.u) - y
    n = state.step + 1
    t0, t1 = state.step * dt, n * dt
    alive = state.alive
    if model.failure and model.kernel == "fused":
        f, alive = fused_force(u, model.bonds, material, alive, k=model.k)
        a = (f + model.loading.body_force(t1)) / material.rho
    else:
        if model.failure:
            S = model.bonds.bond_strain(u)
            alive = surviving_bonds(S, model.bonds, material, alive, model.k)
        a = acceleration(model, u, alive, t1, material)
    v = v_half + 0.5 * dt * a
    work = state.work + 0.5 * dt * (power(model, state.v, t0) + power(model, v, t1))
    return State(u, v, a, alive, n, work, u_lo)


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
