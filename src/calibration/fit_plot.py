"""Draw fit.png from fit_curves.csv (written by `jamdem fit`): data as points, JC-p as
lines, one colour per vacuum, tension dashed. Usage: python3 fit_plot.py DIR
(jamdem pipes this script to python3 with DIR as its argument)."""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

d = sys.argv[1]
rows = list(csv.DictReader(open(os.path.join(d, "fit_curves.csv"))))
vacuums = sorted({float(r["vacuum_pa"]) for r in rows})
colour = {v: plt.cm.viridis(i / max(1, len(vacuums) - 1)) for i, v in enumerate(vacuums)}
curves = {}
for r in rows:
    curves.setdefault((r["curve"], r["kind"]), []).append(r)
fig, ax = plt.subplots(figsize=(7, 5))
labelled = set()
for (c, kind), rs in curves.items():
    v = float(rs[0]["vacuum_pa"])
    tension = rs[0]["branch"] == "tension"
    x = [100 * float(r["strain"]) for r in rs]
    y = [float(r["stress_pa"]) / 1e3 for r in rs]
    if kind == "data":
        ax.plot(x, y, "o" if not tension else "s", ms=3, mfc="none", color=colour[v])
    else:
        label = None
        key = (v, tension)
        if key not in labelled:
            labelled.add(key)
            label = f"{v / 1e3:g} kPa, {'tension' if tension else 'compression'}"
        ax.plot(x, y, "--" if tension else "-", color=colour[v], label=label)
ax.set_xlabel("strain magnitude [%]")
ax.set_ylabel("stress magnitude [kPa]")
ax.set_title("JC-p fit (lines) and data (points)")
ax.grid(alpha=0.3)
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(os.path.join(d, "fit.png"), dpi=120)
