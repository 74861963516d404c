//! The memory a scene needs, worked out from its specs before anything is generated, and
//! the refusal of a scene that cannot fit (a 1000³ lattice, a fill of 10⁹ spheres or a
//! sleeve at a spacing of 0.1 µm aborted in the allocator before this check).
//!
//! [`Scene::estimate`] counts what each entry will make without making it: a lattice's
//! `count` product, a random fill's `count` or the count its `packing` implies (the same
//! arithmetic as the generator), a list's spheres, a particle file's rows (streamed, in
//! constant memory), each membrane's nodes from [`Lattice::size`] (the sizing
//! [`Lattice::cylinder`] itself uses, so the count is exact), and a mesh wall's triangles
//! (exact for a binary STL, bounded by the file size for ASCII). All counts are `f64`, so
//! no size overflows. The bytes follow from the counts with the figures below.
//!
//! [`Scene::check_memory`], called first thing by [`Scene::build`] (so by `jamdem run`
//! and `jamdem check` alike), refuses a scene whose estimate exceeds the memory available
//! (`MemAvailable` of `/proc/meminfo`; no check where that cannot be read), naming the key
//! of the entry that needs the most, and one of more particles and nodes than 32-bit ids
//! number. The environment variable `JAMDEM_MEMORY_LIMIT` (bytes, e.g. `8e9`; `inf` turns
//! the check off) replaces the machine's figure.
//!
//! # Calibration
//!
//! The model is `BASE + N (PARTICLE + pairs × PAIR) + nodes × NODE + …` (plus the bytes of
//! a particle or STL file, which is read whole), `pairs` the half-list partners a particle
//! has in a dense bed: 6 contacts and the centres within the skin at random close packing,
//! halved ([`pairs_per_particle`]; 3.4 at the 8k bench's skin of 0.1 r, where its settled
//! bed `settled_8000.txt` lists 3.15 and the random start `init_8000.txt` 0.45). A run's
//! peak is not the built simulation (`jamdem check` of a 10⁶ lattice peaks at 227 MiB,
//! about 230 B a particle) but its checkpoint: the state is copied and encoded (408 B a
//! particle in `checkpoint.bin` at 3 pairs) beside the live one, and the final one is
//! written even with `checkpoint_every = 0`. So the figures are a run's:
//!
//! - `PARTICLE` (800 B): the particle arrays (≈ 150 B), packed records (96 B), row sums,
//!   the cell grid (at most 4 cells a particle, capped in `engine/neighbor.rs`, so a
//!   sparse bounding box does not grow it), the generator's transient copies and kd-tree,
//!   and the particle's share of the checkpoint (its copy and its encoding);
//! - `PAIR` (300 B): partner, transposed index, two histories, the slot's force and state,
//!   the list kept across a rebuild, growth slack, and the pair's share of the checkpoint;
//! - `NODE` (400 B): a membrane node's lattice and sleeve (edges, triangles, their
//!   incidence lists, the per-edge force buffers), `HINGE` (500 B) its hinges with
//!   `bending = true`; `TRIANGLE` (400 B) a mesh wall's triangle; `BASE` (8 MiB) the
//!   process (binary, allocator, thread pool) with nothing in it.
//!
//! Measured with `/usr/bin/time -v target/release/jamdem run …` ("Maximum resident set
//! size"; `PATH` without `python3`, whose `stress_strain.png` plot, a child of about
//! 65 MiB, would count otherwise), 2 threads:
//!
//! | scene (shortened with `--set`) | particles | RSS | estimate |
//! |---|---|---|---|
//! | `bench_settle8k`, `stages.0.until.max_duration=2e-4 stages.1.steps=200` | 8000 | 11.6 MiB | 22 MiB |
//! | the same from `data/settled_8000.txt` (`output.checkpoint_every=50`: 17.1 MiB) | 8000 | 17.0 MiB | 22 MiB |
//! | `vpp_small`, the fill stage whole, the others at 2e-4 s (ramps 1e-4 s) | 1029 + 2280 nodes | 10.4 MiB | 15 MiB |
//! | a touching 100³ lattice (`spacing = 2 r`), 200 steps | 10⁶ | 1.34 GiB | 1.8 GiB |
//! | a random box fill of 2·10⁵ spheres (packing 0.27), 200 steps | 2·10⁵ | 168 MiB | 381 MiB |
//!
//! `BASE`, `PARTICLE` and `PAIR` fit these runs (about 5.5 MiB, 700 B and 260 B), rounded
//! up so that the estimate stays above what was measured; it is within 2× of it but for
//! the loose fill, which the estimate takes for the dense bed it settles into.
//!
//! [`Lattice::size`]: crate::engine::membrane::Lattice::size
//! [`Lattice::cylinder`]: crate::engine::membrane::Lattice::cylinder

