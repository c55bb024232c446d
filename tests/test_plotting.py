"""The run's figure (``plot_run``): it draws what the run saved, at the time of the frame drawn."""

import matplotlib.figure
import numpy as np
import pytest

from pdjax.analysis.plotting import plot_run
from pdjax.cli import main
from pdjax.io.hdf5 import Result

N = 50


def result(fields=("u", "v", "damage", "softening", "failed"), snap_times=(0.0, 1e-6), run_times=(0.0, 1e-6)):
    """A run in memory on a 10 x 5 grid, without JAX: ``fields`` saved at ``snap_times``."""
    x = np.stack(np.meshgrid(np.linspace(0, 0.01, 10), np.linspace(-0.0025, 0.0025, 5), indexing="ij"), -1).reshape(-1, 2)
    rng = np.random.default_rng(0)
    shapes = {"u": (N, 2), "v": (N, 2), "damage": (N,), "softening": (N,), "failed": (N,)}
    snaps = {"t": np.asarray(snap_times)}
    for k in fields:
        v = rng.random((len(snap_times),) + shapes[k])
        snaps[k] = v > 0.5 if k in ("softening", "failed") else v
    t = np.asarray(run_times)
    series = {"t": t, "crack_length": np.zeros_like(t)}
    attrs = {"scene": "plate", "horizon": 2e-3, "m": 4, "preset": "calibrated"}
    return Result(attrs, x, np.full(N, 1e-6), series, snaps)


@pytest.fixture
def drawn(monkeypatch, tmp_path):
    """``drawn(result)``: the title of the field panel of the figure ``plot_run`` saves (and
    ``drawn.values``: the node values that panel shows)."""
    titles = []
    save = matplotlib.figure.Figure.savefig

    def record(fig, *args, **kwargs):
        titles.append(fig.axes[1].get_title())
        draw.values = np.asarray(fig.axes[1].collections[0].get_array()) if fig.axes[1].collections else None
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", record)

    def draw(res):
        path = tmp_path / f"run{len(titles)}.png"
        plot_run(res, path)
        assert path.stat().st_size > 0
        return titles[-1]
    return draw


def test_figure_draws_the_saved_field_when_damage_is_not_saved(drawn):
    """Only ``u`` saved: the figure draws ``|u|`` and says that no damage was saved (it raised
    ``KeyError: 'softening'``)."""
    title = drawn(result(fields=("u",)))
    assert title.startswith("|u| (m) at t = 1 us") and "no damage saved" in title and "fields: u" in title
    title = drawn(result(fields=("softening", "u")))
    assert title.startswith("softening at t = 1 us")
    title = drawn(result(fields=("damage", "u")))
    assert title == "damage at t = 1 us"


def test_figure_labels_the_time_of_the_frame_it_draws(drawn):
    """Snapshots every 2 us of a run to 43 us: the last snapshot (42 us) is drawn, labelled
    with its own time and the run's end; a frame at 2.5 us is labelled 2.5 us, not 2 us."""
    run = result(snap_times=np.arange(0, 43, 2) * 1e-6, run_times=np.arange(44) * 1e-6)
    title = drawn(run)
    assert title.startswith("damage at t = 42 us") and "the run ended at 43 us" in title
    np.testing.assert_array_equal(np.sort(drawn.values), np.sort(run.snapshots["damage"][-1]))
    title = drawn(result(snap_times=(0.0, 2.5e-6), run_times=(0.0, 2.5e-6)))
    assert title == "damage at t = 2.5 us"


@pytest.mark.long  # 10-50 s of compiles and runs on 2 cores: run by .ci/run (-m long), not by the default suite
def test_pdjax_run_with_only_u_saved_writes_its_figure(tmp_path, capsys):
    """End to end: ``pdjax run`` of a deck with ``fields = ["u"]`` finishes with its PNG."""
    from test_decks import SMALL

    deck = tmp_path / "small.toml"
    deck.write_text(SMALL)
    out = tmp_path / "small.h5"
    assert main(["run", str(deck), "--out", str(out), "--quiet", "--set", 'run.fields=["u"]']) == 0
    assert (tmp_path / "small.png").stat().st_size > 0
