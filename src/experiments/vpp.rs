//! The uniaxial test of a vacuum-packed sample (issue 4, docs/PHYSICS.md §4–5): the strain
//! reference, the homogenised quantities of `stress_strain.csv` (one row per output
//! step, its columns described in `stress_strain.json`), the inertial-number warning and
//! the plot. The measures any clamped specimen has are in [`super::specimen`].
//!
//! A scene has a sample when a membrane is clamped to two planes (`clamp_to`): the
//! platens. Everything is measured from the particle state and the last force
//! evaluation:
//!
//! - **gap** `L`: distance between the two platens along the bottom platen's normal;
//!   **axial strain** `(L_ref − L) / L_ref` and **volumetric strain** `(V_ref − V) / V_ref`,
//!   compression positive. The reference is the state at the start of the first loading
//!   stage (role `load`); rows before it refer to the sample as built.
//! - **machine force**: the mean over the two platens of
//!   [`Simulation::machine_force`] (grains + clamped ring + vacuum on the sealed platen),
//!   compression positive, zero at equilibrium under vacuum alone; **engineering
//!   stress** = machine force / `A0`, `A0 = π R²` with `R` the sleeve's inner radius as
//!   built (node-centre radius less the node radius: the mould).
//! - **enclosed volume** `V`: sleeve plus the two end caps (node centres), the volume of
//!   the Love–Weber stress of grains and nodes together
//!   ([`Simulation::love_weber_body`]): under a uniform vacuum at rest it equals `p I`.
//! - **packing fraction**: grain volume over `V − r_n A_sleeve` (the enclosed volume less
//!   the shell of one node radius that grains cannot enter).
//! - **inertial number** `I = ε̇ d √(ρ/p)`, `ε̇` the platens' relative speed over the gap,
//!   `d` the mean grain diameter, `ρ` the grain density, `p` the vacuum (or the mean
//!   stress when there is no vacuum).

use super::grain_scale::{self, Cylinder};
use super::specimen::{EnergyBalance, EnergyTerms, Specimen};
use super::Experiment;
use crate::engine::particles::ParticleKind;
use crate::engine::simulation::Simulation;
use crate::output::{failed, series::write_row, Output, Stage};
use crate::Vec3;

/// What a column of `stress_strain.csv` holds, and how it is written.
#[derive(Clone, Copy)]
pub enum Value {
    /// The step number (an integer).
    Step,
    /// The stage name.
    Stage,
    /// The simulated time \[s\] (`{:e}`).
    Time,
    /// A measure of the row, written in shortest round-trip scientific form (`{:e}`).
    Real(fn(&Row) -> f64),
    /// A count of the row, written as an integer.
    Count(fn(&Row) -> usize),
}

/// One column of `stress_strain.csv`: its name, unit, meaning (the text of
/// `stress_strain.json`) and value.
#[derive(Clone, Copy)]
pub struct Column {
    /// CSV header name.
    pub name: &'static str,
    /// Unit (`-` for none).
    pub unit: &'static str,
    /// What it means.
    pub meaning: &'static str,
    /// What it holds.
    pub value: Value,
}

/// A column measured from the row.
const fn real(
    name: &'static str,
    unit: &'static str,
    meaning: &'static str,
    f: fn(&Row) -> f64,
) -> Column {
    Column {
        name,
        unit,
        meaning,
        value: Value::Real(f),
    }
}

