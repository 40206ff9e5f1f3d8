//! The tools' CSV inputs: a header row naming the columns (found by name, in any order), comma
//! separated fields; blank lines and `#` comments are skipped, a byte-order mark is ignored.
//! Every error names the file, the line and what is wrong.

use anyhow::{Context, Result};
use std::path::Path;

/// A CSV file's rows, with the positions of the columns asked for.
#[derive(Debug)]
pub struct Csv {
    file: String,
    columns: Vec<usize>,
    rows: Vec<(usize, Vec<String>)>,
}

/// One row: its fields, by the index of the column in the list given to [`Csv::read`].
#[derive(Debug)]
pub struct Row<'a> {
    csv: &'a Csv,
    line: usize,
    fields: &'a [String],
}

impl Csv {
    /// Reads `path`, which must have every column of `required`.
    pub fn read(path: &Path, required: &[&str]) -> Result<Self> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).with_context(|| file.clone())?;
        let mut lines = text
            .trim_start_matches('\u{feff}')
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let header: Vec<&str> = lines.next().map(|(_, l)| l.split(',').map(str::trim).collect()).unwrap_or_default();
        let columns = required
            .iter()
            .map(|n| {
                header
                    .iter()
                    .position(|h| h == n)
                    .with_context(|| format!("{file}: no column {n:?} (needs {})", required.join(",")))
            })
            .collect::<Result<_>>()?;
        let rows = lines.map(|(i, l)| (i, l.split(',').map(|f| f.trim().to_string()).collect())).collect();
        Ok(Self { file, columns, rows })
    }

    pub fn rows(&self) -> impl Iterator<Item = Row<'_>> {
        self.rows.iter().map(|(line, fields)| Row { csv: self, line: *line, fields })
    }
}

impl Row<'_> {
    /// The field of the `c`-th required column.
    pub fn str(&self, c: usize) -> Result<&str> {
        self.csv
            .columns
            .get(c)
            .and_then(|i| self.fields.get(*i))
            .map(String::as_str)
            .with_context(|| format!("{}:{}: too few columns", self.csv.file, self.line))
    }

    /// The field of the `c`-th required column as a finite number.
    pub fn num(&self, c: usize) -> Result<f64> {
        let s = self.str(c)?;
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .with_context(|| format!("{}:{}: {s:?} is not a finite number", self.csv.file, self.line))
    }
}
