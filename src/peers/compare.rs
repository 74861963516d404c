//! The comparisons of `jamdem crosscheck`: impact, rebound, curve and bed metrics, each
//! computed by the same functions from jamdem's files and from the peer's, and the rows
//! and plot panels they give.

use crate::engine::simulation::Simulation;
use crate::output::table::Table;
use crate::peers::Peer;
use crate::scene::{BoxSpec, CompareSpec};
use crate::Vec3;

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

/// The sphere–sphere contacts of a final state: the two particle ids and the contact
/// force on the first \[N\].
pub type ContactForces = Vec<(usize, usize, Vec3)>;

/// A contact is at the Coulomb limit when its tangential force reaches this fraction of
/// `μ |F_n|`: on the limit both codes write `|F_t| = μ |F_n|` to rounding.
pub const AT_COULOMB_LIMIT: f64 = 1.0 - 1e-6;

/// The fraction of the sphere–sphere `contacts` of a final state (`finals`: a `final.csv`
/// table with ids, positions and materials) whose tangential force is at the Coulomb
/// limit, `|F_t| ≥` [`AT_COULOMB_LIMIT`] `μ |F_n|`, with `F_n` along the line of centres
/// and `μ = friction(material of a, material of b)` (as the table spells them: jamdem's
/// names, a peer's indices); and the number of contacts.
pub fn sliding_fraction(
    contacts: &[(usize, usize, Vec3)],
    finals: &Table,
    friction: impl Fn(&str, &str) -> Result<f64, String>,
) -> Result<(f64, usize), String> {
    let (id, x, y, z, mat) = (
        finals.col("id")?,
        finals.col("x")?,
        finals.col("y")?,
        finals.col("z")?,
        finals.text("material")?,
    );
    let mut row = vec![usize::MAX; id.len()];
    for (k, &i) in id.iter().enumerate() {
        let i = i as usize;
        if i >= row.len() {
            return Err(format!(
                "final state: particle id {i} beyond its {} rows",
                id.len()
            ));
        }
        row[i] = k;
    }
    let at = |i: usize| -> Result<usize, String> {
        row.get(i)
            .copied()
            .filter(|&k| k != usize::MAX)
            .ok_or(format!(
                "contact with particle {i}, which the final state lacks"
            ))
    };
    let mut sliding = 0usize;
    for &(a, b, f) in contacts {
        let (ka, kb) = (at(a)?, at(b)?);
        let d = Vec3::new(x[ka] - x[kb], y[ka] - y[kb], z[ka] - z[kb]);
        let n = d / d.norm();
        let f_n = f.dot(&n);
        let f_t = (f - n * f_n).norm();
        if f_t >= AT_COULOMB_LIMIT * friction(&mat[ka], &mat[kb])? * f_n.abs() {
            sliding += 1;
        }
    }
    let count = contacts.len();
    Ok((
        if count == 0 {
            0.0
        } else {
            sliding as f64 / count as f64
        },
        count,
    ))
}

/// One compared quantity.
pub(super) struct Row {
    /// The comparison and the peer, e.g. `impact 0–1 (yade)`.
    pub(super) compare: String,
    /// The quantity compared, with its unit.
    pub(super) quantity: String,
    /// jamdem's value.
    pub(super) jamdem: f64,
    /// The peer's value.
    pub(super) peer: f64,
    /// The error measure that is held against the tolerance.
    pub(super) error: f64,
    /// How `error` is measured.
    pub(super) measure: &'static str,
    /// The largest `error` that passes.
    pub(super) tolerance: f64,
}

