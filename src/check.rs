//! Derived quantities of a scene, printed by `jamdem check`.

use crate::engine::simulation::Simulation;
use crate::scene::{format_bytes, Memory, Scene, StepChoice};
use std::fmt::Write;

use crate::engine::contact::hertz_mindlin::hertz_impact;

/// The text `jamdem check` prints.
pub fn derived(scene: &Scene, sim: &Simulation, choice: &StepChoice) -> String {
    let p = &sim.particles;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "scene {} (\"{}\") is valid",
        scene.path.display(),
        scene.name()
    );
    let _ = writeln!(
        s,
        "particles: {}  walls: {}  stages: {}",
        p.len(),
        sim.model.walls.len(),
        scene.file.stages.len()
    );
    let _ = writeln!(s, "{}", memory(scene));
    for (m, mat) in sim.model.materials.iter().enumerate() {
        let idx: Vec<usize> = (0..p.len())
            .filter(|&i| p.material[i].0 as usize == m)
            .collect();
        if idx.is_empty() {
            let _ = writeln!(
                s,
                "material {:<10} E {:.3e} Pa  ν {}  ρ {} kg/m³  (no particles)",
                mat.name, mat.young, mat.poisson, mat.density
            );
            continue;
        }
        let mass: f64 = idx.iter().map(|&i| p.mass[i]).sum();
        let (rmin, rmax) = idx.iter().fold((f64::INFINITY, 0.0f64), |a, &i| {
            (a.0.min(p.radius[i]), a.1.max(p.radius[i]))
        });
        let _ = writeln!(
            s,
            "material {:<10} {} particles, total mass {:.4e} kg, mean {:.4e} kg, radius {:.4e}–{:.4e} m, Rayleigh {:.4e} s",
            mat.name,
            idx.len(),
            mass,
            mass / idx.len() as f64,
            rmin,
            rmax,
            mat.rayleigh_time(rmin)
        );
        let c = sim.pair(m, m);
        let rmean = idx.iter().map(|&i| p.radius[i]).sum::<f64>() / idx.len() as f64;
        let mmean = mass / idx.len() as f64;
        let (d, f, t) = hertz_impact(c.e_star, 0.5 * rmean, 0.5 * mmean, 1.0);
        let _ = writeln!(
            s,
            "  {0}–{0}: E* {1:.4e} Pa, G* {2:.4e} Pa, μ {3}; Hertz head-on at 1 m/s (mean sphere): δ_max {4:.4e} m, F_max {5:.4e} N, t_c {6:.4e} s = {7:.1} steps",
            mat.name, c.e_star, c.g_star, c.friction, d, f, t, t / sim.settings.dt
        );
    }
    let _ = writeln!(s, "time step {:.6e} s: {}", choice.dt, choice.reason);
    let _ = writeln!(s, "neighbour skin {:.4e} m", sim.contacts.lists.verlet.skin);
    if sim.radius_scale() != 1.0 {
        let _ = writeln!(
            s,
            "grains inserted at {} of their radius (masses and time step are those of the full size); stages with radius_scale grow them",
            sim.radius_scale()
        );
    }
    let _ = writeln!(s, "{}", initial_overlaps(sim));
    for (k, st) in scene.file.stages.iter().enumerate() {
        let end = if let Some(d) = st.duration {
            format!("duration {d:e} s = {} steps", (d / sim.settings.dt).round())
        } else if let Some(d) = scene.stage_drive_time(k).filter(|_| st.steps.is_none()) {
            format!(
                "the triangle's {d:.6e} s = {} steps",
                (d / sim.settings.dt).round()
            )
        } else if let Some(n) = st.steps {
            format!("{n} steps = {:.4e} s", n as f64 * sim.settings.dt)
        } else {
            "until threshold".into()
        };
        let _ = writeln!(s, "stage {k} \"{}\": {end}", st.name);
    }
    // The spring step at the scene's safety factor (`time.safety`, used by `step = "auto"`).
    let safety = scene.file.time.safety;
    for m in &sim.model.membranes {
        let node = |i: u32| m.slots[i as usize] as usize;
        let mass: f64 = m
            .slots
            .iter()
            .map(|&i| sim.particles.mass[i as usize])
            .sum::<f64>()
            / m.slots.len() as f64;
        let side = m.edges.iter().map(|e| e.1).sum::<f64>() / m.edges.len() as f64;
        let _ = writeln!(
            s,
            "membrane \"{}\": {} nodes, {} triangles, {} edges (mean length {:.4e} m), k = {:.4e} N/m, dashpot {:.4e} N·s/m, mean node mass {:.4e} kg (spring step of a mean node {}·2√(m/6k) = {:.4e} s), pressure {} Pa, {} clamped nodes{}; volume {:.6e} m³",
            m.name,
            m.slots.len(),
            m.triangles.len(),
            m.edges.len(),
            side,
            m.k,
            m.c,
            mass,
            safety,
            safety * 2.0 * (mass / (6.0 * m.k)).sqrt(),
            m.pressure,
            m.clamped.len(),
            if m.clamp_walls.is_some() { " (riding on their walls)" } else { "" },
            crate::engine::membrane::enclosed_volume(|i| sim.particles.pos[node(i)], &m.triangles, &m.caps)
        );
    }
    s
}

