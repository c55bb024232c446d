"""Sharded stepping: the whole time loop inside one ``jax.shard_map``.

Per step, each shard sends its ``R`` edge columns of ``u`` to its two neighbours
(``lax.ppermute``, ``ShardDomain.extend``), evaluates the fused kernel on its extended
block and advances its own nodes with ``stepper.step`` unchanged (the state-based model
exchanges a second halo, of its dilatation's node term, between its two passes:
``dilatation.py``).  External work and power
are kept as per-shard partial sums (the trapezoid rule is linear in the power), so a step
needs no reduction at all; the saved frames reduce across shards (``psum``, ``pmax``) and
return node fields as per-shard blocks.  Nothing in the compiled program gathers a field.

``advance`` is the jitted save interval (``simulate``'s ``_advance``); ``rollout`` is
``stepper.rollout`` across shards, differentiable (``jax.grad`` through ``shard_map``);
``force`` is the sharded force alone (tests, benchmarks).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..dynamics import diagnostics
from ..dynamics.diagnostics import frame
from ..dynamics.stepper import State, state_from, steps, rollout as _rollout
from .domain import AXIS, NODES, REPLICATED, STATE, ShardPlan


def _local(state: State) -> State:
    """Inside ``shard_map``: the per-shard partial sums as scalars."""
    return eqx.tree_at(lambda s: (s.work, s.power), state, (state.work[0], state.power[0]))


def _global(state: State) -> State:
    return eqx.tree_at(lambda s: (s.work, s.power), state, (state.work[None], state.power[None]))


def _sharded(plan: ShardPlan, fn, model, state, out_specs, *extra):
    specs = (plan.model_specs(model), plan.state_specs(state)) + (REPLICATED,) * len(extra)
    return jax.shard_map(fn, mesh=plan.mesh, in_specs=specs, out_specs=out_specs)(model, state, *extra)


@eqx.filter_jit
def _advance(plan, model, state, dt, n_steps, snapshot: bool, fields: tuple):
    """``n_steps`` steps (a traced count: one program for every block length of a run with
    these fields, the first frame's 0 steps included), then the frame."""
    def local(model, state, dt, n):
        s = steps(model, _local(state), dt, n)
        series, nodes = frame(model, s, dt, snapshot, fields)
        return _global(s), series, nodes
    return _sharded(plan, local, model, state, (plan.state_specs(state), REPLICATED, NODES), dt, n_steps)


def advance(plan: ShardPlan, state: State, dt, n_steps: int, snapshot: bool = True,
            fields: tuple = diagnostics.SNAPSHOT_FIELDS, model=None):
    """``n_steps`` steps then one frame: ``(state, series, node_fields)`` (sharded arrays)."""
    return _advance(_Static(plan), plan.model if model is None else model, state, dt,
                    jnp.asarray(n_steps, jnp.int32), snapshot, tuple(fields))


def first_frame(plan: ShardPlan, state: State, dt, fields=diagnostics.SNAPSHOT_FIELDS, model=None):
    """The frame of ``state`` itself: ``(series, node_fields)`` (``advance`` by 0 steps)."""
    return advance(plan, state, dt, 0, True, fields, model)[1:]


@eqx.filter_jit
def _init(plan, model, state, material):
    def local(model, state, material):
        s = _local(state)
        return _global(state_from(model, s.u, s.v, s.alive, material, s.u_lo, not model.loading.prescribed))  # u = 0
    return _sharded(plan, local, model, state, plan.state_specs(state), material)


def initial_state(plan: ShardPlan, model=None, compensated: bool | None = None) -> State:
    """Rest (or the scene's initial velocity) at ``t = 0``, sharded; as ``stepper.initial_state``."""
    model = plan.model if model is None else model
    dtype = jnp.asarray(plan.global_model.material.c).dtype
    shape = plan.state_shape
    zeros = plan.put(jnp.zeros(shape, dtype), STATE)
    v = model.initial_velocity if model.initial_velocity is not None else zeros
    alive = model.initial_alive()
    if compensated is None:
        compensated = jnp.dtype(dtype) == jnp.float32
    zero_n = plan.put(jnp.zeros(plan.n, dtype), jax.sharding.PartitionSpec(AXIS))
    state = State(zeros, v, zeros, alive, plan.put(jnp.zeros((), jnp.int32), REPLICATED), zero_n, zero_n,
                  zeros if compensated else None)
    return _init(_Static(plan), model, state, model.material)


@eqx.filter_jit
def _roll(plan, model, state, material, dt, n_inner: int, n_outer: int, checkpoint: bool, series: bool):
    def local(model, state, material, dt):
        frame_fn = (lambda m, s: frame(m, s, dt, False)[0]) if series else None
        s, out = _rollout(model, _local(state), dt, n_inner, n_outer, frame_fn, material, checkpoint)
        return _global(s), out
    return _sharded(plan, local, model, state, (plan.state_specs(state), REPLICATED), material, dt)


def rollout(plan: ShardPlan, state: State, dt, n_inner: int, n_outer: int, model=None, material=None,
            checkpoint: bool = False, series: bool = True):
    """``stepper.rollout`` across shards: ``(state, series)``, ``series`` stacking the
    sharded frame's scalars after each block (None with ``series=False``).  Differentiable in ``model``'s and
    ``material``'s leaves (``jax.grad`` through ``shard_map``: the halo ``ppermute``s
    transpose to the reverse exchange, replicated parameters' cotangents are summed)."""
    model = plan.model if model is None else model
    material = model.material if material is None else material
    dt = jnp.asarray(dt, jnp.asarray(material.c).dtype)
    return _roll(_Static(plan), model, state, material, dt, n_inner, n_outer, checkpoint, series)


@eqx.filter_jit
def _force(plan, model, u, alive):
    def local(model, u, alive):
        return model.internal_force(u, alive)
    return jax.shard_map(local, mesh=plan.mesh, in_specs=(plan.model_specs(model), STATE, STATE),
                         out_specs=STATE)(model, u, alive)


def force(plan: ShardPlan, u, alive=None, model=None):
    """The sharded force ``L(u)`` (own-block layout) of a sharded ``u``, with bonds ``alive``
    (extended-block layout) or all of them."""
    model = plan.model if model is None else model
    return _force(_Static(plan), model, u, model.bonds.valid if alive is None else alive)


class _Static:
    """A plan as a static (hashable) jit argument: only its mesh and sizes shape the program."""

    def __init__(self, plan: ShardPlan):
        self.plan = plan
        self.key = (plan.mesh, plan.n, plan.nb, plan.R, plan.state_shape)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Static) and self.key == other.key

    def __getattr__(self, name):
        return getattr(self.plan, name)
