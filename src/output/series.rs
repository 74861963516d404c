//! `series.csv` (one row of whole-system measures per output step) and `final.csv`
//! (every particle at the end of the run).

use super::{failed, write_atomic, Output, Stage};
use crate::engine::simulation::Simulation;
use crate::Vec3;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// `series.csv`: a [`row`] every `every` steps.
pub struct Series {
    /// The file, opened for appending.
    file: BufWriter<File>,
    /// Steps between rows.
    every: u64,
    /// Box of the stress columns (min, max corners \[m\]), if any.
    stress_box: Option<(Vec3, Vec3)>,
    /// The run folder (for messages).
    dir: PathBuf,
}

impl Series {
    /// Rows appended to `file` (in run folder `dir`) every `every` steps, with the stress
    /// over `stress_box`.
    pub fn new(
        file: BufWriter<File>,
        every: u64,
        stress_box: Option<(Vec3, Vec3)>,
        dir: &Path,
    ) -> Series {
        Series {
            file,
            every,
            stress_box,
            dir: dir.to_path_buf(),
        }
    }
}

impl Output for Series {
    fn every(&self) -> u64 {
        self.every
    }

    fn write(&mut self, sim: &Simulation, stage: Stage) -> io::Result<()> {
        write_row(&mut self.file, &row(sim, stage.name, self.stress_box)).map_err(failed(format!(
            "cannot write series.csv in {}",
            self.dir.display()
        )))
    }

    fn finish(&mut self) -> io::Result<()> {
        let path = self.dir.join("series.csv");
        self.file
            .flush()
            .map_err(failed(format!("cannot write {}", path.display())))
    }
}

/// The header line of `series.csv` (no newline): step, time, stage and contact figures,
/// then force \[N\] and torque \[N·m\] of every wall, the Love–Weber stress \[Pa\] when
/// `with_stress`, the enclosed volume \[m³\] of every membrane, and of every rigid body
/// its centre of mass \[m\], its rotation vector since the start (axis times angle,
/// \[rad\]) and its tilt (the angle) \[rad\], and of every pusher its force \[N\] and
/// penetration \[m\] (negative while apart).
pub fn header(sim: &Simulation, with_stress: bool) -> String {
    let mut h = String::from(
        "step,time_s,stage,kinetic_j,contacts,coordination,sliding_fraction,unbalanced",
    );
    for w in &sim.model.walls {
        for c in ["fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"] {
            h.push_str(&format!(",{}_{c}", w.name));
        }
    }
    if with_stress {
        h.push_str(",sxx_pa,syy_pa,szz_pa,sxy_pa,sxz_pa,syz_pa");
    }
    for m in &sim.model.membranes {
        h.push_str(&format!(",{}_volume_m3", m.name));
    }
    if let Some(b) = &sim.model.bodies {
        for s in &b.specs {
            for c in [
                "x_m", "y_m", "z_m", "rx_rad", "ry_rad", "rz_rad", "tilt_rad",
            ] {
                h.push_str(&format!(",{}_{c}", s.name));
            }
        }
        for p in &b.pushers {
            h.push_str(&format!(",{0}_force_n,{0}_depth_m", p.name));
        }
    }
    h
}

/// One `series.csv` row (no newline) of the current state in stage `stage`, in
/// [`header`]'s order; the stress columns are the Love–Weber stress over `stress_box`
/// (min, max corners \[m\]) when given.
pub fn row(sim: &Simulation, stage: &str, stress_box: Option<(Vec3, Vec3)>) -> String {
    let (nc, ns) = sim.contact_counts();
    let mut r = format!(
        "{},{:e},{},{:e},{},{:e},{:e},{:e}",
        sim.clock.step,
        sim.clock.time,
        stage,
        sim.particles.kinetic_energy(),
        nc,
        sim.coordination(),
        if nc > 0 { ns as f64 / nc as f64 } else { 0.0 },
        sim.unbalanced_force()
    );
    for (f, t) in sim.wall_loads() {
        for v in [f.x, f.y, f.z, t.x, t.y, t.z] {
            r.push_str(&format!(",{v:e}"));
        }
    }
    if let Some((lo, hi)) = stress_box {
        let s = sim.love_weber(lo, hi);
        for (a, b) in [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)] {
            r.push_str(&format!(",{:e}", s[a][b]));
        }
    }
    for m in &sim.model.membranes {
        r.push_str(&format!(",{:e}", m.volume(&sim.particles.pos)));
    }
    if let Some(b) = &sim.model.bodies {
        for k in 0..b.len() {
            let f = b.frame(k);
            let rv = f.rotation.scaled_axis();
            for v in [
                f.centre.x,
                f.centre.y,
                f.centre.z,
                rv.x,
                rv.y,
                rv.z,
                f.rotation.angle(),
            ] {
                r.push_str(&format!(",{v:e}"));
            }
        }
        for k in 0..b.pushers.len() {
            let (f, depth) = b.push(k);
            r.push_str(&format!(",{f:e},{depth:e}"));
        }
    }
    r
}

/// Write `final.csv`: one row a particle, full round-trip precision (atomically, through
/// [`write_atomic`]).
pub fn write_final(path: &Path, sim: &Simulation) -> io::Result<()> {
    use std::fmt::Write as _;
    let mut w = String::from("id,x,y,z,vx,vy,vz,wx,wy,wz,radius,material\n");
    let p = &sim.particles;
    for (id, i) in p.index_of_ids().into_iter().enumerate() {
        let (x, v, o) = (p.pos[i], p.vel[i], p.omega[i]);
        writeln!(
            w,
            "{id},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{}",
            x.x,
            x.y,
            x.z,
            v.x,
            v.y,
            v.z,
            o.x,
            o.y,
            o.z,
            p.radius[i],
            sim.model.materials[p.material[i].0 as usize].name
        )
        .expect("formatting into a String cannot fail");
    }
    write_atomic(path, w.as_bytes(), false).map_err(|e| e.error)
}

/// Append one CSV line and flush it (a crash keeps every complete row).
pub fn write_row(w: &mut BufWriter<File>, row: &str) -> io::Result<()> {
    writeln!(w, "{row}").and_then(|_| w.flush())
}
