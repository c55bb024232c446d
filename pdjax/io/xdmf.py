"""XDMF 3 description of a results file, for ParaView (the Xdmf3 readers).

``write_xdmf("run.h5")`` writes ``run.xdmf`` and its companion ``run.xdmf.h5`` next to it.
A ParaView user opens ``run.xdmf`` (File > Open, "Xdmf3 Reader S" or "T") and sees the
whole body as a grid of square cells, one per node, at every snapshot time.

The mesh: the nodes sit at the cell centres of a uniform grid of spacing ``h`` (the file's
attribute), so each node is one cell of a structured grid, a ``3DSMesh`` whose ``XYZ``
geometry is the grid's corner points (``/points`` in the companion; a regular lattice, it
compresses to almost nothing).  A 2-D run is one layer of cells in the z = 0 plane (point
dimensions ``1, ny + 1, nx + 1``); a 3-D position array gives ``nz, ny, nx`` cells.  The
grid is the bounding box of the nodes: cells without a node (holes, the nodes a notch
removed, corners outside the body) are hidden through the cell array ``vtkGhostType``
(32 = HIDDENCELL: ParaView neither draws nor picks them) and hold NaN in float fields, 0 in
the others.  Why not the lighter ``3DCoRectMesh`` (origin and spacing only): ParaView shows
the image data it becomes with its "Slice" representation by default, which ignores
``vtkGhostType`` and paints hidden cells in the NaN colour; a structured grid opens as
"Surface", which hides them.  (``2DCoRectMesh`` lands in the y-z plane, and ParaView 5.11's
Xdmf3 readers read a ``3DRectMesh``'s coordinates as garbage.)

A mirrored run (attributes ``symmetric``, ``mirror_y``: only the half x2 > mirror_y is
stored) is shown whole: the other half is the reflection about x2 = mirror_y, scalars
mirrored, vectors with the x2 component negated (u1, v1 even, u2, v2 odd in x2).  A 3-D run
mirrored about its mid-plane (``mirror_z``: the half x3 > mirror_z stored) is reflected the
same way about x3 = mirror_z with the x3 component negated, and one mirrored about both
(the quarter) is shown as its four images.

Cell arrays (``Center="Cell"``), at each time (s, from ``/snapshots/t``; the snapshot index
where ``t`` is absent): every snapshot field of shape ``(S, N)`` or ``(S, N, c)`` (u in m,
v in m/s, damage, softening, failed, ...; bool fields as 0/1 ``unsigned char``; 2- and
3-component fields as ``Vector``: the Xdmf3 readers keep 2 components, X, Y, Magnitude; to
warp, a Calculator ``u_X*iHat + u_Y*jHat``), ``node`` (the index in ``/mesh/positions`` of
the node a cell shows, -1 for none; a mirrored cell shows its source node), ``mirrored``
(1 on a reflected image; mirrored runs only) and ``vtkGhostType``.

Disk cost: the node arrays of ``run.h5`` are compact (N nodes) and not grid-shaped, so the
companion holds a grid-shaped copy of every snapshot field (``/snapshots/<field>/<k>``,
gzip with shuffle): cells x components x itemsize per field and snapshot before
compression, cells = the bounding box of the whole body (twice the stored nodes for a
mirrored run).  ``pdjax sen --t-end 3e-4`` (the mirrored SEN at eps = 2.5 mm in float32,
31 snapshots of 38,400 nodes shown as 76,800 cells) wrote a 22.7 MB companion beside a
21.5 MB ``sen.h5`` (u and v: 10.9 and 11.2 MB against 9.5 and 9.5 MB, stored raw, in ``sen.h5``).  Files are referenced by names relative to the
XDMF, so the three files can be moved together; the XDMF and companion are written in
HDF5 1.10 formats, which ParaView's HDF5 reads.

A run still being written: the number of snapshots S is read when ``write_xdmf`` is called
(the shortest of the snapshot datasets, so a half-appended frame is left out); call it
again to describe the snapshots added since.  Both files are replaced atomically (written
to a temporary file in the same folder, then renamed).  ``run.h5`` is read as
``io.hdf5.open_results`` does (SWMR while a writer holds it).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

from .hdf5 import open_results

_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}
#: ``vtkGhostType`` value of a cell with no node: ``vtkDataSetAttributes::HIDDENCELL``.
HIDDEN = 32
#: Formats of the companion file: HDF5 1.10 (ParaView's HDF5).
_LIBVER = ("earliest", "v110")


def _replace(path: Path, write) -> None:
    """Write ``path`` through a temporary file in its folder, then rename it into place."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _item(parent, ref: str, shape, dtype: np.dtype) -> None:
    number = "UChar" if dtype == np.uint8 else _TYPES[dtype.kind]  # UChar: ParaView's vtkGhostType type
    ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, shape)), Format="HDF",
                  NumberType=number, Precision=str(dtype.itemsize)).text = ref


