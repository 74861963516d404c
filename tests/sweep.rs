//! `jamdem sweep` through the binary: the index and its statuses, one preparation per
//! sample shared by its runs, reruns that skip finished runs and retry failed ones, an
//! unstable run recorded as failed while the others finish, shards (and the Slurm
//! script's tasks run by hand) that together give the runs of one sweep, and bad sweep
//! files. The sweep is tests/sweep/tiny_sweep.toml: 2 seeds × 3 rates on a 60-grain box.

mod common;
use common::*;
use jamdem::calibration::sweep::{plan, shard_runs, Shard};
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

/// Copy tests/sweep/ into a fresh folder (so the sweep's outputs land there).
fn sweep_dir(tag: &str) -> (tempfile::TempDir, PathBuf) {
    let tmp = temp_dir(tag);
    for f in ["tiny.toml", "tiny_sweep.toml"] {
        fs::copy(root().join("tests/sweep").join(f), tmp.path().join(f)).unwrap();
    }
    let file = tmp.path().join("tiny_sweep.toml");
    (tmp, file)
}

fn jamdem(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_jamdem"))
        .args(args)
        .output()
        .unwrap();
    eprintln!(
        "jamdem {}: {}\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// An index file as rows of column → value.
fn read_index(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let head: Vec<String> = split(lines.next().unwrap());
    lines
        .map(|l| head.iter().cloned().zip(split(l)).collect())
        .collect()
}

/// One CSV line (quoted fields, doubled quotes), written out here independently.
fn split(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut q) = (Vec::new(), String::new(), false);
    let cs: Vec<char> = line.chars().collect();
    let mut i = 0;
    while i < cs.len() {
        let c = cs[i];
        if q && c == '"' && cs.get(i + 1) == Some(&'"') {
            cur.push('"');
            i += 1;
        } else if c == '"' {
            q = !q;
        } else if c == ',' && !q {
            out.push(std::mem::take(&mut cur));
        } else {
            cur.push(c);
        }
        i += 1;
    }
    out.push(cur);
    out
}

fn mtime(p: &Path) -> SystemTime {
    fs::metadata(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .modified()
        .unwrap()
}

fn subdirs(p: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = fs::read_dir(p)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn a_sweep_prepares_each_sample_once_records_failures_and_reruns_only_what_is_left() {
    let (tmp, file) = sweep_dir("sweep");
    let out = tmp.path().join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    let first = jamdem(&["sweep", f, "--jobs", "2", "--out", o]);
    // Two runs go unstable: the sweep finishes the others and says so by its exit code.
    assert_eq!(first.status.code(), Some(1), "{}", stderr(&first));
    let rows = read_index(&out.join("index.csv"));
    assert_eq!(rows.len(), 6);
    let ids: Vec<&str> = rows.iter().map(|r| r["id"].as_str()).collect();
    assert_eq!(ids, ["r000", "r001", "r002", "r003", "r004", "r005"]);
    for r in &rows {
        let unstable = r["rate"] == "100000.0";
        assert_eq!(
            r["status"],
            if unstable { "failed" } else { "done" },
            "{r:?}"
        );
        if unstable {
            assert!(r["message"].contains("overlap"), "{r:?}");
        } else {
            assert!(r["message"].is_empty(), "{r:?}");
            let dir = out.join(&r["folder"]);
            for f in [
                "summary.json",
                "series.csv",
                "final.csv",
                "scene.resolved.toml",
            ] {
                assert!(dir.join(f).is_file(), "{}: no {f}", dir.display());
            }
            // Started from the sample: the settle stage did not run in this folder.
            assert!(!dir.join("state_settle.bin").exists(), "{}", dir.display());
            let summary = fs::read_to_string(dir.join("summary.json")).unwrap();
            assert!(summary.contains("\"load\""), "{summary}");
            assert!(r["wall_s"].parse::<f64>().unwrap() > 0.0, "{r:?}");
        }
        // One sample per seed.
        let want = if r["seed"] == "1" {
            "prep/p00"
        } else {
            "prep/p01"
        };
        assert_eq!(r["sample"], want, "{r:?}");
        assert!(r["folder"].starts_with(&format!("runs/{}_seed-", r["id"])));
    }
    // Exactly two preparations, each with its saved sample; six run folders.
    let preps = subdirs(&out.join("prep"));
    assert_eq!(preps.len(), 2, "{preps:?}");
    for p in &preps {
        assert!(p.join("state_settle.bin").is_file(), "{}", p.display());
    }
    assert_eq!(subdirs(&out.join("runs")).len(), 6);
    // The two samples differ (two seeds), and each run's resolved scene names its seed.
    let s0 = fs::read(preps[0].join("state_settle.bin")).unwrap();
    let s1 = fs::read(preps[1].join("state_settle.bin")).unwrap();
    assert_ne!(s0, s1);
    // The GrainLearning table: a `!` header naming the axes, one row per run.
    let gl = fs::read_to_string(out.join("tiny_sweep_Iter0_Samples.txt")).unwrap();
    let mut gl_lines = gl.lines();
    assert_eq!(
        gl_lines.next().unwrap(),
        "!OMP_NUM_THREADS description key seed rate"
    );
    let gl_rows: Vec<Vec<&str>> = gl_lines.map(|l| l.split_whitespace().collect()).collect();
    assert_eq!(gl_rows.len(), 6);
    assert_eq!(gl_rows[5][1], "tiny_sweep_Iter0_Sample5");
    assert_eq!(gl_rows[5][2], "5");
    assert_eq!(gl_rows[5][3].parse::<f64>().unwrap(), 2.0);
    assert_eq!(gl_rows[5][4].parse::<f64>().unwrap(), 1.0e5);

    // Rerun, with one finished run marked failed by hand: the other finished runs are
    // skipped (their folders untouched, their wall times kept), the marked one and the
    // failed ones run again; no sample is prepared again.
    let index = out.join("index.csv");
    let text = fs::read_to_string(&index).unwrap();
    let redo = rows.iter().find(|r| r["id"] == "r001").unwrap();
    let line = text.lines().find(|l| l.starts_with("r001,")).unwrap();
    fs::write(
        &index,
        text.replace(line, &line.replace(",done,", ",failed,")),
    )
    .unwrap();
    let before: Vec<(SystemTime, String)> = rows
        .iter()
        .map(|r| {
            let f = out.join(&r["folder"]).join("series.csv");
            (mtime(&f), r["wall_s"].clone())
        })
        .collect();
    let prep_time = mtime(&preps[0].join("state_settle.bin"));
    std::thread::sleep(std::time::Duration::from_millis(20));
    let second = jamdem(&["sweep", f, "--jobs", "2", "--out", o]);
    assert_eq!(second.status.code(), Some(1), "{}", stderr(&second));
    assert!(
        stderr(&second).contains("6 runs: 3 skipped"),
        "{}",
        stderr(&second)
    );
    let again = read_index(&index);
    for (k, r) in again.iter().enumerate() {
        let series = out.join(&r["folder"]).join("series.csv");
        let unstable = r["rate"] == "100000.0";
        if r["id"] == redo["id"] {
            assert_eq!(r["status"], "done", "{r:?}");
            assert_ne!(mtime(&series), before[k].0, "{r:?} was not rerun");
        } else if unstable {
            assert_eq!(r["status"], "failed", "{r:?}");
            assert_ne!(mtime(&series), before[k].0, "{r:?} was not retried");
        } else {
            assert_eq!(r["status"], "done", "{r:?}");
            assert_eq!(mtime(&series), before[k].0, "{r:?} was rerun");
            assert_eq!(r["wall_s"], before[k].1, "{r:?}");
        }
    }
    assert_eq!(mtime(&preps[0].join("state_settle.bin")), prep_time);
}

/// A sweep of the tiny scene without the unstable rate (4 runs, 2 samples).
fn stable_sweep(tag: &str) -> (tempfile::TempDir, PathBuf) {
    let (tmp, file) = sweep_dir(tag);
    let text = fs::read_to_string(&file)
        .unwrap()
        .replace("[0.5, 1.0, 1.0e5]", "[0.5, 1.0]");
    fs::write(&file, text).unwrap();
    (tmp, file)
}

#[test]
fn shards_are_disjoint_and_together_give_the_runs_of_one_sweep() {
    // The partition itself, for every shard count up to past the run count.
    let sweep = plan(&root().join("tests/sweep/tiny_sweep.toml"), None, None).unwrap();
    assert_eq!(sweep.runs.len(), 6);
    assert_eq!(sweep.groups.len(), 2);
    for n in 1..=8 {
        let mut all: Vec<usize> = (0..n)
            .flat_map(|i| shard_runs(&sweep, Shard { index: i, count: n }))
            .collect();
        all.sort_unstable();
        assert_eq!(all, (0..6).collect::<Vec<_>>(), "{n} shards");
    }
    // Two shards: one sample each, none prepared twice.
    assert_eq!(shard_runs(&sweep, Shard { index: 0, count: 2 }), [0, 1, 2]);

    // Through the binary: 3 shards of 4 runs, then collect.
    let (tmp, file) = stable_sweep("shards");
    let out = tmp.path().join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    let mut ids = Vec::new();
    for i in 0..3 {
        let s = format!("{i}/3");
        let r = jamdem(&["sweep", f, "--shard", &s, "--out", o, "--jobs", "2"]);
        assert!(r.status.success(), "{}", stderr(&r));
        let rows = read_index(&out.join(format!("index.shard-{i}-of-3.csv")));
        assert!(!rows.is_empty());
        for row in rows {
            assert_eq!(row["status"], "done", "{row:?}");
            ids.push(row["id"].clone());
        }
    }
    let n = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), n, "a run in two shards");
    assert_eq!(ids, ["r000", "r001", "r002", "r003"]);
    assert!(!out.join("index.csv").exists());
    let c = jamdem(&["sweep", f, "--out", o, "--collect"]);
    assert!(c.status.success(), "{}", stderr(&c));
    let rows = read_index(&out.join("index.csv"));
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| r["status"] == "done"), "{rows:?}");
    // A group split between shards was prepared by each of them in its own folder.
    let preps = subdirs(&out.join("prep"));
    assert!(preps.len() >= 2 && preps.len() <= 4, "{preps:?}");
}

