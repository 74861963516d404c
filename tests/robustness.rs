//! Robustness (issue 16): random and partly invalid inputs must be refused with a
//! message, never crash, hang, or give non-finite output.
//!
//! What is generated, and how many cases each property runs by default (`cargo test`
//! and CI); `PROPTEST_CASES=N` sets every property's count instead:
//!
//! | property | input | cases |
//! |---|---|---|
//! | `scene_edits_via_cli` | one of 7 tiny valid scenes (one sphere; `two_sphere`; `incline`; `box_stress` with 8 grains; grains from a file above an STL floor; a lattice, a random cylinder fill, box and cylinder walls, two materials and an interaction; a small membrane sleeve) with 1–3 keys set, each to a value of the key's type (the scene's value times 0, −1, 0.5 … 1e±300; 0, −1, 5e-324, 1e±300, `nan`, `inf`, `-inf`; counts ± 1, × 10, `u32::MAX`, 1e10; the scene's other names, `""`, `a/b`, `../..`, `/dev/zero`; one component of a vector changed so) or, one time in five, from a general mix (wrong types, empty strings, odd paths, arrays and tables of the wrong shape, random floats, integers and strings); each edit by `--set KEY=VALUE` or by rewriting the key's line in the TOML text | 256 |
//! | `damaged_checkpoint_is_refused` | `checkpoint.bin` of `scenes/two_sphere.toml` halted at step 300, with 1–6 byte mutations (bit flips, set, inserted and deleted bytes, duplicated spans, truncation, NaN/inf/`0xFF…`/4e9 words written over it) | 64 |
//! | `random_checkpoint_is_refused` | `checkpoint.bin` replaced by 0–600 random bytes | 32 |
//! | `scene_parser_random_bytes` | 0–2 KiB of random bytes, to `Scene::from_str` (as lossy UTF-8) and to `Scene::load` (the raw bytes in a file) | 1024 |
//! | `scene_parser_mutated_scenes` | the 7 scenes above, `scenes/vpp_small.toml` and `scenes/membrane_inflate.toml` with 1–8 byte mutations (text tokens too: `nan`, `1e999`, brackets, quotes, `=`, NUL, BOM), to both | 1024 |
//! | `scene_overrides_random` | one of those scenes with 1–4 `--set` strings (known keys with values from the mixes, and random text), through `Scene::from_str` | 1024 |
//! | `stl_reader_bytes` | random bytes, and a valid ASCII and a valid binary STL (2 facets) with 1–8 mutations, to `engine::walls::read_stl`, then `engine::walls::make_mesh` on what it accepts (as a scene's mesh wall does) | 1024 |
//! | `particle_file_reader_bytes` | random bytes, and a valid `x y z radius` file with 1–8 mutations, to `scene::read_xyzr` | 1024 |
//!
//! Plain tests beside them: every base scene passes `check` and a short `run`; an STL
//! header that claims 4e9, 2^31 or `u32::MAX` triangles on a short file is refused
//! without a large allocation; a binary STL of no triangle is refused by `check` with a
//! message; `/dev/zero`, `/` and a missing file as the particle file or the STL are
//! refused by `check` with a message (not read until memory runs out).
//!
//! The CLI properties run the real binary (`CARGO_BIN_EXE_jamdem`) with a 20 s wall-clock
//! limit per command (past it: killed, "hang") under `ulimit -v` of 2 GiB (an allocation
//! bomb aborts instead of taking the machine's memory, and counts as a failure). A command
//! passes when it exits 0, or exits non-zero with a message on stderr; it fails on a panic
//! (exit 101 or "panicked" on stderr), a death by signal (SIGABRT included), a hang, a
//! NaN or infinity printed by `check`, or, after a successful `run`, one in any CSV file
//! of the run folder. `run` goes with `--threads 1 --halt-at-step 200`. A damaged
//! checkpoint must be refused: `run --resume` exits non-zero with a message, unless the
//! mutations left the file byte-identical, when it must succeed with the undamaged
//! resume's `final.csv`.
//!
//! The in-process readers are called directly, so a panic fails the property, and a
//! counting global allocator fails it when one allocation exceeds 64 MiB (the inputs are
//! at most a few kB); an allocation over 1 GiB is refused outright (the test binary then
//! aborts with "memory allocation of N bytes failed").
//!
//! The cases are the same on every run (seed [`SEED`]) unless `PROPTEST_RNG_SEED` is
//! set. More cases: `PROPTEST_CASES=10000 cargo test --release --test robustness` (the
//! `test` profile is optimised too, so `PROPTEST_CASES=10000 cargo test --test
//! robustness` runs as fast without the release build); with `ROBUSTNESS_SURVEY=1` the
//! CLI properties print every failing case and go on instead of stopping at the first.
//! Failures are persisted to `tests/proptest-regressions/robustness.txt`, which is
//! committed: its seeds are replayed first on every run. Shrinking is bounded (at most
//! 64 steps and 2 minutes for the CLI properties, 1024 steps and 1 minute in process).

mod common;

use jamdem::engine::walls::{make_mesh, read_stl};
use jamdem::scene::{read_xyzr, Scene};
use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

// ---------------------------------------------------------------------------------------
// Allocation accounting for the in-process readers.

/// The system allocator, recording the largest single request made by each thread.
struct Counting;

/// An allocation above this is refused (null: the process aborts with a message) so that
/// an allocation bomb cannot take the shared machine's memory.
const HARD_CAP: usize = 1 << 30;

/// The largest allocation an in-process reader may make on inputs of a few kB.
const ALLOCATION_BOUND: usize = 64 << 20;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = LARGEST.try_with(|c| {
        if size > c.get() {
            c.set(size)
        }
    });
}

// SAFETY: every call is forwarded to `System` with the same arguments; the wrapper only
// records sizes (in a const-initialised thread-local without a destructor) and refuses
// requests above HARD_CAP by returning null, as an allocator may.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        if layout.size() > HARD_CAP {
            return std::ptr::null_mut();
        }
        System.alloc(layout)
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        if layout.size() > HARD_CAP {
            return std::ptr::null_mut();
        }
        System.alloc_zeroed(layout)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        if new_size > HARD_CAP {
            return std::ptr::null_mut();
        }
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Run `f` and return its result with the largest single allocation it made [bytes].
fn largest_allocation<R>(f: impl FnOnce() -> R) -> (R, usize) {
    LARGEST.with(|c| c.set(0));
    let r = f();
    (r, LARGEST.with(|c| c.get()))
}

fn check_allocation(what: &str, largest: usize, input_len: usize) -> Result<(), TestCaseError> {
    prop_assert!(
        largest <= ALLOCATION_BOUND,
        "{what}: one allocation of {largest} bytes for an input of {input_len} bytes \
         (bound {ALLOCATION_BOUND}): a size read from the input is trusted"
    );
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Proptest settings.

/// `PROPTEST_CASES` if set, else `default` (`ProptestConfig::with_cases` alone would
/// ignore the variable).
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// The seed of every property unless `PROPTEST_RNG_SEED` gives one: CI runs the same
/// cases each time (issue 16).
const SEED: u64 = 16;

fn config(default_cases: u32, cli: bool) -> ProptestConfig {
    let base = ProptestConfig::default();
    let rng_seed = if std::env::var_os("PROPTEST_RNG_SEED").is_some() {
        base.rng_seed
    } else {
        RngSeed::Fixed(SEED)
    };
    ProptestConfig {
        cases: cases(default_cases),
        rng_seed,
        // A failing CLI case may be a 20 s hang: bound the shrinking.
        max_shrink_iters: if cli { 64 } else { 1024 },
        max_shrink_time: if cli { 120_000 } else { 60_000 },
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/robustness.txt",
        ))),
        ..base
    }
}

