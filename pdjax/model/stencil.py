"""The grid-stencil bond layout: one shared stencil of offsets, shifted arrays, no gathers.

On a uniform grid every node sees the same offsets ``d`` with ``|d| h < eps``.  Only half
of them are kept (``dy > 0``, or ``dy == 0`` and ``dx > 0``), so each unique bond is stored
and computed once; its weight carries the factor 2 of the double integral in ``PD^eps``.
Bond-shaped arrays are ``(B, nx, ny)``: slot ``[b, i, j]`` is the bond from node ``(i, j)``
to ``(i + dx_b, j + dy_b)``.  The state is component-major, ``(2, nx, ny)``; grid cells
without a node (inside a notch) carry no bond and stay at rest.

The per-offset constants (``sqrt(r)``, ``e``, ``1/r`` and the weight) are Python floats
compiled into the program; the only per-bond array is the boolean mask ``valid``.

Mirror symmetry (``ghost_rows = R > 0``): for a body and load symmetric about ``x2 = 0``
with ``u1`` even and ``u2`` odd, only the upper half is integrated.  The bond grid is the
upper half plus ``R`` ghost rows below the line holding the mirror image
``(u1, -u2)`` of the first ``R`` rows.  Ghost-to-ghost bonds are dropped and bonds crossing
the line get half weight, so the energy is exactly half of the full body's,
``PD_half = sum_upper + 1/2 sum_crossing``, and ``-grad PD_half / V`` (the chain rule folds
ghost forces back onto their mirror nodes) equals the full-body force on the upper nodes.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .bonds import valid_bonds, bond_weight
from .geometry import Grid, Notch, stencil_offsets
from .layout import BONDS, HOST, BondLayout, PackedMask, field


class StencilBonds(BondLayout):
    """Half-stencil bonds of a grid body (optionally its mirrored upper half).

    The per-offset constants are Python floats, one per offset ``b`` in the order of
    ``offsets``: ``offset_sqrt_r`` (``sqrt(r)``), ``offset_inv_r`` (``1/r``), ``offset_unit``
    (``e``) and ``offset_weight`` (``2 J/(eps^3 pi) h^4 Vbar``, the unshared ``coef``)."""

    valid: jnp.ndarray = field(shard=BONDS)  # (B, nx, ny) bool, over the bond grid (ghost rows included)
    share: jnp.ndarray  # (B, 1, ny) 1, or 1/2 for bonds crossing a mirror line
    index: jnp.ndarray = field(shard=HOST)  # (2, N) int32 state-grid indices (i, j) of the N nodes
    offsets: tuple = eqx.field(static=True)  # ((dx, dy), ...)
    offset_weight: tuple = eqx.field(static=True)
    offset_sqrt_r: tuple = eqx.field(static=True)
    offset_unit: tuple = eqx.field(static=True)
    offset_inv_r: tuple = eqx.field(static=True)
    h: float = eqx.field(static=True)
    dtype: str = eqx.field(static=True)
    ghost_rows: int = eqx.field(static=True, default=0)

    @property
    def nx(self) -> int:
        return self.valid.shape[1]

    @property
    def ny(self) -> int:
        """Rows of the bond grid (ghost rows included)."""
        return self.valid.shape[2]

    @property
    def reach(self) -> int:
        return max(max(abs(dx), dy) for dx, dy in self.offsets)

    @property
    def state_shape(self) -> tuple:
        return (2, self.nx, self.ny - self.ghost_rows)

    @property
    def dim(self) -> int:
        return 2

    @property
    def node_volume(self) -> float:
        return self.h**2

    @property
    def energy_scale(self) -> float:
        """Full-body energies are this multiple of the integrated part's (2 when mirrored)."""
        return 2.0 if self.ghost_rows else 1.0

    @property
    def coef(self):
        return jnp.asarray(self.offset_weight, self.dtype)[:, None, None] * self.share

    @property
    def sqrt_r(self):
        return jnp.asarray(self.offset_sqrt_r, self.dtype)[:, None, None]

    @property
    def n_bonds(self) -> int:
        return int(np.asarray(self.valid).sum())

    def to_state(self, u):
        """``(N, 2)`` node array to the ``(2, nx, ny)`` state (zero in empty cells)."""
        u = jnp.asarray(u)
        return jnp.zeros(self.state_shape, u.dtype).at[:, self.index[0], self.index[1]].set(u.T)

    def from_state(self, s):
        return s[:, self.index[0], self.index[1]].T

    def node_values(self, field):
        """A per-node field ``(nx, ny)`` to ``(N,)``."""
        return field[self.index[0], self.index[1]]

    def to_nodes(self, values):
        """``(N,)`` node values to the ``(nx, ny)`` node grid (zero in empty cells)."""
        values = jnp.asarray(values)
        return jnp.zeros(self.state_shape[1:], values.dtype).at[self.index[0], self.index[1]].set(values)

    def component(self, s, c: int):
        return s[c]

    def extend(self, u):
        """The state with its ghost rows: mirror images ``(u1, -u2)`` below ``x2 = 0``."""
        G = self.ghost_rows
        if not G:
            return u
        sign = jnp.asarray([1.0, -1.0], u.dtype)[:, None, None]
        return jnp.concatenate([jnp.flip(u[:, :, :G], axis=2) * sign, u], axis=2)

    def extend_nodes(self, field):
        """A node array ``(nx, ny_state)`` with its ghost rows: the mirror images of the first
        rows (a scalar field is even about the mirror line)."""
        G = self.ghost_rows
        if not G:
            return field
        return jnp.concatenate([jnp.flip(field[:, :G], axis=1), field], axis=1)

    def fold(self, f):
        """Adjoint of ``extend``: adds the ghost rows' values onto their mirror nodes."""
        G = self.ghost_rows
        if not G:
            return f
        sign = jnp.asarray([1.0, -1.0], f.dtype)[:, None, None]
        return f[:, :, G:].at[:, :, :G].add(jnp.flip(f[:, :, :G], axis=2) * sign)

    def rows(self, field):
        """A bond-grid node field restricted to the state rows."""
        return field[..., self.ghost_rows:]

    def padded_views(self, field):
        """``at(dx, dy)``: a bond-grid field ``(..., nx, ny)`` (an extended state, or any stack
        of node fields) at ``p + (dx, dy)`` for every ``p``, zero beyond the grid, all views
        slices of one padded copy (``|dx|, |dy| <= reach``)."""
        R = self.reach
        lead = field.shape[:-2]
        fp = jnp.pad(field, ((0, 0),) * len(lead) + ((R, R), (R, R)))
        nx, ny = field.shape[-2:]
        zeros = (0,) * len(lead)

        def at(dx: int, dy: int):
            return jax.lax.slice(fp, zeros + (R + dx, R + dy), lead + (R + dx + nx, R + dy + ny))
        return at

    def neighbour_views(self, ue):
        """``ue(p + d_b)`` for every offset of a bond-grid field ``(..., nx, ny)``, zero beyond the grid."""
        at = self.padded_views(ue)
        return [at(dx, dy) for dx, dy in self.offsets]

    @property
    def n_words(self) -> int:
        """32-bit words per node of a packed bond mask (``pack``)."""
        return -(-len(self.offsets) // 32)

    def pack(self, mask) -> PackedMask:
        """A bond-shaped boolean mask ``(B, nx, ny)`` as bits: ``(W, nx, ny)`` uint32, bit
        ``b % 32`` of word ``b // 32`` for offset ``b``.  The fused kernel keeps ``alive`` this
        way: 4 bytes per node for m = 4 instead of 22, read and written once per step."""
        words = []
        for w in range(self.n_words):
            acc = jnp.zeros(mask.shape[1:], jnp.uint32)
            for b in range(32 * w, min(len(self.offsets), 32 * w + 32)):
                acc = acc | (mask[b].astype(jnp.uint32) << (b % 32))
            words.append(acc)
        return PackedMask(jnp.stack(words))

    def unpack(self, mask: PackedMask):
        """Inverse of ``pack``: the ``(B, nx, ny)`` boolean mask."""
        words = mask.words
        return jnp.stack([((words[b // 32] >> (b % 32)) & 1).astype(bool) for b in range(len(self.offsets))])

    def bond_strain(self, u):
        ue = self.extend(u)
        views = self.neighbour_views(ue)
        return jnp.stack([((v[0] - ue[0]) * ex + (v[1] - ue[1]) * ey) * ir
                          for v, (ex, ey), ir in zip(views, self.offset_unit, self.offset_inv_r)])

    def shift_back(self, t, b: int):
        """``t(q - d_b)`` for a bond-grid field ``t`` (..., nx, ny): moves a bond value from
        the bond's first node to its second; zero where ``q - d_b`` is off the grid."""
        dx, dy = self.offsets[b]
        return self.padded_views(t)(-dx, -dy)

    def share_behind(self, b: int):
        """The mirror share ``(1, ny)`` of offset ``b``'s bond ending at each node (starting at
        ``p - d_b``)."""
        dy = self.offsets[b][1]
        return jnp.pad(self.share[b], ((0, 0), (dy, 0)))[:, :self.ny]

    def node_sum(self, t):
        """Per state node: the sum of a bond-shaped field over the node's bonds (both ends)."""
        at = self.padded_views(t)
        out = jnp.sum(t, axis=0)
        for b, (dx, dy) in enumerate(self.offsets):
            out = out + at(-dx, -dy)[b]
        return self.rows(out)

    @property
    def bond_weight(self):
        """Bond-shaped weight of each stored bond for damage (its ``J Vbar`` weight, zero for
        empty slots; no mirror share, so a node near the mirror line counts its real bonds)."""
        return jnp.asarray(self.offset_weight, self.dtype)[:, None, None] * self.valid

    def node_weight(self, mask):
        """Per state node: the ``bond_weight`` of its bonds (both ends) in the bond-shaped
        boolean ``mask``, in one pass over the mask (the weights are compile-time constants)."""
        mask = mask & self.valid
        at = self.padded_views(mask)
        out = jnp.zeros(mask.shape[1:], self.dtype)
        for b, ((dx, dy), w) in enumerate(zip(self.offsets, self.offset_weight)):
            out = out + w * (mask[b].astype(self.dtype) + at(-dx, -dy)[b].astype(self.dtype))
        return self.rows(out)

    def node_any(self, mask):
        """Per state node: does any of its bonds lie in the bond-shaped ``mask``?"""
        at = self.padded_views(mask)
        out = jnp.any(mask, axis=0)
        for b, (dx, dy) in enumerate(self.offsets):
            out = out | at(-dx, -dy)[b]
        return self.rows(out)

    def bonds_between(self, grid, fixed):
        f = fixed[:, grid.ny - self.ny:]  # the bond grid's rows (ghost rows are real lower rows)
        nx, ny = f.shape
        R = self.reach
        fp = np.pad(f, ((R, R), (0, R)))  # half-stencil offsets have dy >= 0
        return np.stack([~f & ~fp[R + dx:R + dx + nx, dy:dy + ny] for dx, dy in self.offsets])

    def bonds_crossing(self, grid, line_y: float):
        """``(B, 1, ny)``: a horizontal line cuts the same bonds in every column."""
        ys = grid.ys[grid.ny - self.ny:] - line_y
        rows = np.arange(self.ny)
        return np.stack([((ys < 0) & (rows + dy < self.ny) & (np.roll(ys, -dy) > 0))[None, :]
                         for _, dy in self.offsets])

    def gershgorin_bound(self, stiffness) -> float:
        """Every half-stencil bond touches an interior node twice (as ``p`` and as ``p + d``):
        the row sum of component ``x`` is ``sum_b 2 * 2 k_b |e_x| (|e_x| + |e_y|)``."""
        rows = np.zeros(2)
        for (ex, ey), w, ir in zip(self.offset_unit, self.offset_weight, self.offset_inv_r):
            k = stiffness(w, ir)
            rows += 2 * 2 * k * np.array([abs(ex) * (abs(ex) + abs(ey)), abs(ey) * (abs(ex) + abs(ey))])
        return float(rows.max()) / self.node_volume


def stencil_bonds(grid: Grid, horizon: float, influence: str, notches: tuple[Notch, ...] = (),
                  dtype=jnp.float64, mirror: bool = False, line_y: float = 0.0) -> StencilBonds:
    """Build the half-stencil layout of a grid body.

    With ``mirror``, the grid must be symmetric about the line ``x2 = line_y`` with an even
    number of rows; the layout then covers the upper half (see the module docstring)."""
    m = horizon / grid.h
    offsets = stencil_offsets(m, half=True)
    valid = valid_bonds(grid, offsets, notches)
    act = grid.active
    G = 0
    if mirror:
        ys = grid.ys - line_y
        if grid.ny % 2 or abs(ys[0] + ys[-1]) > 1e-9 * grid.h:
            raise ValueError(f"a mirrored layout needs a grid symmetric about x2 = {line_y:g} m")
        G = int(np.ceil(m))
        start = grid.ny // 2 - G
        valid = valid[:, :, start:].copy()
        dys = offsets[:, 1]
        rows = np.arange(valid.shape[2])
        valid &= ~((rows[None, :] < G) & (rows[None, :] + dys[:, None] < G))[:, None, :]
        act = act[:, start:]
    norm = np.linalg.norm(offsets, axis=1)
    r = norm * grid.h
    I, J = np.nonzero(act[:, G:])
    bonds = StencilBonds(
        valid=jnp.asarray(valid), share=jnp.ones((len(offsets), 1, valid.shape[2]), dtype),
        index=jnp.asarray(np.stack([I, J]), jnp.int32),
        offsets=tuple((int(dx), int(dy)) for dx, dy in offsets),
        offset_weight=tuple(float(w) for w in 2.0 * bond_weight(r, horizon, grid.h, influence)),
        offset_sqrt_r=tuple(float(s) for s in np.sqrt(r)),
        offset_unit=tuple((float(dx / n), float(dy / n)) for (dx, dy), n in zip(offsets, norm)),
        offset_inv_r=tuple(float(1.0 / x) for x in r), h=float(grid.h), dtype=jnp.dtype(dtype).name,
        ghost_rows=G)
    if mirror:  # bonds crossing the mirror line carry half their weight
        share = np.where(bonds.bonds_crossing(grid, line_y), 0.5, 1.0)
        bonds = eqx.tree_at(lambda b: b.share, bonds, jnp.asarray(share, dtype))
    return bonds
