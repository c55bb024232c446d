"""Results files: one HDF5 file per run, written frame by frame so nothing saved is lost.

Layout (also in the README)::

    /                    attributes: the scene's settings (horizon, m, h, rho, E, Gc, c, beta,
                         influence, failure, k, preset, precision, layout, kernel, the loads,
                         n_nodes, n_bonds, pdjax_version, ...), the run's (dt, t_end,
                         save_every, snapshot_every), status ("running", "complete" or the
                         error that stopped the run), wall_s (wall time, s, summed over
                         resumed parts)
    /mesh/positions      (N, d) float64, m (d = 2, or 3 for a 3-D body)
    /mesh/volumes        (N,)   float64, m^2
    /series/<name>       (F,)   one value per save: t (s: the exact time, step x dt, of the
                         step nearest each multiple of save_every), step, kinetic_energy,
                         strain_energy, fracture_energy, external_work, energy_residual
                         (J/m), failed_bonds, softened_nodes, crack_length (m, the longest
                         crack's path length), crack_speed (m/s), the probes'
                         <probe>_u1 ... (m, m/s, N/m); for the SEN crack_tip and
                         centreline_tip (m; diagnostics.py)
    /series/crack_tips   (F, 8, d) m: the tips of the softening zone's components (NaN-padded)
    /series/crack_tip_ids (F, 8) int: an id per tip that follows it from frame to frame (-1
                         padded); one id's tips over time are one crack's path
    /series/energy_release_rate ...  the SEN's running tip, added after the run from the u and
                         v snapshots (analysis/energy_release.py): energy_release_rate
                         (J/m^2, box flux, 3 eps), _boxes (F, 3: 2, 3, 4 eps), _cod and
                         _cod_windows (crack opening), stress_intensity_cod (Pa m^1/2),
                         cod_tip (m), energy_flux, softening_power (F, 3, W/m),
                         convective_flux (F, 3, J/m^2), softened_energy (J/m), tip_speed
                         (m/s); settings as attributes of energy_release_rate
    /snapshots/t         (S,)   s
    /snapshots/u, v      (S, N, d) m, m/s, in the run's precision (float32 or float64)
    /snapshots/damage    (S, N) run's precision: fraction of each node's bond weight softened or broken
    /snapshots/softening (S, N) bool: the softening zone
    /snapshots/failed    (S, N) bool: nodes with a broken bond (the failure set F)
    /checkpoint/*        the stepper state after the last checkpointed frame (u, v, a,
                         alive, u_lo, step, work, power, frame), for ``simulate(..., resume=True)``;
                         with the fused kernel ``alive`` is packed, (W, nx, ny) uint32, bit
                         b % 32 of word b // 32 for stencil offset b (``StencilBonds.pack``;
                         (W, nx, ny, nz) in 3-D)

Energies are per metre of thickness (plane strain).  The file is written in HDF5's
single-writer/multiple-reader mode: another process may open it while the run writes,
``h5py.File(path, "r", swmr=True)``, and ``refresh()`` its datasets.  Every object is
written in the formats of HDF5 1.10 (``LIBVER``), so any HDF5 >= 1.10 reader opens it
(ParaView, h5dump).  An XDMF file beside it (``io/xdmf.py``) opens the snapshots in ParaView.

Nothing saved is lost:

* one writer at a time: ``WriterLock`` (``<path>.lock`` beside the file, flock'ed while the
  writer runs; ``ResultsBusy`` for a second one);
* a writer killed mid-run (SIGKILL, power cut) leaves the file's "open for write" flags set,
  which plain HDF5 opens refuse: ``read_results`` and ``read_checkpoint`` read it as a SWMR
  reader (every frame flushed before the kill), and ``ResultsWriter(..., resume_frames=)``
  rewrites it (``repair``) before continuing it;
* ``ResultsWriter.close`` sets the status without HDF5 file locking, so a SWMR reader open
  in another process does not stop it.
"""

from __future__ import annotations

