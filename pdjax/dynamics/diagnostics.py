"""Reduced frames computed at save times only: crack tip, softening zone, energies.

Definitions (paper, sections 2 and 6; docs/model.md):

* softening zone ``SZ(t)``: nodes with at least one bond past the inflection point,
  ``|S| >= S_c(r)`` (broken bonds included);
* failed bonds: bonds that broke irreversibly at ``|S| > k S_c`` (failure on);
* damage: per node, the fraction of its bond weight that is softened or broken;
* the SEN's crack tip ``l(t)`` (``model.line_tip``): the largest x1 over softening-zone
  nodes within ``|x2| < eps`` of the line ``x2 = 0`` (``crack_tip``), and over nodes with a
  softened bond crossing it (``centreline_tip``).  Before any such bond exists the tip is
  the pre-crack tip (``model.crack_origin``).  It is a node coordinate, so it moves in steps
  of ``h``.  Crack tips of any scene (the extreme points of the connected components of the
  softening zone) are found on the host from the softening field (``cracks.py``);
* probes: ``u`` and ``v`` of the node nearest a point; the resultant internal force on a
  region, ``sum V L(u)`` (N/m, the force the rest of the body exerts on it);
* kinetic energy ``K = 1/2 rho sum V |v|^2``; strain energy ``PD^eps(u)`` over live bonds;
  fracture energy: the energy ``coef * c (1 - exp(-k^2/2))`` each broken bond held when it
  broke (``g`` at ``k S_c``); external work ``W`` (stepper);
* energy balance residual ``K + PD + fracture - W`` (zero up to time-discretisation error).

Energies are those of the whole body, also for a mirrored half-domain scene.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..model.energy import energy_from_strain, softened_bonds

#: Node fields a snapshot may hold (``softening`` is in every frame).
SNAPSHOT_FIELDS = ("u", "v", "damage", "softening", "failed")


def damage(bonds, soft):
    """Per state node: the fraction of its bond weight that is softened or broken, in [0, 1]."""
    total = bonds.node_weight(bonds.valid)
    return bonds.node_weight(soft) / jnp.where(total > 0, total, 1.0)


def frame(model, state, dt, snapshot: bool = True, fields=SNAPSHOT_FIELDS) -> dict:
    """Series values (scalars), the softening zone (every frame, for the crack tips found on
    the host) and, with ``snapshot``, the node fields named in ``fields`` (of ``u``, ``v``,
    ``damage``, ``failed``: the failure set ``F(t)``, nodes with a bond broken at
    ``|S| > k S_c``)."""
    bonds, mat = model.bonds, model.material
    S = bonds.bond_strain(state.u)
    alive = model.alive_mask(state.alive)
    soft = softened_bonds(S, bonds, mat, alive)
    soft_node = bonds.node_any(soft)
    strain = energy_from_strain(S, bonds, mat, alive)
    kinetic = 0.5 * mat.rho * jnp.sum(bonds.node_volume * state.v**2)
    failed, fracture = broken_bonds(model, bonds.valid, alive, strain.dtype)
    out = energy_series(model, state, dt, kinetic, strain, fracture, state.work, failed, jnp.sum(soft_node),
                        jnp.all(jnp.isfinite(state.u)) & jnp.all(jnp.isfinite(state.v)))
    out["softening"] = bonds.node_values(soft_node)
    if model.line_tip:
        out["crack_tip"] = jnp.max(jnp.where(soft_node & bonds.near_line, bonds.x1, model.crack_origin))
        out["centreline_tip"] = jnp.max(jnp.where(bonds.node_any(soft & bonds.crossing), bonds.x1,
                                                  model.crack_origin))
    out.update(_probes(model, state))
    if snapshot:
        if "u" in fields:
            out["u"] = bonds.from_state(state.u)
        if "v" in fields:
            out["v"] = bonds.from_state(state.v)
        if "damage" in fields:
            out["damage"] = bonds.node_values(damage(bonds, soft))
        if "failed" in fields:
            failed_node = (bonds.node_any(bonds.valid & ~alive) if alive is not None
                           else jnp.zeros_like(soft_node))
            out["failed"] = bonds.node_values(failed_node)
    return out


def broken_bonds(model, valid, alive, dtype, total=jnp.sum):
    """``(number of broken bonds, the energy they held when they broke)`` over ``valid``
    slots (``total``: the sum, or a sum across shards)."""
    if alive is None:
        return jnp.zeros((), jnp.int32), jnp.zeros((), dtype)
    broken = valid & ~alive
    coef = model.bonds.coef
    return total(jnp.sum(broken)), model.material.c * -jnp.expm1(-0.5 * model.k**2) * total(
        jnp.sum(jnp.where(broken, coef, 0.0)))


def energy_series(model, state, dt, kinetic, strain, fracture, work, failed, softened, finite) -> dict:
    """The series of every frame from the integrated part's sums (a mirrored half reports the
    whole body: ``bonds.energy_scale``)."""
    scale = model.bonds.energy_scale
    strain, kinetic, fracture, work = scale * strain, scale * kinetic, scale * fracture, scale * work
    return {"t": state.step * jnp.asarray(dt, strain.dtype), "step": state.step, "kinetic_energy": kinetic,
            "strain_energy": strain, "fracture_energy": fracture, "external_work": work,
            "energy_residual": kinetic + strain + fracture - work, "failed_bonds": failed,
            "softened_nodes": softened, "finite": finite}


def _probes(model, state) -> dict:
    """Probe values from the node arrays ``(N, 2)`` (layout-independent)."""
    out = {}
    bonds = model.bonds
    kinds = {p.kind for p in model.probes}
    if "point" in kinds:
        u, v = bonds.from_state(state.u), bonds.from_state(state.v)
    if "force" in kinds:  # one force evaluation for all force probes
        f = bonds.from_state(model.internal_force(state.u, state.alive) * bonds.node_volume)
    for probe in model.probes:
        if probe.kind == "point":
            for c in range(u.shape[1]):
                out[f"{probe.name}_u{c + 1}"] = u[probe.index, c]
                out[f"{probe.name}_v{c + 1}"] = v[probe.index, c]
        else:
            for c in range(f.shape[1]):
                out[f"{probe.name}_f{c + 1}"] = jnp.sum(jnp.where(probe.mask, f[:, c], 0.0))
    return out
