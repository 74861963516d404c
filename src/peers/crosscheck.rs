//! `jamdem crosscheck`: run a scene in jamdem and in LIGGGHTS and/or YADE, each pair with
//! the same formulation ([`Peer::matched`]), compare what the scene's `[crosscheck]`
//! table declares, and write `report.md` with the numbers side by side and PNG plots.
//!
//! Both codes write the same files: `probes.csv` (the probes each comparison needs, with
//! jamdem's column names) and `final.csv` (the last state). Every number in the report is
//! computed from those files by the same functions here, for jamdem and for the peer, so
//! a difference comes from the simulations and not from the post-processing.

use crate::engine::simulation::Simulation;
use crate::output::table::Table;
use crate::peers::{self, Peer};
use crate::run::{run, RunConfig};
use crate::scene::{CompareSpec, Scene};
use crate::Vec3;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The plotting script (matplotlib), written next to the report and run with `python3`.
const PLOT_PY: &str = include_str!("crosscheck_plot.py");

/// Outcome of a cross-check.
pub struct CrossReport {
    /// `report.md`.
    pub report: PathBuf,
    /// The comparison table as plain text (for the terminal).
    pub summary: String,
    /// Every tolerance holds.
    pub passed: bool,
}

/// Contact time, maximum overlap, maximum force and restitution of one impact.
#[derive(Clone, Copy, Debug, Default)]
pub struct ImpactMetrics {
    /// Contact duration \[s\] (overlap crossings interpolated linearly).
    pub contact_time: f64,
    /// Largest overlap \[m\].
    pub max_overlap: f64,
    /// Largest normal contact force \[N\].
    pub max_force: f64,
    /// Rebound restitution: minus the normal relative velocity after over before [-].
    pub restitution: f64,
}

/// Impact metrics from samples of time, overlap, force and normal relative velocity.
pub fn impact_metrics(t: &[f64], overlap: &[f64], force: &[f64], vn: &[f64]) -> ImpactMetrics {
    let n = t.len();
    let mut m = ImpactMetrics::default();
    let first = (0..n).find(|&k| overlap[k] > 0.0);
    let last = (0..n).rev().find(|&k| overlap[k] > 0.0);
    if let (Some(a), Some(b)) = (first, last) {
        let cross = |k0: usize, k1: usize| {
            let (o0, o1) = (overlap[k0], overlap[k1]);
            t[k0] + (t[k1] - t[k0]) * (0.0 - o0) / (o1 - o0)
        };
        let t0 = if a > 0 { cross(a - 1, a) } else { t[a] };
        let t1 = if b + 1 < n { cross(b, b + 1) } else { t[b] };
        m.contact_time = t1 - t0;
    }
    m.max_overlap = overlap.iter().cloned().fold(0.0, f64::max);
    m.max_force = force.iter().cloned().fold(0.0, f64::max);
    if n > 1 && vn[0] != 0.0 {
        m.restitution = -vn[n - 1] / vn[0];
    }
    m
}

/// Packing fraction of the spheres whose centres lie in `[lo, hi]`, and the mean number
/// of sphere–sphere contacts per sphere, from a `final.csv` table.
pub fn bed_metrics(t: &Table, lo: Vec3, hi: Vec3) -> Result<(f64, f64), String> {
    let (x, y, z, r) = (t.col("x")?, t.col("y")?, t.col("z")?, t.col("radius")?);
    let pos: Vec<Vec3> = (0..x.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect();
    let mut solid = 0.0;
    for (p, &ri) in pos.iter().zip(&r) {
        if (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]) {
            solid += 4.0 / 3.0 * std::f64::consts::PI * ri.powi(3);
        }
    }
    let vol: f64 = (0..3).map(|k| hi[k] - lo[k]).product();
    let (start, partner) = crate::engine::neighbor::pairs_cells(&pos, &r, 0.0);
    let mut contacts = 0usize;
    for i in 0..pos.len() {
        for &j in &partner[start[i] as usize..start[i + 1] as usize] {
            let j = j as usize;
            if (pos[i] - pos[j]).norm() < r[i] + r[j] {
                contacts += 1;
            }
        }
    }
    let z_mean = if pos.is_empty() {
        0.0
    } else {
        2.0 * contacts as f64 / pos.len() as f64
    };
    Ok((solid / vol, z_mean))
}

