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

pub mod crosscheck;

use crate::engine::contact::{ContactOptions, DampingModel, TangentialHistory, WallGeometry};
use crate::engine::particles::ParticleKind;
use crate::engine::simulation::Simulation;
use crate::engine::walls::{CylinderSide, Motion, Shape, WallMaterial};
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

/// A peer code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Peer {
    /// LIGGGHTS-PUBLIC 3.8 (Debian `liggghts`).
    Liggghts,
    /// YADE 2023.02a (Debian `yade`).
    Yade,
}

impl Peer {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Peer::Liggghts => "liggghts",
            Peer::Yade => "yade",
        }
    }

    /// Parse `liggghts` or `yade`.
    pub fn parse(s: &str) -> Option<Peer> {
        match s {
            "liggghts" => Some(Peer::Liggghts),
            "yade" => Some(Peer::Yade),
            _ => None,
        }
    }

    /// jamdem's contact options that reproduce this peer's formulation (PHYSICS.md §2),
    /// starting from the scene's, and a line for every option changed.
    ///
    /// LIGGGHTS `model hertz tangential history`: displacement history, damping from the
    /// log formula, wall `R* = r` with lever `r − δ/2`; tension and tangential damping are
    /// options there too (`limitForce`, `tangential_damping`), so the scene's values stay.
    /// YADE `Law2_ScGeom_MindlinPhys_Mindlin` with `en`/`es`: incremental force, force
    /// clipped at zero, Thornton's damping, shear damping on, wall `R* = r/2`, lever `r − δ`.
    pub fn matched(self, scene: &ContactOptions) -> (ContactOptions, Vec<String>) {
        let mut o = *scene;
        match self {
            Peer::Liggghts => {
                o.tangential_history = TangentialHistory::Displacement;
                o.damping = DampingModel::Log;
                o.wall_geometry = WallGeometry::Liggghts;
            }
            Peer::Yade => {
                o.tangential_history = TangentialHistory::Incremental;
                o.tension = false;
                o.tangential_damping = true;
                o.damping = DampingModel::Thornton;
                o.wall_geometry = WallGeometry::Yade;
            }
        }
        let mut notes = Vec::new();
        let mut note = |key: &str, from: String, to: String| {
            if from != to {
                notes.push(format!(
                    "contact.{key}: {from} → {to} ({}'s formulation)",
                    self.name()
                ));
            }
        };
        let q = |s: String| s.to_lowercase();
        note(
            "tangential_history",
            q(format!("{:?}", scene.tangential_history)),
            q(format!("{:?}", o.tangential_history)),
        );
        note("tension", scene.tension.to_string(), o.tension.to_string());
        note(
            "tangential_damping",
            scene.tangential_damping.to_string(),
            o.tangential_damping.to_string(),
        );
        note(
            "damping",
            q(format!("{:?}", scene.damping)),
            q(format!("{:?}", o.damping)),
        );
        note(
            "wall_geometry",
            q(format!("{:?}", scene.wall_geometry)),
            q(format!("{:?}", o.wall_geometry)),
        );
        (o, notes)
    }

    /// `--set` overrides that put [`Peer::matched`] options into a scene.
    pub fn overrides(self, scene: &ContactOptions) -> Vec<String> {
        let (o, _) = self.matched(scene);
        let q = |s: String| format!("\"{}\"", s.to_lowercase());
        vec![
            format!(
                "contact.tangential_history={}",
                q(format!("{:?}", o.tangential_history))
            ),
            format!("contact.tension={}", o.tension),
            format!("contact.tangential_damping={}", o.tangential_damping),
            format!("contact.damping={}", q(format!("{:?}", o.damping))),
            format!(
                "contact.wall_geometry={}",
                q(format!("{:?}", o.wall_geometry))
            ),
        ]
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
    scene
        .file
        .stages
        .iter()
        .map(|st| {
            if let Some(s) = st.steps {
                s
            } else if let Some(d) = st.duration {
                (d / dt).round().max(1.0) as u64
            } else {
                let u = st.until.as_ref().expect("validated: one end condition");
                let n = (u.max_duration / dt).round().max(1.0) as u64;
                notes.push(format!(
                    "stage \"{}\": its threshold end has no peer equivalent; exported as its max_duration ({n} steps)",
                    st.name
                ));
                n
            }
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
    let steps = stage_steps(scene, sim.dt, &mut notes);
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
            let bounds = domain(&sim, total_time(&sim, &steps));
            let deck = liggghts_deck(scene, &sim, &steps, bounds, &probes, &mut notes)?;
            write(
                "particles.data",
                &liggghts_data(scene, &sim, bounds),
                &mut files,
            )?;
            for (name, stl) in &deck.meshes {
                write(name, stl, &mut files)?;
            }
            write("in.jamdem", &deck.text, &mut files)?;
            vec!["liggghts".into(), "-in".into(), "in.jamdem".into()]
        }
        Peer::Yade => {
            write("particles.csv", &particles_csv(&sim), &mut files)?;
            write(
                "run.py",
                &yade_script(scene, &sim, &steps, &probes, &mut notes)?,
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
    if sim.opts.rolling {
        return refuse(
            peer,
            "rolling resistance (contact.rolling = true) is not exported; switch it off to cross-check",
        );
    }
    if sim.particles.kind.contains(&ParticleKind::MembraneNode) {
        return refuse(
            peer,
            "the scene has membrane nodes: LIGGGHTS-PUBLIC has no membrane, and the YADE export writes spheres only",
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
        if let Some((_, q)) = p.rsplit_once('.') {
            if q.starts_with('t') {
                return refuse(
                    peer,
                    format!("probe \"{p}\": wall torques are not exported (each code takes them about another point)"),
                );
            }
        }
    }
    Ok(())
}

/// The particles in id order, as jamdem's `final.csv` columns (the YADE script reads it).
fn particles_csv(sim: &Simulation) -> String {
    let p = &sim.particles;
    let mut s = String::from("id,x,y,z,vx,vy,vz,wx,wy,wz,radius,material\n");
    for (id, &i) in p.index_of_ids().iter().enumerate() {
        let (x, v, w) = (p.pos[i], p.vel[i], p.omega[i]);
        let _ = writeln!(
            s,
            "{id},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{}",
            x.x, x.y, x.z, v.x, v.y, v.z, w.x, w.y, w.z, p.radius[i], p.material[i].0
        );
    }
    s
}

/// Axis-aligned box holding every particle over the whole run (speed bound × time) and
/// every plane and cylinder, with a margin.
fn domain(sim: &Simulation, total_time: f64) -> (Vec3, Vec3) {
    let p = &sim.particles;
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    let mut rmax: f64 = 0.0;
    let mut vmax: f64 = 0.0;
    for i in 0..p.len() {
        lo = lo.inf(&(p.pos[i] - Vec3::repeat(p.radius[i])));
        hi = hi.sup(&(p.pos[i] + Vec3::repeat(p.radius[i])));
        rmax = rmax.max(p.radius[i]);
        vmax = vmax.max(p.vel[i].norm());
    }
    let g = sim.gravity.norm();
    let travel = vmax * total_time + 0.5 * g * total_time * total_time;
    let m = Vec3::repeat(2.0 * rmax + travel);
    let (mut lo, mut hi) = (lo - m, hi + m);
    for w in &sim.walls {
        match &w.shape {
            Shape::Plane { point, normal } => {
                if let Some(k) = axis_of(normal) {
                    // The box stops a little beyond each wall, as the particles can't pass.
                    let x = point[k];
                    if normal[k] > 0.0 {
                        lo[k] = x - 2.0 * rmax;
                    } else {
                        hi[k] = x + 2.0 * rmax;
                    }
                }
            }
            Shape::Cylinder {
                base, axis, radius, ..
            } => {
                if let Some(k) = axis_of(axis) {
                    for c in 0..3 {
                        if c != k {
                            lo[c] = lo[c].min(base[c] - radius - 2.0 * rmax);
                            hi[c] = hi[c].max(base[c] + radius + 2.0 * rmax);
                        }
                    }
                }
            }
            Shape::Mesh { .. } => {}
        }
    }
    (lo, hi)
}

fn total_time(sim: &Simulation, steps: &[u64]) -> f64 {
    steps.iter().sum::<u64>() as f64 * sim.dt
}

fn liggghts_data(scene: &Scene, sim: &Simulation, (lo, hi): (Vec3, Vec3)) -> String {
    let p = &sim.particles;
    let n_types = sim.materials.len() + sim.walls.len();
    let mut s = format!(
        "LIGGGHTS data file written by jamdem {} from {}\n\n{} atoms\n{} atom types\n\n{:e} {:e} xlo xhi\n{:e} {:e} ylo yhi\n{:e} {:e} zlo zhi\n\nAtoms\n\n",
        env!("CARGO_PKG_VERSION"),
        scene.path.display(),
        p.len(),
        n_types,
        lo.x,
        hi.x,
        lo.y,
        hi.y,
        lo.z,
        hi.z
    );
    let ids = p.index_of_ids();
    for (id, &i) in ids.iter().enumerate() {
        let m = p.material[i].0 as usize;
        let rho = sim.materials[m].density;
        let x = p.pos[i];
        let _ = writeln!(
            s,
            "{} {} {:e} {:e} {:e} {:e} {:e}",
            id + 1,
            m + 1,
            2.0 * p.radius[i],
            rho,
            x.x,
            x.y,
            x.z
        );
    }
    s.push_str("\nVelocities\n\n");
    for (id, &i) in ids.iter().enumerate() {
        let (v, w) = (p.vel[i], p.omega[i]);
        let _ = writeln!(
            s,
            "{} {:e} {:e} {:e} {:e} {:e} {:e}",
            id + 1,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z
        );
    }
    s
}

struct Deck {
    text: String,
    /// STL files for mesh walls: (file name, text).
    meshes: Vec<(String, String)>,
}

/// How each wall goes to LIGGGHTS.
enum LWall {
    /// `primitive ... xplane|yplane|zplane pos`.
    Plane { axis: usize, pos: f64 },
    /// `primitive ... x|y|zcylinder R c1 c2`.
    Cylinder { axis: usize, r: f64, c: (f64, f64) },
    /// `mesh/surface/stress` from an STL file.
    Mesh { file: String },
}

fn stl_text(name: &str, tris: &[[Vec3; 3]]) -> String {
    let mut s = format!("solid {name}\n");
    for t in tris {
        let n = (t[1] - t[0]).cross(&(t[2] - t[0])).normalize();
        let _ = writeln!(
            s,
            "  facet normal {:e} {:e} {:e}\n    outer loop",
            n.x, n.y, n.z
        );
        for v in t {
            let _ = writeln!(s, "      vertex {:e} {:e} {:e}", v.x, v.y, v.z);
        }
        s.push_str("    endloop\n  endfacet\n");
    }
    let _ = writeln!(s, "endsolid {name}");
    s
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

fn liggghts_deck(
    scene: &Scene,
    sim: &Simulation,
    steps: &[u64],
    (lo, hi): (Vec3, Vec3),
    probes: &[crate::output::probes::Probe],
    notes: &mut Vec<String>,
) -> Result<Deck, ExportError> {
    let peer = Peer::Liggghts;
    let o = sim.opts;
    let n_mat = sim.materials.len();
    let n_types = n_mat + sim.walls.len();
    let moving: Vec<bool> = (0..sim.walls.len())
        .map(|w| {
            (0..scene.file.stages.len())
                .any(|k| !matches!(scene.stage_motions(k)[w], Motion::Fixed))
        })
        .collect();
    let mut meshes = Vec::new();
    let mut lwalls = Vec::new();
    for (w, wall) in sim.walls.iter().enumerate() {
        let lw = match &wall.shape {
            Shape::Plane { point, normal } => {
                let Some(k) = axis_of(normal) else {
                    return refuse(peer, format!("wall \"{}\" is an oblique plane; only planes normal to x, y or z are exported", wall.name));
                };
                if moving[w] {
                    // A moving plane is a mesh quad spanning the box (nodes just inside).
                    let (a, b) = ((k + 1) % 3, (k + 2) % 3);
                    let shrink = 1e-6 * (hi - lo).norm();
                    let corner = |ua: f64, ub: f64| {
                        let mut v = *point;
                        v[a] = ua;
                        v[b] = ub;
                        v
                    };
                    let (a0, a1, b0, b1) = (
                        lo[a] + shrink,
                        hi[a] - shrink,
                        lo[b] + shrink,
                        hi[b] - shrink,
                    );
                    let q = [
                        corner(a0, b0),
                        corner(a1, b0),
                        corner(a1, b1),
                        corner(a0, b1),
                    ];
                    let file = format!("mesh_{}.stl", wall.name);
                    meshes.push((
                        file.clone(),
                        stl_text(&wall.name, &[[q[0], q[1], q[2]], [q[0], q[2], q[3]]]),
                    ));
                    LWall::Mesh { file }
                } else {
                    LWall::Plane {
                        axis: k,
                        pos: point[k],
                    }
                }
            }
            Shape::Cylinder {
                base,
                axis,
                radius,
                side,
                length,
            } => {
                let Some(k) = axis_of(axis) else {
                    return refuse(peer, format!("wall \"{}\" is a cylinder whose axis is not x, y or z (LIGGGHTS's primitive cylinders are axis-aligned)", wall.name));
                };
                if moving[w] {
                    return refuse(
                        peer,
                        format!(
                            "wall \"{}\": LIGGGHTS's primitive cylinders cannot move",
                            wall.name
                        ),
                    );
                }
                notes.push(format!(
                    "wall \"{}\": LIGGGHTS's primitive cylinder is infinite and two-sided; jamdem's has length {length} m and {} contact: the same while the spheres stay within its length",
                    wall.name,
                    if *side == CylinderSide::Inside { "inside" } else { "outside" }
                ));
                let (a, b) = ((k + 1) % 3, (k + 2) % 3);
                let (c1, c2) = if a < b {
                    (base[a], base[b])
                } else {
                    (base[b], base[a])
                };
                LWall::Cylinder {
                    axis: k,
                    r: *radius,
                    c: (c1, c2),
                }
            }
            Shape::Mesh {
                vertices,
                triangles,
                ..
            } => {
                let tris: Vec<[Vec3; 3]> = triangles
                    .iter()
                    .map(|t| t.map(|v| vertices[v as usize] + wall.offset))
                    .collect();
                let file = format!("mesh_{}.stl", wall.name);
                meshes.push((file.clone(), stl_text(&wall.name, &tris)));
                LWall::Mesh { file }
            }
        };
        lwalls.push(lw);
    }

    let mut d = header(
        scene,
        sim,
        notes,
        "LIGGGHTS-PUBLIC 3.8 deck",
        "liggghts",
        "OMP_NUM_THREADS=1 liggghts -in in.jamdem",
        "atom type",
    );
    d.push_str(
        "atom_style      granular\natom_modify     map array\nboundary        f f f\nnewton          off\ncommunicate     single vel yes\nunits           si\nhard_particles  yes\n",
    );
    if sim.materials.iter().any(|m| m.young < 5e6) {
        d.push_str("soft_particles  yes\n");
    }
    d.push_str("read_data       particles.data\n");
    let _ = writeln!(
        d,
        "neighbor        {:e} bin\nneigh_modify    delay 0",
        sim.verlet.skin
    );
    // Materials: types 1..M are jamdem's materials, M+1.. one per wall.
    let mut young = Vec::new();
    let mut poisson = Vec::new();
    for m in &sim.materials {
        young.push(m.young);
        poisson.push(m.poisson);
    }
    for w in &sim.walls {
        match w.material {
            WallMaterial::Rigid => {
                young.push(RIGID_YOUNG);
                poisson.push(RIGID_POISSON);
            }
            WallMaterial::Material(id) => {
                let m = &sim.materials[id.0 as usize];
                young.push(m.young);
                poisson.push(m.poisson);
            }
        }
    }
    let (mut rest, mut fric) = (vec![0.5; n_types * n_types], vec![0.5; n_types * n_types]);
    for a in 0..n_types {
        for b in 0..n_types {
            let c = match (a < n_mat, b < n_mat) {
                (true, true) => Some(*sim.pair(a, b)),
                (true, false) => Some(*sim.wall_pair(b - n_mat, a)),
                (false, true) => Some(*sim.wall_pair(a - n_mat, b)),
                (false, false) => None,
            };
            if let Some(c) = c {
                rest[a * n_types + b] = c.restitution;
                fric[a * n_types + b] = c.friction;
            }
        }
    }
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let _ = writeln!(
        d,
        "fix mat1 all property/global youngsModulus peratomtype {}\nfix mat2 all property/global poissonsRatio peratomtype {}\nfix mat3 all property/global coefficientRestitution peratomtypepair {n_types} {}\nfix mat4 all property/global coefficientFriction peratomtypepair {n_types} {}",
        list(&young),
        list(&poisson),
        list(&rest),
        list(&fric)
    );
    let mut model = String::from("model hertz tangential history");
    if !o.tension {
        model.push_str(" limitForce on");
    }
    if !o.tangential_damping {
        model.push_str(" tangential_damping off");
    }
    let _ = writeln!(d, "pair_style      gran {model}\npair_coeff      * *");
    let _ = writeln!(
        d,
        "variable        dt equal {:e}\ntimestep        ${{dt}}",
        sim.dt
    );
    let g = sim.gravity;
    if g.norm() > 0.0 {
        let u = g / g.norm();
        let _ = writeln!(
            d,
            "fix             grav all gravity {:e} vector {:e} {:e} {:e}",
            g.norm(),
            u.x,
            u.y,
            u.z
        );
    }
    d.push_str("fix             integr all nve/sphere\n");
    // Walls.
    let axis_name = ['x', 'y', 'z'];
    let mut mesh_ids = Vec::new();
    for (w, lw) in lwalls.iter().enumerate() {
        let t = n_mat + w + 1;
        match lw {
            LWall::Plane { axis, pos } => {
                let _ = writeln!(
                    d,
                    "fix             w{w} all wall/gran {model} primitive type {t} {}plane {pos:e} store_force yes",
                    axis_name[*axis]
                );
            }
            LWall::Cylinder { axis, r, c } => {
                let _ = writeln!(
                    d,
                    "fix             w{w} all wall/gran {model} primitive type {t} {}cylinder {r:e} {:e} {:e} store_force yes",
                    axis_name[*axis], c.0, c.1
                );
            }
            LWall::Mesh { file } => {
                let _ = writeln!(
                    d,
                    "fix             m{w} all mesh/surface/stress file {file} type {t}"
                );
                mesh_ids.push(format!("m{w}"));
            }
        }
    }
    if !mesh_ids.is_empty() {
        let _ = writeln!(
            d,
            "fix             wmesh all wall/gran {model} mesh n_meshes {} meshes {}",
            mesh_ids.len(),
            mesh_ids.join(" ")
        );
    }
    // Probes.
    let every = scene.file.output.probe_every.max(1);
    let mut cols = Vec::new();
    let mut computes = std::collections::BTreeSet::new();
    for pr in probes {
        let v = match &pr.target {
            crate::output::probes::Target::Particle(id) => {
                let a = id + 1;
                let q = pr.quantity.as_str();
                match q {
                    "x" | "y" | "z" | "vx" | "vy" | "vz" => format!("{q}[{a}]"),
                    "fx" | "fy" | "fz" => {
                        let k = (q.as_bytes()[1] - b'x') as usize;
                        format!("f{}[{a}]-mass[{a}]*({:e})", &q[1..], g[k])
                    }
                    _ => {
                        // Angular velocity: a one-atom group and a reduce over it.
                        if computes.insert(*id) {
                            let _ = writeln!(
                                d,
                                "group           g{id} id {a}\ncompute         om{id} g{id} property/atom omegax omegay omegaz\ncompute         omr{id} g{id} reduce sum c_om{id}[1] c_om{id}[2] c_om{id}[3]"
                            );
                        }
                        let k = (q.as_bytes()[1] - b'x') as usize + 1;
                        format!("c_omr{id}[{k}]")
                    }
                }
            }
            crate::output::probes::Target::Wall(w) => {
                let k = (pr.quantity.as_bytes()[1] - b'x') as usize;
                match (&lwalls[*w], pr.quantity.as_bytes()[0]) {
                    (LWall::Mesh { .. }, b'f') => format!("f_m{w}[{}]", k + 1),
                    (_, b'f') => {
                        if computes.insert(1_000_000 + *w) {
                            let _ = writeln!(
                                d,
                                "compute         wf{w} all reduce sum f_force_w{w}[1] f_force_w{w}[2] f_force_w{w}[3]"
                            );
                        }
                        format!("-c_wf{w}[{}]", k + 1)
                    }
                    // Displacement: redefined at every stage start below.
                    _ => format!("v_disp{w}_{k}"),
                }
            }
        };
        let _ = writeln!(d, "variable        {} equal {v}", pr.column);
        cols.push(pr.column.clone());
    }
    d.push_str("variable        st equal step\nvariable        t equal step*${dt}\n");
    // Displacement variables of walls, per stage.
    let mut offset = vec![Vec3::zeros(); sim.walls.len()];
    let mut step0 = 0u64;
    let has_probes = !cols.is_empty();
    let line: String = std::iter::once("${st},${t},${stage}".to_string())
        .chain(cols.iter().map(|c| format!("${{{c}}}")))
        .collect::<Vec<_>>()
        .join(",");
    let moves = |v: &Vec3| v.norm() != 0.0;
    for (g, seg) in segments(scene, sim.dt, steps).iter().enumerate() {
        let name = &scene.file.stages[seg.stage].name;
        let _ = writeln!(d, "\n# stage {}: {name} ({} steps)", seg.stage, seg.steps);
        let _ = writeln!(d, "variable        stage string {name}");
        for (w, v) in seg.velocity.iter().enumerate() {
            for c in 0..3 {
                let _ = writeln!(
                    d,
                    "variable        disp{w}_{c} equal {:e}+({:e})*(step-{step0})*${{dt}}",
                    offset[w][c], v[c]
                );
            }
            if matches!(lwalls[w], LWall::Mesh { .. }) && moves(v) {
                let _ = writeln!(
                    d,
                    "fix             mv{w} all move/mesh mesh m{w} linear {:e} {:e} {:e}",
                    v.x, v.y, v.z
                );
            }
        }
        if g == 0 && has_probes {
            let _ = writeln!(
                d,
                "fix             probes all print {every} \"{line}\" file probes.csv screen no title \"step,time_s,stage,{}\"",
                cols.join(",")
            );
        }
        let _ = writeln!(
            d,
            "thermo          {}\nthermo_style    custom step atoms ke\nrun             {}",
            seg.steps.clamp(1, 10000),
            seg.steps
        );
        for (w, v) in seg.velocity.iter().enumerate() {
            offset[w] += v * (seg.steps as f64 * sim.dt);
            if matches!(lwalls[w], LWall::Mesh { .. }) && moves(v) {
                let _ = writeln!(d, "unfix           mv{w}");
            }
        }
        step0 += seg.steps;
    }
    d.push_str(
        "\n# final state (jamdem reads it)\ndump            fin all custom 1 final.dump id type radius x y z vx vy vz omegax omegay omegaz\ndump_modify     fin sort id format \"%d %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\"\nrun             0\nundump          fin\n",
    );
    Ok(Deck { text: d, meshes })
}

fn yade_script(
    scene: &Scene,
    sim: &Simulation,
    steps: &[u64],
    probes: &[crate::output::probes::Probe],
    notes: &mut Vec<String>,
) -> Result<String, ExportError> {
    let peer = Peer::Yade;
    let n_mat = sim.materials.len();
    let mut walls = Vec::new();
    for wall in &sim.walls {
        match &wall.shape {
            Shape::Plane { point, normal } => {
                let Some(k) = axis_of(normal) else {
                    return refuse(
                        peer,
                        format!(
                            "wall \"{}\" is an oblique plane; YADE's Wall is normal to x, y or z",
                            wall.name
                        ),
                    );
                };
                walls.push((point[k], k));
            }
            Shape::Cylinder { .. } => {
                return refuse(peer, format!("wall \"{}\" is a cylinder: YADE has no analytic cylinder wall (facets would move the surface by their sagitta)", wall.name));
            }
            Shape::Mesh { .. } => {
                return refuse(peer, format!("wall \"{}\" is a mesh: YADE facets use another contact geometry (R* = 2r/3); not exported", wall.name));
            }
        }
    }
    let mut s = header(
        scene,
        sim,
        notes,
        "YADE 2023.02a script",
        "yade",
        "yade -j1 -n -x run.py",
        "material",
    );
    s.push_str("import math\n\n");
    let _ = writeln!(s, "DT = {:e}", sim.dt);
    let _ = writeln!(s, "SKIN = {:e}", sim.verlet.skin);
    let g = sim.gravity;
    let _ = writeln!(s, "GRAVITY = ({:e}, {:e}, {:e})", g.x, g.y, g.z);
    s.push_str("# materials: jamdem's, then one per wall\nmats = []\n");
    for m in &sim.materials {
        let _ = writeln!(
            s,
            "mats.append(O.materials.append(FrictMat(young={:e}, poisson={:e}, density={:e}, frictionAngle=math.atan({:e}), label='{}')))",
            m.young, m.poisson, m.density, m.friction, m.name
        );
    }
    for wall in &sim.walls {
        let (e, nu) = match wall.material {
            WallMaterial::Rigid => (RIGID_YOUNG, RIGID_POISSON),
            WallMaterial::Material(id) => {
                let m = &sim.materials[id.0 as usize];
                (m.young, m.poisson)
            }
        };
        let _ = writeln!(
            s,
            "mats.append(O.materials.append(FrictMat(young={e:e}, poisson={nu:e}, density=1000.0, frictionAngle=0.5, label='wall_{}')))",
            wall.name
        );
    }
    // Pair coefficients: every sphere–sphere and sphere–wall pair, explicitly.
    let mut en = Vec::new();
    let mut mu = Vec::new();
    for a in 0..n_mat {
        for b in a..n_mat {
            let c = sim.pair(a, b);
            en.push(format!("(mats[{a}], mats[{b}], {:e})", c.restitution));
            mu.push(format!(
                "(mats[{a}], mats[{b}], math.atan({:e}))",
                c.friction
            ));
        }
        for w in 0..sim.walls.len() {
            let c = sim.wall_pair(w, a);
            en.push(format!(
                "(mats[{a}], mats[{}], {:e})",
                n_mat + w,
                c.restitution
            ));
            mu.push(format!(
                "(mats[{a}], mats[{}], math.atan({:e}))",
                n_mat + w,
                c.friction
            ));
        }
    }
    let elastic = (0..n_mat).all(|a| {
        (0..n_mat).all(|b| sim.pair(a, b).restitution >= 1.0)
            && (0..sim.walls.len()).all(|w| sim.wall_pair(w, a).restitution >= 1.0)
    });
    let _ = writeln!(s, "EN = MatchMaker(matches=[{}])", en.join(", "));
    let _ = writeln!(s, "MU = MatchMaker(matches=[{}])", mu.join(", "));
    if elastic {
        s.push_str("# every restitution is 1: no damping at all (en omitted)\nip2 = Ip2_FrictMat_FrictMat_MindlinPhys(frictAngle=MU)\n");
    } else {
        s.push_str("ip2 = Ip2_FrictMat_FrictMat_MindlinPhys(en=EN, es=EN, frictAngle=MU)\n");
    }
    s.push_str(
        "\n# spheres, in jamdem id order (YADE body id = jamdem id)\nfor line in open('particles.csv').read().split('\\n')[1:]:\n    if not line.strip():\n        continue\n    c = line.split(',')\n    i = O.bodies.append(sphere((float(c[1]), float(c[2]), float(c[3])), float(c[10]), material=mats[int(c[11])]))\n    assert i == int(c[0])\n    O.bodies[i].state.vel = Vector3(float(c[4]), float(c[5]), float(c[6]))\n    O.bodies[i].state.angVel = Vector3(float(c[7]), float(c[8]), float(c[9]))\nNSPH = len(O.bodies)\n\n# walls (infinite planes, both sides)\nWALLS = []\n",
    );
    for (w, (pos, k)) in walls.iter().enumerate() {
        let _ = writeln!(
            s,
            "WALLS.append(O.bodies.append(utils.wall({pos:e}, axis={k}, sense=0, material=mats[{}])))",
            n_mat + w
        );
    }
    s.push_str("W0 = [Vector3(O.bodies[w].state.pos) for w in WALLS]\n");
    s.push_str(
        "\nO.engines = [\n    ForceResetter(),\n    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()], verletDist=SKIN),\n    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()], [ip2], [Law2_ScGeom_MindlinPhys_Mindlin()]),\n    PyRunner(iterPeriod=EVERY, command='rec()', initRun=True),\n    NewtonIntegrator(damping=0.0, gravity=GRAVITY),\n]\nO.dt = DT\n",
    );
    // Probes.
    let mut cols = Vec::new();
    let mut vals = Vec::new();
    for pr in probes {
        let q = pr.quantity.as_str();
        let k = (q.as_bytes()[q.len() - 1] - b'x') as usize;
        let v = match &pr.target {
            crate::output::probes::Target::Particle(id) => match q.as_bytes()[0] {
                b'v' => format!("O.bodies[{id}].state.vel[{k}]"),
                b'w' => format!("O.bodies[{id}].state.angVel[{k}]"),
                b'f' => format!("O.forces.f({id})[{k}]"),
                _ => format!("O.bodies[{id}].state.pos[{k}]"),
            },
            crate::output::probes::Target::Wall(w) => match q.as_bytes()[0] {
                b'f' => format!("O.forces.f(WALLS[{w}])[{k}]"),
                _ => format!("(O.bodies[WALLS[{w}]].state.pos[{k}] - W0[{w}][{k}])"),
            },
        };
        cols.push(pr.column.clone());
        vals.push(v);
    }
    let _ = writeln!(
        s,
        "\nEVERY = {}\nstage = ''\nprobes = open('probes.csv', 'w')\nprobes.write('step,time_s,stage{}\\n')\ndef rec():\n    vals = [{}]\n    probes.write('%d,%.17g,%s' % (O.iter, O.time, stage) + ''.join(',%.17g' % v for v in vals) + '\\n')",
        scene.file.output.probe_every.max(1),
        cols.iter().map(|c| format!(",{c}")).collect::<String>(),
        vals.join(", ")
    );
    // Fix the PyRunner period now that EVERY exists (engines were built above).
    s = s.replace(
        "PyRunner(iterPeriod=EVERY,",
        &format!(
            "PyRunner(iterPeriod={},",
            scene.file.output.probe_every.max(1)
        ),
    );
    s.push_str("\n# stages\n");
    for seg in segments(scene, sim.dt, steps) {
        let _ = writeln!(s, "stage = '{}'", scene.file.stages[seg.stage].name);
        for (w, v) in seg.velocity.iter().enumerate() {
            let _ = writeln!(
                s,
                "O.bodies[WALLS[{w}]].state.vel = Vector3({:e}, {:e}, {:e})",
                v.x, v.y, v.z
            );
        }
        let _ = writeln!(s, "O.run({}, True)", seg.steps);
    }
    s.push_str(
        "probes.close()\n\n# final state, jamdem's final.csv columns\nwith open('final.csv', 'w') as f:\n    f.write('id,x,y,z,vx,vy,vz,wx,wy,wz,radius,material\\n')\n    for i in range(NSPH):\n        b = O.bodies[i]\n        x, v, w = b.state.pos, b.state.vel, b.state.angVel\n        f.write('%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d\\n' % (i, x[0], x[1], x[2], v[0], v[1], v[2], w[0], w[1], w[2], b.shape.radius, mats.index(b.material.id)))\n",
    );
    Ok(s)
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
