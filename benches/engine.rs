//! Engine micro-benchmarks, sized for a 2-core machine (10 samples, a few seconds each).
//!
//! - `neighbor8k/cells`, `neighbor8k/kdtree`: one candidate-pair build of the settled
//!   8,000-sphere bed (`scenes/data/settled_8000.txt`, skin 0.15 mm) with the cell grid
//!   (the engine's hot path) and with the kiddo kd-tree.
//! - `settled8k/step`: `Simulation::step_many(100)` of `scenes/bench_settle8k.toml` started
//!   from the settled bed; throughput in particle-steps/s (8,000 × 100 elements per iteration).
//! - `random_fill8k/fill`: seeded random insertion of 8,000 spheres (kiddo kd-tree).
//! - `vpp_load/step`: `Simulation::step_many(100)` of the full VPP sample
//!   (`scenes/vpp_compression.toml`: 8,233 grains, 8,580 sleeve nodes) in its loading stage,
//!   after the setup runs its fill, settle and vacuum stages and 1,000 steps of its
//!   equilibrate stage (about 27,000 steps at the scene's step, 0.3 × the Rayleigh time: about a
//!   minute before the first sample).
//!
//! Everything runs inside a rayon pool of `JAMDEM_BENCH_THREADS` threads (default 1, the
//! setting of the LIGGGHTS comparison). Run: `cargo bench --bench engine [-- FILTER]`.

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode, Throughput};
use jamdem::engine::simulation::Entry;
use jamdem::scene::{random_fill, read_xyzr, End, RadiusSpec, Region, Scene};
use jamdem::Vec3;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

const SKIN: f64 = 0.15e-3;
const N: u64 = 8000;
const STEPS_PER_ITER: u64 = 100;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn pool() -> rayon::ThreadPool {
    let threads = std::env::var("JAMDEM_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
        .unwrap_or(1);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("rayon pool")
}

fn settled_bed() -> (Vec<Vec3>, Vec<f64>) {
    let bed = read_xyzr(&root().join("scenes/data/settled_8000.txt")).expect("settled bed");
    assert_eq!(bed.len() as u64, N);
    bed.into_iter().unzip()
}

fn neighbor(c: &mut Criterion) {
    let pool = pool();
    let (pos, radius) = settled_bed();
    // Both searches must agree before their timings mean anything.
    let (cells, kd) = pool.install(|| {
        (
            jamdem::engine::neighbor::pairs_cells(&pos, &radius, SKIN),
            jamdem::engine::neighbor::pairs_kdtree(&pos, &radius, SKIN),
        )
    });
    assert_eq!(cells, kd, "pairs_cells and pairs_kdtree disagree");

    let mut g = c.benchmark_group("neighbor8k");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(N));
    g.bench_function("cells", |b| {
        pool.install(|| {
            b.iter(|| {
                jamdem::engine::neighbor::pairs_cells(black_box(&pos), black_box(&radius), SKIN)
            })
        })
    });
    g.bench_function("kdtree", |b| {
        pool.install(|| {
            b.iter(|| {
                jamdem::engine::neighbor::pairs_kdtree(black_box(&pos), black_box(&radius), SKIN)
            })
        })
    });
    g.finish();
}

fn step(c: &mut Criterion) {
    let pool = pool();
    let scene = Scene::load(
        &root().join("scenes/bench_settle8k.toml"),
        &["particles.0.path=data/settled_8000.txt".into()],
    )
    .expect("scene");
    let (mut sim, _) = scene.build().expect("build");
    assert_eq!(sim.particles.len() as u64, N);
    pool.install(|| sim.prepare()).expect("prepare");

    let mut g = c.benchmark_group("settled8k");
    g.sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(N * STEPS_PER_ITER));
    g.bench_function("step", |b| {
        pool.install(|| {
            // One batch, as a run between two outputs steps (the fused kick and drift).
            b.iter(|| sim.step_many(STEPS_PER_ITER).unwrap())
        })
    });
    g.finish();
}

fn fill(c: &mut Criterion) {
    let pool = pool();
    // The 60 × 60 × 115 mm box of the settle benchmark, d = 3 mm: packing fraction ≈ 0.27.
    let region = Region::Box {
        min: Vec3::zeros(),
        max: Vec3::new(0.06, 0.06, 0.115),
    };
    let radius = RadiusSpec::Fixed(1.5e-3);
    let mut g = c.benchmark_group("random_fill8k");
    g.sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(N));
    g.bench_function("fill", |b| {
        pool.install(|| {
            b.iter(|| {
                let out = random_fill(&region, N as usize, &radius, black_box(12345)).unwrap();
                assert_eq!(out.len() as u64, N);
                out
            })
        })
    });
    g.finish();
}

fn vpp_load(c: &mut Criterion) {
    let pool = pool();
    let scene = Scene::load(&root().join("scenes/vpp_compression.toml"), &[]).expect("scene");
    let (mut sim, choice) = scene.build().expect("build");
    let plan = scene.stage_plan();
    let load = plan
        .stages
        .iter()
        .position(|s| s.name == "load")
        .expect("a stage named load");
    let n = sim.particles.len() as u64;
    pool.install(|| {
        // The stages before loading, as a run steps them (the equilibrate stage's
        // threshold is the run driver's: 1,000 steps here).
        for st in &plan.stages[..load] {
            sim.enter_stage(&st.settings, Entry::Fresh);
            let steps = match &st.end {
                End::Until(_) => 1000,
                end => end.max_steps(choice.dt),
            };
            sim.step_many(steps).expect("preparation");
        }
        sim.enter_stage(&plan.stages[load].settings, Entry::Fresh);
        sim.prepare()
    })
    .expect("prepare");

    let mut g = c.benchmark_group("vpp_load");
    g.sample_size(10)
        .sampling_mode(SamplingMode::Flat)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(n * STEPS_PER_ITER));
    g.bench_function("step", |b| {
        pool.install(|| b.iter(|| sim.step_many(STEPS_PER_ITER).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, neighbor, step, fill, vpp_load);
criterion_main!(benches);
