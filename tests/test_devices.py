"""``pdjax.parallel.devices.initialize``: the distributed settings from arguments or the
environment, without starting a cluster (``jax.distributed.initialize`` is replaced by a
recorder); ``backend_started``, which must answer without starting JAX or changing its settings."""

import os
import pathlib
import subprocess
import sys

import jax
import pytest

from pdjax.parallel import devices


@pytest.fixture
def joined(monkeypatch):
    """Calls of ``jax.distributed.initialize`` (recorded, not made); the PDJAX_ variables unset."""
    calls = []
    monkeypatch.setattr(jax.distributed, "initialize", lambda **kw: calls.append(kw))
    monkeypatch.setattr(jax.config, "update", lambda *a: calls.append(a))  # keep the session's config
    for var in devices.ENV.values():
        monkeypatch.delenv(var, raising=False)
    return calls


def test_initialize_reads_the_environment(joined, monkeypatch):
    """The three variables become jax.distributed.initialize's arguments, the counts as int."""
    monkeypatch.setenv("PDJAX_COORDINATOR", "node7:4321")
    monkeypatch.setenv("PDJAX_NUM_PROCESSES", "4")
    monkeypatch.setenv("PDJAX_PROCESS_ID", " 2 ")
    devices.initialize()
    kw = [c for c in joined if isinstance(c, dict)]
    assert kw == [{"coordinator_address": "node7:4321", "num_processes": 4, "process_id": 2}]
    assert type(kw[0]["num_processes"]) is int and type(kw[0]["process_id"]) is int


def test_arguments_override_the_environment_and_nothing_set_leaves_it_to_jax(joined, monkeypatch):
    monkeypatch.setenv("PDJAX_COORDINATOR", "node7:4321")
    monkeypatch.setenv("PDJAX_NUM_PROCESSES", "4")
    monkeypatch.setenv("PDJAX_PROCESS_ID", "")  # empty: unset
    devices.initialize(coordinator_address="head:1", process_id="0")
    monkeypatch.delenv("PDJAX_COORDINATOR")
    monkeypatch.delenv("PDJAX_NUM_PROCESSES")
    devices.initialize()  # JAX detects SLURM, Open MPI, ... itself
    kw = [c for c in joined if isinstance(c, dict)]
    assert kw == [{"coordinator_address": "head:1", "num_processes": 4, "process_id": 0},
                  {"coordinator_address": None, "num_processes": None, "process_id": None}]


@pytest.mark.parametrize("var,value", [("PDJAX_NUM_PROCESSES", "two"), ("PDJAX_PROCESS_ID", "1.5"),
                                       ("PDJAX_NUM_PROCESSES", "0"), ("PDJAX_PROCESS_ID", "-1")])
def test_a_bad_count_is_refused_naming_its_variable(joined, monkeypatch, var, value):
    """Before anything joins: a count that is not a whole number (>= 1 processes, >= 0 for
    an id) names the variable it came from and the value."""
    monkeypatch.setenv(var, value)
    with pytest.raises(ValueError, match=f"{var}.*{value!r}"):
        devices.initialize()
    assert not [c for c in joined if isinstance(c, dict)]


def test_a_process_id_past_the_process_count_is_refused(joined, monkeypatch):
    monkeypatch.setenv("PDJAX_NUM_PROCESSES", "2")
    with pytest.raises(ValueError, match=r"process_id 2 .* 2 processes"):
        devices.initialize(process_id=2)
    assert not [c for c in joined if isinstance(c, dict)]


BACKEND_CHECK = """
import jax
from pdjax.parallel import devices
jax.config.update("jax_num_cpu_devices", 3)
assert not devices.backend_started() and not devices.backend_started()
assert jax.config.values["jax_num_cpu_devices"] == 3  # the probe put the user's count back
assert len(jax.devices()) == 3  # ... before the backend read it
assert devices.backend_started()
assert jax.config.values["jax_num_cpu_devices"] == 3
devices.use_cpu_devices(2)  # after the start: a check only
try:
    devices.use_cpu_devices(4)
except ValueError as err:
    assert "4 devices asked for" in str(err), err
else:
    raise AssertionError("4 devices of 3 accepted")
"""


def test_backend_started_neither_starts_jax_nor_changes_its_settings():
    """``backend_started`` (public JAX only): False before the first computation, with JAX's
    CPU device count as the user set it (the probe restores it, and the backend then starts
    with it), True after; ``use_cpu_devices`` then only checks.  A fresh process: this one's
    backend has started."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "JAX_PLATFORMS")}
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run([sys.executable, "-c", BACKEND_CHECK], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]


def test_no_private_jax_in_the_package():
    """``jax._src`` is JAX's private code, free to change in any release."""
    root = pathlib.Path(devices.__file__).parents[1]
    assert [str(p.relative_to(root)) for p in sorted(root.rglob("*.py")) if "jax._src" in p.read_text()] == []