def _truthy(value) -> bool:
    return bool(np.asarray(value).item()) if value is not None else False


class CellGrid:
    """The uniform grid whose cell centres are the nodes (and, for a mirrored run, their
    reflections about x2 = ``mirror_y`` and, in 3-D, x3 = ``mirror_z``).

    Attributes:
        corner: (dim,) the grid's lower corner, m.
        h: the spacing, m.
        shape: cells per axis in array order (``ny, nx`` or ``nz, ny, nx``).
        node: int64 array of ``shape``, the node a cell shows (-1: none).
        sign: +1 or -1 per cell: -1 on a reflected image (where an odd component changes sign).
    """

    def __init__(self, positions, h: float, mirror_y: float | None = None, mirror_z: float | None = None):
        positions = np.asarray(positions, np.float64)
        n, dim = positions.shape
        if dim not in (2, 3):
            raise ValueError(f"positions of shape {positions.shape}: expected (N, 2) or (N, 3)")
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"grid spacing h = {h!r}: expected a positive number (the file's attribute h)")
        source = np.arange(n)
        flips = np.zeros((n, dim), bool)  # per point: the axes its image is reflected in
        points = positions
        for axis, at in ((1, mirror_y), (2, mirror_z)):
            if at is None:
                continue
            if axis >= dim:
                raise ValueError("mirror_z: a 2-D run has no x3 to mirror")
            reflected = points.copy()
            reflected[:, axis] = 2.0 * at - reflected[:, axis]
            image = flips.copy()
            image[:, axis] = True
            points, source, flips = (np.concatenate([points, reflected]), np.concatenate([source, source]),
                                     np.concatenate([flips, image]))
        sign = np.where(flips.any(axis=1), -1, 1).astype(np.int8)
        self.h, self.dim = float(h), dim
        self.corner = points.min(axis=0) - 0.5 * h
        exact = (points - self.corner) / h - 0.5
        index = np.rint(exact).astype(np.int64)
        if n and np.max(np.abs(exact - index)) > 1e-3:
            raise ValueError(f"the nodes are not at the cell centres of a uniform grid of spacing h = {h:g} m")
        counts = index.max(axis=0) + 1
        self.shape = tuple(int(c) for c in counts[::-1])  # array order: the last axis is x1
        flat = np.ravel_multi_index(tuple(index[:, ::-1].T), self.shape)
        if len(np.unique(flat)) != len(flat):
            raise ValueError("two nodes (or a node and a mirrored one) fall in one cell of the grid of spacing h")
        self.node = np.full(self.shape, -1, np.int64)
        self.node.flat[flat] = source
        self.sign = np.ones(self.shape, np.int8)
        self.sign.flat[flat] = sign
        self._flat, self._source, self._flips = flat, source, flips
        self.filled = self.node >= 0

    @property
    def points_dims(self) -> tuple:
        """Point dimensions in XDMF order (z, y, x): one z layer for a 2-D grid."""
        return ((1,) if self.dim == 2 else ()) + tuple(s + 1 for s in self.shape)

    def points(self) -> np.ndarray:
        """The grid's corner points, ``points_dims + (3,)`` (x, y, z; z = 0 in 2-D), m."""
        axes = [self.corner[a] + self.h * np.arange(self.shape[self.dim - 1 - a] + 1) for a in range(self.dim)]
        if self.dim == 2:
            axes.append(np.zeros(1))
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        return np.stack([x, y, z], axis=-1)

    def cells(self, values) -> np.ndarray:
        """The node values ``(N,)`` or ``(N, c)`` on the grid: mirrored cells get their source's
        value with the components normal to the mirrors negated (``u2`` reflected in x2,
        ``u3`` in x3); empty cells NaN (floats) or 0."""
        values = np.asarray(values)
        tail = values.shape[1:]
        fill = np.nan if values.dtype.kind == "f" else 0
        out = np.full((int(np.prod(self.shape)),) + tail, fill, values.dtype)
        picked = values[self._source]
        if tail and self._flips.any() and values.dtype.kind in "fi":
            for c in range(min(tail[0], self.dim)):
                picked[self._flips[:, c], c] *= -1
        out[self._flat] = picked
        return out.reshape(self.shape + tail)


