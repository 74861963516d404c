//! ParaView output: ASCII VTK XML unstructured grids (`.vtu`) and a `.pvd` time-series index.
//!
//! All numbers are written as text; floats use Rust's shortest round-trip
//! scientific form (`{:e}`), so the values read back are bit-identical.
//! Every file is written to a `.tmp` sibling and renamed into place, so a
//! reader (or a crash) never sees a half-written file.

use std::fmt::Display;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use super::{failed, with_frame, Frame, Output, Stage};
use crate::engine::simulation::Simulation;

/// The particles' ParaView series of a run (`particles.pvd`), a frame every `every` steps.
pub struct Frames {
    /// The series.
    series: VtkSeries,
    /// Steps between frames.
    every: u64,
}

impl Frames {
    /// The series `dir/particles.pvd` (and `dir/vtk/`, created here), a frame every
    /// `every` steps.
    pub fn new(dir: &Path, every: u64) -> io::Result<Frames> {
        let series = VtkSeries::new(dir, "particles").map_err(failed(format!(
            "cannot create VTK series in {}",
            dir.display()
        )))?;
        Ok(Frames { series, every })
    }

    /// The series of a run resumed at `step`: the index rebuilt from the frames on disk
    /// (see [`VtkSeries::resume`]).
    pub fn resume(dir: &Path, every: u64, step: u64) -> io::Result<Frames> {
        let series = VtkSeries::resume(dir, "particles", step).map_err(failed(format!(
            "cannot rebuild the VTK series in {}",
            dir.display()
        )))?;
        Ok(Frames { series, every })
    }
}

impl Output for Frames {
    fn every(&self) -> u64 {
        self.every
    }

    fn write(&mut self, sim: &Simulation, _stage: Stage) -> io::Result<()> {
        let dir = self.series.dir.clone();
        with_frame(sim, |f| self.series.write(f))
            .map_err(failed(format!("cannot write VTK in {}", dir.display())))
    }
}

/// VTK cell type code of a single-point cell.
const VTK_VERTEX: u8 = 1;
/// VTK cell type code of a linear triangle.
const VTK_TRIANGLE: u8 = 5;

/// Writes a ParaView series: one .vtu per frame plus a .pvd index rewritten after each frame.
///
/// The `.pvd` lists every frame written through this value, in call order.
/// A new series starts with an empty index: creating one over a folder that
/// already holds a `.pvd` of the same stem replaces that index after the
/// first [`write`](VtkSeries::write).
#[derive(Debug, Clone)]
pub struct VtkSeries {
    /// The run folder (holds the `.pvd`).
    dir: PathBuf,
    /// File-name stem shared by the `.pvd` and the `.vtu` files.
    stem: String,
    /// `(time, file name relative to dir)` of each frame written so far.
    entries: Vec<(f64, String)>,
}

impl VtkSeries {
    /// `dir` is the run folder; files are `dir/vtk/{stem}_{step:08}.vtu` and `dir/{stem}.pvd`.
    ///
    /// Creates `dir/vtk` if it does not exist.
    pub fn new(dir: &Path, stem: &str) -> io::Result<Self> {
        if stem.is_empty() || stem.contains(['/', '\\']) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("VTK series stem {stem:?} must be a non-empty file name"),
            ));
        }
        fs::create_dir_all(dir.join("vtk"))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            stem: stem.to_string(),
            entries: Vec::new(),
        })
    }

    /// The series of a run resumed at `step`, its index rebuilt from the frames on disk:
    /// every `vtk/{stem}_{step}.vtu` up to `step`, at the time its `TimeValue` field holds
    /// (or, for a frame written without one, the time the old index gave it). Frames after
    /// `step` belong to the stretch the run repeats and are deleted; it writes them again.
    pub fn resume(dir: &Path, stem: &str, step: u64) -> io::Result<Self> {
        let mut series = Self::new(dir, stem)?;
        let old = fs::read_to_string(series.pvd_path())
            .map(|t| read_pvd(&t))
            .unwrap_or_default();
        let prefix = format!("{stem}_");
        let mut frames = Vec::new();
        for entry in fs::read_dir(dir.join("vtk"))? {
            let name = entry?.file_name().to_string_lossy().into_owned();
            let Some(s) = name
                .strip_prefix(&prefix)
                .and_then(|r| r.strip_suffix(".vtu"))
                .and_then(|d| d.parse::<u64>().ok())
            else {
                continue;
            };
            let path = dir.join("vtk").join(&name);
            if s > step {
                fs::remove_file(&path)?;
                continue;
            }
            let rel = format!("vtk/{name}");
            let time =
                time_value(&path).or_else(|| old.iter().find(|(_, f)| *f == rel).map(|(t, _)| *t));
            if let Some(t) = time {
                frames.push((s, t, rel));
            }
        }
        frames.sort_by_key(|f| f.0);
        series.entries = frames.into_iter().map(|(_, t, rel)| (t, rel)).collect();
        let entries = &series.entries;
        atomic_write(&series.pvd_path(), |w| write_pvd(w, entries))?;
        Ok(series)
    }

    /// Path of the `.pvd` index this series maintains.
    pub fn pvd_path(&self) -> PathBuf {
        self.dir.join(format!("{}.pvd", self.stem))
    }

    /// Write one frame as an UnstructuredGrid of VTK_VERTEX cells with point data
    /// `id`, `radius`, `velocity` (3), `angular_velocity` (3), `material`, `kind`; then rewrite the .pvd (atomically: tmp + rename).
    ///
    /// Writing the same step twice overwrites that frame's `.vtu` and keeps a
    /// single index entry for it (with the newer time).
    pub fn write(&mut self, frame: &Frame) -> io::Result<()> {
        let rel = format!("vtk/{}_{:08}.vtu", self.stem, frame.step);
        let path = self.dir.join(&rel);
        frame.check_particles().map_err(|msg| {
            io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("{}: {msg}", path.display()),
            )
        })?;
        atomic_write(&path, |w| write_particles_vtu(w, frame))?;

        match self.entries.iter_mut().find(|(_, f)| *f == rel) {
            Some(entry) => entry.0 = frame.time,
            None => self.entries.push((frame.time, rel)),
        }
        let entries = &self.entries;
        atomic_write(&self.pvd_path(), |w| write_pvd(w, entries))
    }
}

