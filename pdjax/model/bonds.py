"""The padded bond layout, ``PaddedBonds``: a neighbour table of static capacity ``K`` with
a mask, over the ``N`` nodes (the general reference layout; the interface is
``layout.BondLayout``, the grid-stencil layout is ``stencil.py``).  Each pair appears in
the rows of both of its nodes, as in ``PD^eps = int_D int_H |y-x| W dy dx``.  Also here:
the bond table of a grid and the weight of one bond, which both layouts build from.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .geometry import Grid, Notch, partial_area, stencil_offsets
from .layout import BondLayout
from .material import influence_value


class PaddedBonds(BondLayout):
    """Neighbour table ``(N, K)`` with a mask (the reference layout).  State arrays are
    ``(N, 2)``, node arrays ``(N,)``, bond arrays ``(N, K)``."""

    neighbours: jnp.ndarray  # (N, K) int32; a free slot points at the node itself
    valid: jnp.ndarray  # (N, K) bool
    coef: jnp.ndarray  # (N, K)  J(r/eps)/(eps^3 pi) V_i V_j Vbar_ij
    sqrt_r: jnp.ndarray  # (N, K)
    inv_r: jnp.ndarray  # (N, K)
    unit: jnp.ndarray  # (N, K, 2) e = (x_j - x_i)/|x_j - x_i|
    node_volume: jnp.ndarray  # (N, 1)

    @property
    def capacity(self) -> int:
        return self.neighbours.shape[1]

    @property
    def state_shape(self) -> tuple:
        return (self.neighbours.shape[0], 2)

    @property
    def dim(self) -> int:
        return 2

    @property
    def energy_scale(self) -> float:
        return 1.0

    def to_state(self, u):
        return jnp.asarray(u)

    def from_state(self, s):
        return s

    def to_nodes(self, values):
        return jnp.asarray(values)

    def node_values(self, field):
        return field

    def component(self, s, c: int):
        return s[:, c]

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
        return self.node_sum(jnp.where(mask, self.bond_weight, 0.0))

    @property
    def n_bonds(self) -> int:
        return int(np.asarray(self.valid).sum()) // 2

    def bonds_between(self, grid, fixed):
        I, J = grid.active_index
        own = fixed[I, J]
        return ~own[:, None] & ~own[np.asarray(self.neighbours)]

    def bonds_crossing(self, grid, line_y: float):
        y = grid.positions[:, 1] - line_y
        nbr = np.asarray(self.neighbours)
        return ((y[:, None] < 0) != (y[nbr] < 0)) & np.asarray(self.valid)

    def gershgorin_bound(self, stiffness) -> float:
        """Each pair is stored at both nodes: the row sum of component ``a`` at node ``i`` is
        ``sum_j 2 k_ij |e_a| (|e_x| + |e_y|)``."""
        e = np.abs(np.asarray(self.unit))
        k = stiffness(2.0 * np.asarray(self.coef), np.asarray(self.inv_r)) * np.asarray(self.valid)
        rows = np.stack([(2 * k * e[..., a] * e.sum(-1)).sum(1) for a in (0, 1)], -1)
        return float((rows / np.asarray(self.node_volume)).max())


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
                 dtype=jnp.float64) -> PaddedBonds:
    """Build the padded neighbour table of a grid body (capacity = full stencil size)."""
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
    f = lambda a: jnp.asarray(np.broadcast_to(a, (N, K)).copy(), dtype)
    return PaddedBonds(
        neighbours=jnp.asarray(nbr, jnp.int32), valid=jnp.asarray(ok),
        coef=f(bond_weight(r, horizon, grid.h, influence)), sqrt_r=f(np.sqrt(r)), inv_r=f(1.0 / r),
        unit=jnp.asarray(np.broadcast_to(unit, (N, K, 2)).copy(), dtype),
        node_volume=jnp.full((N, 1), grid.h**2, dtype))
