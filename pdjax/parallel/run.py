"""The sharded run driver behind ``simulate(..., devices=N)``: the host loop of
``dynamics/simulate.py`` around the sharded save interval (``stepping.advance``).

Results:

* one process (CPU devices, or the GPUs of one host): one results file, the same layout as
  an unsharded run's.  The host copies each device's own block of the saved node fields
  (device-to-host, no collective) and writes them; the crack tracker sees the whole
  softening zone, so every series equals the unsharded run's.  The checkpoint is stored in
  the global layout: a run checkpointed on ``N`` devices resumes on ``M`` (or unsharded).
* several processes (``jax.distributed``): one writer per process, ``<out>.p<k>.h5``, each
  a complete results file of the process's contiguous range of nodes (``node_start``,
  ``node_stop`` attributes) with the global series (reduced in the compiled program, the
  same in every part).  One file per process and not one shared file: HDF5 writes one
  file from one process unless h5py is built against parallel HDF5 (MPI-IO), which the
  ordinary wheels are not, and SWMR allows a single writer.  ``read_parts`` joins the parts.
  Not produced there: the host crack tracker's series (``crack_tips``, ``crack_tip_ids``,
  ``crack_length``, ``crack_speed`` are NaN/-1: they need the whole softening zone on one
  host; run ``cracks.crack_tips`` on the joined snapshots), checkpoints and resume.

A NaN/Inf frame stops the run naming the save interval it appeared in (the unsharded
driver also replays the interval to name the step).
"""

from __future__ import annotations

import math
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..dynamics.simulate import (CrackTracker, SimulationError, _positive, _progress, _resumable,
                                 _state_from, check_energy, close_run, resolve_time_step, restore_frames)
from ..io.hdf5 import (MAX_TIPS, SERIES, SNAPSHOTS, Result, ResultsWriter, check_writable,
                       read_checkpoint, read_results)
from . import stepping
from .domain import ShardPlan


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


def _host(x):
    """A replicated (or single-device) array's value on this host."""
    return np.asarray(x.addressable_data(0)) if isinstance(x, jax.Array) else np.asarray(x)


