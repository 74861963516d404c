//! The YADE 2023.02a export: the particles as `particles.csv` (jamdem's `final.csv`
//! columns) and the script `run.py` that reads them, sets the materials, walls, engines,
//! probes and stages, and writes `probes.csv` and `final.csv`.

use super::{axis_of, header, refuse, segments, ExportError, Peer, RIGID_POISSON, RIGID_YOUNG};
use crate::engine::simulation::Simulation;
use crate::engine::walls::{Shape, WallMaterial};
use crate::output::probes::{Probe, Target};
use crate::scene::Scene;
use std::fmt::Write as _;

/// The particles in id order, as jamdem's `final.csv` columns (the YADE script reads it).
pub(super) fn particles_csv(sim: &Simulation) -> String {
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

/// The script `run.py`: header, materials and pair coefficients, spheres and walls,
/// engines, the probe recorder, one run per segment, and the final state.
pub(super) fn yade_script(
    scene: &Scene,
    sim: &Simulation,
    steps: &[u64],
    probes: &[Probe],
    notes: &mut Vec<String>,
) -> Result<String, ExportError> {
    let n_mat = sim.model.materials.len();
    let walls = yade_walls(sim)?;
    if !sim.prescribed().is_empty() {
        notes.push(format!(
            "{} prescribed sphere(s) get blockedDOFs = 'xyzXYZ': they keep their velocity and spin",
            sim.prescribed().len()
        ));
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
    let _ = writeln!(s, "DT = {:e}", sim.settings.dt);
    let _ = writeln!(s, "SKIN = {:e}", sim.contacts.lists.verlet.skin);
    let g = sim.settings.gravity;
    let _ = writeln!(s, "GRAVITY = ({:e}, {:e}, {:e})", g.x, g.y, g.z);
    materials(&mut s, sim);
    s.push_str(
        "\n# spheres, in jamdem id order (YADE body id = jamdem id)\nfor line in open('particles.csv').read().split('\\n')[1:]:\n    if not line.strip():\n        continue\n    c = line.split(',')\n    i = O.bodies.append(sphere((float(c[1]), float(c[2]), float(c[3])), float(c[10]), material=mats[int(c[11])]))\n    assert i == int(c[0])\n    O.bodies[i].state.vel = Vector3(float(c[4]), float(c[5]), float(c[6]))\n    O.bodies[i].state.angVel = Vector3(float(c[7]), float(c[8]), float(c[9]))\nNSPH = len(O.bodies)\n",
    );
    if !sim.prescribed().is_empty() {
        // Blocked degrees of freedom keep their velocity and spin (NewtonIntegrator).
        let ids: Vec<String> = sim.prescribed().iter().map(|i| i.0.to_string()).collect();
        let _ = writeln!(
            s,
            "# prescribed spheres keep their velocity and spin\nfor i in [{}]:\n    O.bodies[i].state.blockedDOFs = 'xyzXYZ'",
            ids.join(", ")
        );
    }
    s.push_str("\n# walls (infinite planes, both sides)\nWALLS = []\n");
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
    probe_recorder(&mut s, scene, probes);
    // Fix the PyRunner period now that EVERY exists (engines were built above).
    s = s.replace(
        "PyRunner(iterPeriod=EVERY,",
        &format!(
            "PyRunner(iterPeriod={},",
            scene.file.output.probe_every.max(1)
        ),
    );
    s.push_str("\n# stages\n");
    for seg in segments(scene, sim.settings.dt, steps) {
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
        "probes.close()\n\n# final state, jamdem's final.csv columns\nwith open('final.csv', 'w') as f:\n    f.write('id,x,y,z,vx,vy,vz,wx,wy,wz,radius,material\\n')\n    for i in range(NSPH):\n        b = O.bodies[i]\n        x, v, w = b.state.pos, b.state.vel, b.state.angVel\n        f.write('%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d\\n' % (i, x[0], x[1], x[2], v[0], v[1], v[2], w[0], w[1], w[2], b.shape.radius, mats.index(b.material.id)))\n\n# final sphere-sphere contacts: ids and the force on the first (Law2 puts -(Fn + Fs) on id1)\nwith open('contacts.csv', 'w') as f:\n    f.write('id1,id2,fx,fy,fz\\n')\n    for I in O.interactions:\n        if not I.isReal or I.id1 >= NSPH or I.id2 >= NSPH or I.geom.penetrationDepth <= 0:\n            continue\n        F = -(I.phys.normalForce + I.phys.shearForce)\n        f.write('%d,%d,%.17g,%.17g,%.17g\\n' % (I.id1, I.id2, F[0], F[1], F[2]))\n",
    );
    Ok(s)
}

/// Each wall as YADE's `utils.wall` takes it: (position along the axis \[m\], axis).
/// Oblique planes, cylinders and meshes are refused.
fn yade_walls(sim: &Simulation) -> Result<Vec<(f64, usize)>, ExportError> {
    let peer = Peer::Yade;
    let mut walls = Vec::new();
    for wall in &sim.model.walls {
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
    Ok(walls)
}

/// The materials (jamdem's, then one per wall), every pair's restitution and friction in
/// `MatchMaker`s, and the `Ip2` functor that uses them.
fn materials(s: &mut String, sim: &Simulation) {
    let n_mat = sim.model.materials.len();
    s.push_str("# materials: jamdem's, then one per wall\nmats = []\n");
    for m in &sim.model.materials {
        let _ = writeln!(
            s,
            "mats.append(O.materials.append(FrictMat(young={:e}, poisson={:e}, density={:e}, frictionAngle=math.atan({:e}), label='{}')))",
            m.young, m.poisson, m.density, m.friction, m.name
        );
    }
    for wall in &sim.model.walls {
        let (e, nu) = match wall.material {
            WallMaterial::Rigid => (RIGID_YOUNG, RIGID_POISSON),
            WallMaterial::Material(id) => {
                let m = &sim.model.materials[id.0 as usize];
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
        for w in 0..sim.model.walls.len() {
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
            && (0..sim.model.walls.len()).all(|w| sim.wall_pair(w, a).restitution >= 1.0)
    });
    let _ = writeln!(s, "EN = MatchMaker(matches=[{}])", en.join(", "));
    let _ = writeln!(s, "MU = MatchMaker(matches=[{}])", mu.join(", "));
    if elastic {
        s.push_str("# every restitution is 1: no damping at all (en omitted)\nip2 = Ip2_FrictMat_FrictMat_MindlinPhys(frictAngle=MU)\n");
    } else {
        s.push_str("ip2 = Ip2_FrictMat_FrictMat_MindlinPhys(en=EN, es=EN, frictAngle=MU)\n");
    }
}

/// The probes: `EVERY`, the `stage` name, `probes.csv` and the `rec()` function that
/// writes one row of it.
fn probe_recorder(s: &mut String, scene: &Scene, probes: &[Probe]) {
    let mut cols = Vec::new();
    let mut vals = Vec::new();
    for pr in probes {
        let q = pr.quantity.as_str();
        let k = (q.as_bytes()[q.len() - 1] - b'x') as usize;
        let v = match &pr.target {
            Target::Particle(id) => match q.as_bytes()[0] {
                b'v' => format!("O.bodies[{id}].state.vel[{k}]"),
                b'w' => format!("O.bodies[{id}].state.angVel[{k}]"),
                b'f' => format!("O.forces.f({id})[{k}]"),
                b't' => format!("O.forces.t({id})[{k}]"),
                _ => format!("O.bodies[{id}].state.pos[{k}]"),
            },
            Target::Wall(w) => match q.as_bytes()[0] {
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
}
