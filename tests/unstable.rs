//! A run that goes unstable stops with a message that names the particle, the step and
//! what to change, and leaves a readable checkpoint behind.

use jamdem::run::{run, RunConfig, RunError};

/// Two POM spheres closing at 1 m/s with a step of 5 × the Rayleigh time (5.78 µs):
/// the first step inside the contact overlaps them by ~30 µm, the Hertz force then
/// throws them apart far faster than 0.1 radius per step.
const SCENE: &str = r#"
version = 1
name = "too_large_step"
[time]
step = 2.9e-5
[[materials]]
name = "pom"
young = 2.9e9
poisson = 0.35
density = 1410.0
[[particles]]
kind = "list"
material = "pom"
spheres = [
  { pos = [-0.00152, 0.0, 0.0], radius = 0.0015, vel = [0.5, 0.0, 0.0] },
  { pos = [0.00152, 0.0, 0.0], radius = 0.0015, vel = [-0.5, 0.0, 0.0] },
]
[[stages]]
name = "impact"
steps = 200
[output]
series_every = 1
checkpoint_every = 1
"#;

#[test]
fn too_large_step_stops_with_particle_step_and_advice() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("unstable.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = dir.path().join("run");
    let cfg = RunConfig {
        scene: scene.clone(),
        out: Some(out.clone()),
        threads: Some(1),
        ..Default::default()
    };
    let err = match run(&cfg) {
        Err(e) => e,
        Ok(o) => panic!(
            "a 5 × Rayleigh step ran {} steps without stopping",
            o.summary.steps
        ),
    };
    let RunError::Unstable(u, _) = &err else {
        panic!("expected an instability, got: {err}");
    };
    let msg = err.to_string();
    assert!(
        u.particle <= 1,
        "particle id {} is not one of the two spheres",
        u.particle
    );
    assert!(u.step > 0 && u.step < 200, "step {}", u.step);
    assert!(msg.contains(&format!("step {}", u.step)), "{msg}");
    assert!(msg.contains(&format!("particle {}", u.particle)), "{msg}");
    assert!(
        msg.contains("time.step"),
        "the advice must name the key to change: {msg}"
    );
    // The last checkpoint is readable: resuming it reaches the same instability again
    // (an unreadable checkpoint would be an I/O error instead).
    let resumed = run(&RunConfig {
        resume: Some(out.clone()),
        threads: Some(1),
        ..Default::default()
    });
    match resumed {
        Err(RunError::Unstable(u2, _)) => assert_eq!(u2.step, u.step),
        Err(e) => panic!("resume from the last checkpoint failed: {e}"),
        Ok(_) => panic!("resume ran to the end"),
    }
    // series.csv holds complete rows up to the failure.
    let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
    let last = series.lines().last().unwrap();
    let step: u64 = last.split(',').next().unwrap().parse().unwrap();
    assert!(
        step < u.step,
        "series row {step} after the failure at {}",
        u.step
    );
}

/// Run `scenes/box_stress.toml` with `overrides` on `threads` threads: the instability
/// it must stop with, and its message.
fn box_stress_unstable(
    overrides: &[&str],
    threads: usize,
) -> (jamdem::engine::simulation::Unstable, String) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = RunConfig {
        scene: std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/box_stress.toml"),
        out: Some(dir.path().join("run")),
        overrides: overrides.iter().map(|s| s.to_string()).collect(),
        threads: Some(threads),
        ..Default::default()
    };
    match run(&cfg) {
        Err(RunError::Unstable(u, _)) => {
            let msg = u.message.clone();
            (u, msg)
        }
        Err(e) => panic!("expected an instability, got: {e}"),
        Ok(o) => panic!(
            "{overrides:?} ran {} steps without stopping",
            o.summary.steps
        ),
    }
}

