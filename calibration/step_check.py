#!/usr/bin/env python3
"""Issue 17 §7: does a longer time step move the VPP loading curve?

Each RUN is a run folder of the full sample started from one prepared sample
(`jamdem run --start-from state_settle.bin --set time.safety=S`), so that runs of the same
branch and vacuum differ in their step alone. Runs are grouped by branch (the sign of the
loading strain) and vacuum; in each group the run with the shortest step is the reference.
Writes, into OUT:
  step.md    per run: the safety factor and step, the loading stage's steps, wall time and
             particle-steps/s, the largest inertial number, the stress at 2, 5 and 10 %
             (tension: 1, 2.5 and 5 %), and the largest and mean |σ − σ_ref| / σ_ref over
             the curve (compression 2–10 %, tension 1–5 %);
  step.csv   the curves on the common strain grids;
  step.png   the curves, and their difference to the reference.

    python3 calibration/step_check.py calibration/results/time_step runs/dt/*/
"""
import csv
import json
import os
import sys
import tomllib

import numpy as np

# The comparison's strain range per branch: below it the curve is the elastic start,
# a few kPa and noisy (the same 2 % as calibration/mass_scale_check.py for compression).
GRIDS = {"compression": np.linspace(0.02, 0.10, 81), "tension": np.linspace(0.01, 0.05, 81)}
MARKS = {"compression": (0.02, 0.05, 0.10), "tension": (0.01, 0.025, 0.05)}
# The curves carry slips (stress drops of 1–2 % over a few 0.1 % of strain) that a run
# places a little earlier or later from any small change: the smoothed curves (a running
# mean over 1 % of strain) show the drift under that.
WINDOW = 0.01


def smoothed(grid, e, s):
    """The curve's running mean over WINDOW of strain, at the grid's points."""
    fine = np.arange(0.0, e.max() + 1e-12, 1e-4)
    v = np.interp(fine, e, s)
    n = int(round(WINDOW / 1e-4)) + 1
    box = np.ones(n)
    mean = np.convolve(v, box, "same") / np.convolve(np.ones_like(v), box, "same")
    return np.interp(grid, fine, mean)


def safety(folder):
    """`time.safety` and the step of a run (its resolved scene and summary)."""
    with open(os.path.join(folder, "scene.resolved.toml"), "rb") as fh:
        scene = tomllib.load(fh)
    s = float(scene.get("time", {}).get("safety", 0.2))  # 0.2: the engine's default
    summary = json.load(open(os.path.join(folder, "summary.json")))
    return s, summary


