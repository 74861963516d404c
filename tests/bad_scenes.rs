//! Every scene in tests/scenes_bad/ is rejected with an error naming the file, the key
//! and what is wrong. Each file starts with `#!` directives:
//!
//! - `#! expect = TEXT`: a fragment the error message must contain (one or more);
//! - `#! key = a.b.c`: the dotted key the error must name (as `key \`a.b.c\``);
//! - `#! set = KEY=VALUE`: an override applied when loading (a bad `--set`);
//! - `#! build`: the file loads; the error comes from `Scene::build` (files read then).

use jamdem::scene::{Scene, SceneError};
use std::path::{Path, PathBuf};

struct Case {
    path: PathBuf,
    expect: Vec<String>,
    key: Option<String>,
    set: Vec<String>,
    at_build: bool,
}

fn parse(path: &Path) -> Case {
    let text = std::fs::read_to_string(path).unwrap();
    let mut c = Case {
        path: path.to_path_buf(),
        expect: Vec::new(),
        key: None,
        set: Vec::new(),
        at_build: false,
    };
    for line in text.lines() {
        let Some(d) = line.strip_prefix("#!") else {
            continue;
        };
        let d = d.trim();
        if d == "build" {
            c.at_build = true;
            continue;
        }
        let (k, v) = d
            .split_once(" = ")
            .unwrap_or_else(|| panic!("{}: bad directive {line}", path.display()));
        match k.trim() {
            "expect" => c.expect.push(v.to_string()),
            "key" => c.key = Some(v.to_string()),
            "set" => c.set.push(v.to_string()),
            other => panic!("{}: unknown directive {other}", path.display()),
        }
    }
    assert!(
        !c.expect.is_empty(),
        "{}: no `#! expect` line",
        path.display()
    );
    c
}

fn error_of(c: &Case) -> Result<SceneError, String> {
    match Scene::load(&c.path, &c.set) {
        Err(e) if !c.at_build => Ok(e),
        Err(e) => Err(format!(
            "expected to load and fail at build, failed at load: {e}"
        )),
        Ok(_) if !c.at_build => Err("loaded without error".into()),
        Ok(s) => match s.build() {
            Err(e) => Ok(e),
            Ok(_) => Err("built without error".into()),
        },
    }
}

fn check(c: &Case) -> Result<String, String> {
    let e = error_of(c)?;
    let msg = e.to_string();
    let name = c.path.file_name().unwrap().to_string_lossy();
    if !msg.contains(&*name) {
        return Err(format!("message lacks the file name {name}: {msg}"));
    }
    if let Some(k) = &c.key {
        if e.key != *k || !msg.contains(&format!("key `{k}`")) {
            return Err(format!("expected key `{k}`, got key `{}`: {msg}", e.key));
        }
    }
    for f in &c.expect {
        if !msg.contains(f.as_str()) {
            return Err(format!("message lacks `{f}`: {msg}"));
        }
    }
    Ok(msg)
}

#[test]
fn every_bad_scene_is_rejected_with_file_key_and_reason() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes_bad");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 12, "only {} bad scenes", files.len());
    let mut failures = Vec::new();
    for f in &files {
        let c = parse(f);
        match check(&c) {
            Ok(msg) => println!("ok   {}: {msg}", f.file_name().unwrap().to_string_lossy()),
            Err(why) => {
                println!("FAIL {}: {why}", f.file_name().unwrap().to_string_lossy());
                failures.push(format!(
                    "{}: {why}",
                    f.file_name().unwrap().to_string_lossy()
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} bad scenes not reported as expected:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

#[test]
fn bad_override_syntax_names_the_argument() {
    // `--set` without `=`: the whole argument is the key.
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/two_sphere.toml");
    let e = Scene::load(&p, &["materials.0.young".to_string()]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("two_sphere.toml")
            && msg.contains("key `materials.0.young`")
            && msg.contains("KEY=VALUE"),
        "{msg}"
    );
}

#[test]
fn override_of_an_out_of_range_value_is_caught_by_validation() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/two_sphere.toml");
    let e = Scene::load(&p, &["materials.pom.poisson=0.6".to_string()]).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("two_sphere.toml") && msg.contains("key `materials.0.poisson` = 0.6"),
        "{msg}"
    );
}