impl Row {
    /// The error is finite and within the tolerance.
    pub(super) fn passed(&self) -> bool {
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

/// One set of axes in a figure.
#[derive(serde::Serialize)]
struct Panel {
    xlabel: String,
    ylabel: String,
    series: Vec<Series>,
}

/// One PNG figure of a comparison, as `plots.json` hands it to the plotting script.
#[derive(serde::Serialize)]
pub(super) struct Figure {
    /// PNG file name, in the report's folder.
    pub(super) file: String,
    /// Title, also the image's alt text in the report.
    pub(super) title: String,
    panels: Vec<Panel>,
}

/// What one code produced for one peer's formulation.
pub(super) struct Outputs {
    /// `probes.csv` (empty when no comparison needs probes).
    pub(super) probes: Table,
    /// `final.csv`, or LIGGGHTS's `final.dump` in its columns.
    pub(super) finals: Table,
    /// The final sphere–sphere contacts (empty when no comparison needs them).
    pub(super) contacts: ContactForces,
}

/// jamdem's and one peer's outputs with that peer's formulation, and the scene built with
/// it (for radii and walls).
pub(super) struct PeerRun {
    /// The peer.
    pub(super) peer: Peer,
    /// jamdem's outputs.
    pub(super) jd: Outputs,
    /// The peer's outputs.
    pub(super) pe: Outputs,
    /// The scene as jamdem built it with the peer's options.
    pub(super) sim: Simulation,
}

/// The probes every comparison needs.
pub(super) fn needed_probes(spec: &[CompareSpec]) -> Vec<String> {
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
                for a in [x, y] {
                    if a != crate::output::probes::TIME_AXIS {
                        add(a.clone());
                    }
                }
            }
            CompareSpec::Bed { .. } | CompareSpec::Contacts { .. } => {}
        }
    }
    p
}

/// Whether a comparison reads the final contacts.
pub(super) fn needs_contacts(spec: &[CompareSpec]) -> bool {
    spec.iter()
        .any(|c| matches!(c, CompareSpec::Contacts { .. }))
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
            let wall = &sim.model.walls[w];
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
        t.col(&crate::output::probes::axis_column(x))?,
        t.col(&crate::output::probes::axis_column(y))?,
        t.text("stage")?,
    );
    let mut pts: Vec<(f64, f64)> = (0..xs.len())
        .filter(|&k| st[k].starts_with(prefix))
        .map(|k| (xs[k], ys[k]))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(pts.into_iter().unzip())
}

/// Every comparison of `spec` against every peer run, in that order: the rows of the
/// results table and one figure per comparison that plots (titled after `scene_name`).
pub(super) fn compare(
    spec: &[CompareSpec],
    runs: &[PeerRun],
    scene_name: &str,
) -> Result<(Vec<Row>, Vec<Figure>), String> {
    let mut rows: Vec<Row> = Vec::new();
    let mut figures: Vec<Figure> = Vec::new();
    for (ci, c) in spec.iter().enumerate() {
        let mut panels: Vec<Panel> = Vec::new();
        let name = compare_name(c);
        for run in runs {
            let (r, p) = match c {
                CompareSpec::Impact {
                    a,
                    b,
                    wall,
                    tolerance,
                } => impact(run, &name, a, b, wall, tolerance)?,
                CompareSpec::Rebound {
                    a,
                    quantities,
                    tolerance,
                } => rebound(run, &name, a, quantities, tolerance)?,
                CompareSpec::Curve {
                    x,
                    y,
                    stage,
                    tolerance,
                } => curve_gap(run, &name, x, y, stage, tolerance)?,
                CompareSpec::Contacts { sliding_tolerance } => {
                    (final_contacts(run, &name, sliding_tolerance)?, Vec::new())
                }
                CompareSpec::Bed {
                    region,
                    packing_tolerance,
                    coordination_tolerance,
                } => (
                    bed(
                        run,
                        &name,
                        region,
                        packing_tolerance,
                        coordination_tolerance,
                    )?,
                    Vec::new(),
                ),
            };
            rows.extend(r);
            panels.extend(p);
        }
        if !panels.is_empty() {
            figures.push(Figure {
                file: format!("compare_{ci}.png"),
                title: format!("{scene_name} — {name}"),
                panels,
            });
        }
    }
    Ok((rows, figures))
}