import errno
import fcntl
import os
from collections.abc import Mapping
from dataclasses import dataclass, field

import h5py
import numpy as np
from numpy.lib.mixins import NDArrayOperatorsMixin

#: Series every run saves (scenes add their own: probes, the SEN's crack tip).
SERIES = ("t", "step", "kinetic_energy", "strain_energy", "fracture_energy", "external_work",
          "energy_residual", "failed_bonds", "softened_nodes", "crack_length")
#: Tips saved per frame in ``/series/crack_tips``.
MAX_TIPS = 8
#: Snapshot fields: components per node (``"d"``: one per dimension; ``1``: a scalar) and dtype.
FIELDS = {"u": ("d", np.float64), "v": ("d", np.float64), "damage": (1, np.float64),
          "softening": (1, bool), "failed": (1, bool)}


def field_tail(name: str, dim: int) -> tuple:
    """The trailing shape (after ``N``) of a snapshot field: ``(d,)`` or ``()``."""
    return (dim,) if FIELDS[name][0] == "d" else ()
SNAPSHOTS = tuple(FIELDS)
#: Series computed from the whole history when a run closes.
END_SERIES = ("crack_speed",)
CHECKPOINT = ("u", "v", "a", "alive", "u_lo", "step", "work", "power")
#: HDF5 format bounds of every results file pdjax writes or appends to: objects in the
#: formats of HDF5 1.10, which ParaView (HDF5 1.10) and h5dump 1.10/1.14 read.  (With
#: ``libver="latest"`` h5py's HDF5 2.0 writes a layout message that HDF5 1.10 rejects.)
#: The low bound is v110 as well: SWMR needs the version 3 superblock.
LIBVER = ("v110", "v110")


@dataclass
class Result:
    """A run: ``attrs`` (dict), ``positions``, ``volumes``, ``series`` (a dict of numpy
    arrays, as in the file) and ``snapshots`` (a dict of numpy arrays ``(S, N)`` or
    ``(S, N, d)``; for a run written to a file, a ``FileSnapshots`` whose fields are
    ``FileField`` views that read the frames they are indexed with from the file, so the
    ``Result`` holds no snapshot however many the run saved)."""

    attrs: dict
    positions: np.ndarray
    volumes: np.ndarray
    series: dict = field(default_factory=dict)
    snapshots: dict = field(default_factory=dict)

    def snapshot_at(self, t: float) -> int:
        """Index of the snapshot closest to time ``t`` (s)."""
        return int(np.argmin(np.abs(np.asarray(self.snapshots["t"]) - t)))


class FileSnapshots(Mapping):
    """The snapshots of a results file, read from it when asked: ``snapshots["u"]`` is a
    ``FileField``, a read-only array-like view of ``/snapshots/u`` that reads only the frames
    it is indexed with (``snapshots["u"][-1]``: the last one); ``snapshots.frame("u", k)``
    reads snapshot ``k``.  No frame is held in memory between calls, so a long run's
    ``Result`` does not grow with its saves.

    The fields' length is the number of snapshots complete when the view was made (the
    shortest of the snapshot datasets: a run still being written may have appended a frame's
    ``t`` before its fields), so every field of one view has the same frames."""

    def __init__(self, path):
        self.path = os.fspath(path)
        with open_results(self.path) as f:
            group = f["snapshots"] if "snapshots" in f else {}
            specs = {name: (ds.shape, ds.dtype) for name, ds in group.items() if isinstance(ds, h5py.Dataset)}
        self.length = min((shape[0] for shape, _ in specs.values()), default=0)
        self._specs = {name: ((self.length,) + shape[1:], dtype) for name, (shape, dtype) in specs.items()}

    def __getitem__(self, name) -> "FileField":
        if name not in self._specs:
            raise KeyError(name)
        shape, dtype = self._specs[name]
        return FileField(self.path, name, shape, dtype)

    def frame(self, name: str, k: int) -> np.ndarray:
        """Snapshot ``k`` of field ``name``."""
        return self[name][k]

    def __iter__(self):
        return iter(self._specs)

    def __len__(self):
        return len(self._specs)

    def __repr__(self):
        return f"FileSnapshots({self.path!r}: {self.length} snapshots of {', '.join(self._specs)})"


