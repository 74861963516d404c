//! The paper's absorber test (§3, Fig. 9–11): an actuator's loading element (a pusher of
//! the rigid bodies) drives the device's arm through a triangular displacement; measured
//! are the force on the loading element against its displacement `P(δ)`, the absorbed
//! energy `E = ∫ P dδ` (the paper's eq. 1), the tilt of the device's plate, the joint's
//! reaction, the restoring spring's torque and the vacuum. `absorber.csv` holds one row
//! per `series_every` steps; `absorber.json` names its columns and, at the end of the
//! run, the peak force, the work to the largest displacement (eq. 1), the energy absorbed
//! over the cycle, the return of the tilt and the grains outside the sleeve (the same
//! figures go to `summary.json`); `absorber.png` draws force and energy against
//! displacement (as Fig. 9 and 11).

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
    /// `∫ P dδ` over the loading stages so far, step by step \[J\].
    pub energy: f64,
    /// Largest force in the loading stages \[N\].
    pub peak: f64,
    /// Largest force from the first loading row to the row of the largest displacement
    /// \[N\]: the loading curve's peak, the paper's "peak force". At 450 mm/s the head
    /// can bounce back onto the ram after the turn and strike it harder than the curve's
    /// peak (21.5 N against 15.9 N at 0.01 MPa with a 60 mm core); `peak` keeps that
    /// strike, this does not.
    pub outward_peak: f64,
    /// Largest displacement in the loading stages \[m\], and the force there \[N\].
    pub reach: (f64, f64),
    /// The plate's tilt when the first loading stage began \[rad\].
    pub start_tilt: f64,
    /// `∫ P dδ` up to the largest displacement: the paper's eq. 1, Fig. 11 \[J\].
    pub reach_energy: f64,
    /// Largest tilt from the start tilt in any row since the first loading stage began
    /// \[rad\].
    pub max_tilt: f64,
    /// The tilt of the last row \[rad\].
    pub last_tilt: f64,
    /// Grains outside the sleeve at the end of the run (`None` before it ends).
    pub escaped: Option<usize>,
    /// The device's energy terms when the first loading stage began.
    pub reference: Option<DeviceEnergy>,
    /// The balance from there to the last loading row.
    pub cycle: Option<Balance>,
}

/// The whole device's energy terms at one state \[J\]: flows since the run began and
/// what is held now.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DeviceEnergy {
    /// The actuator's work through the pushers (`Flows::actuator`).
    pub actuator: f64,
    /// Taken up by the pushers (`Flows::pusher`).
    pub pusher: f64,
    /// The vacuum's work: on the sleeve's nodes and on the sealed ends the plates carry.
    pub vacuum: f64,
    /// Lost in the sample (contact and sleeve dashpots, sliding and rolling) and in the
    /// joints' dampers.
    pub lost: f64,
    /// Held by the sample (kinetic, elastic, gravity) and by the bodies (the free bodies'
    /// kinetic energy and the joints' springs), the pushers' springs apart.
    pub held: f64,
    /// Held by the pushers' springs.
    pub pushers: f64,
    /// The sample's contact springs' stiffness work (`Ledger::stiffness`).
    pub stiffness: f64,
}

impl DeviceEnergy {
    /// The terms of `sim` now.
    pub fn of(sim: &Simulation) -> DeviceEnergy {
        let t = super::specimen::EnergyTerms::of(sim);
        let b = sim.model.bodies.as_ref().expect("a device has bodies");
        let (flows, stored) = (b.flows(), b.stored());
        let l = sim.totals.ledger;
        DeviceEnergy {
            actuator: flows.actuator,
            pusher: flows.pusher,
            vacuum: l.vacuum + l.caps,
            lost: t.damping + t.friction + flows.joint_damping,
            held: t.kinetic + t.elastic + t.gravity + stored.kinetic + stored.springs,
            pushers: stored.pushers,
            stiffness: t.stiffness,
        }
    }
}

/// The device's energy balance between two states \[J\]: what the actuator and the vacuum
/// put in against what the device holds more and lost. The plates' work on the sample
/// and the sample's on the plates cancel (both bodies' and grains' sides are summed), so
/// the residual measures the coupling and the integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Balance {
    /// The actuator's work.
    pub actuator: f64,
    /// The vacuum's work.
    pub vacuum: f64,
    /// The sample's contact springs' stiffness work: the incremental laws' own input.
    pub stiffness: f64,
    /// What the device holds more (the pushers' springs included).
    pub held: f64,
    /// What it lost (the pushers' dashpots included).
    pub lost: f64,
    /// In less held and lost.
    pub residual: f64,
}

impl Balance {
    /// From `then` to `now`.
    pub fn since(now: &DeviceEnergy, then: &DeviceEnergy) -> Balance {
        let pushers_held = now.pushers - then.pushers;
        let held = now.held - then.held + pushers_held;
        let lost = now.lost - then.lost + (now.pusher - then.pusher - pushers_held);
        let actuator = now.actuator - then.actuator;
        let vacuum = now.vacuum - then.vacuum;
        let stiffness = now.stiffness - then.stiffness;
        Balance {
            actuator,
            vacuum,
            stiffness,
            held,
            lost,
            residual: actuator + vacuum + stiffness - held - lost,
        }
    }

