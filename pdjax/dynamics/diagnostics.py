"""Frames: the series and node fields computed at save times, inside the compiled loop.

Definitions (paper, sections 2 and 6; docs/model.md):

* softening zone ``SZ(t)``: nodes with at least one bond past the inflection point,
  ``|S| >= S_c(r)`` (broken bonds included);
* failed bonds: bonds that broke irreversibly at ``|S| > k S_c`` (failure on);
* damage: per node, the fraction of its bond weight that is softened or broken;
* kinetic energy ``K = 1/2 rho sum V |v|^2``; strain energy ``PD^eps(u)`` over live bonds;
  fracture energy: the energy ``coef * c (1 - exp(-k^2/2))`` each broken bond held when it
  broke (``g`` at ``k S_c``); external work ``W`` (stepper);
* energy balance residual ``K + PD + fracture - W`` (zero up to time-discretisation error);
* the probes a scene adds (``probes.py``: points, force resultants, the SEN's crack tip
  along its crack line).

Energies are those of the whole body, also for a mirrored half-domain scene.  One ``frame``
serves one device and a device mesh: the model's ``Domain`` says which arrays a part owns
and how its sums join the others' (``domain.py``).  A kernel may compute the frame's bond
sums in one pass (``ForceKernel.frame_sums``; the fused kernel's ``fused.fused_frame``,
which writes no bond array, a snapshot's damage field included); otherwise the frame takes
the generic path (the bond strains, then ``energy.softened_bonds``).  Both give the same
softened bonds and damage bit for bit; their energy sums differ in order only
(``tests/test_frame_kernel.py``).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..model.dilatation import dilatation, node_volume
from ..model.energy import energy_from_strain, softened_bonds
from .probes import FrameView

#: Node fields a snapshot may hold (``softening`` is in every frame).
SNAPSHOT_FIELDS = ("u", "v", "damage", "softening", "failed")


def damage(bonds, soft_weight):
    """Per state node: the fraction of its bond weight that is softened or broken, in [0, 1],
    from the weight of its softened or broken bonds (``node_weight`` of the softened bonds)."""
    total = bonds.node_weight(bonds.valid)
    return soft_weight / jnp.where(total > 0, total, 1.0)


def frame(model, state, dt, snapshot: bool = True, fields=SNAPSHOT_FIELDS) -> tuple[dict, dict]:
    """``(series, nodes)``: the series (scalars of the whole body) and this part's node
    fields: the softening zone (every frame, for the crack tips found on the host) and, with
    ``snapshot``, the fields named in ``fields`` (of ``u``, ``v``, ``damage``, ``failed``: the
    failure set ``F(t)``, nodes with a bond broken at ``|S| > k S_c``)."""
    bonds, mat, domain = model.bonds, model.material, model.domain
    own = domain.own
    u = domain.extend(state.u)
    masks = [m for p in model.probes for m in p.bond_masks]
    sums = model.kernel.frame_sums(u, bonds, mat, state.alive, masks)  # None: the generic path
    alive = model.alive_mask(state.alive)  # over the part the bonds see (unused ones compile away)
    S = soft = None
    if sums is None:
        S = bonds.bond_strain(u)
        soft = softened_bonds(S, bonds, mat, alive)
        soft_node = own(bonds.node_any(soft), 0)
        own_valid = own(bonds.valid)
        own_alive = None if alive is None else own(alive)
        strain = domain.total(energy_from_strain(own(S), _with_valid(bonds, own_valid), mat, own_alive))
        failed, fracture = broken_bonds(model, own_valid, own_alive, strain.dtype, domain.total)
        soft_any = lambda mask: own(bonds.node_any(soft & mask), 0)
    else:  # the kernel's one pass: the same softened bonds, the sums in another order
        node_total = lambda x: domain.total(jnp.sum(own(x, 0)))
        soft_node = own(sums["soft"], 0)
        strain = node_total(sums["energy"])
        if alive is None:
            failed, fracture = jnp.zeros((), jnp.int32), jnp.zeros((), strain.dtype)
        else:
            failed, fracture = node_total(sums["broken"]), fracture_energy(model, node_total(sums["broken_coef"]))
        soft_any = lambda mask: own(sums["any"][next(i for i, m in enumerate(masks) if m is mask)], 0)
    if mat.model == "state":  # the nonlocal dilatation's energy (over every bond that exists), own nodes'
        theta = own(dilatation(bonds.bond_strain(u) if S is None else S, bonds, mat), 0)
        strain = strain + domain.total(node_volume(bonds) * jnp.sum(mat.dilatation_potential(theta)))
    kinetic = domain.total(0.5 * mat.rho * jnp.sum(bonds.node_volume * state.v**2))
    bad = jnp.sum(~jnp.isfinite(state.u)) + jnp.sum(~jnp.isfinite(state.v))
    series = energy_series(model, state, dt, kinetic, strain, fracture, domain.total(state.work), failed,
                           domain.total(jnp.sum(soft_node)), domain.total(bad) == 0)
    force = lambda: model.internal_force(state.u, state.alive) * bonds.node_volume
    if any(p.needs_force for p in model.probes):  # one force evaluation for all force probes
        f = force()
        force = lambda: f
    view = FrameView(model, state, soft_node, soft_any, force)
    for probe in model.probes:
        series.update(probe.series(view))
    nodes = {"softening": domain.node_output(bonds, soft_node)}
    if snapshot:
        if "u" in fields:
            nodes["u"] = domain.vector_output(bonds, state.u)
        if "v" in fields:
            nodes["v"] = domain.vector_output(bonds, state.v)
        if "damage" in fields:
            soft_weight = bonds.node_weight(soft) if sums is None else sums["soft_weight"]
            nodes["damage"] = domain.node_output(bonds, own(damage(bonds, soft_weight), 0))
        if "failed" in fields:
            failed_node = (own(bonds.node_any(bonds.valid & ~alive), 0) if alive is not None
                           else jnp.zeros_like(soft_node))
            nodes["failed"] = domain.node_output(bonds, failed_node)
    return series, nodes


def _with_valid(bonds, valid):
    """``bonds`` restricted to the own part's slots (the same layout on one device)."""
    if valid is bonds.valid:
        return bonds
    return eqx.tree_at(lambda b: b.valid, bonds, valid)


