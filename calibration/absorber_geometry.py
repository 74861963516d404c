"""How the absorber's peak force moves when the core's diameter D or height H changes by
±20 % (issue 18; README, "The absorber"). Runs `jamdem run scenes/absorber.toml` once per
case and vacuum with the geometry keys overridden, skips cases whose folder already holds
a finished summary.json, and writes geometry.csv and geometry.md into the output folder.

    python3 calibration/absorber_geometry.py [--jamdem target/release/jamdem]
        [--out runs/absorber_geometry] [--threads 2] [--speed 0.45] [--vacuums 9e4,1e4]
        [--cases D-20,D+20,H-20,H+20,base] [--full] [--table-only]

What a case changes (the scene's D = 100 mm, H = 50 mm scaled by d and h):
- the grains' cylinder (radius, length), the mould (radius, length), the sleeve (radius
  R + 0.75 mm as in the scene, length), the top wall at z = H;
- the joint at the top plate's centre (z = H) and the head's centre of mass, which rides
  with it (0.0538 m above the joint).
Kept: the actuator 300 mm above the base (the paper's stand), so the arm is 300 mm − H;
the head's mass and inertia (at 450 mm/s its inertia takes about 1 % of the force; the
plate's own mass is 106 g of the head's 182 g); the grains, the sleeve's material and
node spacing, the stroke and the spring.

The default speed is 450 mm/s: a 50 mm/s run takes three times as long, and the force at
0.09 MPa differs between the two by about 1 % (README, "The absorber").
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import time
import tomllib

CASES = {"base": (1.0, 1.0), "D-20": (0.8, 1.0), "D+20": (1.2, 1.0),
         "H-20": (1.0, 0.8), "H+20": (1.0, 1.2)}


def base_geometry(scene):
    """The scene's core radius and height, the sleeve's gap outside the core and the head's
    centre of mass above the joint [m]: what a case scales or keeps."""
    with open(scene, "rb") as f:
        s = tomllib.load(f)
    core = s["particles"][0]
    sleeve = next(m for m in s["membranes"] if m["name"] == "sleeve")
    head = next(b for b in s["bodies"] if b["name"] == "head")
    pivot = next(j for j in s["joints"] if j["name"] == "pivot")
    r0, h0 = core["cylinder_radius"], core["length"]
    return r0, h0, sleeve["radius"] - r0, head["centre"][2] - pivot["anchor"][2]


def overrides(geo, d, h, speed, vacuum, short=True):
    r0, h0, sleeve_gap, head_above_joint = geo
    r, hc = r0 * d, h0 * h
    sets = {
        "particles.0.cylinder_radius": r,
        "particles.0.length": hc,
        "walls.top.point": [0.0, 0.0, hc],
        "walls.mould.radius": r,
        "walls.mould.length": hc,
        "membranes.sleeve.radius": r + sleeve_gap,
        "membranes.sleeve.length": hc,
        "joints.pivot.anchor": [0.0, 0.0, hc],
        "bodies.head.centre": [0.0, 0.0, hc + head_above_joint],
        "stages.vacuum.membranes.sleeve.pressure": vacuum,
        "stages.excite.bodies.ram.speed": speed,
    }
    if short:
        # The peak force and the energy come from the excitation alone: the release and
        # the return are cut to a millisecond each.
        sets.update({"stages.release.duration": 0.001, "stages.release.membranes.sleeve.ramp": 0.001,
                     "stages.return.duration": 0.001})
    out = []
    for k, v in sets.items():
        if isinstance(v, list):
            v = "[" + ",".join(f"{x:.6g}" for x in v) + "]"
        else:
            v = f"{v:.6g}"
        out += ["--set", f"{k}={v}"]
    return out


def finished(folder):
    s = os.path.join(folder, "summary.json")
    if not os.path.exists(s):
        return None
    summ = json.load(open(s))
    return summ if summ.get("experiment") else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jamdem", default="target/release/jamdem")
    ap.add_argument("--scene", default="scenes/absorber.toml",
                    help="the base device; its core, sleeve gap and head are read from it")
    ap.add_argument("--out", default="runs/absorber_geometry")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--speed", type=float, default=0.45)
    ap.add_argument("--vacuums", default="9e4,1e4")
    ap.add_argument("--cases", default="D-20,D+20,H-20,H+20,base")
    ap.add_argument("--full", action="store_true", help="keep the scene's release and return stages")
    ap.add_argument("--table-only", action="store_true", help="write the table from finished runs")
    a = ap.parse_args()
    geo = base_geometry(a.scene)
    vacuums = [float(v) for v in a.vacuums.split(",")]
    cases = a.cases.split(",")
    for c in cases:
        if c not in CASES:
            sys.exit(f"absorber_geometry: unknown case `{c}` (allowed: {', '.join(CASES)})")
    os.makedirs(a.out, exist_ok=True)
    if not a.table_only:
        for p in vacuums:
            for c in cases:
                folder = os.path.join(a.out, f"{c}_{p / 1000:g}kPa")
                if finished(folder):
                    print(f"{folder}: done, skipped", flush=True)
                    continue
                d, h = CASES[c]
                cmd = [a.jamdem, "run", a.scene, "--out", folder, "--threads", str(a.threads),
                       "-q"] + overrides(geo, d, h, a.speed, p, short=not a.full)
                print(" ".join(cmd), flush=True)
                os.makedirs(folder, exist_ok=True)
                t0 = time.time()
                with open(os.path.join(folder, "run.log"), "w") as log:
                    rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
                print(f"  {c} at {p / 1000:g} kPa: exit {rc} after {(time.time() - t0) / 60:.1f} min",
                      flush=True)
    table(a.out, cases, vacuums, a.speed, geo)


def outward_peak(folder):
    """The largest force on the way out (up to the largest displacement): absorber.json's
    `outward_peak_force_n`, or from absorber.csv for runs of a jamdem before it.
    `peak_force_n` takes the whole cycle, and at 450 mm/s the head can bounce back onto
    the ram after the turn: at 0.01 MPa with H + 20 % that spike (21.5 N at 9.1 mm on the
    way back) is above the loading curve's peak (15.9 N)."""
    meta = os.path.join(folder, "absorber.json")
    if os.path.exists(meta):
        with open(meta) as f:
            m = json.load(f)
        if "outward_peak_force_n" in m:
            return m["outward_peak_force_n"]
    with open(os.path.join(folder, "absorber.csv")) as f:
        rows = [r for r in csv.DictReader(f) if r["loading"] == "1"]
    d = [float(r["displacement_m"]) for r in rows]
    k = d.index(max(d))
    return max(float(r["force_n"]) for r in rows[: k + 1])


