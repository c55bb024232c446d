"""Writers that do not lose data, with real second processes: the writer lock, a writer
killed with SIGKILL (read back and resumed), and ``close`` with a SWMR reader open."""

import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from pdjax.io.hdf5 import (SERIES, ResultsBusy, ResultsWriter, WriterLock, left_open, read_checkpoint,
                           read_results)

N = 6
#: Writes frames 0..5 of ``frame(k)`` through a ResultsWriter in SWMR mode, checkpoints
#: after frame 3, prints "ready" and waits to be killed.
HELPERS = textwrap.dedent("""
    import numpy as np
    from types import SimpleNamespace
    from pdjax.io.hdf5 import SERIES

    N = 6
    POSITIONS = np.stack([np.arange(N) * 1e-3 + 5e-4, np.full(N, 5e-4)], axis=1)

    def frame(k):
        row = {name: k * (i + 1) if name in ("step", "failed_bonds", "softened_nodes") else k * (i + 1) / 3.0
               for i, name in enumerate(SERIES)}
        row["t"] = k * 1e-6
        i = np.arange(N)
        snap = {"u": np.stack([np.sin(k + i) * 1e-6, np.cos(k * i) / 7.0], axis=1),
                "v": np.stack([k + i / 3.0, -i * np.pi], axis=1), "damage": np.clip(0.1 * k * i / 3.0, 0, 1),
                "softening": (i + k) % 2 == 0, "failed": i < k}
        return row, snap

    def state(k):
        return SimpleNamespace(u=np.full((N, 2), k / 3.0), v=np.full((N, 2), -k / 7.0), a=np.zeros((N, 2)),
                               alive=np.ones((3, N), bool), u_lo=None, step=np.int64(10 * k),
                               work=np.float64(k / 9.0), power=np.float64(0.0))
""")
exec(HELPERS)  # the same frames here


def _writer(path, resume_frames=None, lock=None, k_state=0):
    return ResultsWriter(path, {"precision": "float64", "h": 1e-3}, POSITIONS, np.full(N, 1e-6),  # noqa: F821
                         state=state(k_state), resume_frames=resume_frames, lock=lock)  # noqa: F821


def _spawn(tmp_path, body: str):
    """A python process running ``HELPERS`` then ``body``; returns once it printed "ready"."""
    script = tmp_path / f"child_{len(list(tmp_path.glob('child_*')))}.py"
    script.write_text(HELPERS + textwrap.dedent(body))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    line = proc.stdout.readline()
    if line.strip() != "ready":
        proc.kill()
        raise AssertionError(f"child failed: {line}{proc.stderr.read()}")
    return proc


def _kill(proc):
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    for stream in (proc.stdout, proc.stderr):
        stream.close()


def test_second_writer_is_refused_while_the_first_holds_the_file(tmp_path):
    path = tmp_path / "run.h5"
    proc = _spawn(tmp_path, f"""
        import time
        from pdjax.io.hdf5 import WriterLock
        WriterLock({str(path)!r}).acquire()
        print("ready", flush=True)
        time.sleep(120)
    """)
    try:
        with pytest.raises(ResultsBusy, match=f"run.h5 is being written by process {proc.pid}"):
            WriterLock(path).acquire()
        with pytest.raises(ResultsBusy):
            _writer(path)
        assert not path.exists()  # refused before the file was touched
    finally:
        _kill(proc)
    # SIGKILL let go of the lock: the stale lock file does not block the next writer
    assert os.path.exists(f"{path}.lock")
    writer = _writer(path)
    assert open(f"{path}.lock").read().strip() == str(os.getpid())
    writer.close()
    assert not os.path.exists(f"{path}.lock")
    assert read_results(path).attrs["status"] == "complete"


def test_writer_takes_a_held_lock_and_the_lock_is_reentrant(tmp_path):
    path = tmp_path / "run.h5"
    lock = WriterLock(path)
    with lock:
        writer = _writer(path, lock=lock)
        writer.append(*frame(0))  # noqa: F821
        writer.close()
        writer.close()  # a second close changes nothing
        assert lock.held and os.path.exists(f"{path}.lock")  # the caller's acquire still holds it
        with pytest.raises(ResultsBusy, match="this process"):
            WriterLock(path).acquire()
    assert not lock.held and not os.path.exists(f"{path}.lock")
    WriterLock(path).acquire().release()