def broken_bonds(model, valid, alive, dtype, total=lambda x: x):
    """``(number of broken bonds, the energy they held when they broke)`` over ``valid``
    slots (``total``: joins this part's sums with the other parts', ``Domain.total``)."""
    if alive is None:
        return jnp.zeros((), jnp.int32), jnp.zeros((), dtype)
    broken = valid & ~alive
    return total(jnp.sum(broken)), fracture_energy(model, total(jnp.sum(jnp.where(broken, model.bonds.coef, 0.0))))


def fracture_energy(model, broken_coef):
    """The energy broken bonds held when they broke, ``g(k r_c) = c (1 - exp(-k^2/2))`` per
    unit of their summed ``coef``."""
    return model.material.c * -jnp.expm1(-0.5 * model.k**2) * broken_coef


def energy_series(model, state, dt, kinetic, strain, fracture, work, failed, softened, finite) -> dict:
    """The series of every frame from the integrated part's sums (a mirrored half reports the
    whole body: ``bonds.energy_scale``)."""
    scale = model.bonds.energy_scale
    strain, kinetic, fracture, work = scale * strain, scale * kinetic, scale * fracture, scale * work
    return {"t": state.step * jnp.asarray(dt, strain.dtype), "step": state.step, "kinetic_energy": kinetic,
            "strain_energy": strain, "fracture_energy": fracture, "external_work": work,
            "energy_residual": kinetic + strain + fracture - work, "failed_bonds": failed,
            "softened_nodes": softened, "finite": finite}
