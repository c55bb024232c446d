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
nodes with ``-a < x1 - x_c <= a`` and ``|x2 - y_line| < a``; in 3-D a box spans the body's
depth (a square prism along x3) and its terms are W and J instead of W/m and J/m.  The
loops run over the stencil's offsets and the state's components, so one code serves 2-D
and 3-D.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.fused import bond_force_magnitude
from ..model.stencil import project


def node_fields(model, u, v, t, alive=None, material=None, band: tuple | None = None) -> dict:
    """Node fields on the bond grid ``(nx, ny)`` (ghost rows included) of a state ``u, v``
    (m, m/s) at time ``t`` (s): ``flux`` (the bond power leaving each node's bonds, W/m: a
    box sums it to ``F_B``), ``kinetic`` and ``kinetic_rate``, ``elastic`` and
    ``elastic_rate`` (the elastic bonds' energy and its rate, half to each end),
    ``softened`` and ``softened_rate``, ``power`` (``V b . v``); J/m and W/m, half domain.

    As in the fused kernel, each bond is evaluated at both of its nodes (at ``p`` the bonds
    ``p -> p + d`` and ``p - d -> p`` of every offset), so nothing bond-shaped is stored.
    The offsets are a ``lax.fori_loop`` (their constants arrays, the neighbours dynamic
    slices of one padded copy), so the program is compiled for one offset, not unrolled for
    every one: its compile time does not grow with the stencil (8 s for the SEN at m = 4
    unrolled, on 2 cores).

    ``band = (lo, hi)``: only the bond-grid rows ``lo <= j < hi`` (``band_rows``; a mirrored
    half must start at 0, its ghost rows), exact there: their neighbours come from the whole
    grid.  The fields then have ``hi - lo`` rows."""
    bonds, material = model.bonds, material or model.material
    alive = bonds.valid if alive is None else model.alive_mask(alive)
    V = bonds.node_volume
    G = bonds.ghost_rows
    dim = bonds.dim
    lo, hi = (0, bonds.ny) if band is None else band
    if G and lo:
        raise ValueError("a mirrored half's band must start at row 0 (its ghost rows)")
    R = bonds.reach
    ue, ve = bonds.extend(u), bonds.extend(v)
    dtype = ue.dtype
    grid = ue.shape[1:]
    window = (grid[0], hi - lo) + grid[2:]  # the band's cells of the bond grid
    padded = lambda x, axes: jnp.pad(x, [((R, R) if a in axes else (0, 0)) for a in range(x.ndim)])
    spatial = lambda x: range(x.ndim - dim, x.ndim)
    share = bonds.share
    wide = tuple(a for a in spatial(share) if share.shape[a] > 1)  # share is constant along the others
    fields_p, alive_p = padded(jnp.concatenate([ue, ve]), spatial(ue)), padded(alive, spatial(alive))
    share_p = padded(share, wide)

    def view(x, b, d, axes, shape):
        """``x`` (padded along ``axes``) at ``p + d`` over the band's cells; slot ``b`` of a
        bond array (``b`` None: every leading slice)."""
        lead = x.ndim - dim
        start = [0] * lead if b is None else [b] + [0] * (lead - 1)
        for a in range(dim):
            shift = R + d[a] if lead + a in axes else 0
            start.append(shift + (lo if a == 1 else 0))
        size = (x.shape[:lead] if b is None else (1,) + x.shape[1:lead]) + \
            tuple(w if lead + a in axes else 1 for a, w in enumerate(shape))
        out = jax.lax.dynamic_slice(x, [jnp.asarray(i, jnp.int32) for i in start], size)
        return out if b is None else out[0]

    at = lambda d: view(fields_p, None, d, spatial(fields_p), window)
    at_alive = lambda b, d: view(alive_p, b, d, spatial(alive_p), window)
    share_at = lambda b, d: view(share_p, b, d, wide, window)
    # the per-offset constants, indexed by the loop's offset
    offsets = jnp.asarray(np.asarray(bonds.offsets, np.int32))
    unit, inv_r, sqrt_r, weight = (jnp.asarray(np.asarray(x, float), dtype) for x in
                                   (bonds.offset_unit, bonds.offset_inv_r, bonds.offset_sqrt_r, bonds.offset_weight))
    here = (0,) * dim
    fields0 = at(here)
    u0, v0 = fields0[:dim], fields0[dim:]
    # per node: flux (bonds leaving minus arriving), the four energy terms (half of each bond
    # to each end) and the force components (leaving minus arriving)
    sign = (1.0, 0.5, 0.5, 0.5, 0.5) + (1.0,) * dim

    def offset(b, acc):
        d, e, ir, sr, w = offsets[b], unit[b], inv_r[b], sqrt_r[b], weight[b]
        for start in (True, False):  # the bond p -> p + d, then p - d -> p
            other = at(d) if start else at(-d)
            (up, vp), (uq, vq) = ((u0, v0), (other[:dim], other[dim:])) if start else \
                ((other[:dim], other[dim:]), (u0, v0))
            live = at_alive(b, here if start else -d)
            part = share_at(b, here if start else -d)
            S = project(uq, up, e) * ir
            force = jnp.where(live, bond_force_magnitude(S, sr, ir, w, material), 0.0) * part  # N/m on p
            energy = jnp.where(live, w * material.g(sr * S), 0.0) * part
            softened = material.strain_measure(S) >= material.critical_strain(sr)
            carried = 0.5 * force * _along(vp, vq, e)
            rate = force * project(vq, vp, e)
            values = (carried, jnp.where(softened, 0.0, energy), jnp.where(softened, 0.0, rate),
                      jnp.where(softened, energy, 0.0), jnp.where(softened, rate, 0.0)) + \
                tuple(force * e[c] for c in range(dim))
            acc = [a + (c if start or k in (1, 2, 3, 4) else -c) * f
                   for k, (a, c, f) in enumerate(zip(acc, sign, values))]
        return acc

    acc = jax.lax.fori_loop(0, len(bonds.offsets), offset, [jnp.zeros(window, dtype) for _ in sign])
    flux, elastic, elastic_rate, softened, softened_rate, *force = acc
    f = bonds.fold(jnp.stack(force)) / V  # L(u), N/m^3
    rows = slice(max(lo - G, 0), hi - G)  # the band's state rows
    state_rows = lambda x: x[:, :, rows]
    body, v = state_rows(model.body_force(t)), state_rows(v)
    pad = lambda x: jnp.pad(x, ((0, 0), (G, 0)) + ((0, 0),) * (dim - 2))  # state rows -> bond grid
    return {"flux": flux, "elastic": elastic, "elastic_rate": elastic_rate, "softened": softened,
            "softened_rate": softened_rate, "kinetic": pad(0.5 * material.rho * V * jnp.sum(v * v, axis=0)),
            "kinetic_rate": pad(V * jnp.sum(v * (f + body), axis=0)),
            "power": pad(V * jnp.sum(v * body, axis=0))}


