"""Uniform square grids, the horizon stencil, partial areas and notches (host-side numpy).

Nodes sit at cell centres ``x_i = x0 + (i + 1/2) h``, ``y_j = y0 + (j + 1/2) h`` of a
``nx`` by ``ny`` grid; arrays over the grid are indexed ``[i, j]`` (x first).  Neighbours are
strict, ``|x_j - x_i| < eps`` (NLMech), and each bond carries the partial-area factor

    Vbar(r) = 1                      if r <= eps - h/2,
              (eps + h/2 - r) / h    otherwise

(NOTES.md, "Discretisation used by the authors' codes").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Notch:
    """An open rectangle ``x0 < x < x1, y0 < y < y1`` cut out of the body (m).

    Nodes inside it are removed and bonds whose segment passes through it are dropped."""

    x0: float
    x1: float
    y0: float
    y1: float

    def contains(self, p: np.ndarray) -> np.ndarray:
        x, y = p[..., 0], p[..., 1]
        return (x > self.x0) & (x < self.x1) & (y > self.y0) & (y < self.y1)

    def cuts(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Whether the segment ``p -> q`` passes through the open rectangle (Liang-Barsky)."""
        p = np.asarray(p, float)
        d = np.asarray(q, float) - p
        t0 = np.zeros(np.broadcast_shapes(p.shape[:-1], d.shape[:-1]))
        t1 = np.ones_like(t0)
        tiny = 1e-12
        for axis, (lo, hi) in enumerate(((self.x0, self.x1), (self.y0, self.y1))):
            pa, da = p[..., axis], d[..., axis]
            with np.errstate(divide="ignore", invalid="ignore"):
                ta = (lo - pa) / da
                tb = (hi - pa) / da
            moving = np.abs(da) > tiny
            enter = np.where(moving, np.minimum(ta, tb), np.where((pa > lo) & (pa < hi), -np.inf, np.inf))
            leave = np.where(moving, np.maximum(ta, tb), np.where((pa > lo) & (pa < hi), np.inf, -np.inf))
            t0 = np.maximum(t0, enter)
            t1 = np.minimum(t1, leave)
        return t1 - t0 > 1e-9


@dataclass(frozen=True)
class Slit:
    """A pre-crack along the line ``x2 = y`` for ``x0 < x1 < x1_end`` (m): no node is removed;
    bonds whose segment crosses it are dropped (NLMech's pre-cracks)."""

    x0: float
    x1: float
    y: float = 0.0

    def contains(self, p: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(p)[:-1], bool)

    def cuts(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        p = np.asarray(p, float)
        q = np.asarray(q, float)
        py, qy = p[..., 1] - self.y, q[..., 1] - self.y
        across = (py * qy) < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = p[..., 0] + (-py) / (qy - py) * (q[..., 0] - p[..., 0])
        return across & (xc > self.x0) & (xc < self.x1)


@dataclass(frozen=True)
class Grid:
    """A uniform grid of ``nx * ny`` cells of side ``h`` with lower-left corner ``(x0, y0)``,
    and the mask of cells that hold a node (cells inside a notch hold none)."""

    nx: int
    ny: int
    h: float
    x0: float
    y0: float
    active: np.ndarray  # (nx, ny) bool

    @property
    def xs(self) -> np.ndarray:
        return self.x0 + (np.arange(self.nx) + 0.5) * self.h

    @property
    def ys(self) -> np.ndarray:
        return self.y0 + (np.arange(self.ny) + 0.5) * self.h

    @property
    def points(self) -> np.ndarray:
        """``(nx, ny, 2)`` cell centres, m."""
        X, Y = np.meshgrid(self.xs, self.ys, indexing="ij")
        return np.stack([X, Y], axis=-1)

    @property
    def active_index(self) -> tuple[np.ndarray, np.ndarray]:
        """``(I, J)`` grid indices of the nodes, in the order of ``positions``."""
        return np.nonzero(self.active)

    @property
    def positions(self) -> np.ndarray:
        """``(N, 2)`` node positions, m."""
        return self.points[self.active_index]


def rectangle_grid(width: float, height: float, h: float, x0: float = 0.0, y0: float = 0.0,
                   notches: tuple[Notch, ...] = ()) -> Grid:
    """Cell-centred grid over ``[x0, x0+width] x [y0, y0+height]``; ``h`` must divide both."""
    nx, ny = int(round(width / h)), int(round(height / h))
    if abs(nx * h - width) > 1e-9 * width or abs(ny * h - height) > 1e-9 * height:
        raise ValueError(f"the grid spacing h = {h:g} m must divide the domain {width:g} x {height:g} m")
    grid = Grid(nx, ny, h, x0, y0, np.ones((nx, ny), bool))
    active = np.ones((nx, ny), bool)
    for notch in notches:
        active &= ~notch.contains(grid.points)
    return Grid(nx, ny, h, x0, y0, active)


def stencil_offsets(m: float, half: bool) -> np.ndarray:
    """Integer offsets ``d != 0`` with ``|d| h < eps = m h`` (strict).

    ``half=True`` keeps one of each pair ``{d, -d}`` (``dy > 0``, or ``dy == 0`` and
    ``dx > 0``): the unique bonds of a grid."""
    R = int(np.ceil(m))
    out = []
    for dy in range(-R, R + 1):
        for dx in range(-R, R + 1):
            if (dx, dy) == (0, 0) or dx * dx + dy * dy >= m * m * (1 - 1e-12):
                continue
            if half and not (dy > 0 or (dy == 0 and dx > 0)):
                continue
            out.append((dx, dy))
    return np.array(out, dtype=int)


def partial_area(r, horizon: float, h: float):
    """``Vbar(r)``: the fraction of a neighbour cell inside the horizon (NLMech)."""
    r = np.asarray(r, float)
    return np.where(r <= horizon - 0.5 * h, 1.0, (horizon + 0.5 * h - r) / h)