/// The columns of `stress_strain.csv`, in order: `step`, then the 21 names downstream
/// tools rely on (fixed), then further columns (which may grow). The CSV header, every
/// row ([`Row::csv`]) and the column list of `stress_strain.json` ([`describe`]) are all
/// made from this one table.
pub const COLUMNS: [Column; 46] = [
    Column { name: "step", unit: "-", meaning: "step number", value: Value::Step },
    Column { name: "stage", unit: "-", meaning: "stage name; loading stages start with \"load\"", value: Value::Stage },
    Column { name: "time_s", unit: "s", meaning: "simulated time", value: Value::Time },
    real("vacuum_pa", "Pa", "pressure on the sleeve (outside minus inside)", |r| r.vacuum),
    real("strain_axial", "-", "(L_ref - gap) / L_ref, compression positive", |r| r.strain_axial),
    real("gap_m", "m", "distance between the platens", |r| r.gap),
    real("force_machine_n", "N", "machine force, mean of both platens, compression positive; 0 at equilibrium under vacuum", |r| r.force),
    real("stress_eng_pa", "Pa", "machine force / A0, compression positive", |r| r.stress_eng),
    real("strain_vol", "-", "(V_ref - V) / V_ref, compaction positive", |r| r.strain_vol),
    real("packing_fraction", "-", "grain volume / (V - node radius x sleeve area)", |r| r.packing),
    real("sxx_pa", "Pa", "Love-Weber stress of grains and sleeve as one body over V (contacts incl. sleeve and platens, the sleeve's edge springs and hinges), compression positive, kinetic term subtracted", |r| r.sigma[0][0]),
    real("syy_pa", "Pa", "as sxx_pa", |r| r.sigma[1][1]),
    real("szz_pa", "Pa", "as sxx_pa (axial)", |r| r.sigma[2][2]),
    real("sxy_pa", "Pa", "as sxx_pa", |r| r.sigma[0][1]),
    real("sxz_pa", "Pa", "as sxx_pa", |r| r.sigma[0][2]),
    real("syz_pa", "Pa", "as sxx_pa", |r| r.sigma[1][2]),
    real("p_mean_pa", "Pa", "trace / 3, compression positive", |r| r.p_mean),
    real("q_dev_pa", "Pa", "sqrt(3/2 s:s) of the deviatoric part", |r| r.q_dev),
    real("coordination", "-", "contacts per grain (grains, sleeve nodes, platens)", |r| r.z.0),
    real("sliding_fraction", "-", "sliding contacts / touching contacts", |r| r.sliding),
    real("kinetic_j", "J", "kinetic energy of all particles", |r| r.kinetic),
    real("inertial_number", "-", "strain rate x mean diameter x sqrt(density / vacuum)", |r| r.inertial),
    real("volume_m3", "m^3", "V: volume enclosed by the sleeve's node centres and the end caps", |r| r.volume),
    real("coordination_no_rattlers", "-", "coordination over grains with at least 2 contacts", |r| r.z.1),
    real("unbalanced", "-", "mean net force / mean contact force", |r| r.unbalanced),
    Column { name: "grains_outside", unit: "-", meaning: "grains whose centre is beyond a platen or the sleeve", value: Value::Count(|r| r.outside) },
    real("p_skeleton_pa", "Pa", "mean stress of the grain skeleton alone (contacts only, without the sleeve's springs)", |r| r.skeleton.0),
    real("q_skeleton_pa", "Pa", "deviator of the grain skeleton alone", |r| r.skeleton.1),
    real("packing_core", "-", "packing fraction of the core: a coaxial cylinder two mean diameters inside the sleeve and the platens (sphere parts inside it, the cut surfaces taken locally flat)", |r| r.packing_core),
    real("w_platen_j", "J", "work of the platens on the sample since the reference (contacts and the clamped rings)", |r| r.energy.w_platen),
    real("w_vacuum_j", "J", "work of the vacuum on the sleeve since the reference", |r| r.energy.w_vacuum),
    real("w_stiffness_j", "J", "what the contact springs' stiffness changes put into their stored energy at fixed history since the reference: the incremental tangential and rolling laws' own, no force's work", |r| r.energy.w_stiffness),
    real("e_elastic_change_j", "J", "change of the elastic energy (contacts: Hertz, tangential and rolling springs; sleeve springs and hinges) since the reference", |r| r.energy.elastic_change),
    real("d_friction_j", "J", "dissipated by Coulomb sliding and rolling-resistance slip since the reference", |r| r.energy.friction),
    real("d_damping_j", "J", "dissipated by the contact and sleeve dashpots since the reference", |r| r.energy.damping),
    real("energy_residual_j", "J", "w_platen + w_vacuum + w_stiffness - e_elastic_change - kinetic change - gravity change - d_friction - d_damping", |r| r.energy.residual),
    real("sliding_grain_grain", "-", "grain-grain contacts at the Coulomb limit / touching grain-grain contacts", |r| r.sliding_by[0]),
    real("sliding_grain_sleeve", "-", "grain-sleeve-node contacts at the Coulomb limit / touching ones", |r| r.sliding_by[1]),
    real("sliding_grain_platen", "-", "grain-platen contacts (both platens) at the Coulomb limit / touching ones", |r| r.sliding_by[2]),
    real("sleeve_axial_share", "-", "the sleeve's springs' part of the axial Love-Weber stress (negative: the stretched sleeve pulls the platens together)", |r| r.sleeve_share),
    real("weight_pa", "Pa", "the grains' weight along the axis / A0 (0 without gravity)", |r| r.weight),
    real("cv_axial_2d", "-", "coefficient of variation of the axial stress over cubes of 2 mean diameters wholly inside the sample (grid spacing half an edge)", |r| r.cv[0]),
    real("cv_axial_4d", "-", "the same over cubes of 4 mean diameters", |r| r.cv[1]),
    real("cv_axial_8d", "-", "the same over cubes of 8 mean diameters", |r| r.cv[2]),
    Column { name: "cubes_8d", unit: "-", meaning: "number of 8-diameter cubes behind cv_axial_8d", value: Value::Count(|r| r.cubes_8d) },
    real("nonaffine_rms_d", "-", "RMS of the grains' displacement from the best affine map of the whole sample since the reference, / mean diameter", |r| r.nonaffine),
];

