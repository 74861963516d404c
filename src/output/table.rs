//! A small reader for the CSV files a run writes (`probes.csv`, `final.csv`,
//! `stress_strain.csv`, …): one header line of column names, then rows of fields split at
//! commas. The cross-checks read jamdem's and the peers' files with it, and the
//! calibration pipeline reads run folders with it.

use std::fs;
use std::path::Path;

/// A CSV table held as text: the column names and every row's raw fields, trimmed of
/// surrounding whitespace. Numbers are parsed only when a column is asked for.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Column names, in file order.
    pub header: Vec<String>,
    /// Rows of raw fields, in file order; a row may be shorter than the header.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// Read a comma-separated file whose first non-blank line is the header; blank lines
    /// are skipped. Fails when the file cannot be read or holds no line at all.
    pub fn read(path: &Path) -> Result<Table, String> {
        let text =
            fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| format!("{} is empty", path.display()))?
            .split(',')
            .map(|s| s.trim().to_string())
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
            .collect();
        Ok(Table { header, rows })
    }

    /// The column `name` parsed as numbers (in the file's units), one per row. Fails when
    /// there is no such column or a row's field is missing or not a number.
    pub fn col(&self, name: &str) -> Result<Vec<f64>, String> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("no column `{name}` (have {})", self.header.join(",")))?;
        self.rows
            .iter()
            .map(|r| {
                r.get(k)
                    .and_then(|v| v.parse::<f64>().ok())
                    .ok_or_else(|| format!("column `{name}`: not a number in row {r:?}"))
            })
            .collect()
    }

    /// The column `name` as text, one field per row (empty where a row is short). Fails
    /// when there is no such column.
    pub fn text(&self, name: &str) -> Result<Vec<String>, String> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("no column `{name}`"))?;
        Ok(self
            .rows
            .iter()
            .map(|r| r.get(k).cloned().unwrap_or_default())
            .collect())
    }
}
