"""The nonlocal energy balance of a box: the power the bonds carry across its boundary.

A bond ``(p, q)`` with force density ``t e`` on ``p`` (and ``-t e`` on ``q``) and energy
``w`` changes the box content ``E_B = sum_{i in B} (K_i + W_i)`` (``W_i``: half of the
energy of each of ``i``'s bonds) at the rate

    dE_B/dt = F_B + P_B,   F_B = sum_{p in B, q not in B} 1/2 V t e . (v_p + v_q) - (p <-> q),

``P_B = sum_{i in B} V b_i . v_i`` the body-force power.  Bonds with both ends inside cancel
pairwise, so ``F_B`` is the power carried across the boundary: the nonlocal flux.

Split the bond energy into the elastic part (bonds below the inflection point,
``|S| < S_c``) and the softened part (bonds past it, where the double well stores the
energy of the crack).  Then, for a box fixed in space,

    D_B = F_B + P_B - dE_el,B/dt  =  dE_soft,B/dt,

the energy that goes into softening inside ``B``.  For a box that moves with a crack tip at
speed ``V`` and a field steady in that frame, ``dE_el,B/dt = -V Q_B`` with
``Q_B = dE_el,B/dx_c`` (the box content's rate of change with the box position, the
discrete ``oint e n_1 ds``), so the energy release rate is

    G = (F_B + P_B)/V + Q_B.

``Q_B`` is the central difference of ``E_el,B`` with the box moved by ``+-h``.

Every term is a node field summed over the box (on the bond grid, so the mirror half's ghost
rows count with their mirrored coordinates) and is reported for the whole body (a mirrored
half doubles).  Boxes are squares of side ``2 a`` centred on ``(x_c, y_line)`` holding the
nodes with ``-a < x1 - x_c <= a`` and ``|x2 - y_line| < a``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..model.fused import bond_force_magnitude


def node_fields(model, u, v, t, alive=None, material=None) -> dict:
    """Node fields on the bond grid ``(nx, ny)`` (ghost rows included) of a state ``u, v``
    (m, m/s) at time ``t`` (s): ``flux`` (the bond power leaving each node's bonds, W/m: a
    box sums it to ``F_B``), ``kinetic`` and ``kinetic_rate``, ``elastic`` and
    ``elastic_rate`` (the elastic bonds' energy and its rate, half to each end),
    ``softened`` and ``softened_rate``, ``power`` (``V b . v``); J/m and W/m, half domain.

    The bond arithmetic runs on stacked ``(B, nx, ny)`` arrays (one program for all offsets,
    quick to compile); only the moves of bond values to their second node are per offset."""
    bonds, material = model.bonds, material or model.material
    alive = bonds.valid if alive is None else alive
    V = bonds.node_volume
    dtype = u.dtype
    col = lambda x: jnp.asarray(x, dtype)[:, None, None]
    ex, ey = col([e[0] for e in bonds.units]), col([e[1] for e in bonds.units])
    ir, sr, w = col(bonds.inverse), col(bonds.roots), col(bonds.weights)
    ue, ve = bonds.extend(u), bonds.extend(v)
    uq, vq = jnp.stack(bonds.neighbour_views(ue)), jnp.stack(bonds.neighbour_views(ve))  # (B, 2, nx, ny)
    S = ((uq[:, 0] - ue[0]) * ex + (uq[:, 1] - ue[1]) * ey) * ir
    force = jnp.where(alive, bond_force_magnitude(S, sr, ir, w / V, material), 0.0) * bonds.share * V  # N/m on p
    energy = jnp.where(alive, w * material.g(sr * S), 0.0) * bonds.share
    softened = material.strain_measure(S) >= material.critical_strain(sr)
    carried = 0.5 * force * ((ve[0] + vq[:, 0]) * ex + (ve[1] + vq[:, 1]) * ey)
    rate = force * ((vq[:, 0] - ve[0]) * ex + (vq[:, 1] - ve[1]) * ey)
    per_bond = jnp.stack([carried, jnp.where(softened, 0.0, energy), jnp.where(softened, 0.0, rate),
                          jnp.where(softened, energy, 0.0), jnp.where(softened, rate, 0.0),
                          force * ex, force * ey], axis=1)  # (B, 7, nx, ny)
    first = jnp.sum(per_bond, axis=0)  # at each bond's first node
    second = sum(bonds.shift_back(per_bond[b], b) for b in range(len(bonds.offsets)))  # at its second node
    f = bonds.fold(first[5:] - second[5:]) / V  # L(u), N/m^3: the force of the fused kernel
    body = model.body_force(t)
    pad = lambda x: jnp.pad(x, ((0, 0), (bonds.ghost_rows, 0)))  # state rows -> bond grid
    half = 0.5 * (first + second)
    return {"flux": first[0] - second[0], "elastic": half[1], "elastic_rate": half[2], "softened": half[3],
            "softened_rate": half[4], "kinetic": pad(0.5 * material.rho * V * jnp.sum(v * v, axis=0)),
            "kinetic_rate": pad(V * jnp.sum(v * (f + body), axis=0)),
            "power": pad(V * jnp.sum(v * body, axis=0))}


def grid_coordinates(model, positions):
    """``(x1, x2)`` of the bond grid's cells (ghost rows at their mirrored places), m."""
    bonds = model.bonds
    X = bonds.extend(bonds.to_state(jnp.asarray(positions, bonds.dtype)))
    return X[0], X[1]


def box_mask(x1, x2, center: float, half_width: float, y_line: float = 0.0):
    """Nodes of the square box ``-a < x1 - x_c <= a``, ``|x2 - y_line| < a``."""
    d = x1 - center
    tol = 1e-9 * half_width
    return (d > -half_width + tol) & (d <= half_width + tol) & (jnp.abs(x2 - y_line) < half_width - tol)


@eqx.filter_jit
def box_balance(model, u, v, t, coords, center, half_widths: tuple, y_line: float = 0.0, alive=None) -> dict:
    """The energy balance of squares of half width ``a`` (``half_widths``, m) centred on
    ``(center, y_line)``, whole body, per m of thickness.

    Returns, each of shape ``(len(half_widths),)``: ``flux`` ``F_B`` and ``power`` ``P_B``
    (W/m); ``elastic_rate`` ``dE_el,B/dt`` and ``softened_rate`` ``dE_soft,B/dt`` for the box
    fixed in space (W/m); ``dissipation`` ``F_B + P_B - dE_el,B/dt`` (W/m, equal to
    ``softened_rate``); ``convective`` ``Q_B = dE_el,B/dx_c`` (J/m^2); and the scalars
    ``softened_energy`` (all softened bonds, J/m) and ``elastic_energy`` (K + elastic PD)."""
    fields = node_fields(model, u, v, t, alive)
    x1, x2 = coords
    h = model.bonds.h
    scale = model.bonds.energy_scale
    content = fields["kinetic"] + fields["elastic"]
    out = {k: [] for k in ("flux", "power", "elastic_rate", "softened_rate", "convective")}
    for a in half_widths:
        inside = lambda c: box_mask(x1, x2, c, a, y_line)
        box = inside(center)
        total = lambda name, m=box: scale * jnp.sum(jnp.where(m, fields[name], 0.0))
        out["flux"].append(total("flux"))
        out["power"].append(total("power"))
        out["elastic_rate"].append(total("kinetic_rate") + total("elastic_rate"))
        out["softened_rate"].append(total("softened_rate"))
        ahead = scale * jnp.sum(jnp.where(inside(center + h), content, 0.0))
        behind = scale * jnp.sum(jnp.where(inside(center - h), content, 0.0))
        out["convective"].append((ahead - behind) / (2 * h))
    out = {k: jnp.stack(v) for k, v in out.items()}
    out["dissipation"] = out["flux"] + out["power"] - out["elastic_rate"]
    out["softened_energy"] = scale * jnp.sum(fields["softened"])
    out["elastic_energy"] = scale * jnp.sum(content)
    return out
