"""The first run: the README's main job (`pdjax sen`) end to end, with an empty compilation
cache and with it warm, and where the cold run's compile time goes.

    python -m benchmarks.first_run [--repeats 2] [--args "--quiet"] [--out first_run.json]

Each run is a fresh process (`python -m pdjax.cli sen --quiet --out <tmp>/sen.h5 ...`) timed
by wall clock, with its peak resident memory (``wait4``'s ``ru_maxrss``), in this order:
``--repeats`` times (a new, empty cache folder each time, ``PDJAX_CACHE_DIR``, then the
same folder warm), then the same without the release rate (``--no-release-rate``).  One
more cold run with ``JAX_LOG_COMPILES=1`` lists XLA's compile time per program (those over
0.1 s), from JAX's own log lines.  Take the figures with nothing else running: a second job
on a 2-core machine halves both.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time

from .common import machine, package_commit, write_result


def run(cache: str, extra: list, log: bool = False) -> dict:
    """One ``pdjax sen`` process in a fresh folder: wall s, its peak resident memory (GB, from
    ``wait4``), its stdout and stderr."""
    with tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "PDJAX_CACHE_DIR": cache}
        if log:
            env["JAX_LOG_COMPILES"] = "1"
        cmd = [sys.executable, "-m", "pdjax.cli", "sen", "--out", os.path.join(out, "sen.h5"), *extra]
        with open(os.path.join(out, "stdout"), "w+") as so, open(os.path.join(out, "stderr"), "w+") as se:
            t0 = time.perf_counter()
            proc = subprocess.Popen(cmd, env=env, stdout=so, stderr=se, text=True)
            _, status, usage = os.wait4(proc.pid, 0)
            wall = time.perf_counter() - t0
            proc.returncode = os.waitstatus_to_exitcode(status)
            so.seek(0), se.seek(0)
            stdout, stderr = (x.read().replace(out + os.sep, "<out>" + os.sep) for x in (so, se))
        if proc.returncode:
            raise RuntimeError(f"{shlex.join(cmd)} failed:\n{stderr[-2000:]}")
    return {"wall_s": wall, "peak_gb": usage.ru_maxrss / 1e6, "stdout": stdout, "stderr": stderr}


def compile_times(stderr: str) -> dict:
    """``{program: seconds}`` of XLA's compilations over 0.1 s in a JAX_LOG_COMPILES log."""
    out = {}
    for name, sec in re.findall(r"Finished XLA compilation of jit\((\S+)\) in ([0-9.]+) sec", stderr):
        if float(sec) > 0.1:
            out[name] = out.get(name, 0.0) + float(sec)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=2, help="cold + warm pairs per case")
    p.add_argument("--args", default="--quiet", help="options of pdjax sen for every run")
    p.add_argument("--out", default="first_run.json", help="results file in benchmarks/results")
    args = p.parse_args(argv)
    extra = shlex.split(args.args)
    rows = []
    for name, flags in (("default", []), ("no release rate", ["--no-release-rate"])):
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as cache:
                cold = run(cache, extra + flags)
                warm = run(cache, extra + flags)
            rows.append({"case": name, "cold_s": cold["wall_s"], "warm_s": warm["wall_s"],
                         "cold_peak_gb": cold["peak_gb"], "warm_peak_gb": warm["peak_gb"],
                         "summary": warm["stdout"].strip().splitlines()[-1:] + warm["stderr"].strip().splitlines()[-2:],
                         "load": os.getloadavg()[0]})
            print(f"{name}: {cold['wall_s']:.1f} s cold, {warm['wall_s']:.1f} s warm "
                  f"(load average {os.getloadavg()[0]:.1f})", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        logged = run(cache, extra, log=True)
    compiles = compile_times(logged["stderr"])
    print("XLA compile time of the cold run, per program over 0.1 s: "
          + ", ".join(f"{k} {v:.2f} s" for k, v in sorted(compiles.items(), key=lambda kv: -kv[1])))
    import pdjax

    path = write_result(args.out, {"machine": machine(), "pdjax": package_commit(pdjax), "args": extra, "rows": rows,
                                   "compile_s": compiles})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
