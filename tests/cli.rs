//! The `jamdem` binary: `check` prints derived quantities, `run` reports bad scenes.

mod common;
use common::*;

/// The number that follows `label` in `text`.
fn number_after(text: &str, label: &str) -> f64 {
    let at = text
        .find(label)
        .unwrap_or_else(|| panic!("no `{label}` in:\n{text}"))
        + label.len();
    let tok: String = text[at..]
        .trim_start()
        .chars()
        .take_while(|c| !c.is_whitespace() && *c != ',')
        .collect();
    tok.parse()
        .unwrap_or_else(|_| panic!("`{label}` followed by `{tok}`"))
}

/// `jamdem check SCENE`'s standard output; the check must succeed.
fn check_ok(scene: &str) -> String {
    let out = jamdem().args(["check", scene]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

#[test]
fn check_prints_rayleigh_time_and_effective_modulus() {
    let text = check_ok("scenes/two_sphere.toml");
    println!("{text}");
    // docs/PHYSICS.md §2: t_R = π R √(ρ/G)/(0.1631 ν + 0.8766), G = E/(2(1+ν)); POM 3 mm: 5.78 µs.
    let (e, nu, rho, r): (f64, f64, f64, f64) = (2.9e9, 0.35, 1410.0, 1.5e-3);
    let g = e / (2.0 * (1.0 + nu));
    let t_r = std::f64::consts::PI * r * (rho / g).sqrt() / (0.1631 * nu + 0.8766);
    assert!(rel(t_r, 5.78e-6) < 1e-3);
    // 1/E* = 2(1 − ν²)/E for two POM spheres
    let e_star = e / (2.0 * (1.0 - nu * nu));
    let printed_tr = number_after(&text, "Rayleigh");
    let printed_es = number_after(&text, "E*");
    assert!(
        rel(printed_tr, t_r) < 1e-4,
        "Rayleigh {printed_tr:e} vs {t_r:e}"
    );
    assert!(
        rel(printed_es, e_star) < 1e-4,
        "E* {printed_es:e} vs {e_star:e}"
    );
    assert!(text.contains("time step"), "{text}");
}

#[test]
fn run_with_a_bad_scene_fails_and_names_the_key() {
    let dir = temp_dir("cli-bad");
    let out = jamdem()
        .args([
            "run",
            "tests/scenes_bad/negative_young.toml",
            "--quiet",
            "--out",
        ])
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "exit status {:?}", out.status);
    assert!(
        err.contains("negative_young.toml") && err.contains("materials.0.young"),
        "stderr: {err}"
    );
}

#[test]
fn run_with_a_bad_set_fails_and_names_the_key() {
    let dir = temp_dir("cli-set");
    let out = jamdem()
        .args([
            "run",
            "scenes/two_sphere.toml",
            "--quiet",
            "--set",
            "materials.0.poisson=0.7",
            "--out",
        ])
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "exit status {:?}", out.status);
    assert!(
        err.contains("materials.0.poisson") && err.contains("0.7"),
        "stderr: {err}"
    );
}

