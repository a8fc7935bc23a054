//! The lab's per-cell metadata sheet (a CSV export of its database: `Cell ID`, `Strain`,
//! `R_s (MΩ)`, `I_-60 (pA)`, `Cell-Stim Dist (um)`, `Stim filter frequency (kHz)`,
//! `Included`, …) and the `--where KEY=VALUE` filters on it (docs/measure.md).
//!
//! * Header names are matched after keeping only ASCII letters and digits, lowercased, as
//!   the lab's `FilterRecordings.m` does (heka-format.md §2.1): `R_s (MΩ)` is `rsm`,
//!   `Included` is `included`; a `--where` key is reduced the same way, and a unique prefix
//!   of a reduced name names that column (`rs`).
//! * A row belongs to a cell of a recording when its `File` column (if the sheet has one)
//!   is the recording's file name or stem and its `Cell ID` is the cell's label; without a
//!   `File` column, when its `Cell ID` is the cell's label (Patchmaster's group label) or the
//!   file's stem (one cell per file, named by its ID, as the lab's files are).
//! * A `--where` value `<X` keeps values ≤ X and `>X` values ≥ X (the lab applies `'<210'`
//!   as ≤ 210); otherwise values are compared as numbers when both are numbers, else as
//!   text ignoring case.

use std::path::Path;

use serde::Serialize;

/// Why a sheet or a filter cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum MetadataError {
    /// The sheet could not be read.
    #[error("metadata sheet {path}: {source}")]
    Io {
        /// The sheet.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The sheet is malformed.
    #[error("metadata sheet {path}:{line}: {why}")]
    Malformed {
        /// The sheet.
        path: String,
        /// Line number, from 1.
        line: usize,
        /// What is wrong.
        why: String,
    },
    /// A `--where` filter is malformed or names no column.
    #[error("--where {filter:?}: {why}")]
    Filter {
        /// The filter as given.
        filter: String,
        /// What is wrong.
        why: String,
    },
}

/// A header name as the lab matches it: ASCII letters and digits only, lowercased
/// (`R_s (MΩ)` → `rsm`).
pub fn normalize_header(name: &str) -> String {
    name.chars()
        .filter(char::is_ascii_alphanumeric)
        .map(|c| c.to_ascii_lowercase())
        .collect()
}

/// The sheet: its columns and rows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetadataSheet {
    /// The sheet's path, for messages.
    pub path: String,
    /// Column names as written.
    pub headers: Vec<String>,
    /// The rows, each as many fields as there are headers.
    pub rows: Vec<Vec<String>>,
    #[serde(skip)]
    keys: Vec<String>,
}

/// Splits one CSV line into fields (`"…"` quotes a field; `""` inside is a quote).
fn split_csv(line: &str) -> Result<Vec<String>, String> {
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') if field.trim().is_empty() => {
                field.clear();
                quoted = true;
            }
            (false, ',') => fields.push(std::mem::take(&mut field).trim().to_string()),
            (false, c) => field.push(c),
        }
    }
    if quoted {
        return Err("a quoted field is not closed".into());
    }
    fields.push(field.trim().to_string());
    Ok(fields)
}

