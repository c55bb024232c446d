"""The run driver: validates, compiles once, steps in blocks, saves frames, guards blow-ups.

The jitted unit is one save interval: ``save_every / dt`` steps in a ``lax.scan`` followed
by the reduced frame (``stepper.rollout`` with ``n_outer = 1``).  The host loop around it
shows progress, streams frames to the HDF5 file and checks each frame for NaN/Inf and for
energy blow-up.  When a frame is not finite the block is replayed step by step from its
start to name the first bad step; everything saved before it stays in the file.
"""

from __future__ import annotations

import math
import os
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import diagnostics
from ..io.hdf5 import (CHECKPOINT, MAX_TIPS, SERIES, SNAPSHOTS, Result, ResultsWriter, check_writable, read_checkpoint,
                       read_results)
from ..io.xdmf import write_xdmf
from .cracks import crack_speed, crack_tips, track_tips
from .stability import critical_time_step
from .stepper import initial_state, rollout, step

#: A run stops when ``K + PD + fracture`` exceeds this multiple of the energy put in.
ENERGY_BLOWUP_FACTOR = 2.0


class SimulationError(RuntimeError):
    """A run stopped: non-finite state or energy blow-up."""


@eqx.filter_jit
def _advance(model, state, dt, n_steps: int, snapshot: bool, fields: tuple):
    frame = lambda mdl, s: diagnostics.frame(mdl, s, dt, snapshot, fields)
    state, frames = rollout(model, state, dt, n_steps, 1, frame)
    return state, jax.tree_util.tree_map(lambda x: x[0], frames)


#: The frame of the initial state, one compiled program (not one per operation).
_first_frame = eqx.filter_jit(diagnostics.frame)


@eqx.filter_jit
def _finite_steps(model, state, dt, n_steps: int):
    def body(s, _):
        s = step(model, s, dt)
        return s, jnp.all(jnp.isfinite(s.u)) & jnp.all(jnp.isfinite(s.v))
    return jax.lax.scan(body, state, None, length=n_steps)[1]


#: Environment variable that caps the end time of every run (s): a smoke test of a script or
#: of the README's code blocks runs them as written, only shorter.  Unset: no cap.
T_END_MAX_ENV = "PDJAX_T_END_MAX"


def capped_t_end(t_end):
    """``t_end``, or ``$PDJAX_T_END_MAX`` (s) where that is set and smaller."""
    cap = os.environ.get(T_END_MAX_ENV)
    if not cap:
        return t_end
    try:
        cap = float(cap)
    except ValueError:
        raise ValueError(f"{T_END_MAX_ENV} must be a time in s, got {cap!r}") from None
    return min(t_end, cap) if isinstance(t_end, (int, float, np.floating)) else t_end


def _positive(name, value):
    if not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number of seconds, got {value!r}")


#: ``dt="auto"`` takes this fraction of the guaranteed-stable (Gershgorin) limit.  At
#: eps = 2.5 mm, dt = 0.41 x that limit (0.2 us) gives the same crack-tip history as the
#: paper's 0.02 us and a displacement within 3e-5 (benchmarks/accuracy.py).
AUTO_SAFETY = 0.4


def resolve_time_step(scene, dt, save_every: float | None = None, safety: float = AUTO_SAFETY) -> float:
    """A validated ``dt`` (s).  ``"auto"`` gives ``safety`` times the guaranteed-stable limit,
    rounded down so that a whole number of steps fills ``save_every``."""
    limit = critical_time_step(scene.model)
    if dt == "auto":
        dt = safety * limit
        if save_every:
            dt = save_every / math.ceil(save_every / dt * (1 - 1e-12))
        return dt
    _positive("dt", dt)
    if dt > limit:
        raise ValueError(f"dt = {dt:.4g} s is above the stability limit {limit:.4g} s of this scene "
                         f"(linearised, Gershgorin bound); use dt <= {limit:.4g} or dt='auto'")
    return float(dt)


