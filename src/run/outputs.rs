//! The run's output files, opened once at the start, and what is written at each output
//! step: `series.csv`, `stress_strain.csv`, `probes.csv`, HDF5 snapshots, VTK frames.

use super::checkpoint::truncate_series;
use super::start::Start;
use super::{io_err, RunError};
use crate::engine::simulation::Simulation;
use crate::experiments::absorber::{self, AbsorberTest, Device};
use crate::experiments::specimen::Specimen;
use crate::experiments::vpp::{self, Sample, VppTest};
use crate::experiments::Experiment;
use crate::output::hdf5::Snapshots;
use crate::output::probes::{self, ProbeFile};
use crate::output::series::Series;
use crate::output::vtk::Frames;
use crate::output::{Output, Stage};
use crate::scene::Role;
use std::fs::{self, File};
use std::io::{self, BufWriter};
use std::path::Path;

/// The run's outputs, in the order they are written at an output step: `series.csv`,
/// then the experiment, then `probes.csv`, the HDF5 snapshots and the VTK frames.
pub(super) struct Outputs {
    /// `series.csv` first, then the others that the scene asks for.
    list: Vec<Box<dyn Output>>,
    /// The experiment, when the scene has a sample (a membrane clamped to platens).
    experiment: Option<Box<dyn Experiment>>,
}

impl Outputs {
    /// Open every output of the run that `s` starts: new files with their headers, or on
    /// resume the existing ones cut back to the current step.
    pub(super) fn open(s: &Start) -> Result<Outputs, RunError> {
        let (dir, sim, resume) = (&s.dir, &s.sim, s.resume);
        let spec = &s.scene.file.output;
        let probes_path = dir.join("probes.csv");
        let sampler = {
            let list = s.scene.probes(sim.particles.len())?;
            (!list.is_empty()).then(|| probes::Sampler::new(list, sim))
        };
        if let Some(smp) = &sampler {
            if resume {
                truncate_series(&probes_path, sim.clock.step)?;
            } else {
                fs::write(&probes_path, smp.header() + "\n")
                    .map_err(io_err("cannot write", &probes_path))?;
            }
        }
        let probes = match sampler {
            Some(smp) => {
                let file = BufWriter::new(append(&probes_path)?);
                Some(ProbeFile::new(file, smp, spec.probe_every, dir))
            }
            None => None,
        };
        let series = BufWriter::new(append(&dir.join("series.csv"))?);
        let series = Series::new(series, spec.series_every, s.stress_box, dir);
        // The scene's `[experiment]`, else (as before the table) the first membrane
        // clamped to two plane walls.
        let experiment = if let Some((pusher, plate, joint, membrane)) = s.scene.absorber_parts() {
            let device = Device {
                pusher,
                plate,
                joint,
                membrane,
            };
            Some(open_absorber(s, device)?)
        } else {
            let specimen = match s.scene.experiment_parts() {
                Some((membrane, platens)) => Some(Specimen { membrane, platens }),
                None => Specimen::find(sim),
            };
            match specimen {
                Some(sp) => Some(open_sample(s, Sample::of(sim, sp))?),
                None => None,
            }
        };
        let frames = if spec.vtk_every > 0 && resume {
            Some(Frames::resume(dir, spec.vtk_every, sim.clock.step).map_err(io_msg)?)
        } else if spec.vtk_every > 0 {
            Some(Frames::new(dir, spec.vtk_every).map_err(io_msg)?)
        } else {
            None
        };
        let snapshots = if spec.snapshot_every > 0 {
            Some(Snapshots::new(dir, spec.snapshot_every).map_err(io_msg)?)
        } else {
            None
        };
        write_wall_meshes(dir, sim)?;
        let mut list: Vec<Box<dyn Output>> = vec![Box::new(series)];
        if let Some(p) = probes {
            list.push(Box::new(p));
        }
        if let Some(h) = snapshots {
            list.push(Box::new(h));
        }
        if let Some(v) = frames {
            list.push(Box::new(v));
        }
        Ok(Outputs { list, experiment })
    }

    /// Every output, in writing order.
    fn all(&mut self) -> impl Iterator<Item = &mut dyn Output> {
        let (first, rest) = self.list.split_at_mut(1);
        let experiment = self
            .experiment
            .iter_mut()
            .map(|e| &mut **e as &mut dyn Output);
        first
            .iter_mut()
            .map(|o| &mut **o as &mut dyn Output)
            .chain(experiment)
            .chain(rest.iter_mut().map(|o| &mut **o as &mut dyn Output))
    }

