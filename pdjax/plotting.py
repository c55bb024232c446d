"""Figures of a run (PNG, matplotlib's Agg backend): crack tip history and softening zone."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_run(result, path) -> None:
    """Crack tip against time, and the softening zone at the last snapshot."""
    s, snaps, a = result.series, result.snapshots, result.attrs
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.1]})
    ax1.plot(np.asarray(s["t"]) * 1e6, np.asarray(s["crack_tip"]) * 1e3, "-o", ms=2)
    ax1.set_xlabel("t (us)")
    ax1.set_ylabel("crack tip x1 (mm)")
    ax1.set_title(f"eps = {a['horizon'] * 1e3:g} mm, m = {a['m']:g}, preset {a['preset']}")
    ax1.grid(alpha=0.3)
    if len(snaps.get("t", [])):
        x = result.positions
        soft = np.asarray(snaps["softening"][-1], bool)
        ax2.scatter(x[~soft, 0] * 1e3, x[~soft, 1] * 1e3, s=0.2, c="0.85", rasterized=True)
        ax2.scatter(x[soft, 0] * 1e3, x[soft, 1] * 1e3, s=1.5, c="tab:red", rasterized=True)
        ax2.set_xlim(0, a.get("width", 0.1) * 1e3)
        ax2.set_ylim(-15, 15)
        ax2.set_aspect("equal")
        ax2.set_title(f"softening zone at t = {snaps['t'][-1] * 1e6:.0f} us")
        ax2.set_xlabel("x1 (mm)")
        ax2.set_ylabel("x2 (mm)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_study(out_dir) -> list:
    return []