impl MetadataSheet {
    /// Parses a sheet's text; `path` names it in messages.
    pub fn parse(text: &str, path: &str) -> Result<MetadataSheet, MetadataError> {
        let bad = |line: usize, why: String| MetadataError::Malformed {
            path: path.to_string(),
            line,
            why,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_start_matches('\u{feff}')))
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((hline, header)) = lines.next() else {
            return Err(bad(1, "the sheet is empty: expected a header row".into()));
        };
        let headers = split_csv(header).map_err(|e| bad(hline, e))?;
        let keys: Vec<String> = headers.iter().map(|h| normalize_header(h)).collect();
        if !keys.contains(&"cellid".to_string()) {
            return Err(bad(
                hline,
                format!(
                    "no header row with a \"Cell ID\" column (first row: {})",
                    headers.join(", ")
                ),
            ));
        }
        if let Some(k) = keys.iter().position(|k| k.is_empty()) {
            return Err(bad(hline, format!("column {} has no name", k + 1)));
        }
        for (i, k) in keys.iter().enumerate() {
            if let Some(j) = keys[..i].iter().position(|o| o == k) {
                return Err(bad(
                    hline,
                    format!(
                        "columns {} ({:?}) and {} ({:?}) have the same name once reduced \
                         to letters and digits ({k:?})",
                        j + 1,
                        headers[j],
                        i + 1,
                        headers[i]
                    ),
                ));
            }
        }
        let mut rows = Vec::new();
        for (line, text) in lines {
            let fields = split_csv(text).map_err(|e| bad(line, e))?;
            if fields.len() != headers.len() {
                return Err(bad(
                    line,
                    format!(
                        "{} fields, but the header has {} columns",
                        fields.len(),
                        headers.len()
                    ),
                ));
            }
            rows.push(fields);
        }
        Ok(MetadataSheet {
            path: path.to_string(),
            headers,
            rows,
            keys,
        })
    }

    /// Reads and parses the sheet at `path`.
    pub fn read(path: &Path) -> Result<MetadataSheet, MetadataError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| MetadataError::Io {
            path: shown.clone(),
            source,
        })?;
        MetadataSheet::parse(&text, &shown)
    }

    /// The column of a (normalized or written) name: the column whose reduced name equals
    /// the name's, else the one column whose reduced name starts with it (`rs` for
    /// `R_s (MΩ)`); `None` when there is none or the prefix is ambiguous.
    pub fn column(&self, name: &str) -> Option<usize> {
        let key = normalize_header(name);
        if key.is_empty() {
            return None;
        }
        if let Some(i) = self.keys.iter().position(|k| *k == key) {
            return Some(i);
        }
        let mut starts = self
            .keys
            .iter()
            .enumerate()
            .filter(|(_, k)| k.starts_with(&key));
        match (starts.next(), starts.next()) {
            (Some((i, _)), None) => Some(i),
            _ => None,
        }
    }

    /// The row of the cell labelled `cell_label` in the recording at `file` (module docs).
    pub fn row_for(&self, file: &Path, cell_label: &str) -> Option<&[String]> {
        let id = self.column("cellid")?;
        let file_col = self.column("file").or_else(|| self.column("filename"));
        let name = file.file_name().map(|n| n.to_string_lossy().to_string());
        let stem = file.file_stem().map(|n| n.to_string_lossy().to_string());
        let same = |a: &str, b: &Option<String>| b.as_deref().is_some_and(|b| a == b);
        self.rows
            .iter()
            .find(|row| match file_col {
                Some(f) => (same(&row[f], &name) || same(&row[f], &stem)) && row[id] == cell_label,
                None => row[id] == cell_label || same(&row[id], &stem),
            })
            .map(Vec::as_slice)
    }

    /// A row as (header, value) pairs.
    pub fn fields<'a>(&'a self, row: &'a [String]) -> Vec<(&'a str, &'a str)> {
        self.headers
            .iter()
            .map(String::as_str)
            .zip(row.iter().map(String::as_str))
            .collect()
    }
}

/// One `--where KEY=VALUE` filter, resolved against a sheet's columns.
#[derive(Debug, Clone, PartialEq)]
pub struct WhereFilter {
    /// The filter as given.
    pub text: String,
    column: usize,
    test: Test,
}

#[derive(Debug, Clone, PartialEq)]
enum Test {
    AtMost(f64),
    AtLeast(f64),
    Equals(String),
}

impl WhereFilter {
    /// Parses `KEY=VALUE` against `sheet`: the key must name one of its columns.
    pub fn parse(text: &str, sheet: &MetadataSheet) -> Result<WhereFilter, MetadataError> {
        let err = |why: String| MetadataError::Filter {
            filter: text.to_string(),
            why,
        };
        let Some((key, value)) = text.split_once('=') else {
            return Err(err("expected KEY=VALUE (e.g. included=1)".into()));
        };
        let column = sheet.column(key).ok_or_else(|| {
            let reduced = normalize_header(key);
            let matching: Vec<&str> = sheet
                .headers
                .iter()
                .zip(&sheet.keys)
                .filter(|(_, k)| !reduced.is_empty() && k.starts_with(&reduced))
                .map(|(h, _)| h.as_str())
                .collect();
            if matching.len() > 1 {
                err(format!(
                    "{:?} could be any of {} in {}",
                    key.trim(),
                    matching.join(", "),
                    sheet.path
                ))
            } else {
                err(format!(
                    "no column {:?} in {} (columns: {})",
                    key.trim(),
                    sheet.path,
                    sheet.headers.join(", ")
                ))
            }
        })?;
        let value = value.trim();
        let number = |t: &str| -> Result<f64, MetadataError> {
            t.trim()
                .parse::<f64>()
                .map_err(|_| err(format!("{t:?} after < or > is not a number")))
        };
        let test = if let Some(x) = value.strip_prefix('<') {
            Test::AtMost(number(x.trim_start_matches('='))?)
        } else if let Some(x) = value.strip_prefix('>') {
            Test::AtLeast(number(x.trim_start_matches('='))?)
        } else {
            Test::Equals(value.to_string())
        };
        Ok(WhereFilter {
            text: text.to_string(),
            column,
            test,
        })
    }

