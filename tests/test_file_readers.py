"""A real results file read by an independent HDF5 reader: h5dump (Debian's hdf5-tools,
HDF5 1.10, as in ParaView) must print exactly the numbers h5py reads, from ``run.h5`` and
through the XDMF's companion file.  (With ``libver="latest"`` h5py's HDF5 2.0 wrote layout
messages HDF5 1.10 rejects: h5dump failed and ParaView read NaN.)

Skipped where h5dump is missing, unless the environment variable CI is set (``.ci/run``
installs hdf5-tools)."""

import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import pdjax

H5DUMP = shutil.which("h5dump")
pytestmark = pytest.mark.skipif(H5DUMP is None and not os.environ.get("CI"),
                                reason="h5dump (hdf5-tools) is not installed")


def h5dump(path, dataset, tmp_path):
    """The values of ``dataset`` as h5dump prints them (17 significant digits), flat."""
    if H5DUMP is None:
        pytest.fail("h5dump is not installed (CI installs hdf5-tools)")
    out = tmp_path / "h5dump.txt"
    proc = subprocess.run([H5DUMP, "-d", dataset, "-m", "%.17g", "-y", "-w", "0", "-o", str(out), str(path)],
                          capture_output=True, text=True, cwd=os.path.dirname(path))
    assert proc.returncode == 0, f"h5dump {dataset}: {proc.stderr[-2000:]}"
    text = out.read_text().replace("TRUE", "1").replace("FALSE", "0")
    return np.array([float(x) for x in re.split(r"[,\s]+", text) if x])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A short real run of the coarse mirrored SEN (eps = 10 mm, m = 3), loaded so that bonds
    soften and fail within 100 us: all five snapshot fields, in float64."""
    out = tmp_path_factory.mktemp("readers") / "run.h5"
    scene = pdjax.sen(horizon=0.01, m=3, f0=3e11, ramp_time=50e-6, symmetric=True)
    pdjax.simulate(scene, t_end=100e-6, dt="auto", save_every=20e-6, out=str(out), progress=False)
    return out


def _compare(path, name, expected, tmp_path):
    got = h5dump(path, name, tmp_path)
    expected = np.asarray(expected)
    assert got.size == expected.size, name
    np.testing.assert_array_equal(got, expected.astype(np.float64).ravel(), err_msg=f"{path.name}:{name}")


def test_h5dump_reads_the_results_file_exactly(run, tmp_path):
    with h5py.File(run, "r") as f:
        assert f.attrs["status"] == "complete" and f.attrs["precision"] == "float64"
        names = ["mesh/positions", "mesh/volumes", "series/t", "series/kinetic_energy", "series/crack_tips",
                 "checkpoint/u"] + [f"snapshots/{k}" for k in f["snapshots"]]
        assert {"u", "v", "damage", "softening", "failed", "t"} <= set(f["snapshots"])
        assert f["snapshots/damage"][-1].max() > 0 and f["snapshots/failed"][-1].any()  # not all zeros
        data = {name: f[name][()] for name in names if name in f}
    for name, value in data.items():
        _compare(run, "/" + name, value, tmp_path)
    assert subprocess.run([H5DUMP, "-H", str(run)], capture_output=True).returncode == 0  # every object


def test_h5dump_reads_the_xdmf_companion_exactly(run, tmp_path):
    xdmf = run.with_suffix(".xdmf")
    refs = sorted({item.text.strip() for item in ET.parse(xdmf).getroot().iter("DataItem")
                   if item.get("Format") == "HDF"})
    assert refs and any("/damage" in r for r in refs)
    for ref in refs:
        file_name, name = ref.split(":")
        path = run.parent / file_name
        with h5py.File(path, "r") as f:  # h5py (HDF5 2.0) resolves the same item
            value = f[name][()]
        _compare(path, name, value, tmp_path)


def test_the_companion_shows_the_whole_mirrored_body(run):
    """Each stored node is one cell of the grid, and its mirror image another (u2, v2 negated)."""
    with h5py.File(run, "r") as f, h5py.File(run.with_suffix(".xdmf.h5"), "r") as g:
        n = len(f["mesh/positions"])
        node, mirrored = g["node"][()], g["mirrored"][()] == 1
        stored = (node >= 0) & ~mirrored
        assert stored.sum() == mirrored.sum() == n and sorted(node[stored]) == list(range(n))
        for k in range(len(f["snapshots/t"])):
            for name, odd in (("u", [1.0, -1.0]), ("v", [1.0, -1.0]), ("damage", 1.0), ("failed", 1)):
                nodes, cells = f["snapshots"][name][k], g[f"snapshots/{name}/{k}"][()]
                np.testing.assert_array_equal(cells[stored], nodes[node[stored]], err_msg=name)
                np.testing.assert_array_equal(cells[mirrored], nodes[node[mirrored]] * odd, err_msg=name)
