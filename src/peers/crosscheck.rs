//! `jamdem crosscheck`: run a scene in jamdem and in LIGGGHTS and/or YADE, each pair with
//! the same formulation ([`Peer::matched`]), compare what the scene's `[crosscheck]`
//! table declares, and write `report.md` with the numbers side by side and PNG plots.
//!
//! Both codes write the same files: `probes.csv` (the probes each comparison needs, with
//! jamdem's column names) and `final.csv` (the last state). Every number in the report is
//! computed from those files by the same functions ([`super::compare`]), for jamdem and
//! for the peer, so a difference comes from the simulations and not from the
//! post-processing. This module only runs the codes and writes the report.

use super::compare::{
    compare, needed_probes, needs_contacts, ContactForces, Figure, Outputs, PeerRun, Row,
};
use super::liggghts::{liggghts_contacts, liggghts_final};
use crate::output::table::Table;
use crate::peers::{self, Export, Peer};
use crate::run::{run, RunConfig};
use crate::scene::Scene;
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

/// The peer's Debian package version, for the report.
fn peer_version(peer: Peer) -> String {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Version}", peer.name()])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown (not a Debian package?)".into())
}

/// What every peer's pair of runs shares: the scene, the overrides with the probes the
/// comparisons need, the folder, and jamdem's threads.
struct Job<'a> {
    path: &'a Path,
    base: &'a Scene,
    extra: &'a [String],
    dir: &'a Path,
    threads: Option<usize>,
    /// No comparison needs probes (no `probes.csv` is read).
    no_probes: bool,
    /// A comparison reads the final contacts.
    contacts: bool,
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
        if !spec.peers.contains(p) {
            let names: Vec<&str> = spec.peers.iter().map(|p| p.name()).collect();
            return Err(format!(
                "{}: crosscheck.peers = {names:?} does not include {}",
                path.display(),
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

    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Cross-check: {}\n\nScene `{}`, jamdem {}, written by `jamdem crosscheck`.\n",
        base.name(),
        path.display(),
        env!("CARGO_PKG_VERSION")
    );
    let job = Job {
        path,
        base: &base,
        extra: &extra,
        dir: &dir,
        threads,
        no_probes: probes.is_empty(),
        contacts: needs_contacts(&spec.compare),
    };
    let mut per_peer: Vec<PeerRun> = Vec::new();
    for &peer in peers {
        per_peer.push(run_pair(&job, peer, &mut md)?);
    }
    let (rows, figures) = compare(&spec.compare, &per_peer, &base.name())?;
    let (summary, passed) = results(&rows, &mut md);
    if !figures.is_empty() {
        plots(&dir, &figures, &mut md)?;
    }
    let report = dir.join("report.md");
    fs::write(&report, &md).map_err(|e| format!("cannot write {}: {e}", report.display()))?;
    Ok(CrossReport {
        report,
        summary,
        passed,
    })
}

/// Run jamdem and `peer` with the peer's formulation, read both codes' outputs and add the
/// peer's section to the report `md`.
fn run_pair(job: &Job, peer: Peer, md: &mut String) -> Result<PeerRun, String> {
    let (scene, switched) =
        peers::load_matched(job.path, job.extra, peer).map_err(|e| e.to_string())?;
    let (sim, _) = scene.build().map_err(|e| e.to_string())?;
    // The final contacts come from an HDF5 snapshot at the run's last step.
    let last_step = job.contacts.then(|| {
        peers::stage_steps(&scene, sim.settings.dt, &mut Vec::new())
            .iter()
            .sum::<u64>()
    });
    let jd_dir = run_jamdem(job, peer, last_step)?;
    let (pe_dir, ex) = run_peer(job, &scene, peer)?;
    let probes = |d: &Path| -> Result<Table, String> {
        if job.no_probes {
            Ok(Table::default())
        } else {
            Table::read(&d.join("probes.csv"))
        }
    };
    let jd = Outputs {
        probes: probes(&jd_dir)?,
        finals: Table::read(&jd_dir.join("final.csv"))?,
        contacts: if job.contacts {
            snapshot_contacts(&jd_dir.join("snapshots"))?
        } else {
            Vec::new()
        },
    };
    let pe = Outputs {
        probes: probes(&pe_dir)?,
        finals: match peer {
            Peer::Liggghts => liggghts_final(&pe_dir)?,
            Peer::Yade => Table::read(&pe_dir.join("final.csv"))?,
        },
        contacts: match (job.contacts, peer) {
            (false, _) => Vec::new(),
            (true, Peer::Liggghts) => liggghts_contacts(&pe_dir)?,
            (true, Peer::Yade) => yade_contacts(&pe_dir)?,
        },
    };
    let _ = writeln!(
        md,
        "## {} {}\n\nPeer command (in `{}`): `{}`. jamdem ran `{}` with:\n",
        peer.name(),
        peer_version(peer),
        pe_dir.display(),
        ex.command.join(" "),
        job.path.display()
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
    Ok(PeerRun { peer, jd, pe, sim })
}

/// The sphere–sphere contacts of the last HDF5 snapshot in `dir` (`/contacts/pairs`, ids,
/// and `/contacts/force`, the force on the first).
fn snapshot_contacts(dir: &Path) -> Result<ContactForces, String> {
    let last = fs::read_dir(dir)
        .map_err(|e| format!("cannot read {}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "h5"))
        .max()
        .ok_or(format!("{}: no snapshot", dir.display()))?;
    let err = |e: hdf5_pure::Error| format!("{}: {e}", last.display());
    let f = hdf5_pure::File::open(&last).map_err(err)?;
    let pairs = f
        .dataset("contacts/pairs")
        .map_err(err)?
        .read_u32()
        .map_err(err)?;
    let force = f
        .dataset("contacts/force")
        .map_err(err)?
        .read_f64()
        .map_err(err)?;
    if pairs.len() % 2 != 0 || force.len() != 3 * (pairs.len() / 2) {
        return Err(format!("{}: contacts of unequal lengths", last.display()));
    }
    Ok((0..pairs.len() / 2)
        .map(|k| {
            let f = Vec3::new(force[3 * k], force[3 * k + 1], force[3 * k + 2]);
            (pairs[2 * k] as usize, pairs[2 * k + 1] as usize, f)
        })
        .collect())
}

/// The sphere–sphere contacts YADE's script wrote to `contacts.csv` (ids, the force on the
/// first).
fn yade_contacts(dir: &Path) -> Result<ContactForces, String> {
    let t = Table::read(&dir.join("contacts.csv"))?;
    let (a, b, fx, fy, fz) = (
        t.col("id1")?,
        t.col("id2")?,
        t.col("fx")?,
        t.col("fy")?,
        t.col("fz")?,
    );
    Ok((0..a.len())
        .map(|k| (a[k] as usize, b[k] as usize, Vec3::new(fx[k], fy[k], fz[k])))
        .collect())
}

/// Run jamdem with `peer`'s formulation into `jamdem_<peer>`, with an HDF5 snapshot at
/// `last_step` when given; returns that folder.
fn run_jamdem(job: &Job, peer: Peer, last_step: Option<u64>) -> Result<PathBuf, String> {
    let jd_dir = job.dir.join(format!("jamdem_{}", peer.name()));
    let mut ov = job.extra.to_vec();
    ov.extend(peer.overrides(&job.base.file.contact));
    if let Some(n) = last_step {
        ov.push(format!("output.snapshot_every={}", n.max(1)));
    }
    eprintln!("crosscheck: jamdem with {}'s formulation", peer.name());
    run(&RunConfig {
        scene: job.path.to_path_buf(),
        out: Some(jd_dir.clone()),
        overrides: ov,
        threads: job.threads,
        resume: None,
        progress: false,
        halt_at_step: None,
        verbose: false,
        start_from: None,
        // The folder is the cross-check's own: a rerun replaces it.
        force: true,
    })
    .map_err(|e| format!("jamdem run failed: {e}"))?;
    Ok(jd_dir)
}

/// Export `scene` (with `peer`'s options) to the folder `<peer>` and run the peer there
/// on one thread, its output in `peer.log`; returns the folder and the export.
fn run_peer(job: &Job, scene: &Scene, peer: Peer) -> Result<(PathBuf, Export), String> {
    let pe_dir = job.dir.join(peer.name());
    let ex = peers::export(scene, peer, &pe_dir).map_err(|e| e.to_string())?;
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
    Ok((pe_dir, ex))
}

/// The results table of `rows` in the report `md`, and the verdict; returns the table as
/// terminal text and whether every tolerance holds.
fn results(rows: &[Row], md: &mut String) -> (String, bool) {
    let passed = rows.iter().all(Row::passed);
    md.push_str("## Results\n\n| comparison | quantity | jamdem | peer | error | measure | tolerance | |\n|---|---|---|---|---|---|---|---|\n");
    let mut summary = String::new();
    for r in rows {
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
    (summary, passed)
}

/// Write `plots.json` and `plot.py` to `dir`, run it with `python3`, and add the plots
/// to the report `md` (or say why they are not drawn).
fn plots(dir: &Path, figures: &[Figure], md: &mut String) -> Result<(), String> {
    let spec_path = dir.join("plots.json");
    let script = dir.join("plot.py");
    fs::write(
        &spec_path,
        serde_json::to_string(figures).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("cannot write {}: {e}", spec_path.display()))?;
    fs::write(&script, PLOT_PY).map_err(|e| format!("cannot write {}: {e}", script.display()))?;
    let ok = Command::new("python3")
        .arg("plot.py")
        .arg("plots.json")
        .current_dir(dir)
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok {
        md.push_str("## Plots\n\n");
        for f in figures {
            let _ = writeln!(md, "![{}]({})\n", f.title, f.file);
        }
    } else {
        let msg = "PNG plots need python3 with matplotlib (`pip install matplotlib`); plots.json holds the curves";
        eprintln!("warning: {msg}");
        let _ = writeln!(md, "Plots: not drawn. {msg}.\n");
    }
    Ok(())
}
