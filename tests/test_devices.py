"""``pdjax.parallel.devices.initialize``: the distributed settings from arguments or the
environment, without starting a cluster (``jax.distributed.initialize`` is replaced by a
recorder)."""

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
