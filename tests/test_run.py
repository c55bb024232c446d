"""A run end to end: HDF5 layout, the CLI, bad input and NaN guards."""

import h5py
import numpy as np
import pytest

import pdjax
from conftest import small_sen
from pdjax.cli import main
from pdjax.dynamics.execution import LocalExecution
from pdjax.dynamics.stepper import initial_state

ATTRS = ("horizon", "m", "h", "dt", "t_end", "rho", "E", "Gc", "c", "beta", "influence", "failure",
         "k", "preset", "precision", "pdjax_version", "status")


def test_hdf5_layout_is_complete_and_reads_back(tmp_path, scene):
    out = tmp_path / "run.h5"
    res = pdjax.simulate(scene, t_end=20e-6, dt=0.05e-6, save_every=5e-6, out=str(out), progress=False)
    with h5py.File(out) as f:
        for a in ATTRS:
            assert a in f.attrs, a
        assert f.attrs["status"] == "complete"
        N = scene.n_nodes
        assert f["mesh/positions"].shape == (N, 2)
        assert f["mesh/volumes"].shape == (N,)
        for name in ("t", "crack_tip", "kinetic_energy", "strain_energy", "external_work"):
            assert f["series"][name].shape == (5,)
        assert f["snapshots/u"].shape == (5, N, 2)
        assert f["snapshots/v"].shape == (5, N, 2)
        assert f["snapshots/softening"].shape == (5, N)
        assert f["snapshots/softening"].dtype == bool
    back = pdjax.read_results(out)
    np.testing.assert_allclose(back.series["t"], [0, 5e-6, 10e-6, 15e-6, 20e-6], rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(back.snapshots["u"], res.snapshots["u"])
    np.testing.assert_array_equal(back.positions, scene.positions)
    assert back.attrs["horizon"] == scene.meta["horizon"]


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_cli_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "cli.h5"
    rc = main(["sen", "--horizon", "0.01", "--t-end", "2e-5", "--dt", "5e-8", "--save-every", "1e-5",
               "--out", str(out), "--quiet"])
    assert rc == 0
    assert out.exists() and (tmp_path / "cli.png").stat().st_size > 1000
    assert pdjax.read_results(out).series["t"].shape == (3,)
    assert "crack tip" in capsys.readouterr().out


def test_cli_reports_bad_input(tmp_path, capsys):
    assert main(["sen", "--horizon", "-1", "--out", str(tmp_path / "x.h5")]) == 2
    assert "horizon" in capsys.readouterr().err


@pytest.mark.parametrize("kwargs,match", [
    (dict(dt=0.0), "dt"), (dict(dt=-1e-8), "dt"), (dict(dt=1e-5), "stability limit"),
    (dict(t_end=0.0), "t_end"), (dict(t_end=float("inf")), "t_end"),
    (dict(save_every=-1.0), "save_every"), (dict(out="/nonexistent-folder/x.h5"), "cannot write"),
    (dict(save_every=2e-6), "save_every = 2e-06 s is longer than t_end"), (dict(dt="fast"), "dt must be"),
    (dict(fields=[]), "fields .* is empty"), (dict(fields=("u", "u")), "twice"),
    (dict(snapshot_every=True), "snapshot_every"),
])
def test_bad_run_input_raises_before_compiling(scene, kwargs, match):
    args = dict(t_end=1e-6, dt=0.05e-6, save_every=0.5e-6, progress=False)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        pdjax.simulate(scene, **args)


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_nan_stops_the_run_and_keeps_saved_frames(tmp_path, scene):
    """A NaN planted in the velocity reaches the state at the first step; the error names it."""
    import jax.numpy as jnp
    state = initial_state(scene.model)
    state = state.__class__(state.u, state.v.at[(0,) * state.v.ndim].set(jnp.nan), state.a,
                            state.alive, state.step, state.work, state.power)
    out = tmp_path / "nan.h5"
    with pytest.raises(pdjax.SimulationError, match=r"step 1 \(t = 0.0500 us\)"):
        pdjax.simulate(scene, t_end=2e-6, dt=0.05e-6, save_every=1e-6, out=str(out), progress=False,
                       state=state)
    back = pdjax.read_results(out)
    assert back.attrs["status"].startswith("stopped")
    assert back.series["t"].shape == (1,)


def test_dt_auto_is_below_the_limit_and_divides_the_save_interval(scene):
    res = pdjax.simulate(scene, t_end=20e-6, dt="auto", save_every=10e-6, progress=False)
    dt, limit = res.attrs["dt"], pdjax.critical_time_step(scene.model)
    assert 0.3 * limit < dt <= 0.4 * limit
    assert abs(10e-6 / dt - round(10e-6 / dt)) < 1e-9
    np.testing.assert_allclose(res.series["t"], [0, 10e-6, 20e-6], rtol=1e-12, atol=1e-18)


class _Interrupted(LocalExecution):
    """One device, interrupted (KeyboardInterrupt) in the ``stop_at``-th block; ``stop_at=0``
    refuses to advance at all (a finished run must not step)."""

    def __init__(self, scene, stop_at):
        super().__init__(scene)
        self.stop_at, self.calls = stop_at, 0

    def advance(self, *args):
        self.calls += 1
        if self.calls == self.stop_at or self.stop_at == 0:
            raise KeyboardInterrupt("session ended")
        return super().advance(*args)


def _interrupt_after_three_frames(scene, out, kw):
    """Run into ``out`` and stop it (KeyboardInterrupt) in its fourth block."""
    with pytest.raises(KeyboardInterrupt):
        pdjax.simulate(scene, out=out, execution=_Interrupted(scene, 4), **kw)


def test_interrupted_run_resumes_from_checkpoint(tmp_path, scene, monkeypatch):
    kw = dict(t_end=30e-6, dt=0.05e-6, save_every=5e-6, progress=False, checkpoint_every=1)
    whole = pdjax.simulate(scene, **kw)
    out = str(tmp_path / "resume.h5")
    _interrupt_after_three_frames(scene, out, kw)
    assert pdjax.read_results(out).attrs["status"] == "stopped: interrupted"
    assert pdjax.read_results(out).series["t"].shape == (4,)  # t = 0 and three frames
    resumed = pdjax.simulate(scene, out=out, resume=True, **kw)
    for k in ("t", "crack_tip", "strain_energy", "external_work"):
        np.testing.assert_array_equal(resumed.series[k], whole.series[k])
    np.testing.assert_array_equal(resumed.snapshots["u"], whole.snapshots["u"])
    back = pdjax.read_results(out)
    assert back.attrs["status"] == "complete"
    np.testing.assert_array_equal(back.snapshots["u"], whole.snapshots["u"])
    # a finished run is not recomputed
    again = pdjax.simulate(scene, out=out, resume=True, execution=_Interrupted(scene, 0), **kw)
    np.testing.assert_array_equal(again.series["t"], whole.series["t"])
    with pytest.raises(ValueError, match="other settings"):
        pdjax.simulate(scene, out=out, resume=True, **{**kw, "dt": 0.04e-6})


def test_checkpoint_with_a_boolean_alive_resumes(tmp_path, scene, monkeypatch):
    """A checkpoint written by pdjax 0.2 (``alive`` as the boolean ``(B, nx, ny)`` mask) resumes
    to the same run: the mask is packed on reading and its dataset replaced on writing."""
    import jax.numpy as jnp
    kw = dict(t_end=30e-6, dt=0.05e-6, save_every=5e-6, progress=False, checkpoint_every=1)
    whole = pdjax.simulate(scene, **kw)
    out = str(tmp_path / "old.h5")
    _interrupt_after_three_frames(scene, out, kw)
    with h5py.File(out, "a") as f:
        words = f["checkpoint/alive"][...]
        assert words.dtype == np.uint32
        mask = np.asarray(scene.model.alive_mask(jnp.asarray(words)))
        del f["checkpoint/alive"]
        f["checkpoint/alive"] = mask
    resumed = pdjax.simulate(scene, out=out, resume=True, **kw)
    np.testing.assert_array_equal(resumed.series["crack_tip"], whole.series["crack_tip"])
    np.testing.assert_array_equal(resumed.snapshots["u"], whole.snapshots["u"])
    with h5py.File(out, "r") as f:
        assert f["checkpoint/alive"].dtype == np.uint32