use super::generate::fill_target;
use super::{ParticleSpec, RadiusSpec, Scene, SceneError, WallSpec};
use crate::engine::membrane::Lattice;
use std::io::{BufRead, Read};
use std::path::Path;

/// Bytes of the process whatever the scene: the binary, the allocator, the thread pool.
const BASE: f64 = 8.0 * MIB;
/// Bytes a particle (grain or node) needs besides its pair list entries.
const PARTICLE: f64 = 800.0;
/// Bytes a listed pair needs.
const PAIR: f64 = 300.0;
/// Bytes a membrane node needs besides its particle: lattice and sleeve.
const NODE: f64 = 400.0;
/// Bytes of a node's bending hinges (`bending = true`).
const HINGE: f64 = 500.0;
/// Bytes a mesh-wall triangle needs (the STL's triangles, the merged vertices, the
/// parry3d mesh and its tree).
const TRIANGLE: f64 = 400.0;

const MIB: f64 = 1024.0 * 1024.0;
const GIB: f64 = 1024.0 * MIB;

/// Most particles and membrane nodes a scene may have: ids and list offsets are 32-bit.
pub const MAX_PARTICLES: f64 = u32::MAX as f64;

/// What one entry of the scene adds to the estimate.
#[derive(Clone, Debug)]
pub struct Part {
    /// The key that sets the entry's size (`particles.0.count`, `membranes.0.spacing`).
    pub key: String,
    /// Its value as written (or as defaulted).
    pub value: String,
    /// How many particles, membrane nodes or triangles it makes.
    pub items: f64,
    /// Bytes it needs \[B\].
    pub bytes: f64,
}

/// The memory a scene needs, estimated from its specs ([`Scene::estimate`]).
#[derive(Clone, Debug)]
pub struct Estimate {
    /// Particles of the `[[particles]]` entries.
    pub grains: f64,
    /// Nodes of the membranes.
    pub nodes: f64,
    /// Triangles of the mesh walls (exact for binary STL, an upper bound for ASCII).
    pub triangles: f64,
    /// Pair-list partners assumed per particle.
    pub pairs: f64,
    /// Bytes in all, the process's own included \[B\].
    pub bytes: f64,
    /// Each entry's share, in scene order: particles, membranes, mesh walls.
    pub parts: Vec<Part>,
}

impl Estimate {
    /// `48 MiB (8000 particles)`, `1.2 GiB (1030 particles, 1431 membrane nodes)`.
    pub fn summary(&self) -> String {
        let mut what = format!("{} particles", count(self.grains));
        if self.nodes > 0.0 {
            what.push_str(&format!(", {} membrane nodes", count(self.nodes)));
        }
        if self.triangles > 0.0 {
            what.push_str(&format!(", {} mesh triangles", count(self.triangles)));
        }
        format!("{} ({what})", format_bytes(self.bytes))
    }

    /// The entry that needs the most (the one to name in a refusal).
    fn largest(&self) -> Option<&Part> {
        self.parts.iter().max_by(|a, b| a.bytes.total_cmp(&b.bytes))
    }
}

/// `48 MiB`, `37.3 GiB`, `4.6e5 GiB`.
pub fn format_bytes(b: f64) -> String {
    if b < GIB {
        format!("{:.0} MiB", (b / MIB).max(1.0))
    } else if b < 1e4 * GIB {
        format!("{:.1} GiB", b / GIB)
    } else {
        format!("{:.1e} GiB", b / GIB)
    }
}

/// `8000`, `1.0e9`.
fn count(n: f64) -> String {
    if n < 1e6 {
        format!("{n:.0}")
    } else {
        format!("{n:.1e}")
    }
}

/// Half-list partners of a particle in a dense bed whose skin is `ratio ×` the mean radius:
/// its 6 contacts and the centres within the skin shell at random close packing (0.64),
/// each pair listed once.
pub fn pairs_per_particle(ratio: f64) -> f64 {
    0.5 * (6.0 + 0.64 * ((2.0 + ratio).powi(3) - 8.0))
}