/// Write a triangle mesh (e.g. a wall) as a .vtu of VTK_TRIANGLE cells.
///
/// Fails with [`io::ErrorKind::InvalidInput`] if a triangle refers to a
/// vertex index outside `vertices`. The parent folder is created if needed.
pub fn write_triangles(
    path: &Path,
    vertices: &[[f64; 3]],
    triangles: &[[u32; 3]],
) -> io::Result<()> {
    let nv = vertices.len();
    if let Some((t, tri)) = triangles
        .iter()
        .enumerate()
        .find(|(_, tri)| tri.iter().any(|&v| v as usize >= nv))
    {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "{}: triangle {t} {tri:?} refers to a vertex beyond the {nv} given",
                path.display()
            ),
        ));
    }
    atomic_write(path, |w| {
        vtu_begin(w, nv, triangles.len(), None)?;
        points(w, vertices)?;
        writeln!(w, "      <Cells>")?;
        array_begin(w, "connectivity", "Int64", 1)?;
        for tri in triangles {
            writeln!(w, "{} {} {}", tri[0], tri[1], tri[2])?;
        }
        array_end(w)?;
        array_begin(w, "offsets", "Int64", 1)?;
        join_lines(w, (1..=triangles.len()).map(|i| 3 * i))?;
        array_end(w)?;
        array_begin(w, "types", "UInt8", 1)?;
        join_lines(w, triangles.iter().map(|_| VTK_TRIANGLE))?;
        array_end(w)?;
        writeln!(w, "      </Cells>")?;
        vtu_end(w)
    })
}

/// The body of a particle `.vtu`: one vertex cell per particle, with point data.
fn write_particles_vtu<W: Write>(w: &mut W, frame: &Frame) -> io::Result<()> {
    let n = frame.ids.len();
    vtu_begin(w, n, n, Some(frame.time))?;
    writeln!(
        w,
        "      <PointData Scalars=\"radius\" Vectors=\"velocity\">"
    )?;
    array_begin(w, "id", "UInt32", 1)?;
    join_lines(w, frame.ids.iter())?;
    array_end(w)?;
    array_begin(w, "radius", "Float64", 1)?;
    join_lines(w, frame.radius.iter().map(|r| Sci(*r)))?;
    array_end(w)?;
    vec3_array(w, "velocity", frame.vel)?;
    vec3_array(w, "angular_velocity", frame.omega)?;
    array_begin(w, "material", "UInt32", 1)?;
    join_lines(w, frame.material.iter())?;
    array_end(w)?;
    array_begin(w, "kind", "UInt32", 1)?;
    join_lines(w, frame.kind.iter())?;
    array_end(w)?;
    writeln!(w, "      </PointData>")?;

    points(w, frame.pos)?;

    writeln!(w, "      <Cells>")?;
    array_begin(w, "connectivity", "Int64", 1)?;
    join_lines(w, 0..n)?;
    array_end(w)?;
    array_begin(w, "offsets", "Int64", 1)?;
    join_lines(w, 1..=n)?;
    array_end(w)?;
    array_begin(w, "types", "UInt8", 1)?;
    join_lines(w, (0..n).map(|_| VTK_VERTEX))?;
    array_end(w)?;
    writeln!(w, "      </Cells>")?;
    vtu_end(w)
}

/// The `.pvd` collection listing every `(time, file)` entry.
fn write_pvd<W: Write>(w: &mut W, entries: &[(f64, String)]) -> io::Result<()> {
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(
        w,
        "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">"
    )?;
    writeln!(w, "  <Collection>")?;
    for (time, file) in entries {
        writeln!(
            w,
            "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{}\"/>",
            Sci(*time),
            xml_escape(file)
        )?;
    }
    writeln!(w, "  </Collection>")?;
    writeln!(w, "</VTKFile>")
}

