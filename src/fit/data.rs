//! Force–indentation series from CSV: `w_um,force_un[,sd_un]`.
//!
//! The first non-blank, non-comment line is the header and names the columns (in that
//! order; `sd_un`, the standard deviation of each force, is optional). Lines starting with
//! `#` and blank lines are skipped. Every refused value names the file, the line and the
//! column.

use std::path::Path;

/// A force–indentation series: depths from first contact, measured bead forces, and
/// optionally the standard deviation of each force.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceData {
    /// Where the data came from (a file name, or a label for data made in code).
    pub source: String,
    /// Indentation depth from first contact, µm (≥ 0).
    pub w_um: Vec<f64>,
    /// Measured bead force, µN.
    pub force_un: Vec<f64>,
    /// Standard deviation of each force, µN (> 0), when the rig reports it.
    pub sd_un: Option<Vec<f64>>,
}

/// Why a force–indentation series was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DataError {
    /// The file could not be read.
    #[error("{path}: cannot read: {message}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        message: String,
    },
    /// A line or value is wrong.
    #[error("{path}: line {line}: {message}")]
    Line {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The file as a whole cannot be fitted (empty, no rows, nothing indented).
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

const HEADER_HELP: &str = "expected the header `w_um,force_un` or `w_um,force_un,sd_un`";

impl ForceData {
    /// Reads a CSV file (see the module docs).
    pub fn from_file(path: &Path) -> Result<ForceData, DataError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| DataError::Io {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        let text = String::from_utf8(bytes).map_err(|e| DataError::File {
            path: shown.clone(),
            message: format!(
                "not UTF-8 text (byte {}): expected a CSV file",
                e.utf8_error().valid_up_to()
            ),
        })?;
        ForceData::parse(&text, &shown)
    }

    /// Parses CSV text; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> Result<ForceData, DataError> {
        let line_err = |line: usize, message: String| DataError::Line {
            path: source.to_string(),
            line,
            message,
        };
        let mut header: Option<bool> = None; // Some(has_sd)
        let (mut w_um, mut force_un, mut sd_un) = (Vec::new(), Vec::new(), Vec::new());
        for (k, raw) in text.lines().enumerate() {
            let line = k + 1;
            let s = raw.trim();
            if s.is_empty() || s.starts_with('#') {
                continue;
            }
            let fields: Vec<&str> = s.split(',').map(str::trim).collect();
            let Some(has_sd) = header else {
                let names: Vec<String> = fields.iter().map(|f| f.to_ascii_lowercase()).collect();
                header = Some(match names.as_slice() {
                    [a, b] if a == "w_um" && b == "force_un" => false,
                    [a, b, c] if a == "w_um" && b == "force_un" && c == "sd_un" => true,
                    _ => {
                        return Err(line_err(line, format!("{HEADER_HELP}, found `{s}`")));
                    }
                });
                continue;
            };
            let want = if has_sd { 3 } else { 2 };
            if fields.len() != want {
                return Err(line_err(
                    line,
                    format!(
                        "{} fields, expected {want} (the header names {want} columns)",
                        fields.len()
                    ),
                ));
            }
            let names = ["w_um", "force_un", "sd_un"];
            let mut vals = [0.0f64; 3];
            for (i, f) in fields.iter().enumerate() {
                let v: f64 = f
                    .parse()
                    .map_err(|_| line_err(line, format!("{} = `{f}` is not a number", names[i])))?;
                if !v.is_finite() {
                    return Err(line_err(
                        line,
                        format!("{} = {f}: expected a finite number", names[i]),
                    ));
                }
                vals[i] = v;
            }
            if vals[0] < 0.0 {
                return Err(line_err(
                    line,
                    format!(
                        "w_um = {}: negative depth (depths count from first contact, ≥ 0)",
                        vals[0]
                    ),
                ));
            }
            if has_sd && vals[2] <= 0.0 {
                return Err(line_err(
                    line,
                    format!("sd_un = {}: expected a standard deviation > 0", vals[2]),
                ));
            }
            w_um.push(vals[0]);
            force_un.push(vals[1]);
            if has_sd {
                sd_un.push(vals[2]);
            }
        }
        let file_err = |message: &str| DataError::File {
            path: source.to_string(),
            message: message.to_string(),
        };
        let Some(has_sd) = header else {
            return Err(file_err(&format!(
                "empty file: {HEADER_HELP} and data rows"
            )));
        };
        if w_um.is_empty() {
            return Err(file_err("no data rows after the header"));
        }
        let data = ForceData {
            source: source.to_string(),
            w_um,
            force_un,
            sd_un: has_sd.then_some(sd_un),
        };
        if data.indented_points() == 0 {
            return Err(file_err(
                "every depth is 0: nothing to fit (the force at first contact is 0 for every p)",
            ));
        }
        Ok(data)
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.w_um.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.w_um.is_empty()
    }

    /// Rows with a depth > 0 (the only ones that depend on p).
    pub fn indented_points(&self) -> usize {
        self.w_um.iter().filter(|&&w| w > 0.0).count()
    }

    /// Deepest depth, µm.
    pub fn max_depth_um(&self) -> f64 {
        self.w_um.iter().fold(0.0, |m: f64, &w| m.max(w))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        ForceData::parse(text, "worm.csv").unwrap_err().to_string()
    }

    #[test]
    fn reads_both_layouts_with_comments_and_blanks() {
        let d = ForceData::parse("# worm 3\nw_um,force_un\n\n1.0, 0.25\n2,0.5\n", "a.csv").unwrap();
        assert_eq!(d.w_um, vec![1.0, 2.0]);
        assert_eq!(d.force_un, vec![0.25, 0.5]);
        assert!(d.sd_un.is_none());
        let d = ForceData::parse("W_UM,force_un,sd_un\n0,0,0.01\n3,1.5,0.05\n", "b.csv").unwrap();
        assert_eq!(d.sd_un, Some(vec![0.01, 0.05]));
        assert_eq!(d.indented_points(), 1);
        assert_eq!(d.max_depth_um(), 3.0);
    }

    #[test]
    fn bad_input_names_file_line_and_column() {
        let e = err("");
        assert!(e.contains("worm.csv") && e.contains("empty file"), "{e}");
        let e = err("# only a comment\n");
        assert!(e.contains("empty file"), "{e}");
        let e = err("w_um,force_un\n");
        assert!(e.contains("no data rows"), "{e}");
        let e = err("depth,force\n1,2\n");
        assert!(e.contains("line 1") && e.contains("header"), "{e}");
        let e = err("w_um,force_un\n1,2\n-0.5,1\n");
        assert!(e.contains("line 3") && e.contains("negative depth"), "{e}");
        let e = err("w_um,force_un\n1,NaN\n");
        assert!(e.contains("line 2") && e.contains("force_un = NaN"), "{e}");
        let e = err("w_um,force_un\n1,inf\n");
        assert!(e.contains("finite"), "{e}");
        let e = err("w_um,force_un\n1,abc\n");
        assert!(e.contains("`abc` is not a number"), "{e}");
        let e = err("w_um,force_un\n1,2,3\n");
        assert!(e.contains("3 fields, expected 2"), "{e}");
        let e = err("w_um,force_un,sd_un\n1,2,0\n");
        assert!(e.contains("sd_un = 0"), "{e}");
        let e = err("w_um,force_un\n0,0\n0,0.1\n");
        assert!(e.contains("every depth is 0"), "{e}");
    }
}
