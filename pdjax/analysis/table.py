"""The study summary (``summary.summarize``) as Markdown tables: per horizon, per pair of
horizons, and the observed convergence rates.  A value taken at a time other than the one
asked for (by more than ``summary.TIME_TOLERANCE``) says when it was taken."""

from __future__ import annotations

from .metrics import INITIATION_ADVANCE
from .summary import TIME_TOLERANCE, TIMES, time_key


def _fmt(x, spec="{:.3g}", scale=1.0):
    return "-" if x is None else spec.format(x * scale)


def _at(value, t_used, t, spec="{:.3g}", scale=1.0):
    """A value, with the time it was taken at when that is not the time asked for."""
    s = _fmt(value, spec, scale)
    if value is not None and t_used is not None and abs(t_used - t) > TIME_TOLERANCE:
        s += f" (at {t_used * 1e6:.0f} us)"
    return s


def format_table(summary: dict) -> str:
    """The summary as Markdown tables: per horizon, per pair of horizons, and the rates."""
    times = summary.get("times", list(TIMES))
    keys = [time_key(t) for t in times]
    tl = [f"{t * 1e6:g}" for t in times]
    out = []
    runs = summary.get("runs", [])
    head = (["eps (mm)", "status (t_last, us)"] + [f"tip {x} us (mm)" for x in tl]
            + ["initiation 2h (us)", "tip at notch + eps (us)", "V_max (m/s) [t, us]", "c_R (m/s)", "V_max/c_R"])
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        st = r["status"] if r["complete"] else f"{str(r['status'])[:24]}"
        row = [f"{r['horizon'] * 1e3:g}", f"{st} ({_fmt(r['t_last'], '{:.0f}', 1e6)})"]
        row += [_at(r["at"][k]["tip"], r["at"][k]["t_used_tip"], t, "{:.2f}", 1e3) for k, t in zip(keys, times)]
        row += [_fmt(r["initiation_time"], "{:.0f}", 1e6), _fmt(r.get("initiation_time_eps"), "{:.0f}", 1e6),
                "-" if r["V_max"] is None else f"{r['V_max']:.0f} [{r['t_V_max'] * 1e6:.0f}]",
                f"{r['c_R']:.0f}", _fmt(r["V_max_over_c_R"], "{:.2f}")]
        out.append("| " + " | ".join(row) + " |")
    cols = (("thickness_over_eps", "SZ thickness/eps", "{:.2f}", 1.0),
            ("column_measure_over_eps", "SZ nodes per column x h/eps", "{:.2f}", 1.0),
            ("band_fraction", "SZ in abs(x2)<eps", "{:.3f}", 1.0),
            ("opening_fraction", "u2 away", "{:.3f}", 1.0),
            ("opening_mean", "opening on x2=0 (um)", "{:.3g}", 1e6),
            ("face_x2_over_eps", "crack face abs(x2)/eps", "{:.2f}", 1.0),
            ("face_opening_mean", "face opening (um)", "{:.3g}", 1e6))
    if runs:
        head = ["eps (mm)", "t (us)"] + [c[1] for c in cols]
        out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in runs:
            for k, t in zip(keys, times):
                a = r["at"][k]
                tu = f"{t * 1e6:g}"
                if a["t_used"] is not None and abs(a["t_used"] - t) > TIME_TOLERANCE:
                    tu += f" (used {a['t_used'] * 1e6:.0f})"
                row = [f"{r['horizon'] * 1e3:g}", tu] + [_fmt(a.get(c[0]), c[2], c[3]) for c in cols]
                out.append("| " + " | ".join(row) + " |")
    if summary.get("runs"):
        srcs = sorted({r["E_source"] for r in summary["runs"]})
        out.append("")
        out.append(f"c_R from E_eff ({', '.join(srcs)}); V from a {summary['runs'][0]['speed_window'] * 1e6:g} us "
                   f"least-squares window; initiation: tip at notch + {INITIATION_ADVANCE:g} h.")
    pairs = summary.get("pairs", [])
    if pairs:
        dist = {(p["eps_fine"], p["eps_coarse"]): p for p in summary["convergence"]["pairs"]}
        head = (["eps1 < eps2 (mm)"] + [f"SZ1 in SZ2 {x} us [outside notch2]" for x in tl]
                + ["tip2 ahead (saves)", "largest violation (mm)"]
                + [f"L2 rel. distance {x} us" for x in tl])
        out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for p in pairs:
            row = [f"{p['eps_fine'] * 1e3:g} < {p['eps_coarse'] * 1e3:g}"]
            for k, t in zip(keys, times):
                n = p["nesting"][k]
                tu = n["t_used_fine"] if n["t_used_fine"] is not None and abs(n["t_used_fine"] - t) > TIME_TOLERANCE \
                    else n["t_used_coarse"]
                row.append(_at(n["fraction"], tu, t, "{:.3f}") + f" [{_fmt(n.get('fraction_material'), '{:.3f}')}]")
            ta = p["tip_ahead"]
            row += ["-" if ta["fraction"] is None else f"{ta['fraction']:.3f} of {ta['n_saves']}",
                    _fmt(ta["largest_violation"], "{:.2f}", 1e3)]
            d = dist.get((p["eps_fine"], p["eps_coarse"]))
            for k, t in zip(keys, times):
                if d is None:
                    row.append("-")
                else:
                    e = d["distance"][k]
                    tu = e.get("t_used_fine") if e.get("t_used_fine") is not None and \
                        abs(e["t_used_fine"] - t) > TIME_TOLERANCE else e.get("t_used_coarse")
                    row.append(_at(e["relative"], tu, t, "{:.3g}"))
            out.append("| " + " | ".join(row) + " |")
    rates = summary.get("convergence", {}).get("rates", [])
    if rates:
        head = ["pairs (mm)"] + [f"observed rate {x} us" for x in tl]
        out += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rates:
            (f1, c1), (f2, c2) = r["pairs"]
            row = [f"({f1 * 1e3:g},{c1 * 1e3:g}) / ({f2 * 1e3:g},{c2 * 1e3:g})"]
            row += [_fmt(r[k], "{:.2f}") for k in keys]
            out.append("| " + " | ".join(row) + " |")
    for s in summary.get("skipped", []):
        out.append(f"\nskipped {s['file']}: {s['reason']}")
    return "\n".join(out)