def _along(a, b, e):
    """``(a + b) . e`` over the components (the leading axis), summed in order."""
    out = (a[0] + b[0]) * e[0]
    for c in range(1, len(e)):
        out = out + (a[c] + b[c]) * e[c]
    return out


def band_rows(model, coords, y_line: float, half_height: float) -> tuple:
    """``(lo, hi)``: the bond-grid rows within ``half_height`` (m) of the line (plane in 3-D)
    ``x2 = y_line`` (from row 0 for a mirrored half), for ``node_fields(..., band=)``."""
    x2 = np.asarray(coords[1])[(0, slice(None)) + (0,) * (coords[1].ndim - 2)]
    near = np.nonzero(np.abs(x2 - y_line) < half_height)[0]
    if not len(near):
        raise ValueError(f"no grid row within {half_height} m of x2 = {y_line} m")
    lo = 0 if model.bonds.ghost_rows else int(near[0])
    return lo, int(near[-1]) + 1


def grid_coordinates(model, positions):
    """``(x1, x2)`` of the bond grid's cells (ghost rows at their mirrored places), m; node
    arrays of the bond grid, in 2-D and 3-D."""
    bonds = model.bonds
    X = bonds.extend(bonds.to_state(jnp.asarray(positions, bonds.dtype)))
    return X[0], X[1]


def box_mask(x1, x2, center: float, half_width: float, y_line: float = 0.0):
    """Nodes of the square box ``-a < x1 - x_c <= a``, ``|x2 - y_line| < a``."""
    d = x1 - center
    # the SEN's boxes have their edges on node columns (tip and sides multiples of h/2): a
    # tolerance well above the round-off of x1 - x_c (float32: ~1e-8 m at 0.1 m) decides
    # those nodes the same way at every box position, or Q_B's central difference counts a
    # column more on one side
    tol = 1e-4 * half_width
    return (d > -half_width + tol) & (d <= half_width + tol) & (jnp.abs(x2 - y_line) < half_width - tol)


@eqx.filter_jit
def box_balance(model, u, v, t, coords, center, half_widths: tuple, y_line: float = 0.0, alive=None,
                band: tuple | None = None) -> dict:
    """The energy balance of squares of half width ``a`` (``half_widths``, m) centred on
    ``(center, y_line)``, whole body, per m of thickness.

    Returns, each of shape ``(len(half_widths),)``: ``flux`` ``F_B`` and ``power`` ``P_B``
    (W/m); ``elastic_rate`` ``dE_el,B/dt`` and ``softened_rate`` ``dE_soft,B/dt`` for the box
    fixed in space (W/m); ``dissipation`` ``F_B + P_B - dE_el,B/dt`` (W/m, equal to
    ``softened_rate``); ``convective`` ``Q_B = dE_el,B/dx_c`` (J/m^2); and the scalars
    ``softened_energy`` (all softened bonds, J/m) and ``elastic_energy`` (K + elastic PD).
    With ``band`` (``band_rows``, holding every box) only those rows are evaluated, and the
    two totals are the band's."""
    fields = node_fields(model, u, v, t, alive, band=band)
    x1, x2 = coords if band is None else (c[:, band[0]:band[1]] for c in coords)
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