#[test]
fn the_slurm_script_runs_its_tasks_by_hand() {
    let (tmp, file) = stable_sweep("slurm");
    let out = tmp.path().join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    let w = jamdem(&["sweep", f, "--out", o, "--slurm", "2"]);
    assert!(w.status.success(), "{}", stderr(&w));
    assert!(
        stderr(&w).contains("sbatch --dependency=afterany"),
        "{}",
        stderr(&w)
    );
    let script = fs::read_to_string(out.join("sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-1"), "{script}");
    assert!(
        script.contains("--shard \"${SLURM_ARRAY_TASK_ID}/2\""),
        "{script}"
    );
    // Each array task, as Slurm would start it (the #SBATCH lines are comments to bash).
    for task in 0..2 {
        let r = Command::new("bash")
            .arg(out.join("sweep.sbatch"))
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("JAMDEM", env!("CARGO_BIN_EXE_jamdem"))
            .output()
            .unwrap();
        assert!(r.status.success(), "task {task}: {}", stderr(&r));
        assert!(out.join(format!("index.shard-{task}-of-2.csv")).is_file());
    }
    let r = Command::new("bash")
        .arg(out.join("collect.sbatch"))
        .env("JAMDEM", env!("CARGO_BIN_EXE_jamdem"))
        .output()
        .unwrap();
    assert!(r.status.success(), "collect: {}", stderr(&r));
    let rows = read_index(&out.join("index.csv"));
    assert_eq!(rows.len(), 4);
    assert!(rows.iter().all(|r| r["status"] == "done"), "{rows:?}");
    // Each shard held one whole sample: two preparations, as in one sweep.
    assert_eq!(subdirs(&out.join("prep")).len(), 2);
}

