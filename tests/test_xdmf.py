"""XDMF export of a results file: each node one cell of a structured grid (3DSMesh),
cells without a node hidden, a mirrored run shown whole.  Read back by parsing the XML and
the companion file with h5py (meshio reads no structured grid); ParaView itself reads it in
``benchmarks/paraview.py`` and h5dump in ``tests/test_file_readers.py``."""

import os
import shutil
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from pdjax.io.xdmf import HIDDEN, write_xdmf

H = 2e-3
NX, NY = 5, 4  # the stored grid; two of its cells are holes
HOLES = {(1, 2), (3, 0)}  # (ix, iy)
S = 3
TIMES = [0.0, 2.5e-6, 5.000000000000001e-6, 7.5e-6]


def _positions(nx=NX, ny=NY, holes=HOLES, y0=0.0):
    cells = [(ix, iy) for iy in range(ny) for ix in range(nx) if (ix, iy) not in holes]
    rng = np.random.default_rng(3)
    cells = [cells[i] for i in rng.permutation(len(cells))]  # node order unrelated to the grid's
    return np.array([[-0.01 + (ix + 0.5) * H, y0 + (iy + 0.5) * H] for ix, iy in cells])


def _fields(k, n):
    """Known values of snapshot k (bool fields as bool)."""
    i = np.arange(n)
    return {
        "u": np.stack([1e-6 * (k + 1) * i, -2e-6 * k * i**2 - 1e-7], axis=1),
        "v": np.stack([0.5 * k + i, np.full(n, -3.25 * k - 1.0)], axis=1),
        "damage": np.clip(0.1 * k * i, 0.0, 1.0),
        "softening": (i + k) % 3 == 0,
        "failed": i < k,
        "strain": (k + 1) * 1e-3 * np.sin(i),
    }


def _append(snaps, k, t, n):
    for name, value in dict(_fields(k, n), t=t).items():
        value = np.asarray(value)
        if name not in snaps:
            tail = value.shape
            snaps.create_dataset(name, shape=(0,) + tail, maxshape=(None,) + tail, dtype=value.dtype,
                                 chunks=(1,) + tail if tail else True, compression="gzip" if tail else None)
        snaps[name].resize(snaps[name].shape[0] + 1, axis=0)
        snaps[name][-1] = value


def _results(path, positions, **attrs):
    with h5py.File(path, "w") as f:
        f.attrs["h"] = H
        for k, v in attrs.items():
            f.attrs[k] = v
        f["mesh/positions"] = positions
        f["mesh/volumes"] = np.full(len(positions), H * H)
        snaps = f.create_group("snapshots")
        for k in range(S):
            _append(snaps, k, TIMES[k], len(positions))
    return path


@pytest.fixture
def results(tmp_path):
    return _results(tmp_path / "run.h5", _positions())


@pytest.fixture
def mirrored(tmp_path):
    # the upper half above x2 = 0.004 of a 5 x 8 body, a hole pair at (1, 2) and its image
    return _results(tmp_path / "run.h5", _positions(y0=0.004), symmetric=True, mirror_y=0.004)


