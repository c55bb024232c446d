"""The study at its default settings, checked: time step, precision, kinetic relation, hypotheses.

    pdjax study horizons --out-dir runs/study                       # the default study
    python -m benchmarks.study_check --half runs/study_half          # after the dt/2 runs
    python -m benchmarks.study_check --remeasure --extra ""          # release rates measured again

(``--remeasure`` measures the release-rate series again in every file given, even where the
file holds them, and stores them over the old ones: for files measured before the
``energy_flux.box_mask`` fix, whose float32 boxes counted an edge column on one side;
``--out DIR`` writes the tables there instead).

(the dt/2 runs: ``run_study([eps], dt=resolve_time_step(scene, "auto", 10e-6) / 2)`` per
horizon; the m = 6 and 8 runs: ``pdjax study horizons --horizons 2.5e-3 --m 6``).

1. Time step: at each horizon the default (``dt = auto``) against half of it: the crack-tip
   history (largest difference over the saves, and relative to the growth ``l(t) - l0``)
   and ``u`` at 460 and 520 us (relative L2 difference over the nodes).
2. Precision: the default float32 tips at 460 and 520 us against the float64, dt = 0.05 us
   slit study (``benchmarks/results/study_slit/summary.json``).
3. The kinetic relation table (``energy_release.kinetic_relation``) for every run given,
   and its figure.
4. Hypotheses 1 to 3 from the bond strains (``strains.strain_conditions``) at 460, 520 us.

Writes ``benchmarks/results/study_auto/{summary.json, table.md, study_kinetic_relation.png}``.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

import benchmarks  # noqa: F401  (the benchmarks package turns x64 on)

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "results", "study_auto")


def compare_dt(path, half_path, times=(460e-6, 520e-6)) -> dict:
    import h5py

    from pdjax.analysis.runs import open_run

    a, b = open_run(path), open_run(half_path)
    n = min(len(a.series["t"]), len(b.series["t"]))
    ta, la, lb = a.series["t"][:n], a.series["crack_tip"][:n], b.series["crack_tip"][:n]
    growth = la - a.notch_length
    d = np.abs(la - lb)
    out = {"horizon": a.horizon, "dt": a.attrs["dt"], "dt_half": b.attrs["dt"],
           "tip_max_diff_mm": float(d.max() * 1e3),
           "tip_max_diff_over_growth": float(np.max(d[growth > 2 * a.h] / growth[growth > 2 * a.h]))
           if np.any(growth > 2 * a.h) else None,
           "tip_final_mm": [float(la[-1] * 1e3), float(lb[-1] * 1e3)], "t_final_us": float(ta[-1] * 1e6), "u": {}}
    for t in times:
        ka, kb = a.snapshot_index(t), b.snapshot_index(t)
        with h5py.File(a.path, "r") as fa, h5py.File(b.path, "r") as fb:
            ua, ub = fa["snapshots/u"][ka].astype(float), fb["snapshots/u"][kb].astype(float)
        out["u"][f"{t * 1e6:.0f}us"] = float(np.linalg.norm(ua - ub) / np.linalg.norm(ub))
        out[f"tip_{t * 1e6:.0f}us_mm"] = [float(a.tip_at(t)[0] * 1e3), float(b.tip_at(t)[0] * 1e3)]
    return out


def compare_precision(path, reference: dict) -> dict | None:
    from pdjax.analysis.runs import open_run

    run = open_run(path)
    ref = next((r for r in reference["runs"] if abs(r["horizon"] - run.horizon) < 1e-9), None)
    if ref is None:
        return None
    out = {"horizon": run.horizon}
    for key, row in ref["at"].items():
        t = row["t"]
        tip = run.tip_at(t)[0]
        out[key] = {"float32_auto_mm": tip * 1e3, "float64_dt0.05_mm": row["tip"] * 1e3,
                    "diff_over_growth": abs(tip - row["tip"]) / (row["tip"] - run.notch_length)}
    return out


def main(argv=None) -> int:
    from pdjax.analysis.energy_release import (add_release_rates, format_kinetic_table, kinetic_relation,
                                               release_rates, write_release_rates)
    from pdjax.analysis.summary import TIMES, json_safe
    from pdjax.analysis.plotting import plot_kinetic_relation, study_files
    from pdjax.analysis.strains import strain_conditions

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", default="runs/study", help="the default study's folder")
    p.add_argument("--half", default=None, help="folder of the dt/2 runs")
    p.add_argument("--extra", default="runs/study_m6,runs/study_m8,runs/study_paper",
                   help="more study folders for the kinetic relation table (comma-separated)")
    p.add_argument("--remeasure", action="store_true",
                   help="measure the release rates again in every file, replacing the stored series")
    p.add_argument("--out", default=OUT, help="folder of summary.json, table.md and the figure")
    args = p.parse_args(argv)
    out_dir = args.out
    os.makedirs(out_dir, exist_ok=True)
    files = study_files(args.study)
    extra = [f for d in args.extra.split(",") if d and os.path.isdir(d) for f in study_files(d)]
    summary = {"dt": [], "precision": [], "kinetic_relation": [], "strain_conditions": []}
    for f in files + extra:
        if args.remeasure:
            write_release_rates(f, release_rates(f))
        else:
            add_release_rates(f)
    if args.half:
        half = {os.path.basename(f): f for f in study_files(args.half)}
        for f in files:
            if os.path.basename(f) in half:
                summary["dt"].append(compare_dt(f, half[os.path.basename(f)]))
    with open(os.path.join(HERE, "results", "study_slit", "summary.json")) as fh:
        reference = json.load(fh)
    summary["precision"] = [r for r in (compare_precision(f, reference) for f in files) if r]
    rows = [kinetic_relation(f) for f in files + extra]
    summary["kinetic_relation"] = rows
    plot_kinetic_relation(rows, os.path.join(out_dir, "study_kinetic_relation.png"))
    for f in files + extra:
        for t in TIMES:
            c = strain_conditions(f, t)
            c["file"] = os.path.relpath(f)
            summary["strain_conditions"].append(c)
    summary = json_safe(summary)
    with open(os.path.join(out_dir, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=1)
    lines = ["## Time step: dt = auto against dt/2", "",
             "| eps (mm) | dt (us) | max tip difference (mm) | / growth | u 460 us | u 520 us |", "|---|---|---|---|---|---|"]
    for r in summary["dt"]:
        lines.append(f"| {r['horizon'] * 1e3:g} | {r['dt'] * 1e6:.4f} | {r['tip_max_diff_mm']:.3f} | "
                     f"{r['tip_max_diff_over_growth'] if r['tip_max_diff_over_growth'] is None else format(r['tip_max_diff_over_growth'], '.4f')} | "
                     f"{r['u']['460us']:.2e} | {r['u']['520us']:.2e} |")
    lines += ["", "## Precision: float32 at dt = auto against float64 at dt = 0.05 us", "",
              "| eps (mm) | tip 460 us f32 / f64 (mm) | / growth | tip 520 us f32 / f64 (mm) | / growth |", "|---|---|---|---|---|"]
    for r in summary["precision"]:
        a, b = r["460us"], r["520us"]
        lines.append(f"| {r['horizon'] * 1e3:g} | {a['float32_auto_mm']:.2f} / {a['float64_dt0.05_mm']:.2f} | "
                     f"{a['diff_over_growth']:.4f} | {b['float32_auto_mm']:.2f} / {b['float64_dt0.05_mm']:.2f} | {b['diff_over_growth']:.4f} |")
    lines += ["", "## Kinetic relation", "", format_kinetic_table(rows), "", "## Hypotheses from the bond strains", ""]
    keys = ("crossing_softened", "same_side_elastic", "crossing_softened_behind", "same_side_elastic_behind",
            "failed_in_sz", "mean_strain_min", "mean_strain_mean", "alpha_min", "alpha_mean", "away_fraction")
    lines += ["| file | t (us) | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 2)]
    for c in summary["strain_conditions"]:
        if c.get("t_used") is None:
            continue
        lines.append(f"| {c['file']} | {c['t_used'] * 1e6:.0f} | "
                     + " | ".join("-" if c[k] is None else f"{c[k]:.4g}" for k in keys) + " |")
    text = "\n".join(lines) + "\n"
    with open(os.path.join(out_dir, "table.md"), "w") as fh:
        fh.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