    /// The residual over the actuator's work (issue 18 asks for 2 % over a cycle).
    pub fn share(&self) -> f64 {
        self.residual / self.actuator.abs().max(f64::MIN_POSITIVE)
    }
}

impl Progress {
    /// Add a loading row at displacement `d` \[m\] and force `f` \[N\] with the energy
    /// `e` \[J\] the actuator has put in since the first loading stage began (summed
    /// step by step: a row every `series_every` steps would miss a short spike of
    /// force), and keep the peaks.
    pub fn add(&mut self, d: f64, f: f64, e: f64) {
        self.energy = e;
        self.peak = self.peak.max(f);
        if d > self.reach.0 {
            self.reach = (d, f);
            self.reach_energy = self.energy;
            // Every row so far came before this one, the farthest yet.
            self.outward_peak = self.peak;
        }
    }

    /// The tilt of a row: the largest departure from the start and the last one.
    pub fn tilt(&mut self, tilt: f64) {
        if self.origin.is_some() {
            self.max_tilt = self.max_tilt.max((tilt - self.start_tilt).abs());
        }
        self.last_tilt = tilt;
    }

    /// How far the plate is from its start tilt, as a share of the largest departure
    /// (the restoring spring's return: issue 18 asks for 5 % at most); `None` before a
    /// loading stage tilted it.
    pub fn return_share(&self) -> Option<f64> {
        (self.max_tilt > 0.0).then(|| (self.last_tilt - self.start_tilt).abs() / self.max_tilt)
    }

    /// What the run measured, as `absorber.json` and `summary.json` give it.
    pub fn figures(&self) -> serde_json::Value {
        serde_json::json!({
            "peak_force_n": self.peak,
            "outward_peak_force_n": self.outward_peak,
            "max_displacement_m": self.reach.0,
            "force_at_max_displacement_n": self.reach.1,
            "energy_to_max_displacement_j": self.reach_energy,
            "absorbed_energy_j": self.energy,
            "start_tilt_rad": self.start_tilt,
            "max_tilt_rad": self.max_tilt,
            "end_tilt_rad": self.last_tilt,
            "return_share": self.return_share(),
            "grains_outside_sleeve": self.escaped,
            "ledger_over_loading": self.cycle.map(|c| serde_json::json!({
                "actuator_work_j": c.actuator,
                "vacuum_work_j": c.vacuum,
                "stiffness_work_j": c.stiffness,
                "held_change_j": c.held,
                "lost_j": c.lost,
                "residual_j": c.residual,
                "residual_share_of_actuator_work": c.share(),
            })),
        })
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
const COLUMNS: [(&str, &str, &str); 19] = [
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
        "absorbed energy: ∫ force d(displacement) over the loading stages so far (the paper's eq. 1; summed every step, the pusher's force times the loading element's displacement)",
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
    (
        "actuator_work_j",
        "J",
        "the device's ledger since the first loading stage began: the actuator's work through the pushers",
    ),
    (
        "vacuum_work_j",
        "J",
        "the vacuum's work on the sleeve and on the sealed ends the plates carry",
    ),
    (
        "stiffness_work_j",
        "J",
        "what the sample's contact springs' stiffness changes put into their stored energy at fixed history: the incremental tangential and rolling laws' own, no force's work",
    ),
    (
        "held_change_j",
        "J",
        "change of what the device holds: the sample's kinetic, elastic and gravity energy, the free bodies' kinetic energy, the springs of joints and pushers",
    ),
    (
        "lost_j",
        "J",
        "lost to the sample's dashpots, sliding and rolling, the joints' dampers and the pushers' dashpots",
    ),
    (
        "ledger_residual_j",
        "J",
        "actuator, vacuum and stiffness work less held_change_j and lost_j",
    ),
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
        let mut meta = serde_json::json!({
            "file": "absorber.csv",
            "columns": columns,
            "loading_stages": self.loading,
        });
        if let (Some(m), serde_json::Value::Object(f)) =
            (meta.as_object_mut(), self.progress.figures())
        {
            m.extend(f);
        }
        serde_json::to_string_pretty(&meta).expect("json")
    }
}

impl Output for AbsorberTest {
    fn every(&self) -> u64 {
        self.every
    }

