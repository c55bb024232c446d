"""Peak memory of a run written to a file against its number of snapshots.

A run with ``out`` keeps its snapshots in the file and its ``Result`` reads them from there
when asked (``io.hdf5.FileSnapshots``), so its peak memory should not grow with the number
of saves.  This script runs the SEN (eps = 1.25 mm, mirrored half, 153,600 nodes, float32,
``--no-release-rate --no-plot``: the driver alone) to ``T`` with 10 and with 200 snapshots,
each in its own process under ``/usr/bin/time -v``, and prints the peak resident memory,
with the XDMF written at the end and without it (``--no-xdmf``).
With ``--baseline REV`` it also runs the same commands on git revision ``REV`` (checked
out in a temporary worktree) for a before/after table.

    python -m benchmarks.memory [--baseline 1fae7d1]

Memory figures do not depend on what else runs on the machine; wall times here do, and are
not reported.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile

from .common import machine, write_result

T_END = 2e-4
SAVES = {10: T_END / 10, 200: T_END / 200}


def peak_rss(src: str, save_every: float, out: str, xdmf: bool = True) -> float:
    """Peak resident memory (GB) of one ``pdjax sen`` run with the package at ``src``."""
    code = ("import os, sys, pdjax; print('pdjax from', os.path.dirname(os.path.dirname(pdjax.__file__))); "
            "from pdjax.cli import main; sys.exit(main(sys.argv[1:]))")
    cmd = ["/usr/bin/time", "-v", sys.executable, "-c", code, "sen", "--horizon", "1.25e-3", "--t-end", str(T_END),
           "--save-every", repr(save_every), "--out", out, "--no-release-rate", "--no-plot", "--quiet"]
    if not xdmf:
        cmd.append("--no-xdmf")
    env = {**os.environ, "PYTHONPATH": src}
    # run in the output's folder: ``python -c`` puts the working directory first on sys.path
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=os.path.dirname(out))
    if run.returncode:
        raise RuntimeError(run.stderr[-2000:])
    loaded = re.search(r"^pdjax from (.*)$", run.stdout, re.M)
    if loaded is None or os.path.realpath(loaded.group(1)) != os.path.realpath(src):
        raise RuntimeError(f"the run imported pdjax from {loaded and loaded.group(1)}, not {src}")
    kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", run.stderr).group(1))
    return kb / 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", default=None, help="git revision to compare against")
    args = parser.parse_args(argv)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    sources = {"this tree": here}
    with tempfile.TemporaryDirectory() as tmp:
        if args.baseline:
            tree = os.path.join(tmp, "baseline")
            subprocess.run(["git", "-C", here, "worktree", "add", "--detach", tree, args.baseline], check=True,
                           capture_output=True)
            sources = {args.baseline: tree, **sources}
        rows = []
        try:
            for name, src in sources.items():
                for xdmf in ((True,) if name == args.baseline else (True, False)):
                    for n, every in SAVES.items():
                        gb = peak_rss(src, every, os.path.join(tmp, f"run_{len(rows)}.h5"), xdmf)
                        rows.append({"code": name, "xdmf": xdmf, "snapshots": n, "peak_gb": round(gb, 3)})
                        print(f"{name:12s} {'xdmf' if xdmf else 'no xdmf':8s} {n:4d} snapshots: peak {gb:.2f} GB",
                              flush=True)
        finally:
            if args.baseline:
                subprocess.run(["git", "-C", here, "worktree", "remove", "--force", tree], capture_output=True)
    path = write_result("memory.json", {"machine": machine(), "scene": "sen eps=1.25mm mirrored float32",
                                        "t_end": T_END, "rows": rows})
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
