"""``pdjax study horizons`` on the command line at a tiny size, and ``--no-cache``."""

import json
import math
import os

import h5py
import pytest

import pdjax.compilation_cache
from pdjax.cli import main

#: One horizon of 10 mm at m = 2 (600 nodes in the mirrored half), 20 us: the release-rate
#: measurement of test_energy_release's float32 scene, whose compiled box balance it shares.
STUDY = ["study", "horizons", "--horizons", "0.01", "--m", "2", "--t-end", "2e-5", "--no-plots", "--quiet"]


@pytest.fixture
def cache_calls(monkeypatch):
    """Calls of ``enable_compilation_cache`` (recorded; the session's JAX config is left alone)."""
    calls = []
    monkeypatch.setattr(pdjax.compilation_cache, "enable_compilation_cache", lambda *a: calls.append(a))
    return calls


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_study_horizons_runs_summarises_and_reads_back(tmp_path, capsys, cache_calls):
    """The study at its defaults but tiny: one resumable float32 file of the mirrored half,
    its release-rate series, summary.json and the two tables on stdout.  At 20 us (load
    ramped to 0.6 MPa) nothing softens: the tip is the notch's, 25.00 mm; the lattice's Gc is
    the target 500 J/m^2 to the float32 rounding of c (6e-8).  The same command again reads
    the finished file back (no run, the same tables).  ``--no-cache`` leaves the compilation
    cache off; without it the cache is turned on once."""
    out = str(tmp_path / "study")
    assert main(["--no-cache", *STUDY, "--out-dir", out]) == 0
    first = capsys.readouterr().out
    assert cache_calls == []
    assert sorted(os.listdir(out)) == ["sen_eps10mm.h5", "sen_eps10mm.xdmf", "sen_eps10mm.xdmf.h5", "summary.json"]
    with h5py.File(os.path.join(out, "sen_eps10mm.h5"), "r") as f:
        a = f.attrs
        assert (a["status"], a["precision"], bool(a["symmetric"]), a["preset"]) == ("complete", "float32", True,
                                                                                      "calibrated")
        assert (a["horizon"], a["m"], a["notch"]) == (0.01, 2.0, "slit")
        assert a["t_end"] == pytest.approx(2e-5, rel=1e-12) and f["series/t"][-1] == pytest.approx(2e-5, rel=1e-12)
        # "auto": 0.4 x the stability limit, shortened to a whole number of steps per 10 us save
        limit = pdjax.critical_time_step(pdjax.sen(0.01, 2, symmetric=True, precision="float32").model)
        assert a["dt"] == pytest.approx(1e-5 / math.ceil(1e-5 / (0.4 * limit)), rel=1e-12)
        assert "energy_release_rate" in f["series"] and f["series/crack_tip"][-1] == pytest.approx(0.025, abs=1e-9)
    s = json.load(open(os.path.join(out, "summary.json")))
    (run,), (kin,) = s["runs"], s["kinetic_relation"]
    assert run["horizon"] == 0.01 and run["complete"] and run["initiation_time"] is None
    assert kin["m"] == 2 and kin["window_us"] is None and kin["Gc_lattice"] == pytest.approx(500.0, rel=6e-8)
    assert "| 10 | complete (20) | 25.00 (at 20 us) | 25.00 (at 20 us) |" in first
    assert "| 10 | 2 | calibrated | - |" in first
    assert main([*STUDY, "--out-dir", out]) == 0
    again = capsys.readouterr().out
    assert cache_calls == [()]
    table = lambda text: [line for line in text.splitlines() if line.startswith("|")]
    assert table(again) == table(first) and len(table(first)) >= 8


def test_enable_compilation_cache_folder_and_off_switch(tmp_path, monkeypatch):
    """The folder is PDJAX_CACHE_DIR (made if missing), every program is kept (no minimum
    compile time or size), and PDJAX_CACHE=off (or 0, no, false) turns it off."""
    import jax

    updates = []
    monkeypatch.setattr(jax.config, "update", lambda *a: updates.append(a))
    folder = tmp_path / "a" / "cache"
    monkeypatch.setenv("PDJAX_CACHE_DIR", str(folder))
    monkeypatch.delenv("PDJAX_CACHE", raising=False)
    from pdjax.compilation_cache import enable_compilation_cache
    assert enable_compilation_cache() == str(folder) and folder.is_dir()
    assert updates == [("jax_compilation_cache_dir", str(folder)), ("jax_persistent_cache_min_compile_time_secs", 0.0),
                       ("jax_persistent_cache_min_entry_size_bytes", 0)]
    for off in ("off", " OFF ", "0", "no", "false"):
        monkeypatch.setenv("PDJAX_CACHE", off)
        assert enable_compilation_cache(str(tmp_path / "other")) is None
    assert len(updates) == 3 and not (tmp_path / "other").exists()