/// With `ROBUSTNESS_SURVEY=1` (triage), a CLI property prints each failing case to stderr
/// and goes on, so that one run lists every kind of failure instead of the first.
fn survey(r: Result<(), TestCaseError>) -> Result<(), TestCaseError> {
    match r {
        Err(e) if std::env::var_os("ROBUSTNESS_SURVEY").is_some() => {
            eprintln!("SURVEY FAILURE\n{e}\nEND SURVEY FAILURE");
            Ok(())
        }
        r => r,
    }
}

// ---------------------------------------------------------------------------------------
// Byte mutations.

/// Tokens inserted into or written over text inputs.
const TEXT_TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "-",
    "0",
    "-1",
    "1e999",
    "1e-999",
    "99999999999999999999",
    "4294967295",
    "\"",
    "'",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    ".",
    "\n",
    "\r\n",
    "#",
    "\0",
    "\u{feff}",
    "é",
    "[[",
    "]]",
    "\"\"\"",
    " ",
    "e",
    "x",
    "/",
    "..",
];

/// Words written over binary inputs (little-endian f32/f64/u32/u64 specials).
const BINARY_TOKENS: &[&[u8]] = &[
    &[0x00, 0x00, 0xc0, 0x7f],                         // f32 NaN
    &[0x00, 0x00, 0x80, 0x7f],                         // f32 +inf
    &[0x00, 0x00, 0x80, 0xff],                         // f32 -inf
    &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf8, 0x7f], // f64 NaN
    &[0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xf0, 0x7f], // f64 +inf
    &[0xff, 0xff, 0xff, 0xff],
    &[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
    &[0xff, 0xff, 0xff, 0x7f, 0x00, 0x00, 0x00, 0x00],
    &[0x00, 0x00, 0x00, 0x00],
    &[0x00, 0x28, 0x6b, 0xee], // 4e9 as u32
    &[0x01],
];

#[derive(Debug, Clone)]
enum Mutation {
    /// Flip one bit.
    Flip(Index, u8),
    /// Set one byte.
    Set(Index, u8),
    /// Insert one byte.
    Insert(Index, u8),
    /// Delete one byte.
    Delete(Index),
    /// Duplicate a span (at most 64 bytes) after itself.
    Duplicate(Index, u8),
    /// Cut the input here.
    Truncate(Index),
    /// Insert a token.
    InsertToken(Index, Index),
    /// Write a token over the bytes here (same length).
    OverwriteToken(Index, Index),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::Flip(i, b)),
        2 => (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Mutation::Set(i, b)),
        2 => (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Mutation::Insert(i, b)),
        2 => any::<Index>().prop_map(Mutation::Delete),
        1 => (any::<Index>(), 1u8..64).prop_map(|(i, n)| Mutation::Duplicate(i, n)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Mutation::InsertToken(i, t)),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Mutation::OverwriteToken(i, t)),
    ]
}

fn mutations(max: usize) -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..=max)
}

/// `base` with `muts` applied in order; `binary` picks the token set.
fn mutate(base: &[u8], muts: &[Mutation], binary: bool) -> Vec<u8> {
    let mut b = base.to_vec();
    let token = |t: &Index| -> Vec<u8> {
        if binary {
            t.get(BINARY_TOKENS).to_vec()
        } else {
            t.get(TEXT_TOKENS).as_bytes().to_vec()
        }
    };
    for m in muts {
        let len = b.len();
        // Positions in 0..len (0..=len for inserts); an empty input only takes inserts.
        let at = |i: &Index| if len == 0 { 0 } else { i.index(len) };
        let at_end = |i: &Index| i.index(len + 1);
        match m {
            Mutation::Flip(i, bit) if len > 0 => b[at(i)] ^= 1 << bit,
            Mutation::Set(i, v) if len > 0 => b[at(i)] = *v,
            Mutation::Insert(i, v) => b.insert(at_end(i), *v),
            Mutation::Delete(i) if len > 0 => {
                b.remove(at(i));
            }
            Mutation::Duplicate(i, n) if len > 0 => {
                let s = at(i);
                let e = (s + *n as usize).min(len);
                let span = b[s..e].to_vec();
                b.splice(e..e, span);
            }
            Mutation::Truncate(i) => b.truncate(at(i)),
            Mutation::InsertToken(i, t) => {
                let p = at_end(i);
                b.splice(p..p, token(t));
            }
            Mutation::OverwriteToken(i, t) if len > 0 => {
                let p = at(i);
                for (k, byte) in token(t).into_iter().enumerate() {
                    if p + k < b.len() {
                        b[p + k] = byte;
                    }
                }
            }
            _ => {}
        }
    }
    b
}

// ---------------------------------------------------------------------------------------
// The base scenes and their files.

/// `x y z radius` rows of the `file_mesh` scene's grains.
const GRAINS: &str = "# x y z radius\n0.0 0.0 0.002 0.0015\n0.004, 0.0, 0.0025, 0.0015\n";

/// A 20 × 20 mm square floor at z = 0 (in mm), two facets, ASCII.
const FLOOR_STL: &str = "solid floor
  facet normal 0 0 1
    outer loop
      vertex -10 -10 0
      vertex 10 -10 0
      vertex 10 10 0
    endloop
  endfacet
  facet normal 0 0 1
    outer loop
      vertex -10 -10 0
      vertex 10 10 0
      vertex -10 10 0
    endloop
  endfacet
endsolid floor
";

