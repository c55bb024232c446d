"""A run's results, read for analysis: a results file (or an in-memory ``io.Result``) through
``pdjax.io`` (``io.hdf5.open_results``), its snapshots one at a time when asked.

``RunFile`` trims what a run still being written (or killed) holds to what is complete: the
series to their common length, the snapshots to those whose ``t``, ``u`` and ``softening``
are all written.  ``RunFile.image`` gives a snapshot as a full-body ``images.FieldImage``.
"""

from __future__ import annotations

import os

import numpy as np

from ..io.hdf5 import FileSnapshots, Result, open_results
from .images import FieldImage, field_image


class RunFile:
    """One results file (or an in-memory ``io.Result``), snapshots read on demand.

    The snapshot read last is kept (``snapshot``): one entry, keyed on its index ``k``
    (an int, exact); the finest files are large, so no more than one is held.

    Attributes:
        path: the file (None for a ``Result``).
        attrs: the root attributes.
        positions: ``(N, 2)`` node positions, m.
        series: dict of ``(F,)`` arrays (trimmed to a common length).
        snapshot_t: ``(S,)`` snapshot times, s (trimmed to the snapshots fully written).
        unlocked: the file was locked by a writer and was read without locking.
    """

    def __init__(self, source):
        self._cache = {}
        self.unlocked = False
        if isinstance(source, Result) and isinstance(source.snapshots, FileSnapshots):
            source = source.snapshots.path  # a run written to a file: read it there, frame by frame
        if isinstance(source, Result):
            self.path, self._result = None, source
            self.attrs = dict(source.attrs)
            self.positions = np.asarray(source.positions, float)
            self.series = {k: np.asarray(v) for k, v in source.series.items()}
            snaps = source.snapshots
            n = min((len(snaps[k]) for k in ("t", "u", "softening") if k in snaps), default=0)
            self.snapshot_t = np.asarray(snaps.get("t", []), float)[:n]
        else:
            self.path, self._result = os.fspath(source), None
            f = open_results(self.path)
            self.unlocked = f.swmr_mode
            with f:
                self.attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
                self.positions = f["mesh/positions"][...]
                self.series = {k: f["series"][k][...] for k in f["series"]}
                g = f["snapshots"]
                n = min((g[k].shape[0] for k in ("t", "u", "softening") if k in g), default=0)
                self.snapshot_t = g["t"][:n] if "t" in g else np.zeros(0)
        if self.series:
            n = min(len(v) for v in self.series.values())
            self.series = {k: v[:n] for k, v in self.series.items()}

    # geometry -----------------------------------------------------------
    @property
    def horizon(self) -> float:
        return float(self.attrs["horizon"])

    @property
    def h(self) -> float:
        return float(self.attrs["h"])

    @property
    def notch_length(self) -> float:
        return float(self.attrs.get("notch_length", 0.025))

    @property
    def symmetric(self) -> bool:
        return bool(self.attrs.get("symmetric", False))

    @property
    def status(self) -> str:
        return str(self.attrs.get("status", "unknown"))

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    @property
    def origin(self) -> tuple:
        o = self.attrs.get("origin")
        if o is None:
            return 0.0, -float(self.attrs.get("height", 0.3)) / 2
        return float(o[0]), float(o[1])

    @property
    def shape(self) -> tuple:
        gs = self.attrs.get("grid_shape")
        if gs is not None:
            return int(gs[0]), int(gs[1])
        h = self.h
        return (int(round(float(self.attrs.get("width", 0.1)) / h)),
                int(round(float(self.attrs.get("height", 0.3)) / h)))

    # data ---------------------------------------------------------------
    def snapshot_index(self, t: float) -> int | None:
        """Index of the snapshot nearest to ``t`` (None if the file has none)."""
        if len(self.snapshot_t) == 0:
            return None
        return int(np.argmin(np.abs(self.snapshot_t - t)))

    def snapshot(self, k: int) -> dict:
        """``{"t", "u" (N, 2), "softening" (N,)}`` of snapshot ``k``."""
        if k not in self._cache:
            if self._result is not None:
                s = self._result.snapshots
                d = {"u": np.asarray(s["u"][k], float), "softening": np.asarray(s["softening"][k], bool)}
            else:
                f = open_results(self.path)
                with f:
                    d = {"u": f["snapshots/u"][k], "softening": f["snapshots/softening"][k].astype(bool)}
            d["t"] = float(self.snapshot_t[k])
            self._cache = {k: d}  # keep one: the finest files are large
        return self._cache[k]

    def image(self, t: float) -> FieldImage | None:
        """The full-body ``FieldImage`` of the snapshot nearest to ``t``."""
        k = self.snapshot_index(t)
        if k is None:
            return None
        d = self.snapshot(k)
        return field_image(self.positions, d["u"], d["softening"], self.h, self.origin, self.shape,
                           self.symmetric, t=d["t"])

    def tip_at(self, t: float) -> tuple[float | None, float | None]:
        """``(l(t_used), t_used)`` from the series, nearest save to ``t``."""
        ts = self.series.get("t")
        if ts is None or len(ts) == 0:
            return None, None
        k = int(np.argmin(np.abs(ts - t)))
        return float(self.series["crack_tip"][k]), float(ts[k])


def open_run(source) -> RunFile:
    """A ``RunFile`` of a path or of an ``io.Result`` (a ``RunFile`` is returned as it is)."""
    return source if isinstance(source, RunFile) else RunFile(source)