/// The memory the estimate is compared with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Memory {
    /// Bytes available \[B\].
    pub available: f64,
    /// The machine's memory in all \[B\], where known.
    pub total: Option<f64>,
    /// The figure is `JAMDEM_MEMORY_LIMIT`'s, not the machine's.
    pub from_env: bool,
}

impl Memory {
    /// `JAMDEM_MEMORY_LIMIT` if set, else this machine's `/proc/meminfo`; `None` where
    /// neither says (not Linux): then nothing is refused for its size.
    pub fn limit() -> Result<Option<Memory>, String> {
        if let Ok(v) = std::env::var("JAMDEM_MEMORY_LIMIT") {
            return match v.trim().parse::<f64>() {
                Ok(b) if b > 0.0 => Ok(Some(Memory {
                    available: b,
                    total: None,
                    from_env: true,
                })),
                _ => Err(format!(
                    "environment JAMDEM_MEMORY_LIMIT = \"{v}\": a number of bytes > 0 (e.g. 8e9; inf turns the memory check off), or unset for the machine's memory"
                )),
            };
        }
        Ok(std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|t| parse_meminfo(&t)))
    }
}

/// `MemAvailable` (else `MemFree`) and `MemTotal` of a `/proc/meminfo` text, in bytes.
pub fn parse_meminfo(text: &str) -> Option<Memory> {
    let field = |name: &str| {
        text.lines().find_map(|l| {
            let rest = l.strip_prefix(name)?.strip_prefix(':')?;
            let kb: f64 = rest.trim().trim_end_matches("kB").trim().parse().ok()?;
            Some(kb * 1024.0)
        })
    };
    let available = field("MemAvailable").or_else(|| field("MemFree"))?;
    Some(Memory {
        available,
        total: field("MemTotal"),
        from_env: false,
    })
}

/// Rows, smallest radius and radius sum of an `x y z radius` file, read in constant
/// memory (at most `len` bytes; lines beyond 4 KiB are counted without their radius);
/// rows that do not parse are counted, and left to the reader to report.
fn scan_xyzr(path: &Path, len: u64) -> Option<(f64, f64, f64)> {
    let file = std::fs::File::open(path).ok()?;
    let mut r = std::io::BufReader::with_capacity(1 << 16, file.take(len));
    let (mut rows, mut rmin, mut rsum) = (0.0, f64::INFINITY, 0.0);
    let mut line: Vec<u8> = Vec::with_capacity(4096);
    let mut long = false;
    let mut end_line = |line: &mut Vec<u8>, long: &mut bool| {
        let text = String::from_utf8_lossy(line);
        let text = text.split('#').next().unwrap_or("").trim();
        if !text.is_empty() || *long {
            rows += 1.0;
            let radius = text
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .nth(3)
                .and_then(|s| s.parse::<f64>().ok());
            if let Some(radius) = radius.filter(|x| x.is_finite() && *x > 0.0) {
                rmin = f64::min(rmin, radius);
                rsum += radius;
            }
        }
        line.clear();
        *long = false;
    };
    loop {
        let buf = r.fill_buf().ok()?;
        if buf.is_empty() {
            break;
        }
        let n = buf.len();
        for &b in buf {
            if b == b'\n' {
                end_line(&mut line, &mut long);
            } else if line.len() < 4096 {
                line.push(b);
            } else {
                long = true;
            }
        }
        r.consume(n);
    }
    end_line(&mut line, &mut long);
    Some((rows, rmin, rsum))
}

/// Triangles of an STL file of `len` bytes: exact for binary STL (84 + 50 n bytes),
/// else bounded by the shortest ASCII facet the reader takes (three `vertex x y z` lines).
fn stl_triangles(path: &Path, len: u64) -> f64 {
    let mut head = [0u8; 84];
    let binary = std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .ok()
        .map(|_| u32::from_le_bytes([head[80], head[81], head[82], head[83]]) as u64)
        .filter(|n| len == 84 + 50 * n);
    match binary {
        Some(n) => n as f64,
        None => (len / 39) as f64,
    }
}