/// What an overlap message cites: "overlap X of the smaller radius with PARTNER at
/// (x, y, z) m exceeds KEY = BOUND; …" → (X, PARTNER, [x, y, z], KEY, BOUND).
fn overlap_cited(msg: &str) -> (f64, String, [f64; 3], String, f64) {
    fn bad<T>(msg: &str) -> T {
        panic!("not an overlap message: {msg}")
    }
    fn cut<'a>(msg: &str, s: &'a str, at: &str) -> (&'a str, &'a str) {
        s.split_once(at).unwrap_or_else(|| bad(msg))
    }
    let num = |s: &str| s.trim().parse::<f64>().unwrap_or_else(|_| bad(msg));
    let rest = cut(msg, msg, "overlap ").1;
    let (ratio, rest) = cut(msg, rest, " of the smaller radius with ");
    let (partner, rest) = cut(msg, rest, " at (");
    let (pos, rest) = cut(msg, rest, ") m exceeds ");
    let (key, rest) = cut(msg, rest, " = ");
    let bound = cut(msg, rest, ";").0;
    let xyz: Vec<f64> = pos.split(',').map(num).collect();
    (
        num(ratio),
        partner.to_string(),
        [xyz[0], xyz[1], xyz[2]],
        key.to_string(),
        num(bound),
    )
}

/// The floor of the box driven up at 1e6 m/s crosses the grains in one step (about a
/// metre at the auto step). The message must name the wall and an overlap at or above
/// the bound it cites, at the grain's position when the floor hit it: inside the box (the
/// grains start at rest, no gravity), not where the contact force threw it afterwards.
#[test]
fn a_floor_driven_through_the_grains_is_named_with_the_overlap_that_broke_the_bound() {
    let (u, msg) = box_stress_unstable(
        &[
            "limits.max_overlap_ratio=0.05",
            "stages.0.walls.bottom.velocity=[0.0, 0.0, 1e6]",
        ],
        1,
    );
    assert_eq!(u.step, 1, "the first step breaks the bound: {msg}");
    let (ratio, partner, x, key, bound) = overlap_cited(&msg);
    assert_eq!(partner, "wall \"bottom\"", "{msg}");
    assert_eq!(
        (key.as_str(), bound),
        ("limits.max_overlap_ratio", 0.05),
        "{msg}"
    );
    assert!(
        ratio >= bound,
        "overlap {ratio} below the bound {bound}: {msg}"
    );
    // Inside the 20 × 20 × 35 mm box.
    let inside =
        x[0] >= 0.0 && x[0] <= 0.02 && x[1] >= 0.0 && x[1] <= 0.02 && x[2] >= 0.0 && x[2] <= 0.035;
    assert!(inside, "position {x:?} outside the box: {msg}");
}

/// The lid at 100 m/s (0.12 mm per step at the auto step, beyond the bound's 75 µm)
/// sinks into the top grains in the first step. The overlap reported is the one that
/// broke the bound, so it is at least the bound; the partner is the lid (the grains start
/// apart, and only the lid moves); and 1 and 2 threads name the same contact.
#[test]
fn a_fast_lid_reports_an_overlap_at_least_its_bound_on_any_thread_count() {
    let set = [
        "limits.max_overlap_ratio=0.05",
        "stages.0.walls.top.velocity=[0.0, 0.0, -100.0]",
    ];
    let (u1, msg) = box_stress_unstable(&set, 1);
    let (ratio, partner, _, key, bound) = overlap_cited(&msg);
    assert_eq!(partner, "wall \"top\"", "{msg}");
    assert_eq!(
        (key.as_str(), bound),
        ("limits.max_overlap_ratio", 0.05),
        "{msg}"
    );
    assert!(
        ratio >= bound,
        "overlap {ratio} below the bound {bound}: {msg}"
    );
    let (u2, msg2) = box_stress_unstable(&set, 2);
    assert_eq!((u2.step, u2.particle), (u1.step, u1.particle));
    assert_eq!(msg2, msg, "1 and 2 threads");
}
