//! `jamdem export`: write a scene as a LIGGGHTS-PUBLIC input deck or a YADE script, with
//! the particle data, so the peer starts from the same positions and velocities.
//!
//! What carries over: spheres (every generator, resolved to the list jamdem builds),
//! materials and pair coefficients, the Hertz–Mindlin options each peer has, planes and
//! (LIGGGHTS) axis-aligned cylinders, rigid or material walls, gravity, initial velocities
//! and spins, constant-velocity wall motions per stage, and the probes of `output.probes`
//! (the peer writes `probes.csv` with jamdem's column names) plus a `final.csv` of the
//! last state. What a peer lacks, or what this exporter does not translate, is refused
//! with an error that names it.
//!
//! Each peer has one formulation ([`Peer::matched`]); the export switches jamdem's options
//! to it and lists every switch, so `jamdem crosscheck` runs jamdem with the same ones.
//!
//! This module holds what both peers share (the matched options, the refusals, the
//! stage steps and segments, the comment header, the export driver); `liggghts.rs` and
//! `yade.rs` write each peer's files, [`crosscheck`] runs the cross-checks and
//! [`compare`] computes their metrics.

pub mod compare;
pub mod crosscheck;
mod liggghts;
mod yade;

use crate::engine::contact::{
    ContactOptions, DampingModel, RollingHistory, RollingStiffness, TangentialHistory, WallGeometry,
};
use crate::engine::particles::ParticleKind;
use crate::engine::simulation::Simulation;
use crate::engine::walls::{Motion, WallMaterial};
use crate::scene::Scene;
use crate::Vec3;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

/// Young's modulus given to a rigid wall in a peer that has no rigid walls \[Pa\]: the
/// wall's compliance is then below 1e-6 of any sphere's here.
pub const RIGID_YOUNG: f64 = 1e16;
/// Poisson ratio of that stand-in material [-].
pub const RIGID_POISSON: f64 = 0.25;

/// Why rolling resistance is not exported to YADE.
const YADE_NO_ROLLING: &str = "rolling resistance (contact.rolling = true): YADE's \
Law2_ScGeom_MindlinPhys_Mindlin has no EPSD spring; its moment law (includeMoment) takes a \
constant rolling stiffness krot, adds a twisting spring ktwist and caps the bending moment at \
eta (R1 + R2)/2 |F_n|, so jamdem does not translate its rolling law there; cross-check \
rolling with LIGGGHTS, or switch it off (contact.rolling = false)";

/// The peers are the scene's [`Peer`] (`crosscheck.peers`); what is done with each lives here.
pub use crate::scene::Peer;

impl Peer {
    /// Parse `liggghts` or `yade` (exactly a [`Peer::name`]).
    pub fn parse(s: &str) -> Option<Peer> {
        Peer::ALL.into_iter().find(|p| p.name() == s)
    }

    /// jamdem's contact options that reproduce this peer's formulation (docs/PHYSICS.md §2),
    /// starting from the scene's, and a line for every option changed.
    ///
    /// LIGGGHTS `model hertz tangential history`: displacement history, damping from the
    /// log formula, wall `R* = r` with lever `r − δ/2`; tension and tangential damping are
    /// options there too (`limitForce`, `tangential_damping`), so the scene's values stay.
    /// Its rolling resistance (`rolling_friction epsd2`, exported when `rolling` is on):
    /// `k_r = k_t R*²` and the torque kept unrotated.
    /// YADE `Law2_ScGeom_MindlinPhys_Mindlin` with `en`/`es`: incremental force, force
    /// clipped at zero, Thornton's damping, shear damping on, wall `R* = r/2`, lever `r − δ`.
    pub fn matched(self, scene: &ContactOptions) -> (ContactOptions, Vec<String>) {
        let mut o = *scene;
        match self {
            Peer::Liggghts => {
                o.tangential_history = TangentialHistory::Displacement;
                o.damping = DampingModel::Log;
                o.wall_geometry = WallGeometry::Liggghts;
                o.rolling_stiffness = RollingStiffness::Epsd2;
                o.rolling_history = RollingHistory::Unrotated;
            }
            Peer::Yade => {
                o.tangential_history = TangentialHistory::Incremental;
                o.tension = false;
                o.tangential_damping = true;
                o.damping = DampingModel::Thornton;
                o.wall_geometry = WallGeometry::Yade;
            }
        }
        // The rolling spring's options change nothing without rolling resistance.
        let notes = option_values(scene)
            .into_iter()
            .zip(option_values(&o))
            .filter(|((key, _), _)| scene.rolling || !key.starts_with("rolling_"))
            .filter(|((_, from), (_, to))| from != to)
            .map(|((key, from), (_, to))| {
                format!(
                    "contact.{key}: {} → {} ({}'s formulation)",
                    from.trim_matches('"'),
                    to.trim_matches('"'),
                    self.name()
                )
            })
            .collect();
        (o, notes)
    }

