//! Whether a saved state belongs to a scene: the keys in which two scenes differ, over
//! the whole scene (`--resume`) or over what determines the state after the first `k`
//! stages (`--start-from`).

use super::Scene;
use toml::Value;

/// Keys that do not change the state a run reaches: its name, what it writes, the
/// instability guards, the cross-check settings and the `[experiment]` declaration (which
/// names what to measure, not how the grains move: a sample prepared without the table
/// may be loaded with it; the experiment's own saved state is checked when restored).
const NOT_STATE: &[&str] = &["name", "output", "limits", "crosscheck", "experiment"];

/// Keys that a state saved at the end of a stage does not depend on once it is saved:
/// the time step (`[time]`'s `step` and `safety`). Positions, velocities and contact
/// histories go on at any step, so `--start-from` may change it (a convergence study from
/// one prepared sample); `mass_scale` is not among them, since the saved masses carry it.
/// `--resume` continues one run and still refuses them.
const RESTEP: &[&str] = &["step", "safety"];

/// At most this many differences are named.
const SHOWN: usize = 8;

impl Scene {
    /// The keys in which the scene `other` differs from this one, each as
    /// `key: VALUE there, VALUE here` (at most eight, then a count of the rest). Both are
    /// compared with their defaults filled in, so a key left out and the same key set to
    /// its default agree.
    ///
    /// With `stages_run = Some(k)`, only what determines the state after stages `0..k`
    /// counts: not the run-level keys (name, output, limits, crosscheck, experiment),
    /// the stages from `k` on, nor a stage's `save_state`. With `None`, every key counts.
    pub fn differences(&self, other: &Scene, stages_run: Option<usize>) -> Vec<String> {
        self.differences_in(other, stages_run, false)
    }

    /// What `--start-from` checks: [`Scene::differences`] over the stages run, less the
    /// time step ([`RESTEP`]: a saved state goes on at the scene's step). A sweep groups
    /// its runs by [`Scene::differences`] itself, so runs at two steps prepare two samples.
    pub fn start_differences(&self, other: &Scene, stages_run: usize) -> Vec<String> {
        self.differences_in(other, Some(stages_run), true)
    }

    fn differences_in(
        &self,
        other: &Scene,
        stages_run: Option<usize>,
        restep: bool,
    ) -> Vec<String> {
        let (mut a, mut b) = (canonical(other), canonical(self));
        if let Some(k) = stages_run {
            for v in [&mut a, &mut b] {
                state_part(v, k);
            }
        }
        if restep {
            for v in [&mut a, &mut b] {
                if let Some(Value::Table(t)) = v.get_mut("time") {
                    for key in RESTEP {
                        t.remove(*key);
                    }
                }
            }
        }
        let mut out = Vec::new();
        diff("", &a, &b, &mut out);
        if out.len() > SHOWN {
            let rest = out.len() - SHOWN;
            out.truncate(SHOWN);
            out.push(format!("and {rest} more"));
        }
        out
    }
}

/// The scene as a TOML value with every default filled in.
fn canonical(s: &Scene) -> Value {
    Value::try_from(&s.file).unwrap_or(Value::Table(Default::default()))
}

/// Keep what determines the state after the first `k` stages.
fn state_part(v: &mut Value, k: usize) {
    let Value::Table(t) = v else { return };
    for key in NOT_STATE {
        t.remove(*key);
    }
    if let Some(Value::Array(stages)) = t.get_mut("stages") {
        stages.truncate(k);
        for s in stages {
            if let Value::Table(st) = s {
                st.remove("save_state");
            }
        }
    }
}

/// A value as the error shows it (short).
fn show(v: Option<&Value>) -> String {
    match v {
        None => "absent".into(),
        Some(v) => {
            let s = v.to_string();
            if s.chars().count() > 60 {
                format!("{}…", s.chars().take(57).collect::<String>())
            } else {
                s
            }
        }
    }
}

/// Append `key: THERE, HERE` for every leaf in which `a` (there) and `b` (here) differ.
fn diff(key: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    let join = |k: &str| {
        if key.is_empty() {
            k.to_string()
        } else {
            format!("{key}.{k}")
        }
    };
    match (a, b) {
        (Value::Table(x), Value::Table(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => diff(&join(k), p, q, out),
                    (p, q) => out.push(format!("{}: {} there, {} here", join(k), show(p), show(q))),
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                diff(&join(&i.to_string()), p, q, out);
            }
        }
        (p, q) if p != q => out.push(format!(
            "{key}: {} there, {} here",
            show(Some(p)),
            show(Some(q))
        )),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const SCENE: &str = r#"
version = 1
[[materials]]
name = "pom"
young = 2.8e9
poisson = 0.35
density = 1400.0
[[particles]]
kind = "list"
material = "pom"
spheres = [{ pos = [0.0, 0.0, 0.0], radius = 0.0015 }]
[[stages]]
name = "a"
steps = 10
[[stages]]
name = "b"
steps = 10
"#;

    fn scene(sets: &[&str]) -> Scene {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scene::from_str(SCENE, Path::new("t.toml"), &sets).unwrap()
    }

    #[test]
    fn a_default_written_out_is_no_difference() {
        let a = scene(&[]);
        let b = scene(&["seed=1"]);
        assert!(a.differences(&b, None).is_empty());
    }

    #[test]
    fn a_changed_material_is_named_with_both_values() {
        let d = scene(&[]).differences(&scene(&["materials.0.young=3e9"]), None);
        assert_eq!(
            d,
            ["materials.0.young: 3000000000.0 there, 2800000000.0 here"]
        );
    }

    #[test]
    fn later_stages_and_outputs_do_not_count_for_a_saved_stage() {
        let a = scene(&[]);
        let b = scene(&[
            "stages.1.steps=99",
            "output.series_every=7",
            "name=\"x\"",
            "limits.max_overlap_ratio=0.1",
        ]);
        assert!(a.differences(&b, Some(1)).is_empty());
        assert_eq!(a.differences(&b, None).len(), 4);
        let c = scene(&["stages.0.steps=99"]);
        assert_eq!(a.differences(&c, Some(1)).len(), 1);
    }

    #[test]
    fn a_saved_stage_may_go_on_at_another_step_but_not_another_mass_scale() {
        let a = scene(&[]);
        let b = scene(&["time.safety=0.1", "time.step=1e-7"]);
        assert!(a.start_differences(&b, 1).is_empty());
        // The whole run (--resume) and a sweep's grouping still tell the two apart.
        assert_eq!(a.differences(&b, None).len(), 2);
        assert_eq!(a.differences(&b, Some(1)).len(), 2);
        let m = scene(&["time.mass_scale=4.0"]);
        assert_eq!(
            a.start_differences(&m, 1),
            ["time.mass_scale: 4.0 there, 1.0 here"]
        );
    }
}