    /// Whether a row of the sheet passes.
    pub fn keeps(&self, row: &[String]) -> bool {
        let Some(v) = row.get(self.column).map(|v| v.trim()) else {
            return false;
        };
        let num = v.parse::<f64>().ok();
        match &self.test {
            Test::AtMost(x) => num.is_some_and(|n| n <= *x),
            Test::AtLeast(x) => num.is_some_and(|n| n >= *x),
            Test::Equals(want) => match (num, want.parse::<f64>().ok()) {
                (Some(a), Some(b)) => a == b,
                _ => v.eq_ignore_ascii_case(want),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHEET: &str = "Cell ID,Strain,R_s (MΩ),I_-60 (pA),Cell-Stim Dist (um),\
Stim filter frequency (kHz),Included\n\
TRN1,TU2769,150,-4,40,2.5,1\n\
TRN2,TU2769,300,-40,55,2.5,0\n\
\"FAT123\",\"TU253, mec-4\",209.5,-8,30,5,1\n";

    #[test]
    fn headers_match_as_the_lab_matches_them() {
        let s = MetadataSheet::parse(SHEET, "cells.csv").unwrap();
        assert_eq!(s.rows.len(), 3);
        assert_eq!(s.column("R_s (MΩ)"), Some(2));
        assert_eq!(s.column("rsm"), Some(2));
        assert_eq!(s.column("R_s"), Some(2), "a unique prefix");
        assert_eq!(s.column("included"), Some(6));
        assert_eq!(s.column("I-60"), Some(3));
        assert_eq!(s.column("c"), None, "ambiguous: cellid, cellstimdistum");
        assert_eq!(s.rows[2][1], "TU253, mec-4");
        let row = s.row_for(Path::new("dir/rec.dat"), "TRN2").unwrap();
        assert_eq!(row[2], "300");
        // Without a File column, the file stem is a cell ID too.
        let row = s.row_for(Path::new("x/FAT123.dat"), "E-1").unwrap();
        assert_eq!(row[0], "FAT123");
        assert!(s.row_for(Path::new("x/other.dat"), "E-1").is_none());
    }

    #[test]
    fn where_filters_equal_and_ranges() {
        let s = MetadataSheet::parse(SHEET, "cells.csv").unwrap();
        let inc = WhereFilter::parse("included=1", &s).unwrap();
        let kept: Vec<&str> = s
            .rows
            .iter()
            .filter(|r| inc.keeps(r))
            .map(|r| r[0].as_str())
            .collect();
        assert_eq!(kept, ["TRN1", "FAT123"]);
        let rs = WhereFilter::parse("R_s=<210", &s).unwrap();
        assert!(rs.keeps(&s.rows[2]) && !rs.keeps(&s.rows[1]));
        let rs = WhereFilter::parse("rs=<209.5", &s).unwrap();
        assert!(rs.keeps(&s.rows[2]), "<X is ≤ X");
        let strain = WhereFilter::parse("strain=tu2769", &s).unwrap();
        assert!(strain.keeps(&s.rows[0]));
        let e = WhereFilter::parse("genotype=wt", &s)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no column \"genotype\"") && e.contains("Cell ID"),
            "{e}"
        );
        let e = WhereFilter::parse("cell=1", &s).unwrap_err().to_string();
        assert!(
            e.contains("could be any of Cell ID, Cell-Stim Dist (um)"),
            "{e}"
        );
        let e = WhereFilter::parse("included", &s).unwrap_err().to_string();
        assert!(e.contains("KEY=VALUE"), "{e}");
    }

    #[test]
    fn malformed_sheets_name_the_line() {
        let e = MetadataSheet::parse("", "m.csv").unwrap_err().to_string();
        assert!(e.contains("m.csv:1") && e.contains("empty"), "{e}");
        let e = MetadataSheet::parse("TRN1,1\nTRN2,0\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.csv:1") && e.contains("no header row"), "{e}");
        let e = MetadataSheet::parse("Cell ID,Included\nTRN1,1\nTRN2\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("m.csv:3") && e.contains("1 fields") && e.contains("2 columns"),
            "{e}"
        );
        let e = MetadataSheet::parse("Cell ID,Included\n\"TRN1,1\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.csv:2") && e.contains("not closed"), "{e}");
    }
}