def table(out, cases, vacuums, speed, geo):
    r0, h0 = geo[0], geo[1]
    rows = {}
    for p in vacuums:
        for c in cases:
            folder = os.path.join(out, f"{c}_{p / 1000:g}kPa")
            s = finished(folder)
            if s:
                fig = dict(s["experiment"], outward_peak_n=outward_peak(folder))
                rows[(c, p)] = (fig, sum(st["wall_seconds"] for st in s["stages"]),
                                s["particles"])
    with open(os.path.join(out, "geometry.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", "diameter_m", "height_m", "vacuum_pa", "speed_m_s", "particles",
                    "outward_peak_n", "peak_force_n", "energy_to_max_displacement_j", "absorbed_energy_j",
                    "max_tilt_rad", "grains_outside_sleeve", "ledger_share", "wall_s"])
        for (c, p), (fig, wall, n) in rows.items():
            d, h = CASES[c]
            w.writerow([c, 2 * r0 * d, h0 * h, p, speed, n, fig["outward_peak_n"], fig["peak_force_n"],
                        fig["energy_to_max_displacement_j"], fig["absorbed_energy_j"],
                        fig.get("max_tilt_rad"), fig.get("grains_outside_sleeve"),
                        fig["ledger_over_loading"]["residual_share_of_actuator_work"], wall])
    lines = [f"Peak force of the absorber at {speed * 1000:g} mm/s against the core's size "
             f"(scenes/absorber.toml, D = 100 mm, H = 50 mm as the base): the largest force "
             f"on the way out (geometry.csv has the whole cycle's too).", "",
             "| case | D | H | particles | " + " | ".join(
                 f"peak at {p / 1000:g} kPa | / base" for p in vacuums) + " | "
             + (f"{vacuums[0] / 1000:g} / {vacuums[-1] / 1000:g} kPa |" if len(vacuums) > 1 else ""),
             "|---|---|---|---|" + "---|---|" * len(vacuums) + ("---|" if len(vacuums) > 1 else "")]
    for c in cases:
        d, h = CASES[c]
        cells = [c, f"{2000 * r0 * d:.0f} mm", f"{h0 * h * 1000:.0f} mm",
                 next((f"{rows[(c, p)][2]:,}" for p in vacuums if (c, p) in rows), "")]
        peaks = []
        for p in vacuums:
            if (c, p) in rows:
                f = rows[(c, p)][0]["outward_peak_n"]
                peaks.append(f)
                base = rows.get(("base", p))
                rel = f"{100 * (f / base[0]['outward_peak_n'] - 1):+.1f} %" if base and c != "base" else ""
                cells += [f"{f:.1f} N", rel]
            else:
                peaks.append(None)
                cells += ["pending", ""]
        if len(vacuums) > 1:
            cells.append(f"{peaks[0] / peaks[-1]:.2f}" if peaks[0] and peaks[-1] else "")
        lines.append("| " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    open(os.path.join(out, "geometry.md"), "w").write(text)
    print(text)


if __name__ == "__main__":
    main()