def write_xdmf(h5_path, xdmf_path=None) -> str:
    """Write an XDMF 3 time series of the node fields of a results file on its cell grid.

    Args:
        h5_path: the results file (HDF5, layout in ``pdjax.io.hdf5``; attribute ``h`` and, for
            a mirrored run, ``symmetric``, ``mirror_y`` and in 3-D ``mirror_z``).
        xdmf_path: the XDMF file to write; default ``h5_path`` with suffix ``.xdmf``. Its
            companion ``<xdmf_path>.h5`` (the grid-shaped arrays, see the module docstring)
            is written next to it.

    Returns:
        The path of the XDMF file, as a string.

    Raises:
        ValueError: the file has no snapshot yet or no ``h``, its nodes are not the cell
            centres of a uniform grid of spacing ``h``, or a relative file name contains ":".
    """
    h5_path = Path(h5_path).resolve()
    xdmf_path = (Path(xdmf_path) if xdmf_path is not None else h5_path.with_suffix(".xdmf")).resolve()
    side_path = xdmf_path.with_name(xdmf_path.name + ".h5")
    if side_path == h5_path:
        raise ValueError(f"the companion file {side_path} would overwrite the results file")
    if ":" in side_path.name:
        raise ValueError("XDMF file references cannot contain ':'")

    with open_results(h5_path) as f:
        positions = f["mesh/positions"][()]
        n = len(positions)
        if "h" not in f.attrs:
            raise ValueError(f"{h5_path} has no attribute h (the grid spacing)")
        planes = [float(f.attrs.get(k, np.nan)) if _truthy(f.attrs.get("symmetric")) else np.nan
                  for k in ("mirror_y", "mirror_z")]
        mirror = bool(np.isfinite(planes).any())
        grid = CellGrid(positions, float(f.attrs["h"]), *(p if np.isfinite(p) else None for p in planes))
        snaps = f["snapshots"] if "snapshots" in f else {}
        fields = {}
        for name, ds in snaps.items():
            if (isinstance(ds, h5py.Dataset) and ds.ndim in (2, 3) and ds.shape[1] == n and ":" not in name
                    and name not in ("node", "mirrored", "vtkGhostType")
                    and (ds.dtype == bool or ds.dtype.kind in "iu" or ds.dtype.kind == "f" and ds.dtype.itemsize in (4, 8))):
                fields[name] = (ds.shape, np.dtype(np.uint8) if ds.dtype == bool else ds.dtype)
        has_t = "t" in snaps and snaps["t"].ndim == 1
        lengths = [shape[0] for shape, _ in fields.values()] + ([len(snaps["t"])] if has_t else [])
        n_steps = min(lengths, default=0)
        if n_steps == 0:
            raise ValueError(f"{h5_path} has no snapshot yet")
        times = snaps["t"][:n_steps] if has_t else np.arange(n_steps, dtype=float)

    def write_companion(tmp):
        pack = dict(compression="gzip", compression_opts=4, shuffle=True)
        with open_results(h5_path) as f, h5py.File(tmp, "w", libver=_LIBVER) as g:
            g.create_dataset("points", data=grid.points(), **pack)
            g.create_dataset("vtkGhostType", data=np.where(grid.filled, 0, HIDDEN).astype(np.uint8), **pack)
            g.create_dataset("node", data=grid.node.astype(np.int32 if n < 2**31 else np.int64), **pack)
            if mirror:
                g.create_dataset("mirrored", data=(grid.sign < 0).astype(np.uint8), **pack)
            for name, (shape, dtype) in fields.items():
                ds = f["snapshots"][name]
                for k in range(n_steps):
                    g.create_dataset(f"snapshots/{name}/{k}", data=grid.cells(ds[k].astype(dtype)), **pack)

    static = [("node", grid.shape, np.dtype(np.int32 if n < 2**31 else np.int64))]
    if mirror:
        static.append(("mirrored", grid.shape, np.dtype(np.uint8)))
    static.append(("vtkGhostType", grid.shape, np.dtype(np.uint8)))
    root = ET.Element("Xdmf", Version="3.0")
    series = ET.SubElement(ET.SubElement(root, "Domain"), "Grid", Name="snapshots", GridType="Collection",
                           CollectionType="Temporal")
    for k in range(n_steps):
        cell_grid = ET.SubElement(series, "Grid", Name=f"snapshot_{k}", GridType="Uniform")
        ET.SubElement(cell_grid, "Topology", TopologyType="3DSMesh", Dimensions=" ".join(map(str, grid.points_dims)))
        geometry = ET.SubElement(cell_grid, "Geometry", GeometryType="XYZ")
        _item(geometry, f"{side_path.name}:/points", grid.points_dims + (3,), np.dtype(np.float64))
        ET.SubElement(cell_grid, "Time", Value=repr(float(times[k])))
        for name, (shape, dtype) in fields.items():
            tail = shape[2:]
            kind = "Scalar" if not tail else "Vector" if tail[0] in (2, 3) else "Matrix"
            attribute = ET.SubElement(cell_grid, "Attribute", Name=name, AttributeType=kind, Center="Cell")
            _item(attribute, f"{side_path.name}:/snapshots/{name}/{k}", grid.shape + tail, dtype)
        for name, shape, dtype in static:
            attribute = ET.SubElement(cell_grid, "Attribute", Name=name, AttributeType="Scalar", Center="Cell")
            _item(attribute, f"{side_path.name}:/{name}", shape, dtype)
    ET.indent(root)

    _replace(side_path, write_companion)
    _replace(xdmf_path, lambda tmp: ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True))
    return str(xdmf_path)