/// The header line of `stress_strain.csv` (no newline): the [`COLUMNS`] names.
pub fn header() -> String {
    COLUMNS.map(|c| c.name).join(",")
}

/// Reference state of the strains and the energy ledger.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Reference {
    /// Platen gap \[m\].
    pub gap: f64,
    /// Enclosed volume \[m³\].
    pub volume: f64,
    /// The energy ledger's terms then.
    pub energy: EnergyTerms,
}

/// The sample of a scene: which membrane and platens, and its constants.
#[derive(Clone, Debug)]
pub struct Sample {
    /// The membrane and the two platens.
    pub specimen: Specimen,
    /// Initial cross-section `A0 = π R²` \[m²\].
    pub area0: f64,
    /// Mean grain diameter \[m\].
    pub d_mean: f64,
    /// Mean grain density [kg/m³].
    pub rho: f64,
}

/// One row of `stress_strain.csv` (see [`COLUMNS`]).
#[derive(Clone, Debug, Default)]
pub struct Row {
    /// Vacuum \[Pa\].
    pub vacuum: f64,
    /// Axial strain, compression positive [-].
    pub strain_axial: f64,
    /// Platen gap \[m\].
    pub gap: f64,
    /// Machine force, compression positive \[N\].
    pub force: f64,
    /// Engineering stress \[Pa\].
    pub stress_eng: f64,
    /// Volumetric strain, compaction positive [-].
    pub strain_vol: f64,
    /// Enclosed volume \[m³\].
    pub volume: f64,
    /// Packing fraction [-].
    pub packing: f64,
    /// Love–Weber stress, compression positive \[Pa\].
    pub sigma: [[f64; 3]; 3],
    /// Mean stress \[Pa\].
    pub p_mean: f64,
    /// Deviator `q = √(3/2 s:s)` \[Pa\].
    pub q_dev: f64,
    /// Mean stress and deviator of the grain skeleton alone (without the sleeve's
    /// springs) \[Pa\].
    pub skeleton: (f64, f64),
    /// Coordination, with and without rattlers [-].
    pub z: (f64, f64),
    /// Sliding fraction [-].
    pub sliding: f64,
    /// Sliding fraction of the grains' contacts with grains, sleeve nodes and the two
    /// platens [-].
    pub sliding_by: [f64; 3],
    /// Kinetic energy \[J\].
    pub kinetic: f64,
    /// Inertial number [-].
    pub inertial: f64,
    /// Unbalanced-force ratio [-].
    pub unbalanced: f64,
    /// Grains whose centre lies outside the sleeve's current radius at their height, or
    /// beyond a platen.
    pub outside: usize,
    /// The sleeve's part of the axial stress [-].
    pub sleeve_share: f64,
    /// The grains' weight along the axis over `A0` \[Pa\].
    pub weight: f64,
    /// Coefficient of variation of the axial stress over cubes of 2, 4 and 8 mean
    /// diameters [-].
    pub cv: [f64; 3],
    /// Number of 8-diameter cubes.
    pub cubes_8d: usize,
    /// RMS non-affine displacement since the reference, over the mean diameter [-].
    pub nonaffine: f64,
    /// Packing fraction of the core, away from the sleeve and the platens [-].
    pub packing_core: f64,
    /// Energy balance since the reference.
    pub energy: EnergyBalance,
}