def _basic(index) -> bool:
    """Whether ``index`` (a tuple) is basic indexing: integers, slices, ``...`` and ``None``."""
    return all(i is None or i is Ellipsis or isinstance(i, slice) or
               (isinstance(i, (int, np.integer)) and not isinstance(i, (bool, np.bool_))) for i in index)


class FileField(NDArrayOperatorsMixin):
    """``/snapshots/<name>`` of a results file as a read-only array of ``shape`` ``(S, N)``
    or ``(S, N, d)``, read when indexed: ``field[k]``, ``field[a:b]``, ``field[[i, j]]``,
    ``field[:, node, 0]`` read the frames they select (one at a time where the rest of the
    index is basic), and return what the same index of the whole array gives, bit for bit;
    ``np.asarray(field)`` (and numpy's functions and arithmetic on it) read every frame.
    Iterating reads one frame at a time.  The file is opened read-only (``open_results``:
    also while a writer appends to it, in SWMR mode) for each access and closed after it."""

    def __init__(self, path, name: str, shape: tuple, dtype):
        self.path, self.name, self.shape, self.dtype = os.fspath(path), name, tuple(shape), np.dtype(dtype)

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def __len__(self) -> int:
        return self.shape[0]

    def __repr__(self) -> str:
        return f"FileField({self.path!r}, {self.name!r}, shape={self.shape}, dtype={self.dtype})"

    def _frames(self, f, ks) -> np.ndarray:
        """The frames ``ks`` (non-negative ints), stacked in that order."""
        ds = f["snapshots"][self.name]
        ks = np.asarray(ks, np.int64).ravel()
        if len(ks) and np.all(np.diff(ks) == 1):  # a contiguous run: one read
            return ds[int(ks[0]):int(ks[-1]) + 1]
        out = np.empty((len(ks),) + self.shape[1:], self.dtype)
        for i, k in enumerate(ks):
            out[i] = ds[int(k)]
        return out

    def _frame_indices(self, head):
        """``head`` (the index of axis 0) as non-negative frame indices of its shape, or None
        where it is not one numpy reads along axis 0 alone (a mask of several axes, ...)."""
        n = self.shape[0]
        if isinstance(head, slice):
            return np.arange(n)[head]
        if head is None or head is Ellipsis or isinstance(head, (bool, np.bool_)):
            return None
        ks = np.asarray(head)
        if ks.dtype == bool:
            return np.nonzero(ks)[0] if ks.shape == (n,) else None
        if ks.dtype.kind not in "iu":
            return None
        if ks.size and (ks.min() < -n or ks.max() >= n):
            bad = ks[(ks < -n) | (ks >= n)].flat[0]
            raise IndexError(f"index {bad} is out of bounds for axis 0 with size {n}")
        return np.where(ks < 0, ks + n, ks)

    def __getitem__(self, index):
        index = index if isinstance(index, tuple) else (index,)
        head, rest = (index[0], index[1:]) if index else (slice(None), ())
        ks = self._frame_indices(head)
        with open_results(self.path) as f:
            if ks is None:  # not an index of frames: read them all
                return self._frames(f, np.arange(self.shape[0]))[index]
            if ks.ndim == 0:  # one frame
                return self._frames(f, [int(ks)])[0][rest]
            if isinstance(head, slice):
                if rest and _basic(rest) and len(ks):  # one frame at a time
                    ds = f["snapshots"][self.name]
                    return np.stack([np.asarray(ds[int(k)])[rest] for k in ks])
                return self._frames(f, ks)[(slice(None),) + rest]
            order, inverse = np.unique(ks, return_inverse=True)  # each frame read once
            picked = self._frames(f, order)
            return picked[(inverse.reshape(ks.shape),) + rest]

    def __iter__(self):
        with open_results(self.path) as f:
            ds = f["snapshots"][self.name]
            for k in range(self.shape[0]):
                yield ds[k]

    def __array__(self, dtype=None, copy=None):
        with open_results(self.path) as f:
            out = self._frames(f, np.arange(self.shape[0]))
        return out if dtype is None else out.astype(dtype, copy=False)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        inputs = tuple(np.asarray(x) if isinstance(x, FileField) else x for x in inputs)
        if "out" in kwargs:
            if any(isinstance(x, FileField) for x in kwargs["out"]):
                raise TypeError("a FileField is read-only: it cannot be a ufunc's out")
        return getattr(ufunc, method)(*inputs, **kwargs)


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


