//! The LIGGGHTS-PUBLIC 3.8 export: the data file (`particles.data`), the input deck
//! (`in.jamdem`), STL files for mesh walls, and the reader of the deck's final dump.

use super::{axis_of, header, refuse, segments, ExportError, Peer, RIGID_POISSON, RIGID_YOUNG};
use crate::engine::simulation::Simulation;
use crate::engine::walls::{CylinderSide, Motion, Shape, WallMaterial};
use crate::output::probes::{Probe, Target};
use crate::output::table::Table;
use crate::scene::Scene;
use crate::Vec3;
use std::fmt::Write as _;
use std::fs;
use std::path::Path;

/// Axis-aligned box holding every particle over the whole run (speed bound × time) and
/// every plane and cylinder, with a margin \[m\].
pub(super) fn domain(sim: &Simulation, total_time: f64) -> (Vec3, Vec3) {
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
    let g = sim.settings.gravity.norm();
    let travel = vmax * total_time + 0.5 * g * total_time * total_time;
    let m = Vec3::repeat(2.0 * rmax + travel);
    let (mut lo, mut hi) = (lo - m, hi + m);
    for w in &sim.model.walls {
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

/// Simulated time of the whole run at `sim`'s step \[s\].
pub(super) fn total_time(sim: &Simulation, steps: &[u64]) -> f64 {
    steps.iter().sum::<u64>() as f64 * sim.settings.dt
}

/// The data file `particles.data`: the box, one atom per particle in id order (type,
/// diameter, density, position) and their velocities and spins.
pub(super) fn liggghts_data(scene: &Scene, sim: &Simulation, (lo, hi): (Vec3, Vec3)) -> String {
    let p = &sim.particles;
    let n_types = sim.model.materials.len() + sim.model.walls.len();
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
        let rho = sim.model.materials[m].density;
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

/// A LIGGGHTS deck and the files it reads besides the data file.
pub(super) struct Deck {
    /// The input deck `in.jamdem`.
    pub(super) text: String,
    /// STL files for mesh walls.
    pub(super) meshes: Meshes,
}

/// STL files of mesh walls: (file name, text).
type Meshes = Vec<(String, String)>;

/// How each wall goes to LIGGGHTS.
enum LWall {
    /// `primitive ... xplane|yplane|zplane pos`.
    Plane { axis: usize, pos: f64 },
    /// `primitive ... x|y|zcylinder R c1 c2`.
    Cylinder { axis: usize, r: f64, c: (f64, f64) },
    /// `mesh/surface/stress` from an STL file.
    Mesh { file: String },
}

/// An ASCII STL solid `name` of the triangles `tris` (vertices in metres).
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

/// The deck `in.jamdem`: the converted walls, then the header, settings and materials,
/// the wall fixes, the probe variables and one run per segment, and the final dump.
pub(super) fn liggghts_deck(
    scene: &Scene,
    sim: &Simulation,
    steps: &[u64],
    bounds: (Vec3, Vec3),
    probes: &[Probe],
    notes: &mut Vec<String>,
) -> Result<Deck, ExportError> {
    let (lwalls, meshes) = lwalls(scene, sim, bounds, notes)?;
    if sim.settings.opts.rolling {
        notes.push(ROLLING_NOTE.to_string());
    }
    if !sim.prescribed().is_empty() {
        notes.push(format!(
            "{} prescribed sphere(s) are left out of `fix nve/sphere`: they keep their velocity and spin",
            sim.prescribed().len()
        ));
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
    let model = gran_model(sim);
    settings(&mut d, sim, &model);
    wall_fixes(&mut d, sim, &lwalls, &model);
    let cols = probe_variables(&mut d, sim, probes, &lwalls);
    stage_runs(&mut d, scene, sim, steps, &lwalls, &cols);
    d.push_str(
        "\n# final state and sphere–sphere contacts: ids, force on the first (jamdem reads them)\ndump            fin all custom 1 final.dump id type radius x y z vx vy vz omegax omegay omegaz\ndump_modify     fin sort id format \"%d %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\"\ndump            con all local 1 contacts.dump c_cpgl[1] c_cpgl[2] c_cpgl[4] c_cpgl[5] c_cpgl[6]\ndump_modify     con format \"%.17g %.17g %.17g %.17g %.17g\"\nrun             0\nundump          fin\nundump          con\n",
    );
    Ok(Deck { text: d, meshes })
}

/// How each wall goes to LIGGGHTS, and the STL files of those that become meshes: a
/// moving plane becomes a quad spanning the box `(lo, hi)`. Oblique planes, oblique or
/// moving cylinders are refused.
fn lwalls(
    scene: &Scene,
    sim: &Simulation,
    (lo, hi): (Vec3, Vec3),
    notes: &mut Vec<String>,
) -> Result<(Vec<LWall>, Meshes), ExportError> {
    let peer = Peer::Liggghts;
    let moving: Vec<bool> = (0..sim.model.walls.len())
        .map(|w| {
            (0..scene.file.stages.len())
                .any(|k| !matches!(scene.stage_motions(k)[w], Motion::Fixed))
        })
        .collect();
    let mut meshes = Vec::new();
    let mut lwalls = Vec::new();
    for (w, wall) in sim.model.walls.iter().enumerate() {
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
    Ok((lwalls, meshes))
}

/// What the deck's rolling resistance is, and how jamdem reproduces it (a note of the deck
/// and of the export report).
const ROLLING_NOTE: &str = "rolling resistance: LIGGGHTS `rolling_friction epsd2` \
(torsionTorque off), k_r = k_t R*² with the Hertz-Mindlin k_t = 8 G* a, cap μ_r R* |F_n| \
(total normal force), R* = R_i R_j/(R_i + R_j) for a pair and r at a wall, rolled by the \
relative spin less its twist (ω_i − ω_j for a pair, ω_i (r − δ/2)/(r − δ) at a wall), \
torque kept unrotated in the global frame, M on i and −M on j, no rolling dashpot; jamdem \
runs it with contact.rolling_stiffness = \"epsd2\", rolling_history = \"unrotated\" and \
wall_geometry = \"liggghts\" (its default is k_r = 2.25 k_n μ_r² R*², rotated); \
coefficientRollingFriction per type pair is jamdem's pair table (the mean of the two \
materials unless [[interactions]] sets it; a rigid wall takes the sphere's)";

/// The `model …` keywords of the granular pair style and wall fixes.
fn gran_model(sim: &Simulation) -> String {
    let o = sim.settings.opts;
    let mut model = String::from("model hertz tangential history");
    if o.rolling {
        model.push_str(" rolling_friction epsd2");
    }
    if !o.tension {
        model.push_str(" limitForce on");
    }
    if !o.tangential_damping {
        model.push_str(" tangential_damping off");
    }
    model
}

/// The deck's settings after the header: atom style and units, the data file, the
/// neighbour list, materials, the pair style with `model`, the time step, gravity and the
/// integrator.
fn settings(d: &mut String, sim: &Simulation, model: &str) {
    d.push_str(
        "atom_style      granular\natom_modify     map array\nboundary        f f f\nnewton          off\ncommunicate     single vel yes\nunits           si\nhard_particles  yes\n",
    );
    if sim.model.materials.iter().any(|m| m.young < 5e6) {
        d.push_str("soft_particles  yes\n");
    }
    d.push_str("read_data       particles.data\n");
    let _ = writeln!(
        d,
        "neighbor        {:e} bin\nneigh_modify    delay 0",
        sim.contacts.lists.verlet.skin
    );
    materials(d, sim);
    // The final sphere–sphere contacts are dumped from this compute (defined before the
    // first run, as LIGGGHTS requires).
    let _ = writeln!(
        d,
        "pair_style      gran {model}\npair_coeff      * *\ncompute         cpgl all pair/gran/local id force"
    );
    let _ = writeln!(
        d,
        "variable        dt equal {:e}\ntimestep        ${{dt}}",
        sim.settings.dt
    );
    let g = sim.settings.gravity;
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
    if sim.prescribed().is_empty() {
        d.push_str("fix             integr all nve/sphere\n");
    } else {
        // Prescribed spheres are left out of the integrator: they keep their velocity and
        // spin, while their contacts still load them (and their partners).
        let ids: Vec<String> = sim
            .prescribed()
            .iter()
            .map(|i| (i.0 + 1).to_string())
            .collect();
        let _ = writeln!(
            d,
            "group           prescribed id {}\ngroup           free subtract all prescribed\nfix             integr free nve/sphere",
            ids.join(" ")
        );
    }
}

/// The `property/global` fixes of Young's moduli, Poisson ratios, restitutions and
/// frictions (and rolling frictions with rolling resistance on): types 1..M are jamdem's
/// materials, M+1.. one per wall.
fn materials(d: &mut String, sim: &Simulation) {
    let n_mat = sim.model.materials.len();
    let n_types = n_mat + sim.model.walls.len();
    let mut young = Vec::new();
    let mut poisson = Vec::new();
    for m in &sim.model.materials {
        young.push(m.young);
        poisson.push(m.poisson);
    }
    for w in &sim.model.walls {
        match w.material {
            WallMaterial::Rigid => {
                young.push(RIGID_YOUNG);
                poisson.push(RIGID_POISSON);
            }
            WallMaterial::Material(id) => {
                let m = &sim.model.materials[id.0 as usize];
                young.push(m.young);
                poisson.push(m.poisson);
            }
        }
    }
    let (mut rest, mut fric) = (vec![0.5; n_types * n_types], vec![0.5; n_types * n_types]);
    let mut roll = vec![0.0; n_types * n_types];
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
                roll[a * n_types + b] = c.rolling_friction;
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
    if sim.settings.opts.rolling {
        let _ = writeln!(
            d,
            "fix mat5 all property/global coefficientRollingFriction peratomtypepair {n_types} {}",
            list(&roll)
        );
    }
}

/// One `wall/gran` fix per primitive wall, the `mesh/surface/stress` fixes and the one
/// `wall/gran … mesh` fix over them.
fn wall_fixes(d: &mut String, sim: &Simulation, lwalls: &[LWall], model: &str) {
    let n_mat = sim.model.materials.len();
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
}

/// One `variable` per probe, named by its column (with the computes some need), and the
/// step and time variables; returns the probe columns.
fn probe_variables(
    d: &mut String,
    sim: &Simulation,
    probes: &[Probe],
    lwalls: &[LWall],
) -> Vec<String> {
    let g = sim.settings.gravity;
    let mut cols = Vec::new();
    let mut computes = std::collections::BTreeSet::new();
    for pr in probes {
        let v = match &pr.target {
            Target::Particle(id) => {
                let a = id + 1;
                let q = pr.quantity.as_str();
                match q {
                    "x" | "y" | "z" | "vx" | "vy" | "vz" => format!("{q}[{a}]"),
                    "fx" | "fy" | "fz" => {
                        let k = (q.as_bytes()[1] - b'x') as usize;
                        format!("f{}[{a}]-mass[{a}]*({:e})", &q[1..], g[k])
                    }
                    _ => {
                        // Angular velocity or torque: a per-atom property of a one-atom
                        // group, reduced over it.
                        let (name, props) = if q.starts_with('w') {
                            ("om", "omegax omegay omegaz")
                        } else {
                            ("tq", "tqx tqy tqz")
                        };
                        if computes.insert(format!("g{id}")) {
                            let _ = writeln!(d, "group           g{id} id {a}");
                        }
                        if computes.insert(format!("{name}{id}")) {
                            let _ = writeln!(
                                d,
                                "compute         {name}{id} g{id} property/atom {props}\ncompute         {name}r{id} g{id} reduce sum c_{name}{id}[1] c_{name}{id}[2] c_{name}{id}[3]"
                            );
                        }
                        let k = (q.as_bytes()[1] - b'x') as usize + 1;
                        format!("c_{name}r{id}[{k}]")
                    }
                }
            }
            Target::Wall(w) => {
                let k = (pr.quantity.as_bytes()[1] - b'x') as usize;
                match (&lwalls[*w], pr.quantity.as_bytes()[0]) {
                    (LWall::Mesh { .. }, b'f') => format!("f_m{w}[{}]", k + 1),
                    (_, b'f') => {
                        if computes.insert(format!("wf{w}")) {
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
    cols
}

/// One `run` per segment, with the wall displacement variables of that segment, the mesh
/// motions, and (before the first) the fix that prints `probes.csv`.
fn stage_runs(
    d: &mut String,
    scene: &Scene,
    sim: &Simulation,
    steps: &[u64],
    lwalls: &[LWall],
    cols: &[String],
) {
    let every = scene.file.output.probe_every.max(1);
    // Displacement variables of walls, per stage.
    let mut offset = vec![Vec3::zeros(); sim.model.walls.len()];
    let mut step0 = 0u64;
    let has_probes = !cols.is_empty();
    let line: String = std::iter::once("${st},${t},${stage}".to_string())
        .chain(cols.iter().map(|c| format!("${{{c}}}")))
        .collect::<Vec<_>>()
        .join(",");
    let moves = |v: &Vec3| v.norm() != 0.0;
    for (g, seg) in segments(scene, sim.settings.dt, steps).iter().enumerate() {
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
            offset[w] += v * (seg.steps as f64 * sim.settings.dt);
            if matches!(lwalls[w], LWall::Mesh { .. }) && moves(v) {
                let _ = writeln!(d, "unfix           mv{w}");
            }
        }
        step0 += seg.steps;
    }
}

/// The sphere–sphere contacts of LIGGGHTS's `contacts.dump` (`compute pair/gran/local id
/// force` at the final state): ids from 0, as jamdem's, and the force on the first.
pub(super) fn liggghts_contacts(dir: &Path) -> Result<Vec<(usize, usize, Vec3)>, String> {
    let p = dir.join("contacts.dump");
    let text = fs::read_to_string(&p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
    let mut out = Vec::new();
    let mut body = false;
    for l in text.lines() {
        if l.starts_with("ITEM: ENTRIES") {
            body = true;
            continue;
        }
        if !body || l.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = l
            .split_whitespace()
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("{}: bad line {l:?}", p.display()))?;
        if v.len() != 5 || v[0] < 1.0 || v[1] < 1.0 {
            return Err(format!("{}: bad line {l:?}", p.display()));
        }
        out.push((
            v[0] as usize - 1,
            v[1] as usize - 1,
            Vec3::new(v[2], v[3], v[4]),
        ));
    }
    if !body {
        return Err(format!("{}: no ITEM: ENTRIES section", p.display()));
    }
    Ok(out)
}

/// Turn LIGGGHTS's `final.dump` into jamdem's `final.csv` columns (ids and materials from
/// 0, as jamdem's).
pub(super) fn liggghts_final(dir: &Path) -> Result<Table, String> {
    let p = dir.join("final.dump");
    let text = fs::read_to_string(&p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
    let mut lines = text.lines();
    let mut cols: Vec<String> = Vec::new();
    for l in lines.by_ref() {
        if let Some(rest) = l.strip_prefix("ITEM: ATOMS") {
            cols = rest.split_whitespace().map(String::from).collect();
            break;
        }
    }
    let idx = |n: &str| cols.iter().position(|c| c == n);
    let want = [
        "id", "x", "y", "z", "vx", "vy", "vz", "omegax", "omegay", "omegaz", "radius", "type",
    ];
    let k: Vec<usize> = want
        .iter()
        .map(|w| idx(w).ok_or(format!("final.dump lacks column {w}")))
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for l in lines {
        let f: Vec<&str> = l.split_whitespace().collect();
        if f.len() < cols.len() {
            continue;
        }
        let mut r: Vec<String> = k.iter().map(|&c| f[c].to_string()).collect();
        // LIGGGHTS counts atoms and types from 1.
        for c in [0, 11] {
            let v: i64 = r[c].parse().map_err(|_| "bad id or type in final.dump")?;
            r[c] = (v - 1).to_string();
        }
        rows.push(r);
    }
    Ok(Table {
        header: [
            "id", "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "radius", "material",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    })
}
