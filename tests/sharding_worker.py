"""One process of a multi-process sharded run on localhost (``tests/test_sharding.py``).

Usage: ``python tests/sharding_worker.py PORT PROCESS_ID OUT``: joins a 2-process
``jax.distributed`` group, each process with 2 CPU devices (gloo collectives), runs the
coarse SEN of ``sharding_checks.py`` on the 4 devices and writes its part of ``OUT``.
"""

import sys

import jax

port, pid, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
jax.config.update("jax_enable_x64", True)

from pdjax import parallel  # noqa: E402

parallel.initialize(f"localhost:{port}", 2, pid, cpu_devices=2)

import pdjax  # noqa: E402
from sharding_checks import RUN, SCENE  # noqa: E402

assert jax.process_count() == 2 and len(jax.devices()) == 4 and len(jax.local_devices()) == 2
pdjax.simulate(pdjax.sen(symmetric=True, **SCENE), devices="all", out=out, **RUN)
print(f"process {pid} wrote {parallel.part_path(out, pid)}")
