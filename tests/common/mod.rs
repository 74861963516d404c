//! Helpers shared by the integration tests: paths, the test scenes (the minimal scene here,
//! the larger ones in tests/scenes/), closed forms written out from docs/PHYSICS.md (never
//! computed with the code under test), small run loops, running the binary and the run
//! driver, and reading what a run wrote.
#![allow(dead_code)]

use jamdem::engine::simulation::Simulation;
use jamdem::run::{run, RunConfig, RunOutcome};
use jamdem::scene::Scene;
use jamdem::Vec3;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The crate root (scenes/ and tests/ live under it).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A scene file under the crate root.
pub fn scene_path(rel: &str) -> PathBuf {
    root().join(rel)
}

/// Load a scene with overrides, panicking with the scene error's text.
pub fn load(rel: &str, overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(&scene_path(rel), &o).unwrap_or_else(|e| panic!("{e}"))
}

/// The `[[materials]]` entry of the minimal scene: POM (docs/PHYSICS.md §1) with the default
/// friction and restitution.
pub const POM: &str = r#"[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
"#;

/// The `[[particles]]` entry of [`minimal_scene`]: one POM sphere of radius 1.5 mm,
/// at rest 10 mm above the origin.
pub const ONE_SPHERE: &str = r#"[[particles]]
kind = "list"
material = "pom"
spheres = [{ pos = [0.0, 0.0, 0.01], radius = 0.0015 }]
"#;

/// The smallest valid scene: version 1, the [`POM`] material, [`ONE_SPHERE`], no walls,
/// and one stage `s` of one step. Tables may be appended (`[time]`, `[output]`, …).
pub fn minimal_scene() -> String {
    minimal_scene_with(ONE_SPHERE)
}

/// [`minimal_scene`] with `particles` (one or more `[[particles]]` entries of material
/// `pom`) in place of its one sphere.
pub fn minimal_scene_with(particles: &str) -> String {
    format!("version = 1\n{POM}{particles}\n[[stages]]\nname = \"s\"\nsteps = 1\n")
}

/// Build and prepare a simulation.
pub fn build(scene: &Scene) -> Simulation {
    let (mut sim, _) = scene.build().unwrap_or_else(|e| panic!("{e}"));
    sim.prepare().unwrap_or_else(|e| panic!("{e}"));
    sim
}

/// Storage slot of the particle with scene id `id`.
pub fn slot(sim: &Simulation, id: usize) -> usize {
    sim.particles.index_of_ids()[id]
}

/// Plane-strain modulus part `(1 − ν²)/E` [1/Pa] (docs/PHYSICS.md §2).
pub fn compliance(young: f64, poisson: f64) -> f64 {
    (1.0 - poisson * poisson) / young
}

/// Sphere mass `ρ 4/3 π R³` [kg].
pub fn sphere_mass(density: f64, r: f64) -> f64 {
    density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
}

/// Hertz elastic head-on impact, docs/PHYSICS.md §3, written out here (not the crate's
/// `engine::contact::hertz_mindlin::hertz_impact`): `δ_max = (15 m* v²/(16 E* √R*))^{2/5}`,
/// `F_max = (4/3) E* √R* δ_max^{3/2}`, `t_c = 2.94328 δ_max / v`.
pub fn hertz_closed_form(e_star: f64, r_star: f64, m_star: f64, v: f64) -> (f64, f64, f64) {
    let d = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let f = 4.0 / 3.0 * e_star * r_star.sqrt() * d.powf(1.5);
    (d, f, 2.94328 * d / v)
}

/// Relative error `|a − b| / |b|`.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Records an impact: overlap and contact force magnitude at every step, with
/// linear interpolation of the first and last touching steps on the overlap.
#[derive(Default, Debug)]
pub struct ImpactLog {
    /// (time, overlap) of every step, overlap possibly negative (a gap).
    pub samples: Vec<(f64, f64)>,
    /// Largest overlap [m].
    pub max_overlap: f64,
    /// Largest contact force magnitude [N].
    pub max_force: f64,
}

