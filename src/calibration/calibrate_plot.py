"""Draw calibrate.png from best_curves.csv and points.csv (written by `jamdem calibrate`):
left, the best point's DEM curves (solid) over JC-p (dotted), one colour per vacuum,
compression and tension; right, the compressive stress at 5 % against the vacuum for every
point and for JC-p. Usage: python3 calibrate_plot.py DIR (jamdem pipes this script to
python3 with DIR as its argument)."""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

d = sys.argv[1]
fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5))
path = os.path.join(d, "best_curves.csv")
if os.path.exists(path):
    rows = list(csv.DictReader(open(path)))
    vacuums = sorted({float(r["vacuum_pa"]) for r in rows})
    colour = {v: plt.cm.viridis(i / max(1, len(vacuums) - 1)) for i, v in enumerate(vacuums)}
    for v in vacuums:
        for branch, sign in (("compression", 1), ("tension", -1)):
            rs = [r for r in rows if float(r["vacuum_pa"]) == v and r["branch"] == branch]
            if not rs:
                continue
            x = [sign * 100 * float(r["strain"]) for r in rs]
            y = [sign * float(r["dem_stress_pa"]) / 1e3 for r in rs]
            lab = f"{v / 1e3:.0f} kPa" if branch == "compression" else None
            ax.plot(x, y, "-", color=colour[v], label=lab)
            m = [(xx, sign * float(r["jcp_stress_pa"]) / 1e3) for xx, r in zip(x, rs) if r["jcp_stress_pa"]]
            ax.plot([a for a, _ in m], [b for _, b in m], ":", color=colour[v], lw=2)
    ax.axhline(0, color="0.6", lw=0.5)
    ax.axvline(0, color="0.6", lw=0.5)
    ax.set_xlabel("axial strain [%] (compression positive)")
    ax.set_ylabel("engineering stress [kPa]")
    ax.set_title("best point: DEM (solid), JC-p (dotted)")
    ax.legend(fontsize=8)
pts = list(csv.DictReader(open(os.path.join(d, "points.csv"))))
p = [0.0, 100e3]
jcp_drawn = False
for r in pts:
    if not r["dem_intercept_5pct_pa"]:
        continue
    a, b = float(r["dem_intercept_5pct_pa"]), float(r["dem_slope_5pct"])
    bx.plot([q / 1e3 for q in p], [(a + b * q) / 1e3 for q in p], "-", alpha=0.7, label=r["id"])
    if not jcp_drawn:
        ja, jb = float(r["jcp_intercept_5pct_pa"]), float(r["jcp_slope_5pct"])
        bx.plot([0, 100], [ja / 1e3, (ja + jb * 100e3) / 1e3], "k:", lw=2, label="JC-p (Table 1)")
        jcp_drawn = True
bx.set_xlim(0, 100)
bx.set_ylim(bottom=0)
bx.set_xlabel("vacuum p [kPa]")
bx.set_ylabel("compressive stress at 5 % [kPa]")
bx.set_title("σ(5 %) = a + b·p through each point's vacuums, drawn to p = 0")
bx.legend(fontsize=7, ncol=2)
fig.tight_layout()
fig.savefig(os.path.join(d, "calibrate.png"), dpi=120)
