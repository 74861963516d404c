//! `--set KEY=VALUE`: overrides applied to the TOML tree before serde reads it.

use super::{err, SceneError};
use std::path::Path;

/// Apply one `key=value` override (`stages.1.duration=0.2`, `stages.settle.steps=10`) to
/// a TOML tree. Array items are addressed by 0-based index or by their `name`.
pub fn apply_override(root: &mut toml::Value, file: &Path, kv: &str) -> Result<(), SceneError> {
    let (key, raw) = kv.split_once('=').ok_or_else(|| {
        err(
            file,
            kv,
            "",
            "--set needs KEY=VALUE, e.g. --set stages.1.duration=0.2",
        )
    })?;
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = root;
    for (depth, part) in parts.iter().enumerate() {
        let last = depth + 1 == parts.len();
        let here = parts[..=depth].join(".");
        node = match node {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), value);
                    return Ok(());
                }
                t.entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let len = a.len();
                let idx = match part.parse::<usize>() {
                    Ok(i) if i < len => i,
                    Ok(i) => {
                        return Err(err(file, here, i, format!("index out of range: the array has {len} items (0-based)")))
                    }
                    Err(_) => a
                        .iter()
                        .position(|v| v.get("name").and_then(|n| n.as_str()) == Some(part))
                        .ok_or_else(|| err(file, &here, part, "no item of that name in the array; use a 0-based index or an item's `name`"))?,
                };
                if last {
                    a[idx] = value;
                    return Ok(());
                }
                &mut a[idx]
            }
            _ => {
                return Err(err(
                    file,
                    here,
                    "",
                    "is not a table or an array, so it has no sub-keys",
                ))
            }
        };
    }
    Ok(())
}
