"""XDMF 3 description of a results file, for ParaView (Xdmf3 reader) and meshio.

``write_xdmf("run.h5")`` writes ``run.xdmf`` and a small companion ``run.xdmf.h5`` next to
it. The XDMF is a temporal collection with one ``Uniform`` grid per snapshot: a
``Polyvertex`` topology over the N nodes, an ``XY`` geometry that points at
``run.h5:/mesh/positions`` (m), a ``Time`` (s, from ``/snapshots/t``; the snapshot index
where ``t`` is absent) and one node-centred ``Attribute`` per snapshot field of shape
``(S, N)`` or ``(S, N, c)`` (u in m, v in m/s, damage, softening, failed, ...). Files are
referenced by names relative to the XDMF, so the three files can be moved together.

Why a companion file: meshio's ``TimeSeriesReader`` (meshio 5.3) resolves a ``DataItem``
only as XML or binary text or as one whole HDF5 dataset (``file.h5:/path`` read with
``[()]``); it supports no ``HyperSlab`` or other slicing item, so a HyperSlab selecting
snapshot k of ``/snapshots/u`` would be read by ParaView but not by meshio. Instead each
``(field, k)`` pair is an HDF5 *virtual dataset* ``/snapshots/<field>/<k>`` in the companion,
mapped onto ``run.h5:/snapshots/<field>[k]``. It holds no copy of the data (about 500
bytes per mapping), both readers see a plain per-snapshot dataset, and HDF5 (>= 1.10, as
in ParaView and h5py) resolves the relative source name from the companion's folder. The
companion also holds the connectivity ``/topology`` (N, 1), the node indices 0..N-1.

Types: bool fields (stored by h5py as an HDF5 enum) are exposed as ``UInt`` precision 1
(0/1); the virtual dataset's uint8 type makes HDF5 convert when reading, so meshio gets
uint8 arrays and ParaView ``unsigned char``. Other fields keep their type. Vectors are
referenced as stored, with no padding: ``(S, N, 2)`` and ``(S, N, 3)`` fields are
``AttributeType="Vector"`` with dimensions ``N 2`` / ``N 3``, other widths ``Matrix``.
XDMF's Vector means 3 components: ParaView's legacy XDMF reader pads a 2-component one
with z = 0 (a usable vector for Warp By Vector), the Xdmf3 reader keeps it as a
2-component array (X, Y, Magnitude; to warp, use a Calculator ``u_X*iHat + u_Y*jHat``),
meshio returns the (N, 2) array. (``Matrix`` would break the legacy reader, ``None`` it
rejects.) Float virtual datasets have NaN as fill value: HDF5 returns the fill value for
a source it cannot open, so an unreadable ``run.h5`` shows NaN rather than zeros (the
geometry, read from ``run.h5`` itself, fails loudly first).

A run still being written: the number of snapshots S is read when ``write_xdmf`` is called
(the shortest of the snapshot datasets, so a half-appended frame is left out); call it
again to describe the snapshots added since. Both files are replaced atomically. While the
writer holds ``run.h5`` open, readers need ``HDF5_USE_FILE_LOCKING=FALSE``.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}


def _open(path):
    """Open read-only; a file that a writer holds locked is opened without locking."""
    try:
        return h5py.File(path, "r")
    except OSError:
        return h5py.File(path, "r", locking=False)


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
    ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, shape)), Format="HDF",
                  DataType=_TYPES[dtype.kind], Precision=str(dtype.itemsize)).text = ref


def write_xdmf(h5_path, xdmf_path=None) -> str:
    """Write an XDMF 3 time series of the node fields of a results file.

    Args:
        h5_path: the results file (HDF5, layout in ``pdjax.io.hdf5``).
        xdmf_path: the XDMF file to write; default ``h5_path`` with suffix ``.xdmf``. Its
            companion ``<xdmf_path>.h5`` (virtual datasets, see the module docstring) is
            written next to it.

    Returns:
        The path of the XDMF file, as a string.

    Raises:
        ValueError: the file has no snapshot yet, or a relative file name contains ":".
    """
    h5_path = Path(h5_path).resolve()
    xdmf_path = (Path(xdmf_path) if xdmf_path is not None else h5_path.with_suffix(".xdmf")).resolve()
    side_path = xdmf_path.with_name(xdmf_path.name + ".h5")
    if side_path == h5_path:
        raise ValueError(f"the companion file {side_path} would overwrite the results file")
    rel_h5 = Path(os.path.relpath(h5_path, xdmf_path.parent)).as_posix()
    if ":" in rel_h5 or ":" in side_path.name:
        raise ValueError("XDMF file references cannot contain ':'")

    with _open(h5_path) as f:
        positions = f["mesh/positions"]
        (n, dim), pos_dtype = positions.shape, positions.dtype
        snaps = f["snapshots"] if "snapshots" in f else {}
        fields = {}
        for name, ds in snaps.items():
            if (isinstance(ds, h5py.Dataset) and ds.ndim in (2, 3) and ds.shape[1] == n
                    and ":" not in name and (ds.dtype == bool or ds.dtype.kind in "iu"
                                             or ds.dtype.kind == "f" and ds.dtype.itemsize in (4, 8))):
                fields[name] = (ds.shape, np.dtype(np.uint8) if ds.dtype == bool else ds.dtype)
        has_t = "t" in snaps and snaps["t"].ndim == 1
        lengths = [shape[0] for shape, _ in fields.values()] + ([len(snaps["t"])] if has_t else [])
        n_steps = min(lengths, default=0)
        if n_steps == 0:
            raise ValueError(f"{h5_path} has no snapshot yet")
        times = snaps["t"][:n_steps] if has_t else np.arange(n_steps, dtype=float)

    def write_companion(tmp):
        with h5py.File(tmp, "w", libver=("earliest", "v110")) as g:  # HDF5 1.10 readers (ParaView)
            g.create_dataset("topology", data=np.arange(n, dtype=np.int64)[:, None], compression="gzip",
                             shuffle=True)
            for name, (shape, dtype) in fields.items():
                src = h5py.VirtualSource(rel_h5, f"/snapshots/{name}", shape=shape)
                fill = np.nan if dtype.kind == "f" else 0
                for k in range(n_steps):
                    layout = h5py.VirtualLayout(shape=shape[1:], dtype=dtype)
                    layout[...] = src[k]
                    g.create_virtual_dataset(f"snapshots/{name}/{k}", layout, fillvalue=fill)

    root = ET.Element("Xdmf", Version="3.0")
    series = ET.SubElement(ET.SubElement(root, "Domain"), "Grid", Name="snapshots", GridType="Collection",
                           CollectionType="Temporal")
    for k in range(n_steps):
        grid = ET.SubElement(series, "Grid", Name=f"snapshot_{k}", GridType="Uniform")
        topology = ET.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n),
                                 NodesPerElement="1")
        _item(topology, f"{side_path.name}:/topology", (n, 1), np.dtype(np.int64))
        geometry = ET.SubElement(grid, "Geometry", GeometryType="XY" if dim == 2 else "XYZ")
        _item(geometry, f"{rel_h5}:/mesh/positions", (n, dim), pos_dtype)
        ET.SubElement(grid, "Time", Value=repr(float(times[k])))
        for name, (shape, dtype) in fields.items():
            kind = "Scalar" if len(shape) == 2 else "Vector" if shape[2] in (2, 3) else "Matrix"
            attribute = ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center="Node")
            _item(attribute, f"{side_path.name}:/snapshots/{name}/{k}", shape[1:], dtype)
    ET.indent(root)

    _replace(side_path, write_companion)
    _replace(xdmf_path, lambda tmp: ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True))
    return str(xdmf_path)
