//! The run's output files, opened once at the start, and what is written at each output
//! step: `series.csv`, `stress_strain.csv`, `probes.csv`, HDF5 snapshots, VTK frames.

use super::checkpoint::truncate_series;
use super::start::Start;
use super::{io_err, RunError};
use crate::engine::simulation::Simulation;
use crate::experiments::vpp::{self, Sample, SampleOut};
use crate::output::{hdf5, probes, series, vtk::VtkSeries, with_frame};
use crate::scene::OutputSpec;
use crate::Vec3;
use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub(super) struct Outputs {
    pub(super) dir: PathBuf,
    pub(super) series: BufWriter<File>,
    pub(super) vtk: Option<VtkSeries>,
    /// `probes.csv` and its sampler, when the scene lists probes.
    pub(super) probes: Option<(BufWriter<File>, probes::Sampler)>,
    /// `stress_strain.csv`, when the scene has a sample (a membrane clamped to platens).
    pub(super) sample: Option<SampleOut>,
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
                truncate_series(&probes_path, sim.step)?;
            } else {
                fs::write(&probes_path, smp.header() + "\n")
                    .map_err(io_err("cannot write", &probes_path))?;
            }
        }
        let probes = match sampler {
            Some(smp) => Some((BufWriter::new(append(&probes_path)?), smp)),
            None => None,
        };
        let series_path = dir.join("series.csv");
        let series = append(&series_path)?;
        let sample = match Sample::find(sim) {
            Some(smp) => Some(open_sample(dir, sim, resume, smp, s.sample_ref)?),
            None => None,
        };
        let out = Outputs {
            dir: dir.clone(),
            series: BufWriter::new(series),
            vtk: if spec.vtk_every > 0 {
                Some(
                    VtkSeries::new(dir, "particles")
                        .map_err(io_err("cannot create VTK series in", dir))?,
                )
            } else {
                None
            },
            probes,
            sample,
        };
        if spec.snapshot_every > 0 {
            fs::create_dir_all(dir.join("snapshots")).map_err(io_err("cannot create", dir))?;
        }
        write_wall_meshes(dir, sim)?;
        Ok(out)
    }
}

/// Open `path` for appending.
fn append(path: &Path) -> Result<File, RunError> {
    fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(io_err("cannot open", path))
}

/// `stress_strain.csv` (and on a fresh run `stress_strain.json`) of the sample `smp`.
fn open_sample(
    dir: &Path,
    sim: &Simulation,
    resume: bool,
    smp: Sample,
    sample_ref: Option<(vpp::Reference, bool)>,
) -> Result<SampleOut, RunError> {
    let ss_path = dir.join("stress_strain.csv");
    if resume {
        truncate_series(&ss_path, sim.step)?;
    } else {
        fs::write(&ss_path, vpp::header() + "\n").map_err(io_err("cannot write", &ss_path))?;
        let meta = dir.join("stress_strain.json");
        fs::write(&meta, vpp::describe(&smp) + "\n").map_err(io_err("cannot write", &meta))?;
    }
    let f = append(&ss_path)?;
    let reference = sample_ref.unwrap_or((smp.reference(sim), false));
    Ok(SampleOut {
        file: BufWriter::new(f),
        sample: smp,
        reference,
        warned: false,
    })
}

/// `wall_<name>.vtu` for every mesh wall.
fn write_wall_meshes(dir: &Path, sim: &Simulation) -> Result<(), RunError> {
    for w in &sim.walls {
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

/// Append one CSV row and flush it; the error names the file `name` in `dir`.
fn write_row(w: &mut BufWriter<File>, row: &str, name: &str, dir: &Path) -> Result<(), RunError> {
    series::write_row(w, row)
        .map_err(|e| RunError::Io(format!("cannot write {name} in {}: {e}", dir.display())))
}

/// Write every output due at the current step (all of them when `force`).
pub(super) fn emit(
    out: &mut Outputs,
    sim: &Simulation,
    stage: &str,
    stress_box: Option<(Vec3, Vec3)>,
    spec: &OutputSpec,
    force: bool,
) -> Result<(), RunError> {
    let due = |every: u64| every > 0 && (force || sim.step.is_multiple_of(every));
    if due(spec.series_every) {
        let row = series::row(sim, stage, stress_box);
        write_row(&mut out.series, &row, "series.csv", &out.dir)?;
    }
    if let Some(s) = out.sample.as_mut() {
        if due(spec.series_every) {
            let row = s.sample.row(sim, s.reference.0);
            let line = row.csv(stage, sim.time, sim.step);
            write_row(&mut s.file, &line, "stress_strain.csv", &out.dir)?;
            if stage.starts_with("load") && row.inertial > 1e-3 && !s.warned {
                s.warned = true;
                eprintln!(
                    "warning: stage \"{stage}\": inertial number {:.2e} > 1e-3 (strain rate too high for a quasi-static test at this vacuum); slow the platen or report the curve as dynamic",
                    row.inertial
                );
            }
        }
    }
    if let Some((w, smp)) = out.probes.as_mut() {
        if due(spec.probe_every) {
            write_row(w, &smp.row(sim, stage), "probes.csv", &out.dir)?;
        }
    }
    if due(spec.snapshot_every) {
        let p = out
            .dir
            .join("snapshots")
            .join(format!("snap_{:08}.h5", sim.step));
        with_frame(sim, |f| hdf5::write_snapshot(&p, f)).map_err(io_err("cannot write", &p))?;
    }
    if due(spec.vtk_every) {
        if let Some(v) = out.vtk.as_mut() {
            let dir = out.dir.clone();
            with_frame(sim, |f| v.write(f)).map_err(io_err("cannot write VTK in", &dir))?;
        }
    }
    Ok(())
}
