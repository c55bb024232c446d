"""Reduced frames computed at save times only: crack tip, softening zone, energies.

Definitions (paper, sections 2 and 8; NOTES.md):

* softening zone ``SZ(t)``: nodes with at least one bond past the inflection point,
  ``|S| >= S_c(r)`` (broken bonds included);
* failed bonds: bonds that broke irreversibly at ``|S| > k S_c`` (failure on);
* crack tip ``l(t)``: the largest x1 over nodes that have a softened bond crossing the
  line ``x2 = 0``; such nodes lie within ``|x2| < eps`` of it.  Before any such bond
  exists the tip is the pre-crack tip (``model.crack_origin``).  The crack tip is a node
  coordinate, so it moves in steps of ``h``;
* kinetic energy ``K = 1/2 rho sum V |v|^2``; strain energy ``PD^eps(u)`` over live bonds;
  fracture energy: the energy ``coef * c (1 - exp(-k^2/2))`` each broken bond held when it
  broke (``g`` at ``k S_c``); external work ``W`` (stepper);
* energy balance residual ``K + PD + fracture - W`` (zero up to time-discretisation error).

Energies are those of the whole body, also for a mirrored half-domain scene.
"""

from __future__ import annotations

import jax.numpy as jnp

from .energy import energy_from_strain, softened_bonds


def frame(model, state, dt, snapshot: bool = True) -> dict:
    """Series values (scalars) and, with ``snapshot``, node fields ``u``, ``v``, ``softening``
    and ``failed`` (the failure set ``F(t)``: nodes with a bond broken at ``|S| > k S_c``)."""
    bonds, mat = model.bonds, model.material
    S = bonds.bond_strain(state.u)
    soft = softened_bonds(S, bonds, mat, state.alive)
    soft_node = bonds.node_any(soft)
    tip = jnp.max(jnp.where(soft_node & bonds.near_line, bonds.x1, model.crack_origin))
    line_tip = jnp.max(jnp.where(bonds.node_any(soft & bonds.crossing), bonds.x1, model.crack_origin))
    strain = energy_from_strain(S, bonds, mat, state.alive)
    kinetic = 0.5 * mat.rho * jnp.sum(bonds.node_volume * state.v**2)
    if state.alive is not None:
        broken = bonds.valid & ~state.alive
        failed = jnp.sum(broken)
        fracture = mat.c * -jnp.expm1(-0.5 * model.k**2) * jnp.sum(jnp.where(broken, bonds.coef, 0.0))
    else:
        failed = jnp.zeros((), jnp.int32)
        fracture = jnp.zeros((), strain.dtype)
    scale = bonds.energy_scale  # a mirrored half reports the whole body
    strain, kinetic, fracture = scale * strain, scale * kinetic, scale * fracture
    work = scale * state.work
    out = {
        "t": state.step * jnp.asarray(dt, strain.dtype),
        "step": state.step,
        "crack_tip": tip,
        "centreline_tip": line_tip,
        "kinetic_energy": kinetic,
        "strain_energy": strain,
        "fracture_energy": fracture,
        "external_work": work,
        "energy_residual": kinetic + strain + fracture - work,
        "failed_bonds": failed,
        "softened_nodes": jnp.sum(soft_node),
        "finite": jnp.all(jnp.isfinite(state.u)) & jnp.all(jnp.isfinite(state.v)),
    }
    if snapshot:
        out["u"] = bonds.from_state(state.u)
        out["v"] = bonds.from_state(state.v)
        out["softening"] = bonds.node_values(soft_node)
        failed_node = bonds.node_any(bonds.valid & ~state.alive) if state.alive is not None else jnp.zeros_like(soft_node)
        out["failed"] = bonds.node_values(failed_node)
    return out