/// The `(time, file)` entries of a `.pvd` index that [`write_pvd`] wrote.
fn read_pvd(text: &str) -> Vec<(f64, String)> {
    let attr = |line: &str, key: &str| -> Option<String> {
        let rest = &line[line.find(&format!("{key}=\""))? + key.len() + 2..];
        Some(rest[..rest.find('"')?].to_string())
    };
    text.lines()
        .filter_map(|l| {
            let t = attr(l, "timestep")?.parse().ok()?;
            Some((t, attr(l, "file")?))
        })
        .collect()
}

/// The `TimeValue` field of a particle `.vtu` (written before its piece, so in the first
/// lines), `None` when it has none.
fn time_value(path: &Path) -> Option<f64> {
    use std::io::Read;
    let mut head = vec![0u8; 1024];
    let n = fs::File::open(path).ok()?.read(&mut head).ok()?;
    let head = String::from_utf8_lossy(&head[..n]);
    let at = head.find("Name=\"TimeValue\"")?;
    let rest = &head[at..];
    let value = &rest[rest.find('>')? + 1..];
    value[..value.find('<')?].trim().parse().ok()
}

/// Opening tags of an UnstructuredGrid file with a single piece, and the time of a frame
/// as its `TimeValue` field (ParaView reads it; a resume rebuilds the index from it).
fn vtu_begin<W: Write>(
    w: &mut W,
    points: usize,
    cells: usize,
    time: Option<f64>,
) -> io::Result<()> {
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(
        w,
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
    )?;
    writeln!(w, "  <UnstructuredGrid>")?;
    if let Some(t) = time {
        writeln!(w, "    <FieldData>")?;
        writeln!(
            w,
            "      <DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">{}</DataArray>",
            Sci(t)
        )?;
        writeln!(w, "    </FieldData>")?;
    }
    writeln!(
        w,
        "    <Piece NumberOfPoints=\"{points}\" NumberOfCells=\"{cells}\">"
    )
}

/// Closing tags matching [`vtu_begin`].
fn vtu_end<W: Write>(w: &mut W) -> io::Result<()> {
    writeln!(w, "    </Piece>")?;
    writeln!(w, "  </UnstructuredGrid>")?;
    writeln!(w, "</VTKFile>")
}

/// The `<Points>` block for `coords`.
fn points<W: Write>(w: &mut W, coords: &[[f64; 3]]) -> io::Result<()> {
    writeln!(w, "      <Points>")?;
    vec3_array(w, "Points", coords)?;
    writeln!(w, "      </Points>")
}

/// A three-component Float64 data array, one tuple per line.
fn vec3_array<W: Write>(w: &mut W, name: &str, rows: &[[f64; 3]]) -> io::Result<()> {
    array_begin(w, name, "Float64", 3)?;
    for v in rows {
        writeln!(w, "{} {} {}", Sci(v[0]), Sci(v[1]), Sci(v[2]))?;
    }
    array_end(w)
}

/// Opening tag of an ASCII `<DataArray>`.
fn array_begin<W: Write>(w: &mut W, name: &str, ty: &str, components: usize) -> io::Result<()> {
    writeln!(
        w,
        "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"ascii\">"
    )
}

/// Closing tag of a `<DataArray>`.
fn array_end<W: Write>(w: &mut W) -> io::Result<()> {
    writeln!(w, "        </DataArray>")
}

/// Write values separated by spaces, a few per line to keep lines short.
fn join_lines<W: Write, T: Display>(w: &mut W, values: impl Iterator<Item = T>) -> io::Result<()> {
    let mut any = false;
    for (i, v) in values.enumerate() {
        let sep = if i == 0 {
            ""
        } else if i % 12 == 0 {
            "\n"
        } else {
            " "
        };
        write!(w, "{sep}{v}")?;
        any = true;
    }
    if any {
        writeln!(w)?;
    }
    Ok(())
}

/// An f64 shown in shortest round-trip scientific notation (e.g. `1.5e-3`).
struct Sci(f64);

impl Display for Sci {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:e}", self.0)
    }
}

/// Escape the five XML special characters for use inside an attribute value.
fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}

/// Write a file through a buffered writer into `<path>.tmp`, then rename it onto `path`.
///
/// Any error is returned with a message naming `path`; the temporary file is
/// removed on failure.
fn atomic_write<F>(path: &Path, body: F) -> io::Result<()>
where
    F: FnOnce(&mut BufWriter<fs::File>) -> io::Result<()>,
{
    let mut tmp_name = path.as_os_str().to_os_string();
    tmp_name.push(".tmp");
    let tmp = PathBuf::from(tmp_name);

    let result = (|| {
        if let Some(parent) = path.parent() {
            if !parent.as_os_str().is_empty() {
                fs::create_dir_all(parent)?;
            }
        }
        let mut w = BufWriter::with_capacity(1 << 16, fs::File::create(&tmp)?);
        body(&mut w)?;
        w.flush()?;
        drop(w);
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(|e| io::Error::new(e.kind(), format!("writing {}: {}", path.display(), e)))
}
