"""The table of calibration/README.md "Below 0.03 MPa" from a `jamdem limit` limit.csv of
low_vacuum.toml: one row per vacuum, gravity off / on side by side (Markdown on stdout).

    python3 calibration/limit_table.py runs/low_vacuum/limit/limit.csv
"""
import csv
import sys


def main(path):
    by = {}
    for r in csv.DictReader(open(path)):
        side = "on" if "-9.81" in r["study"] else "off"
        by.setdefault(float(r["vacuum_pa"]), {})[side] = r
    pct = lambda x: f"{100 * float(x):.1f}"
    sci = lambda x: f"{float(x):.1e}".replace("e-0", "e-")
    print("| vacuum | σ(5 %), g off | (a) fit error, g off / on | (b) seed CV, off / on "
          "| (c) 10 % size, off / on | coordination (off) | sliding (off) | inertial number "
          "| weight / p (on) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for v in sorted(by):
        if set(by[v]) != {"off", "on"}:
            sys.exit(f"{path}: vacuum {v} Pa lacks a gravity-off or gravity-on study")
        a, b = by[v]["off"], by[v]["on"]
        print(f"| {v / 1000:g} kPa | {float(a['stress_5pct_pa']) / 1000:.1f} kPa "
              f"| {pct(a['fit_error'])} / {pct(b['fit_error'])} % "
              f"| {pct(a['seed_cv'])} / {pct(b['seed_cv'])} % "
              f"| {float(a['rve_d']):.1f} / {float(b['rve_d']):.1f} d "
              f"| {float(a['coordination_no_rattlers']):.2f} | {float(a['sliding_fraction']):.2f} "
              f"| {sci(a['inertial_number'])} | {float(b['weight_pa']) / v:.3f} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
