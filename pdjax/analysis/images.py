"""A snapshot on its full grid: node fields scattered onto the cells of the body, a mirrored
half reflected across ``x2 = 0``.

Node ``(i, j)`` lies at the cell centre ``(x0 + (i + 1/2) h, y0 + (j + 1/2) h)``; a cell
without a node (the notch, the missing half before mirroring) holds ``-1`` in ``soft`` and
NaN in ``u``.  ``restrict`` averages a fine grid's field onto a coarser nested one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class FieldImage:
    """A snapshot on its full grid: cell ``(i, j)`` centred at ``(x0 + (i+1/2) h, y0 + (j+1/2) h)``.

    Attributes:
        h, x0, y0: spacing and lower-left corner of the grid, m.
        soft: ``(nx, ny)`` int8, 1 in ``SZ``, 0 outside it, -1 where there is no node.
        u: ``(nx, ny, 2)`` displacement, m, NaN where there is no node.
        t: the snapshot time, s.
    """

    h: float
    x0: float
    y0: float
    soft: np.ndarray
    u: np.ndarray
    t: float = float("nan")

    @property
    def xs(self) -> np.ndarray:
        return self.x0 + (np.arange(self.soft.shape[0]) + 0.5) * self.h

    @property
    def ys(self) -> np.ndarray:
        return self.y0 + (np.arange(self.soft.shape[1]) + 0.5) * self.h

    @property
    def line_row(self) -> int:
        """Index of the first row above ``x2 = 0``."""
        return int(round(-self.y0 / self.h))


def cell_indices(points, h: float, x0: float, y0: float) -> tuple[np.ndarray, np.ndarray]:
    """``(i, j)`` of the grid cells (spacing ``h``, corner ``(x0, y0)``) containing ``points``."""
    p = np.asarray(points, float)
    return (np.floor((p[:, 0] - x0) / h + 1e-9).astype(np.int64),
            np.floor((p[:, 1] - y0) / h + 1e-9).astype(np.int64))


def field_image(positions, u, softening, h: float, origin, shape, symmetric: bool, t: float = float("nan")):
    """Scatter node fields onto the full grid; a mirrored half is reflected across ``x2 = 0``
    (``u1`` even, ``u2`` odd, ``SZ`` even)."""
    x0, y0 = origin
    nx, ny = shape
    i, j = cell_indices(positions, h, x0, y0)
    soft = np.full((nx, ny), -1, np.int8)
    img = np.full((nx, ny, 2), np.nan)
    s = np.asarray(softening, bool).astype(np.int8)
    u = np.asarray(u, float)
    soft[i, j] = s
    img[i, j] = u
    if symmetric:
        jm = 2 * int(round(-y0 / h)) - 1 - j
        ok = (jm >= 0) & (jm < ny)
        soft[i[ok], jm[ok]] = s[ok]
        img[i[ok], jm[ok], 0] = u[ok, 0]
        img[i[ok], jm[ok], 1] = -u[ok, 1]
    return FieldImage(float(h), float(x0), float(y0), soft, img, float(t))



def restrict(fine_u: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean of the ``r x r`` fine cells of each coarse cell.

    Returns:
        ``(mean (nx/r, ny/r, 2), complete (nx/r, ny/r) bool)``: ``complete`` where all
        ``r^2`` fine cells hold a node.
    """
    nx, ny, c = fine_u.shape
    blocks = fine_u[: nx // r * r, : ny // r * r].reshape(nx // r, r, ny // r, r, c)
    finite = np.isfinite(blocks).all(axis=-1)
    complete = finite.all(axis=(1, 3))
    count = finite.sum(axis=(1, 3))[..., None]
    total = np.where(finite[..., None], blocks, 0.0).sum(axis=(1, 3))
    mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return mean, complete