/// The same floor as a binary STL.
fn floor_stl_binary() -> Vec<u8> {
    let tris: [[[f32; 3]; 3]; 2] = [
        [[-10.0, -10.0, 0.0], [10.0, -10.0, 0.0], [10.0, 10.0, 0.0]],
        [[-10.0, -10.0, 0.0], [10.0, 10.0, 0.0], [-10.0, 10.0, 0.0]],
    ];
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        for x in [0.0f32, 0.0, 1.0] {
            b.extend_from_slice(&x.to_le_bytes());
        }
        for v in t {
            for x in v {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

/// Keys every base scene has (or that are wrong in every one of them).
const COMMON_KEYS: &[&str] = &[
    "version",
    "name",
    "seed",
    "gravity",
    "gravity.2",
    "time.step",
    "time.safety",
    "time.mass_scale",
    "neighbor.skin",
    "limits.max_overlap_ratio",
    "limits.max_step_travel_ratio",
    "contact.rolling",
    "contact.rolling_stiffness",
    "contact.rolling_history",
    "contact.tension",
    "contact.damping",
    "contact.tangential_history",
    "contact.wall_geometry",
    "materials.0.name",
    "materials.0.young",
    "materials.0.poisson",
    "materials.0.density",
    "materials.0.friction",
    "materials.0.restitution",
    "materials.0.rolling_friction",
    "materials",
    "particles.0.kind",
    "particles.0.material",
    "stages.0.name",
    "stages.0.steps",
    "stages.0.duration",
    "stages.0.until",
    "stages.0.friction",
    "stages.0.rolling_friction",
    "stages.0.radius_scale",
    "stages.0.save_state",
    "stages.0.role",
    "stages.0.remove_walls",
    "stages",
    "output.series_every",
    "output.snapshot_every",
    "output.vtk_every",
    "output.checkpoint_every",
    "output.probe_every",
    "output.probes",
    "output.stress_box",
    "experiment",
    "nonexistent_key",
];

const LIST_KEYS: &[&str] = &[
    "particles.0.spheres",
    "particles.0.spheres.0",
    "particles.0.spheres.0.pos",
    "particles.0.spheres.0.pos.0",
    "particles.0.spheres.0.radius",
    "particles.0.spheres.0.vel",
    "particles.0.spheres.0.omega",
    "particles.0.spheres.0.prescribed",
];

const PLANE_KEYS: &[&str] = &[
    "walls.0.kind",
    "walls.0.name",
    "walls.0.point",
    "walls.0.normal",
    "walls.0.normal.2",
    "walls.0.material",
    "walls.0.friction",
    "walls.0.restitution",
];

/// A base scene: its name, its text, and the keys worth setting in it.
struct Base {
    name: &'static str,
    text: fn() -> String,
    keys: &'static [&'static [&'static str]],
}

fn minimal() -> String {
    format!("{}\n[output]\nseries_every = 1\n", common::minimal_scene())
}

fn two_sphere() -> String {
    include_str!("../scenes/two_sphere.toml").to_string()
}

fn incline() -> String {
    include_str!("../scenes/incline.toml").to_string()
}

fn box_stress() -> String {
    let t = include_str!("../scenes/box_stress.toml");
    assert!(t.contains("count = 250"));
    t.replace("count = 250", "count = 8")
}

fn file_mesh() -> String {
    format!(
        r#"version = 1
name = "file_mesh"
gravity = [0.0, 0.0, -9.81]
{}
[[particles]]
kind = "file"
material = "pom"
path = "grains.txt"

[[walls]]
kind = "mesh"
name = "floor"
path = "floor.stl"
scale = 0.001

[[stages]]
name = "drop"
steps = 300

[output]
series_every = 50
probes = ["0.z", "floor.fz"]
"#,
        common::POM
    )
}

fn lattice_box() -> String {
    format!(
        r#"version = 1
name = "lattice_box"
seed = 2
{}
[[materials]]
name = "steel"
young = 2.0e11
poisson = 0.3
density = 7800.0

[[interactions]]
materials = ["pom", "steel"]
friction = 0.2
restitution = 0.4
rolling_friction = 0.0

[[particles]]
kind = "lattice"
material = "pom"
origin = [0.003, 0.003, 0.003]
spacing = [0.004, 0.004, 0.004]
count = [2, 2, 2]
radius = 0.0015
vel = [0.1, 0.0, 0.0]

[[particles]]
kind = "random_cylinder"
material = "steel"
count = 3
base = [0.02, 0.02, 0.016]
cylinder_radius = 0.005
length = 0.01
radius = {{ min = 0.001, max = 0.0012 }}

[[walls]]
kind = "box"
name = "box"
min = [0.0, 0.0, 0.0]
max = [0.03, 0.03, 0.03]
open = ["zhi"]
material = "steel"

[[walls]]
kind = "cylinder"
name = "can"
base = [0.02, 0.02, 0.0]
axis = [0.0, 0.0, 1.0]
radius = 0.0065
length = 0.014
contact = "outside"

[[stages]]
name = "settle"
until = {{ kinetic_energy_below = 1e-12, check_every = 50, max_duration = 1e-4 }}

[[stages]]
name = "press"
steps = 100
[stages.walls.box_xhi]
velocity = [-0.01, 0.0, 0.0]

[output]
series_every = 20
stress_box = {{ min = [0.0, 0.0, 0.0], max = [0.012, 0.012, 0.012] }}
"#,
        common::POM
    )
}

fn membrane() -> String {
    format!(
        r#"version = 1
name = "membrane"
{}
[[materials]]
name = "pe"
young = 1.0e7
poisson = 0.45
density = 950.0

[[particles]]
kind = "list"
material = "pom"
spheres = [{{ pos = [0.0, 0.0, 0.005], radius = 0.0015 }}]

[[membranes]]
name = "sleeve"
base = [0.0, 0.0, 0.0]
radius = 0.005
length = 0.01
spacing = 0.0025
thickness = 1.5e-4
young = 1.0e7
density = 950.0
material = "pe"
pressure = -500.0

[[stages]]
name = "inflate"
duration = 1e-3
[stages.membranes.sleeve]
pressure = -800.0
ramp = 1e-4

[output]
series_every = 20
checkpoint_every = 0
"#,
        common::POM
    )
}

const BASES: &[Base] = &[
    Base {
        name: "minimal",
        text: minimal,
        keys: &[COMMON_KEYS, LIST_KEYS],
    },
    Base {
        name: "two_sphere",
        text: two_sphere,
        keys: &[
            COMMON_KEYS,
            LIST_KEYS,
            &["particles.0.spheres.1.radius", "particles.0.spheres.1.pos"],
        ],
    },
    Base {
        name: "incline",
        text: incline,
        keys: &[COMMON_KEYS, LIST_KEYS, PLANE_KEYS],
    },
    Base {
        name: "box_stress",
        text: box_stress,
        keys: &[
            COMMON_KEYS,
            PLANE_KEYS,
            &[
                "particles.0.count",
                "particles.0.radius",
                "particles.0.min",
                "particles.0.max",
                "particles.0.max.1",
                "particles.0.packing",
                "particles.0.insert_scale",
                "particles.0.seed",
                "walls.top.point",
                "walls.top.normal",
                "stages.press.walls.top.velocity",
                "stages.press.walls.top.times",
                "stages.press.walls.top.displacements",
                "stages.press.walls.top.servo",
                "stages.press.walls.nowhere.velocity",
                "stages.hold.until.check_every",
                "stages.hold.until.unbalanced_force_below",
                "stages.hold.until.max_duration",
                "stages.1.duration",
                "output.stress_box.max",
            ],
        ],
    },
    Base {
        name: "file_mesh",
        text: file_mesh,
        keys: &[
            COMMON_KEYS,
            &[
                "particles.0.path",
                "walls.0.path",
                "walls.0.scale",
                "walls.0.kind",
                "walls.floor.material",
                "walls.floor.friction",
                "stages.drop.walls.floor.velocity",
            ],
        ],
    },
    Base {
        name: "lattice_box",
        text: lattice_box,
        keys: &[
            COMMON_KEYS,
            &[
                "materials.1.young",
                "materials.1.name",
                "particles.0.count",
                "particles.0.count.0",
                "particles.0.spacing",
                "particles.0.origin",
                "particles.0.radius",
                "particles.0.vel",
                "particles.1.count",
                "particles.1.packing",
                "particles.1.cylinder_radius",
                "particles.1.length",
                "particles.1.radius",
                "particles.1.radius.max",
                "particles.1.base",
                "interactions.0.materials",
                "interactions.0.friction",
                "interactions.0.restitution",
                "walls.0.min",
                "walls.0.max",
                "walls.0.open",
                "walls.0.material",
                "walls.1.radius",
                "walls.1.length",
                "walls.1.axis",
                "walls.1.contact",
                "stages.1.walls.box_xhi.velocity",
                "stages.1.walls.can.velocity",
                "stages.1.remove_walls",
                "stages.settle.until.check_every",
                "stages.settle.until.max_duration",
                "output.stress_box.min",
            ],
        ],
    },
    Base {
        name: "membrane",
        text: membrane,
        keys: &[
            COMMON_KEYS,
            &[
                "membranes.0.name",
                "membranes.0.base",
                "membranes.0.radius",
                "membranes.0.length",
                "membranes.0.spacing",
                "membranes.0.thickness",
                "membranes.0.young",
                "membranes.0.density",
                "membranes.0.material",
                "membranes.0.pressure",
                "membranes.0.damping",
                "membranes.0.clamp_ends",
                "membranes.0.clamp_to",
                "membranes.0.clamp_radial",
                "membranes.0.springs",
                "membranes.0.bending",
                "stages.0.membranes.sleeve.pressure",
                "stages.0.membranes.sleeve.ramp",
                "stages.0.membranes.sleeve.hold",
                "limits.max_overlap_ratio_membrane",
                "experiment.kind",
                "experiment.membrane",
            ],
        ],
    },
];

fn base_keys(b: &Base) -> Vec<&'static str> {
    b.keys.iter().flat_map(|k| k.iter().copied()).collect()
}

/// Write the scene and the files it names into `dir`; return the scene's path.
fn write_case(dir: &Path, text: &str) -> PathBuf {
    fs::write(dir.join("grains.txt"), GRAINS).unwrap();
    fs::write(dir.join("floor.stl"), FLOOR_STL).unwrap();
    let path = dir.join("scene.toml");
    fs::write(&path, text).unwrap();
    path
}

// ---------------------------------------------------------------------------------------
// Values.

/// TOML value texts: valid, boundary, non-finite, wrong types, odd strings and shapes.
const VALUES: &[&str] = &[
    // numbers
    "0",
    "-1",
    "1",
    "2",
    "3",
    "0.5",
    "0.3",
    "0.99",
    "1.5",
    "-0.0",
    "1e-300",
    "5e-324",
    "1e300",
    "-1e300",
    "1.7976931348623157e308",
    "1e-9",
    "1e-5",
    "0.0015",
    "0.01",
    "0.1",
    "2.9e9",
    "1410.0",
    "100",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "+inf",
    // counts
    "4294967295",
    "4294967296",
    "1000000000",
    "10000000000",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551615",
    "-5",
    // strings
    "\"\"",
    "\"pom\"",
    "\"steel\"",
    "\"pe\"",
    "\"rigid\"",
    "\"auto\"",
    "\"a/b\"",
    "\"..\"",
    "\"../..\"",
    "\"../../../../../etc/passwd\"",
    "\"/\"",
    "\"/dev/zero\"",
    "\"/nonexistent/x\"",
    "\"grains.txt\"",
    "\"floor.stl\"",
    "\"scene.toml\"",
    "\"load\"",
    "\"prepare\"",
    "\"plane\"",
    "\"box\"",
    "\"list\"",
    "\"lattice\"",
    "\"file\"",
    "\"mesh\"",
    "\"random_box\"",
    "\"linear\"",
    "\"free\"",
    "\"inside\"",
    "\"outside\"",
    "\"vpp\"",
    "\"sleeve\"",
    "\"\\u0000\"",
    "\"\u{00e9}\u{4e2d}\"",
    "plain",
    "",
    // booleans
    "true",
    "false",
    // arrays
    "[]",
    "[0.0, 0.0, 0.0]",
    "[1.0, 0.0, 0.0]",
    "[0.0, 0.0, 1.0]",
    "[0.0, 0.0, -9.81]",
    "[0, 0, 0]",
    "[nan, 0.0, 0.0]",
    "[inf, inf, inf]",
    "[1e300, 1e300, 1e300]",
    "[-1e300, 0.0, 1e300]",
    "[1e-300, 1e-300, 1e-300]",
    "[1, 2]",
    "[1, 2, 3, 4]",
    "[2, 2, 2]",
    "[1000, 1000, 1000]",
    "[4294967295, 4294967295, 4294967295]",
    "[[0.0, 0.0, 0.0]]",
    "[[0.0, 0.0, 0.0], [0.0, 0.0, -1e-3]]",
    "[0.0, 1e-5]",
    "[1e-5, 0.0]",
    "[\"bottom\", \"top\"]",
    "[\"zhi\"]",
    "[\"xlo\", \"xlo\", \"nope\"]",
    "[\"0.x\", \"nope.q\"]",
    "[\"a\", \"a\"]",
    "[\"pom\", \"pom\"]",
    "[\"pom\"]",
    "[{}]",
    // tables
    "{}",
    "{ min = 0.001, max = 0.002 }",
    "{ min = 0.002, max = 0.001 }",
    "{ min = nan, max = inf }",
    "{ kinetic_energy_below = 1e-9, check_every = 1, max_duration = 1e-4 }",
    "{ unbalanced_force_below = 0.0, check_every = 0 }",
    "{ servo_error_below = 1e-3 }",
    "{ min = [0.0, 0.0, 0.0], max = [0.01, 0.01, 0.01] }",
    "{ min = [0.01, 0.01, 0.01], max = [0.0, 0.0, 0.0] }",
    "{ force = 0.0, gain = 1e-3, max_speed = 0.1 }",
    "{ force = nan, gain = 1e300, max_speed = -1.0 }",
    "{ pos = [0.0, 0.0, 0.0], radius = 0.001 }",
    "{ name = \"x\", steps = 1 }",
];

/// A float as TOML writes it (`nan`, `inf`, `-inf`, else `1.5e-3` style).
fn toml_float(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x == f64::INFINITY {
        "inf".into()
    } else if x == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        format!("{x:e}")
    }
}

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => select(VALUES).prop_map(String::from),
        1 => any::<f64>().prop_map(toml_float),
        1 => (1u32..10, -330i32..330).prop_map(|(m, e)| format!("{m}e{e}")),
        1 => (-1.0f64..1.0).prop_map(toml_float),
        1 => any::<i64>().prop_map(|i| i.to_string()),
        // (no `nan` or `inf` in a name: `check` prints names, and a NaN is looked for)
        1 => "[a-z0-9/._ -]{0,10}"
            .prop_map(|s| format!("\"{}\"", s.replace("nan", "n-a").replace("inf", "i-f"))),
    ]
}

