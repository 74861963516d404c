"""Draw the cross-check figures that `jamdem crosscheck` describes in plots.json.

plots.json is a list of figures: {file, title, panels: [{xlabel, ylabel, series: [{label, x, y}]}]}.
Each figure becomes one PNG with its panels side by side. Run: python3 plot.py plots.json
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

STYLES = ["-", "--", "-.", ":"]


def main(path):
    figures = json.load(open(path))
    for fig in figures:
        panels = fig["panels"]
        # Panels of the same axes (one per peer) share a subplot.
        keys = []
        for p in panels:
            k = (p["xlabel"], p["ylabel"])
            if k not in keys:
                keys.append(k)
        f, axes = plt.subplots(1, len(keys), figsize=(5.5 * len(keys), 4.2), squeeze=False)
        for p in panels:
            ax = axes[0][keys.index((p["xlabel"], p["ylabel"]))]
            for i, s in enumerate(p["series"]):
                ax.plot(s["x"], s["y"], STYLES[i % len(STYLES)], label=s["label"], linewidth=1.4)
            ax.set_xlabel(p["xlabel"])
            ax.set_ylabel(p["ylabel"])
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        f.suptitle(fig["title"])
        f.tight_layout()
        f.savefig(fig["file"], dpi=110)
        plt.close(f)


if __name__ == "__main__":
    main(sys.argv[1])