    /// The intervals of all outputs \[steps\] (0: never), for batch sizing.
    pub(super) fn every(&self) -> impl Iterator<Item = u64> + '_ {
        let experiment = self.experiment.iter().map(|e| e.every());
        self.list.iter().map(|o| o.every()).chain(experiment)
    }

    /// Write every output due at the current step (all of them when `force`).
    pub(super) fn emit(
        &mut self,
        sim: &Simulation,
        stage: Stage,
        force: bool,
    ) -> Result<(), RunError> {
        let due = |every: u64| every > 0 && (force || sim.clock.step.is_multiple_of(every));
        for o in self.all() {
            if due(o.every()) {
                o.write(sim, stage).map_err(io_msg)?;
            }
        }
        Ok(())
    }

    /// `stage` ended (not by a halt).
    pub(super) fn stage_ends(&mut self, sim: &Simulation, stage: Stage) -> Result<(), RunError> {
        for o in self.all() {
            o.stage_ends(sim, stage).map_err(io_msg)?;
        }
        Ok(())
    }

    /// The run stops.
    pub(super) fn finish(&mut self) -> Result<(), RunError> {
        for o in self.all() {
            o.finish().map_err(io_msg)?;
        }
        Ok(())
    }

    /// The experiment, if any.
    pub(super) fn experiment(&mut self) -> Option<&mut (dyn Experiment + 'static)> {
        self.experiment.as_deref_mut()
    }

    /// The experiment's state to checkpoint (empty without one).
    pub(super) fn experiment_state(&self) -> Vec<u8> {
        self.experiment.as_ref().map_or(Vec::new(), |e| e.state())
    }
}

/// An output's error, whose message says what failed where.
fn io_msg(e: io::Error) -> RunError {
    RunError::Io(e.to_string())
}

/// Open `path` for appending.
fn append(path: &Path) -> Result<File, RunError> {
    fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(io_err("cannot open", path))
}

/// `stress_strain.csv` (and on a fresh run `stress_strain.json`) of the sample `smp`,
/// and the test that writes it.
fn open_sample(s: &Start, smp: Sample) -> Result<Box<dyn Experiment>, RunError> {
    let (dir, sim) = (&s.dir, &s.sim);
    let ss_path = dir.join("stress_strain.csv");
    if s.resume {
        truncate_series(&ss_path, sim.clock.step)?;
    } else {
        fs::write(&ss_path, vpp::header() + "\n").map_err(io_err("cannot write", &ss_path))?;
        let meta = dir.join("stress_strain.json");
        let loading = loading_stages(s);
        let loading: Vec<&str> = loading.iter().map(|n| n.as_str()).collect();
        fs::write(&meta, vpp::describe(&smp, &loading) + "\n")
            .map_err(io_err("cannot write", &meta))?;
    }
    let file = BufWriter::new(append(&ss_path)?);
    let every = s.scene.file.output.series_every;
    let test = VppTest::new(file, smp, sim, every, dir);
    restored(s, Box::new(test))
}

/// The names of the run's loading stages (role `load`).
fn loading_stages(s: &Start) -> Vec<String> {
    let stages = s.plan.stages.iter();
    stages
        .filter(|st| st.role == Role::Load)
        .map(|st| st.name.clone())
        .collect()
}

/// `test` with the experiment state the run starts from, if any.
fn restored(s: &Start, mut test: Box<dyn Experiment>) -> Result<Box<dyn Experiment>, RunError> {
    if !s.experiment.is_empty() {
        test.restore(&s.experiment).map_err(|e| {
            RunError::Io(format!(
                "the saved state the run starts from does not fit the scene's experiment: {e}"
            ))
        })?;
    }
    Ok(test)
}

/// `absorber.csv` of `device` (its header on a fresh run) and the test that writes it.
fn open_absorber(s: &Start, device: Device) -> Result<Box<dyn Experiment>, RunError> {
    let path = s.dir.join("absorber.csv");
    if s.resume {
        truncate_series(&path, s.sim.clock.step)?;
    } else {
        fs::write(&path, absorber::header() + "\n").map_err(io_err("cannot write", &path))?;
    }
    let loading = loading_stages(s);
    let file = BufWriter::new(append(&path)?);
    let every = s.scene.file.output.series_every;
    let test = AbsorberTest::new(file, device, every, &s.dir, loading);
    restored(s, Box::new(test))
}

/// `wall_<name>.vtu` for every mesh wall.
fn write_wall_meshes(dir: &Path, sim: &Simulation) -> Result<(), RunError> {
    for w in &sim.model.walls {
        if let crate::engine::walls::Shape::Mesh {
            vertices,
            triangles,
            ..
        } = &w.shape
        {
            let v: Vec<[f64; 3]> = vertices.iter().map(|x| [x.x, x.y, x.z]).collect();
            let p = dir.join(format!("wall_{}.vtu", w.name));
            crate::output::vtk::write_triangles(&p, &v, triangles)
                .map_err(io_err("cannot write", &p))?;
        }
    }
    Ok(())
}