/// The error of `jamdem sweep` on a sweep file made from the tiny one by `edit`.
fn bad(edit: impl Fn(&str) -> String, extra: &[&str]) -> String {
    let (tmp, file) = sweep_dir("bad");
    let text = edit(&fs::read_to_string(&file).unwrap());
    fs::write(&file, text).unwrap();
    let out = tmp.path().join("out");
    let mut args = vec![
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let r = jamdem(&args);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    // Refused before anything ran.
    assert!(!out.join("runs").exists());
    stderr(&r)
}

#[test]
fn bad_sweep_files_are_refused_with_the_file_key_and_what_is_allowed() {
    let e = bad(|t| t.replace("prepare =", "prepar ="), &[]);
    assert!(e.contains("tiny_sweep.toml"), "{e}");
    assert!(e.contains("prepar") && e.contains("prepare"), "{e}");

    let e = bad(
        |t| {
            format!("{t}\n[[axes]]\nname = \"mu\"\nkey = \"materials.0.frction\"\nvalues = [0.3]\n")
        },
        &[],
    );
    assert!(e.contains("axis `mu`"), "{e}");
    assert!(e.contains("materials.0"), "{e}");
    assert!(e.contains("friction"), "{e}"); // the allowed keys

    let e = bad(
        |t| {
            format!("{t}\n[[axes]]\nname = \"mu\"\nkey = \"materials.pom.friction\"\nvalues = []\n")
        },
        &[],
    );
    assert!(e.contains("axes.2.values") && e.contains("no value"), "{e}");

    let e = bad(
        |t| format!("{t}\n[[axes]]\nname = \"mystery\"\nvalues = [1]\n"),
        &[],
    );
    assert!(e.contains("vacuum, rate, seed, scene"), "{e}");

    let e = bad(
        |t| t.replace("prepare = \"settle\"", "prepare = \"load\""),
        &[],
    );
    assert!(
        e.contains("save_state") && e.contains("[\"settle\"]"),
        "{e}"
    );

    let e = bad(|t| t.to_string(), &["--shard", "3/2"]);
    assert!(e.contains("3/2") && e.contains("0 ≤ I < N"), "{e}");
}

#[test]
fn a_grainlearning_table_drives_the_runs() {
    // A table as GrainLearning's write_to_table writes it: the seed (a shortcut), the
    // rate (a shortcut) and a scene key as parameter names.
    let (tmp, _) = sweep_dir("table");
    let table = tmp.path().join("tiny_Iter0_Samples.txt");
    fs::write(
        &table,
        "!OMP_NUM_THREADS description key seed rate materials.0.friction \n\
          1 tiny_Iter0_Sample0         0       1.0000000000e+00       5.0000000000e-01       3.0000000000e-01 \n\
          1 tiny_Iter0_Sample1         1       1.0000000000e+00       1.0000000000e+00       3.0000000000e-01 \n\
          1 tiny_Iter0_Sample2         2       1.0000000000e+00       1.0000000000e+00       4.5000000000e-01 \n",
    )
    .unwrap();
    let file = tmp.path().join("gl.toml");
    fs::write(
        &file,
        "scene = \"tiny.toml\"\nprepare = \"settle\"\nrate_length = 0.03\n",
    )
    .unwrap();
    let out = tmp.path().join("out");
    let r = jamdem(&[
        "sweep",
        file.to_str().unwrap(),
        "--table",
        table.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let rows = read_index(&out.join("index.csv"));
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[2]["folder"], "runs/r002_tiny-Iter0-Sample2");
    assert_eq!(rows[2]["materials.0.friction"], "0.45");
    assert!(rows.iter().all(|r| r["status"] == "done"), "{rows:?}");
    // The friction shapes the sample: rows 0 and 1 share one, row 2 has its own.
    assert_eq!(rows[0]["sample"], rows[1]["sample"]);
    assert_ne!(rows[1]["sample"], rows[2]["sample"]);
    let resolved =
        fs::read_to_string(out.join(&rows[2]["folder"]).join("scene.resolved.toml")).unwrap();
    assert!(resolved.contains("friction = 0.45"), "{resolved}");
    // The table the sweep writes back holds the same parameters.
    let gl = fs::read_to_string(out.join("gl_Iter0_Samples.txt")).unwrap();
    let last: Vec<f64> = gl
        .lines()
        .nth(3)
        .unwrap()
        .split_whitespace()
        .skip(3)
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(last, [1.0, 1.0, 0.45]);

    // The same table with row 2's friction changed: rows 0 and 1 and their sample are
    // kept; row 2 (same id and folder) runs again on a new sample.
    let series = |r: usize| mtime(&out.join(&rows[r]["folder"]).join("series.csv"));
    let state = |p: &str| mtime(&out.join(p).join("state_settle.bin"));
    let (s0, s2) = (series(0), series(2));
    let (p0, p2) = (state(&rows[0]["sample"]), state(&rows[2]["sample"]));
    let text = fs::read_to_string(&table).unwrap();
    fs::write(&table, text.replace("4.5000000000e-01", "5.0000000000e-01")).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let r = jamdem(&[
        "sweep",
        file.to_str().unwrap(),
        "--table",
        table.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("3 runs: 2 skipped"), "{}", stderr(&r));
    assert_eq!(series(0), s0);
    assert_ne!(series(2), s2);
    assert_eq!(state(&rows[0]["sample"]), p0);
    assert_ne!(state(&rows[2]["sample"]), p2);
    let again = read_index(&out.join("index.csv"));
    assert_eq!(again[2]["materials.0.friction"], "0.5");
    assert_eq!(again[2]["status"], "done");
}

#[test]
fn scenes_that_differ_after_the_prepare_stage_share_one_sample() {
    // A "direction" axis over two scenes that differ only in their load stage (and name):
    // one preparation for both; a seed splits them.
    let (tmp, file) = sweep_dir("scenes");
    let tiny = fs::read_to_string(tmp.path().join("tiny.toml")).unwrap();
    let lift = tiny
        .replace(
            "velocity = [0.0, 0.0, -0.03]",
            "velocity = [0.0, 0.0, 0.03]",
        )
        .replace("name = \"sweep_tiny\"", "name = \"sweep_tiny_lift\"");
    assert_ne!(lift, tiny);
    fs::write(tmp.path().join("tiny_lift.toml"), lift).unwrap();
    let text = fs::read_to_string(&file).unwrap();
    let text = text.replace(
        "[[axes]]\nname = \"seed\"\nvalues = [1, 2]\n",
        "[[axes]]\nname = \"direction\"\nscenes = [\"tiny.toml\", \"tiny_lift.toml\"]\nlabels = [\"press\", \"lift\"]\n",
    );
    assert!(text.contains("direction"));
    fs::write(&file, &text).unwrap();
    let sweep = plan(&file, None, None).unwrap();
    assert_eq!(sweep.runs.len(), 6);
    assert_eq!(sweep.groups.len(), 1, "{:?}", sweep.groups);
    assert_eq!(sweep.runs[3].folder, "runs/r003_direction-lift_rate-0.5");
    assert!(sweep.runs[3].scene.ends_with("tiny_lift.toml"));
    // The rate keeps each scene's direction.
    assert!(
        sweep.runs[3].overrides[0].ends_with("=[0.0, 0.0, 0.015]"),
        "{:?}",
        sweep.runs[3].overrides
    );
    assert!(
        sweep.runs[0].overrides[0].ends_with("=[0.0, 0.0, -0.015]"),
        "{:?}",
        sweep.runs[0].overrides
    );
    let seeded = text.replacen(
        "[[axes]]",
        "[keys]\nseed = \"particles.0.seed\"\n\n[[axes]]\nname = \"seed\"\nvalues = [1, 2]\n\n[[axes]]",
        1,
    );
    fs::write(&file, seeded).unwrap();
    assert_eq!(plan(&file, None, None).unwrap().groups.len(), 2);
}
