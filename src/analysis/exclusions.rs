//! Sweep exclusions: a plain-text sidecar beside a recording (`REC.dat` → `REC.dat.exclude`)
//! that names the sweeps the experimenter set aside, so that `qc`, `measure` and `predict
//! --recording` skip them and the replay view shows and toggles them (docs/measure.md).
//!
//! Format: one excluded sweep a line, `cell.series.sweep` (all from 1, as every command
//! names them), optionally followed by `# reason`; blank lines and lines starting with `#`
//! are comments. A line that does not parse, a sweep named twice, or a sweep the recording
//! does not hold is an error naming the file and line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::sources::Recording;

/// A sweep of a recording: cell, series and sweep, all from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct SweepKey {
    /// The cell (group), from 1.
    pub cell: usize,
    /// The series within the cell, from 1.
    pub series: usize,
    /// The sweep within the series, from 1.
    pub sweep: usize,
}

impl std::fmt::Display for SweepKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}.{}", self.cell, self.series, self.sweep)
    }
}

/// Why a sidecar could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ExclusionError {
    /// The file exists but could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The sidecar.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A line is not `cell.series.sweep [# reason]`.
    #[error("{path}:{line}: {text:?}: {why}")]
    Syntax {
        /// The sidecar.
        path: String,
        /// Line number, from 1.
        line: usize,
        /// The line.
        text: String,
        /// What is wrong.
        why: String,
    },
    /// A line names a sweep the recording does not hold.
    #[error("{path}:{line}: sweep {key} does not exist: {why}")]
    NoSuchSweep {
        /// The sidecar.
        path: String,
        /// Line number, from 1.
        line: usize,
        /// The sweep named.
        key: SweepKey,
        /// What the recording holds there.
        why: String,
    },
}

/// The sweeps excluded from one recording, with the reasons given.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Exclusions {
    path: PathBuf,
    /// Sweep → (line it came from, reason).
    entries: BTreeMap<SweepKey, (usize, Option<String>)>,
}

/// The sidecar of the recording at `recording`: the same path with `.exclude` appended.
pub fn sidecar_path(recording: &Path) -> PathBuf {
    let mut name = recording.as_os_str().to_os_string();
    name.push(".exclude");
    PathBuf::from(name)
}

impl Exclusions {
    /// No exclusions, to be saved at `sidecar`.
    pub fn empty(sidecar: PathBuf) -> Exclusions {
        Exclusions {
            path: sidecar,
            entries: BTreeMap::new(),
        }
    }

