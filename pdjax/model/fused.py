"""The fused force kernel for grid-stencil bonds: one pass over memory per step.

Every bond is evaluated at both of its nodes, so that each node's force is a sum over its
own stencil and nothing bond-shaped is written but the failure mask::

    f(p) = sum_b e_b [t_b(p) - t_b(p - d_b)],
    t_b(p) = 2 J/(eps^(d+1) omega_d) h^(2d) Vbar_b * sqrt(r_b) g'(sqrt(r_b) S_b(p)) / (r_b V).

``t_b(p - d_b)`` is recomputed at ``p`` from ``u(p)`` and ``u(p - d_b)`` rather than stored
and shifted: twice the arithmetic, but the whole step becomes one XLA loop fusion whose
working set is a few grid rows, so its rate does not fall when the grid leaves the cache
(``benchmarks/throughput.py``; the stored-and-shifted form ran one fusion per offset and lost
two thirds of its rate at 0.625 mm).  With the per-offset constants folded in, a bond costs
``z = du . a_b``, one ``exp`` and the accumulation (``Material.well_slope``).

The failure mask travels packed (``StencilBonds.pack``, a ``PackedMask``), one bit per bond;
a mask given as a boolean bond array is read as it is and returned boolean.  The loops run
over the stencil's offsets and the state's components, so one code serves 2-D and 3-D.  The result equals
``energy.internal_force`` (``-grad PD / V``) to round-off; ``tests/test_energy.py`` pins it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .layout import PackedMask
from .stencil import project


def bond_force_magnitude(S, sqrt_r, inv_r, weight, material):
    """``d(weight g(sqrt(r) S))/dS / r``: the bond force magnitude per unit node volume
    times the node volume."""
    return weight * sqrt_r * inv_r * material.dg(sqrt_r * S)


def offset_constants(bonds, material):
    """Per offset ``(d, a, f)``: ``z = sqrt(beta) sqrt(r) S = du . a`` and the force on ``p``
    is ``f * well_slope(z)`` (``a`` and ``f`` one value per component)."""
    root_beta = jnp.sqrt(material.beta)
    scale = 2.0 * material.c * root_beta / bonds.node_volume
    out = []
    for d, e, ir, sr, w in zip(bonds.offsets, bonds.offset_unit, bonds.offset_inv_r,
                               bonds.offset_sqrt_r, bonds.offset_weight):
        a = sr * ir * root_beta
        c = (w * sr * ir) * scale
        out.append((d, [x * a for x in e], [c * x for x in e]))
    return out


#: The most ``(component, offset)`` force terms one loop fusion holds (2-D at m = 4 has 44).
#: Past about that, XLA's CPU backend emits the fusion's loop as scalar code (no SIMD): in
#: 3-D at m = 3 (46 offsets, 138 terms) the single fusion ran 4x slower per term than in 2-D
#: (``benchmarks/kernel3d.py``), and 2-D at m = 6 (54 offsets, 108 terms) 4x slower than in
#: groups (``benchmarks/fusion_groups.py``).  A layout with more terms runs its offsets in
#: groups (``staged_force``; ``grouped_force`` with ``STAGED_GROUP = 0``).  Read when a
#: program is traced: a larger value keeps one fusion.
MAX_FUSED_TERMS = 48


def fused_force(u, bonds, material, alive=None, k: float | None = None, breakable=None, sigma=None, valid=None):
    """``L(u)`` in the state shape, N/m^3, for a ``StencilBonds`` layout (2-D or 3-D,
    mirrored or not).

    ``alive`` is a ``PackedMask`` or a boolean bond mask (default: every valid
    bond), read as it is.  With ``k``, also applies irreversible failure
    in the same pass, exactly as ``energy.surviving_bonds`` (``alive &= |S| <= k S_c``, bonds
    outside ``breakable`` exempt) before the force, and returns ``(force, alive)`` with
    ``alive`` in the form it was given.

    A layout with at most ``MAX_FUSED_TERMS`` terms (2-D up to m = 4: the programs of pdjax
    before 3-D) compiles to one loop fusion for the force; one with more (2-D from m = 4.5,
    3-D from m = 2.5) sums its offsets in groups, each group's bond terms stored once and
    summed from the store (``staged_force``: the same operations in the same order, the
    force bit for bit ``grouped_force``'s; the failure bits in their own fusion).

    ``sigma`` (a node array on the state's nodes, or None) adds to each bond's term
    ``well_slope(z)`` the node term ``sqrt(r_b) (sigma(p) + sigma(p + d_b))`` over every valid
    bond, live or broken, in the same pass: the nonlocal dilatation's force in the bond
    term's units (``fused_state.py``); a scalar node field is even about a mirror line.
    ``valid``: the layout's ``valid`` mask for that term in another form (a ``PackedMask``),
    default ``bonds.valid``."""
    packed = isinstance(alive, PackedMask)
    on_at = mask_views(bonds, bonds.valid if alive is None else alive)
    fixed_at = None if k is None or breakable is None else mask_views(bonds, breakable)
    ue = bonds.extend(u)
    at = bonds.padded_views(ue)
    zeros = [jnp.zeros_like(ue[c]) for c in range(bonds.dim)]
    share = bonds.share if bonds.mirrored else None
    here = (0,) * bonds.dim
    constants = offset_constants(bonds, material)
    if sigma is not None:  # a node term (fused_state.py)
        valid_at = on_at if alive is None and valid is None else mask_views(bonds, bonds.valid if valid is None else valid)
        se = bonds.extend_nodes(sigma)
        sigma_at = bonds.padded_views(se)

    def accumulate(f, offsets, terms=None):
        """``f`` plus the terms of ``offsets`` (indices into ``constants``), and their
        surviving bonds ``p -> p + d`` (with ``k``); given a list ``terms``, appends to it
        each bond ``p -> p + d``'s term ``t_out`` instead (``f`` unused)."""
        survivors = []
        for b in offsets:
            d, a, cf = constants[b]
            back = tuple(-x for x in d)
            ahead, behind = at(*d), at(*back)
            z_out = project(ahead, ue, a)  # the bond p -> p + d
            z_in = project(ue, behind, a)  # the bond p - d -> p
            on_out, on_in = on_at(b, here), on_at(b, back)
            if k is not None:
                keep_out, keep_in = material.surviving_z(z_out, k), material.surviving_z(z_in, k)
                if fixed_at is not None:  # bonds outside ``breakable`` survive any strain
                    keep_out, keep_in = keep_out | ~fixed_at(b, here), keep_in | ~fixed_at(b, back)
                on_out, on_in = on_out & keep_out, on_in & keep_in
                survivors.append(on_out)
            t_out = jnp.where(on_out, material.well_slope(z_out), 0.0)
            t_in = jnp.where(on_in, material.well_slope(z_in), 0.0)
            if sigma is not None:  # over valid bonds, broken or not
                sr = bonds.offset_sqrt_r[b]
                t_out = t_out + jnp.where(valid_at(b, here), sr * (se + sigma_at(*d)), 0.0)
                t_in = t_in + jnp.where(valid_at(b, back), sr * (se + sigma_at(*back)), 0.0)
            if share is not None:
                t_out = t_out * share[b]
                t_in = t_in * bonds.share_behind(b)
            if terms is not None:  # the staged form (``staged_force``): the bond's term only
                terms.append(t_out)
                continue
            net = t_out - t_in
            f = [fc + c * net for fc, c in zip(f, cf)]
        return f, survivors

    B = len(constants)
    if bonds.dim * B <= MAX_FUSED_TERMS:
        f, survivors = accumulate(zeros, range(B))
        force = bonds.fold(jnp.stack(f))
    else:
        if STAGED_GROUP:
            combine = _staged_combine(bonds, constants)
            force = bonds.fold(staged_force(accumulate, combine, B, bonds.dim, jnp.stack(zeros)))
        else:
            force = bonds.fold(grouped_force(accumulate, B, bonds.dim, jnp.stack(zeros)))
        survivors = [] if k is None else accumulate(zeros, range(B))[1]  # the force is dead code here
    if k is None:
        return force
    survivors = jnp.stack(survivors)
    return force, (bonds.pack(survivors) if packed else survivors)


def grouped_force(accumulate, n_offsets, dim, zeros):
    """The force summed over offsets in groups of at most ``MAX_FUSED_TERMS`` terms, a group
    per iteration of a ``lax.scan`` whose body switches on the group (XLA fuses each branch
    on its own; the optimization barrier would not keep them apart, the CPU pipeline drops
    it before fusion).  Each branch returns the stacked force, so its terms fuse into the
    stack: returned per component, the exp shared by three components is not duplicated
    into three consumers and the branch falls apart into one fusion per offset."""
    size = max(1, MAX_FUSED_TERMS // dim)
    groups = [range(i, min(n_offsets, i + size)) for i in range(0, n_offsets, size)]
    branches = [lambda f, g=g: jnp.stack(accumulate([f[c] for c in range(dim)], g)[0]) for g in groups]
    return jax.lax.scan(lambda f, i: (jax.lax.switch(i, branches, f), None), zeros,
                        jnp.arange(len(groups)))[0]


#: Offsets per group of the staged force (``staged_force``), read when a program is traced;
#: 0: the force of a layout past ``MAX_FUSED_TERMS`` is ``grouped_force``'s (one fusion per
#: group, the terms recomputed per component).  At m = 3 in 3-D, groups of 4 to 8 offsets
#: ran alike and 12 or 16 slower at 1e5 nodes (``benchmarks/staged_groups.py``); 4 keeps
#: the store smallest (16 B per node in float32).
STAGED_GROUP = 4


def _staged_combine(bonds, constants):
    """``combine(f, terms, offsets)``: ``f`` plus ``c_b (t_b(p) - t_b(p - d_b))`` over
    ``offsets``, ``terms`` the stacked ``t_b`` of the bonds ``p -> p + d_b`` in their order
    (``t_b(p - d_b)`` is the bond ``p - d_b -> p``'s term, zero beyond the grid)."""
    def combine(f, terms, offsets):
        at = bonds.padded_views(terms)
        for j, b in enumerate(offsets):
            d, _, cf = constants[b]
            net = terms[j] - at(*(-x for x in d))[j]
            f = [fc + c * net for fc, c in zip(f, cf)]
        return jnp.stack(f)
    return combine


def staged_force(accumulate, combine, n_offsets, dim, zeros):
    """The force summed over offsets in groups of ``STAGED_GROUP``, each group in two
    stages: its bonds' terms ``t_b`` (one ``exp`` per bond, stored ``(group, grid)``), then
    each component's sum ``c_b (t_b(p) - t_b(p - d_b))`` from the stored terms.  Evaluated
    in one fusion, the sum recomputes a bond's ``exp`` for each component and both ends (6
    per unique bond in 3-D); stored, one.  The stages are pipelined through the carry of a
    ``lax.scan`` whose iteration ``i`` switches to a branch that sums group ``i - 1``'s
    stored terms and evaluates group ``i``'s: a loop-carried array is materialised, so
    XLA cannot fuse the terms back into their sums (within one branch it does).  The
    terms of ``t_b(p)`` and ``t_b(p - d_b)`` are the operations of ``accumulate``'s ``t_out``
    and ``t_in`` on the same operands, so the force equals ``accumulate``'s bit for bit."""
    size = max(1, STAGED_GROUP)
    groups = [range(i, min(n_offsets, i + size)) for i in range(0, n_offsets, size)]

    def terms_of(g):
        t = []
        accumulate(None, g, terms=t)
        t += [jnp.zeros_like(t[0])] * (size - len(t))
        return jnp.stack(t)

    blank = jnp.stack([jnp.zeros_like(zeros[0])] * size)  # like zeros: varying over shards
    n = len(groups)
    branches = []
    for i in range(n + 1):
        def branch(carry, i=i):
            f, t = carry
            if i > 0:
                f = combine([f[c] for c in range(dim)], t, groups[i - 1])
            return f, (terms_of(groups[i]) if i < n else t)
        branches.append(branch)
    return jax.lax.scan(lambda carry, i: (jax.lax.switch(i, branches, carry), None), (zeros, blank),
                        jnp.arange(n + 1))[0][0]


def _rows_views(bonds, mask):
    """``on(b, d)`` of a bond mask ``(B, 1, ny[, 1])`` that is the same in every column (a
    plane ``x2 = const``'s crossing bonds): only the row moves, no copy of the grid is made."""
    ny = mask.shape[2]

    def on(b, d):
        dy = d[1]
        if dy == 0:
            return mask[b]
        pad = ((0, 0), (max(-dy, 0), max(dy, 0))) + ((0, 0),) * (bonds.dim - 2)
        return jnp.pad(mask[b], pad)[:, max(dy, 0):max(dy, 0) + ny]
    return on


def mask_views(bonds, mask):
    """``on(b, d)``: offset ``b``'s slot of a bond mask (a ``PackedMask`` or boolean) at
    ``p + d``, False beyond the grid."""
    if isinstance(mask, PackedMask):
        return bit_views(bonds, mask.words)
    at = bonds.padded_views(mask)
    return lambda b, d: at(*d)[b]


def bit_views(bonds, words, width: int = 32):
    """``on(b, d)`` of a bond mask packed in ``words`` ``(W, *grid)`` (unsigned), bit
    ``b % width`` of word ``b // width`` for offset ``b``: a ``PackedMask``'s 32, the
    frame's ``FRAME_WORD_BITS``."""
    at = bonds.padded_views(words)
    return lambda b, d: ((at(*d)[b // width] >> (b % width)) & 1) == 1


#: Softened-bond flags per word of a frame (``fused_frame``): a word is a float node array
#: holding ``sum 2^(b % FRAME_WORD_BITS)`` over its softened bonds, exact in float32's 24-bit
#: significand.
FRAME_WORD_BITS = 24


def fused_frame(u, bonds, material, alive=None, masks=()) -> dict:
    """A frame's bond sums, nothing bond-shaped written: the counterpart of
    ``diagnostics.frame``'s generic path for a ``StencilBonds`` layout, evaluated on the bond
    grid of ``u`` (mirrored or not).

    Each bond ``p -> p + d`` is evaluated once, at ``p``: its strain ``S`` and its tests are
    computed exactly as ``bond_strain`` and ``energy.softened_bonds`` compute them (the same
    operations on the same operands), so the softened bonds, and everything counted from
    them, are the generic path's bit for bit; the sums (energies) differ in their order only.
    The pass writes, per node, the sums and the bond's softening flag as a bit of a word
    (``FRAME_WORD_BITS``); a second pass, of integer work only, ORs at each node the bits
    of its own bonds and of the bonds that end at it (``_soft_nodes``).  Evaluated at both
    ends instead, in one pass, XLA split the frame into a loop per output, each repeating
    the strains: 1.3-2 steps per series save at 1.5e5 nodes (``benchmarks/save_cost.py``).

    A layout with at most ``MAX_FUSED_TERMS`` (component, offset) terms (2-D up to m = 4)
    sums every offset in one loop fusion; one with more (3-D, 2-D from m = 4.5) sums its
    offsets in groups, as ``fused_force`` does: the same operations in the same order, the
    groups one after the other.  Both keep the sums stacked in one float array (counts and
    bits as exact small integers), so that the loop has one output and its terms fuse into
    it (``grouped_force`` for why one output).

    Returns node arrays: ``energy`` (each bond's ``coef g(sqrt(r) S)`` at its first node, live
    bonds only; bond grid), ``broken`` and ``broken_coef`` (per first node, the number and
    the summed ``coef`` of the valid bonds not ``alive``; bond grid), ``soft`` (per state
    node, whether a bond of it is softened or broken), ``any`` (per state node and per
    bond mask of ``masks``, whether one of its softened bonds is in the mask) and
    ``soft_weight`` (per state node, the weight of its softened bonds: the damage field's
    numerator; compiled away where unused)."""
    valid_at = mask_views(bonds, bonds.valid)
    on_at = valid_at if alive is None else mask_views(bonds, alive)
    mask_at = [_rows_views(bonds, m) if m.shape[1] == 1 else mask_views(bonds, m) for m in masks]
    ue = bonds.extend(u)
    at = bonds.padded_views(ue)
    dtype = ue.dtype
    critical = material.critical_strain(jnp.asarray(bonds.offset_sqrt_r, dtype))
    here = (0,) * bonds.dim
    constants = list(zip(bonds.offsets, bonds.offset_unit, bonds.offset_inv_r, bonds.offset_sqrt_r,
                         bonds.offset_weight))
    B = len(constants)
    W = -(-B // FRAME_WORD_BITS)  # words per flag set

    def accumulate(sums, offsets):
        """``sums`` (stacked: energy, broken, broken_coef, then the ``W`` words of softened
        bonds) plus the bonds ``p -> p + d`` of ``offsets`` (indices into ``constants``)."""
        energy, broken, broken_coef, *words = list(sums)
        for b in offsets:
            d, e, ir, sr, w = constants[b]
            S = project(at(*d), ue, e) * ir
            valid, live = valid_at(b, here), on_at(b, here)
            soft = valid & ((material.strain_measure(S) >= critical[b]) | ~live)
            coef = w * bonds.share[b]
            energy = energy + coef * jnp.where(live, material.g(sr * S), 0.0)
            gone = valid & ~live
            broken = broken + jnp.where(gone, 1.0, 0.0)
            broken_coef = broken_coef + jnp.where(gone, coef, 0.0)
            bit, j = float(2 ** (b % FRAME_WORD_BITS)), b // FRAME_WORD_BITS
            words[j] = words[j] + jnp.where(soft, bit, 0.0)
        return jnp.stack([energy, broken, broken_coef, *words])

    start = jnp.stack([jnp.zeros_like(ue[0])] * (3 + W))  # like ue: varying over the shards inside shard_map
    if bonds.dim * B <= MAX_FUSED_TERMS:
        sums = _materialised(accumulate(start, range(B)))
    else:
        size = max(1, MAX_FUSED_TERMS // bonds.dim)
        groups = [range(i, min(B, i + size)) for i in range(0, B, size)]
        branches = [lambda carry, g=g: accumulate(carry, g) for g in groups]
        sums = jax.lax.scan(lambda carry, i: (jax.lax.switch(i, branches, carry), None), start,
                            jnp.arange(len(groups)))[0]
    bits = sums[3:].astype(jnp.uint32)
    soft_at = bit_views(bonds, bits, FRAME_WORD_BITS)
    return {"energy": sums[0], "broken": sums[1].astype(jnp.int32), "broken_coef": sums[2],
            "soft": _soft_nodes(bonds, bits, soft_at), "any": [_soft_nodes(bonds, bits, soft_at, m) for m in mask_at],
            "soft_weight": _soft_weight(bonds, bits, soft_at)}


def _materialised(x):
    """``x``, computed by one fusion of its own: through an optimization barrier, which
    XLA's CPU pipeline keeps only around a value of another type (a bitcast to unsigned
    integers of the same width).  Without it XLA splits the stacked sums again into their
    consumers' fusions (the energy into one fusion per offset for its reduction)."""
    kind = jnp.dtype(f"uint{8 * x.dtype.itemsize}")
    return jax.lax.bitcast_convert_type(jax.lax.optimization_barrier(jax.lax.bitcast_convert_type(x, kind)), x.dtype)


def _soft_weight(bonds, bits, soft_at):
    """Per state node: the ``bond_weight`` of its bonds flagged in the frame's words ``bits``
    (``soft_at`` their ``bit_views``), both ends: ``bonds.node_weight`` of the flagged bonds, the same
    sum in the same order."""
    here = (0,) * bonds.dim
    flag = lambda b, d: soft_at(b, d).astype(bonds.dtype)
    out = jnp.zeros(bits.shape[1:], bonds.dtype)
    for b, (d, w) in enumerate(zip(bonds.offsets, bonds.offset_weight)):
        out = out + w * (flag(b, here) + flag(b, tuple(-x for x in d)))
    return bonds.rows(out)


def _soft_nodes(bonds, bits, soft_at, mask_at=None):
    """Per state node: is a bond of it flagged in the frame's words ``bits`` (``soft_at``
    their ``bit_views``: the bond ``p -> p + d_b`` at ``p``), and, with ``mask_at``
    (``mask_views`` of a bond mask), in the mask?  Its own bonds, and the bonds
    ``p - d_b -> p``: bit ``b`` at ``p - d_b``."""
    here = (0,) * bonds.dim
    out = (bits != 0).any(axis=0) if mask_at is None else jnp.zeros(bits.shape[1:], bool)
    for b, d in enumerate(bonds.offsets):
        back = tuple(-x for x in d)
        if mask_at is None:
            out = out | soft_at(b, back)
        else:
            out = out | (soft_at(b, here) & mask_at(b, here)) | (soft_at(b, back) & mask_at(b, back))
    return bonds.rows(out)