impl Scene {
    /// The memory the scene needs, from its specs alone: nothing is generated, a particle
    /// file is streamed for its rows (see the module doc for the figures).
    pub fn estimate(&self) -> Result<Estimate, SceneError> {
        let mut parts = Vec::new();
        // Particles of each entry and their radii (smallest, and sum for the mean).
        let mut grains = Vec::new();
        let (mut rmin, mut rsum) = (f64::INFINITY, 0.0);
        let radii = |r: &RadiusSpec| match r {
            RadiusSpec::Fixed(r) => (*r, *r),
            RadiusSpec::Uniform { min, max } => (*min, 0.5 * (min + max)),
        };
        for (k, spec) in self.file.particles.iter().enumerate() {
            let key = |s: &str| format!("particles.{k}.{s}");
            let (key, value, n, lo, mean, extra) = match spec {
                ParticleSpec::List { spheres, .. } => {
                    let n = spheres.len() as f64;
                    let lo = spheres
                        .iter()
                        .map(|s| s.radius)
                        .fold(f64::INFINITY, f64::min);
                    let sum: f64 = spheres.iter().map(|s| s.radius).sum();
                    let mean = if n > 0.0 { sum / n } else { 0.0 };
                    (key("spheres"), format!("{n} spheres"), n, lo, mean, 0.0)
                }
                ParticleSpec::Lattice { count, radius, .. } => {
                    let n = count.iter().map(|c| *c as f64).product();
                    (key("count"), format!("{count:?}"), n, *radius, *radius, 0.0)
                }
                ParticleSpec::RandomBox {
                    count,
                    packing,
                    radius,
                    ..
                }
                | ParticleSpec::RandomCylinder {
                    count,
                    packing,
                    radius,
                    ..
                } => {
                    let region = spec.fill_region().expect("a random fill has a region");
                    let n = fill_target(&region, *count, *packing, radius);
                    let (lo, mean) = radii(radius);
                    let (key, value) = fill_key(&key, count, packing);
                    (key, value, n, lo, mean, 0.0)
                }
                ParticleSpec::File { path, .. } => {
                    let full = self.relative(path);
                    let value = format!("\"{path}\"");
                    // A missing file is left to the reader, which names it.
                    let (n, lo, mean, len) = match std::fs::metadata(&full) {
                        Ok(m) if !m.is_file() => {
                            return Err(self.e(
                                key("path"),
                                value,
                                "not a regular file: particles are read from a text file of `x y z radius` rows",
                            ))
                        }
                        Ok(m) => match scan_xyzr(&full, m.len()) {
                            Some((n, lo, sum)) => {
                                (n, lo, if n > 0.0 { sum / n } else { 0.0 }, m.len())
                            }
                            None => (0.0, f64::INFINITY, 0.0, 0),
                        },
                        Err(_) => (0.0, f64::INFINITY, 0.0, 0),
                    };
                    // The reader holds the whole text while it parses.
                    (key("path"), value, n, lo, mean, len as f64)
                }
            };
            rmin = rmin.min(lo);
            rsum += n * mean;
            grains.push((key, value, n, extra));
        }
        let n_grains: f64 = grains.iter().map(|g| g.2).sum();
        // Membrane nodes; the default spacing is the smallest grain radius.
        let r_grain = rmin;
        let mut sleeves = Vec::new();
        for (k, m) in self.file.membranes.iter().enumerate() {
            let (spacing, value) = match m.spacing {
                Some(s) => (s, s.to_string()),
                None => {
                    let s = if r_grain.is_finite() { r_grain } else { 1.5e-3 };
                    (s, format!("{s} (unset: the smallest grain radius)"))
                }
            };
            let (per_ring, rings) = Lattice::size(m.radius, m.length, spacing);
            let side = std::f64::consts::TAU * m.radius / per_ring;
            let n = per_ring * rings;
            rsum += n * 0.5 * side;
            sleeves.push((format!("membranes.{k}.spacing"), value, n, m.bending));
        }
        let n_nodes: f64 = sleeves.iter().map(|s| s.2).sum();
        // The pair list: partners per particle from the skin over the mean radius.
        let n_all = n_grains + n_nodes;
        let mean_r = if n_all > 0.0 { rsum / n_all } else { 0.0 };
        let skin = self.file.neighbor.skin.unwrap_or(0.2 * mean_r);
        let ratio = if mean_r > 0.0 { skin / mean_r } else { 0.2 };
        let pairs = pairs_per_particle(ratio);
        let per_particle = PARTICLE + pairs * PAIR;
        for (key, value, n, extra) in grains {
            parts.push(Part {
                key,
                value,
                items: n,
                bytes: n * per_particle + extra,
            });
        }
        for (key, value, n, bending) in sleeves {
            let per_node = per_particle + NODE + if bending { HINGE } else { 0.0 };
            parts.push(Part {
                key,
                value,
                items: n,
                bytes: n * per_node,
            });
        }
        let mut n_tri = 0.0;
        for (k, w) in self.file.walls.iter().enumerate() {
            if let WallSpec::Mesh { path, .. } = w {
                let full = self.relative(path);
                let len = std::fs::metadata(&full).map_or(0, |m| m.len());
                let n = if len > 0 {
                    stl_triangles(&full, len)
                } else {
                    0.0
                };
                n_tri += n;
                parts.push(Part {
                    key: format!("walls.{k}.path"),
                    value: format!("\"{path}\""),
                    items: n,
                    bytes: n * TRIANGLE + len as f64,
                });
            }
        }
        Ok(Estimate {
            grains: n_grains,
            nodes: n_nodes,
            triangles: n_tri,
            pairs,
            bytes: BASE + parts.iter().map(|p| p.bytes).sum::<f64>(),
            parts,
        })
    }