impl Sample {
    /// The sample made of `specimen` (its membrane and platens) in `sim`.
    pub fn of(sim: &Simulation, specimen: Specimen) -> Sample {
        let m = &sim.model.membranes[specimen.membrane];
        // The sleeve's inner radius as built (the mould): from the scene, not from the
        // nodes, so a resumed run has the same A0.
        let r_nodes = m.radius;
        let r = r_nodes - m.node_radius;
        let p = &sim.particles;
        let grains: Vec<usize> = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Grain)
            .collect();
        let n = grains.len().max(1) as f64;
        // Full-size radii (grains may still be growing).
        let full = sim.full_radius();
        let d_mean = 2.0 * grains.iter().map(|&i| full[i]).sum::<f64>() / n;
        // From the masses, so a mass-scaled run reports its scaled density.
        let rho = grains
            .iter()
            .map(|&i| p.mass[i] / (4.0 / 3.0 * std::f64::consts::PI * full[i].powi(3)))
            .sum::<f64>()
            / n;
        Sample {
            specimen,
            area0: std::f64::consts::PI * r * r,
            d_mean,
            rho,
        }
    }

    /// The reference state as it is now (gap, volume, energy terms).
    pub fn reference(&self, sim: &Simulation) -> Reference {
        Reference {
            gap: self.specimen.gap(sim),
            volume: self.specimen.volume(sim),
            energy: EnergyTerms::of(sim),
        }
    }

    /// Measure the row of the current state against `reference` (and the grains'
    /// positions then, `positions`, for the non-affine displacement).
    pub fn row(
        &self,
        sim: &Simulation,
        reference: Reference,
        positions: &[(u32, [f64; 3])],
    ) -> Row {
        let m = &sim.model.membranes[self.specimen.membrane];
        let p = &sim.particles;
        let gap = self.specimen.gap(sim);
        let volume = self.specimen.volume(sim);
        let inner = volume - m.node_radius * m.area(&p.pos);
        let grain_vol: f64 = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Grain)
            .map(|i| 4.0 / 3.0 * std::f64::consts::PI * p.radius[i].powi(3))
            .sum();
        let force = self.specimen.machine_force(sim);
        let skeleton = sim.love_weber_body(volume);
        let sleeve = sim.membrane_stress(volume);
        let sigma = [0, 1, 2].map(|a| [0, 1, 2].map(|b| skeleton[a][b] + sleeve[a][b]));
        let (p_mean, q_dev) = invariants(&sigma);
        let (p_skel, q_skel) = invariants(&skeleton);
        let (z, zm, sliding) = sim.grain_contact_stats();
        let by = sim.grain_sliding();
        let [lo, hi] = self.specimen.platens;
        let platens = by.walls[lo].plus(by.walls[hi]);
        let sliding_by = [by.grains, by.nodes, platens].map(|c| c.fraction());
        let cyl = self.cylinder(sim);
        let n = cyl.axis;
        let axial = |s: &[[f64; 3]; 3]| {
            (0..3)
                .map(|a| (0..3).map(|b| n[a] * s[a][b] * n[b]).sum::<f64>())
                .sum::<f64>()
        };
        let moments = sim.stress_moments();
        let cubes = [2.0, 4.0, 8.0]
            .map(|k| grain_scale::cube_stresses(sim, &cyl, &moments, k * self.d_mean));
        let weight = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Grain)
            .map(|i| p.mass[i])
            .sum::<f64>()
            * sim.settings.gravity.dot(&n).abs()
            / self.area0;
        let rate = self.specimen.axial_rate(sim, gap);
        let confining = if m.pressure > 0.0 { m.pressure } else { p_mean };
        let inertial = if confining > 0.0 {
            rate * self.d_mean * (self.rho / confining).sqrt()
        } else {
            0.0
        };
        Row {
            vacuum: m.pressure,
            strain_axial: (reference.gap - gap) / reference.gap,
            gap,
            force,
            stress_eng: force / self.area0,
            strain_vol: (reference.volume - volume) / reference.volume,
            volume,
            packing: grain_vol / inner,
            sigma,
            p_mean,
            q_dev,
            skeleton: (p_skel, q_skel),
            z: (z, zm),
            sliding,
            sliding_by,
            sleeve_share: axial(&sleeve) / axial(&sigma),
            weight,
            cv: [0, 1, 2].map(|k| grain_scale::variation(&cubes[k])),
            cubes_8d: cubes[2].len(),
            nonaffine: grain_scale::nonaffine_rms(sim, positions) / self.d_mean,
            kinetic: p.kinetic_energy(),
            inertial,
            unbalanced: sim.unbalanced_force(),
            outside: self.specimen.grains_outside(sim),
            packing_core: self.packing_core(sim),
            energy: EnergyBalance::since(&EnergyTerms::of(sim), &reference.energy),
        }
    }

    /// The centre of the bottom ring and the sleeve's inner radius now: its nodes' mean
    /// distance from the axis through that centre along the bottom platen's normal, less
    /// a node radius \[m\].
    fn sleeve_axis(&self, sim: &Simulation) -> (Vec3, f64) {
        let m = &sim.model.membranes[self.specimen.membrane];
        let p = &sim.particles;
        let (_, n0) = Specimen::plane(sim, self.specimen.platens[0]);
        let ring = &m.caps[0];
        let c0 = ring
            .iter()
            .map(|&c| p.pos[m.slots[c as usize] as usize])
            .sum::<Vec3>()
            / ring.len() as f64;
        let radial = |x: Vec3| {
            let r = x - c0;
            (r - n0 * r.dot(&n0)).norm()
        };
        let r_sleeve = m
            .slots
            .iter()
            .map(|&s| radial(p.pos[s as usize]))
            .sum::<f64>()
            / m.slots.len() as f64
            - m.node_radius;
        (c0, r_sleeve)
    }

    /// The specimen's cylinder now, for the grain-scale diagnostics.
    pub fn cylinder(&self, sim: &Simulation) -> Cylinder {
        let (x0, n0) = Specimen::plane(sim, self.specimen.platens[0]);
        let (c0, radius) = self.sleeve_axis(sim);
        Cylinder {
            origin: c0 - n0 * (c0 - x0).dot(&n0),
            axis: n0,
            across: grain_scale::across(&n0),
            radius,
            length: self.specimen.gap(sim),
        }
    }

    /// Packing fraction of the core cylinder: coaxial with the sleeve, radius the sleeve's
    /// mean inner radius less two mean diameters, from two diameters above the bottom
    /// platen to two below the top one. Each grain counts with the part of its volume
    /// inside, the cylinder's surfaces taken as flat at the grain's scale. Unlike
    /// `packing_fraction` it does not depend on how grains nest into the sleeve's
    /// lattice, so it compares the mould and the sleeve like for like.
    pub fn packing_core(&self, sim: &Simulation) -> f64 {
        let p = &sim.particles;
        let (x0, n0) = Specimen::plane(sim, self.specimen.platens[0]);
        let gap = self.specimen.gap(sim);
        let d = self.d_mean;
        let (c0, r_sleeve) = self.sleeve_axis(sim);
        let radial = |x: Vec3| {
            let r = x - c0;
            (r - n0 * r.dot(&n0)).norm()
        };
        let r_core = r_sleeve - 2.0 * d;
        let (z_lo, z_hi) = (2.0 * d, gap - 2.0 * d);
        if r_core <= 0.0 || z_hi <= z_lo {
            return 0.0;
        }
        // Fraction of a sphere of radius r whose centre lies t inside a flat cut.
        let inside = |t: f64, r: f64| {
            if t >= r {
                1.0
            } else if t <= -r {
                0.0
            } else {
                let h = r - t; // height of the cap outside
                1.0 - h * h * (3.0 * r - h) / (4.0 * r.powi(3))
            }
        };
        let mut solid = 0.0;
        for i in 0..p.len() {
            if p.kind[i] != ParticleKind::Grain {
                continue;
            }
            let r = p.radius[i];
            let x = p.pos[i];
            let z = (x - x0).dot(&n0);
            let f = inside(r_core - radial(x), r) * inside(z - z_lo, r) * inside(z_hi - z, r);
            if f > 0.0 {
                solid += f * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
            }
        }
        solid / (std::f64::consts::PI * r_core * r_core * (z_hi - z_lo))
    }
}