#[test]
fn run_writes_the_outputs_and_exits_zero() {
    let dir = temp_dir("cli-run");
    let run_dir = dir.path().join("run");
    let out = jamdem()
        .args([
            "run",
            "scenes/two_sphere.toml",
            "--quiet",
            "--threads",
            "1",
            "--out",
        ])
        .arg(&run_dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["final.csv", "series.csv", "summary.json", "checkpoint.bin"] {
        assert!(run_dir.join(f).is_file(), "missing {f}");
    }
}

#[test]
fn check_reports_an_overlapping_start() {
    // Two spheres of radius 1.5 mm whose centres are 2.7 mm apart overlap by 0.3 mm,
    // 0.2 of the radius: above the 0.05 default limit, so `check` must warn.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("overlap.toml");
    std::fs::write(
        &path,
        common::minimal_scene_with(
            r#"[[particles]]
kind = "list"
material = "pom"
spheres = [
  { pos = [0.0, 0.0, 0.0], radius = 0.0015 },
  { pos = [0.0027, 0.0, 0.0], radius = 0.0015 },
]
"#,
        ),
    )
    .unwrap();
    let out = jamdem().arg("check").arg(&path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    let ratio = number_after(&text, "sphere–sphere max");
    assert!((ratio - 0.2).abs() < 1e-9, "overlap ratio {ratio}: {text}");
    assert!(
        text.contains("particles 0 and 1") || text.contains("particles 1 and 0"),
        "{text}"
    );
    assert!(
        text.contains("warning: this start breaks limits.max_overlap_ratio"),
        "{text}"
    );
}

#[test]
fn probes_csv_samples_every_step_and_ends_at_the_final_state() {
    let dir = temp_dir("probes");
    let out = jamdem()
        .args(["run", "scenes/two_sphere.toml", "-q", "--out"])
        .arg(dir.path())
        .args(["--set", "output.probes=[\"1.x\", \"1.vx\", \"1.fx\"]"])
        .args(["--set", "output.probe_every=5"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let probes = std::fs::read_to_string(dir.path().join("probes.csv")).unwrap();
    let (header, rows) = csv_rows(&probes);
    assert_eq!(header.join(","), "step,time_s,stage,p1_x,p1_vx,p1_fx");
    let steps: Vec<u64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    assert_eq!(steps[0], 0);
    // Every 5 steps, and the stage's last step (1038 = 5 × 207 + 3) closes the file.
    let n = steps.len();
    assert!(
        steps[..n - 1].windows(2).all(|w| w[1] - w[0] == 5),
        "every 5 steps"
    );
    assert!(steps[n - 1] - steps[n - 2] < 5, "{:?}", &steps[n - 2..]);
    // The last row is the final state: x and vx of particle 1 as in final.csv.
    let fin = std::fs::read_to_string(dir.path().join("final.csv")).unwrap();
    let p1: Vec<&str> = fin.lines().nth(2).unwrap().split(',').collect();
    let last = rows.last().unwrap();
    let num = |s: &str| s.parse::<f64>().unwrap();
    assert_eq!(num(&last[3]), num(p1[1]), "x");
    assert_eq!(num(&last[4]), num(p1[4]), "vx");
    // During the contact the probed force is repulsive (+x on the sphere at +x).
    let fmax = rows.iter().map(|r| num(&r[5])).fold(f64::MIN, f64::max);
    assert!(
        fmax > 1.0 && fmax < 1.6,
        "peak contact force {fmax} N (Hertz: 1.4775)"
    );
}

/// `--threads 0` is refused with what to give instead; more threads than cores run, with
/// a warning that says why they slow the run.
#[test]
fn thread_counts_are_checked() {
    let dir = temp_dir("cli-threads");
    let zero = jamdem()
        .args([
            "run",
            "scenes/two_sphere.toml",
            "--quiet",
            "--threads",
            "0",
            "--out",
        ])
        .arg(dir.path().join("zero"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&zero.stderr);
    assert!(!zero.status.success(), "exit status {:?}", zero.status);
    assert!(err.contains("at least 1 thread"), "stderr: {err}");
    let cores = std::thread::available_parallelism().unwrap().get();
    let many = jamdem()
        .args(["run", "scenes/two_sphere.toml", "--quiet", "--threads"])
        .arg((cores + 1).to_string())
        .arg("--out")
        .arg(dir.path().join("many"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&many.stderr);
    assert!(many.status.success(), "stderr: {err}");
    assert!(
        err.contains(&format!("--threads {} on {cores} cores", cores + 1)),
        "stderr: {err}"
    );
}

/// A scene path that is not a regular file (`/dev/zero` was read until memory ran out)
/// is refused at once.
#[test]
fn a_scene_that_is_not_a_file_is_refused() {
    let out = jamdem().args(["check", "/dev/zero"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "exit status {:?}", out.status);
    assert!(
        err.contains("/dev/zero") && err.contains("not a regular file"),
        "stderr: {err}"
    );
}

/// `check` prints the memory estimate: the 8k bench's 8000 particles in tens of MiB.
#[test]
fn check_prints_the_memory_estimate() {
    let out = jamdem()
        .args(["check", "scenes/bench_settle8k.toml"])
        .env_remove("JAMDEM_MEMORY_LIMIT")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("memory: about "))
        .unwrap_or_else(|| panic!("no memory line in:\n{text}"));
    let mib = number_after(line, "about");
    assert!(
        line.contains(" MiB (8000 particles") && (10.0..50.0).contains(&mib),
        "{line}"
    );
}

/// A scene that needs more memory than `JAMDEM_MEMORY_LIMIT` allows is refused by `check`
/// and by `run` before anything is allocated, naming the key that sets its size.
#[test]
fn a_scene_beyond_the_memory_limit_is_refused() {
    let dir = temp_dir("cli-memory");
    let run_dir = dir.path().join("run").to_string_lossy().into_owned();
    for cmd in [&["check"][..], &["run", "--quiet", "--out", &run_dir][..]] {
        let out = jamdem()
            .args(cmd)
            .arg("scenes/bench_settle8k.toml")
            .env("JAMDEM_MEMORY_LIMIT", "1e6")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success(),
            "{cmd:?}: exit status {:?}",
            out.status
        );
        assert!(
            err.contains("key `particles.0.path` = \"data/init_8000.txt\"")
                && err.contains("(8000 particles) but JAMDEM_MEMORY_LIMIT allows 1 MiB"),
            "{cmd:?}: stderr: {err}"
        );
    }
    assert!(!std::path::Path::new(&run_dir)
        .join("checkpoint.bin")
        .exists());
    let out = jamdem()
        .args(["check", "scenes/two_sphere.toml"])
        .env("JAMDEM_MEMORY_LIMIT", "a lot")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("JAMDEM_MEMORY_LIMIT = \"a lot\""),
        "stderr: {err}"
    );
}

/// The VPP scenes take 0.3 × the grains' Rayleigh time (calibration/README.md, "The time
/// step"), and `check` prints the sleeve's spring step at that same factor: the step is
/// recomputed here from the materials of `scenes/vpp_compression.toml`.
#[test]
fn check_prints_the_vpp_step_and_the_sleeve_spring_step_at_its_safety() {
    let text = check_ok("scenes/vpp_compression.toml");
    // POM (E 2.9 GPa, ν 0.35, ρ 1410) at the smallest full-size radius, 1.47 mm.
    let (e, nu, rho, r): (f64, f64, f64, f64) = (2.9e9, 0.35, 1410.0, 1.47e-3);
    let g = e / (2.0 * (1.0 + nu));
    let t_r = std::f64::consts::PI * r * (rho / g).sqrt() / (0.1631 * nu + 0.8766);
    let dt = number_after(&text, "time step");
    assert!(rel(dt, 0.3 * t_r) < 1e-5, "step {dt:e} vs 0.3 × {t_r:e}");
    let line = text
        .lines()
        .find(|l| l.starts_with("membrane \"sleeve\""))
        .unwrap_or_else(|| panic!("no sleeve line in:\n{text}"));
    let (m, k) = (
        number_after(line, "mean node mass"),
        number_after(line, "k ="),
    );
    let spring = number_after(line, "0.3·2√(m/6k) =");
    assert!(
        rel(spring, 0.3 * 2.0 * (m / (6.0 * k)).sqrt()) < 1e-4,
        "{line}"
    );
    // The grains set the step: the sleeve's springs would allow about twice it.
    assert!(spring > 1.5 * dt, "{line}");
}