// ---------------------------------------------------------------------------------------
// Running the binary.

/// Wall-clock limit of one command.
const TIMEOUT: Duration = Duration::from_secs(20);

/// Address-space limit of the child [KiB] (`ulimit -v`): 2 GiB.
const CHILD_VM_KIB: u64 = 2 << 20;

/// What a command did.
#[derive(Debug)]
struct Outcome {
    command: String,
    /// Exit code, or None when killed by a signal.
    code: Option<i32>,
    signal: Option<i32>,
    hung: bool,
    stdout: String,
    stderr: String,
}

impl Outcome {
    fn ok(&self) -> bool {
        self.code == Some(0)
    }

    /// Why this outcome is a failure (a panic, a signal, a hang, no message), if it is.
    fn failure(&self) -> Option<String> {
        // The head: the message (and a panic's location) come first.
        let head = |s: &str| s.trim().chars().take(2500).collect::<String>();
        let why = if self.hung {
            format!("hang: still running after {} s (killed)", TIMEOUT.as_secs())
        } else if let Some(sig) = self.signal {
            let name = match sig {
                6 => " (SIGABRT: an allocation failed, or an abort)",
                9 => " (SIGKILL: out of memory?)",
                11 => " (SIGSEGV: stack overflow?)",
                _ => "",
            };
            format!("killed by signal {sig}{name}")
        } else if self.code == Some(101) || self.stderr.contains("panicked") {
            "panic".to_string()
        } else if !self.ok() && self.stderr.trim().is_empty() {
            format!("exit code {:?} with no message on stderr", self.code)
        } else {
            return None;
        };
        Some(format!(
            "{why}\ncommand: {}\nexit: {:?}\nstderr (head):\n{}\nstdout (head):\n{}",
            self.command,
            self.code,
            head(&self.stderr),
            head(&self.stdout)
        ))
    }
}

