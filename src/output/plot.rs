//! Plots drawn by an embedded matplotlib script: the script goes to `python3 -` on its
//! standard input with the run (or report) folder as its argument, so nothing but the
//! PNG is left behind. The VPP test's `stress_strain.png` and `jamdem fit`'s `fit.png`
//! are drawn this way.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

/// Run the matplotlib script `script` on `dir`. The error says what is missing and how
/// to get it; `instead` ends the message for a missing python3 (what the user can plot
/// by hand, e.g. "plot stress_strain.csv yourself").
pub fn draw(script: &str, dir: &Path, instead: &str) -> Result<(), String> {
    let mut child = Command::new("python3")
        .arg("-")
        .arg(dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            format!("python3 not found ({e}); install python3 and matplotlib (`python3 -m pip install matplotlib`), or {instead}")
        })?;
    child
        .stdin
        .take()
        .expect("stdin was piped")
        .write_all(script.as_bytes())
        .map_err(|e| e.to_string())?;
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    if out.status.success() {
        Ok(())
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("").to_string();
        Err(format!(
            "the plot script failed ({last}); it needs matplotlib (`python3 -m pip install matplotlib`)"
        ))
    }
}
