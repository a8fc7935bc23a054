//! Figures: the model's side of the paper's figures, regenerated from scenes and protocols.
//!
//! Each figure group (`fig2`, `fig3`, `fig4`, `fig5`, `fig6`, `fig7`, `fig8`, `fig9`,
//! `app2`, `app13`) is a function of a
//! [`FigureContext`] that computes what it plots (solving the mechanics of the scenes it
//! needs through the context, which caches the deformation libraries on disk), and returns
//! a [`Figure`]: panels, a caption that says what the paper shows there and how this
//! result compares, and the numeric [`Check`]s behind that comparison. [`plot::render`]
//! turns the panels into PNG and SVG; [`write_captions`] writes the captions next to them.
//! Library code never prints: progress goes to the context's callback.

pub mod appendix13;
pub(crate) mod appendix2;
pub(crate) mod context;
pub mod elasticity;
pub mod fig2;
pub mod fig3;
pub mod fig4;
pub mod fig5;
pub mod fig6;
pub mod fig7;
pub mod fig8;
pub mod fig9;
pub mod heatmap;
pub mod plot;
pub mod sensitivity;
pub mod stats;
pub mod validation;
pub mod workprecision;

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use context::{FigureContext, FigureOptions};
pub use plot::{Legend, Mark, Panel, Series};

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// The mechanics of a scene failed.
    #[error("mechanics of {scene}: {source}")]
    Mechanics {
        /// Which scene (e.g. "R_b = 5 µm").
        scene: String,
        /// The solver's error.
        source: crate::mechanics::SolveError,
    },
    /// A prediction failed.
    #[error("prediction for {what}: {source}")]
    Predict {
        /// Which stimulus.
        what: String,
        /// The predictor's error.
        source: crate::predict::PredictError,
    },
    /// A built-in protocol did not parse or sample.
    #[error("protocol {name}: {message}")]
    Protocol {
        /// The protocol file name.
        name: String,
        /// What went wrong.
        message: String,
    },
    /// Drawing or writing an image failed.
    #[error("{path}: {message}")]
    Draw {
        /// The image file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Writing a caption file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// An unknown figure name was asked for.
    #[error("unknown figure {0:?}: expected one of {1}")]
    Unknown(String, String),
}

/// One number behind a figure, compared with its reference.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// What is checked.
    pub name: String,
    /// The independent reference (an equation, a published value, a trend in the paper).
    pub reference: String,
    /// The tolerance, in words.
    pub tolerance: String,
    /// The measured value, in words.
    pub measured: String,
    /// Whether the measured value is within the tolerance.
    pub passed: bool,
}

/// A computed figure, ready to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Group id, also the file stem (`fig2`, ...).
    pub id: &'static str,
    /// Title.
    pub title: String,
    /// Caption: what the paper shows and how this result compares.
    pub caption: String,
    /// Panels, row-major.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub columns: usize,
    /// Numbers behind the comparison.
    pub checks: Vec<Check>,
    /// Text files written beside the images (e.g. the figure's table as CSV).
    pub attachments: Vec<Attachment>,
}

/// A text file written beside a figure's images.
#[derive(Debug, Clone, PartialEq)]
pub struct Attachment {
    /// File name within the output folder (e.g. `sensitivity.csv`).
    pub file_name: String,
    /// Its contents.
    pub text: String,
}

impl Attachment {
    /// Writes the attachment into `dir`; returns its path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, FigureError> {
        let path = dir.join(&self.file_name);
        std::fs::write(&path, &self.text).map_err(|source| FigureError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Ok(path)
    }
}

/// A figure group's builder.
pub type Builder = fn(&mut FigureContext) -> Result<Figure, FigureError>;

/// Every figure group, in paper order.
pub const FIGURES: &[(&str, Builder)] = &[
    ("fig2", fig2::build),
    ("fig3", fig3::build),
    ("fig4", fig4::build),
    ("fig5", fig5::build),
    ("fig6", fig6::build),
    ("fig7", fig7::build),
    ("fig8", fig8::build),
    ("fig9", fig9::build),
    ("app2", appendix2::build),
    ("app13", appendix13::build),
];

/// Figure groups made only when named in `--only`: the sensitivity map predicts the
/// calibration stimuli for 14 parameter settings, longer than all of [`FIGURES`]
/// together (docs/channels.md, "Calibration").
pub const OPT_IN: &[(&str, Builder)] = &[("sensitivity", sensitivity::build)];

/// The builders for `only` (comma-separated ids of [`FIGURES`] and [`OPT_IN`]; `None`:
/// every one of [`FIGURES`]).
pub fn select(only: Option<&str>) -> Result<Vec<(&'static str, Builder)>, FigureError> {
    let Some(only) = only else {
        return Ok(FIGURES.to_vec());
    };
    let names: Vec<&str> = FIGURES.iter().chain(OPT_IN).map(|f| f.0).collect();
    only.split(',')
        .map(|want| {
            let want = want.trim().to_ascii_lowercase();
            FIGURES
                .iter()
                .chain(OPT_IN)
                .find(|f| f.0 == want)
                .copied()
                .ok_or_else(|| FigureError::Unknown(want, names.join(", ")))
        })
        .collect()
}