/// Run `jamdem ARGS` in `dir` under the time and memory limits, output to files in `dir`.
fn jamdem(dir: &Path, args: &[OsString]) -> Outcome {
    use std::os::unix::process::ExitStatusExt;
    let bin = env!("CARGO_BIN_EXE_jamdem");
    let (out_path, err_path) = (dir.join("stdout.txt"), dir.join("stderr.txt"));
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {CHILD_VM_KIB} 2>/dev/null; exec \"$0\" \"$@\""
        ))
        .arg(bin)
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(fs::File::create(&out_path).unwrap())
        .stderr(fs::File::create(&err_path).unwrap())
        .spawn()
        .expect("spawn sh");
    let start = Instant::now();
    let (status, hung) = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break (Some(s), false);
        }
        if start.elapsed() > TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            break (None, true);
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let read = |p: &Path| String::from_utf8_lossy(&fs::read(p).unwrap_or_default()).into_owned();
    let command = std::iter::once("jamdem".to_string())
        .chain(args.iter().map(|a| format!("'{}'", a.to_string_lossy())))
        .collect::<Vec<_>>()
        .join(" ");
    Outcome {
        command,
        code: status.and_then(|s| s.code()),
        signal: status.and_then(|s| s.signal()),
        hung,
        stdout: read(&out_path),
        stderr: read(&err_path),
    }
}

fn os(args: &[&str]) -> Vec<OsString> {
    args.iter().map(OsString::from).collect()
}

/// Scratch folders under the target dir (left out of the system temp dir's clutter).
fn scratch(tag: &str) -> tempfile::TempDir {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("robustness");
    fs::create_dir_all(&root).unwrap();
    tempfile::Builder::new()
        .prefix(&format!("{tag}-"))
        .tempdir_in(root)
        .unwrap()
}

/// The first non-finite number in the CSV files of `dir` (the `stage` and `material`
/// columns hold names and are skipped).
fn non_finite_csv(dir: &Path) -> Option<String> {
    let mut files: Vec<PathBuf> = fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    for path in files {
        let text = String::from_utf8_lossy(&fs::read(&path).unwrap_or_default()).into_owned();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        for (n, line) in lines.enumerate() {
            for (k, field) in line.split(',').enumerate() {
                let col = header.get(k).copied().unwrap_or("?");
                if col == "stage" || col == "material" {
                    continue;
                }
                let f = field.trim();
                let lower = f.to_ascii_lowercase();
                let bad = match f.parse::<f64>() {
                    Ok(x) => !x.is_finite(),
                    Err(_) => lower.contains("nan") || lower.contains("inf"),
                };
                if bad {
                    return Some(format!(
                        "{}: row {}, column `{col}` = `{f}`",
                        path.file_name().unwrap().to_string_lossy(),
                        n + 2
                    ));
                }
            }
        }
    }
    None
}

/// A NaN or infinity printed by `check` (words `nan`, `inf`, `infinity`, any case).
fn non_finite_text(text: &str) -> Option<String> {
    text.lines()
        .find(|line| {
            line.split(|c: char| !(c.is_alphanumeric() || c == '_'))
                .any(|w| matches!(w.to_ascii_lowercase().as_str(), "nan" | "inf" | "infinity"))
        })
        .map(str::to_string)
}

// ---------------------------------------------------------------------------------------
// 1. Scenes through the CLI.

/// How an edit is applied.
#[derive(Debug, Clone, Copy)]
enum Via {
    /// `--set KEY=VALUE`.
    Set,
    /// The key's line rewritten in the TOML text (`--set` when the text has no such line).
    Text,
}

#[derive(Debug, Clone)]
struct SceneCase {
    base: &'static str,
    edits: Vec<(&'static str, String, Via)>,
}

/// The value at a dotted key (array items by index or by `name`), if the scene has one.
fn lookup<'a>(root: &'a toml::Value, key: &str) -> Option<&'a toml::Value> {
    key.split('.').try_fold(root, |node, part| match node {
        toml::Value::Table(t) => t.get(part),
        toml::Value::Array(a) => match part.parse::<usize>() {
            Ok(i) => a.get(i),
            Err(_) => a
                .iter()
                .find(|v| v.get("name").and_then(|n| n.as_str()) == Some(part)),
        },
        _ => None,
    })
}

/// Every short string in the scene (names of materials, walls, stages, …).
fn strings_in(v: &toml::Value, out: &mut Vec<String>) {
    match v {
        toml::Value::String(s) if s.len() < 32 && !out.contains(s) => out.push(s.clone()),
        toml::Value::Array(a) => a.iter().for_each(|v| strings_in(v, out)),
        toml::Value::Table(t) => t.values().for_each(|v| strings_in(v, out)),
        _ => {}
    }
}

/// Factors applied to a number of the scene: valid changes and boundaries.
const FACTORS: &[f64] = &[
    0.0, -1.0, 0.5, 0.9, 1.1, 2.0, 10.0, 1e-3, 1e3, 1e-300, 1e300,
];

/// Special floats, set in place of any number.
const SPECIAL_FLOATS: &[&str] = &[
    "0.0", "-0.0", "-1.0", "1.0", "1e-300", "5e-324", "1e300", "-1e300", "nan", "inf", "-inf",
];

/// Values for a key that the base scene leaves out or holds as a table or a list: valid
/// ones of its type, with a wrong one or two.
fn hinted(key: &str) -> &'static [&'static str] {
    const BOOL: &[&str] = &["true", "false"];
    const EVERY: &[&str] = &["0", "1", "7", "1000", "18446744073709551615", "-1"];
    let last = key.rsplit('.').next().unwrap_or(key);
    match (key, last) {
        ("contact.damping", _) => &["\"log\"", "\"thornton\"", "\"none\""],
        (_, "tangential_history") => &["\"incremental\"", "\"displacement\"", "\"x\""],
        (_, "rolling_stiffness") => &["\"epsd\"", "\"epsd2\"", "\"cdt\""],
        (_, "rolling_history") => &["\"rotated\"", "\"unrotated\"", "\"\""],
        (_, "wall_geometry") => &["\"flat\"", "\"liggghts\"", "\"yade\"", "\"\""],
        (_, "role") => &["\"load\"", "\"prepare\"", "\"unload\""],
        (_, "springs") => &["\"tension_only\"", "\"linear\""],
        (_, "clamp_radial") => &["\"fixed\"", "\"free\""],
        (_, "contact") => &["\"inside\"", "\"outside\""],
        ("experiment.kind", _) => &["\"vpp\"", "\"shear\""],
        ("experiment", _) => &[
            "{ kind = \"vpp\" }",
            "{ kind = \"vpp\", membrane = \"sleeve\", platens = [\"bottom\", \"top\"] }",
            "{ kind = \"vpp\", membrane = \"nope\" }",
        ],
        (
            _,
            "tension" | "tangential_damping" | "rolling" | "save_state" | "hold" | "prescribed",
        )
        | (_, "clamp_ends" | "bending") => BOOL,
        (_, "seed" | "steps" | "check_every") => EVERY,
        (_, "series_every" | "snapshot_every" | "vtk_every" | "checkpoint_every")
        | (_, "probe_every") => EVERY,
        (_, "probes") => &[
            "[\"0.x\"]",
            "[\"0.vx\", \"0.fz\", \"0.wz\"]",
            "[\"999999.x\"]",
            "[\"nope.fx\"]",
            "[\"0.nope\"]",
            "[]",
        ],
        (_, "remove_walls" | "open" | "clamp_to") => &[
            "[]",
            "[\"zhi\"]",
            "[\"top\"]",
            "[\"slope\"]",
            "[\"floor\"]",
            "[\"can\"]",
            "[\"bottom\", \"top\"]",
            "[\"nope\"]",
        ],
        (_, "until") => &[
            "{ kinetic_energy_below = 1e-9, check_every = 10, max_duration = 1e-4 }",
            "{ unbalanced_force_below = 1e-3, check_every = 1, max_duration = 1e-5 }",
            "{ servo_error_below = 0.01, max_duration = 1e-4 }",
            "{ kinetic_energy_below = 1e-9 }",
            "{ kinetic_energy_below = 1e-9, max_duration = 1e300 }",
            "{ kinetic_energy_below = 0.0, check_every = 0, max_duration = 1e-4 }",
        ],
        (_, "stress_box") => &[
            "{ min = [-0.01, -0.01, -0.01], max = [0.01, 0.01, 0.01] }",
            "{ min = [0.0, 0.0, 0.0], max = [0.0, 0.0, 0.0] }",
            "{ min = [0.01, 0.01, 0.01], max = [0.0, 0.0, 0.0] }",
            "{ min = [0.0, 0.0, 0.0], max = [1e300, 1e300, 1e300] }",
        ],
        (_, "servo") => &[
            "{ force = 0.0, gain = 1e-4, max_speed = 0.1 }",
            "{ force = 10.0, gain = 1e300, max_speed = 1e300 }",
            "{ force = 0.0, gain = -1.0, max_speed = 0.0 }",
        ],
        _ => &[],
    }
}