/// One compared quantity.
struct Row {
    compare: String,
    quantity: String,
    jamdem: f64,
    peer: f64,
    /// The error measure that is held against the tolerance.
    error: f64,
    /// How `error` is measured.
    measure: &'static str,
    tolerance: f64,
}

impl Row {
    fn passed(&self) -> bool {
        self.error.is_finite() && self.error <= self.tolerance
    }
}

/// One curve in a plot.
#[derive(serde::Serialize)]
struct Series {
    label: String,
    x: Vec<f64>,
    y: Vec<f64>,
}

#[derive(serde::Serialize)]
struct Panel {
    xlabel: String,
    ylabel: String,
    series: Vec<Series>,
}

#[derive(serde::Serialize)]
struct Figure {
    file: String,
    title: String,
    panels: Vec<Panel>,
}

/// What one code produced for one peer's formulation.
struct Outputs {
    probes: Table,
    finals: Table,
}

/// The probes every comparison needs.
fn needed_probes(spec: &[CompareSpec]) -> Vec<String> {
    let mut p: Vec<String> = Vec::new();
    let mut add = |s: String| {
        if !p.contains(&s) {
            p.push(s);
        }
    };
    for c in spec {
        match c {
            CompareSpec::Impact { a, b, .. } => {
                for q in ["x", "y", "z", "vx", "vy", "vz", "fx", "fy", "fz"] {
                    add(format!("{a}.{q}"));
                }
                if let Some(b) = b {
                    for q in ["x", "y", "z", "vx", "vy", "vz"] {
                        add(format!("{b}.{q}"));
                    }
                }
            }
            CompareSpec::Rebound { a, .. } => {
                // All six: the error of each listed component is relative to |v| or |ω|.
                for q in ["vx", "vy", "vz", "wx", "wy", "wz"] {
                    add(format!("{a}.{q}"));
                }
            }
            CompareSpec::Curve { x, y, .. } => {
                add(x.clone());
                add(y.clone());
            }
            CompareSpec::Bed { .. } => {}
        }
    }
    p
}

fn vec3(t: &Table, prefix: &str) -> Result<Vec<Vec3>, String> {
    let (x, y, z) = (
        t.col(&format!("{prefix}x"))?,
        t.col(&format!("{prefix}y"))?,
        t.col(&format!("{prefix}z"))?,
    );
    Ok((0..x.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect())
}

/// Time, overlap, force and normal relative velocity of an impact from a probes table.
type ImpactSeries = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

fn impact_series(
    t: &Table,
    sim: &Simulation,
    a: usize,
    b: Option<usize>,
    wall: Option<usize>,
) -> Result<ImpactSeries, String> {
    let time = t.col("time_s")?;
    let slot = sim.particles.index_of_ids();
    let ra = sim.particles.radius[slot[a]];
    let xa = vec3(t, &format!("p{a}_"))?;
    let va = vec3(t, &format!("p{a}_v"))?;
    let fa = vec3(t, &format!("p{a}_f"))?;
    // Normal contact force on `a`, positive when repulsive (negative in the tensile tail).
    let mut force = Vec::with_capacity(time.len());
    let (overlap, vn): (Vec<f64>, Vec<f64>) = match (b, wall) {
        (Some(b), _) => {
            let rb = sim.particles.radius[slot[b]];
            let xb = vec3(t, &format!("p{b}_"))?;
            let vb = vec3(t, &format!("p{b}_v"))?;
            // The line of centres at the start fixes the normal of the restitution.
            let n0 = (xa[0] - xb[0]).normalize();
            (0..time.len())
                .map(|k| {
                    force.push(fa[k].dot(&(xa[k] - xb[k]).normalize()));
                    (ra + rb - (xa[k] - xb[k]).norm(), (va[k] - vb[k]).dot(&n0))
                })
                .unzip()
        }
        (None, Some(w)) => {
            let wall = &sim.walls[w];
            let n0 = wall
                .touch(&xa[0])
                .ok_or("the particle is beyond the wall's extent")?
                .n;
            (0..time.len())
                .map(|k| {
                    let tc = wall.touch(&xa[k]);
                    let n = tc.as_ref().map_or(n0, |tc| tc.n);
                    force.push(fa[k].dot(&n));
                    (ra - tc.map_or(f64::INFINITY, |tc| tc.dist), va[k].dot(&n0))
                })
                .unzip()
        }
        _ => return Err("an impact needs `b` or `wall`".into()),
    };
    Ok((time, overlap, force, vn))
}

fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        if a == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        (a - b).abs() / b.abs()
    }
}