/// Writes `captions.md` and `captions.json` for `figures` in `dir`; returns their paths.
///
/// Figures made earlier into the same folder keep their entries (so `--only fig6` updates
/// fig6's caption and leaves the others): the files hold every figure group found, in
/// paper order.
pub fn write_captions(dir: &Path, figures: &[Figure]) -> Result<Vec<PathBuf>, FigureError> {
    // No file yet: no earlier entries. A file that does not read or parse is an error, not
    // silently replaced with this run's entries alone.
    let json_path = dir.join("captions.json");
    let mut entries: Vec<serde_json::Value> = match std::fs::read(&json_path) {
        Ok(bytes) => serde_json::from_slice(&bytes).map_err(|e| FigureError::Draw {
            path: json_path.display().to_string(),
            message: format!(
                "earlier captions do not parse (remove the file to start afresh): {e}"
            ),
        })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(source) => {
            return Err(FigureError::Io {
                path: json_path.display().to_string(),
                source,
            });
        }
    };
    for f in figures {
        let entry = serde_json::json!({ "id": f.id, "title": f.title, "caption": f.caption, "checks": f.checks });
        entries.retain(|e| e["id"] != f.id);
        entries.push(entry);
    }
    let order = |e: &serde_json::Value| {
        FIGURES
            .iter()
            .chain(OPT_IN)
            .position(|(id, _)| e["id"] == *id)
            .unwrap_or(FIGURES.len() + OPT_IN.len())
    };
    entries.sort_by_key(order);
    let text = |v: &serde_json::Value| v.as_str().unwrap_or_default().to_string();
    let mut md = String::from("# Figures\n\n");
    for e in &entries {
        let id = text(&e["id"]);
        md.push_str(&format!(
            "## {id} — {}\n\n![{id}]({id}.png)\n\n{}\n\n",
            text(&e["title"]),
            text(&e["caption"])
        ));
        let checks = e["checks"].as_array().cloned().unwrap_or_default();
        if !checks.is_empty() {
            md.push_str(
                "| check | reference | tolerance | measured | pass |\n|---|---|---|---|---|\n",
            );
            for c in &checks {
                md.push_str(&format!(
                    "| {} | {} | {} | {} | {} |\n",
                    text(&c["name"]),
                    text(&c["reference"]),
                    text(&c["tolerance"]),
                    text(&c["measured"]),
                    if c["passed"].as_bool() == Some(true) {
                        "yes"
                    } else {
                        "no"
                    }
                ));
            }
            md.push('\n');
        }
    }
    let write = |name: &str, text: String| -> Result<PathBuf, FigureError> {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|source| FigureError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Ok(path)
    };
    let json = serde_json::to_string_pretty(&entries).map_err(|e| FigureError::Draw {
        path: json_path.display().to_string(),
        message: format!("captions do not serialize: {e}"),
    })?;
    Ok(vec![
        write("captions.md", md)?,
        write("captions.json", json)?,
    ])
}

/// Relative difference |a − b| / |b|.
pub(crate) fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_names_and_refuses_unknown() {
        assert_eq!(select(None).unwrap().len(), FIGURES.len());
        let two = select(Some("fig2, APP2")).unwrap();
        assert_eq!(
            two.iter().map(|f| f.0).collect::<Vec<_>>(),
            ["fig2", "app2"]
        );
        let e = select(Some("fig99")).unwrap_err().to_string();
        assert!(e.contains("fig99") && e.contains("fig7"), "{e}");
        assert!(e.contains("sensitivity"), "{e}");
        assert!(select(None).unwrap().iter().all(|f| f.0 != "sensitivity"));
        assert_eq!(select(Some("sensitivity")).unwrap()[0].0, "sensitivity");
    }

    #[test]
    fn captions_of_a_partial_run_keep_the_other_figures() {
        let dir = std::env::temp_dir().join(format!("wt-captions-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fig = |id: &'static str, caption: &str| Figure {
            id,
            attachments: Vec::new(),
            title: format!("{id} title"),
            caption: caption.into(),
            panels: Vec::new(),
            columns: 1,
            checks: vec![Check {
                name: format!("{id} check"),
                reference: "r".into(),
                tolerance: "t".into(),
                measured: "m".into(),
                passed: true,
            }],
        };
        write_captions(&dir, &[fig("fig7", "old seven"), fig("fig2", "two")]).unwrap();
        write_captions(&dir, &[fig("fig7", "new seven")]).unwrap();
        let md = std::fs::read_to_string(dir.join("captions.md")).unwrap();
        assert!(md.contains("two") && md.contains("new seven") && !md.contains("old seven"));
        assert!(
            md.find("## fig2").unwrap() < md.find("## fig7").unwrap(),
            "paper order"
        );
        let json: Vec<serde_json::Value> =
            serde_json::from_slice(&std::fs::read(dir.join("captions.json")).unwrap()).unwrap();
        assert_eq!(json.len(), 2);
        assert_eq!(json[1]["checks"][0]["name"], "fig7 check");
        // Earlier captions that do not parse are an error naming the file, and stay as
        // they were.
        std::fs::write(dir.join("captions.json"), b"[{\"id\": ").unwrap();
        let e = write_captions(&dir, &[fig("fig2", "two")]).unwrap_err();
        assert!(matches!(e, FigureError::Draw { .. }), "{e}");
        assert!(e.to_string().contains("captions.json"), "{e}");
        assert_eq!(
            std::fs::read(dir.join("captions.json")).unwrap(),
            b"[{\"id\": "
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
