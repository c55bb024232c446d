"""Bond layouts.  A layout owns the bonds of a body and the shape of its state arrays.

Every layout offers the same small interface, which the energy, the stepper and the
diagnostics use without knowing which layout they hold:

* ``bond_strain(u)``: the linearised bond strain ``S = (u(y)-u(x)).e / |y-x|`` (paper
  eq. 2.1) for every bond slot, an array of the layout's bond shape;
* ``coef``, ``sqrt_r``: broadcastable to the bond shape; ``coef`` is the weight of
  ``g(sqrt(r) S)`` in the discrete energy ``PD = sum coef * g(sqrt(r) S)``;
* ``valid``: bond-shaped mask of slots that hold a bond;
* ``crossing``: bond-shaped mask of bonds that cross the line ``x2 = 0``; ``near_line``:
  node mask (state shape, no component axis) of ``|x2| < eps``;
* ``node_any(mask)``: per-node "any bond of this node is in ``mask``", in state shape;
  ``node_sum(t)``: per-node sum of a bond-shaped field over the node's bonds;
  ``bond_weight``: the bond-shaped weight that damage fractions use, ``node_weight(mask)``
  its per-node sum over the bonds in ``mask``;
* ``to_state(u)`` / ``from_state(s)``: between ``(N, 2)`` node arrays and the state shape;
  ``node_values(f)``: a per-node field of the state shape (no component axis) to ``(N,)``;
* ``node_volume``: broadcastable to the state shape; ``x1``: node x1 coordinates, state shape
  without the component axis.

This module holds the general layout, ``PaddedBonds``: a neighbour table of static
capacity ``K`` with a mask, over the ``N`` nodes.  Each pair appears in the rows of both
of its nodes, as in ``PD^eps = int_D int_H |y-x| W dy dx``.  The grid-stencil layout is in
``stencil.py``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .geometry import Grid, Notch, partial_area, stencil_offsets
from .material import influence_value


class PaddedBonds(eqx.Module):
    """Neighbour table ``(N, K)`` with a mask (the reference layout)."""

    neighbours: jnp.ndarray  # (N, K) int32; a free slot points at the node itself
    valid: jnp.ndarray  # (N, K) bool
    coef: jnp.ndarray  # (N, K)  J(r/eps)/(eps^3 pi) V_i V_j Vbar_ij
    sqrt_r: jnp.ndarray  # (N, K)
    inv_r: jnp.ndarray  # (N, K)
    unit: jnp.ndarray  # (N, K, 2) e = (x_j - x_i)/|x_j - x_i|
    crossing: jnp.ndarray  # (N, K) bool
    near_line: jnp.ndarray  # (N,) bool
    node_volume: jnp.ndarray  # (N, 1)
    x1: jnp.ndarray  # (N,)

    @property
    def capacity(self) -> int:
        return self.neighbours.shape[1]

    @property
    def state_shape(self) -> tuple:
        return (self.neighbours.shape[0], 2)

    @property
    def energy_scale(self) -> float:
        """Full-body energies over the integrated part's (1: the whole body)."""
        return 1.0

    def to_state(self, u):
        return jnp.asarray(u)

    def from_state(self, s):
        return s

    def node_values(self, field):
        return field

    def bond_strain(self, u):
        du = u[self.neighbours] - u[:, None, :]
        return jnp.sum(du * self.unit, axis=-1) * self.inv_r

    def node_any(self, mask):
        return jnp.any(mask, axis=1)

    def node_sum(self, t):
        return jnp.sum(t, axis=1)

    @property
    def bond_weight(self):
        return jnp.where(self.valid, self.coef, 0.0)

    def node_weight(self, mask):
        """Per node: the ``bond_weight`` of its bonds in the bond-shaped ``mask``."""
        return self.node_sum(jnp.where(mask, self.bond_weight, 0.0))

    @property
    def n_bonds(self) -> int:
        """Number of unique bonds (pairs)."""
        return int(np.asarray(self.valid).sum()) // 2


def grid_bond_table(grid: Grid, horizon: float, influence: str, notches: tuple[Notch, ...]):
    """Bonds of a grid as numpy arrays over the full stencil (both directions).

    Returns ``(offsets (K, 2), valid (K, nx, ny))``: slot ``k`` of node ``p`` is the bond to
    ``p + offsets[k]``; it is valid when both nodes exist and no notch cuts the segment."""
    m = horizon / grid.h
    offsets = stencil_offsets(m, half=False)
    return offsets, valid_bonds(grid, offsets, notches)


def valid_bonds(grid: Grid, offsets: np.ndarray, notches) -> np.ndarray:
    """``(B, nx, ny)``: whether the bond from each grid node along each offset exists (both
    ends active nodes, not crossing a notch)."""
    nx, ny = grid.nx, grid.ny
    pts = grid.points
    valid = np.zeros((len(offsets), nx, ny), bool)
    I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    for k, (dx, dy) in enumerate(offsets):
        I2, J2 = I + dx, J + dy
        inside = (I2 >= 0) & (I2 < nx) & (J2 >= 0) & (J2 < ny)
        ok = inside & grid.active
        ok[inside] &= grid.active[I2[inside], J2[inside]]
        if notches:
            q = pts + np.array([dx, dy]) * grid.h
            for notch in notches:
                ok &= ~notch.cuts(pts, q)
        valid[k] = ok
    return valid


def bond_weight(r, horizon: float, h: float, influence: str):
    """``J(r/eps)/(eps^3 pi) * h^4 * Vbar(r)``: the weight of one ordered pair."""
    return influence_value(influence, r / horizon) / (horizon**3 * np.pi) * h**4 * partial_area(r, horizon, h)


def padded_bonds(grid: Grid, horizon: float, influence: str, notches: tuple[Notch, ...] = (),
                 dtype=jnp.float64, line_y: float = 0.0) -> PaddedBonds:
    """Build the padded neighbour table of a grid body (capacity = full stencil size);
    ``line_y`` places the line of the crossing and near-line masks."""
    offsets, valid = grid_bond_table(grid, horizon, influence, notches)
    I, J = grid.active_index
    N = len(I)
    index = -np.ones((grid.nx, grid.ny), np.int64)
    index[I, J] = np.arange(N)
    K = len(offsets)
    nbr = np.empty((N, K), np.int64)
    ok = np.empty((N, K), bool)
    for k, (dx, dy) in enumerate(offsets):
        ok[:, k] = valid[k][I, J]
        I2 = np.clip(I + dx, 0, grid.nx - 1)
        J2 = np.clip(J + dy, 0, grid.ny - 1)
        nbr[:, k] = np.where(ok[:, k], index[I2, J2], np.arange(N))
    r = np.linalg.norm(offsets, axis=1) * grid.h
    unit = offsets / np.linalg.norm(offsets, axis=1)[:, None]
    y = grid.positions[:, 1] - line_y
    cross = (y[:, None] < 0) != (y[nbr] < 0)
    f = lambda a: jnp.asarray(np.broadcast_to(a, (N, K)).copy(), dtype)
    return PaddedBonds(
        neighbours=jnp.asarray(nbr, jnp.int32), valid=jnp.asarray(ok),
        coef=f(bond_weight(r, horizon, grid.h, influence)), sqrt_r=f(np.sqrt(r)), inv_r=f(1.0 / r),
        unit=jnp.asarray(np.broadcast_to(unit, (N, K, 2)).copy(), dtype),
        crossing=jnp.asarray(cross & ok), near_line=jnp.asarray(np.abs(y) < horizon), node_volume=jnp.full((N, 1), grid.h**2, dtype),
        x1=jnp.asarray(grid.positions[:, 0], dtype))