/// Interpolate `y(x)` (sorted by `x`) at `x0`; `None` outside the range.
fn interp(x: &[f64], y: &[f64], x0: f64) -> Option<f64> {
    if x.is_empty() || x0 < x[0] || x0 > x[x.len() - 1] {
        return None;
    }
    let k = x.partition_point(|&v| v < x0);
    if k == 0 {
        return Some(y[0]);
    }
    let (x1, x2, y1, y2) = (x[k - 1], x[k], y[k - 1], y[k]);
    Some(if x2 == x1 {
        y2
    } else {
        y1 + (y2 - y1) * (x0 - x1) / (x2 - x1)
    })
}

/// Rows of a probes table whose stage starts with `prefix`, as a sorted `(x, y)` curve.
fn curve(t: &Table, x: &str, y: &str, prefix: &str) -> Result<(Vec<f64>, Vec<f64>), String> {
    let (xs, ys, st) = (
        t.col(&crate::output::probes::column(x))?,
        t.col(&crate::output::probes::column(y))?,
        t.text("stage")?,
    );
    let mut pts: Vec<(f64, f64)> = (0..xs.len())
        .filter(|&k| st[k].starts_with(prefix))
        .map(|k| (xs[k], ys[k]))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(pts.into_iter().unzip())
}

fn peer_version(peer: Peer) -> String {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Version}", peer.name()])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown (not a Debian package?)".into())
}

