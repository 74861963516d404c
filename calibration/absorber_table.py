"""The absorber's measured table against the paper (README, "The absorber") from a finished
or partial `jamdem sweep scenes/absorber_sweep.toml` folder: one row per run, then the
ratios issue 18 asks for (Markdown on stdout; absorber_sweep.csv beside index.csv).

    python3 calibration/absorber_table.py runs/absorber_sweep

The paper (§3, Fig. 9-11) gives, at 50 mm/s, a peak force of 120 N at 0.01 MPa and 500 N
at 0.09 MPa, an absorbed energy (eq. 1, Fig. 11) of 1.25 J and 3 J, and a change of about
5 % from 50 to 450 mm/s at 0.09 MPa. Its Table 1 (JC-p) gives the compressive stress at
1-4 % strain; its ratio between 0.09 and 0.01 MPa is printed beside the device's for
comparison. Runs that have not finished are listed as pending.
"""
import csv
import json
import os
import sys
import tomllib

PAPER = {"peak_ratio": 500.0 / 120.0, "energy_ratio": 3.0 / 1.25, "rate_change": 0.05}

# Table 1's compression branch, from the file jamdem ships (MPa, eq. 3 at the reference rate).
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "table1.toml"), "rb") as _f:
    COMP = tomllib.load(_f)["compression"]


def jcp(p, e, c=COMP):
    return c["alpha"] + c["beta"] * p + (c["psi"] + c["gamma"] * p) * e ** (c["upsilon"] - c["chi"] * p)


def peak(fig):
    """The loading curve's peak: the largest force on the way out. Runs of a jamdem before
    `outward_peak_force_n` give only the whole cycle's, which a strike of the head on the
    ram after the turn can exceed."""
    return fig.get("outward_peak_force_n", fig["peak_force_n"])


def main(root):
    index = os.path.join(root, "index.csv")
    rows = []
    for r in csv.DictReader(open(index)):
        fig = None
        summ = os.path.join(root, r["folder"], "summary.json")
        if r["status"] == "done" and os.path.exists(summ):
            s = json.load(open(summ))
            fig = s.get("experiment")
            if fig is None:
                # Runs of a jamdem before summary.json carried the figures.
                fig = json.load(open(os.path.join(root, r["folder"], "absorber.json")))
            wall = sum(st["wall_seconds"] for st in s["stages"])
        rows.append((float(r["speed"]), float(r["vacuum"]), fig, r, wall if fig else None))
    out = os.path.join(root, "absorber_sweep.csv")
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["speed_m_s", "vacuum_pa", "outward_peak_force_n", "peak_force_n", "energy_to_max_displacement_j",
                    "absorbed_energy_j", "max_displacement_m", "return_share",
                    "grains_outside_sleeve", "wall_s"])
        for v, p, fig, _, wall in rows:
            if fig:
                w.writerow([v, p, peak(fig), fig["peak_force_n"], fig["energy_to_max_displacement_j"],
                            fig["absorbed_energy_j"], fig["max_displacement_m"],
                            fig.get("return_share"), fig.get("grains_outside_sleeve"), wall])
    print("| speed | vacuum | peak force (way out) | work to the turn (eq. 1) | absorbed over the cycle "
          "| largest displacement | end tilt / largest | grains out | wall time |")
    print("|---|---|---|---|---|---|---|---|---|")
    for v, p, fig, r, wall in sorted(rows, key=lambda x: (x[0], x[1])):
        if not fig:
            print(f"| {v * 1000:g} mm/s | {p / 1000:g} kPa | {r['status']} | | | | | | |")
            continue
        share = fig.get("return_share")
        print(f"| {v * 1000:g} mm/s | {p / 1000:g} kPa | {peak(fig):.1f} N "
              f"| {fig['energy_to_max_displacement_j']:.3f} J | {fig['absorbed_energy_j']:.3f} J "
              f"| {fig['max_displacement_m'] * 1000:.2f} mm "
              f"| {'' if share is None else f'{100 * share:.1f} %'} "
              f"| {fig.get('grains_outside_sleeve', '')} | {wall / 60:.1f} min |")
    done = {(v, p): fig for v, p, fig, _, _ in rows if fig}
    print()
    lo, hi = done.get((0.05, 1e4)), done.get((0.05, 9e4))
    if lo and hi:
        pr = peak(hi) / peak(lo)
        er = hi["energy_to_max_displacement_j"] / lo["energy_to_max_displacement_j"]
        print(f"- peak force 0.09 / 0.01 MPa at 50 mm/s: {pr:.2f} (paper {PAPER['peak_ratio']:.2f}: "
              f"{100 * (pr / PAPER['peak_ratio'] - 1):+.0f} %)")
        print(f"- energy to the turn 0.09 / 0.01 MPa at 50 mm/s: {er:.2f} (paper "
              f"{PAPER['energy_ratio']:.2f}: {100 * (er / PAPER['energy_ratio'] - 1):+.0f} %)")
        ratios = ", ".join(f"{jcp(0.09, e) / jcp(0.01, e):.2f} at {100 * e:g} %" for e in (0.01, 0.02, 0.04))
        print(f"- Table 1 (JC-p, compression) 0.09 / 0.01 MPa: {ratios}")
        print(f"- absolute at 50 mm/s: {peak(lo):.1f} N and {peak(hi):.1f} N "
              f"(paper 120 and 500 N); {lo['energy_to_max_displacement_j']:.3f} J and "
              f"{hi['energy_to_max_displacement_j']:.3f} J (paper 1.25 and 3 J)")
    slow, fast = done.get((0.05, 9e4)), done.get((0.45, 9e4))
    if slow and fast:
        ch = peak(fast) / peak(slow) - 1
        print(f"- peak force at 0.09 MPa, 450 against 50 mm/s: {100 * ch:+.1f} % "
              f"(paper about +{100 * PAPER['rate_change']:.0f} %)")
    print(f"\n({len(done)} of {len(rows)} runs done; {out})")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
