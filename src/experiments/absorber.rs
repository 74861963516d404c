//! The paper's absorber test (§3, Fig. 9–11): an actuator's loading element (a pusher of
//! the rigid bodies) drives the device's arm through a triangular displacement; measured
//! are the force on the loading element against its displacement `P(δ)`, the absorbed
//! energy `E = ∫ P dδ` (the paper's eq. 1), the tilt of the device's plate, the joint's
//! reaction, the restoring spring's torque and the vacuum. `absorber.csv` holds one row
//! per `series_every` steps; `absorber.json` names its columns and, at the end of the
//! run, the peak force and the absorbed energy; `absorber.png` draws force and energy
//! against displacement (as Fig. 9 and 11).

use super::Experiment;
use crate::engine::simulation::Simulation;
use crate::engine::Vec3;
use crate::output::series::write_row;
use crate::output::{failed, Output, Stage};
use serde::{Deserialize, Serialize};
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

/// Which parts of the rigid bodies make the device (indices).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Device {
    /// The actuator's pusher (its first body is the loading element).
    pub pusher: usize,
    /// The body whose tilt is the device's (the top plate with its arm).
    pub plate: usize,
    /// The joint whose reaction is reported, if any.
    pub joint: Option<usize>,
    /// The core's membrane (its pressure is the vacuum).
    pub membrane: usize,
}

/// What the test has summed so far (checkpointed).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The loading element's centre when the first loading stage began \[m\].
    pub origin: Option<[f64; 3]>,
    /// Displacement and force of the last loading row.
    pub last: Option<(f64, f64)>,
    /// `∫ P dδ` over the loading stages so far \[J\].
    pub energy: f64,
    /// Largest force in the loading stages \[N\].
    pub peak: f64,
    /// Largest displacement in the loading stages \[m\], and the force there \[N\].
    pub reach: (f64, f64),
    /// The plate's tilt when the first loading stage began \[rad\].
    pub start_tilt: f64,
}

impl Progress {
    /// Add a loading row at displacement `d` \[m\] and force `f` \[N\]: the trapezoid
    /// from the last one to the energy, and the peaks.
    pub fn add(&mut self, d: f64, f: f64) {
        if let Some((d0, f0)) = self.last {
            self.energy += 0.5 * (f + f0) * (d - d0);
        }
        self.last = Some((d, f));
        self.peak = self.peak.max(f);
        if d > self.reach.0 {
            self.reach = (d, f);
        }
    }
}

/// One row of `absorber.csv`.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// Displacement of the loading element along its face's normal since the first
    /// loading stage began \[m\].
    pub displacement: f64,
    /// Force of the loading element on the device \[N\].
    pub force: f64,
    /// The plate's tilt from its start \[rad\].
    pub tilt: f64,
    /// The joint's force on its second body \[N\] (zeros without a joint).
    pub joint: Vec3,
    /// The joint spring's torque `k θ` \[N·m\] (0 without a spring).
    pub spring: f64,
    /// The membrane's pressure \[Pa\].
    pub vacuum: f64,
}

/// The columns of `absorber.csv`, with their units and meanings.
const COLUMNS: [(&str, &str, &str); 13] = [
    ("step", "-", "step of the run"),
    ("stage", "-", "stage name"),
    ("time_s", "s", "simulated time"),
    (
        "displacement_m",
        "m",
        "the loading element's displacement along its face's normal since the first loading stage began",
    ),
    ("force_n", "N", "the loading element's force on the device"),
    (
        "energy_j",
        "J",
        "absorbed energy: ∫ force d(displacement) over the loading stages so far (trapezoids between rows)",
    ),
    ("tilt_rad", "rad", "the plate's tilt since the start"),
    ("joint_fx_n", "N", "the joint's force on its second body, x"),
    ("joint_fy_n", "N", "the joint's force on its second body, y"),
    ("joint_fz_n", "N", "the joint's force on its second body, z"),
    (
        "spring_torque_nm",
        "N·m",
        "the joint spring's torque, stiffness × tilt",
    ),
    ("vacuum_pa", "Pa", "the core's vacuum (the membrane's pressure)"),
    ("loading", "-", "1 in a loading stage, else 0"),
];

/// The header line of `absorber.csv` (no newline).
pub fn header() -> String {
    COLUMNS.map(|c| c.0).join(",")
}

/// The device's measures now.
pub fn measure(sim: &Simulation, d: &Device, origin: Option<[f64; 3]>) -> Row {
    let b = sim.model.bodies.as_ref().expect("a device has bodies");
    let p = &b.pushers[d.pusher];
    let ram = b.frame(p.a);
    let normal = ram.rotation * p.normal;
    let displacement = origin.map_or(0.0, |o| (ram.centre - Vec3::from(o)).dot(&normal));
    let tilt = b.tilt(d.plate);
    let (joint, spring) = match d.joint {
        Some(j) => {
            let k = b.joint_specs[j].spring.map_or(0.0, |s| s.stiffness);
            (b.joint_force(j), k * tilt)
        }
        None => (Vec3::zeros(), 0.0),
    };
    Row {
        displacement,
        force: b.push(d.pusher).0,
        tilt,
        joint,
        spring,
        vacuum: sim.model.membranes[d.membrane].pressure,
    }
}

/// The absorber test as a run output.
pub struct AbsorberTest {
    /// `absorber.csv`, opened for appending.
    file: BufWriter<std::fs::File>,
    device: Device,
    progress: Progress,
    /// Steps between rows.
    every: u64,
    /// The run folder.
    dir: PathBuf,
    /// The loading stages' names (for `absorber.json` and the plot).
    loading: Vec<String>,
}