class ResultsBusy(ValueError):
    """Another process holds the writer lock of a results file."""


class WriterLock:
    """The exclusive right to write the results file ``path``: ``flock(LOCK_EX | LOCK_NB)``
    on ``<path>.lock`` beside it, which holds the pid of its holder.

    ``acquire()`` raises ``ResultsBusy`` (naming the file and the holder's pid) while another
    process, or another ``WriterLock`` of this process, holds it.  The lock is re-entrant:
    each ``acquire()`` of a held lock counts, and the lock is let go (and the lock file
    removed) by the ``release()`` that matches the first ``acquire()``.  So a driver can take
    it before it decides to resume or overwrite and hand it to ``ResultsWriter(..., lock=)``,
    which acquires and releases it once more.  Also a context manager (``with
    WriterLock(path):``).  The kernel lets go of a ``flock`` when its process dies, so a
    killed writer leaves at most a stale lock file, never a stale lock."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self.lock_path = self.path + ".lock"
        self._fd = None
        self._depth = 0

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> "WriterLock":
        if self._fd is not None:
            self._depth += 1
            return self
        while True:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as err:
                if err.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                    os.close(fd)
                    raise
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
                os.close(fd)
                who = f"process {holder}" if holder.isdigit() else "another process"
                if holder == str(os.getpid()):
                    who += " (this process, through another WriterLock)"
                raise ResultsBusy(f"{self.path} is being written by {who} (lock file {self.lock_path}); "
                                  f"wait for that run to end or choose another output file") from None
            try:  # the file locked may be one a releasing holder has just removed: lock the one in place
                same = os.path.samestat(os.fstat(fd), os.stat(self.lock_path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd, self._depth = fd, 1
        return self

    def release(self) -> None:
        """Undo one ``acquire()``; the last one removes the lock file and lets the lock go."""
        if self._fd is None:
            return
        self._depth -= 1
        if self._depth > 0:
            return
        try:
            os.unlink(self.lock_path)  # while still locked: no other process holds this file
        except FileNotFoundError:
            pass
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> "WriterLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


#: The superblock (versions 2 and 3) has the file consistency flags at byte 11: bit 0 "open
#: for write", bit 2 "open for SWMR write"; a writer that dies leaves them set.
_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def left_open(path) -> bool:
    """Whether ``path``'s superblock says a writer has it open: true while a writer runs and
    after one died (killed, power cut) without closing it; HDF5 then refuses to open it
    except in SWMR read mode (``open_results``) until ``repair`` rewrites it."""
    with open(path, "rb") as f:
        head = f.read(12)
    return len(head) == 12 and head[:8] == _SIGNATURE and head[8] >= 2 and head[11] & 0x05 != 0


def open_results(path) -> h5py.File:
    """Open a results file read-only: a finished one, one being written, or one whose writer
    was killed (its consistency flags still set: read through SWMR, which ignores them)."""
    try:
        return h5py.File(path, "r")
    except OSError:
        if not os.path.exists(path):
            raise
        return h5py.File(path, "r", swmr=True)


def repair(path, lock: WriterLock | None = None) -> bool:
    """Make a results file whose writer died writable again; returns whether it had to.

    HDF5 keeps the "open for write" flags of a killed writer in the file and refuses to
    open it for writing (h5py has no ``H5Fclear``).  Everything the file holds, as a SWMR
    reader sees it (every frame flushed before the kill), is copied object by object
    (``H5Ocopy``: datasets keep their chunks, filters and unlimited dimensions) into a
    temporary file in the same folder, which is then renamed over it.  Takes the writer
    lock (``lock`` if given, re-entrantly), so it never touches a file that is really being
    written.  Costs one copy of the file."""
    path = os.fspath(path)
    with (lock if lock is not None else WriterLock(path)):
        if not left_open(path):
            return False
        folder, name = os.path.split(os.path.abspath(path))
        tmp = os.path.join(folder, f".{name}.{os.getpid()}.repair.tmp")
        try:
            with h5py.File(path, "r", swmr=True) as src, h5py.File(tmp, "w", libver=LIBVER) as dst:
                for k, v in src.attrs.items():
                    dst.attrs[k] = v
                for key in src:
                    src.copy(src[key], dst, key)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    return True


class ResultsWriter:
    """Appends frames to a results file as they are computed (resizable datasets, SWMR).

    Every dataset is created before the first frame (SWMR allows no new dataset later):
    the series named in ``series``, ``/series/crack_tips``, the snapshot ``fields`` and,
    with ``state``, the checkpoint.  ``resume_frames=None`` starts a new file; an integer
    reopens an existing one and keeps its first ``resume_frames`` frames (and the
    snapshots among them); a file whose writer was killed is first rewritten (``repair``).
    Attributes are written before SWMR starts and after it ends (``close`` reopens the file
    to set ``status``).

    The writer holds the file's ``WriterLock`` from its creation to ``close``: ``lock``, one
    the caller already holds (acquired once more, released once by ``close``), else its own
    (``ResultsBusy`` if another process writes the file)."""

    def __init__(self, path, attrs: dict, positions, volumes, series=SERIES, fields=SNAPSHOTS,
                 state=None, resume_frames: int | None = None, lock: WriterLock | None = None):
        self.path = os.fspath(path)
        self.lock = (lock if lock is not None else WriterLock(self.path)).acquire()
        self._closed = False
        try:
            self._open(attrs, positions, volumes, series, fields, state, resume_frames)
        except BaseException:
            self.lock.release()
            raise

    def _open(self, attrs, positions, volumes, series, fields, state, resume_frames):
        path = self.path
        self.n, self.dim = np.shape(positions)
        if resume_frames is not None:
            repair(path, self.lock)
            self.file = h5py.File(path, "a", libver=LIBVER)
            self.series, self.snaps = self.file["series"], self.file["snapshots"]
            for name in END_SERIES:
                if name in self.series:
                    del self.series[name]
            for name in self.series:
                self.series[name].resize(resume_frames, axis=0)
            t_last = self.series["t"][resume_frames - 1]
            keep = int(np.sum(self.snaps["t"][...] <= t_last * (1 + 1e-12)))
            for name in self.snaps:
                self.snaps[name].resize(keep, axis=0)
            if state is not None and "checkpoint" in self.file:  # e.g. a boolean alive of pdjax 0.2
                group = self.file["checkpoint"]
                for name in CHECKPOINT:
                    value = getattr(state, name)
                    if value is not None and name in group and (group[name].shape != np.shape(value) or
                                                                group[name].dtype != np.asarray(value).dtype):
                        del group[name]
                        group.create_dataset(name, data=np.asarray(value))
            self.file.attrs["status"] = "running"
        else:
            self.file = h5py.File(path, "w", libver=LIBVER)
            for k, v in attrs.items():
                self.file.attrs[k] = _attr(v)
            self.file.attrs["status"] = "running"
            mesh = self.file.create_group("mesh")
            mesh["positions"] = np.asarray(positions, np.float64)
            mesh["volumes"] = np.asarray(volumes, np.float64)
            self.series = self.file.create_group("series")
            self.snaps = self.file.create_group("snapshots")
            for name in series:
                self.series.create_dataset(name, shape=(0,), maxshape=(None,), chunks=(256,),
                                           dtype=np.int64 if name in ("step", "failed_bonds", "softened_nodes")
                                           else np.float64)
            self._create(self.series, "crack_tips", (MAX_TIPS, self.dim), np.float64, compress=False)
            self._create(self.series, "crack_tip_ids", (MAX_TIPS,), np.int64, compress=False)
            self.snaps.create_dataset("t", shape=(0,), maxshape=(None,), chunks=(256,), dtype=np.float64)
            real = np.dtype(attrs.get("precision", "float64"))  # float fields: the run's precision
            for name in fields:  # u and v raw: gzip took 1 s of the README's run for 13 % of their size
                dtype, tail = FIELDS[name][1], field_tail(name, self.dim)
                self._create(self.snaps, name, (self.n,) + tail, real if dtype == np.float64 else dtype,
                             compress=not (tail and dtype == np.float64))
            if state is not None:
                group = self.file.create_group("checkpoint")
                for name in CHECKPOINT:
                    value = getattr(state, name)
                    if value is not None:
                        group.create_dataset(name, data=np.asarray(value))
                group.create_dataset("frame", data=-1)
        self._datasets = {name: self.series[name] for name in self.series}
        self._rows = []  # series rows not yet written (``flush``)
        self.file.swmr_mode = True

    @staticmethod
    def _create(group, name, tail, dtype, compress=True):
        group.create_dataset(name, shape=(0,) + tail, maxshape=(None,) + tail, dtype=dtype,
                             chunks=(1,) + tail, compression="gzip" if compress else None,
                             compression_opts=1 if compress else None)

    @staticmethod
    def _append(ds, value):
        ds.resize(ds.shape[0] + 1, axis=0)
        ds[-1] = value

    def append(self, row: dict, snapshot: dict | None = None, tips=None, tip_ids=None, flush: bool = True) -> None:
        """One frame: ``row`` of series values, an optional ``snapshot`` of node fields, the
        crack ``tips`` ``(MAX_TIPS, d)`` (NaN-padded) and their ids (-1-padded).  ``flush``
        makes it visible to readers (and safe from a kill) now; the driver flushes once per
        batch of series frames.  The series rows wait in memory until then and are written
        with one resize and one write per dataset: row by row, the 14 datasets of the SEN
        cost 2.1 ms a frame, a quarter of a step at 1.5e5 nodes."""
        self._rows.append((row, np.full((MAX_TIPS, self.dim), np.nan) if tips is None else tips,
                           np.full(MAX_TIPS, -1) if tip_ids is None else tip_ids))
        if snapshot is not None:
            self._append(self.snaps["t"], row["t"])
            for name in self.snaps:
                if name != "t":
                    self._append(self.snaps[name], snapshot[name])
        if flush:
            self.flush()

    def _write_rows(self) -> None:
        """Write the series rows appended since the last flush."""
        rows, self._rows = self._rows, []
        if not rows:
            return
        columns = {"crack_tips": np.stack([r[1] for r in rows]), "crack_tip_ids": np.stack([r[2] for r in rows])}
        for name, ds in self._datasets.items():
            values = columns[name] if name in columns else np.asarray([r[0][name] for r in rows])
            n = ds.shape[0]
            ds.resize(n + len(rows), axis=0)
            ds[n:] = values

    def flush(self) -> None:
        """Make the frames appended so far visible to readers (and safe from a kill)."""
        self._write_rows()
        self.file.flush()

    def checkpoint(self, state, frame: int) -> None:
        """Store the stepper state (overwriting the previous checkpoint)."""
        self._write_rows()  # the series up to the checkpoint's frame
        group = self.file["checkpoint"]
        for name in CHECKPOINT:
            value = getattr(state, name)
            if value is not None:
                group[name][...] = np.asarray(value)
        group["frame"][...] = frame
        self.file.flush()

    def close(self, status: str = "complete", attrs: dict | None = None, series: dict | None = None) -> None:
        """End SWMR, then set ``status``, extra ``attrs`` and whole ``series`` computed at the
        end, and let go of the writer lock.  The file is reopened without HDF5's file
        locking: we hold the writer lock, and a SWMR reader open in another process (which
        holds an HDF5 file lock) must not make the run lose its status."""
        if self._closed:
            return
        try:
            if self.file.id.valid:
                self._write_rows()
                self.file.close()
            with h5py.File(self.path, "a", libver=LIBVER, locking=False) as f:
                f.attrs["status"] = status
                for k, v in (attrs or {}).items():
                    f.attrs[k] = _attr(v)
                for k, v in (series or {}).items():
                    if k in f["series"]:
                        del f["series"][k]
                    f["series"][k] = np.asarray(v)
        finally:
            self._closed = True
            self.lock.release()


def read_checkpoint(path) -> tuple[dict, int] | None:
    """``(arrays, frame)`` of a file's checkpoint, or None (also of a file whose writer was
    killed, read in SWMR mode)."""
    with open_results(path) as f:
        if "checkpoint" not in f:
            return None
        g = f["checkpoint"]
        frame = int(g["frame"][()])
        if frame < 0:
            return None
        return {k: g[k][...] for k in g if k != "frame"}, frame


def read_results(path, snapshots: bool = True) -> Result:
    """Read a results file written by ``simulate`` (one still being written, or whose writer
    was killed, is read as a SWMR reader sees it).  ``snapshots=False`` leaves them in the
    file (``Result.snapshots`` a ``FileSnapshots``): the attributes and series alone."""
    with open_results(path) as f:
        attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
        res = Result(attrs, f["mesh/positions"][...], f["mesh/volumes"][...])
        res.series = {k: f["series"][k][...] for k in f["series"]}
        if snapshots:
            res.snapshots = {k: f["snapshots"][k][...] for k in f["snapshots"]}
    if not snapshots:
        res.snapshots = FileSnapshots(path)
    return res


def write_series(path, series: dict, attrs: dict | None = None, attrs_on: str | None = None) -> None:
    """Add (or replace) whole ``/series/<name>`` datasets of a finished results file (the
    analysis' energy release rates), with ``attrs`` on the series ``attrs_on``."""
    with h5py.File(path, "a", libver=LIBVER) as f:
        g = f["series"]
        for name, value in series.items():
            if name in g:
                del g[name]
            g.create_dataset(name, data=np.asarray(value, float))
        for key, value in (attrs or {}).items():
            g[attrs_on].attrs[key] = value


def write_reduced(src, dst, keep, fields, digits: int = 8) -> None:
    """A copy of the results file ``src`` at ``dst`` with every attribute, the mesh and every
    series, but only the snapshots ``keep`` (indices) of ``fields``; all gzip-compressed, the
    float fields kept to ``digits`` decimal places (HDF5's scale-offset filter: lossy)."""
    keep = sorted(int(k) for k in keep)
    with open_results(src) as f, h5py.File(dst, "w", libver=("earliest", "v110")) as g:
        for k, v in f.attrs.items():
            g.attrs[k] = v
        g.attrs["reduced_from_snapshots"] = int(f["snapshots/t"].shape[0])
        for name in ("mesh", "series"):
            grp = g.create_group(name)
            for key, ds in f[name].items():
                grp.create_dataset(key, data=ds[...], compression="gzip", compression_opts=9, shuffle=True)
                for k, v in ds.attrs.items():
                    grp[key].attrs[k] = v
        snaps = g.create_group("snapshots")
        snaps.create_dataset("t", data=f["snapshots/t"][...][keep])
        for name in fields:
            if name in f["snapshots"]:
                data = f["snapshots"][name][keep] if keep else f["snapshots"][name][:0]
                lossy = {"scaleoffset": digits} if data.dtype.kind == "f" else {}
                snaps.create_dataset(name, data=data, compression="gzip", compression_opts=9, shuffle=True, **lossy)
