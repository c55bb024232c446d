"""Sharded stepping: the whole time loop inside one ``jax.shard_map``.

Per step, each shard sends its ``R`` edge columns of ``u`` to its two neighbours
(``lax.ppermute``, ``ShardModel.exchange``), evaluates the fused kernel on its extended
block and advances its own nodes with ``stepper.step`` unchanged.  External work and power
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
from ..dynamics.stepper import State, state_from, rollout as _rollout
from ..model.energy import energy_from_strain, softened_bonds
from .domain import AXIS, NODES, REPLICATED, STATE, ShardPlan

SERIES_FIELDS = ("t", "step", "kinetic_energy", "strain_energy", "fracture_energy", "external_work",
                 "energy_residual", "failed_bonds", "softened_nodes", "finite")


def _local(state: State) -> State:
    """Inside ``shard_map``: the per-shard partial sums as scalars."""
    return eqx.tree_at(lambda s: (s.work, s.power), state, (state.work[0], state.power[0]))


def _global(state: State) -> State:
    return eqx.tree_at(lambda s: (s.work, s.power), state, (state.work[None], state.power[None]))


def frame(model, state: State, dt, snapshot: bool = True, fields=diagnostics.SNAPSHOT_FIELDS):
    """``diagnostics.frame`` across shards (inside ``shard_map``): ``(series, node_fields)``.

    ``series`` are the whole body's values, reduced with ``psum``/``pmax``; ``node_fields``
    are this shard's own-block node fields ``(nb, ny, ...)`` (``softening`` always, the
    snapshot ``fields`` with ``snapshot``; ``u``, ``v`` component-last)."""
    bonds, mat = model.bonds, model.material
    own = model.own
    psum = lambda x: jax.lax.psum(x, AXIS)
    S = bonds.bond_strain(model.exchange(state.u))
    alive_ext = model.alive_mask(state.alive)
    soft = softened_bonds(S, bonds, mat, alive_ext)
    soft_node = own(bonds.node_any(soft), 0)
    own_bonds = eqx.tree_at(lambda b: b.valid, bonds, own(bonds.valid))
    alive = None if alive_ext is None else own(alive_ext)
    strain = psum(energy_from_strain(own(S), own_bonds, mat, alive))
    kinetic = psum(0.5 * mat.rho * jnp.sum(bonds.node_volume * state.v**2))
    failed, fracture = diagnostics.broken_bonds(model, own_bonds.valid, alive, strain.dtype, psum)
    bad = jnp.sum(~jnp.isfinite(state.u)) + jnp.sum(~jnp.isfinite(state.v))
    series = diagnostics.energy_series(model, state, dt, kinetic, strain, fracture, psum(state.work), failed,
                                       psum(jnp.sum(soft_node)), psum(bad) == 0)
    if model.line_tip:
        pmax = lambda x: jax.lax.pmax(x, AXIS)
        series["crack_tip"] = pmax(jnp.max(jnp.where(soft_node & bonds.near_line, bonds.x1, model.crack_origin)))
        crossing = own(bonds.node_any(soft & bonds.crossing), 0)
        series["centreline_tip"] = pmax(jnp.max(jnp.where(crossing, bonds.x1, model.crack_origin)))
    series.update(_probes(model, state))
    nodes = {"softening": soft_node}
    if snapshot:
        if "u" in fields:
            nodes["u"] = jnp.moveaxis(state.u, 0, -1)
        if "v" in fields:
            nodes["v"] = jnp.moveaxis(state.v, 0, -1)
        if "damage" in fields:
            nodes["damage"] = own(diagnostics.damage(bonds, soft), 0)
        if "failed" in fields:
            nodes["failed"] = (own(bonds.node_any(bonds.valid & ~alive_ext), 0) if alive_ext is not None
                               else jnp.zeros_like(soft_node))
    return series, nodes


def _probes(model, state) -> dict:
    out = {}
    if not model.probes:
        return out
    psum = lambda x: jax.lax.psum(x, AXIS)
    f = None
    if any(p.kind == "force" for p in model.probes):
        f = model.internal_force(state.u, state.alive) * model.bonds.node_volume
    for probe, mask in zip(model.probes, model.probe_masks):
        pick = lambda x: psum(jnp.sum(jnp.where(mask, x, 0.0)))
        for c in range(2):
            if probe.kind == "point":
                out[f"{probe.name}_u{c + 1}"] = pick(state.u[c])
                out[f"{probe.name}_v{c + 1}"] = pick(state.v[c])
            else:
                out[f"{probe.name}_f{c + 1}"] = pick(f[c])
    return out


def _sharded(plan: ShardPlan, fn, model, state, out_specs, *extra):
    specs = (plan.model_specs(model), plan.state_specs(state)) + (REPLICATED,) * len(extra)
    return jax.shard_map(fn, mesh=plan.mesh, in_specs=specs, out_specs=out_specs)(model, state, *extra)


@eqx.filter_jit
def _advance(plan, model, state, dt, n_steps: int, snapshot: bool, fields: tuple):
    def local(model, state, dt):
        frame_fn = lambda m, s: frame(m, s, dt, snapshot, fields)
        s, (series, nodes) = _rollout(model, _local(state), dt, n_steps, 1, frame_fn)
        take = lambda tree: jax.tree_util.tree_map(lambda x: x[0], tree)
        return _global(s), take(series), take(nodes)
    return _sharded(plan, local, model, state, (plan.state_specs(state), REPLICATED, NODES), dt)


def advance(plan: ShardPlan, state: State, dt, n_steps: int, snapshot: bool = True,
            fields: tuple = diagnostics.SNAPSHOT_FIELDS, model=None):
    """``n_steps`` steps then one frame: ``(state, series, node_fields)`` (sharded arrays)."""
    return _advance(_Static(plan), plan.model if model is None else model, state, dt, n_steps, snapshot,
                    tuple(fields))


@eqx.filter_jit
def _first(plan, model, state, dt, fields: tuple):
    def local(model, state, dt):
        return frame(model, _local(state), dt, True, fields)
    return _sharded(plan, local, model, state, (REPLICATED, NODES), dt)


def first_frame(plan: ShardPlan, state: State, dt, fields=diagnostics.SNAPSHOT_FIELDS, model=None):
    """The frame of ``state`` itself: ``(series, node_fields)``."""
    return _first(_Static(plan), plan.model if model is None else model, state, dt, tuple(fields))


@eqx.filter_jit
def _init(plan, model, state, material):
    def local(model, state, material):
        s = _local(state)
        return _global(state_from(model, s.u, s.v, s.alive, material, s.u_lo))
    return _sharded(plan, local, model, state, plan.state_specs(state), material)


def initial_state(plan: ShardPlan, model=None, compensated: bool | None = None) -> State:
    """Rest (or the scene's initial velocity) at ``t = 0``, sharded; as ``stepper.initial_state``."""
    model = plan.model if model is None else model
    dtype = jnp.asarray(plan.global_model.material.c).dtype
    shape = (2, plan.padded, plan.ny_state)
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
        self.key = (plan.mesh, plan.n, plan.nb, plan.R, plan.nx, plan.ny_state)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Static) and self.key == other.key

    def __getattr__(self, name):
        return getattr(self.plan, name)