    /// Parses the text of a sidecar (`path` names it in messages and is where `save` writes).
    pub fn parse(text: &str, path: &Path) -> Result<Exclusions, ExclusionError> {
        let shown = path.display().to_string();
        let mut entries = BTreeMap::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let (body, reason) = match raw.split_once('#') {
                Some((b, r)) => (
                    b.trim(),
                    Some(r.trim().to_string()).filter(|r| !r.is_empty()),
                ),
                None => (raw.trim(), None),
            };
            if body.is_empty() {
                continue;
            }
            let syntax = |why: String| ExclusionError::Syntax {
                path: shown.clone(),
                line,
                text: raw.to_string(),
                why,
            };
            let parts: Vec<&str> = body.split('.').collect();
            if parts.len() != 3 {
                return Err(syntax(
                    "expected cell.series.sweep (e.g. 1.2.3), optionally followed by # reason"
                        .into(),
                ));
            }
            let mut nums = [0usize; 3];
            for (k, (p, what)) in parts.iter().zip(["cell", "series", "sweep"]).enumerate() {
                nums[k] = match p.trim().parse::<usize>() {
                    Ok(v) if v >= 1 => v,
                    _ => {
                        return Err(syntax(format!(
                            "{what} {:?}: expected a whole number from 1",
                            p.trim()
                        )));
                    }
                };
            }
            let key = SweepKey {
                cell: nums[0],
                series: nums[1],
                sweep: nums[2],
            };
            if let Some((first, _)) = entries.insert(key, (line, reason)) {
                return Err(syntax(format!(
                    "sweep {key} is already excluded on line {first}"
                )));
            }
        }
        Ok(Exclusions {
            path: path.to_path_buf(),
            entries,
        })
    }

    /// Reads the sidecar of the recording at `recording_path` (no sidecar: no exclusions).
    pub fn load(recording_path: &Path) -> Result<Exclusions, ExclusionError> {
        let path = sidecar_path(recording_path);
        match std::fs::read_to_string(&path) {
            Ok(text) => Exclusions::parse(&text, &path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Exclusions::empty(path)),
            Err(source) => Err(ExclusionError::Io {
                path: path.display().to_string(),
                source,
            }),
        }
    }

    /// Reads the sidecar of `recording` (read from `recording_path`) and checks that every
    /// sweep it names exists.
    pub fn load_for(
        recording: &Recording,
        recording_path: &Path,
    ) -> Result<Exclusions, ExclusionError> {
        let ex = Exclusions::load(recording_path)?;
        ex.validate(recording)?;
        Ok(ex)
    }

    /// Checks that every sweep named exists in `recording`.
    pub fn validate(&self, recording: &Recording) -> Result<(), ExclusionError> {
        for (&key, (line, _)) in &self.entries {
            let why = match recording.groups.get(key.cell - 1) {
                None => Some(format!(
                    "the recording has {} cells",
                    recording.groups.len()
                )),
                Some(g) => match g.series.get(key.series - 1) {
                    None => Some(format!("cell {} has {} series", key.cell, g.series.len())),
                    Some(s) if key.sweep > s.sweeps.len() => Some(format!(
                        "cell {} series {} has {} sweeps",
                        key.cell,
                        key.series,
                        s.sweeps.len()
                    )),
                    Some(_) => None,
                },
            };
            if let Some(why) = why {
                return Err(ExclusionError::NoSuchSweep {
                    path: self.path.display().to_string(),
                    line: *line,
                    key,
                    why,
                });
            }
        }
        Ok(())
    }

    /// Where the sidecar lives.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the sweep (all from 1) is excluded.
    pub fn is_excluded(&self, cell: usize, series: usize, sweep: usize) -> bool {
        self.entries.contains_key(&SweepKey {
            cell,
            series,
            sweep,
        })
    }

    /// The reason given for an excluded sweep.
    pub fn reason(&self, key: SweepKey) -> Option<&str> {
        self.entries.get(&key).and_then(|(_, r)| r.as_deref())
    }

    /// Number of excluded sweeps.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no sweep is excluded.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The excluded sweeps in order.
    pub fn keys(&self) -> impl Iterator<Item = SweepKey> + '_ {
        self.entries.keys().copied()
    }

    /// Excludes the sweep if it is included and includes it if excluded; returns whether it
    /// is now excluded.
    pub fn toggle(&mut self, key: SweepKey, reason: Option<String>) -> bool {
        if self.entries.remove(&key).is_some() {
            false
        } else {
            self.entries.insert(key, (0, reason));
            true
        }
    }

    /// The sidecar's text: a header comment, then one line per excluded sweep.
    pub fn to_text(&self) -> String {
        let mut out = String::from(
            "# wormtouch sweep exclusions: cell.series.sweep [# reason] (docs/measure.md)\n",
        );
        for (key, (_, reason)) in &self.entries {
            match reason {
                Some(r) => out.push_str(&format!("{key} # {r}\n")),
                None => out.push_str(&format!("{key}\n")),
            }
        }
        out
    }

    /// Writes the sidecar (removes it when nothing is excluded).
    pub fn save(&self) -> Result<(), ExclusionError> {
        let io = |source| ExclusionError::Io {
            path: self.path.display().to_string(),
            source,
        };
        if self.entries.is_empty() {
            return match std::fs::remove_file(&self.path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(io(e)),
                _ => Ok(()),
            };
        }
        std::fs::write(&self.path, self.to_text()).map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::{Group, Series, SourceFormat, Sweep};

    fn recording(sweeps: usize) -> Recording {
        let sweep = Sweep {
            label: "s".into(),
            start_s: 0.0,
            traces: Vec::new(),
            rebuilt: Vec::new(),
            gaps: Vec::new(),
        };
        Recording {
            path: "r.dat".into(),
            format: SourceFormat::Synthetic,
            groups: vec![Group {
                label: "cell".into(),
                series: vec![Series {
                    label: "Steps".into(),
                    sweeps: vec![sweep; sweeps],
                    amplifier: Default::default(),
                    metadata: Default::default(),
                }],
            }],
            metadata: Default::default(),
            warnings: Vec::new(),
        }
    }

    #[test]
    fn parses_lines_with_reasons_and_comments() {
        let text = "# header\n\n1.1.2 # seal broke\n 1.1.3\n";
        let ex = Exclusions::parse(text, Path::new("r.dat.exclude")).unwrap();
        assert_eq!(ex.len(), 2);
        assert!(ex.is_excluded(1, 1, 2) && ex.is_excluded(1, 1, 3) && !ex.is_excluded(1, 1, 1));
        let key = SweepKey {
            cell: 1,
            series: 1,
            sweep: 2,
        };
        assert_eq!(ex.reason(key), Some("seal broke"));
        ex.validate(&recording(3)).unwrap();
        // Round trip through the text it writes.
        let back = Exclusions::parse(&ex.to_text(), ex.path()).unwrap();
        assert_eq!(
            back.keys().collect::<Vec<_>>(),
            ex.keys().collect::<Vec<_>>()
        );
        assert_eq!(back.reason(key), Some("seal broke"));
    }

    #[test]
    fn bad_lines_and_missing_sweeps_are_named() {
        let p = Path::new("r.dat.exclude");
        let e = Exclusions::parse("1.1.1\n1.x.2\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("r.dat.exclude:2") && e.contains("series \"x\""),
            "{e}"
        );
        let e = Exclusions::parse("1.2\n", p).unwrap_err().to_string();
        assert!(e.contains(":1") && e.contains("cell.series.sweep"), "{e}");
        let e = Exclusions::parse("1.1.1\n1.1.1\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("already excluded on line 1"), "{e}");
        let ex = Exclusions::parse("1.1.1\n1.1.9 # gone\n", p).unwrap();
        let e = ex.validate(&recording(3)).unwrap_err().to_string();
        assert!(
            e.contains(":2") && e.contains("sweep 1.1.9 does not exist") && e.contains("3 sweeps"),
            "{e}"
        );
        let ex = Exclusions::parse("2.1.1\n", p).unwrap();
        let e = ex.validate(&recording(3)).unwrap_err().to_string();
        assert!(e.contains("1 cells"), "{e}");
    }

    #[test]
    fn toggle_saves_and_removes_the_sidecar() {
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("r.dat");
        let mut ex = Exclusions::load(&rec).unwrap();
        assert!(ex.is_empty());
        let key = SweepKey {
            cell: 1,
            series: 1,
            sweep: 2,
        };
        assert!(ex.toggle(key, Some("noisy".into())));
        ex.save().unwrap();
        let text = std::fs::read_to_string(sidecar_path(&rec)).unwrap();
        assert!(text.contains("1.1.2 # noisy"), "{text}");
        let mut back = Exclusions::load(&rec).unwrap();
        assert!(back.is_excluded(1, 1, 2));
        assert!(!back.toggle(key, None));
        back.save().unwrap();
        assert!(!sidecar_path(&rec).exists());
    }
}
