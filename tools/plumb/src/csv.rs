//! The tools' CSV inputs: a header row naming the columns (found by name, in any order, any
//! case), fields separated by commas, or by semicolons or tabs when the header has no comma (the
//! exports of European total-station software); quoted fields lose their quotes; blank lines and
//! `#` comments are skipped, a byte-order mark is ignored. Every error names the file, the line
//! and what is wrong.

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

/// The fields of one line: split on `sep`, trimmed, surrounding double quotes removed.
fn fields(line: &str, sep: char) -> Vec<String> {
    line.split(sep)
        .map(|f| {
            let f = f.trim();
            f.strip_prefix('"').and_then(|g| g.strip_suffix('"')).unwrap_or(f).trim().to_string()
        })
        .collect()
}

impl Csv {
    /// Reads `path`, which must have every column of `required`.
    pub fn read(path: &Path, required: &[&str]) -> Result<Self> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).with_context(|| file.clone())?;
        Self::parse(&text, &file, required)
    }

    fn parse(text: &str, file: &str, required: &[&str]) -> Result<Self> {
        let mut lines = text
            .trim_start_matches('\u{feff}')
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let header_line = lines.next().map(|(_, l)| l).unwrap_or_default();
        let sep = [',', ';', '\t'].into_iter().find(|c| header_line.contains(*c)).unwrap_or(',');
        let header = fields(header_line, sep);
        let columns = required
            .iter()
            .map(|n| {
                header
                    .iter()
                    .position(|h| h.eq_ignore_ascii_case(n))
                    .with_context(|| format!("{file}: no column {n:?} (needs {})", required.join(",")))
            })
            .collect::<Result<_>>()?;
        let rows = lines.map(|(i, l)| (i, fields(l, sep))).collect();
        Ok(Self { file: file.to_string(), columns, rows })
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

    /// The line this row is on, for messages.
    pub fn line(&self) -> usize {
        self.line
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(csv: &Csv) -> Vec<(String, f64)> {
        csv.rows().map(|r| (r.str(0).unwrap().to_string(), r.num(1).unwrap())).collect()
    }

    #[test]
    fn columns_by_name_in_any_order_case_and_separator() {
        let want = vec![("a".to_string(), 1.5), ("b".to_string(), -2.0)];
        for text in [
            "\u{feff}z_mm,id\n1.5,a\n# note\n\n-2,b\n",
            "ID;Z_MM;extra\n\"a\";1.5;x\nb;-2;y\n",
            "Id\tZ_mm\na\t1.5\nb\t-2\n",
        ] {
            let csv = Csv::parse(text, "t.csv", &["id", "z_mm"]).unwrap();
            assert_eq!(values(&csv), want, "{text:?}");
        }
    }

    #[test]
    fn a_missing_column_or_a_bad_number_is_named() {
        let e = Csv::parse("id,x_mm\n", "t.csv", &["id", "z_mm"]).unwrap_err().to_string();
        assert!(e.contains("t.csv") && e.contains("z_mm"), "{e}");
        let csv = Csv::parse("id,z_mm\na,NaN\nb\n", "t.csv", &["id", "z_mm"]).unwrap();
        let rows: Vec<Row> = csv.rows().collect();
        assert!(rows[0].num(1).unwrap_err().to_string().contains("t.csv:2"));
        assert!(rows[1].num(1).unwrap_err().to_string().contains("t.csv:3: too few columns"));
    }
}