/// Values of the type the scene has at the key: the scene's value changed by a factor,
/// boundaries, non-finite numbers, other names of the scene (or odd ones).
fn typed_values(key: &str, current: Option<&toml::Value>, names: &[String]) -> Vec<String> {
    use toml::Value as V;
    let floats = |x: f64| -> Vec<String> {
        FACTORS
            .iter()
            .map(|f| toml_float(x * f))
            .chain(SPECIAL_FLOATS.iter().map(|s| s.to_string()))
            .collect()
    };
    let ints = |n: i64| -> Vec<String> {
        [
            0,
            1,
            2,
            -1,
            n - 1,
            n + 1,
            n.saturating_mul(2),
            n.saturating_mul(10),
        ]
        .iter()
        .map(|i| i.to_string())
        .chain(
            [
                "4294967295",
                "4294967296",
                "10000000000",
                "9223372036854775807",
            ]
            .map(String::from),
        )
        .collect()
    };
    let num = |v: &V| match v {
        V::Float(x) => Some(*x),
        V::Integer(i) => Some(*i as f64),
        _ => None,
    };
    match current {
        Some(V::Float(x)) => floats(*x),
        Some(V::Integer(n)) => ints(*n),
        Some(V::Boolean(_)) => ["true", "false", "1", "\"true\""]
            .map(String::from)
            .to_vec(),
        Some(V::String(s)) => names
            .iter()
            .map(|n| format!("{n:?}"))
            .chain([
                format!("{:?}", format!("{s}x")),
                "\"\"".into(),
                "\"a/b\"".into(),
                "\"../..\"".into(),
                "\"/dev/zero\"".into(),
                "\"/\"".into(),
            ])
            .collect(),
        Some(V::Array(a)) if !a.is_empty() && a.iter().all(|v| num(v).is_some()) => {
            let xs: Vec<f64> = a.iter().filter_map(num).collect();
            let ints = a.iter().all(|v| v.is_integer());
            let show = |xs: &[String]| format!("[{}]", xs.join(", "));
            let mut out = Vec::new();
            for k in 0..xs.len() {
                let specials: Vec<String> = if ints {
                    [0, 1, 2 * xs[k] as i64, 10 * xs[k] as i64, 4294967295, -1]
                        .iter()
                        .map(|i| i.to_string())
                        .collect()
                } else {
                    FACTORS
                        .iter()
                        .map(|f| toml_float(xs[k] * f))
                        .chain(SPECIAL_FLOATS.iter().map(|s| s.to_string()))
                        .chain([toml_float(xs[k] + 1e-3)])
                        .collect()
                };
                for sp in specials {
                    let mut v: Vec<String> = a.iter().map(|v| v.to_string()).collect();
                    v[k] = sp;
                    out.push(show(&v));
                }
            }
            let same = |s: &str| show(&vec![s.to_string(); xs.len()]);
            out.extend(["0", "1"].map(|z| {
                if ints {
                    same(z)
                } else {
                    same(&format!("{z}.0"))
                }
            }));
            out
        }
        // A table, an array of tables or strings, or a key the scene does not set.
        _ if !hinted(key).is_empty() => hinted(key).iter().map(|s| s.to_string()).collect(),
        _ => {
            let mut v: Vec<String> = SPECIAL_FLOATS.iter().map(|s| s.to_string()).collect();
            v.extend(floats(1e-3));
            v.extend(ints(1));
            v
        }
    }
}

fn scene_case() -> impl Strategy<Value = SceneCase> {
    (0..BASES.len()).prop_flat_map(|b| {
        let base = &BASES[b];
        let root = toml::Value::Table(toml::from_str(&(base.text)()).expect("base scene"));
        let mut names = Vec::new();
        strings_in(&root, &mut names);
        let per_key: Vec<BoxedStrategy<(&'static str, String)>> = base_keys(base)
            .into_iter()
            .map(|k| {
                let typed = typed_values(k, lookup(&root, k), &names);
                prop_oneof![4 => select(typed), 1 => value()]
                    .prop_map(move |v| (k, v))
                    .boxed()
            })
            .collect();
        let edit = (
            prop::strategy::Union::new(per_key),
            prop_oneof![Just(Via::Set), Just(Via::Text)],
        )
            .prop_map(|((k, v), via)| (k, v, via));
        prop::collection::vec(edit, 1..=3).prop_map(move |edits| SceneCase {
            base: BASES[b].name,
            edits,
        })
    })
}

/// Rewrite the first line `LAST = …` of `text` (LAST the key's last name) to `value`.
fn rewrite_line(text: &str, key: &str, value: &str) -> Option<String> {
    let last = key.rsplit('.').next()?;
    if last.parse::<usize>().is_ok() {
        return None;
    }
    let mut done = false;
    let lines: Vec<String> = text
        .lines()
        .map(|line| {
            let t = line.trim_start();
            let hit = !done
                && t.strip_prefix(last)
                    .is_some_and(|rest| rest.trim_start().starts_with('='));
            if hit {
                done = true;
                let indent = &line[..line.len() - t.len()];
                format!("{indent}{last} = {value}")
            } else {
                line.to_string()
            }
        })
        .collect();
    done.then(|| lines.join("\n") + "\n")
}

/// The scene text and the `--set` arguments of a case.
fn realise(case: &SceneCase) -> (String, Vec<String>) {
    let base = BASES.iter().find(|b| b.name == case.base).unwrap();
    let mut text = (base.text)();
    let mut sets = Vec::new();
    for (key, value, via) in &case.edits {
        match via {
            Via::Text => match rewrite_line(&text, key, value) {
                Some(t) => text = t,
                None => sets.push(format!("--set={key}={value}")),
            },
            Via::Set => sets.push(format!("--set={key}={value}")),
        }
    }
    (text, sets)
}

/// `check`, then (when it passes) a short `run`, of a scene text with `--set` arguments.
fn check_and_run(text: &str, sets: &[String]) -> Result<(), String> {
    let dir = scratch("scene");
    let scene = write_case(dir.path(), text);
    let mut args = vec![OsString::from("check"), scene.clone().into()];
    args.extend(sets.iter().map(OsString::from));
    let check = jamdem(dir.path(), &args);
    let context = || format!("scene text:\n{text}\n--set arguments: {sets:?}");
    if let Some(f) = check.failure() {
        return Err(format!("`check`: {f}\n{}", context()));
    }
    if !check.ok() {
        return Ok(());
    }
    if let Some(line) = non_finite_text(&check.stdout) {
        return Err(format!(
            "`check` printed a non-finite number: `{line}`\n{}",
            context()
        ));
    }
    let out = dir.path().join("run");
    let mut args = os(&["run", "--quiet", "--threads", "1", "--halt-at-step", "200"]);
    args.push(scene.into());
    args.push("--out".into());
    args.push(out.clone().into());
    args.extend(sets.iter().map(OsString::from));
    let run = jamdem(dir.path(), &args);
    if let Some(f) = run.failure() {
        return Err(format!("`run` (after `check` passed): {f}\n{}", context()));
    }
    if run.ok() {
        if let Some(bad) = non_finite_csv(&out) {
            return Err(format!(
                "`run` exited 0 but wrote a non-finite number: {bad}\n{}",
                context()
            ));
        }
    }
    Ok(())
}

#[test]
fn base_scenes_check_and_run() {
    for base in BASES {
        let text = (base.text)();
        let dir = scratch("base");
        let scene = write_case(dir.path(), &text);
        let check = jamdem(dir.path(), &[OsString::from("check"), scene.clone().into()]);
        assert!(check.ok(), "base `{}`: {check:#?}", base.name);
        let out = dir.path().join("run");
        let mut args = os(&["run", "--quiet", "--threads", "1", "--halt-at-step", "200"]);
        args.extend([scene.into(), "--out".into(), out.clone().into()]);
        let run = jamdem(dir.path(), &args);
        assert!(run.ok(), "base `{}`: {run:#?}", base.name);
        assert_eq!(non_finite_csv(&out), None, "base `{}`", base.name);
        assert!(out.join("series.csv").exists(), "base `{}`", base.name);
    }
}

proptest! {
    #![proptest_config(config(256, true))]

    /// Random edits of small valid scenes: `check` and a short `run` refuse or succeed,
    /// with a message, no panic, no hang, and finite CSV output.
    #[test]
    fn scene_edits_via_cli(case in scene_case()) {
        let (text, sets) = realise(&case);
        survey(
            check_and_run(&text, &sets)
                .map_err(|e| TestCaseError::fail(format!("{e}\ncase: {case:?}"))),
        )?;
    }
}

// ---------------------------------------------------------------------------------------
// 2. The checkpoint reader, through `run --resume`.

/// A run folder halted with a checkpoint, and the undamaged resume's `final.csv`.
struct Halted {
    dir: PathBuf,
    checkpoint: Vec<u8>,
    final_csv: String,
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            fs::copy(e.path(), target).unwrap();
        }
    }
}