def _read(xdmf):
    """Per snapshot: time, the point dimensions (z, y, x), the lower corner (z, y, x), {name: array}."""
    root = ET.parse(xdmf).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    folder = os.path.dirname(xdmf)
    steps = []
    for grid in root.find("Domain/Grid").findall("Grid"):
        topology, geometry = grid.find("Topology"), grid.find("Geometry")
        assert topology.get("TopologyType") == "3DSMesh" and geometry.get("GeometryType") == "XYZ"
        dims = tuple(int(x) for x in topology.get("Dimensions").split())
        file_name, dataset = geometry.find("DataItem").text.strip().split(":")
        with h5py.File(os.path.join(folder, file_name), "r") as g:
            points = g[dataset][()]  # (z, y, x, 3) corner points
        assert points.shape == dims + (3,)
        origin = [float(points[0, 0, 0, 2]), float(points[0, 0, 0, 1]), float(points[0, 0, 0, 0])]  # z, y, x
        kz, jy, ix = np.meshgrid(*(np.arange(d) for d in dims), indexing="ij")
        np.testing.assert_allclose(points, np.stack([origin[2] + H * ix, origin[1] + H * jy, origin[0] + H * kz], -1),
                                   rtol=0, atol=1e-15)  # a uniform lattice of spacing h
        arrays = {}
        for attribute in grid.findall("Attribute"):
            assert attribute.get("Center") == "Cell"
            item = attribute.find("DataItem")
            name, ref = attribute.get("Name"), item.text.strip()
            assert not ref.startswith("/") and folder not in ref
            file_name, dataset = ref.split(":")
            with h5py.File(os.path.join(folder, file_name), "r") as g:
                arrays[name] = g[dataset][()]
            assert arrays[name].shape == tuple(int(x) for x in item.get("Dimensions").split()), name
            if arrays[name].dtype == np.uint8:
                assert item.get("NumberType") == "UChar", name  # unsigned char: ParaView's ghost type
        steps.append((float(grid.find("Time").get("Value")), dims, origin, arrays))
    return steps


def _cell(origin_zyx, x):
    """(iy, ix) of the cell whose centre is ``x``, from the XDMF's own origin."""
    return (int(round((x[1] - origin_zyx[1]) / H - 0.5)), int(round((x[0] - origin_zyx[2]) / H - 0.5)))


def test_every_node_is_one_cell_and_holes_are_hidden(results):
    xdmf = write_xdmf(results)
    assert xdmf == str(results.with_suffix(".xdmf"))
    positions = h5py.File(results, "r")["mesh/positions"][()]
    steps = _read(xdmf)
    assert len(steps) == S
    for k, (t, dims, origin, arrays) in enumerate(steps):
        assert t == TIMES[k]
        assert dims == (1, NY + 1, NX + 1)
        np.testing.assert_allclose(origin, [0.0, 0.0, -0.01], atol=1e-15)
        expected = _fields(k, len(positions))
        assert set(arrays) == set(expected) | {"node", "vtkGhostType"}
        ghost = arrays["vtkGhostType"]
        assert ghost.shape == (NY, NX) and set(np.unique(ghost)) == {0, HIDDEN}
        assert {(ix, iy) for iy, ix in zip(*np.nonzero(ghost))} == HOLES
        seen = np.zeros((NY, NX), bool)
        for i, x in enumerate(positions):
            cell = _cell(origin, x)
            seen[cell] = True
            assert arrays["node"][cell] == i
            for name, value in expected.items():
                assert np.array_equal(arrays[name][cell], np.asarray(value[i], arrays[name].dtype)), name
        assert np.array_equal(seen, ghost == 0)
        for name in ("u", "v", "damage", "strain"):  # float fields: NaN in the holes
            assert np.isnan(arrays[name][ghost == HIDDEN]).all(), name
        assert (arrays["softening"][ghost == HIDDEN] == 0).all() and arrays["softening"].dtype == np.uint8
        assert (arrays["node"][ghost == HIDDEN] == -1).all()


def test_xml_kinds_and_relative_references_survive_a_move(results, tmp_path, monkeypatch):
    xdmf = write_xdmf(results)
    grid = ET.parse(xdmf).getroot().find("Domain/Grid").find("Grid")
    kinds = {a.get("Name"): a.get("AttributeType") for a in grid.iter("Attribute")}
    assert kinds == {"u": "Vector", "v": "Vector", "damage": "Scalar", "softening": "Scalar", "failed": "Scalar",
                     "strain": "Scalar", "node": "Scalar", "vtkGhostType": "Scalar"}
    before = _read(xdmf)
    moved = tmp_path / "moved"
    moved.mkdir()
    for path in (results, results.with_suffix(".xdmf"), results.with_suffix(".xdmf.h5")):
        shutil.move(path, moved / path.name)
    monkeypatch.chdir(tmp_path.parent)
    after = _read(str(moved / "run.xdmf"))
    for (_, _, _, a), (_, _, _, b) in zip(before, after):
        for name in a:
            np.testing.assert_array_equal(a[name], b[name])
    assert not [p for p in os.listdir(moved) if p.endswith(".tmp")]  # atomic writes leave nothing


