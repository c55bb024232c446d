"""Which devices a sharded run uses: emulated CPU devices, local accelerators, or the devices
of several processes joined by ``jax.distributed``.

* ``use_cpu_devices(n)``: split the host CPU into ``n`` XLA devices.  JAX fixes the number of
  CPU devices when it starts its backend (``jax_num_cpu_devices``, the same setting as
  ``XLA_FLAGS=--xla_force_host_platform_device_count=n``), so this must run before the first
  JAX computation; afterwards it only checks that enough devices exist.
* ``resolve(devices)``: ``None`` or ``"all"`` (every device of every process), an int ``n``
  (the first ``n`` devices) or a sequence of devices; a clear error if fewer exist.
* ``initialize(...)``: ``jax.distributed.initialize`` from arguments or the environment
  (``PDJAX_COORDINATOR``, ``PDJAX_NUM_PROCESSES``, ``PDJAX_PROCESS_ID``); with none of them
  JAX detects SLURM, Open MPI and the other clusters it knows itself.  On CPUs the
  cross-process collectives are gloo's (``jax_cpu_collectives_implementation``).
"""

from __future__ import annotations

import os

import jax

ENV = {"coordinator_address": "PDJAX_COORDINATOR", "num_processes": "PDJAX_NUM_PROCESSES",
       "process_id": "PDJAX_PROCESS_ID"}


def backend_started() -> bool:
    # No public JAX API says whether a backend has started without starting one (jax.devices()
    # and jax.extend.backend.backends() start it).  JAX's own rule does: jax_num_cpu_devices
    # ("must be set before JAX is initialized") refuses a new value with a RuntimeError once a
    # backend has started.  So ask for another value and put the old one back (a negative
    # count, like the default -1, means "not set").
    held = jax.config.values["jax_num_cpu_devices"]
    try:
        jax.config.update("jax_num_cpu_devices", held - 1 if held < 0 else -1)
    except RuntimeError:
        return True
    jax.config.update("jax_num_cpu_devices", held)
    return False


def use_cpu_devices(n: int) -> None:
    """Make the host CPU ``n`` XLA devices (before JAX starts; afterwards: check only)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"the number of devices must be a positive integer, got {n!r}")
    if backend_started():
        have = len(jax.devices())
        if have < n:
            raise ValueError(_too_few(n, have))
        return
    jax.config.update("jax_num_cpu_devices", n)


def _too_few(n: int, have: int) -> str:
    kind = jax.devices()[0].platform if backend_started() else "cpu"
    return (f"{n} devices asked for, but JAX has {have} {kind} device(s). On a CPU, split it "
            f"before JAX starts: XLA_FLAGS=--xla_force_host_platform_device_count={n} in the "
            f"environment, or pdjax.parallel.use_cpu_devices({n}) before any JAX computation "
            f"(the command line's --devices does this)")


def resolve(devices=None) -> list:
    """The devices of a run's mesh, in mesh order (global order across processes)."""
    every = jax.devices()
    if devices is None or devices == "all":
        return list(every)
    if isinstance(devices, bool) or not isinstance(devices, int):
        chosen = list(devices)
        if not chosen:
            raise ValueError("no devices given")
        return chosen
    if devices < 1:
        raise ValueError(f"devices must be a positive integer, got {devices!r}")
    if devices > len(every):
        raise ValueError(_too_few(devices, len(every)))
    chosen = every[:devices]
    if jax.process_count() > 1 and {d.process_index for d in chosen} != set(range(jax.process_count())):
        raise ValueError(f"devices={devices} leaves some of the {jax.process_count()} processes without a "
                         f"device; use devices='all' ({len(every)}) with several processes")
    return chosen


def initialize(coordinator_address: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, cpu_devices: int | None = None) -> None:
    """Join a multi-process run (``jax.distributed.initialize``), before any JAX computation.

    Arguments left out come from ``PDJAX_COORDINATOR``, ``PDJAX_NUM_PROCESSES`` and
    ``PDJAX_PROCESS_ID``; if none is set either, JAX detects the cluster (SLURM, Open MPI,
    ...).  ``cpu_devices`` splits each process's CPU into that many devices."""
    args = {"coordinator_address": coordinator_address, "num_processes": num_processes,
            "process_id": process_id}
    source = {key: key for key in args}
    for key, var in ENV.items():
        if args[key] is None and os.environ.get(var):
            args[key], source[key] = os.environ[var], var
    for key, least in (("num_processes", 1), ("process_id", 0)):
        if args[key] is not None:
            # refused here, naming its source: JAX would wait for processes that never come
            value = args[key]
            try:
                args[key] = int(str(value).strip())
            except ValueError:
                args[key] = None
            if args[key] is None or args[key] < least or isinstance(value, (bool, float)):
                raise ValueError(f"{source[key]} must be a whole number >= {least}, got {value!r}")
    n, k = args["num_processes"], args["process_id"]
    if n is not None and k is not None and k >= n:
        raise ValueError(f"process_id {k} (from {source['process_id']}) is not below the {n} processes "
                         f"(from {source['num_processes']}): ids run from 0 to {n - 1}")
    if cpu_devices:
        use_cpu_devices(cpu_devices)
    if jax.config.values.get("jax_cpu_collectives_implementation") is None:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(**args)
