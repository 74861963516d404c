//! The run folder: the files a run writes there, the lock held while it writes, and the
//! refusal (or, with `--force`, the clearing) of another run's outputs before a fresh run.
//!
//! Two runs into one folder would interleave `series.csv`; a fresh run over an old one
//! would leave the old `final.csv`, `summary.json` and `checkpoint.bin` beside the new
//! scene for `--resume` to "complete". So a run holds `.jamdem.lock` (its process id and
//! start time) from the moment it claims the folder until it returns; a lock whose process
//! is gone (killed) is recognised as stale and taken over. A fresh run (or `--start-from`)
//! refuses a folder holding any file of [`RUN_FILES`] unless `--force`, which deletes
//! exactly those files first, and nothing else.

use super::RunError;
use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The names a run writes in its folder (`*` stands for any text), the lock included.
/// `tests/run_folder.rs` checks that a run with every output on writes nothing else.
pub const RUN_FILES: &[&str] = &[
    "scene.resolved.toml",
    "scene.path",
    "series.csv",
    "probes.csv",
    "stress_strain.csv",
    "stress_strain.json",
    "stress_strain.png",
    "absorber.csv",
    "absorber.json",
    "absorber.png",
    "final.csv",
    "summary.json",
    "checkpoint.bin",
    "state_*.bin",
    "particles.pvd",
    "wall_*.vtu",
    "vtk",
    "snapshots",
    "*.tmp",
];

/// Name of the lock file.
const LOCK: &str = ".jamdem.lock";

/// Whether `name` matches `pattern` (one `*` at most, for any text).
fn matches(pattern: &str, name: &str) -> bool {
    match pattern.split_once('*') {
        None => pattern == name,
        Some((head, tail)) => {
            name.len() >= head.len() + tail.len() && name.starts_with(head) && name.ends_with(tail)
        }
    }
}

/// Whether a run wrote the entry `name`.
pub fn is_run_file(name: &str) -> bool {
    RUN_FILES.iter().any(|p| matches(p, name))
}

/// The folder claimed by a run: its lock, released (deleted) when dropped.
pub(super) struct Claim {
    lock: PathBuf,
}

impl Drop for Claim {
    fn drop(&mut self) {
        // Only our own lock: a lock taken over by another run stays.
        if read_lock(&self.lock).is_some_and(|l| l == Holder::me()) {
            let _ = fs::remove_file(&self.lock);
        }
    }
}

/// Who holds a lock: process id and the process's start time (clock ticks since boot,
/// from `/proc/<pid>/stat`), so that a reused pid is not mistaken for the holder.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Holder {
    pid: u32,
    start: u64,
}

impl Holder {
    fn me() -> Holder {
        let pid = std::process::id();
        Holder {
            pid,
            start: process_start(pid).unwrap_or(0),
        }
    }

    /// Whether the holder still runs. Where `/proc` cannot tell (not Linux), a lock is
    /// taken as held.
    fn alive(&self) -> bool {
        if !Path::new("/proc/self/stat").exists() {
            return true;
        }
        process_start(self.pid).is_some_and(|s| s == self.start)
    }
}

/// Start time of process `pid` (field 22 of `/proc/<pid>/stat`), `None` when it is gone.
fn process_start(pid: u32) -> Option<u64> {
    let stat = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

fn read_lock(path: &Path) -> Option<Holder> {
    let text = fs::read_to_string(path).ok()?;
    let field = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(k)?.strip_prefix('=')?.trim().parse().ok())
    };
    Some(Holder {
        pid: field("pid")? as u32,
        start: field("start")?,
    })
}

/// Create the lock file; `Ok(false)` when it exists already.
fn try_lock(path: &Path) -> io::Result<bool> {
    let me = Holder::me();
    match fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(mut f) => {
            writeln!(f, "pid={}\nstart={}", me.pid, me.start)?;
            f.sync_all()?;
            Ok(true)
        }
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(e),
    }
}