def test_a_mirrored_run_is_shown_whole(mirrored):
    xdmf = write_xdmf(mirrored)
    positions = h5py.File(mirrored, "r")["mesh/positions"][()]
    for k, (_, dims, origin, arrays) in enumerate(_read(xdmf)):
        assert dims == (1, 2 * NY + 1, NX + 1)  # both halves
        np.testing.assert_allclose(origin, [0.0, 0.004 - NY * H, -0.01], atol=1e-15)
        ghost = arrays["vtkGhostType"]
        assert (ghost == 0).sum() == 2 * len(positions)
        assert np.array_equal(ghost, ghost[::-1]) and ghost[NY + 2, 1] == HIDDEN and ghost[NY - 3, 1] == HIDDEN
        assert np.array_equal(arrays["mirrored"][:NY], ghost[:NY] == 0) and (arrays["mirrored"][NY:] == 0).all()
        expected = _fields(k, len(positions))
        for i, x in enumerate(positions):
            upper = _cell(origin, x)
            lower = _cell(origin, (x[0], 2 * 0.004 - x[1]))
            assert lower == (2 * NY - 1 - upper[0], upper[1])
            assert arrays["node"][upper] == arrays["node"][lower] == i
            for name in ("damage", "softening", "failed", "strain"):  # scalars: mirrored
                assert arrays[name][lower] == arrays[name][upper] == np.asarray(expected[name][i], arrays[name].dtype)
            for name in ("u", "v"):  # x1 component even, x2 component odd
                np.testing.assert_array_equal(arrays[name][upper], expected[name][i])
                np.testing.assert_array_equal(arrays[name][lower], expected[name][i] * [1.0, -1.0])


def test_three_dimensional_positions_give_a_3d_grid(tmp_path):
    cells = [(ix, iy, iz) for iz in range(2) for iy in range(3) for ix in range(4) if (ix, iy, iz) != (1, 1, 1)]
    positions = (np.array(cells) + 0.5) * H
    path = _results(tmp_path / "run.h5", positions)
    with h5py.File(path, "a") as f:  # 3-component vectors
        del f["snapshots/u"]
        f["snapshots/u"] = np.arange(S * len(positions) * 3, dtype=float).reshape(S, -1, 3)
    _, dims, origin, arrays = _read(write_xdmf(path))[-1]
    assert dims == (3, 4, 5) and origin == [0.0, 0.0, 0.0]
    assert arrays["u"].shape == (2, 3, 4, 3) and arrays["vtkGhostType"][1, 1, 1] == HIDDEN
    assert (arrays["vtkGhostType"] == 0).sum() == len(positions)
    i = cells.index((3, 2, 0))
    np.testing.assert_array_equal(arrays["u"][0, 2, 3], np.arange(3.0) + 3 * i + 2 * 3 * len(positions))


def test_rewrite_after_append(results):
    write_xdmf(results)
    n = len(_positions())
    with h5py.File(results, "a") as f:
        _append(f["snapshots"], S, TIMES[S], n)
        f["snapshots/u"].resize(S + 2, axis=0)  # a frame being appended: left out
    steps = _read(write_xdmf(results))
    assert len(steps) == S + 1 and steps[-1][0] == TIMES[S]


def test_no_snapshot_or_no_grid_raises(tmp_path):
    path = tmp_path / "empty.h5"
    with h5py.File(path, "w") as f:
        f.attrs["h"] = H
        f["mesh/positions"] = _positions()
    with pytest.raises(ValueError, match="no snapshot"):
        write_xdmf(path)
    jitter = np.random.default_rng(0).normal(0.0, 0.2 * H, (len(_positions()), 2))
    off = _results(tmp_path / "off.h5", _positions() + jitter)
    with pytest.raises(ValueError, match="cell centres"):
        write_xdmf(off)
    with h5py.File(off, "a") as f:
        del f.attrs["h"]
    with pytest.raises(ValueError, match="attribute h"):
        write_xdmf(off)