/// Mean stress and deviator `q = √(3/2 s:s)` of a stress tensor.
pub fn invariants(s: &[[f64; 3]; 3]) -> (f64, f64) {
    let p = (s[0][0] + s[1][1] + s[2][2]) / 3.0;
    let mut ss = 0.0;
    for (a, row) in s.iter().enumerate() {
        for (b, v) in row.iter().enumerate() {
            let d = v - if a == b { p } else { 0.0 };
            ss += d * d;
        }
    }
    (p, (1.5 * ss).sqrt())
}

impl Row {
    /// The CSV line for stage `stage` at `time` and `step`, in [`COLUMNS`] order.
    pub fn csv(&self, stage: &str, time: f64, step: u64) -> String {
        let mut line = String::new();
        for (k, c) in COLUMNS.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            match c.value {
                Value::Step => line.push_str(&format!("{step}")),
                Value::Stage => line.push_str(stage),
                Value::Time => line.push_str(&format!("{time:e}")),
                Value::Real(f) => line.push_str(&format!("{:e}", f(self))),
                Value::Count(f) => line.push_str(&format!("{}", f(self))),
            }
        }
        line
    }
}

/// `stress_strain.json`: what every column of `stress_strain.csv` means, its unit, and
/// the sample's constants (for Python and the calibration pipeline).
pub fn describe(s: &Sample, loading_stages: &[&str]) -> String {
    let cols: Vec<serde_json::Value> = COLUMNS
        .iter()
        .map(|c| serde_json::json!({"name": c.name, "unit": c.unit, "meaning": c.meaning}))
        .collect();
    let v = serde_json::json!({
        "columns": cols,
        "area0_m2": s.area0,
        "grain_mean_diameter_m": s.d_mean,
        "grain_density_kg_m3": s.rho,
        "loading_stages": loading_stages,
        "reference": "strains count from the start of the first loading stage (role load: by default a stage named load*); rows before it refer to the sample as built",
        "sign": "compression positive for stresses, forces and strains",
    });
    serde_json::to_string_pretty(&v).unwrap()
}

