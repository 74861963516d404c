//! Scene-format conveniences: partial tables take the documented defaults for the keys
//! they omit, as `[time]`, `[output]` and `[contact]` do.

mod common;

use jamdem::scene::Scene;
use std::path::Path;

fn load(extra: &str) -> Result<Scene, String> {
    let base = common::minimal_scene();
    Scene::from_str(&format!("{base}\n{extra}"), Path::new("partial.toml"), &[])
        .map_err(|e| e.to_string())
}

#[test]
fn partial_time_table_keeps_default_safety() {
    let s = load("[time]\nstep = \"auto\"").unwrap();
    assert_eq!(s.file.time.safety, 0.2);
}

#[test]
fn partial_output_table_keeps_defaults() {
    let s = load("[output]\nseries_every = 7").unwrap();
    assert_eq!(s.file.output.checkpoint_every, 100_000);
}

#[test]
fn partial_contact_table_keeps_defaults() {
    let s = load("[contact]\ntension = false").unwrap();
    assert!(s.file.contact.tangential_damping);
}

#[test]
fn partial_limits_table_keeps_the_other_default() {
    // Limits::default(): max_overlap_ratio 0.05, max_step_travel_ratio 0.1.
    let s = load("[limits]\nmax_overlap_ratio = 0.2").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.file.limits.max_overlap_ratio, 0.2);
    assert_eq!(s.file.limits.max_step_travel_ratio, 0.1);
}

#[test]
fn partial_limits_table_via_override_keeps_the_other_default() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/two_sphere.toml");
    let s =
        Scene::load(&p, &["limits.max_overlap_ratio=0.2".into()]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.file.limits.max_step_travel_ratio, 0.1);
}