def simulate(scene, t_end: float = 560e-6, dt=0.02e-6, save_every: float = 10e-6,
             out=None, snapshot_every: int = 1, progress: bool = True, state=None,
             checkpoint_every: int = 0, resume: bool = False, fields=None, xdmf: bool = True,
             devices=None) -> Result:
    """Run the explicit scheme and return the saved series and snapshots.

    Args:
        scene: a ``Scene`` (e.g. ``pdjax.sen()``).
        t_end: end time, s.
        dt: time step, s, or ``"auto"`` (``AUTO_SAFETY`` x the stability limit, a divisor of
            ``save_every``); refused above the stability limit.
        save_every: interval between saved frames, s (rounded to whole steps).
        out: path of the HDF5 results file, or None.
        snapshot_every: keep the node fields every this many frames.
        fields: the snapshot fields, of ``u``, ``v``, ``damage``, ``softening``, ``failed``
            (default: the scene's ``meta["fields"]``, else all).
        progress: show a progress bar on stderr.
        state: a ``State`` to start from (default: rest at t = 0).
        checkpoint_every: store the stepper state in ``out`` every this many frames (0: never).
        resume: if ``out`` holds an unfinished run of the same settings with a checkpoint,
            continue it from there (a finished one is read back and returned as it is).
        xdmf: write ``out`` with ``.xdmf`` beside it (ParaView opens the snapshots).
        devices: split the grid over a device mesh (``pdjax.parallel``; docs/sharding.md):
            an int N (the first N devices), ``"all"`` or a sequence of devices; None: one
            device, unsharded.  On a CPU, N devices must exist before JAX starts
            (``pdjax.parallel.use_cpu_devices``); fewer raise a ValueError.

    Returns:
        ``Result`` with ``series`` (every frame, t = 0 included) and ``snapshots``.

    Raises:
        ValueError: bad input, before anything is compiled.
        SimulationError: NaN/Inf or energy blow-up; the file keeps the frames before it.
    """
    if devices is not None:
        from ..parallel.run import simulate_sharded
        return simulate_sharded(scene, t_end, dt, save_every, out, snapshot_every, progress, state,
                                checkpoint_every, resume, fields, xdmf, devices)
    t_start = time.perf_counter()
    t_end = capped_t_end(t_end)
    _positive("t_end", t_end)
    _positive("save_every", save_every)
    dt = resolve_time_step(scene, dt, save_every)
    if not isinstance(snapshot_every, int) or snapshot_every < 1:
        raise ValueError(f"snapshot_every must be a positive integer, got {snapshot_every!r}")
    if out is not None:
        check_writable(out)
    n_total = int(round(t_end / dt))
    per_save = max(1, int(round(save_every / dt)))
    blocks = [per_save] * (n_total // per_save) + ([n_total % per_save] if n_total % per_save else [])

    model = scene.model
    fields = tuple(scene.meta.get("fields", SNAPSHOTS) if fields is None else fields)
    unknown = [f for f in fields if f not in SNAPSHOTS]
    if unknown:
        raise ValueError(f"unknown snapshot fields {unknown}; choose from {SNAPSHOTS}")
    attrs = {**scene.attrs(), "dt": dt, "t_end": n_total * dt, "save_every": per_save * dt,
             "snapshot_every": snapshot_every, "fields": ",".join(fields)}
    dt_arr = jnp.asarray(dt, jnp.asarray(model.material.c).dtype)
    state = initial_state(model) if state is None else state
    first = _first_frame(model, state, dt_arr, True, fields)
    series_keys = SERIES + tuple(k for k, v in first.items()
                                 if k not in SERIES and k != "finite" and np.ndim(v) == 0)
    result = Result(attrs, scene.positions, scene.volumes, {k: [] for k in series_keys + ("crack_tips", "crack_tip_ids")},
                    {"t": [], **{k: [] for k in fields}})
    tracker = CrackTracker(scene)
    done = 0  # frames already computed (resume)
    if resume and out is not None and os.path.exists(out):
        previous = _resumable(out, attrs)
        if previous is not None and previous.attrs.get("status") == "complete":
            return previous
        saved = read_checkpoint(out) if previous is not None else None
        if saved is not None:
            arrays, done = saved
            state = _state_from(state, arrays, model)
            restore_frames(result, previous, done, tracker)
    if out is None:
        writer = None
    else:
        writer = ResultsWriter(out, attrs, scene.positions, scene.volumes, series_keys, fields,
                               state if checkpoint_every else None, resume_frames=done + 1 if done else None)

    def record(frame, index):
        row = {k: np.asarray(frame[k]).item() for k in series_keys if k != "crack_length"}
        tips, ids, row["crack_length"] = tracker(np.asarray(frame["softening"]))
        padded = np.full((MAX_TIPS, 2), np.nan)
        padded[:min(len(tips), MAX_TIPS)] = tips[:MAX_TIPS]
        padded_ids = np.full(MAX_TIPS, -1, np.int64)
        padded_ids[:min(len(ids), MAX_TIPS)] = ids[:MAX_TIPS]
        for k in series_keys:
            result.series[k].append(row[k])
        result.series["crack_tips"].append(padded)
        result.series["crack_tip_ids"].append(padded_ids)
        snap = None
        if index % snapshot_every == 0 and "u" in frame:
            snap = {k: np.asarray(frame[k]) for k in fields}
            result.snapshots["t"].append(row["t"])
            for k, v in snap.items():
                result.snapshots[k].append(v)
        if writer is not None:
            writer.append(row, snap, padded, padded_ids)
        return row

    bar = _progress(n_total * dt, progress)
    if bar is not None and done:
        bar.update(sum(blocks[:done]) * dt * 1e6)
    status = "complete"
    try:
        if not done:
            record(first, 0)
        e0 = float(result.series["kinetic_energy"][0] + result.series["strain_energy"][0])
        t_wall = time.perf_counter()

        def finish(index, n, start, block_state, frame):
            """Host work of one block: checks, saving, checkpoint, progress."""
            if not bool(frame["finite"]):
                flags = np.asarray(_finite_steps(model, start, dt_arr, n))
                bad = int(start.step) + int(np.argmin(flags)) + 1
                raise SimulationError(f"the state became NaN/Inf at step {bad} (t = {bad * dt * 1e6:.4f} us); "
                                      f"frames up to t = {int(start.step) * dt * 1e6:.4f} us are saved")
            row = record(frame, index)
            check_energy(row, e0)
            if writer is not None and checkpoint_every and index % checkpoint_every == 0:
                writer.checkpoint(block_state, index)
            if bar is not None:
                rate = (int(row["step"]) - int(first["step"])) / max(time.perf_counter() - t_wall, 1e-9)
                tip = row.get("crack_tip", row["crack_length"])
                bar.set_postfix_str(f"{rate:.0f} steps/s, {'tip' if 'crack_tip' in row else 'crack'} "
                                    f"{tip * 1e3:.1f} mm")
                bar.update(n * dt * 1e6)

        # The next block is dispatched before the host saves the last one (JAX runs it
        # asynchronously), so writing a frame does not stall the stepping.
        pending = None
        for index, n in enumerate(blocks, start=1):
            if index <= done:
                continue
            start = state
            try:
                state, frame = _advance(model, state, dt_arr, n, index % snapshot_every == 0, fields)
            except BaseException:  # interrupted: keep the block already computed
                if pending is not None:
                    state = pending[3]
                    finish(*pending)
                raise
            if pending is not None:
                finish(*pending)
            pending = (index, n, start, state, frame)
        if pending is not None:
            finish(*pending)
    except BaseException as err:
        status = f"stopped: {err}"
        raise
    finally:
        close_run(result, state, writer, bar, status, time.perf_counter() - t_start, bool(done), out, xdmf)
    return result


def restore_frames(result, previous, done: int, tracker) -> None:
    """Resuming: the series of the first ``done`` frames and the snapshots up to them, from the
    previous part's file; the crack tracker continues its tip ids."""
    for k in result.series:
        result.series[k] = list(previous.series[k][:done + 1])
    if tracker is not None:
        tracker.resume(result.series["crack_tips"], result.series["crack_tip_ids"])
    t_last = result.series["t"][-1]
    keep = np.asarray(previous.snapshots.get("t", [])) <= t_last * (1 + 1e-12)
    for k in result.snapshots:
        saved_k = previous.snapshots.get(k)
        result.snapshots[k] = list(np.asarray(saved_k)[keep]) if saved_k is not None and keep.size else []


def check_energy(row: dict, e0: float) -> None:
    """Stop on energy blow-up: ``K + PD + fracture`` above ``ENERGY_BLOWUP_FACTOR`` times the
    energy put in (``e0`` at rest plus the external work)."""
    total = row["kinetic_energy"] + row["strain_energy"] + row["fracture_energy"]
    budget = ENERGY_BLOWUP_FACTOR * max(abs(row["external_work"]) + e0, 1e-12)
    if total > budget:
        raise SimulationError(f"energy blow-up at step {row['step']} (t = {row['t'] * 1e6:.4f} us): "
                              f"K + PD + fracture = {total:.4g} J/m exceeds {ENERGY_BLOWUP_FACTOR} x "
                              f"the energy put in ({budget / ENERGY_BLOWUP_FACTOR:.4g} J/m)")


def close_run(result, state, writer, bar, status: str, spent: float, resumed: bool, out, xdmf: bool) -> None:
    """The end of a run, finished or stopped: series and snapshots as arrays, the crack
    speed, the file's status and wall time (summed over resumed parts), the XDMF."""
    if bar is not None:
        bar.close()
    result.series = {k: np.asarray(v) for k, v in result.series.items()}
    result.series["crack_speed"] = crack_speed(result.series["t"], result.series["crack_length"])
    result.snapshots = {k: _stack_releasing(v) for k, v in result.snapshots.items()}
    result.state = state
    if writer is not None:
        previous_wall = float(writer.file.attrs.get("wall_s", 0.0)) if resumed else 0.0
        writer.close(status, {"wall_s": spent + previous_wall}, {"crack_speed": result.series["crack_speed"]})
        if xdmf:
            write_xdmf(out)


def _stack_releasing(frames: list) -> np.ndarray:
    """``np.stack(frames)``, dropping each frame from the list once copied: the snapshots of a
    long run are not held twice (0.28 GB per field at eps = 0.625 mm)."""
    if not frames:
        return np.asarray(frames)
    first = np.asarray(frames[0])
    out = np.empty((len(frames),) + first.shape, first.dtype)
    for i in range(len(frames)):
        out[i] = frames[i]
        frames[i] = None
    return out


class CrackTracker:
    """Host-side crack tips of a scene's frames: the extreme points of the softening zone's
    connected components (``cracks.crack_tips``), rooted at the pre-crack tips, each with an
    id that follows it from frame to frame (``cracks.track_tips``, jumps of at most 10
    horizons per frame): the tips with one id over time are one crack's path."""

    def __init__(self, scene):
        meta = scene.meta
        self.h, self.horizon = meta["h"], meta["horizon"]
        origin = np.asarray(meta.get("origin", (0.0, 0.0)))
        self.positions = np.asarray(scene.positions)
        self.index = np.rint((self.positions - origin) / self.h - 0.5).astype(np.int64)
        self.seeds = tuple(tuple(s) for s in meta.get("seeds", ()))
        if meta.get("symmetric"):  # a seed on the mirror line roots the upper half's crack
            self.seeds = tuple((x, max(y, meta["mirror_y"] + 0.5 * self.h)) for x, y in self.seeds)
        self.previous, self.ids, self.next_id = np.zeros((0, 2)), np.zeros(0, np.int64), 0

    def resume(self, tips, ids) -> None:
        """Continue the ids of saved frames ``tips (F, K, 2)``, ``ids (F, K)`` (NaN / -1 padded)."""
        ids = np.asarray(ids)
        if ids.size:
            keep = ids[-1] >= 0
            self.previous, self.ids = np.asarray(tips)[-1][keep], ids[-1][keep]
            self.next_id = int(ids.max()) + 1

    def __call__(self, softening):
        """``(tips (K, 2), ids (K,), length of the longest crack)`` for a node mask, m."""
        found = None
        if softening.any():
            found = crack_tips(self.index, self.positions, softening, self.h, self.horizon, self.seeds)
        if found is None or not len(found):
            self.previous, self.ids = np.zeros((0, 2)), np.zeros(0, np.int64)
            return self.previous, self.ids, 0.0
        ids = track_tips(self.previous, found.tips, 10 * self.horizon, self.ids, self.next_id)
        self.previous, self.ids = found.tips, ids
        self.next_id = max(self.next_id, int(ids.max()) + 1)
        return found.tips, ids, float(found.lengths.max())


def _resumable(out, attrs):
    """The previous run in ``out`` if it has the same settings, else None (started anew)."""
    try:
        previous = read_results(out)
    except (OSError, KeyError):
        return None
    keys = ("horizon", "m", "dt", "t_end", "save_every", "snapshot_every", "c", "beta", "preset",
            "precision", "failure", "symmetric")
    same = all(np.all(np.asarray(previous.attrs.get(k)) == np.asarray(attrs.get(k))) for k in keys
               if k in attrs)
    if not same:
        raise ValueError(f"{out} holds a run with other settings; remove it or choose another --out")
    return previous


def _state_from(template, arrays, model):
    """A ``State`` shaped like ``template`` with the checkpoint's arrays (a boolean ``alive``
    of an earlier version is packed as the kernel carries it)."""
    fields = {}
    for name in CHECKPOINT:
        ref = getattr(template, name)
        if ref is None:
            fields[name] = None
            continue
        value = model.carried_alive(jnp.asarray(arrays[name])) if name == "alive" else arrays[name]
        fields[name] = jnp.asarray(value, ref.dtype)
    return type(template)(**fields)


def _progress(total_s: float, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is a core dependency; stay quiet if it is missing
        return None
    return tqdm(total=round(total_s * 1e6, 6), unit="us", file=sys.stderr, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} us [{elapsed}<{remaining}{postfix}]")