    /// [`Scene::estimate`], refused where the scene needs more memory than
    /// [`Memory::limit`] allows or has more particles and nodes than 32-bit ids number
    /// ([`Scene::refuse_size`]).
    pub fn check_memory(&self) -> Result<Estimate, SceneError> {
        let est = self.estimate()?;
        let mem = Memory::limit().map_err(|m| self.e("", "", m))?;
        self.refuse_size(&est, mem)?;
        Ok(est)
    }

    /// The refusal of an estimate that needs more than `mem` (no memory check without
    /// one) or makes more than [`MAX_PARTICLES`]; the error names the entry that needs
    /// the most.
    pub fn refuse_size(&self, est: &Estimate, mem: Option<Memory>) -> Result<(), SceneError> {
        let refuse = |why: String| {
            let (key, value) = est.largest().map_or((String::new(), String::new()), |p| {
                (p.key.clone(), p.value.clone())
            });
            self.e(key, value, why)
        };
        if let Some(mem) = mem.filter(|m| est.bytes > m.available) {
            let have = if mem.from_env {
                format!("JAMDEM_MEMORY_LIMIT allows {}", format_bytes(mem.available))
            } else {
                format!(
                    "this machine has {} available{}",
                    format_bytes(mem.available),
                    mem.total
                        .map_or(String::new(), |t| format!(" (of {})", format_bytes(t)))
                )
            };
            return Err(refuse(format!(
                "the scene needs about {} but {have}: make it smaller (fewer or larger particles, a coarser membrane spacing)",
                est.summary()
            )));
        }
        let n = est.grains + est.nodes;
        if n > MAX_PARTICLES {
            return Err(refuse(format!(
                "the scene makes {} particles and membrane nodes, and at most {MAX_PARTICLES:.0} are possible (ids are 32-bit); it would need about {}",
                count(n),
                format_bytes(est.bytes)
            )));
        }
        Ok(())
    }
}

