"""Crack-tip ids across a resumed run (issue 20, item 4)."""

import numpy as np
import pytest

import pdjax
import pdjax.dynamics.execution


class _Stop(Exception):
    pass


class _StopAfter(pdjax.dynamics.execution.LocalExecution):
    """Raises at the ``after``-th dispatch of a block: the run stops as if killed there."""

    def __init__(self, scene, after):
        super().__init__(scene)
        self.calls, self.after = 0, after

    def advance(self, *args):
        self.calls += 1
        if self.calls > self.after:
            raise _Stop
        return super().advance(*args)


def test_resumed_run_continues_the_crack_tip_ids(tmp_path):
    """The tearing SEN of test_dynamics (eps = 10 mm, m = 3, f0 = 3e11 Pa/s to 50 us): its
    softening zone splits and merges into up to 8 tips with ids 0 to 10 by 160 us, new ids
    appearing at 60, 110, 120, 140 and 150 us.  Stopped after 12 blocks (a checkpoint every
    frame), then resumed: the tracker restarts from the last saved frame's tips and ids and
    the next free id, so the tips, their ids and the crack length equal an uninterrupted
    run's at every frame, exactly (the host-side tracking is deterministic; the states are
    bit-equal after the checkpoint)."""
    scene = pdjax.sen(horizon=0.01, m=3, f0=3e11, ramp_time=50e-6)
    kw = dict(t_end=160e-6, dt=0.4e-6, save_every=10e-6, progress=False, checkpoint_every=1)
    whole = pdjax.simulate(scene, out=str(tmp_path / "whole.h5"), **kw)
    out = str(tmp_path / "stopped.h5")
    with pytest.raises(_Stop):
        pdjax.simulate(scene, out=out, execution=_StopAfter(scene, 12), **kw)
    kept = pdjax.read_results(out).series["t"]
    assert 6 <= len(kept) <= 13 and kept[-1] < 160e-6  # stopped with tips, before the new ids
    resumed = pdjax.simulate(scene, out=out, resume=True, **kw)
    ids = whole.series["crack_tip_ids"]
    assert ids.max() == 10 and ids[len(kept) - 1].max() < ids.max()  # ids made after the stop
    for key in ("t", "crack_tip_ids", "crack_tips", "crack_length", "failed_bonds"):
        np.testing.assert_array_equal(resumed.series[key], whole.series[key], err_msg=key)
        np.testing.assert_array_equal(pdjax.read_results(out).series[key], whole.series[key], err_msg=key)
