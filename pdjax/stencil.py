"""The grid-stencil bond layout: one shared stencil of offsets, shifted arrays, no gathers.

On a uniform grid every node sees the same offsets ``d`` with ``|d| h < eps``.  Only half
of them are kept (``dy > 0``, or ``dy == 0`` and ``dx > 0``), so each unique bond is stored
and computed once; its weight carries the factor 2 of the double integral in ``PD^eps``.
Bond-shaped arrays are ``(B, nx, ny)``: slot ``[b, i, j]`` is the bond from node ``(i, j)``
to ``(i + dx_b, j + dy_b)``.  The state is component-major, ``(2, nx, ny)``; grid cells
without a node (inside a notch) carry no bond and stay at rest.

The per-offset constants (``sqrt(r)``, ``e``, ``1/r`` and the weight) are Python floats
compiled into the program; the only per-bond array is the boolean mask ``valid``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .bonds import _valid_bonds, bond_weight
from .geometry import Grid, Notch, stencil_offsets


class StencilBonds(eqx.Module):
    """Half-stencil bonds of a grid body."""

    valid: jnp.ndarray  # (B, nx, ny) bool
    crossing: jnp.ndarray  # (B, 1, ny) bool: the bond crosses x2 = 0
    near_line: jnp.ndarray  # (1, ny) bool: |x2| < eps
    x1: jnp.ndarray  # (nx, ny) node x1, m
    index: jnp.ndarray  # (2, N) int32 grid indices (i, j) of the N nodes
    offsets: tuple = eqx.field(static=True)  # ((dx, dy), ...)
    weights: tuple = eqx.field(static=True)  # 2 J/(eps^3 pi) h^4 Vbar, per offset
    roots: tuple = eqx.field(static=True)  # sqrt(r)
    units: tuple = eqx.field(static=True)  # (ex, ey)
    inverse: tuple = eqx.field(static=True)  # 1/r
    h: float = eqx.field(static=True)
    dtype: str = eqx.field(static=True)

    @property
    def nx(self) -> int:
        return self.valid.shape[1]

    @property
    def ny(self) -> int:
        return self.valid.shape[2]

    @property
    def reach(self) -> int:
        return max(max(abs(dx), dy) for dx, dy in self.offsets)

    @property
    def state_shape(self) -> tuple:
        return (2, self.nx, self.ny)

    @property
    def node_volume(self) -> float:
        return self.h**2

    @property
    def coef(self):
        return jnp.asarray(self.weights, self.dtype)[:, None, None]

    @property
    def sqrt_r(self):
        return jnp.asarray(self.roots, self.dtype)[:, None, None]

    @property
    def n_bonds(self) -> int:
        return int(np.asarray(self.valid).sum())

    def to_state(self, u):
        """``(N, 2)`` node array to the ``(2, nx, ny)`` state (zero in empty cells)."""
        u = jnp.asarray(u)
        return jnp.zeros((2, self.nx, self.ny), u.dtype).at[:, self.index[0], self.index[1]].set(u.T)

    def from_state(self, s):
        return s[:, self.index[0], self.index[1]].T

    def node_values(self, field):
        """A per-node field ``(nx, ny)`` to ``(N,)``."""
        return field[self.index[0], self.index[1]]

    def neighbour_views(self, u):
        """``u(p + d_b)`` for every offset, zero beyond the grid: a list of ``(2, nx, ny)``."""
        R = self.reach
        up = jnp.pad(u, ((0, 0), (R, R), (0, R)))
        nx, ny = self.nx, self.ny
        return [jax.lax.slice(up, (0, R + dx, dy), (2, R + dx + nx, dy + ny)) for dx, dy in self.offsets]

    def bond_strain(self, u):
        views = self.neighbour_views(u)
        return jnp.stack([((v[0] - u[0]) * ex + (v[1] - u[1]) * ey) * ir
                          for v, (ex, ey), ir in zip(views, self.units, self.inverse)])

    def shift_back(self, t, b: int):
        """``t(q - d_b)`` for a grid field ``t`` (nx, ny): moves a bond value from the bond's
        first node to its second; zero where ``q - d_b`` is off the grid."""
        R = self.reach
        dx, dy = self.offsets[b]
        tp = jnp.pad(t, ((R, R), (R, 0)))
        return jax.lax.slice(tp, (R - dx, R - dy), (R - dx + self.nx, R - dy + self.ny))

    def node_any(self, mask):
        out = jnp.any(mask, axis=0)
        for b in range(len(self.offsets)):
            out = out | self.shift_back(mask[b], b)
        return out


def stencil_bonds(grid: Grid, horizon: float, influence: str, notches: tuple[Notch, ...] = (),
                  dtype=jnp.float64) -> StencilBonds:
    """Build the half-stencil layout of a grid body."""
    m = horizon / grid.h
    offsets = stencil_offsets(m, half=True)
    valid = _valid_bonds(grid, offsets, notches)
    norm = np.linalg.norm(offsets, axis=1)
    r = norm * grid.h
    ys = grid.ys
    crossing = np.stack([((ys < 0) & (np.roll(ys, -dy) > 0) & (np.arange(grid.ny) + dy < grid.ny))[None, :]
                         for _, dy in offsets])
    X = np.broadcast_to(grid.xs[:, None], (grid.nx, grid.ny))
    I, J = grid.active_index
    return StencilBonds(
        valid=jnp.asarray(valid), crossing=jnp.asarray(crossing),
        near_line=jnp.asarray(np.abs(ys) < horizon)[None, :], x1=jnp.asarray(X, dtype),
        index=jnp.asarray(np.stack([I, J]), jnp.int32),
        offsets=tuple((int(dx), int(dy)) for dx, dy in offsets),
        weights=tuple(float(w) for w in 2.0 * bond_weight(r, horizon, grid.h, influence)),
        roots=tuple(float(s) for s in np.sqrt(r)),
        units=tuple((float(dx / n), float(dy / n)) for (dx, dy), n in zip(offsets, norm)),
        inverse=tuple(float(1.0 / x) for x in r), h=float(grid.h), dtype=jnp.dtype(dtype).name)
