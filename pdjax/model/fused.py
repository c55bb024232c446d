"""The fused force kernel for grid-stencil bonds: one pass over memory per step.

Every bond is evaluated at both of its nodes, so that each node's force is a sum over its
own stencil and nothing bond-shaped is written but the failure mask::

    f(p) = sum_b e_b [t_b(p) - t_b(p - d_b)],
    t_b(p) = 2 J/(eps^3 pi) h^4 Vbar_b * sqrt(r_b) g'(sqrt(r_b) S_b(p)) / (r_b V).

``t_b(p - d_b)`` is recomputed at ``p`` from ``u(p)`` and ``u(p - d_b)`` rather than stored
and shifted: twice the arithmetic, but the whole step becomes one XLA loop fusion whose
working set is a few grid rows, so its rate does not fall when the grid leaves the cache
(``benchmarks/throughput.py``; the stored-and-shifted form ran one fusion per offset and lost
two thirds of its rate at 0.625 mm).  With the per-offset constants folded in, a bond costs
``z = du . a_b``, one ``exp`` and the accumulation (``Material.well_slope``).

The failure mask travels packed (``StencilBonds.pack``), one bit per bond; a mask given as a
boolean ``(B, nx, ny)`` array is packed on entry and returned unpacked.  The result equals
``energy.internal_force`` (``-grad PD / V``) to round-off; ``tests/test_energy.py`` pins it.
"""

from __future__ import annotations

import jax.numpy as jnp


def bond_force_magnitude(S, sqrt_r, inv_r, weight, material):
    """``d(weight g(sqrt(r) S))/dS / r``: the bond force magnitude per unit node volume
    times the node volume."""
    return weight * sqrt_r * inv_r * material.dg(sqrt_r * S)


def _offset_constants(bonds, material):
    """Per offset ``(dx, dy, a_x, a_y, c_x, c_y)``: ``z = sqrt(beta) sqrt(r) S = du . a`` and
    the force on ``p`` is ``c * well_slope(z)``."""
    root_beta = jnp.sqrt(material.beta)
    scale = 2.0 * material.c * root_beta / bonds.node_volume
    out = []
    for (dx, dy), (ex, ey), ir, sr, w in zip(bonds.offsets, bonds.units, bonds.inverse, bonds.roots, bonds.weights):
        a = sr * ir * root_beta
        c = (w * sr * ir) * scale
        out.append((dx, dy, ex * a, ey * a, c * ex, c * ey))
    return out


def fused_force(u, bonds, material, alive=None, k: float | None = None, breakable=None):
    """``L(u)`` (2, nx, ny) in N/m^3 for a ``StencilBonds`` layout (mirrored or not).

    ``alive`` is a packed ``(W, nx, ny)`` uint32 mask or a boolean ``(B, nx, ny)`` one
    (default: every valid bond).  With ``k``, also applies irreversible failure in the same
    pass, exactly as ``energy.surviving_bonds`` (``alive &= |S| <= k S_c``, bonds outside
    ``breakable`` exempt) before the force, and returns ``(force, alive)`` with ``alive`` in
    the form it was given."""
    boolean = alive is None or alive.dtype == jnp.bool_
    words = bonds.pack(bonds.valid if alive is None else alive) if boolean else alive
    fixed = None
    if k is not None and breakable is not None:
        fixed = bonds.pack(~breakable) if breakable.dtype == jnp.bool_ else breakable
    ue = bonds.extend(u)
    at, at_word = bonds.padded_views(ue), bonds.padded_views(words)
    at_fixed = None if fixed is None else bonds.padded_views(fixed)

    fx = jnp.zeros_like(ue[0])
    fy = jnp.zeros_like(ue[1])
    new = [jnp.zeros(ue.shape[1:], jnp.uint32) for _ in range(bonds.n_words)]
    share = bonds.share if bonds.ghost_rows else None
    for b, (dx, dy, ax, ay, cx, cy) in enumerate(_offset_constants(bonds, material)):
        w, bit = b // 32, b % 32
        ahead, behind = at(dx, dy), at(-dx, -dy)
        z_out = (ahead[0] - ue[0]) * ax + (ahead[1] - ue[1]) * ay  # the bond p -> p + d
        z_in = (ue[0] - behind[0]) * ax + (ue[1] - behind[1]) * ay  # the bond p - d -> p
        fix_out = fix_in = None
        if fixed is not None:
            fix_out = ((fixed[w] >> bit) & 1) == 1
            fix_in = ((at_fixed(-dx, -dy)[w] >> bit) & 1) == 1
        on_out = _alive_bit(words[w], bit, z_out, material, k, fix_out)
        on_in = _alive_bit(at_word(-dx, -dy)[w], bit, z_in, material, k, fix_in)
        if k is not None:
            new[w] = new[w] | (on_out.astype(jnp.uint32) << bit)
        t_out = jnp.where(on_out, material.well_slope(z_out), 0.0)
        t_in = jnp.where(on_in, material.well_slope(z_in), 0.0)
        if share is not None:
            t_out = t_out * share[b]
            t_in = t_in * bonds.share_behind(b)
        net = t_out - t_in
        fx = fx + cx * net
        fy = fy + cy * net
    force = bonds.fold(jnp.stack([fx, fy]))
    if k is None:
        return force
    words = jnp.stack(new)
    return force, (bonds.unpack(words) if boolean else words)


def _alive_bit(word, bit: int, z, material, k, fixed):
    """The bond's bit of ``word``, and, with ``k``, its survival of the strain ``z``
    (``fixed``: the bond may not fail)."""
    on = ((word >> bit) & 1) == 1
    if k is None:
        return on
    keep = material.surviving_z(z, k)
    return on & (keep if fixed is None else keep | fixed)
