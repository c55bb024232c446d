"""The per-process results files of a multi-process run, and their join."""

from __future__ import annotations

import os

import numpy as np

from ..io.hdf5 import Result, read_results


def part_path(out: str, process: int) -> str:
    """The results file of process ``process`` in a multi-process run."""
    stem, ext = os.path.splitext(out)
    return f"{stem}.p{process}{ext or '.h5'}"


def read_parts(out: str) -> Result:
    """Join the per-process results files of a multi-process run into one ``Result``."""
    first = read_results(part_path(out, 0))
    parts = [first] + [read_results(part_path(out, k)) for k in range(1, int(first.attrs["processes"]))]
    parts.sort(key=lambda r: int(r.attrs["node_start"]))
    res = Result(dict(first.attrs), np.concatenate([p.positions for p in parts]),
                 np.concatenate([p.volumes for p in parts]), dict(first.series))
    res.snapshots = {"t": first.snapshots["t"]}
    for k in first.snapshots:
        if k != "t":
            res.snapshots[k] = np.concatenate([p.snapshots[k] for p in parts], axis=1)
    return res
