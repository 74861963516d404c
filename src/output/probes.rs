//! Probes: single quantities of one particle or one wall, sampled into `probes.csv`.
//!
//! A probe is written `TARGET.QUANTITY`: `TARGET` is a particle id (an integer) or a wall
//! name; particle quantities are `x y z` (position, m), `vx vy vz` (m/s), `wx wy wz`
//! (angular velocity, rad/s), `fx fy fz` (contact force, N: gravity is left out so the
//! value means the same in every code) and `tx ty tz` (contact torque about the centre,
//! N·m: tangential forces and rolling resistance); wall quantities are `fx fy fz` (force on the
//! wall, N), `tx ty tz` (torque, N·m) and `dx dy dz` (displacement since the start, m).
//! The CSV column is `p{id}_{q}` for a particle and `{wall}_{q}` for a wall. The
//! cross-check (`jamdem crosscheck`) has the peers write the same columns.

use super::{failed, series::write_row, Output, Stage};
use crate::engine::simulation::Simulation;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

/// Particle quantities a probe may read.
pub const PARTICLE_QUANTITIES: [&str; 15] = [
    "x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz", "fx", "fy", "fz", "tx", "ty", "tz",
];
/// Wall quantities a probe may read.
pub const WALL_QUANTITIES: [&str; 9] = ["fx", "fy", "fz", "tx", "ty", "tz", "dx", "dy", "dz"];

/// What a probe reads.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Target {
    /// A particle, by id.
    Particle(usize),
    /// A wall, by index into the simulation's walls.
    Wall(usize),
}

/// One parsed probe.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Probe {
    /// What it reads.
    pub target: Target,
    /// Quantity name (one of [`PARTICLE_QUANTITIES`] or [`WALL_QUANTITIES`]).
    pub quantity: String,
    /// CSV column name.
    pub column: String,
}

/// The CSV column of probe `TARGET.QUANTITY`: `p{id}_{q}` for a particle, `{wall}_{q}`
/// for a wall (no validation; [`parse`] checks the probe).
pub fn column(probe: &str) -> String {
    match probe.rsplit_once('.') {
        Some((t, q)) if t.parse::<usize>().is_ok() => format!("p{t}_{q}"),
        Some((t, q)) => format!("{t}_{q}"),
        None => probe.to_string(),
    }
}

/// Parse `TARGET.QUANTITY` against the wall names and the particle count; the error says
/// what is allowed.
pub fn parse(s: &str, walls: &[String], particles: usize) -> Result<Probe, String> {
    let Some((t, q)) = s.rsplit_once('.') else {
        return Err("`ID.QUANTITY` or `WALL.QUANTITY`, e.g. \"0.vx\" or \"top.fz\"".into());
    };
    if let Ok(id) = t.parse::<usize>() {
        if id >= particles {
            return Err(format!(
                "a particle id below {particles} (the scene has {particles} particles)"
            ));
        }
        if !PARTICLE_QUANTITIES.contains(&q) {
            return Err(format!(
                "a particle quantity, one of {}",
                PARTICLE_QUANTITIES.join(" ")
            ));
        }
        return Ok(Probe {
            target: Target::Particle(id),
            quantity: q.into(),
            column: column(s),
        });
    }
    let Some(w) = walls.iter().position(|n| n == t) else {
        return Err(format!(
            "a particle id or a wall name ({})",
            if walls.is_empty() {
                "the scene has no walls".to_string()
            } else {
                walls.join(", ")
            }
        ));
    };
    if !WALL_QUANTITIES.contains(&q) {
        return Err(format!(
            "a wall quantity, one of {}",
            WALL_QUANTITIES.join(" ")
        ));
    }
    Ok(Probe {
        target: Target::Wall(w),
        quantity: q.into(),
        column: column(s),
    })
}

/// The name of the time axis of a cross-check curve (`probes.csv`'s `time_s` column).
pub const TIME_AXIS: &str = "time";

/// Parse an axis of a cross-check curve: [`TIME_AXIS`] (`None`) or a probe ([`parse`]).
pub fn parse_axis(s: &str, walls: &[String], particles: usize) -> Result<Option<Probe>, String> {
    if s == TIME_AXIS {
        return Ok(None);
    }
    parse(s, walls, particles)
        .map(Some)
        .map_err(|allowed| format!("\"{TIME_AXIS}\" or a probe: {allowed}"))
}

