"""Numbers for the paper's hypotheses, read from the results files of a horizon study.

Filled in by the study analysis; see ``summarize``.
"""

from __future__ import annotations


def summarize(files) -> dict:
    import pdjax
    out = {"runs": []}
    for path in files:
        r = pdjax.read_results(path)
        s = r.series
        out["runs"].append({"file": path, "horizon": r.attrs["horizon"],
                            "crack_tip_460us": float(s["crack_tip"][abs(s["t"] - 460e-6).argmin()]),
                            "crack_tip_520us": float(s["crack_tip"][abs(s["t"] - 520e-6).argmin()])})
    return out


def format_table(summary: dict) -> str:
    rows = ["| eps (mm) | tip at 460 us (mm) | tip at 520 us (mm) |", "|---|---|---|"]
    for r in summary["runs"]:
        rows.append(f"| {r['horizon'] * 1e3:g} | {r['crack_tip_460us'] * 1e3:.2f} | {r['crack_tip_520us'] * 1e3:.2f} |")
    return "\n".join(rows)