    /// `--set` overrides that put [`Peer::matched`] options into a scene.
    pub fn overrides(self, scene: &ContactOptions) -> Vec<String> {
        let (o, _) = self.matched(scene);
        option_values(&o)
            .into_iter()
            .map(|(key, value)| format!("contact.{key}={value}"))
            .collect()
    }
}

/// Each contact option a peer's formulation sets, as its key and TOML value, in one
/// order: the notes of [`Peer::matched`] and the `--set`s of [`Peer::overrides`].
fn option_values(o: &ContactOptions) -> [(&'static str, String); 7] {
    let q = |s: String| format!("\"{}\"", s.to_lowercase());
    [
        (
            "tangential_history",
            q(format!("{:?}", o.tangential_history)),
        ),
        ("tension", o.tension.to_string()),
        ("tangential_damping", o.tangential_damping.to_string()),
        ("damping", q(format!("{:?}", o.damping))),
        ("wall_geometry", q(format!("{:?}", o.wall_geometry))),
        ("rolling_stiffness", q(format!("{:?}", o.rolling_stiffness))),
        ("rolling_history", q(format!("{:?}", o.rolling_history))),
    ]
}

/// The CLI values of a peer are its [`Peer::name`]s, so clap lists and checks them. This
/// is written out rather than derived: the derive would take the variants' doc comments
/// as help for each value and turn `--help`'s one-line value list into a long one.
impl clap::ValueEnum for Peer {
    fn value_variants<'a>() -> &'a [Self] {
        &Peer::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

/// What an export wrote and how to run it.
#[derive(Clone, Debug)]
pub struct Export {
    /// Folder written.
    pub dir: PathBuf,
    /// Files written, relative to `dir`.
    pub files: Vec<String>,
    /// The peer's command line, run inside `dir`.
    pub command: Vec<String>,
    /// Options switched to the peer's formulation, conversions made and caveats.
    pub notes: Vec<String>,
    /// Steps of each stage, as exported.
    pub stage_steps: Vec<u64>,
}

/// Why a scene cannot be exported.
#[derive(Clone, Debug)]
pub struct ExportError(pub String);

impl std::fmt::Display for ExportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for ExportError {}

fn refuse<T>(peer: Peer, what: impl std::fmt::Display) -> Result<T, ExportError> {
    Err(ExportError(format!(
        "cannot export to {}: {what}",
        peer.name()
    )))
}

/// Axis index of a unit vector along ±x, ±y or ±z (within 1e-12), else `None`.
fn axis_of(n: &Vec3) -> Option<usize> {
    (0..3).find(|&k| (n[k].abs() - 1.0).abs() < 1e-12)
}

/// Steps of stage `k` at step `dt`, as the run driver counts them; `until` stages run to
/// their `max_duration` (the peers have no threshold end), which is noted.
pub fn stage_steps(scene: &Scene, dt: f64, notes: &mut Vec<String>) -> Vec<u64> {
    (0..scene.file.stages.len())
        .map(|k| {
            let end = scene.stage_end(k);
            let n = end.max_steps(dt);
            if end.step_budget(dt).is_none() {
                notes.push(format!(
                    "stage \"{}\": its threshold end has no peer equivalent; exported as its max_duration ({n} steps)",
                    scene.file.stages[k].name
                ));
            }
            n
        })
        .collect()
}

/// A run of steps in which every wall moves at one velocity: a stage, or a piece of a
/// stage between the breakpoints of its displacement programs.
#[derive(Clone, Debug)]
pub struct Segment {
    /// Stage index.
    pub stage: usize,
    /// Steps in the segment.
    pub steps: u64,
    /// Velocity of every wall [m/s].
    pub velocity: Vec<Vec3>,
}

/// The segments of every stage. A displacement program becomes constant velocities
/// between its breakpoints: step `s` of a stage belongs to the piece that contains its
/// time `s Δt`, as in jamdem, so each step moves every wall at the velocity jamdem gives it
/// (positions then agree to `Δv Δt` at a breakpoint).
pub fn segments(scene: &Scene, dt: f64, stage_steps: &[u64]) -> Vec<Segment> {
    let mut out = Vec::new();
    for (k, &total) in stage_steps.iter().enumerate() {
        let motions = scene.stage_motions(k);
        let mut cuts = vec![0u64, total];
        for m in &motions {
            if let Motion::Program { times, .. } = m {
                for &t in times {
                    // Steps s ≥ 1 with s Δt < t.
                    let c = ((t / dt).ceil() as u64).saturating_sub(1);
                    if c > 0 && c < total {
                        cuts.push(c);
                    }
                }
            }
        }
        cuts.sort_unstable();
        cuts.dedup();
        for w in cuts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let velocity = motions
                .iter()
                .map(|m| m.at((a + 1) as f64 * dt).1)
                .collect();
            out.push(Segment {
                stage: k,
                steps: b - a,
                velocity,
            });
        }
    }
    out
}

/// Export `scene` (already loaded with the peer's matched options, see
/// [`Peer::overrides`]) to `dir`.
pub fn export(scene: &Scene, peer: Peer, dir: &Path) -> Result<Export, ExportError> {
    let (sim, _) = scene
        .build()
        .map_err(|e| ExportError(format!("the scene does not build: {e}")))?;
    let mut notes = Vec::new();
    check_common(scene, &sim, peer)?;
    let steps = stage_steps(scene, sim.settings.dt, &mut notes);
    let probes = scene
        .probes(sim.particles.len())
        .map_err(|e| ExportError(e.to_string()))?;
    fs::create_dir_all(dir)
        .map_err(|e| ExportError(format!("cannot create {}: {e}", dir.display())))?;
    let mut files = Vec::new();
    let write = |name: &str, text: &str, files: &mut Vec<String>| -> Result<(), ExportError> {
        let p = dir.join(name);
        fs::write(&p, text)
            .map_err(|e| ExportError(format!("cannot write {}: {e}", p.display())))?;
        files.push(name.to_string());
        Ok(())
    };
    let command = match peer {
        Peer::Liggghts => {
            // One simulation box for the data file and the mesh walls of the deck.
            let bounds = liggghts::domain(&sim, liggghts::total_time(&sim, &steps));
            let deck = liggghts::liggghts_deck(scene, &sim, &steps, bounds, &probes, &mut notes)?;
            write(
                "particles.data",
                &liggghts::liggghts_data(scene, &sim, bounds),
                &mut files,
            )?;
            for (name, stl) in &deck.meshes {
                write(name, stl, &mut files)?;
            }
            write("in.jamdem", &deck.text, &mut files)?;
            vec!["liggghts".into(), "-in".into(), "in.jamdem".into()]
        }
        Peer::Yade => {
            write("particles.csv", &yade::particles_csv(&sim), &mut files)?;
            write(
                "run.py",
                &yade::yade_script(scene, &sim, &steps, &probes, &mut notes)?,
                &mut files,
            )?;
            vec![
                "yade".into(),
                "-j1".into(),
                "-n".into(),
                "-x".into(),
                "run.py".into(),
            ]
        }
    };
    Ok(Export {
        dir: dir.to_path_buf(),
        files,
        command,
        notes,
        stage_steps: steps,
    })
}

/// Refusals shared by both peers.
fn check_common(scene: &Scene, sim: &Simulation, peer: Peer) -> Result<(), ExportError> {
    if sim.settings.opts.rolling && peer == Peer::Yade {
        return refuse(peer, YADE_NO_ROLLING);
    }
    if sim.particles.kind.contains(&ParticleKind::MembraneNode) {
        return refuse(
            peer,
            "the scene has membrane nodes: LIGGGHTS-PUBLIC has no membrane, and the YADE export writes spheres only",
        );
    }
    if !scene.file.bodies.is_empty() {
        return refuse(
            peer,
            "the scene has rigid bodies ([[bodies]], rapier): their walls move under the sample's loads, which the exported decks do not couple",
        );
    }
    if scene.file.time.mass_scale != 1.0 {
        return refuse(
            peer,
            "mass scaling (time.mass_scale) is not exported; cross-check with real inertia",
        );
    }
    if sim.radius_scale() != 1.0 {
        return refuse(
            peer,
            "grains inserted below full size (insert_scale) and grown in stages are not exported",
        );
    }
    for st in &scene.file.stages {
        if st.radius_scale.is_some() || st.friction.is_some() || st.rolling_friction.is_some() {
            return refuse(
                peer,
                format!(
                    "stage \"{}\" grows grains or sets a stage friction; neither is exported",
                    st.name
                ),
            );
        }
        if st.walls.values().any(|m| m.servo.is_some()) {
            return refuse(
                peer,
                format!(
                    "stage \"{}\" has a force-controlled (servo) wall; only prescribed motions are exported",
                    st.name
                ),
            );
        }
        if !st.remove_walls.is_empty() {
            return refuse(
                peer,
                format!(
                    "stage \"{}\" removes walls ({}); removing walls between stages is not exported",
                    st.name,
                    st.remove_walls.join(", ")
                ),
            );
        }
    }
    for (k, st) in scene.file.stages.iter().enumerate() {
        for (w, m) in scene.stage_motions(k).iter().zip(scene.wall_names()) {
            if let Motion::Program { displacements, .. } = w {
                if displacements[0].norm() != 0.0 {
                    return refuse(
                        peer,
                        format!(
                            "stage \"{}\": the program of wall \"{m}\" starts at a non-zero displacement (a jump the peers cannot make)",
                            st.name
                        ),
                    );
                }
            }
        }
    }
    for p in &scene.file.output.probes {
        if let Some((target, q)) = p.rsplit_once('.') {
            // A particle's torque is about its centre in every code; a wall's is not.
            if q.starts_with('t') && target.parse::<usize>().is_err() {
                return refuse(
                    peer,
                    format!("probe \"{p}\": wall torques are not exported (each code takes them about another point)"),
                );
            }
        }
    }
    Ok(())
}

/// The comment header of a deck or script (`#` lines): what wrote it, the scene, the
/// command, and the notes, after adding the rigid-wall note when the scene has one.
fn header(
    scene: &Scene,
    sim: &Simulation,
    notes: &mut Vec<String>,
    what: &str,
    to: &str,
    command: &str,
    wall_kind: &str,
) -> String {
    if sim
        .model
        .walls
        .iter()
        .any(|w| matches!(w.material, WallMaterial::Rigid))
    {
        notes.push(format!(
            "rigid walls: the peer has none; their {wall_kind} gets E = {RIGID_YOUNG:e} Pa (compliance below 1e-6 of the spheres')"
        ));
    }
    let mut s = format!(
        "# {what} written by jamdem {} (`jamdem export --to {to}`)\n# scene: {}\n# run:   {command}\n",
        env!("CARGO_PKG_VERSION"),
        scene.path.display()
    );
    for n in notes.iter() {
        let _ = writeln!(s, "# note: {n}");
    }
    s
}

/// Load `path` with `overrides`, switch its contact options to `peer`'s formulation
/// ([`Peer::matched`]) and export it to `dir`. The notes start with the switches made.
pub fn export_scene(
    path: &Path,
    overrides: &[String],
    peer: Peer,
    dir: &Path,
) -> Result<Export, ExportError> {
    let (scene, switched) = load_matched(path, overrides, peer)?;
    let mut e = export(&scene, peer, dir)?;
    let mut notes = switched;
    notes.append(&mut e.notes);
    e.notes = notes;
    Ok(e)
}

/// The scene at `path` with `overrides` and then `peer`'s matched contact options, and
/// the list of options switched.
pub fn load_matched(
    path: &Path,
    overrides: &[String],
    peer: Peer,
) -> Result<(Scene, Vec<String>), ExportError> {
    let scene = Scene::load(path, overrides).map_err(|e| ExportError(e.to_string()))?;
    let (_, switched) = peer.matched(&scene.file.contact);
    let mut all = overrides.to_vec();
    all.extend(peer.overrides(&scene.file.contact));
    let scene = Scene::load(path, &all).map_err(|e| ExportError(e.to_string()))?;
    Ok((scene, switched))
}
