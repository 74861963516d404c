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
