"""Draw limit.png from limit.csv (written by `jamdem limit`): the three criteria of where
JC-p fails against the vacuum, one line per study, with their bounds. Usage: python3
limit_plot.py DIR (jamdem pipes this script to python3 with DIR as its argument)."""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

d = sys.argv[1]
rows = list(csv.DictReader(open(os.path.join(d, "limit.csv"))))
studies = sorted({r["study"] for r in rows})
fig, axes = plt.subplots(1, 3, figsize=(14, 4.5))
panels = (
    ("fit_error", "(a) JC-p fitted at the higher vacuums: max |eq. 4|", 100, "%"),
    ("seed_cv", "(b) seed scatter of the stress: max CV", 100, "%"),
    ("rve_d", "(c) sub-volume where the stress CV is 10 %", 1, "grain diameters"),
)
for ax, (key, title, scale, unit) in zip(axes, panels):
    if not any(r[key] for r in rows):
        ax.text(0.5, 0.5, "not measured", ha="center", transform=ax.transAxes)
        ax.set_title(title, fontsize=10)
        continue
    for s in studies:
        rs = [r for r in rows if r["study"] == s and r[key]]
        ax.plot([float(r["vacuum_pa"]) / 1e3 for r in rs], [scale * float(r[key]) for r in rs], "o-", label=s)
    if key == "rve_d":
        ax.axhline(float(rows[0]["rve_bound_d"]), color="k", ls=":", label="a quarter of the diameter")
        ax.axhline(1.0, color="0.5", ls="--", label="the paper's 3 mm elements")
    else:
        ax.axhline(10, color="k", ls=":", label="10 %")
    ax.set_xscale("log")
    ax.set_xlabel("vacuum p [kPa]")
    ax.set_ylabel(unit)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(os.path.join(d, "limit.png"), dpi=120)