impl AbsorberTest {
    /// The test of `device`, rows appended to `file` in run folder `dir` every `every`
    /// steps; `loading` names the loading stages.
    pub fn new(
        file: BufWriter<std::fs::File>,
        device: Device,
        every: u64,
        dir: &Path,
        loading: Vec<String>,
    ) -> AbsorberTest {
        AbsorberTest {
            file,
            device,
            progress: Progress::default(),
            every,
            dir: dir.to_path_buf(),
            loading,
        }
    }

    /// `absorber.json`: the columns, the loading stages and what the run measured.
    fn describe(&self) -> String {
        let columns: Vec<serde_json::Value> = COLUMNS
            .iter()
            .map(|(n, u, m)| serde_json::json!({"name": n, "unit": u, "meaning": m}))
            .collect();
        let p = &self.progress;
        serde_json::to_string_pretty(&serde_json::json!({
            "file": "absorber.csv",
            "columns": columns,
            "loading_stages": self.loading,
            "peak_force_n": p.peak,
            "max_displacement_m": p.reach.0,
            "force_at_max_displacement_n": p.reach.1,
            "absorbed_energy_j": p.energy,
            "start_tilt_rad": p.start_tilt,
        }))
        .expect("json")
    }
}

impl Output for AbsorberTest {
    fn every(&self) -> u64 {
        self.every
    }

    fn write(&mut self, sim: &Simulation, stage: Stage) -> io::Result<()> {
        let row = measure(sim, &self.device, self.progress.origin);
        if stage.loading {
            self.progress.add(row.displacement, row.force);
        }
        let line = format!(
            "{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{}",
            sim.clock.step,
            stage.name,
            sim.clock.time,
            row.displacement,
            row.force,
            self.progress.energy,
            row.tilt,
            row.joint.x,
            row.joint.y,
            row.joint.z,
            row.spring,
            row.vacuum,
            stage.loading as u8
        );
        write_row(&mut self.file, &line).map_err(failed(format!(
            "cannot write absorber.csv in {}",
            self.dir.display()
        )))
    }
}

impl Experiment for AbsorberTest {
    fn stage_begins(&mut self, sim: &Simulation, loading: bool) -> bool {
        if loading && self.progress.origin.is_none() {
            let b = sim.model.bodies.as_ref().expect("a device has bodies");
            let c = b.frame(b.pushers[self.device.pusher].a).centre;
            self.progress.origin = Some([c.x, c.y, c.z]);
            self.progress.start_tilt = b.tilt(self.device.plate);
            return true;
        }
        false
    }

    fn stage_summary(&self, sim: &Simulation, stage: &str) -> String {
        let row = measure(sim, &self.device, self.progress.origin);
        let p = &self.progress;
        format!(
            "absorber after {stage}: displacement {:.4e} m, force {:.4e} N, absorbed energy {:.4e} J, peak force {:.4e} N, tilt {:.4e} rad, vacuum {:.4e} Pa",
            row.displacement, row.force, p.energy, p.peak, row.tilt, row.vacuum
        )
    }

    fn state(&self) -> Vec<u8> {
        bincode::serialize(&self.progress).expect("the progress encodes")
    }

    fn restore(&mut self, state: &[u8]) -> Result<(), String> {
        self.progress = bincode::deserialize(state)
            .map_err(|e| format!("not the state of an absorber test ({e})"))?;
        Ok(())
    }

    fn complete(&mut self, log: &dyn Fn(&str)) -> io::Result<()> {
        use std::io::Write;
        self.file.flush().map_err(failed(format!(
            "cannot write absorber.csv in {}",
            self.dir.display()
        )))?;
        let meta = self.dir.join("absorber.json");
        crate::output::write_atomic(&meta, (self.describe() + "\n").as_bytes(), false).map_err(
            |e| io::Error::other(format!("cannot write {}: {}", meta.display(), e.error)),
        )?;
        let p = &self.progress;
        log(&format!(
            "absorber: peak force {:.4e} N, force at the largest displacement ({:.4e} m) {:.4e} N, absorbed energy {:.4e} J",
            p.peak, p.reach.0, p.reach.1, p.energy
        ));
        match crate::output::plot::draw(ABSORBER_PLOT_PY, &self.dir, "plot absorber.csv yourself") {
            Ok(()) => log(&format!(
                "absorber plot: {}",
                self.dir.join("absorber.png").display()
            )),
            Err(e) => eprintln!("warning: no absorber.png: {e}"),
        }
        Ok(())
    }
}

/// The plotting script of `absorber.png` (matplotlib).
const ABSORBER_PLOT_PY: &str = include_str!("absorber_plot.py");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_energy_is_the_trapezoid_sum_and_the_peaks_are_kept() {
        // A force rising linearly to 10 N over 10 mm and back to 0 at 6 mm: the loading
        // leg stores ½ · 10 N · 0.01 m = 0.05 J, the unloading leg gives back
        // ½ · 10 N · 0.004 m = 0.02 J: 0.03 J absorbed.
        let mut p = Progress::default();
        for k in 0..=10 {
            p.add(k as f64 * 1e-3, k as f64);
        }
        for k in 1..=4 {
            p.add(0.01 - k as f64 * 1e-3, 10.0 - 2.5 * k as f64);
        }
        assert!((p.energy - 0.03).abs() < 1e-12, "energy {}", p.energy);
        assert_eq!(p.peak, 10.0);
        assert_eq!(p.reach, (0.01, 10.0));
    }

    #[test]
    fn the_header_names_every_column_once() {
        let h = header();
        let names: Vec<&str> = h.split(',').collect();
        assert_eq!(names.len(), COLUMNS.len());
        let mut sorted = names.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len());
    }
}