/// The uniaxial test as a run output: `stress_strain.csv`'s writer, the sample, the
/// strain reference.
pub struct VppTest {
    /// `stress_strain.csv`, opened for appending.
    file: std::io::BufWriter<std::fs::File>,
    /// Which membrane and platens, and the constants.
    sample: Sample,
    /// Strain reference and whether it is the start of loading (else the sample as built).
    reference: (Reference, bool),
    /// The grains' positions by id at the reference.
    positions: Vec<(u32, [f64; 3])>,
    /// Inertial number above 1e-3 already reported in this stage.
    warned: bool,
    /// Steps between rows (those of `series.csv`).
    every: u64,
    /// The run folder.
    dir: std::path::PathBuf,
}

impl VppTest {
    /// The test of `sample`, rows appended to `file` in run folder `dir` every `every`
    /// steps; its strain reference is the one `saved`, else `sim` as it is now (the
    /// sample as built).
    pub fn new(
        file: std::io::BufWriter<std::fs::File>,
        sample: Sample,
        sim: &Simulation,
        every: u64,
        dir: &std::path::Path,
    ) -> VppTest {
        let reference = (sample.reference(sim), false);
        VppTest {
            file,
            sample,
            reference,
            positions: grain_scale::grain_positions(sim),
            warned: false,
            every,
            dir: dir.to_path_buf(),
        }
    }
}

impl Output for VppTest {
    fn every(&self) -> u64 {
        self.every
    }