fn halted() -> &'static Halted {
    static HALTED: OnceLock<Halted> = OnceLock::new();
    HALTED.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("robustness");
        let dir = root.join("halted");
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&root).unwrap();
        let scene = common::scene_path("scenes/two_sphere.toml");
        let mut args = os(&["run", "--quiet", "--threads", "1", "--halt-at-step", "300"]);
        args.extend([scene.into(), "--out".into(), dir.clone().into()]);
        let cwd = scratch("halt");
        let run = jamdem(cwd.path(), &args);
        assert!(run.ok(), "two_sphere halted at 300: {run:#?}");
        let checkpoint = fs::read(dir.join("checkpoint.bin")).expect("checkpoint.bin");
        // The undamaged resume, in a copy.
        let copy = scratch("resume-ref");
        let ref_dir = copy.path().join("run");
        copy_dir(&dir, &ref_dir);
        let mut args = os(&["run", "--quiet", "--threads", "1", "--resume"]);
        args.push(ref_dir.clone().into());
        let resume = jamdem(copy.path(), &args);
        assert!(resume.ok(), "undamaged resume: {resume:#?}");
        let final_csv = fs::read_to_string(ref_dir.join("final.csv")).unwrap();
        Halted {
            dir,
            checkpoint,
            final_csv,
        }
    })
}

/// How `new` differs from `old`: the lengths, and the first few changed bytes.
fn byte_diff(old: &[u8], new: &[u8]) -> String {
    let changed: Vec<usize> = (0..old.len().min(new.len()))
        .filter(|&i| old[i] != new[i])
        .collect();
    let shown: Vec<String> = changed
        .iter()
        .take(8)
        .map(|&i| format!("@{i}: {:02x}→{:02x}", old[i], new[i]))
        .collect();
    format!(
        "{} bytes, was {}; {} of the common bytes changed{}{}",
        new.len(),
        old.len(),
        changed.len(),
        if shown.is_empty() { "" } else { ": " },
        shown.join(", ")
    )
}

/// Resume a copy of the halted run with `bytes` as its checkpoint.
fn resume_with(bytes: &[u8], how: &str) -> Result<(), TestCaseError> {
    let h = halted();
    let case = scratch("resume");
    let dir = case.path().join("run");
    copy_dir(&h.dir, &dir);
    fs::write(dir.join("checkpoint.bin"), bytes).unwrap();
    let mut args = os(&["run", "--quiet", "--threads", "1", "--resume"]);
    args.push(dir.clone().into());
    let o = jamdem(case.path(), &args);
    if let Some(f) = o.failure() {
        return Err(TestCaseError::fail(format!(
            "resume from a damaged checkpoint ({how}; {}): {f}",
            byte_diff(&h.checkpoint, bytes)
        )));
    }
    if bytes == h.checkpoint.as_slice() {
        prop_assert!(o.ok(), "an undamaged checkpoint was refused: {o:#?}");
        let got = fs::read_to_string(dir.join("final.csv")).unwrap_or_default();
        prop_assert!(
            got == h.final_csv,
            "an undamaged resume gave another final.csv"
        );
        return Ok(());
    }
    if o.ok() {
        let got = fs::read_to_string(dir.join("final.csv")).unwrap_or_default();
        return Err(TestCaseError::fail(format!(
            "a damaged checkpoint was accepted ({how}; {}): `jamdem run --resume` exited 0, \
             and its final.csv {} the undamaged resume's. A damaged checkpoint must be \
             refused (checkpoint.bin needs a checksum)",
            byte_diff(&h.checkpoint, bytes),
            if got == h.final_csv {
                "equals"
            } else {
                "DIFFERS from"
            }
        )));
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(64, true))]

    /// A byte-mutated checkpoint is refused with a message (or, if the mutations undid
    /// each other, resumes to the same result); never a panic or a hang.
    #[test]
    fn damaged_checkpoint_is_refused(muts in mutations(6)) {
        let h = halted();
        let bytes = mutate(&h.checkpoint, &muts, true);
        survey(resume_with(&bytes, &format!("mutations {muts:?}")))?;
    }
}

proptest! {
    #![proptest_config(config(32, true))]

    /// Random bytes as the checkpoint are refused with a message.
    #[test]
    fn random_checkpoint_is_refused(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        survey(resume_with(&bytes, "random bytes"))?;
    }
}

// ---------------------------------------------------------------------------------------
// 3. The scene parser, the STL reader and the particle-file reader, in process.

/// A scratch file holding `bytes`, named `name` in a fresh folder (kept alive with it).
fn scratch_file(name: &str, bytes: &[u8]) -> (tempfile::TempDir, PathBuf) {
    let dir = scratch("bytes");
    let path = dir.path().join(name);
    fs::write(&path, bytes).unwrap();
    (dir, path)
}

/// `Scene::from_str` on the text of `bytes` and `Scene::load` on the bytes themselves.
fn parse_scene_bytes(bytes: &[u8], sets: &[String]) -> Result<(), TestCaseError> {
    let text = String::from_utf8_lossy(bytes);
    let path = Path::new("fuzz/scene.toml");
    let (r, largest) = largest_allocation(|| Scene::from_str(&text, path, sets).map(|_| ()));
    check_allocation("Scene::from_str", largest, bytes.len())?;
    if let Err(e) = r {
        prop_assert!(
            !e.to_string().trim().is_empty(),
            "Scene::from_str: empty error"
        );
    }
    let (_dir, file) = scratch_file("scene.toml", bytes);
    let (r, largest) = largest_allocation(|| Scene::load(&file, sets).map(|_| ()));
    check_allocation("Scene::load", largest, bytes.len())?;
    if let Err(e) = r {
        prop_assert!(!e.to_string().trim().is_empty(), "Scene::load: empty error");
    }
    Ok(())
}

