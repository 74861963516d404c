"""Force and energy against displacement of one or more jamdem absorber runs
(absorber.csv), as the paper's Fig. 9 and 11.

jamdem runs this itself at the end of an absorber run (python3 - RUN_DIR, the script on
stdin) and writes RUN_DIR/absorber.png. By hand, several runs on one figure (several
vacuums or speeds):

    python3 src/experiments/absorber_plot.py runs/a10 runs/a50 runs/a90 --out absorber.png

Only the rows of the loading stages are drawn (absorber.csv's `loading` column); the
legend gives each run's vacuum (and its folder's name where two runs share a vacuum), and
its peak force and absorbed energy from absorber.json when the run has finished.
"""
import csv
import json
import os
import sys


def read(run):
    with open(os.path.join(run, "absorber.csv")) as f:
        return [r for r in csv.DictReader(f) if r["loading"] == "1"]


def results(run):
    try:
        with open(os.path.join(run, "absorber.json")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def main(argv):
    out = None
    runs = []
    it = iter(argv)
    for a in it:
        if a in ("-h", "--help"):
            print(__doc__)
            return 0
        if a == "--out":
            out = next(it, None)
            if out is None:
                print("absorber_plot: --out needs a file name", file=sys.stderr)
                return 2
        else:
            runs.append(a)
    if not runs:
        print(__doc__)
        return 2
    missing = [r for r in runs if not os.path.exists(os.path.join(r, "absorber.csv"))]
    if missing:
        print(f"absorber_plot: no absorber.csv in {', '.join(missing)}", file=sys.stderr)
        return 2
    if out is None:
        out = os.path.join(runs[0], "absorber.png")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    drawn = 0
    table = [(run, read(run)) for run in runs]
    vacuums = [rows[0]["vacuum_pa"] for _, rows in table if rows]
    # Runs at the same vacuum (speeds, geometries) are told apart by their folder's name.
    named = len(set(vacuums)) < len(vacuums)
    for k, (run, rows) in enumerate(table):
        if not rows:
            continue
        d = [1e3 * float(r["displacement_m"]) for r in rows]
        f = [float(r["force_n"]) for r in rows]
        e = [float(r["energy_j"]) for r in rows]
        p = float(rows[0]["vacuum_pa"])
        label = f"{p / 1e6:.3f} MPa"
        if named:
            label = f"{os.path.basename(os.path.normpath(run))}, {label}"
        res = results(run)
        if res:
            peak = res.get("outward_peak_force_n", res["peak_force_n"])
            label += f": peak {peak:.3g} N, E {res['absorbed_energy_j']:.3g} J"
        colour = f"C{k}"
        ax1.plot(d, f, "-", color=colour, label=label)
        ax2.plot(d, e, "-", color=colour, label=label)
        drawn += 1
    ax1.set_xlabel("displacement of the loading element [mm]")
    ax1.set_ylabel("force on the device [N]")
    ax2.set_xlabel("displacement of the loading element [mm]")
    ax2.set_ylabel("absorbed energy ∫ P dδ [J]")
    for ax in (ax1, ax2):
        ax.axhline(0, color="0.7", lw=0.5)
        ax.grid(alpha=0.3)
        if drawn:
            ax.legend(fontsize=8)
    title = os.path.basename(os.path.normpath(runs[0])) if len(runs) == 1 else "jamdem absorber"
    fig.suptitle(f"{title}: the actuator's force and the absorbed energy")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out} ({drawn} curve(s))")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