/// The `probes.csv` column of a curve axis: `time_s` for [`TIME_AXIS`], else the
/// probe's [`column()`].
pub fn axis_column(s: &str) -> String {
    if s == TIME_AXIS {
        "time_s".into()
    } else {
        column(s)
    }
}

/// Reads probes from a simulation; built once per run (it maps ids to storage slots).
pub struct Sampler {
    probes: Vec<Probe>,
    slot: Vec<usize>,
}

impl Sampler {
    /// A sampler of `probes` for `sim`.
    pub fn new(probes: Vec<Probe>, sim: &Simulation) -> Sampler {
        Sampler {
            probes,
            slot: sim.particles.index_of_ids(),
        }
    }

    /// `step,time_s,stage,` and the probe columns.
    pub fn header(&self) -> String {
        let mut h = String::from("step,time_s,stage");
        for p in &self.probes {
            h.push(',');
            h.push_str(&p.column);
        }
        h
    }

    /// One row of values, in the header's order.
    pub fn row(&self, sim: &Simulation, stage: &str) -> String {
        let mut r = format!("{},{:e},{stage}", sim.clock.step, sim.clock.time);
        let loads = sim.wall_loads();
        for p in &self.probes {
            let v = match p.target {
                Target::Particle(id) => {
                    let i = self.slot[id];
                    let ps = &sim.particles;
                    let contact = ps.force[i] - sim.settings.gravity * ps.mass[i];
                    let vec = |c: char| match c {
                        'x' => 0,
                        'y' => 1,
                        _ => 2,
                    };
                    let q = p.quantity.as_bytes();
                    if q.len() == 1 {
                        ps.pos[i][vec(q[0] as char)]
                    } else {
                        let k = vec(q[1] as char);
                        match q[0] {
                            b'v' => ps.vel[i][k],
                            b'w' => ps.omega[i][k],
                            b't' => ps.torque[i][k],
                            _ => contact[k],
                        }
                    }
                }
                Target::Wall(w) => {
                    let q = p.quantity.as_bytes();
                    let k = (q[1] - b'x') as usize;
                    match q[0] {
                        b'f' => loads[w].0[k],
                        b't' => loads[w].1[k],
                        _ => sim.model.walls[w].offset[k],
                    }
                }
            };
            r.push_str(&format!(",{v:e}"));
        }
        r
    }
}

/// `probes.csv`: a row every `every` steps, and one at the end of each stage when that
/// falls off the schedule (so a stage's last row is its final state).
pub struct ProbeFile {
    /// The file, opened for appending.
    file: BufWriter<File>,
    /// What the probes read.
    sampler: Sampler,
    /// Steps between rows.
    every: u64,
    /// The run folder (for messages).
    dir: PathBuf,
}

impl ProbeFile {
    /// Rows of `sampler` appended to `file` (in run folder `dir`) every `every` steps.
    pub fn new(file: BufWriter<File>, sampler: Sampler, every: u64, dir: &Path) -> ProbeFile {
        ProbeFile {
            file,
            sampler,
            every,
            dir: dir.to_path_buf(),
        }
    }
}

impl Output for ProbeFile {
    fn every(&self) -> u64 {
        self.every
    }

    fn write(&mut self, sim: &Simulation, stage: Stage) -> io::Result<()> {
        write_row(&mut self.file, &self.sampler.row(sim, stage.name)).map_err(failed(format!(
            "cannot write probes.csv in {}",
            self.dir.display()
        )))
    }

    fn stage_ends(&mut self, sim: &Simulation, stage: Stage) -> io::Result<()> {
        if self.every > 0 && !sim.clock.step.is_multiple_of(self.every) {
            self.write(sim, stage)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_particles_and_walls_and_names_what_is_allowed() {
        let walls = vec!["top".to_string(), "floor".to_string()];
        let p = parse("3.vx", &walls, 5).unwrap();
        assert_eq!(p.target, Target::Particle(3));
        assert_eq!(p.column, "p3_vx");
        let w = parse("floor.fz", &walls, 5).unwrap();
        assert_eq!(w.target, Target::Wall(1));
        assert_eq!(w.column, "floor_fz");
        assert!(parse("7.x", &walls, 5).unwrap_err().contains("below 5"));
        assert!(parse("0.q", &walls, 5).unwrap_err().contains("vx"));
        assert!(parse("lid.fz", &walls, 5)
            .unwrap_err()
            .contains("top, floor"));
        assert!(parse("top.x", &walls, 5).unwrap_err().contains("dz"));
        assert!(parse("top", &walls, 5).unwrap_err().contains("QUANTITY"));
    }
}