fn scene_texts() -> Vec<String> {
    let mut v: Vec<String> = BASES.iter().map(|b| (b.text)()).collect();
    v.push(include_str!("../scenes/vpp_small.toml").to_string());
    v.push(include_str!("../scenes/membrane_inflate.toml").to_string());
    v
}

/// `read_stl` then, on what it accepts, the mesh build that a scene's mesh wall does.
fn read_stl_bytes(bytes: &[u8]) -> Result<(), TestCaseError> {
    let (_dir, file) = scratch_file("wall.stl", bytes);
    let (r, largest) = largest_allocation(|| read_stl(&file));
    check_allocation("read_stl", largest, bytes.len())?;
    match r {
        Ok((vertices, triangles)) => {
            prop_assert!(
                vertices.iter().all(|v| v.iter().all(|x| x.is_finite())),
                "read_stl accepted a non-finite vertex"
            );
            prop_assert!(
                triangles
                    .iter()
                    .all(|t| t.iter().all(|&i| (i as usize) < vertices.len())),
                "read_stl gave a triangle index out of range"
            );
            let (_mesh, largest) = largest_allocation(|| make_mesh(vertices, triangles, 1e-3));
            check_allocation("make_mesh", largest, bytes.len())?;
        }
        Err(e) => prop_assert!(!e.trim().is_empty(), "read_stl: empty error"),
    }
    Ok(())
}

fn read_xyzr_bytes(bytes: &[u8]) -> Result<(), TestCaseError> {
    let (_dir, file) = scratch_file("grains.txt", bytes);
    let (r, largest) = largest_allocation(|| read_xyzr(&file));
    check_allocation("read_xyzr", largest, bytes.len())?;
    match r {
        Ok(rows) => prop_assert!(
            !rows.is_empty()
                && rows
                    .iter()
                    .all(|(p, r)| p.iter().all(|x| x.is_finite()) && r.is_finite() && *r > 0.0),
            "read_xyzr accepted a non-finite or non-positive value: {rows:?}"
        ),
        Err(e) => prop_assert!(!e.trim().is_empty(), "read_xyzr: empty error"),
    }
    Ok(())
}

/// An override string: a known key and a value from the mix, or random text.
fn override_string() -> impl Strategy<Value = String> {
    let keys: Vec<&'static str> = BASES.iter().flat_map(base_keys).collect();
    prop_oneof![
        4 => (select(keys), value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => "[a-z0-9.=_\\[\\]\"{} -]{0,24}",
        1 => "(stages|walls|particles|materials)\\.[0-9a-z]{1,3}(\\.[a-z0-9]{1,6}){0,3}=[-0-9.e]{0,8}",
    ]
}

proptest! {
    #![proptest_config(config(1024, false))]

    #[test]
    fn scene_parser_random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..2048)) {
        parse_scene_bytes(&bytes, &[])?;
    }

    #[test]
    fn scene_parser_mutated_scenes(
        which in any::<Index>(),
        muts in mutations(8),
    ) {
        let texts = scene_texts();
        let bytes = mutate(which.get(&texts).as_bytes(), &muts, false);
        parse_scene_bytes(&bytes, &[])?;
    }

    #[test]
    fn scene_overrides_random(
        which in any::<Index>(),
        sets in prop::collection::vec(override_string(), 1..=4),
    ) {
        let texts = scene_texts();
        let text = which.get(&texts);
        let (_, largest) = largest_allocation(|| {
            Scene::from_str(text, Path::new("fuzz/scene.toml"), &sets).map(|_| ())
        });
        check_allocation("Scene::from_str with overrides", largest, text.len())?;
    }

    #[test]
    fn stl_reader_bytes(
        kind in 0u8..3,
        random in prop::collection::vec(any::<u8>(), 0..1200),
        muts in mutations(8),
    ) {
        let bytes = match kind {
            0 => random,
            1 => mutate(FLOOR_STL.as_bytes(), &muts, false),
            _ => mutate(&floor_stl_binary(), &muts, true),
        };
        read_stl_bytes(&bytes)?;
    }

    #[test]
    fn particle_file_reader_bytes(
        random_input in any::<bool>(),
        random in prop::collection::vec(any::<u8>(), 0..600),
        muts in mutations(8),
    ) {
        let bytes = if random_input { random } else { mutate(GRAINS.as_bytes(), &muts, false) };
        read_xyzr_bytes(&bytes)?;
    }
}

// ---------------------------------------------------------------------------------------
// 4. Allocation bombs and special files.

/// An 84-byte binary STL header claiming `n` triangles, and one triangle's 50 bytes.
fn stl_claiming(n: u32) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&n.to_le_bytes());
    b.extend_from_slice(&floor_stl_binary()[84..134]);
    b
}

#[test]
fn stl_header_claiming_billions_of_triangles_is_refused() {
    for n in [4_000_000_000u32, u32::MAX, 1 << 31] {
        let bytes = stl_claiming(n);
        let (_dir, file) = scratch_file("bomb.stl", &bytes);
        let (r, largest) = largest_allocation(|| read_stl(&file));
        assert!(
            r.is_err(),
            "{n} triangles claimed in {} bytes: accepted",
            bytes.len()
        );
        assert!(
            largest < 1 << 20,
            "{n} triangles claimed in {} bytes: an allocation of {largest} bytes",
            bytes.len()
        );
    }
}

/// `check` of a scene whose only mesh wall is `stl` (the `file_mesh` scene): the failure
/// that makes it a bug, if any (accepting it is fine: the scene is then valid).
fn check_with_stl(stl: &[u8]) -> Option<String> {
    let dir = scratch("stl");
    let scene = write_case(dir.path(), &file_mesh());
    fs::write(dir.path().join("floor.stl"), stl).unwrap();
    let o = jamdem(dir.path(), &[OsString::from("check"), scene.into()]);
    o.failure()
}

#[test]
fn binary_stl_of_no_triangles_is_refused_with_a_message() {
    // The 84-byte header of a binary STL claiming 0 triangles: `read_stl` takes it as a
    // mesh of no triangle, which the mesh build (parry3d's TriMesh::new) must not see.
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&0u32.to_le_bytes());
    if let Some(f) = check_with_stl(&b) {
        panic!("a mesh wall whose STL has no triangle: {f}");
    }
}

#[test]
fn special_files_as_particle_file_or_stl_are_refused() {
    let mut failures = Vec::new();
    for path in ["/dev/zero", "/", "/nonexistent/x"] {
        for (base, key) in [
            ("file_mesh", "particles.0.path"),
            ("file_mesh", "walls.0.path"),
        ] {
            let case = SceneCase {
                base,
                edits: vec![(key, format!("\"{path}\""), Via::Set)],
            };
            let (text, sets) = realise(&case);
            let dir = scratch("special");
            let scene = write_case(dir.path(), &text);
            let mut args = vec![OsString::from("check"), scene.into()];
            args.extend(sets.iter().map(OsString::from));
            let o = jamdem(dir.path(), &args);
            if let Some(f) = o.failure() {
                failures.push(format!("{key} = {path}: {f}"));
            } else if o.ok() {
                failures.push(format!("{key} = {path}: accepted by `check`"));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