/// The key and value that set a random fill's size: its `count`, else its `packing`.
fn fill_key(
    key: &impl Fn(&str) -> String,
    count: &Option<u32>,
    packing: &Option<f64>,
) -> (String, String) {
    match (count, packing) {
        (Some(c), _) => (key("count"), c.to_string()),
        (None, Some(p)) => (key("packing"), p.to_string()),
        (None, None) => (key("count"), String::new()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::MembraneSpec;

    /// A scene of a POM list of one sphere and the `[[particles]]` entry `extra`.
    fn scene(extra: &str) -> Scene {
        let text = format!(
            r#"
version = 1
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
[[particles]]
kind = "list"
material = "pom"
spheres = [{{ pos = [0.0, 0.0, 0.0], radius = 0.001 }}]
[[particles]]
{extra}
[[stages]]
name = "s"
steps = 1
"#
        );
        Scene::from_str(&text, Path::new("size.toml"), &[]).unwrap_or_else(|e| panic!("{e}"))
    }

    fn lattice(n: u32) -> Scene {
        scene(&format!(
            "kind = \"lattice\"\nmaterial = \"pom\"\norigin = [1.0, 1.0, 1.0]\nspacing = [0.01, 0.01, 0.01]\ncount = [{n}, {n}, {n}]\nradius = 0.001"
        ))
    }

    #[test]
    fn a_lattice_too_large_for_any_count_does_not_overflow() {
        let s = lattice(u32::MAX);
        let est = s.estimate().unwrap();
        assert_eq!(est.grains, 1.0 + (u32::MAX as f64).powi(3));
        assert!(est.bytes.is_finite() && est.bytes > 1e30, "{est:?}");
        // Without a memory figure the 32-bit ids still refuse it, naming the lattice.
        let e = s.refuse_size(&est, None).unwrap_err();
        assert_eq!(e.key, "particles.1.count");
        assert!(e.to_string().contains("ids are 32-bit"), "{e}");
    }

    #[test]
    fn the_refusal_names_the_largest_entry_and_both_sizes() {
        let s = lattice(100);
        let est = s.estimate().unwrap();
        assert_eq!(est.grains, 1.0 + 1e6);
        let mem = Memory {
            available: 1.5 * GIB,
            total: Some(2.0 * GIB),
            from_env: false,
        };
        let e = s.refuse_size(&est, Some(mem)).unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.key, "particles.1.count", "{msg}");
        assert!(
            msg.contains("[100, 100, 100]")
                && msg.contains("(1.0e6 particles)")
                && msg.contains("this machine has 1.5 GiB available (of 2.0 GiB)"),
            "{msg}"
        );
        let roomy = Memory {
            available: 64.0 * GIB,
            ..mem
        };
        assert!(s.refuse_size(&est, Some(roomy)).is_ok());
    }

    #[test]
    fn a_fill_by_packing_counts_what_the_generator_would() {
        // 0.3 of a 10 cm cube in spheres of 1 mm: 7.2e4; of 1 µm, 7.2e13 (beyond a u32).
        for (r, n) in [(1e-3, 71620.0), (1e-6, 7.162e13)] {
            let s = scene(&format!(
                "kind = \"random_box\"\nmaterial = \"pom\"\npacking = 0.3\nmin = [0.0, 0.0, 0.0]\nmax = [0.1, 0.1, 0.1]\nradius = {r}"
            ));
            let est = s.estimate().unwrap();
            assert!((est.grains - 1.0 - n).abs() < 1e-3 * n, "{est:?}");
            assert_eq!(est.parts[1].key, "particles.1.packing");
        }
    }

    #[test]
    fn a_membrane_counts_the_nodes_of_its_lattice() {
        let mut s = lattice(2);
        let m: MembraneSpec = toml::from_str(
            "name = \"sleeve\"\nbase = [0.0, 0.0, 0.0]\nradius = 0.0135\nlength = 0.05\nspacing = 0.0015\nthickness = 1.5e-4\nyoung = 1e7\ndensity = 950.0\nmaterial = \"pe\"",
        )
        .unwrap();
        let lat = Lattice::cylinder(m.base.into(), m.radius, m.length, 0.0015);
        s.file.membranes.push(m.clone());
        let est = s.estimate().unwrap();
        assert_eq!(est.nodes, lat.nodes.len() as f64);
        // At 0.1 µm the sleeve has 4.9e11 nodes: the estimate says so, it does not build them.
        s.file.membranes[0].spacing = Some(1e-7);
        let est = s.estimate().unwrap();
        assert!((est.nodes - 4.9e11).abs() < 0.01e11, "{est:?}");
        let e = s.refuse_size(&est, None).unwrap_err();
        assert_eq!(e.key, "membranes.0.spacing");
    }

    #[test]
    fn meminfo_reads_available_and_total() {
        let text = "MemTotal:       24683536 kB\nMemFree:        17887284 kB\nMemAvailable:   22372600 kB\n";
        let m = parse_meminfo(text).unwrap();
        assert_eq!(m.available, 22372600.0 * 1024.0);
        assert_eq!(m.total, Some(24683536.0 * 1024.0));
        let old = "MemTotal: 1000 kB\nMemFree: 500 kB\n";
        assert_eq!(parse_meminfo(old).unwrap().available, 500.0 * 1024.0);
        assert_eq!(parse_meminfo("nothing here"), None);
    }

    #[test]
    fn sizes_print_in_mib_then_gib() {
        assert_eq!(format_bytes(48.2 * MIB), "48 MiB");
        assert_eq!(format_bytes(37.34 * GIB), "37.3 GiB");
        assert_eq!(format_bytes(4.6e5 * GIB), "4.6e5 GiB");
        assert_eq!(count(8000.0), "8000");
        assert_eq!(count(1e9), "1.0e9");
    }

    #[test]
    fn a_dense_bed_lists_three_to_four_partners() {
        assert!((3.0..4.0).contains(&pairs_per_particle(0.1)));
        assert!((3.0..4.0).contains(&pairs_per_particle(0.2)));
        assert!(pairs_per_particle(2.0) > 15.0);
    }
}
