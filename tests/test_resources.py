"""Refuse what cannot fit (pdjax/dynamics/resources.py): the scene estimate and its refusal
before anything is allocated, and ``check_run``'s disk, memory and time checks."""

import shutil
import time
import warnings
from collections import namedtuple

import numpy as np
import pytest

import pdjax
from pdjax.dynamics import resources
from pdjax.dynamics.resources import (LongRunWarning, ResourceError, check_run, check_scene, count_offsets,
                                      scene_estimate, snapshot_bytes)
from pdjax.model.geometry import stencil_offsets
from pdjax.scenes import builder
from pdjax.scenes.deck import read_deck
from pdjax.scenes.sen import sen_spec


@pytest.fixture
def no_allocation(monkeypatch):
    """Fail if the builder gets as far as its first large allocation (the grid)."""
    def grid(*args, **kwargs):
        raise AssertionError("the grid was allocated")
    monkeypatch.setattr(builder, "rectangle_grid", grid)


@pytest.mark.parametrize("m", [2, 2.5, 3, 3.99, 4, 4.3, 5, 6, 8, 10, 12.7, 20])
def test_offsets_are_counted_exactly_without_enumerating(m):
    assert count_offsets(m, half=True) == len(stencil_offsets(m, half=True))
    assert count_offsets(m, half=False) == len(stencil_offsets(m, half=False))


def test_offsets_of_a_large_m_are_about_pi_m2_over_2():
    t = time.perf_counter()
    n = count_offsets(1000)
    assert time.perf_counter() - t < 0.5
    assert n == pytest.approx(np.pi * 1000**2 / 2, rel=1e-3)


@pytest.mark.parametrize("deck,nodes", [("sen", 38400), ("crack_branching", 32000), ("kalthoff_winkler", 40000)])
def test_estimate_of_the_bundled_decks(deck, nodes):
    """The integrated nodes of the README's table, an upper bound of the unique bonds, and a
    peak near the measured one (module docstring: 614 to 729 MB)."""
    est = scene_estimate(read_deck(deck))
    assert est.nodes == nodes and est.offsets == 22
    assert 0.5e9 < est.host_bytes < 1e9


def test_estimate_bounds_the_built_scene():
    scene = pdjax.load_deck("sen", ["horizon=1e-2"])
    est = scene_estimate(read_deck("sen", ["horizon=1e-2"]))
    assert est.nodes == scene.meta["n_nodes"] and est.bonds >= scene.meta["n_bonds"]
    assert est.slots == int(np.asarray(scene.model.bonds.valid).size)  # every bond slot counted


@pytest.mark.parametrize("make", [
    lambda: pdjax.load_deck("sen", ["horizon=1e-5"]),   # 2.4e9 integrated nodes
    lambda: pdjax.sen(horizon=1e-5),                    # 4.8e9 nodes, the full plate
    lambda: pdjax.load_deck("sen", ["m=1000"]),
    lambda: pdjax.load_deck("sen", ["m=100"]),         # was a MemoryError traceback
    lambda: pdjax.build(sen_spec(horizon=2.5e-3, m=100)),
], ids=["deck-horizon-1e-5", "sen-horizon-1e-5", "m-1000", "m-100", "build-m-100"])
def test_a_scene_past_memory_is_refused_before_allocating(make, no_allocation):
    t = time.perf_counter()
    with pytest.raises(ResourceError) as err:
        make()
    assert time.perf_counter() - t < 2.0
    msg = str(err.value)
    assert "\n" not in msg and "horizon, m: the scene needs about" in msg
    assert "but this machine has" in msg and "refused before allocating" in msg
    assert "allow_large=True" in msg and "--allow-large" in msg
    assert isinstance(err.value, ValueError)  # the command line reports it as an error (rc 2)


def test_the_refusal_names_the_deck_file(no_allocation):
    with pytest.raises(ResourceError, match=r"^sen\.toml: horizon, m: the scene needs about 3\.\d+ TB"):
        pdjax.load_deck("sen", ["horizon=1e-5"])


def test_allow_large_builds_what_the_limit_refuses(monkeypatch):
    monkeypatch.setattr(resources, "memory_limit", lambda: (1e6, "test"))
    monkeypatch.setattr(resources, "_resident", lambda: 0)
    spec = sen_spec(horizon=1e-2)
    with pytest.raises(ResourceError, match=r"but this machine has 1 MB \(test\)"):
        pdjax.build(spec)
    assert pdjax.build(spec, allow_large=True).meta["n_nodes"] == 4800
    with pytest.raises(ResourceError):
        pdjax.load_deck("sen", ["horizon=1e-2"])
    assert pdjax.load_deck("sen", ["horizon=1e-2"], allow_large=True).meta["n_nodes"] == 2400