def simulate_sharded(scene, t_end: float = 560e-6, dt=0.02e-6, save_every: float = 10e-6, out=None,
                     snapshot_every: int = 1, progress: bool = True, state=None, checkpoint_every: int = 0,
                     resume: bool = False, fields=None, xdmf: bool = True, devices=None) -> Result:
    """``simulate`` on a device mesh (arguments as ``simulate``; ``devices``: an int, ``"all"``
    or a sequence of devices).  ``state`` is a global ``State`` (an unsharded run's)."""
    t_start = time.perf_counter()
    _positive("t_end", t_end)
    _positive("save_every", save_every)
    dt = resolve_time_step(scene, dt, save_every)
    if not isinstance(snapshot_every, int) or snapshot_every < 1:
        raise ValueError(f"snapshot_every must be a positive integer, got {snapshot_every!r}")
    multi = jax.process_count() > 1
    if multi and (checkpoint_every or resume):
        raise ValueError("checkpoints and resume are not available in multi-process runs yet")
    path = None if out is None else (part_path(out, jax.process_index()) if multi else out)
    if path is not None:
        check_writable(path)
    n_total = int(round(t_end / dt))
    per_save = max(1, int(round(save_every / dt)))
    blocks = [per_save] * (n_total // per_save) + ([n_total % per_save] if n_total % per_save else [])
    fields = tuple(scene.meta.get("fields", SNAPSHOTS) if fields is None else fields)
    unknown = [f for f in fields if f not in SNAPSHOTS]
    if unknown:
        raise ValueError(f"unknown snapshot fields {unknown}; choose from {SNAPSHOTS}")

    plan = ShardPlan(scene.model, devices)
    dtype = jnp.asarray(scene.model.material.c).dtype
    dt_arr = jnp.asarray(dt, dtype)
    attrs = {**scene.attrs(), "dt": dt, "t_end": n_total * dt, "save_every": per_save * dt,
             "snapshot_every": snapshot_every, "fields": ",".join(fields), "devices": plan.n,
             "device_kind": plan.mesh.devices.flat[0].device_kind}
    # this process's nodes: a contiguous range of node ids (columns are split)
    local = [d for d in plan.mesh.devices.flat if d.process_index == jax.process_index()]
    ranks = [i for i, d in enumerate(plan.mesh.devices.flat) if d in local]
    c0, c1 = min(ranks) * plan.nb, min((max(ranks) + 1) * plan.nb, plan.nx)
    ids = plan.local_nodes(c0, c1 - c0)
    positions, volumes = scene.positions[ids], scene.volumes[ids]
    if multi:
        attrs.update(processes=jax.process_count(), part=jax.process_index(), node_start=int(ids[0]),
                     node_stop=int(ids[-1]) + 1)
    cols, rows = plan.index[0][ids] - c0, plan.index[1][ids]

    def node_values(arr):
        start, data = plan.local_columns(arr, 0)
        return data[cols + c0 - start, rows]

    if state is None:
        sstate = stepping.initial_state(plan)
    else:
        sstate = plan.shard_state(state)
    series0, nodes0 = stepping.first_frame(plan, sstate, dt_arr, fields)
    series_keys = SERIES + tuple(k for k in series0 if k not in SERIES and k != "finite")
    result = Result(attrs, positions, volumes, {k: [] for k in series_keys + ("crack_tips", "crack_tip_ids")},
                    {"t": [], **{k: [] for k in fields}})
    tracker = None if multi else CrackTracker(scene)
    done = 0
    if resume and path is not None and os.path.exists(path):
        previous = _resumable(path, attrs)
        if previous is not None and previous.attrs.get("status") == "complete":
            return previous
        saved = read_checkpoint(path) if previous is not None else None
        if saved is not None:
            arrays, done = saved
            sstate = plan.shard_state(_state_from(plan.gather_state(sstate), arrays, scene.model))
            restore_frames(result, previous, done, tracker)
    writer = None
    if path is not None:
        writer = ResultsWriter(path, attrs, positions, volumes, series_keys, fields,
                               plan.gather_state(sstate) if checkpoint_every else None,
                               resume_frames=done + 1 if done else None)

    def record(series, nodes, index, snapshot):
        row = {k: _host(series[k]).item() for k in series_keys if k != "crack_length"}
        padded = np.full((MAX_TIPS, 2), np.nan)
        padded_ids = np.full(MAX_TIPS, -1, np.int64)
        if tracker is not None:
            tips, tip_ids, row["crack_length"] = tracker(node_values(nodes["softening"]))
            padded[:min(len(tips), MAX_TIPS)] = tips[:MAX_TIPS]
            padded_ids[:min(len(tip_ids), MAX_TIPS)] = tip_ids[:MAX_TIPS]
        else:
            row["crack_length"] = math.nan
        for k in series_keys:
            result.series[k].append(row[k])
        result.series["crack_tips"].append(padded)
        result.series["crack_tip_ids"].append(padded_ids)
        snap = None
        if snapshot:
            snap = {k: node_values(nodes[k]) for k in fields}
            result.snapshots["t"].append(row["t"])
            for k, v in snap.items():
                result.snapshots[k].append(v)
        if writer is not None:
            writer.append(row, snap, padded, padded_ids)
        return row

    bar = _progress(n_total * dt, progress and jax.process_index() == 0)
    if bar is not None and done:
        bar.update(sum(blocks[:done]) * dt * 1e6)
    status = "complete"
    try:
        if not done:
            record(series0, nodes0, 0, True)
        e0 = float(result.series["kinetic_energy"][0] + result.series["strain_energy"][0])
        t_wall, step0 = time.perf_counter(), int(_host(sstate.step))

        def finish(index, n, start_step, block_state, series, nodes, snapshot):
            """Host work of one block: checks, saving, checkpoint, progress."""
            if not bool(_host(series["finite"])):
                raise SimulationError(f"the state became NaN/Inf between steps {start_step} and {start_step + n} "
                                      f"(t = {start_step * dt * 1e6:.4f} to {(start_step + n) * dt * 1e6:.4f} us); "
                                      f"frames up to t = {start_step * dt * 1e6:.4f} us are saved")
            row = record(series, nodes, index, snapshot)
            check_energy(row, e0)
            if writer is not None and checkpoint_every and index % checkpoint_every == 0:
                writer.checkpoint(plan.gather_state(block_state), index)
            if bar is not None:
                rate = (row["step"] - step0) / max(time.perf_counter() - t_wall, 1e-9)
                bar.set_postfix_str(f"{rate:.0f} steps/s on {plan.n} devices")
                bar.update(n * dt * 1e6)

        # as in simulate: the next block is dispatched before the host saves the last one
        pending, start_step = None, step0
        for index, n in enumerate(blocks, start=1):
            if index <= done:
                continue
            snapshot = index % snapshot_every == 0
            sstate, series, nodes = stepping.advance(plan, sstate, dt_arr, n, snapshot, fields)
            if pending is not None:
                finish(*pending)
            pending = (index, n, start_step, sstate, series, nodes, snapshot)
            start_step += n
        if pending is not None:
            finish(*pending)
    except BaseException as err:
        status = f"stopped: {err}"
        raise
    finally:
        state = None if multi else jax.tree_util.tree_map(jnp.asarray, plan.gather_state(sstate))
        close_run(result, state, writer, bar, status, time.perf_counter() - t_start, bool(done), path, xdmf)
    return result