    fn write(&mut self, sim: &Simulation, stage: Stage) -> std::io::Result<()> {
        let row = self.sample.row(sim, self.reference.0, &self.positions);
        let line = row.csv(stage.name, sim.clock.time, sim.clock.step);
        write_row(&mut self.file, &line).map_err(failed(format!(
            "cannot write stress_strain.csv in {}",
            self.dir.display()
        )))?;
        if stage.loading && row.inertial > 1e-3 && !self.warned {
            self.warned = true;
            eprintln!(
                "warning: stage \"{}\": inertial number {:.2e} > 1e-3 (strain rate too high for a quasi-static test at this vacuum); slow the platen or report the curve as dynamic",
                stage.name, row.inertial
            );
        }
        Ok(())
    }
}

impl Experiment for VppTest {
    fn stage_begins(&mut self, sim: &Simulation, loading: bool) -> bool {
        self.warned = false;
        // Strains count from the start of the first loading stage.
        if loading && !self.reference.1 {
            self.reference = (self.sample.reference(sim), true);
            self.positions = grain_scale::grain_positions(sim);
            return true;
        }
        false
    }

    fn stage_summary(&self, sim: &Simulation, stage: &str) -> String {
        let row = self.sample.row(sim, self.reference.0, &self.positions);
        format!(
            "sample after {}: packing fraction {:.4}, vacuum {:.4e} Pa, mean stress {:.4e} Pa, deviator {:.4e} Pa, machine force {:.4e} N, axial strain {:.4e}, grains outside {}",
            stage, row.packing, row.vacuum, row.p_mean, row.q_dev, row.force, row.strain_axial, row.outside
        )
    }

    fn state(&self) -> Vec<u8> {
        bincode::serialize(&(&self.reference, &self.positions)).expect("the reference encodes")
    }

    fn restore(&mut self, state: &[u8]) -> Result<(), String> {
        type Saved = ((Reference, bool), Vec<(u32, [f64; 3])>);
        match bincode::deserialize::<Saved>(state) {
            Ok((reference, positions)) => {
                self.reference = reference;
                self.positions = positions;
            }
            // A state saved before the positions were kept (the same checkpoint
            // version): the strains and the ledger go on; the non-affine displacement
            // reads NaN until the next reference.
            Err(_) => {
                self.reference = bincode::deserialize(state)
                    .map_err(|e| format!("not the state of a VPP test ({e})"))?;
                self.positions.clear();
            }
        }
        Ok(())
    }

    fn complete(&mut self, _sim: &Simulation, log: &dyn Fn(&str)) -> std::io::Result<()> {
        use std::io::Write;
        let ss_path = self.dir.join("stress_strain.csv");
        self.file
            .flush()
            .map_err(failed(format!("cannot write {}", ss_path.display())))?;
        match plot_stress_strain(&self.dir) {
            Ok(()) => log(&format!(
                "stress–strain plot: {}",
                self.dir.join("stress_strain.png").display()
            )),
            Err(e) => eprintln!("warning: no stress_strain.png: {e}"),
        }
        Ok(())
    }
}

/// The plotting script of `stress_strain.png` (matplotlib).
const SAMPLE_PLOT_PY: &str = include_str!("sample_plot.py");