def test_device_memory_is_checked_on_an_accelerator():
    spec = read_deck("sen")
    with pytest.raises(ResourceError, match=r"of device memory but gpu:0 has 1 MB"):
        check_scene(spec, device=(1e6, "gpu:0"), memory=(1e12, "test"))
    est = check_scene(spec, device=(80e9, "gpu:0"), memory=(1e12, "test"))
    assert est.run_bytes < 80e9
    assert check_scene(spec, device=(1e6, "gpu:0"), allow_large=True) is not None


def test_memory_limit_is_this_machines():
    limit, source = resources.memory_limit()
    assert 0 < limit <= resources.os.sysconf("SC_PHYS_PAGES") * resources.os.sysconf("SC_PAGE_SIZE")
    assert source in ("MemAvailable", "physical memory", "cgroup memory.max")


# --------------------------------------------------------------------------- check_run

SEN_NODES, SEN_BONDS = 38400, 834752  # the SEN deck's integrated nodes and unique bonds
SEN_SNAPSHOT = 38400 * (2 * 8 + 2 * 8 + 8 + 1 + 1)  # u, v, damage, softening, failed in float64


def test_snapshot_bytes():
    assert snapshot_bytes(SEN_NODES, ("u", "v", "damage", "softening", "failed")) == SEN_SNAPSHOT
    assert snapshot_bytes(10, ("u", "damage"), "float32") == 10 * 12


def test_a_short_run_passes_silently(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        est = check_run(2968, SEN_BONDS, 57, 57, SEN_SNAPSHOT, str(tmp_path / "sen.h5"))
    assert est.seconds == pytest.approx(2968 * SEN_BONDS / 2e8)
    assert est.disk_bytes == pytest.approx(57 * SEN_SNAPSHOT + 57 * resources.SERIES_FRAME_BYTES)
    assert est.memory_bytes == pytest.approx(57 * resources.SERIES_FRAME_BYTES)  # snapshots in the file


def test_a_run_past_an_hour_is_warned():
    with pytest.warns(LongRunWarning, match=r"the run is estimated at .* 9e\+08 steps x 8\.35e\+05 bonds at 2e\+08 "
                                            r"bond updates/s \(float64"):
        est = check_run(9e8, SEN_BONDS, 10, 1, SEN_SNAPSHOT)
    assert est.seconds > 3600
    assert issubclass(LongRunWarning, RuntimeWarning)
    with pytest.warns(LongRunWarning, match="5e\\+08 bond updates/s \\(float32"):
        check_run(9e8, SEN_BONDS, 10, 1, SEN_SNAPSHOT, precision="float32", allow_large=True)


def test_output_past_the_free_disk_is_refused(tmp_path, monkeypatch):
    """1e6 frames of the SEN deck, a snapshot each: 1.6 TB uncompressed."""
    asked = []

    def usage(path):
        asked.append(path)
        return namedtuple("usage", "total used free")(100e9, 22e9, 78e9)
    monkeypatch.setattr(shutil, "disk_usage", usage)
    out = tmp_path / "sub" / "sen.h5"  # the folder does not exist yet: its parent is asked
    with pytest.raises(ResourceError, match=r"^out: the run would write about 1\.61 TB to .*sen\.h5 \(1e\+06 frames, "
                                            r"1e\+06 snapshots of 1\.61 MB, uncompressed\), more than the 78 GB free"):
        check_run(53 * 10**6, SEN_BONDS, 10**6, 10**6, SEN_SNAPSHOT, str(out))
    assert asked == [str(tmp_path)]
    with pytest.warns(LongRunWarning):  # 53 steps a frame: 2.6 days at the float64 rate
        est = check_run(53 * 10**6, SEN_BONDS, 10**6, 10**6, SEN_SNAPSHOT, str(out), allow_large=True)
    assert est.disk_bytes == pytest.approx(1e6 * (SEN_SNAPSHOT + resources.SERIES_FRAME_BYTES))


def test_snapshots_held_in_memory_past_it_are_refused():
    with pytest.raises(ResourceError, match=r"^the run would hold about 1\.61 TB in memory \(its snapshots and series"):
        check_run(1000, SEN_BONDS, 10**6, 10**6, SEN_SNAPSHOT, None, memory=20e9)
    # with a file the Result need not keep them (in_memory: the driver says whether it does)
    check_run(1000, SEN_BONDS, 10**6, 10**6, SEN_SNAPSHOT, "x.h5", memory=20e9, disk=1e13)
    with pytest.raises(ResourceError, match="in memory"):
        check_run(1000, SEN_BONDS, 10**6, 10**6, SEN_SNAPSHOT, "x.h5", memory=20e9, disk=1e13, in_memory=True)


@pytest.mark.parametrize("bad", [dict(steps=-1), dict(frames=float("nan")), dict(bonds="many"),
                                 dict(precision="float16")])
def test_check_run_refuses_bad_arguments(bad):
    args = dict(steps=10, bonds=10, frames=2, snapshots=2, snapshot_bytes=10)
    args.update(bad)
    with pytest.raises(ValueError, match="check_run: "):
        check_run(**args)
