"""The command line ends every error a user can cause in one line that names its cause.

Each test names the 0.3.0 behaviour it replaces (issue 18, "Trust")."""

import ast
import os
import subprocess
import sys

import numpy as np
import pytest

import pdjax
from pdjax.cli import _tip_count, main

SMALL = ["--horizon", "0.01", "--t-end", "2e-5", "--save-every", "1e-5", "--no-plot", "--no-release-rate",
         "--quiet"]


def _one_line(err: str) -> str:
    """The error message: one line (progress and the scene's summary line aside), no traceback."""
    assert "Traceback" not in err, err
    lines = [line for line in err.strip().splitlines() if line.startswith("pdjax: ")]
    assert len(lines) == 1, err
    return lines[0]


def test_a_time_step_that_is_not_a_number_names_dt(capsys):
    """0.3.0: ``--dt fast`` ended in 'could not convert string to float' from deep in the run."""
    with pytest.raises(SystemExit) as stop:
        main(["sen", "--dt", "fast"])
    assert stop.value.code == 2
    assert "argument --dt: a time step in s" in capsys.readouterr().err


def test_a_deck_time_step_past_the_limit_names_run_dt(tmp_path, capsys):
    """0.3.0: ``dt = 1.0`` in a deck said 'dt = 1 s is above the stability limit', no key."""
    assert main(["run", "sen", "--set", "horizon=0.01", "--set", "run.dt=1.0", "--out", str(tmp_path / "s.h5")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "run.dt" in line and "stability limit" in line


@pytest.mark.parametrize("error,code,text", [
    (KeyboardInterrupt(), 130, "interrupted"),
    (MemoryError(), 3, "out of memory"),
    (pdjax.SimulationError("the state became NaN/Inf at step 7"), 1, "the run stopped: the state became NaN/Inf"),
    (OSError("Unable to synchronously open file\n(truncated file)"), 1, "OSError: Unable to synchronously open"),
])
def test_errors_of_a_run_end_in_one_line(tmp_path, capsys, monkeypatch, error, code, text):
    """0.3.0 printed a traceback for SimulationError, KeyboardInterrupt, MemoryError and h5py errors."""
    def stopped(*args, **kwargs):
        raise error
    monkeypatch.setattr(pdjax, "simulate", stopped)
    assert main(["sen", *SMALL, "--out", str(tmp_path / "s.h5")]) == code
    assert text in _one_line(capsys.readouterr().err)


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_a_second_run_keeps_the_first_unless_overwrite(tmp_path, capsys):
    """0.3.0 replaced an existing results file without a word."""
    out = str(tmp_path / "s.h5")
    assert main(["sen", *SMALL, "--out", out]) == 0
    first = pdjax.read_results(out).attrs["wall_s"]
    capsys.readouterr()
    assert main(["sen", *SMALL, "--out", out]) == 2
    assert "--overwrite" in _one_line(capsys.readouterr().err)
    assert pdjax.read_results(out).attrs["wall_s"] == first
    assert main(["sen", *SMALL, "--out", out, "--overwrite"]) == 0
    assert main(["sen", *SMALL, "--out", out, "--resume"]) == 0  # complete: read back, not recomputed


def test_a_mirrored_run_counts_the_image_of_each_tip_off_the_mirror_line():
    """0.3.0: the mirrored branching deck reported '1 tips' for its two branches."""
    class Scene:
        meta = {"symmetric": True, "mirror_y": 0.0, "horizon": 1e-3}
    tips = np.full((8, 2), np.nan)
    tips[0] = (0.06, 0.004)             # a branch above the line: its image is the other branch
    assert _tip_count(Scene, tips) == 2
    tips[1] = (0.03, 0.0002)            # a tip on the mirror line is its own image
    assert _tip_count(Scene, tips) == 3
    Scene.meta = {"symmetric": False}
    assert _tip_count(Scene, tips) == 2


# XLA_FLAGS: only the command line adds --xla_cpu_prefer_vector_width, never over a user's own
# value, never once JAX has started, not with --no-vector-width, and never at ``import pdjax``.
# Each case is a fresh process (XLA reads XLA_FLAGS when its backend starts, once per process).
# ``sen --devices 0`` is refused (exit 2) right after the flag is set, before anything runs.
XLA_CHECK = """
import os, sys
seen = [os.environ.get("XLA_FLAGS")]
import pdjax, pdjax.cli
seen.append(os.environ.get("XLA_FLAGS"))
assert pdjax.cli.main(sys.argv[1].split() + ["sen", "--devices", "0"]) == 2
seen.append(os.environ.get("XLA_FLAGS"))
if sys.argv[2] == "started":
    import jax.numpy as jnp
    jnp.zeros(1).block_until_ready()  # a backend starts, reading XLA_FLAGS
    assert pdjax.cli.main(["sen", "--devices", "0"]) == 2
    seen.append(os.environ.get("XLA_FLAGS"))
print(repr(seen))
"""
WIDE = "--xla_cpu_prefer_vector_width=512"


@pytest.mark.parametrize("flags,options,then,expected", [
    (None, "", "", WIDE),  # the command line's setting
    ("--xla_cpu_prefer_vector_width=256", "", "", "--xla_cpu_prefer_vector_width=256"),  # the user's wins
    ("--xla_force_host_platform_device_count=2", "", "",
     "--xla_force_host_platform_device_count=2 " + WIDE),  # other flags are kept
    (None, "--no-vector-width", "started", None),  # off; and once JAX runs, too late to set
])
def test_xla_flags_change_only_on_the_command_line_and_never_over_the_user(flags, options, then, expected):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if flags is not None:
        env["XLA_FLAGS"] = flags
    proc = subprocess.run([sys.executable, "-c", XLA_CHECK, options, then or "-"], env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    seen = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    assert seen[0] == seen[1] == flags  # import pdjax (and pdjax.cli) changes nothing
    assert seen[2:] == [expected] * (len(seen) - 2)
