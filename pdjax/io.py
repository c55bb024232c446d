"""Results files: one HDF5 file per run, written frame by frame so nothing saved is lost.

Layout (also in the README)::

    /                    attributes: horizon, m, h, dt, t_end, save_every, rho, E, Gc, c,
                         beta, influence, failure, k, preset, precision, layout, kernel,
                         f0, ramp_time, notch_length, n_nodes, n_bonds, pdjax_version,
                         status ("running", "complete" or the error that stopped the run),
                         wall_s (wall time of the run, s, summed over resumed parts)
    /mesh/positions      (N, 2) float64, m
    /mesh/volumes        (N,)   float64, m^2
    /series/<name>       (F,)   one value per save: t (s), step, crack_tip (m),
                         kinetic_energy, strain_energy, fracture_energy, external_work,
                         energy_residual (J/m), failed_bonds, softened_nodes,
                         centreline_tip (m; see diagnostics.py for both tip definitions)
    /snapshots/t         (S,)   s
    /snapshots/u         (S, N, 2) m
    /snapshots/v         (S, N, 2) m/s
    /snapshots/softening (S, N) bool
    /snapshots/failed    (S, N) bool: nodes with a broken bond (the failure set F)
    /checkpoint/*        the stepper state after the last checkpointed frame (u, v, a,
                         alive, u_lo, step, work, frame), for ``simulate(..., resume=True)``

Energies are per metre of thickness (plane strain).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import h5py
import numpy as np

SERIES = ("t", "step", "crack_tip", "centreline_tip", "kinetic_energy", "strain_energy", "fracture_energy",
          "external_work", "energy_residual", "failed_bonds", "softened_nodes")
SNAPSHOTS = ("u", "v", "softening", "failed")


@dataclass
class Result:
    """A run in memory: ``attrs`` (dict), ``positions``, ``volumes``, ``series`` and
    ``snapshots`` (dicts of numpy arrays, as in the file)."""

    attrs: dict
    positions: np.ndarray
    volumes: np.ndarray
    series: dict = field(default_factory=dict)
    snapshots: dict = field(default_factory=dict)

    def snapshot_at(self, t: float) -> int:
        """Index of the snapshot closest to time ``t`` (s)."""
        return int(np.argmin(np.abs(np.asarray(self.snapshots["t"]) - t)))


def _attr(value):
    if isinstance(value, (tuple, list)):
        return np.asarray(value)
    if isinstance(value, bool) or isinstance(value, (int, float, str, np.generic)):
        return value
    return str(value)


def check_writable(path) -> None:
    """Raise before any compile if ``path`` cannot be created."""
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(folder):
        raise ValueError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise ValueError(f"cannot write {path}: permission denied")


class ResultsWriter:
    """Appends frames to a results file as they are computed (resizable datasets).

    ``resume_frames=None`` starts a new file; an integer reopens an existing one and keeps
    its first ``resume_frames`` frames (and the snapshots among them)."""

    def __init__(self, path, attrs: dict, positions, volumes, resume_frames: int | None = None):
        self.n = len(positions)
        if resume_frames is not None:
            self.file = h5py.File(path, "a")
            self.series, self.snaps = self.file["series"], self.file["snapshots"]
            for name in self.series:
                self.series[name].resize(resume_frames, axis=0)
            t_last = self.series["t"][resume_frames - 1]
            if "t" in self.snaps:
                keep = int(np.sum(self.snaps["t"][...] <= t_last * (1 + 1e-12)))
                for name in self.snaps:
                    self.snaps[name].resize(keep, axis=0)
            self.file.attrs["status"] = "running"
            return
        self.file = h5py.File(path, "w")
        for k, v in attrs.items():
            self.file.attrs[k] = _attr(v)
        self.file.attrs["status"] = "running"
        mesh = self.file.create_group("mesh")
        mesh["positions"] = np.asarray(positions, np.float64)
        mesh["volumes"] = np.asarray(volumes, np.float64)
        self.series = self.file.create_group("series")
        self.snaps = self.file.create_group("snapshots")

    def _append(self, group, name, value, shape_tail=(), dtype=None):
        value = np.asarray(value, dtype)
        if name not in group:
            group.create_dataset(name, shape=(0,) + shape_tail, maxshape=(None,) + shape_tail,
                                 dtype=value.dtype, chunks=(1,) + shape_tail if shape_tail else True,
                                 compression="gzip" if shape_tail else None, compression_opts=1 if shape_tail else None)
        ds = group[name]
        ds.resize(ds.shape[0] + 1, axis=0)
        ds[-1] = value

    def append(self, row: dict, snapshot: dict | None = None) -> None:
        for name in SERIES:
            self._append(self.series, name, row[name])
        if snapshot is not None:
            self._append(self.snaps, "t", row["t"])
            self._append(self.snaps, "u", snapshot["u"], (self.n, 2), np.float64)
            self._append(self.snaps, "v", snapshot["v"], (self.n, 2), np.float64)
            for name in ("softening", "failed"):
                self._append(self.snaps, name, snapshot[name], (self.n,), bool)
        self.file.flush()

    def checkpoint(self, state, frame: int) -> None:
        """Store the stepper state (overwriting the previous checkpoint)."""
        group = self.file.require_group("checkpoint")
        for name in ("u", "v", "a", "alive", "u_lo", "step", "work"):
            value = getattr(state, name)
            if value is None:
                continue
            value = np.asarray(value)
            if name in group and group[name].shape == value.shape:
                group[name][...] = value
            else:
                if name in group:
                    del group[name]
                group.create_dataset(name, data=value)
        group.attrs["frame"] = frame
        self.file.flush()

    def close(self, status: str = "complete") -> None:
        if self.file.id.valid:
            self.file.attrs["status"] = status
            self.file.close()


def read_checkpoint(path) -> tuple[dict, int] | None:
    """``(arrays, frame)`` of a file's checkpoint, or None."""
    with h5py.File(path, "r") as f:
        if "checkpoint" not in f:
            return None
        g = f["checkpoint"]
        return {k: g[k][...] for k in g}, int(g.attrs["frame"])


def read_results(path) -> Result:
    """Read a results file written by ``simulate``."""
    with h5py.File(path, "r") as f:
        attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
        res = Result(attrs, f["mesh/positions"][...], f["mesh/volumes"][...])
        res.series = {k: f["series"][k][...] for k in f["series"]}
        res.snapshots = {k: f["snapshots"][k][...] for k in f["snapshots"]}
    return res
