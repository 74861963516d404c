"""Stress-strain plot of one or more jamdem VPP runs (stress_strain.csv).

jamdem runs this itself at the end of a run with a sample (python3 - RUN_DIR, the script
on stdin) and writes RUN_DIR/stress_strain.png. By hand, several runs on one figure:

    python3 src/experiments/sample_plot.py runs/p10 runs/p50 runs/p90 --out vpp.png

Only rows of the loading stages are drawn (the loading and unloading of the test: the
stages with role "load", listed in stress_strain.json); the legend gives each run's vacuum.
Where a run folder holds jcp_table1.csv (jamdem run writes it for a VPP run: the JC-p
model of Table 1 at the run's vacuum and rate), that curve is drawn dotted in the run's
colour.
"""
import csv
import json
import os
import sys


def loading_stages(run):
    """The loading stages of a run, from stress_strain.json (None when it does not say)."""
    try:
        with open(os.path.join(run, "stress_strain.json")) as f:
            return set(json.load(f)["loading_stages"])
    except (OSError, KeyError, ValueError):
        return None


def read(run):
    stages = loading_stages(run)
    with open(os.path.join(run, "stress_strain.csv")) as f:
        if stages is None:
            # A run folder from before the list: loading stages were named load*.
            rows = [r for r in csv.DictReader(f) if r["stage"].startswith("load")]
        else:
            rows = [r for r in csv.DictReader(f) if r["stage"] in stages]
    return rows


def read_jcp(run):
    """The JC-p curve jamdem writes beside a VPP run (jcp_table1.csv), as percent and
    kPa; None when there is none."""
    try:
        with open(os.path.join(run, "jcp_table1.csv")) as f:
            rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    except OSError:
        return None
    return (
        [100 * float(r["strain_axial"]) for r in rows],
        [1e-3 * float(r["stress_eng_pa"]) for r in rows],
    )


def main(argv):
    out = None
    runs = []
    it = iter(argv)
    for a in it:
        if a == "--out":
            out = next(it)
        else:
            runs.append(a)
    if not runs:
        print(__doc__)
        return 2
    if out is None:
        out = os.path.join(runs[0], "stress_strain.png")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    drawn = 0
    colours = {}
    for run in runs:
        rows = read(run)
        if not rows:
            continue
        eps = [100 * float(r["strain_axial"]) for r in rows]
        sig = [1e-3 * float(r["stress_eng_pa"]) for r in rows]
        vol = [100 * float(r["strain_vol"]) for r in rows]
        p = float(rows[0]["vacuum_pa"])
        # One colour per vacuum level; a pulling run (strains below zero) dashed.
        pull = min(eps) < -abs(max(eps))
        label = f"{p / 1e6:.2f} MPa" if len(runs) > 1 else f"vacuum {p / 1e6:.3f} MPa"
        label += ", tension" if pull else ""
        colour = colours.setdefault(p, f"C{len(colours)}")
        style = "--" if pull else "-"
        ax1.plot(eps, sig, style, color=colour, label=label)
        model = read_jcp(run)
        if model:
            jlabel = f"JC-p (Table 1), {p / 1e6:.2f} MPa" + (", tension" if pull else "")
            ax1.plot(model[0], model[1], ":", color=colour, lw=1.5, label=jlabel)
        ax2.plot(eps, vol, style, color=colour, label=label)
        drawn += 1
    ax1.set_xlabel("axial strain [%] (compression +)")
    ax1.set_ylabel("engineering stress [kPa] (compression +)")
    ax1.axhline(0, color="0.7", lw=0.5)
    ax2.set_xlabel("axial strain [%] (compression +)")
    ax2.set_ylabel("volumetric strain [%] (compaction +)")
    ax2.axhline(0, color="0.7", lw=0.5)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        if drawn:
            ax.legend()
    title = os.path.basename(os.path.normpath(runs[0])) if len(runs) == 1 else "jamdem VPP"
    fig.suptitle(f"{title}: machine force / A0 and volume change while loading")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out} ({drawn} curve(s))")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