impl ImpactLog {
    pub fn push(&mut self, t: f64, overlap: f64, force: f64) {
        self.samples.push((t, overlap));
        self.max_overlap = self.max_overlap.max(overlap);
        self.max_force = self.max_force.max(force);
    }

    /// Contact duration: from the zero crossing of the overlap going positive to the one
    /// going negative, each located by linear interpolation between the two steps around it.
    pub fn contact_time(&self) -> f64 {
        let s = &self.samples;
        let first = s
            .iter()
            .position(|&(_, o)| o > 0.0)
            .expect("the bodies never touched");
        let last = s.iter().rposition(|&(_, o)| o > 0.0).unwrap();
        assert!(first > 0, "already touching at the first sample");
        assert!(
            last + 1 < s.len(),
            "still touching at the last sample: lengthen the stage"
        );
        let cross = |a: (f64, f64), b: (f64, f64)| a.0 + (b.0 - a.0) * (-a.1) / (b.1 - a.1);
        let t0 = cross(s[first - 1], s[first]);
        let t1 = cross(s[last], s[last + 1]);
        t1 - t0
    }
}

/// Total number of steps of a `duration` stage (the run driver rounds the same way).
pub fn steps_for(duration: f64, dt: f64) -> u64 {
    (duration / dt).round().max(1.0) as u64
}

/// Unit vector helper.
pub fn unit(v: Vec3) -> Vec3 {
    v / v.norm()
}

/// A fresh empty folder under the system temp dir for a run.
pub fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("jamdem-{tag}-"))
        .tempdir()
        .unwrap()
}

/// Whether a path exists (readable messages in asserts).
pub fn exists(p: &Path) -> bool {
    p.exists()
}

/// A scene of tests/scenes/ by file name (`settle_small.toml`).
pub fn test_scene(name: &str) -> PathBuf {
    root().join("tests/scenes").join(name)
}

/// The `jamdem` binary, to run in the crate root.
pub fn jamdem() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_jamdem"));
    c.current_dir(root());
    c
}

/// Run `jamdem ARGS` in the crate root to its end: status, stdout and stderr.
pub fn jamdem_output(args: &[&str]) -> std::process::Output {
    jamdem()
        .args(args)
        .output()
        .expect("the jamdem binary runs")
}

/// Run `scene` into `out` on `threads` threads through the run driver, halting at step
/// `halt` if given; panics with the run error's text.
pub fn run_scene(scene: &Path, out: &Path, threads: usize, halt: Option<u64>) -> RunOutcome {
    run(&RunConfig {
        scene: scene.to_path_buf(),
        out: Some(out.to_path_buf()),
        threads: Some(threads),
        halt_at_step: halt,
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

/// `--resume` the run in `out` on `threads` threads; panics with the run error's text.
pub fn resume_run(out: &Path, threads: usize) -> RunOutcome {
    run(&RunConfig {
        resume: Some(out.to_path_buf()),
        threads: Some(threads),
        ..Default::default()
    })
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The bytes of a file a run wrote, panicking with its path.
pub fn read_bytes(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// First differing line of two files, for a failure message.
pub fn first_difference(a: &[u8], b: &[u8]) -> String {
    let (a, b) = (String::from_utf8_lossy(a), String::from_utf8_lossy(b));
    for (n, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return format!("line {}:\n  {x}\n  {y}", n + 1);
        }
    }
    format!("lengths {} and {}", a.len(), b.len())
}

/// A CSV text as its header's column names and its rows of fields (split at commas, as
/// the run writes them).
pub fn csv_rows(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let split = |l: &str| l.split(',').map(String::from).collect::<Vec<_>>();
    let header = lines.next().map(split).unwrap_or_default();
    (header, lines.map(split).collect())
}