/// The name of a comparison in the table and the figure titles.
fn compare_name(c: &CompareSpec) -> String {
    match c {
        CompareSpec::Impact { a, b, wall, .. } => match (b, wall) {
            (Some(b), _) => format!("impact {a}–{b}"),
            (_, Some(w)) => format!("impact {a}–{w}"),
            _ => format!("impact {a}"),
        },
        CompareSpec::Rebound { a, .. } => format!("rebound of {a}"),
        CompareSpec::Curve { x, y, .. } => format!("{y} against {x}"),
        CompareSpec::Bed { .. } => "final bed".to_string(),
        CompareSpec::Contacts { .. } => "final contacts".to_string(),
    }
}

/// An impact: contact time, maximum overlap and force, restitution; overlap and force
/// against time.
fn impact(
    run: &PeerRun,
    name: &str,
    a: &usize,
    b: &Option<usize>,
    wall: &Option<String>,
    tolerance: &f64,
) -> Result<(Vec<Row>, Vec<Panel>), String> {
    let (pn, jd, pe, sim) = (run.peer.name(), &run.jd, &run.pe, &run.sim);
    let mut rows = Vec::new();
    let mut panels = Vec::new();
    let w = match wall {
        Some(n) => Some(
            sim.model
                .walls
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
    Ok((rows, panels))
}

/// A rebound: the last value of each listed velocity or spin component, relative to the
/// peer's |v| or |ω|; velocity and spin against time.
fn rebound(
    run: &PeerRun,
    name: &str,
    a: &usize,
    quantities: &[String],
    tolerance: &f64,
) -> Result<(Vec<Row>, Vec<Panel>), String> {
    let (pn, jd, pe) = (run.peer.name(), &run.jd, &run.pe);
    let mut rows = Vec::new();
    let mut panels = Vec::new();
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
    Ok((rows, panels))
}

/// A curve `y(x)` over the stages named `stage…`: the largest gap between jamdem's points
/// and the peer's curve, relative to the peer's largest |y|; both curves.
fn curve_gap(
    run: &PeerRun,
    name: &str,
    x: &str,
    y: &str,
    stage: &str,
    tolerance: &f64,
) -> Result<(Vec<Row>, Vec<Panel>), String> {
    let (pn, jd, pe) = (run.peer.name(), &run.jd, &run.pe);
    let mut rows = Vec::new();
    let mut panels = Vec::new();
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
        xlabel: x.to_string(),
        ylabel: y.to_string(),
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
    Ok((rows, panels))
}

/// The final contacts: the fraction of sphere–sphere contacts at the Coulomb limit
/// ([`sliding_fraction`], absolute error), and their number for the record.
fn final_contacts(run: &PeerRun, name: &str, tolerance: &f64) -> Result<Vec<Row>, String> {
    let (pn, jd, pe, sim) = (run.peer.name(), &run.jd, &run.pe, &run.sim);
    // A material by name (jamdem's final.csv) or by index (the peers').
    let index = |m: &str| -> Result<usize, String> {
        m.parse::<usize>()
            .ok()
            .or_else(|| sim.model.materials.iter().position(|x| x.name == m))
            .filter(|&k| k < sim.model.materials.len())
            .ok_or(format!("final state: unknown material {m:?}"))
    };
    let mu = |a: &str, b: &str| Ok(sim.pair(index(a)?, index(b)?).friction);
    let (sj, nj) = sliding_fraction(&jd.contacts, &jd.finals, mu)?;
    let (sp, np) = sliding_fraction(&pe.contacts, &pe.finals, mu)?;
    Ok(vec![Row {
        compare: format!("{name} ({pn})"),
        quantity: format!("sliding fraction, sphere–sphere [-] ({nj} and {np} contacts)"),
        jamdem: sj,
        peer: sp,
        error: (sj - sp).abs(),
        measure: "absolute",
        tolerance: *tolerance,
    }])
}

/// The final bed: packing fraction in the box (absolute error) and mean coordination
/// (relative error).
fn bed(
    run: &PeerRun,
    name: &str,
    region: &BoxSpec,
    packing_tolerance: &f64,
    coordination_tolerance: &f64,
) -> Result<Vec<Row>, String> {
    let (pn, jd, pe) = (run.peer.name(), &run.jd, &run.pe);
    let mut rows = Vec::new();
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
    Ok(rows)
}