/// Claim `dir` for a run: create it, take its lock (taking over a stale one), and for a
/// fresh run refuse, or with `force` delete, another run's outputs. `log` receives the
/// lines worth telling (a stale lock taken over, files cleared).
pub(super) fn claim(
    dir: &Path,
    fresh: bool,
    force: bool,
    log: &dyn Fn(&str),
) -> Result<Claim, RunError> {
    let io = |what: &str, p: &Path| {
        let what = format!("{what} {}", p.display());
        move |e: io::Error| RunError::Io(format!("{what}: {e}"))
    };
    fs::create_dir_all(dir).map_err(io("cannot create the run folder", dir))?;
    let lock = dir.join(LOCK);
    // Two tries: the second after removing a stale lock (if another run removes it and
    // locks first, this one is refused as if it had been there all along).
    for _ in 0..2 {
        if try_lock(&lock).map_err(io("cannot create the lock", &lock))? {
            let claim = Claim { lock };
            if fresh {
                clear_outputs(dir, force, log)?;
            }
            return Ok(claim);
        }
        match read_lock(&lock) {
            Some(h) if h.alive() => {
                return Err(RunError::Io(format!(
                    "{} is in use: another jamdem run (process {}) is writing into it ({} holds its id). \
                     Wait for it to end, stop it, or give this run another --out",
                    dir.display(),
                    h.pid,
                    lock.display()
                )))
            }
            h => {
                log(&format!(
                    "{} was left by a run that no longer runs ({}); taking it over",
                    lock.display(),
                    h.map_or("unreadable".into(), |h| format!("process {}", h.pid))
                ));
                fs::remove_file(&lock).map_err(io("cannot remove the stale lock", &lock))?;
            }
        }
    }
    Err(RunError::Io(format!(
        "{} is in use: another jamdem run took its lock first",
        dir.display()
    )))
}

/// Before a fresh run: the entries of `dir` that a run wrote, refused unless `force`,
/// which deletes them (and only them).
fn clear_outputs(dir: &Path, force: bool, log: &dyn Fn(&str)) -> Result<(), RunError> {
    let entries = fs::read_dir(dir)
        .map_err(|e| RunError::Io(format!("cannot list {}: {e}", dir.display())))?;
    let mut found: Vec<String> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| is_run_file(n))
        .collect();
    found.sort();
    if found.is_empty() {
        return Ok(());
    }
    if !force {
        let shown: Vec<&str> = found.iter().take(6).map(String::as_str).collect();
        return Err(RunError::Io(format!(
            "{} holds the outputs of another run ({}{}); a new run there would mix with them. \
             Continue that run with --resume {0}, write this one elsewhere with --out, \
             or give --force to delete those outputs first",
            dir.display(),
            shown.join(", "),
            if found.len() > shown.len() {
                format!(" and {} more", found.len() - shown.len())
            } else {
                String::new()
            }
        )));
    }
    for name in &found {
        let p = dir.join(name);
        let gone = if p.is_dir() {
            fs::remove_dir_all(&p)
        } else {
            fs::remove_file(&p)
        };
        gone.map_err(|e| RunError::Io(format!("--force: cannot delete {}: {e}", p.display())))?;
    }
    log(&format!(
        "--force: deleted the {} outputs of the previous run in {}",
        found.len(),
        dir.display()
    ));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_match_names() {
        assert!(is_run_file("state_settle.bin"));
        assert!(is_run_file("series.csv"));
        assert!(is_run_file("checkpoint.bin.tmp"));
        assert!(is_run_file("wall_cone.vtu"));
        assert!(!is_run_file("notes.txt"));
        assert!(!is_run_file("state_.binx"));
        assert!(!matches("state_*.bin", "state.bin"));
    }

    #[test]
    fn this_process_is_alive_and_a_dead_pid_is_not() {
        let me = Holder::me();
        assert!(me.alive());
        // A start time that is not this process's: a reused pid.
        let other = Holder {
            pid: me.pid,
            start: me.start + 1,
        };
        if Path::new("/proc/self/stat").exists() {
            assert!(!other.alive());
        }
    }
}