def test_file_of_a_killed_writer_is_read_and_resumed(tmp_path):
    path = tmp_path / "run.h5"
    proc = _spawn(tmp_path, f"""
        import time
        from pdjax.io.hdf5 import ResultsWriter
        w = ResultsWriter({str(path)!r}, {{"precision": "float64", "h": 1e-3}}, POSITIONS, np.full(N, 1e-6),
                          state=state(0))
        for k in range(6):
            w.append(*frame(k))
            if k == 3:
                w.checkpoint(state(3), 3)
        print("ready", flush=True)
        time.sleep(120)
    """)
    _kill(proc)
    assert left_open(path)
    with pytest.raises(OSError, match="already open for write"):
        h5py.File(path, "r")
    arrays, done = read_checkpoint(path)
    assert done == 3 and arrays["step"] == 30
    np.testing.assert_array_equal(arrays["u"], state(3).u)  # noqa: F821
    before = read_results(path)
    assert before.attrs["status"] == "running" and len(before.series["t"]) == 6

    writer = _writer(path, resume_frames=done + 1, k_state=3)
    for k in (4, 5, 6):
        writer.append(*frame(k))  # noqa: F821
    writer.checkpoint(state(6), 6)  # noqa: F821
    writer.close("complete")
    assert not left_open(path)
    after = read_results(path)
    assert after.attrs["status"] == "complete"
    assert len(after.series["t"]) == 7 and len(after.snapshots["t"]) == 7
    for k in range(7):
        row, snap = frame(k)  # noqa: F821
        for name in SERIES:
            assert after.series[name][k] == row[name], (name, k)
        for name, value in snap.items():
            np.testing.assert_array_equal(after.snapshots[name][k], value, err_msg=f"{name} {k}")
    for k in range(4):  # the kept frames are the killed writer's, bit for bit
        np.testing.assert_array_equal(after.snapshots["u"][k], before.snapshots["u"][k])
    assert read_checkpoint(path)[1] == 6
    with h5py.File(path, "r") as f:  # a plain reader opens it again
        assert f["snapshots/u"].chunks == (1, N, 2) and f["snapshots/u"].maxshape == (None, N, 2)


def test_close_succeeds_with_a_swmr_reader_open_in_another_process(tmp_path):
    path = tmp_path / "run.h5"
    writer = _writer(path)
    for k in range(3):
        writer.append(*frame(k))  # noqa: F821
    proc = _spawn(tmp_path, f"""
        import time, h5py
        f = h5py.File({str(path)!r}, "r", libver="latest", swmr=True)
        assert f["series/t"].shape == (3,)
        print("ready", flush=True)
        time.sleep(120)
    """)
    try:
        writer.close("complete", {"wall_s": 1.5}, {"crack_speed": np.arange(3.0)})
        res = read_results(path)
        assert res.attrs["status"] == "complete" and res.attrs["wall_s"] == 1.5
        np.testing.assert_array_equal(res.series["crack_speed"], np.arange(3.0))
        assert not os.path.exists(f"{path}.lock")
    finally:
        _kill(proc)


def test_xdmf_of_a_file_another_process_is_writing(tmp_path):
    """``write_xdmf`` while the run writes (SWMR): the snapshots flushed so far."""
    from pdjax.io.xdmf import write_xdmf
    path = tmp_path / "run.h5"
    proc = _spawn(tmp_path, f"""
        import time
        from pdjax.io.hdf5 import ResultsWriter
        w = ResultsWriter({str(path)!r}, {{"precision": "float64", "h": 1e-3}}, POSITIONS, np.full(N, 1e-6))
        for k in range(3):
            w.append(*frame(k))
        print("ready", flush=True)
        time.sleep(120)
    """)
    try:
        write_xdmf(path)
        with h5py.File(tmp_path / "run.xdmf.h5", "r") as g:
            assert sorted(g["snapshots/u"]) == ["0", "1", "2"]
            np.testing.assert_array_equal(g["snapshots/u/2"][()][0], frame(2)[1]["u"])  # noqa: F821
    finally:
        _kill(proc)


def test_frames_flushed_once_per_batch_equal_frames_flushed_each(tmp_path):
    """Issue 19, item 1: the driver flushes once per batch of series frames
    (``append(..., flush=False)``, then ``flush``); the file equals one flushed every frame."""
    held, each = str(tmp_path / "held.h5"), str(tmp_path / "each.h5")
    a, b = _writer(held), _writer(each)
    for k in range(6):
        row, snap = frame(k)  # noqa: F821
        tips = np.full((8, 2), np.nan)
        tips[0] = (k * 1e-3, 0.0)
        a.append(row, snap if k % 3 == 0 else None, tips, np.arange(8) - 7 + k, flush=k == 2)
        b.append(row, snap if k % 3 == 0 else None, tips, np.arange(8) - 7 + k)
        if k == 4:
            a.checkpoint(state(k), k)  # noqa: F821
    a.flush()
    a.close(), b.close()
    ra, rb = read_results(held), read_results(each)
    assert set(ra.series) == set(rb.series) and len(ra.series["t"]) == 6
    for name in ra.series:
        np.testing.assert_array_equal(ra.series[name], rb.series[name], err_msg=name)
        assert ra.series[name].dtype == rb.series[name].dtype, name
    for name in rb.snapshots:
        np.testing.assert_array_equal(ra.snapshots[name], rb.snapshots[name], err_msg=name)