def loading(folder):
    """(branch, vacuum, |strain|, |stress|, inertial number) of a run's loading rows."""
    meta = json.load(open(os.path.join(folder, "stress_strain.json")))
    stages = set(meta["loading_stages"])
    rows = [r for r in csv.DictReader(open(os.path.join(folder, "stress_strain.csv"))) if r["stage"] in stages]
    if not rows:
        sys.exit(f"{folder}: no loading rows in stress_strain.csv")
    col = lambda k: np.array([float(r[k]) for r in rows])
    e, s = col("strain_axial"), col("stress_eng_pa")
    # Only the loading leg: up to the largest strain magnitude.
    end = int(np.argmax(np.abs(e))) + 1
    branch = "compression" if e[end - 1] > 0 else "tension"
    # The energy ledger's balance at the end of the loading leg, against the platens' work,
    # and the packing the vacuum left (at the first loading row).
    ledger = float(rows[end - 1]["energy_residual_j"]) / float(rows[end - 1]["w_platen_j"])
    packing = float(rows[0]["packing_fraction"])
    extra = dict(ledger=ledger, packing=packing)
    return branch, float(rows[-1]["vacuum_pa"]), np.abs(e[:end]), np.abs(s[:end]), col("inertial_number")[:end], stages, extra


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out, folders = sys.argv[1], sys.argv[2:]
    runs = []
    for f in folders:
        branch, p, e, s, i, stages, extra = loading(f)
        sf, summary = safety(f)
        load = [st for st in summary["stages"] if st["name"] in stages]
        steps = sum(st["steps"] for st in load)
        wall = sum(st["wall_seconds"] for st in load)
        rate = sum(st["particle_steps_per_second"] * st["wall_seconds"] for st in load) / wall
        grid = GRIDS[branch]
        # A run's last row may fall a few steps short of the end (rows every N steps).
        if e.max() < grid[-1] - 5e-4:
            sys.exit(f"{f}: the curve ends at {e.max():.3%}, short of {grid[-1]:.0%}")
        runs.append(dict(folder=f, branch=branch, p=p, safety=sf, dt=summary["time_step"], steps=steps,
                         wall=wall, rate=rate, i_max=i[e >= grid[0]].max(), g=np.interp(grid, e, s), sm=smoothed(grid, e, s),
                         marks=[np.interp(m, e, s) for m in MARKS[branch]], **extra))
    groups = {}
    for r in runs:
        groups.setdefault((r["branch"], r["p"]), []).append(r)
    lines = [
        "# The time step of the VPP loading runs (issue 17 §7)",
        "",
        "Each group starts from one prepared sample (`--start-from`), so its runs differ in the "
        "step alone (vacuum, equilibrium and loading run at it). Difference: |σ − σ_ref| / σ_ref "
        "of the engineering stress against the group's shortest step, over 2–10 % strain "
        "(compression) or 1–5 % (tension), of the curves as run and of their running means over "
        f"{WINDOW:.0%} of strain (smoothed). I_max: the largest inertial number over that range. "
        "Packing: at the start of loading, after the vacuum. Ledger: the energy balance's residual "
        "at the end of the loading leg over the platens' work.",
        "",
        "| branch | vacuum [MPa] | safety | step [µs] | loading steps | loading wall [s] | particle-steps/s | I_max | packing | ledger | σ at 2 / 5 / 10 % (tension 1 / 2.5 / 5 %) [kPa] | max diff. | rms diff. | mean diff. | max diff., smoothed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key in sorted(groups):
        g = sorted(groups[key], key=lambda r: r["dt"])
        ref, ref_sm = g[0]["g"], g[0]["sm"]
        for r in g:
            rel = (r["g"] - ref) / ref
            r["rel"] = rel
            r["rel_sm"] = rel_sm = (r["sm"] - ref_sm) / ref_sm
            marks = " / ".join(f"{m / 1e3:.1f}" for m in r["marks"])
            lines.append(
                f"| {key[0]} | {key[1] / 1e6:.2f} | {r['safety']:g} | {r['dt'] * 1e6:.4f} | {r['steps']} | "
                f"{r['wall']:.0f} | {r['rate']:.3g} | {r['i_max']:.2e} | {r['packing']:.4f} | {r['ledger']:+.1e} | {marks} | "
                f"{np.abs(rel).max():.2%} | {np.sqrt(np.mean(rel**2)):.2%} | {rel.mean():+.2%} | "
                f"{np.abs(rel_sm).max():.2%} |"
            )
    os.makedirs(out, exist_ok=True)
    open(os.path.join(out, "step.md"), "w").write("\n".join(lines) + "\n")
    with open(os.path.join(out, "step.csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["branch", "vacuum_pa", "safety", "time_step_s", "strain", "stress_pa"])
        for r in runs:
            for e, s in zip(GRIDS[r["branch"]], r["g"]):
                w.writerow([r["branch"], f"{r['p']:g}", f"{r['safety']:g}", f"{r['dt']:.6e}", f"{e:.4f}", f"{s:.6e}"])
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no step.png (pip install matplotlib)")
        return
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    # One line style per step, the same in every group.
    kinds = ["-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1))]
    styles = {s: kinds[k % len(kinds)] for k, s in enumerate(sorted({r["safety"] for r in runs}))}
    for n, key in enumerate(sorted(groups)):
        c = colours[n % len(colours)]
        for r in sorted(groups[key], key=lambda r: r["dt"]):
            grid = GRIDS[key[0]] * 100
            style = styles[r["safety"]]
            label = f"{ {'compression': 'compr.'}.get(key[0], key[0])}, {key[1] / 1e6:.2f} MPa, safety {r['safety']:g}"
            ax.plot(grid, r["g"] / 1e3, style, color=c, label=label)
            if r["dt"] != min(x["dt"] for x in groups[key]):
                bx.plot(grid, r["rel"] * 100, style, color=c, lw=0.5, alpha=0.5)
                bx.plot(grid, r["rel_sm"] * 100, style, color=c, lw=2, label=label)
    bx.axhspan(-2, 2, color="0.9", zorder=0, label="±2 %")
    ax.set_xlabel("axial strain magnitude [%]")
    ax.set_ylabel("engineering stress magnitude [kPa]")
    ax.legend(fontsize=7)
    bx.set_xlabel("axial strain magnitude [%]")
    bx.set_ylabel("(σ − σ_ref) / σ_ref [%]")
    bx.set_title("thick: running mean over 1 % of strain; thin: as run", fontsize=9)
    bx.set_ylim(-3.5, 6.0)  # room for the legend above the curves
    bx.legend(fontsize=6, ncol=2, loc="upper center")
    fig.suptitle("VPP loading from one prepared sample at several time steps (reference: the shortest)")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "step.png"), dpi=120)


if __name__ == "__main__":
    main()