/// The memory line: the scene's estimate ([`Scene::estimate`]) and what it is held
/// against.
pub fn memory(scene: &Scene) -> String {
    let est = match scene.estimate() {
        Ok(e) => e,
        Err(e) => return format!("memory: no estimate ({e})"),
    };
    let against = match Memory::limit() {
        Ok(Some(m)) if m.from_env => {
            format!("; JAMDEM_MEMORY_LIMIT allows {}", format_bytes(m.available))
        }
        Ok(Some(m)) => format!("; {} available on this machine", format_bytes(m.available)),
        _ => String::new(),
    };
    format!(
        "memory: about {}, at {:.1} listed pairs a particle{against}",
        est.summary(),
        est.pairs
    )
}

/// One line on the initial state: the largest sphere–sphere and sphere–wall overlap as a
/// fraction of the radius, and how many centres lie behind a wall (a start that would
/// blow up).
pub fn initial_overlaps(sim: &Simulation) -> String {
    let p = &sim.particles;
    let (rows, partner) = crate::engine::neighbor::pairs_cells(&p.pos, &p.radius, 0.0);
    let mut worst_pair = (0.0f64, 0u32, 0u32);
    // Any overlap above the bound of its contact kind (the run stops at its first step).
    let mut breaks = false;
    let mat = |i: usize| p.material[i].0 as usize;
    use crate::engine::particles::ParticleKind::MembraneNode;
    for i in 0..p.len() {
        for k in rows[i]..rows[i + 1] {
            let j = partner[k as usize] as usize;
            if p.kind[i] == MembraneNode && p.kind[j] == MembraneNode {
                continue; // bonded by springs, never in contact
            }
            let d = (p.pos[i] - p.pos[j]).norm();
            let ratio = (p.radius[i] + p.radius[j] - d) / p.radius[i].min(p.radius[j]);
            breaks |= ratio > sim.overlap_limit(mat(i), Some(mat(j))).0;
            if ratio > worst_pair.0 {
                worst_pair = (ratio, p.id[i].0, p.id[j].0);
            }
        }
    }
    let mut worst_wall = 0.0f64;
    let mut behind = 0usize;
    for i in 0..p.len() {
        if sim.is_clamped(i) {
            continue; // rides on its platen, no wall contact
        }
        for w in &sim.model.walls {
            if let Some(t) = w.touch(&p.pos[i]) {
                if t.dist < 0.0 {
                    behind += 1;
                } else {
                    let ratio = (p.radius[i] - t.dist) / p.radius[i];
                    breaks |= ratio > sim.overlap_limit(mat(i), None).0;
                    worst_wall = worst_wall.max(ratio);
                }
            }
        }
    }
    let (limit, limit_m) = (
        sim.limits().max_overlap_ratio,
        sim.limits().max_overlap_ratio_membrane,
    );
    let mut line = format!(
        "initial overlaps: sphere–sphere max {:.3e} of the radius{}, sphere–wall max {:.3e}; centres behind a wall: {behind}",
        worst_pair.0,
        if worst_pair.0 > 0.0 {
            format!(" (particles {} and {})", worst_pair.1, worst_pair.2)
        } else {
            String::new()
        },
        worst_wall
    );
    if breaks || behind > 0 {
        line.push_str(&format!(
            "\nwarning: this start breaks limits.max_overlap_ratio = {limit} (membrane contacts: max_overlap_ratio_membrane = {limit_m}) or has spheres behind walls; the run will stop at once"
        ));
    }
    line
}