/// Run the cross-check of `path` against `peers`.
pub fn crosscheck(
    path: &Path,
    overrides: &[String],
    peers: &[Peer],
    out: Option<PathBuf>,
    threads: Option<usize>,
) -> Result<CrossReport, String> {
    let base = Scene::load(path, overrides).map_err(|e| e.to_string())?;
    let Some(spec) = base.file.crosscheck.clone() else {
        return Err(format!(
            "{}: no [crosscheck] table; add one with [[crosscheck.compare]] entries (README, \"Cross-checking\")",
            path.display()
        ));
    };
    for p in peers {
        if !spec.peers.iter().any(|s| s == p.name()) {
            return Err(format!(
                "{}: crosscheck.peers = {:?} does not include {}",
                path.display(),
                spec.peers,
                p.name()
            ));
        }
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("runs/crosscheck").join(base.name()));
    fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let probes = needed_probes(&spec.compare);
    let mut extra: Vec<String> = overrides.to_vec();
    if !probes.is_empty() {
        let list: Vec<String> = probes.iter().map(|p| format!("\"{p}\"")).collect();
        extra.push(format!("output.probes=[{}]", list.join(",")));
    }

    let mut rows: Vec<Row> = Vec::new();
    let mut figures: Vec<Figure> = Vec::new();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Cross-check: {}\n\nScene `{}`, jamdem {}, written by `jamdem crosscheck`.\n",
        base.name(),
        path.display(),
        env!("CARGO_PKG_VERSION")
    );
    let mut per_peer: Vec<(Peer, Outputs, Outputs, Simulation)> = Vec::new();
    for &peer in peers {
        let (scene, switched) =
            peers::load_matched(path, &extra, peer).map_err(|e| e.to_string())?;
        // jamdem with the peer's formulation.
        let jd_dir = dir.join(format!("jamdem_{}", peer.name()));
        let mut ov = extra.clone();
        ov.extend(peer.overrides(&base.file.contact));
        eprintln!("crosscheck: jamdem with {}'s formulation", peer.name());
        run(&RunConfig {
            scene: path.to_path_buf(),
            out: Some(jd_dir.clone()),
            overrides: ov,
            threads,
            resume: None,
            progress: false,
            halt_at_step: None,
            verbose: false,
            start_from: None,
        })
        .map_err(|e| format!("jamdem run failed: {e}"))?;
        // The peer.
        let pe_dir = dir.join(peer.name());
        let ex = peers::export(&scene, peer, &pe_dir).map_err(|e| e.to_string())?;
        eprintln!(
            "crosscheck: {} ({} in {})",
            peer.name(),
            ex.command.join(" "),
            pe_dir.display()
        );
        let log = pe_dir.join("peer.log");
        let logf =
            fs::File::create(&log).map_err(|e| format!("cannot create {}: {e}", log.display()))?;
        let status = Command::new(&ex.command[0])
            .args(&ex.command[1..])
            .current_dir(&pe_dir)
            .env("OMP_NUM_THREADS", "1")
            .stdout(logf.try_clone().map_err(|e| e.to_string())?)
            .stderr(logf)
            .status()
            .map_err(|e| {
                format!(
                    "cannot start `{}`: {e}; install it with `apt-get install -y {}` (scripts/test.sh does)",
                    ex.command[0],
                    peer.name()
                )
            })?;
        let log_text = fs::read_to_string(&log).unwrap_or_default();
        let tail: Vec<&str> = log_text.lines().rev().take(15).collect();
        let tail: Vec<&str> = tail.into_iter().rev().collect();
        if !status.success() || log_text.contains("ERROR") {
            return Err(format!(
                "{} failed ({status}); last lines of {}:\n{}",
                peer.name(),
                log.display(),
                tail.join("\n")
            ));
        }
        let read = |p: PathBuf| Table::read(&p);
        let jd = Outputs {
            probes: if probes.is_empty() {
                Table {
                    header: vec![],
                    rows: vec![],
                }
            } else {
                read(jd_dir.join("probes.csv"))?
            },
            finals: read(jd_dir.join("final.csv"))?,
        };
        let pe = Outputs {
            probes: if probes.is_empty() {
                Table {
                    header: vec![],
                    rows: vec![],
                }
            } else {
                read(pe_dir.join("probes.csv"))?
            },
            finals: match peer {
                Peer::Liggghts => super::liggghts::liggghts_final(&pe_dir)?,
                Peer::Yade => read(pe_dir.join("final.csv"))?,
            },
        };
        let _ = writeln!(
            md,
            "## {} {}\n\nPeer command (in `{}`): `{}`. jamdem ran `{}` with:\n",
            peer.name(),
            peer_version(peer),
            pe_dir.display(),
            ex.command.join(" "),
            path.display()
        );
        if switched.is_empty() {
            md.push_str("- the scene's own contact options (they already match)\n");
        }
        for s in &switched {
            let _ = writeln!(md, "- {s}");
        }
        for n in &ex.notes {
            let _ = writeln!(md, "- note: {n}");
        }
        md.push('\n');
        let (sim, _) = scene.build().map_err(|e| e.to_string())?;
        per_peer.push((peer, jd, pe, sim));
    }

    // Comparisons.
    for (ci, c) in spec.compare.iter().enumerate() {
        let mut panels: Vec<Panel> = Vec::new();
        let name = match c {
            CompareSpec::Impact { a, b, wall, .. } => match (b, wall) {
                (Some(b), _) => format!("impact {a}–{b}"),
                (_, Some(w)) => format!("impact {a}–{w}"),
                _ => format!("impact {a}"),
            },
            CompareSpec::Rebound { a, .. } => format!("rebound of {a}"),
            CompareSpec::Curve { x, y, .. } => format!("{y} against {x}"),
            CompareSpec::Bed { .. } => "final bed".to_string(),
        };
        for (peer, jd, pe, sim) in &per_peer {
            let pn = peer.name();
            match c {
                CompareSpec::Impact {
                    a,
                    b,
                    wall,
                    tolerance,
                } => {
                    let w = match wall {
                        Some(n) => Some(
                            sim.walls
                                .iter()
                                .position(|x| &x.name == n)
                                .ok_or(format!("crosscheck: no wall named {n}"))?,
                        ),
                        None => None,
                    };
                    let sj = impact_series(&jd.probes, sim, *a, *b, w)?;
                    let sp = impact_series(&pe.probes, sim, *a, *b, w)?;
                    let mj = impact_metrics(&sj.0, &sj.1, &sj.2, &sj.3);
                    let mp = impact_metrics(&sp.0, &sp.1, &sp.2, &sp.3);
                    for (q, j, p) in [
                        ("contact time [s]", mj.contact_time, mp.contact_time),
                        ("max overlap [m]", mj.max_overlap, mp.max_overlap),
                        ("max force [N]", mj.max_force, mp.max_force),
                        ("restitution [-]", mj.restitution, mp.restitution),
                    ] {
                        rows.push(Row {
                            compare: format!("{name} ({pn})"),
                            quantity: q.into(),
                            jamdem: j,
                            peer: p,
                            error: rel(j, p),
                            measure: "relative",
                            tolerance: *tolerance,
                        });
                    }
                    let us = |v: &[f64]| v.iter().map(|t| t * 1e6).collect::<Vec<_>>();
                    let um = |v: &[f64]| v.iter().map(|t| t.max(0.0) * 1e6).collect::<Vec<_>>();
                    panels.push(Panel {
                        xlabel: "time [µs]".into(),
                        ylabel: "overlap [µm]".into(),
                        series: vec![
                            Series {
                                label: format!("jamdem ({pn} options)"),
                                x: us(&sj.0),
                                y: um(&sj.1),
                            },
                            Series {
                                label: pn.into(),
                                x: us(&sp.0),
                                y: um(&sp.1),
                            },
                        ],
                    });
                    panels.push(Panel {
                        xlabel: "time [µs]".into(),
                        ylabel: "normal contact force [N]".into(),
                        series: vec![
                            Series {
                                label: format!("jamdem ({pn} options)"),
                                x: us(&sj.0),
                                y: sj.2.clone(),
                            },
                            Series {
                                label: pn.into(),
                                x: us(&sp.0),
                                y: sp.2.clone(),
                            },
                        ],
                    });
                }
                CompareSpec::Rebound {
                    a,
                    quantities,
                    tolerance,
                } => {
                    let last = |t: &Table, q: &str| -> Result<f64, String> {
                        let v = t.col(&format!("p{a}_{q}"))?;
                        v.last().copied().ok_or("no probe rows".into())
                    };
                    let mag = |t: &Table, k: char| -> Result<f64, String> {
                        let mut s = 0.0;
                        for c in ['x', 'y', 'z'] {
                            s += last(t, &format!("{k}{c}"))?.powi(2);
                        }
                        Ok(s.sqrt())
                    };
                    for q in quantities {
                        let (j, p) = (last(&jd.probes, q)?, last(&pe.probes, q)?);
                        let scale = mag(&pe.probes, q.chars().next().unwrap_or('v'))?;
                        rows.push(Row {
                            compare: format!("{name} ({pn})"),
                            quantity: format!("final {q}"),
                            jamdem: j,
                            peer: p,
                            error: if scale > 0.0 {
                                (j - p).abs() / scale
                            } else {
                                (j - p).abs()
                            },
                            measure: "relative to |v| or |ω|",
                            tolerance: *tolerance,
                        });
                    }
                    let us = |t: &Table| -> Result<Vec<f64>, String> {
                        Ok(t.col("time_s")?.iter().map(|x| x * 1e6).collect())
                    };
                    for k in ['v', 'w'] {
                        let mut series = Vec::new();
                        for (who, t) in [
                            (format!("jamdem ({pn} options)"), &jd.probes),
                            (pn.to_string(), &pe.probes),
                        ] {
                            for c in ['x', 'z'] {
                                series.push(Series {
                                    label: format!("{who} {k}{c}"),
                                    x: us(t)?,
                                    y: t.col(&format!("p{a}_{k}{c}"))?,
                                });
                            }
                        }
                        panels.push(Panel {
                            xlabel: "time [µs]".into(),
                            ylabel: if k == 'v' {
                                "velocity [m/s]".into()
                            } else {
                                "spin [rad/s]".into()
                            },
                            series,
                        });
                    }
                }
                CompareSpec::Curve {
                    x,
                    y,
                    stage,
                    tolerance,
                } => {
                    let (xj, yj) = curve(&jd.probes, x, y, stage)?;
                    let (xp, yp) = curve(&pe.probes, x, y, stage)?;
                    let ymax = yp.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let mut gap: f64 = 0.0;
                    let mut n = 0;
                    for (k, &x0) in xj.iter().enumerate() {
                        if let Some(v) = interp(&xp, &yp, x0) {
                            gap = gap.max((yj[k] - v).abs());
                            n += 1;
                        }
                    }
                    let err = if n == 0 || ymax == 0.0 {
                        f64::INFINITY
                    } else {
                        gap / ymax
                    };
                    rows.push(Row {
                        compare: format!("{name} ({pn})"),
                        quantity: format!("largest gap in {y} ({n} points)"),
                        jamdem: yj.iter().fold(0.0f64, |m, v| m.max(v.abs())),
                        peer: ymax,
                        error: err,
                        measure: "gap / peer's max |y|",
                        tolerance: *tolerance,
                    });
                    panels.push(Panel {
                        xlabel: x.clone(),
                        ylabel: y.clone(),
                        series: vec![
                            Series {
                                label: format!("jamdem ({pn} options)"),
                                x: xj,
                                y: yj,
                            },
                            Series {
                                label: pn.into(),
                                x: xp,
                                y: yp,
                            },
                        ],
                    });
                }
                CompareSpec::Bed {
                    region,
                    packing_tolerance,
                    coordination_tolerance,
                } => {
                    let (lo, hi) = (Vec3::from(region.min), Vec3::from(region.max));
                    let (pj, zj) = bed_metrics(&jd.finals, lo, hi)?;
                    let (pp, zp) = bed_metrics(&pe.finals, lo, hi)?;
                    rows.push(Row {
                        compare: format!("{name} ({pn})"),
                        quantity: "packing fraction in the box [-]".into(),
                        jamdem: pj,
                        peer: pp,
                        error: (pj - pp).abs(),
                        measure: "absolute",
                        tolerance: *packing_tolerance,
                    });
                    rows.push(Row {
                        compare: format!("{name} ({pn})"),
                        quantity: "mean coordination (sphere–sphere) [-]".into(),
                        jamdem: zj,
                        peer: zp,
                        error: rel(zj, zp),
                        measure: "relative",
                        tolerance: *coordination_tolerance,
                    });
                }
            }
        }
        if !panels.is_empty() {
            figures.push(Figure {
                file: format!("compare_{ci}.png"),
                title: format!("{} — {name}", base.name()),
                panels,
            });
        }
    }

    // Table.
    let passed = rows.iter().all(Row::passed);
    md.push_str("## Results\n\n| comparison | quantity | jamdem | peer | error | measure | tolerance | |\n|---|---|---|---|---|---|---|---|\n");
    let mut summary = String::new();
    for r in &rows {
        let mark = if r.passed() { "pass" } else { "FAIL" };
        let _ = writeln!(
            md,
            "| {} | {} | {:.6e} | {:.6e} | {:.3e} | {} | {} | {mark} |",
            r.compare, r.quantity, r.jamdem, r.peer, r.error, r.measure, r.tolerance
        );
        let _ = writeln!(
            summary,
            "{mark}  {:<28} {:<40} jamdem {:>13.6e}  peer {:>13.6e}  error {:.3e} (tol {})",
            r.compare, r.quantity, r.jamdem, r.peer, r.error, r.tolerance
        );
    }
    let _ = writeln!(
        md,
        "\n**{}**\n",
        if passed {
            "All tolerances hold."
        } else {
            "A tolerance FAILS."
        }
    );

    // Plots.
    if !figures.is_empty() {
        let spec_path = dir.join("plots.json");
        let script = dir.join("plot.py");
        fs::write(
            &spec_path,
            serde_json::to_string(&figures).map_err(|e| e.to_string())?,
        )
        .map_err(|e| format!("cannot write {}: {e}", spec_path.display()))?;
        fs::write(&script, PLOT_PY)
            .map_err(|e| format!("cannot write {}: {e}", script.display()))?;
        let ok = Command::new("python3")
            .arg("plot.py")
            .arg("plots.json")
            .current_dir(&dir)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if ok {
            md.push_str("## Plots\n\n");
            for f in &figures {
                let _ = writeln!(md, "![{}]({})\n", f.title, f.file);
            }
        } else {
            let msg = "PNG plots need python3 with matplotlib (`pip install matplotlib`); plots.json holds the curves";
            eprintln!("warning: {msg}");
            let _ = writeln!(md, "Plots: not drawn. {msg}.\n");
        }
    }
    let report = dir.join("report.md");
    fs::write(&report, &md).map_err(|e| format!("cannot write {}: {e}", report.display()))?;
    Ok(CrossReport {
        report,
        summary,
        passed,
    })
}