/// Draw `dir/stress_strain.png` with python3 and matplotlib; the error says what is
/// missing.
pub fn plot_stress_strain(dir: &std::path::Path) -> Result<(), String> {
    crate::output::plot::draw(SAMPLE_PLOT_PY, dir, "plot stress_strain.csv yourself")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_description_names_every_column_in_order() {
        let s = Sample {
            specimen: Specimen {
                membrane: 0,
                platens: [0, 1],
            },
            area0: 1.0,
            d_mean: 3e-3,
            rho: 1410.0,
        };
        let v: serde_json::Value =
            serde_json::from_str(&describe(&s, &["load", "unload"])).unwrap();
        assert_eq!(v["loading_stages"], serde_json::json!(["load", "unload"]));
        let names: Vec<&str> = v["columns"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, COLUMNS.map(|c| c.name).to_vec());
        let row = Row::default().csv("load", 0.0, 0);
        assert_eq!(row.split(',').count(), COLUMNS.len());
    }

    #[test]
    fn the_table_writes_the_header_and_rows_as_before() {
        // The header and the row format of `stress_strain.csv` before the column table.
        assert_eq!(header(), "step,stage,time_s,vacuum_pa,strain_axial,gap_m,force_machine_n,stress_eng_pa,strain_vol,packing_fraction,sxx_pa,syy_pa,szz_pa,sxy_pa,sxz_pa,syz_pa,p_mean_pa,q_dev_pa,coordination,sliding_fraction,kinetic_j,inertial_number,volume_m3,coordination_no_rattlers,unbalanced,grains_outside,p_skeleton_pa,q_skeleton_pa,packing_core,w_platen_j,w_vacuum_j,w_stiffness_j,e_elastic_change_j,d_friction_j,d_damping_j,energy_residual_j,sliding_grain_grain,sliding_grain_sleeve,sliding_grain_platen,sleeve_axial_share,weight_pa,cv_axial_2d,cv_axial_4d,cv_axial_8d,cubes_8d,nonaffine_rms_d");
        let mut r = Row::default();
        let mut x = 0.0;
        let mut next = || {
            x += 1.0;
            x * 0.1 + 1e-17
        };
        r.vacuum = next();
        r.strain_axial = next();
        r.gap = next();
        r.force = next();
        r.stress_eng = next();
        r.strain_vol = next();
        r.volume = next();
        r.packing = next();
        r.sigma = [
            [next(), next(), next()],
            [next(), next(), next()],
            [next(), next(), next()],
        ];
        r.p_mean = next();
        r.q_dev = next();
        r.skeleton = (next(), next());
        r.z = (next(), next());
        r.sliding = next();
        r.kinetic = next();
        r.inertial = next();
        r.unbalanced = next();
        r.outside = 17;
        r.packing_core = next();
        r.energy = EnergyBalance {
            w_platen: next(),
            w_vacuum: next(),
            w_stiffness: next(),
            elastic_change: next(),
            friction: next(),
            damping: next(),
            residual: next(),
        };
        r.sliding_by = [next(), next(), next()];
        r.sleeve_share = next();
        r.weight = next();
        r.cv = [next(), next(), next()];
        r.cubes_8d = 23;
        r.nonaffine = next();
        let (s, e) = (&r.sigma, &r.energy);
        let mut old = format!("{},{}", 12345u64, "load_1");
        for x in [
            -2.5e-3,
            r.vacuum,
            r.strain_axial,
            r.gap,
            r.force,
            r.stress_eng,
            r.strain_vol,
            r.packing,
            s[0][0],
            s[1][1],
            s[2][2],
            s[0][1],
            s[0][2],
            s[1][2],
            r.p_mean,
            r.q_dev,
            r.z.0,
            r.sliding,
            r.kinetic,
            r.inertial,
        ] {
            old.push_str(&format!(",{x:e}"));
        }
        old.push_str(&format!(
            ",{:e},{:e},{:e},{},{:e},{:e},{:e}",
            r.volume, r.z.1, r.unbalanced, r.outside, r.skeleton.0, r.skeleton.1, r.packing_core
        ));
        for v in [
            e.w_platen,
            e.w_vacuum,
            e.w_stiffness,
            e.elastic_change,
            e.friction,
            e.damping,
            e.residual,
            r.sliding_by[0],
            r.sliding_by[1],
            r.sliding_by[2],
            r.sleeve_share,
            r.weight,
            r.cv[0],
            r.cv[1],
            r.cv[2],
        ] {
            old.push_str(&format!(",{v:e}"));
        }
        old.push_str(&format!(",{},{:e}", r.cubes_8d, r.nonaffine));
        assert_eq!(r.csv("load_1", -2.5e-3, 12345), old);
    }

    #[test]
    fn invariants_of_a_uniaxial_stress() {
        // σ = diag(0, 0, s): p = s/3, q = |s| (von Mises of uniaxial stress).
        let (p, q) = invariants(&[[0.0; 3], [0.0; 3], [0.0, 0.0, 6.0]]);
        assert!(
            (p - 2.0).abs() < 1e-12 && (q - 6.0).abs() < 1e-12,
            "{p} {q}"
        );
    }
}
