//! The CSV files of INTERFACES.md (a dataset's `frames.csv` and `attitude.csv`, surveyed
//! targets and points), as serde types read and written with the `csv` crate. One reader for
//! all of them: a header row names the columns (found by name, in any order, any case; extra
//! columns are ignored); fields are separated by commas, or by semicolons or tabs when the
//! header has no comma (the exports of European total-station software); quoted fields, blank
//! lines, `#` comment lines and a byte-order mark are fine. Every error names the file and the line.

use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: header {header:?} has no column {column:?} (needs {needs})")]
    Column { path: String, header: String, column: String, needs: String },
    #[error("{path}:{line}: {message}")]
    Line { path: String, line: u64, message: String },
}

/// The rows of a file that parsed, each with its line, and the errors of those that did not
/// (a reader may stop at the first, or count and skip them).
#[derive(Debug)]
pub struct Records<T> {
    pub rows: Vec<(u64, T)>,
    pub bad: Vec<CsvError>,
}

impl<T> Records<T> {
    /// The rows, or the first bad line.
    pub fn all(self) -> Result<Vec<(u64, T)>, CsvError> {
        match self.bad.into_iter().next() {
            Some(e) => Err(e),
            None => Ok(self.rows),
        }
    }
}

/// Reads `path` into rows of `T`, whose field names are the (lower-case) column names. The
/// header must have every column of `required`.
pub fn read<T: DeserializeOwned>(path: &Path, required: &[&str]) -> Result<Records<T>, CsvError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io { path: name.clone(), source })?;
    parse(&text, &name, required)
}

/// [`read`] on text; `path` names it in messages.
pub fn parse<T: DeserializeOwned>(text: &str, path: &str, required: &[&str]) -> Result<Records<T>, CsvError> {
    // Blank lines and `#` comments are dropped here; `lines[k]` is the file's line number of
    // the k-th line kept, for messages.
    let (mut clean, mut lines) = (String::with_capacity(text.len()), Vec::new());
    for (i, l) in text.trim_start_matches('\u{feff}').lines().enumerate() {
        if !(l.trim().is_empty() || l.trim_start().starts_with('#')) {
            clean.push_str(l);
            clean.push('\n');
            lines.push(i as u64 + 1);
        }
    }
    let header_line = clean.lines().next().unwrap_or_default();
    let sep = [b',', b';', b'\t'].into_iter().find(|c| header_line.as_bytes().contains(c)).unwrap_or(b',');
    let mut reader =
        csv::ReaderBuilder::new().delimiter(sep).trim(csv::Trim::All).flexible(true).from_reader(clean.as_bytes());
    let file_line = |p: Option<&csv::Position>| {
        let kept = p.map_or(0, csv::Position::line) as usize;
        kept.checked_sub(1).and_then(|k| lines.get(k)).copied().unwrap_or(0)
    };
    let at = |line: u64, message: String| CsvError::Line { path: path.to_string(), line, message };
    let header: csv::StringRecord = reader
        .headers()
        .map_err(|e| at(file_line(e.position()), e.to_string()))?
        .iter()
        .map(str::to_lowercase)
        .collect();
    for column in required {
        if !header.iter().any(|h| h == *column) {
            return Err(CsvError::Column {
                path: path.to_string(),
                header: header.iter().collect::<Vec<_>>().join(","),
                column: (*column).to_string(),
                needs: required.join(","),
            });
        }
    }
    reader.set_headers(header.clone());
    let (mut rows, mut bad) = (Vec::new(), Vec::new());
    for record in reader.records() {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                bad.push(at(file_line(e.position()), e.to_string()));
                continue;
            }
        };
        let line = file_line(record.position());
        match record.deserialize::<T>(Some(&header)) {
            Ok(row) => rows.push((line, row)),
            Err(e) => {
                let message = match e.kind() {
                    csv::ErrorKind::Deserialize { err, .. } => match err.field().and_then(|i| header.get(i as usize)) {
                        Some(c) => format!("column {c}: {}", err.kind()),
                        None => format!("{} in {:?}", err.kind(), record.iter().collect::<Vec<_>>().join(",")),
                    },
                    kind => format!("{kind:?}"),
                };
                bad.push(at(line, message));
            }
        }
    }
    Ok(Records { rows, bad })
}

/// Rows of `T` as CSV text, with a header of its field names (numbers at full precision).
pub fn to_string<T: Serialize>(rows: impl IntoIterator<Item = T>, path: &str) -> Result<String, CsvError> {
    let err = |message: String| CsvError::Line { path: path.to_string(), line: 0, message };
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| err(e.to_string()))?;
    }
    let bytes = w.into_inner().map_err(|e| err(e.to_string()))?;
    String::from_utf8(bytes).map_err(|e| err(e.to_string()))
}

/// Writes rows of `T` to `path` (see [`to_string`]).
pub fn write<T: Serialize>(path: &Path, rows: impl IntoIterator<Item = T>) -> Result<(), CsvError> {
    let name = path.display().to_string();
    let text = to_string(rows, &name)?;
    std::fs::write(path, text).map_err(|source| CsvError::Io { path: name, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Row {
        id: String,
        z_mm: f64,
        #[serde(default)]
        u_px: Option<f64>,
    }

    fn rows(text: &str) -> Vec<Row> {
        parse::<Row>(text, "t.csv", &["id", "z_mm"]).unwrap().all().unwrap().into_iter().map(|(_, r)| r).collect()
    }

    #[test]
    fn columns_by_name_in_any_order_case_and_separator() {
        let want = vec![Row { id: "a".into(), z_mm: 1.5, u_px: None }, Row { id: "b".into(), z_mm: -2.0, u_px: None }];
        for text in [
            "\u{feff}z_mm,id\n1.5,a\n# note\n\n  \n-2,b\n",
            "ID;Z_MM;extra\n\"a\";1.5;x\nb;-2;y\n",
            "Id\tZ_mm\na\t1.5\nb\t-2\n",
        ] {
            assert_eq!(rows(text), want, "{text:?}");
        }
        assert_eq!(rows("id,z_mm,u_px\na,1,2.5\n")[0].u_px, Some(2.5));
    }

    #[test]
    fn a_missing_column_or_a_bad_number_is_named_with_its_line() {
        let e = parse::<Row>("id,x_mm\n", "t.csv", &["id", "z_mm"]).unwrap_err().to_string();
        assert!(e.contains("t.csv") && e.contains("z_mm"), "{e}");
        let r = parse::<Row>("id,z_mm\na,xx\nb\n# c\n\nc,3\n", "t.csv", &["id", "z_mm"]).unwrap();
        assert_eq!(r.rows.len(), 1);
        assert_eq!(r.rows[0].0, 6);
        let bad: Vec<String> = r.bad.iter().map(ToString::to_string).collect();
        assert!(bad[0].starts_with("t.csv:2: column z_mm"), "{bad:?}");
        assert!(bad[1].starts_with("t.csv:3"), "{bad:?}");
    }

    #[test]
    fn rows_round_trip_at_full_precision() {
        let want = vec![
            Row { id: "a,b".into(), z_mm: 0.1 + 0.2, u_px: Some(1e-7) },
            Row { id: "c".into(), z_mm: -123456.789012345, u_px: None },
        ];
        let text = to_string(&want, "t.csv").unwrap();
        assert_eq!(rows(&text), want, "{text}");
    }
}
