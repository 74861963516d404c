#!/usr/bin/env python3
"""Issue 17 §7: does mass scaling move the VPP loading curve?

Reads the runs of calibration/mass_scale.toml (a sweep over time.mass_scale, seed and
vacuum) and writes, into OUT:
  mass_scale.md   per (vacuum, seed): the largest |σ_f − σ_1| / σ_1 over the loading
                  curve (strain 2–10 %), the largest inertial number of each run, and,
                  for scale, the same difference between the two seeds at f = 1;
  mass_scale.csv  the curves on a common strain grid;
  mass_scale.png  the curves (f = 1 solid, f > 1 dashed) and their relative difference.

    python3 calibration/mass_scale_check.py runs/mass_scale calibration/results/mass_scale
"""
import csv
import json
import os
import sys

import numpy as np

GRID = np.linspace(0.02, 0.10, 81)  # strain grid of the comparison: 2–10 %
FROM = 0.02  # below 2 % the curve is still the elastic start, a few kPa, noisy


def loading(folder):
    """(strain, stress, inertial number) of a run's loading rows."""
    # The loading stages are the ones stress_strain.json names (a stage's role).
    meta = json.load(open(os.path.join(folder, "stress_strain.json")))
    loading_stages = set(meta["loading_stages"])
    rows = list(csv.DictReader(open(os.path.join(folder, "stress_strain.csv"))))
    rows = [r for r in rows if r["stage"] in loading_stages]
    if not rows:
        sys.exit(f"{folder}: no loading rows in stress_strain.csv")
    col = lambda k: np.array([float(r[k]) for r in rows])
    return col("strain_axial"), col("stress_eng_pa"), col("inertial_number")


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    root, out = sys.argv[1], sys.argv[2]
    index = list(csv.DictReader(open(os.path.join(root, "index.csv"))))
    bad = [r["id"] for r in index if r["status"] != "done"]
    if bad:
        sys.exit(f"{root}/index.csv: runs not done: {bad}")
    runs = {}
    for r in index:
        key = (float(r["mass_scale"]), int(r["seed"]), float(r["vacuum"]))
        e, s, i = loading(os.path.join(root, r["folder"]))
        runs[key] = (np.interp(GRID, e, s), e, s, i, float(r["wall_s"]))
    scales = sorted({k[0] for k in runs})
    seeds = sorted({k[1] for k in runs})
    vacs = sorted({k[2] for k in runs})
    os.makedirs(out, exist_ok=True)
    lines = [
        "# Mass scaling of the VPP loading runs (issue 17 §7)",
        "",
        f"Runs: `{root}` (calibration/mass_scale.toml). Difference = max over strain "
        f"{FROM:.0%}–10 % of |σ_f − σ_1| / σ_1 (engineering stress, same seed, same "
        "vacuum); 'seed-to-seed' is the same measure between the two seeds at f = 1. "
        "I_max is the largest inertial number over the loading stage "
        "(`inertial_number`, with the scaled density).",
        "",
        "| vacuum [MPa] | seed | f | I_max | max rel. difference to f = 1 | mean rel. difference | wall [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    rows = []
    for p in vacs:
        for sd in seeds:
            base = runs[(1.0, sd, p)][0]
            for f in scales:
                g, e, s, i, w = runs[(f, sd, p)]
                rel = (g - base) / base
                load = e >= FROM
                lines.append(
                    f"| {p / 1e6:.2f} | {sd} | {f:g} | {i[load].max():.2e} | "
                    f"{np.abs(rel).max():.2%} | {rel.mean():+.2%} | {w:.0f} |"
                )
                rows.append((p, sd, f, g))
        if len(seeds) >= 2:
            a, b = runs[(1.0, seeds[0], p)][0], runs[(1.0, seeds[1], p)][0]
            rel = (b - a) / a
            lines.append(
                f"| {p / 1e6:.2f} | {seeds[0]} vs {seeds[1]} | 1 (seed-to-seed) | | "
                f"{np.abs(rel).max():.2%} | {rel.mean():+.2%} | |"
            )
    # The seed mean at each f against the seed mean at f = 1.
    lines += ["", "Seed means: max over strain of |mean_f − mean_1| / mean_1", ""]
    lines += ["| vacuum [MPa] | f | max rel. difference of the seed means |", "|---|---|---|"]
    for p in vacs:
        m1 = np.mean([runs[(1.0, sd, p)][0] for sd in seeds], axis=0)
        for f in scales[1:]:
            mf = np.mean([runs[(f, sd, p)][0] for sd in seeds], axis=0)
            lines.append(f"| {p / 1e6:.2f} | {f:g} | {np.abs((mf - m1) / m1).max():.2%} |")
    open(os.path.join(out, "mass_scale.md"), "w").write("\n".join(lines) + "\n")
    with open(os.path.join(out, "mass_scale.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["strain"] + [f"stress_pa_p{p:g}_seed{sd}_f{f:g}" for p, sd, f, _ in rows])
        for k, e in enumerate(GRID):
            w.writerow([f"{e:.4f}"] + [f"{g[k]:.6e}" for *_, g in rows])
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no mass_scale.png (pip install matplotlib)")
        return
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, (p, sd) in enumerate([(p, sd) for p in vacs for sd in seeds]):
        c = colours[n % len(colours)]
        base = runs[(1.0, sd, p)][0]
        for f in scales:
            g = runs[(f, sd, p)][0]
            style = "-" if f == 1.0 else "--"
            ax.plot(GRID * 100, g / 1e3, style, color=c, label=f"{p / 1e6:.2f} MPa, seed {sd}, f = {f:g}")
            if f != 1.0:
                bx.plot(GRID * 100, (g - base) / base * 100, style, color=c, label=f"{p / 1e6:.2f} MPa, seed {sd}, f = {f:g}")
    bx.axhspan(-2, 2, color="0.9", zorder=0, label="±2 %")
    ax.set_xlabel("axial strain [%]")
    ax.set_ylabel("engineering stress [kPa]")
    ax.legend(fontsize=7)
    bx.set_xlabel("axial strain [%]")
    bx.set_ylabel("(σ_f − σ_1) / σ_1 [%]")
    bx.legend(fontsize=7)
    fig.suptitle("VPP compression with mass scaling f (solid: real inertia)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "mass_scale.png"), dpi=120)


if __name__ == "__main__":
    main()
