"""Shared helpers of the benchmark scripts: machine description and subprocess runs."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys


def machine() -> dict:
    """CPU model, core count and the JAX device, for the tables."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import jax
    return {"cpu": cpu, "cores": os.cpu_count(), "device": str(jax.devices()[0].device_kind),
            "jax": jax.__version__, "python": platform.python_version()}


def package_commit(package) -> str | None:
    """The git commit of the checkout a package was imported from (None outside a checkout):
    which code a result measured, without naming the machine's paths."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=os.path.dirname(package.__file__),
                              capture_output=True, text=True, check=True).stdout.strip() or None
    except (OSError, subprocess.CalledProcessError):
        return None


def write_result(name: str, data) -> str:
    """Write ``data`` as JSON to ``benchmarks/results/<name>``; returns the path."""
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", name)
    with open(path, "w") as f:
        json.dump(data, f, indent=1)
    return path


def cpu_seconds() -> float:
    """User + system CPU time of this process, s."""
    import resource
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run_child(module: str, args: dict, timeout: float = 3600, env: dict | None = None) -> dict:
    """Run ``python -m module`` with JSON ``args`` in a fresh process (clean peak memory), with
    ``env`` added to the environment; the child prints one JSON line last."""
    out = subprocess.run([sys.executable, "-m", module, json.dumps(args)], capture_output=True,
                         text=True, timeout=timeout, cwd=os.path.dirname(os.path.dirname(__file__)),
                         env={**os.environ, **(env or {})})
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr.strip() else "failed", **args}
    return json.loads(out.stdout.strip().splitlines()[-1])


def entry(child, main) -> None:
    """Script entry: ``python -m benchmarks.X '{json}'`` runs ``child(args)`` and prints its JSON
    (a configuration in a fresh process); any other arguments go to ``main``."""
    if len(sys.argv) > 1 and sys.argv[1].startswith("{"):
        print(json.dumps(child(json.loads(sys.argv[1]))))
    else:
        main(sys.argv[1:])