    fn write(&mut self, sim: &Simulation, stage: Stage) -> io::Result<()> {
        let row = measure(sim, &self.device, self.progress.origin);
        let ledger = match self.progress.reference {
            Some(r) => Balance::since(&DeviceEnergy::of(sim), &r),
            None => Balance::default(),
        };
        if stage.loading {
            self.progress
                .add(row.displacement, row.force, ledger.actuator);
            self.progress.cycle = Some(ledger);
        }
        self.progress.tilt(row.tilt);
        let line = format!(
            "{},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{:e},{:e},{:e},{:e},{:e},{:e}",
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
            stage.loading as u8,
            ledger.actuator,
            ledger.vacuum,
            ledger.stiffness,
            ledger.held,
            ledger.lost,
            ledger.residual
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
            self.progress.reference = Some(DeviceEnergy::of(sim));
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

    fn figures(&self) -> Option<serde_json::Value> {
        Some(self.progress.figures())
    }

    fn complete(&mut self, sim: &Simulation, log: &dyn Fn(&str)) -> io::Result<()> {
        use std::io::Write;
        let m = self.device.membrane;
        // Counted against the plates the sleeve is clamped to (none: not counted).
        let counted = sim.model.membranes[m].clamp_walls.map(|platens| {
            super::specimen::Specimen {
                membrane: m,
                platens,
            }
            .grains_outside(sim)
        });
        self.progress.escaped = counted;
        let out = counted.unwrap_or(0);
        if out > 0 {
            eprintln!("warning: {out} grains ended outside the sleeve (absorber.json, grains_outside_sleeve): the lattice let them through; refine the sleeve's `spacing`");
        }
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
            "absorber: peak force {:.4e} N on the way out ({:.4e} N over the cycle), force at the largest displacement ({:.4e} m) {:.4e} N, work to it (eq. 1) {:.4e} J, absorbed over the cycle {:.4e} J; tilt at the end {:.4e} rad ({:.1} % of the largest {:.4e} rad); {} grains outside the sleeve",
            p.outward_peak, p.peak, p.reach.0, p.reach.1, p.reach_energy, p.energy, p.last_tilt, 100.0 * p.return_share().unwrap_or(0.0), p.max_tilt, counted.map_or("uncounted".into(), |n| n.to_string())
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
    fn the_peaks_and_the_work_to_the_largest_displacement_are_kept() {
        // A force rising linearly to 10 N over 10 mm and back to 0 at 6 mm: the loading
        // leg takes ½ · 10 N · 0.01 m = 0.05 J, the unloading leg gives back
        // ½ · 10 N · 0.004 m = 0.02 J: 0.03 J absorbed.
        let mut p = Progress::default();
        let work = |d: f64| 0.5 * 1000.0 * d * d;
        for k in 0..=10 {
            let d = k as f64 * 1e-3;
            p.add(d, k as f64, work(d));
        }
        for k in 1..=4 {
            let d = 0.01 - k as f64 * 1e-3;
            let f = 10.0 - 2.5 * k as f64;
            p.add(d, f, 0.05 - 0.5 * (10.0 + f) * (0.01 - d));
        }
        assert!((p.energy - 0.03).abs() < 1e-12, "energy {}", p.energy);
        assert!(
            (p.reach_energy - 0.05).abs() < 1e-12,
            "eq. 1 {}",
            p.reach_energy
        );
        assert_eq!(p.peak, 10.0);
        assert_eq!(p.outward_peak, 10.0);
        assert_eq!(p.reach, (0.01, 10.0));
    }

    #[test]
    fn a_strike_after_the_turn_is_no_outward_peak() {
        // Out to 10 mm with the force rising to 5 N, then back: the head strikes the ram
        // with 8 N at 9 mm on the way back. The cycle's peak is 8 N, the outward leg's 5 N.
        let mut p = Progress::default();
        for k in 0..=10 {
            p.add(k as f64 * 1e-3, 0.5 * k as f64, 0.0);
        }
        p.add(9e-3, 8.0, 0.0);
        p.add(8e-3, 1.0, 0.0);
        assert_eq!(p.peak, 8.0);
        assert_eq!(p.outward_peak, 5.0);
        assert_eq!(p.reach, (0.01, 5.0));
    }

    #[test]
    fn the_device_balance_cancels_the_pushers_and_closes_on_a_made_up_cycle() {
        // The actuator puts in 1 J, the vacuum 0.5 J and the contact springs' stiffness
        // changes 0.1 J; the device holds 0.4 J more and loses 1.2 J. The pushers took
        // 0.2 J: 0.05 J still in their springs (held), 0.15 J lost to their dashpots.
        let then = DeviceEnergy::default();
        let now = DeviceEnergy {
            actuator: 1.0,
            pusher: 0.2,
            vacuum: 0.5,
            lost: 1.05,
            held: 0.35,
            pushers: 0.05,
            stiffness: 0.1,
        };
        let b = Balance::since(&now, &then);
        assert!((b.held - 0.4).abs() < 1e-12 && (b.lost - 1.2).abs() < 1e-12);
        assert!(b.residual.abs() < 1e-12, "residual {}", b.residual);
        // A joule lost to nowhere shows.
        let leak = DeviceEnergy { held: 0.25, ..now };
        assert!((Balance::since(&leak, &then).share() - 0.1).abs() < 1e-12);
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
