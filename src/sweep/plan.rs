//! The plan file of `wormtouch sweep` (TOML, `docs/sweep.md`) and its expansion into rows.
//!
//! A plan is one of:
//! - a **grid of scenes** (`kind = "predict"` or `"mech"`): a base scene (`scene`, else
//!   the default), fixed overrides (`[set]`), and axes (`[grid]`, each key a dotted scene
//!   key with an array of values); `predict` crosses every scene with `protocols`;
//! - a **list of recordings** (`kind = "measure"` or `"fit-channels"`): one row per
//!   recording (× `series` for fits).
//!
//! Expansion is deterministic: grid keys in alphabetical order, the last varying fastest,
//! protocols (and series) innermost. Every row's scene is validated and every protocol
//! parsed before anything runs, so a typo fails the plan, not task 731 of 1000.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::SweepError;
use crate::scene::Scene;

/// What the rows of a plan compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlanKind {
    /// Predicted current per sweep of each protocol, for each scene of the grid.
    Predict,
    /// The deformation library (force–indentation) of each scene of the grid.
    Mech,
    /// `wormtouch measure` of each recording.
    Measure,
    /// `wormtouch fit channels` of each recording and series.
    FitChannels,
}

impl PlanKind {
    /// The name used in plan files and manifests.
    pub fn name(self) -> &'static str {
        match self {
            PlanKind::Predict => "predict",
            PlanKind::Mech => "mech",
            PlanKind::Measure => "measure",
            PlanKind::FitChannels => "fit-channels",
        }
    }
}

/// Where a prediction row's deformation library comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LibrarySource {
    /// The finite-element mechanics of the row's scene (cached, shared across tasks).
    #[default]
    Fe,
    /// The analytic dimple of `channels::synthetic::Dimple` (default shape): no
    /// mechanics at all, for tests and quick looks at the channel model alone.
    Dimple,
}

/// The plan file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanFile {
    kind: PlanKind,
    scene: Option<PathBuf>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    grid: toml::Table,
    #[serde(default)]
    protocols: Vec<PathBuf>,
    #[serde(default)]
    library: LibrarySource,
    #[serde(default)]
    exact: bool,
    w_max_um: Option<f64>,
    #[serde(default)]
    recordings: Vec<PathBuf>,
    #[serde(default)]
    series: Vec<String>,
    rig: Option<PathBuf>,
    free: Option<String>,
    realizations: Option<usize>,
    mode: Option<String>,
}

/// One parameter of a row: a grid key (or `protocol`, `recording`, `series`) and its value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Param {
    /// The key as the plan writes it.
    pub key: String,
    /// Its value in this row.
    pub value: serde_json::Value,
}

/// What one row runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Job {
    /// Predict every sweep of `protocol` on `scene`.
    Predict {
        /// The row's scene (base + set + grid values), validated.
        scene: Box<Scene>,
        /// The protocol file (absolute).
        protocol: PathBuf,
        /// Where the deformation library comes from.
        library: LibrarySource,
        /// Exact channel settings instead of the error-budgeted ones.
        exact: bool,
    },
    /// Build (or load) the deformation library of `scene` up to `w_max_um`.
    Mech {
        /// The row's scene, validated.
        scene: Box<Scene>,
        /// Deepest depth, µm.
        w_max_um: f64,
    },
    /// `wormtouch measure` of one recording.
    Measure {
        /// The recording (absolute).
        recording: PathBuf,
        /// `--rig` profile.
        rig: Option<PathBuf>,
        /// `--scene` (predictions beside the recorded values).
        scene: Option<PathBuf>,
        /// `--realizations`.
        realizations: Option<usize>,
    },
    /// `wormtouch fit channels` of one series of one recording.
    FitChannels {
        /// The recording (absolute).
        recording: PathBuf,
        /// `--series` (`S` or `G.S`).
        series: String,
        /// `--rig` profile.
        rig: Option<PathBuf>,
        /// `--scene` (starting values, mechanics).
        scene: Option<PathBuf>,
        /// `--free`.
        free: Option<String>,
        /// `--realizations`.
        realizations: Option<usize>,
        /// `--mode`.
        mode: Option<String>,
    },
}

/// One row of an expanded plan: one task.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Task number, from 0 (the Slurm array index).
    pub task: usize,
    /// `key=value` of every parameter, space-separated.
    pub label: String,
    /// The parameters that vary between rows (and the protocol or recording).
    pub params: Vec<Param>,
    /// What the row runs.
    pub job: Job,
}

/// A plan file, expanded.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The plan file (absolute).
    pub path: PathBuf,
    /// What its rows compute.
    pub kind: PlanKind,
    /// Its rows, in task order.
    pub rows: Vec<Row>,
}

/// Most rows one plan may expand to.
pub const MAX_ROWS: usize = 100_000;

impl Plan {
    /// Reads and expands the plan at `path`. Relative paths in it are relative to its
    /// directory.
    pub fn from_file(path: &Path) -> Result<Plan, SweepError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SweepError::Plan {
            path: shown.clone(),
            message: format!("cannot read: {e}"),
        })?;
        let abs = std::path::absolute(path).map_err(|e| SweepError::Plan {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        Plan::from_toml_str(&text, &abs)
    }

    /// Expands plan text; `path` is where it lives (its directory resolves relative paths,
    /// and it names the plan in messages).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Plan, SweepError> {
        let shown = path.display().to_string();
        let err = |message: String| SweepError::Plan {
            path: shown.clone(),
            message,
        };
        let file: PlanFile =
            toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let resolve = |p: &Path| {
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                dir.join(p)
            }
        };
        let rows = match file.kind {
            PlanKind::Predict | PlanKind::Mech => scene_rows(&file, &resolve, &err, &shown)?,
            PlanKind::Measure | PlanKind::FitChannels => recording_rows(&file, &resolve, &err)?,
        };
        if rows.is_empty() {
            return Err(err("the plan expands to no rows".into()));
        }
        Ok(Plan {
            path: path.to_path_buf(),
            kind: file.kind,
            rows,
        })
    }

    /// SHA-256 of the rows' canonical JSON: what the manifest and every shard carry, so a
    /// shard of a changed plan is never gathered with the others. An error if the rows do
    /// not serialize (never the digest of nothing, which every such plan would share).
    pub fn fingerprint(&self) -> Result<String, SweepError> {
        use sha2::{Digest, Sha256};
        let json = serde_json::to_vec(&self.rows).map_err(|e| SweepError::Plan {
            path: self.path.display().to_string(),
            message: format!("the rows do not serialize for the plan's fingerprint: {e}"),
        })?;
        Ok(hex::encode(Sha256::digest(&json)))
    }
}

/// The text of a parameter value in a label (strings without quotes).
fn value_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn label_of(params: &[Param]) -> String {
    params
        .iter()
        .map(|p| format!("{}={}", p.key, value_text(&p.value)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Sets the dotted `key` in `table`, creating tables on the way.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!(
            "{key:?}: not a dotted scene key (e.g. mechanics.pressure_kpa)"
        ));
    }
    let mut t = table;
    for (i, part) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("{key}: {} is a value, not a table", parts[..=i].join(".")))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// Flattens a table of tables into dotted keys (`[set]` may be written either way).
fn flatten_table(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => flatten_table(&key, t, out),
            other => out.push((key, other.clone())),
        }
    }
}

type Resolve<'a> = dyn Fn(&Path) -> PathBuf + 'a;
type ErrFn<'a> = dyn Fn(String) -> SweepError + 'a;

fn scene_rows(
    file: &PlanFile,
    resolve: &Resolve<'_>,
    err: &ErrFn<'_>,
    shown: &str,
) -> Result<Vec<Row>, SweepError> {
    let kind = file.kind.name();
    if !file.recordings.is_empty() || !file.series.is_empty() {
        return Err(err(format!(
            "kind = \"{kind}\" runs scenes: `recordings` and `series` belong to measure and fit-channels plans"
        )));
    }
    for (key, set) in [
        ("rig", file.rig.is_some()),
        ("free", file.free.is_some()),
        ("realizations", file.realizations.is_some()),
        ("mode", file.mode.is_some()),
    ] {
        if set {
            return Err(err(format!(
                "`{key}` belongs to recording plans; set a scene key instead (e.g. [set] \"channels.realizations\" = 8)"
            )));
        }
    }
    let base: toml::Table = match &file.scene {
        Some(p) => {
            let p = resolve(p);
            let text = std::fs::read_to_string(&p)
                .map_err(|e| err(format!("scene {}: cannot read: {e}", p.display())))?;
            toml::from_str(&text).map_err(|e| {
                err(format!(
                    "scene {}: {}",
                    p.display(),
                    e.to_string().trim_end()
                ))
            })?
        }
        None => toml::Table::new(),
    };
    let mut fixed = Vec::new();
    flatten_table("", &file.set, &mut fixed);
    // Axes: sorted keys (toml's table order), each a non-empty array.
    let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
    let mut grid_flat = Vec::new();
    flatten_table("", &file.grid, &mut grid_flat);
    for (key, v) in grid_flat {
        match v {
            toml::Value::Array(values) if !values.is_empty() => axes.push((key, values)),
            _ => {
                return Err(err(format!(
                    "[grid] {key}: expected a non-empty array of values"
                )));
            }
        }
    }
    axes.sort_by(|a, b| a.0.cmp(&b.0));
    let (protocols, w_max_um) = match file.kind {
        PlanKind::Predict => {
            if file.protocols.is_empty() {
                return Err(err(
                    "kind = \"predict\" needs `protocols = [\"...toml\", ...]`".into(),
                ));
            }
            if file.w_max_um.is_some() {
                return Err(err(
                    "`w_max_um` belongs to mech plans (a prediction's depth comes from its protocol)"
                        .into(),
                ));
            }
            (file.protocols.clone(), 0.0)
        }
        _ => {
            if !file.protocols.is_empty() || file.library != LibrarySource::Fe || file.exact {
                return Err(err(
                    "kind = \"mech\" builds libraries: `protocols`, `library` and `exact` belong to predict plans"
                        .into(),
                ));
            }
            let w = file.w_max_um.unwrap_or(10.0);
            if !(w.is_finite() && w > 0.0 && w <= 40.0) {
                return Err(err(format!("w_max_um = {w}: expected 0 < w ≤ 40 µm")));
            }
            (vec![PathBuf::new()], w)
        }
    };
    let combos: usize = axes
        .iter()
        .try_fold(protocols.len(), |n, (_, v)| n.checked_mul(v.len()))
        .filter(|&n| n <= MAX_ROWS)
        .ok_or_else(|| err(format!("the grid expands to more than {MAX_ROWS} rows")))?;
    let mut rows = Vec::with_capacity(combos);
    let mut index = vec![0usize; axes.len()];
    loop {
        let mut table = base.clone();
        for (key, value) in &fixed {
            set_dotted(&mut table, key, value.clone()).map_err(|m| err(format!("[set] {m}")))?;
        }
        let mut params = Vec::new();
        for ((key, values), &i) in axes.iter().zip(&index) {
            set_dotted(&mut table, key, values[i].clone())
                .map_err(|m| err(format!("[grid] {m}")))?;
            params.push(Param {
                key: key.clone(),
                value: serde_json::to_value(&values[i])
                    .map_err(|e| err(format!("[grid] {key}: value {i} has no JSON form: {e}")))?,
            });
        }
        let scene_label = label_of(&params);
        let origin = if scene_label.is_empty() {
            format!("{shown}: the scene")
        } else {
            format!("{shown}: the scene {scene_label}")
        };
        let text = toml::to_string(&table).map_err(|e| err(e.to_string()))?;
        let scene = Scene::from_toml_str(&text, &origin)
            .map_err(|e| err(e.to_string().replacen(&format!("{shown}: "), "", 1)))?;
        for protocol in &protocols {
            let mut params = params.clone();
            let job = match file.kind {
                PlanKind::Predict => {
                    let abs = resolve(protocol);
                    crate::protocol::Protocol::from_file_with_rig(&abs, &scene.rig)
                        .map_err(|e| err(format!("protocol: {e}")))?;
                    params.push(Param {
                        key: "protocol".into(),
                        value: serde_json::Value::String(protocol.display().to_string()),
                    });
                    Job::Predict {
                        scene: Box::new(scene.clone()),
                        protocol: abs,
                        library: file.library,
                        exact: file.exact,
                    }
                }
                _ => Job::Mech {
                    scene: Box::new(scene.clone()),
                    w_max_um,
                },
            };
            rows.push(Row {
                task: rows.len(),
                label: label_of(&params),
                params,
                job,
            });
        }
        // The next combination: the last axis fastest.
        let mut k = axes.len();
        loop {
            if k == 0 {
                return Ok(rows);
            }
            k -= 1;
            index[k] += 1;
            if index[k] < axes[k].1.len() {
                break;
            }
            index[k] = 0;
        }
    }
}

fn recording_rows(
    file: &PlanFile,
    resolve: &Resolve<'_>,
    err: &ErrFn<'_>,
) -> Result<Vec<Row>, SweepError> {
    let kind = file.kind.name();
    if !file.set.is_empty() || !file.grid.is_empty() || !file.protocols.is_empty() {
        return Err(err(format!(
            "kind = \"{kind}\" runs recordings: `set`, `grid` and `protocols` belong to predict and mech plans"
        )));
    }
    if file.library != LibrarySource::Fe || file.exact || file.w_max_um.is_some() {
        return Err(err(format!(
            "kind = \"{kind}\": `library`, `exact` and `w_max_um` belong to scene plans"
        )));
    }
    if file.recordings.is_empty() {
        return Err(err(format!(
            "kind = \"{kind}\" needs `recordings = [\"...\", ...]`"
        )));
    }
    if file.kind == PlanKind::Measure
        && (!file.series.is_empty() || file.free.is_some() || file.mode.is_some())
    {
        return Err(err(
            "`series`, `free` and `mode` belong to fit-channels plans (measure reads every series)"
                .into(),
        ));
    }
    let check = |what: &str, p: &Option<PathBuf>| -> Result<Option<PathBuf>, SweepError> {
        match p {
            Some(p) => {
                let abs = resolve(p);
                if abs.is_file() {
                    Ok(Some(abs))
                } else {
                    Err(err(format!("{what} {}: no such file", abs.display())))
                }
            }
            None => Ok(None),
        }
    };
    let rig = check("rig", &file.rig)?;
    let scene = check("scene", &file.scene)?;
    if let Some(s) = &scene {
        Scene::from_file(s).map_err(|e| err(e.to_string()))?;
    }
    let series: Vec<String> = if file.series.is_empty() {
        vec!["1.1".to_string()]
    } else {
        file.series.clone()
    };
    let mut seen = BTreeMap::new();
    let mut rows = Vec::new();
    for rec in &file.recordings {
        let abs = resolve(rec);
        if !abs.is_file() {
            return Err(err(format!("recording {}: no such file", abs.display())));
        }
        if seen.insert(abs.clone(), ()).is_some() {
            return Err(err(format!("recording {} is listed twice", rec.display())));
        }
        let rec_param = Param {
            key: "recording".into(),
            value: serde_json::Value::String(rec.display().to_string()),
        };
        if file.kind == PlanKind::Measure {
            let params = vec![rec_param];
            rows.push(Row {
                task: rows.len(),
                label: label_of(&params),
                params,
                job: Job::Measure {
                    recording: abs,
                    rig: rig.clone(),
                    scene: scene.clone(),
                    realizations: file.realizations,
                },
            });
            continue;
        }
        for s in &series {
            let params = vec![
                rec_param.clone(),
                Param {
                    key: "series".into(),
                    value: serde_json::Value::String(s.clone()),
                },
            ];
            rows.push(Row {
                task: rows.len(),
                label: label_of(&params),
                params,
                job: Job::FitChannels {
                    recording: abs.clone(),
                    series: s.clone(),
                    rig: rig.clone(),
                    scene: scene.clone(),
                    free: file.free.clone(),
                    realizations: file.realizations,
                    mode: file.mode.clone(),
                },
            });
        }
    }
    if rows.len() > MAX_ROWS {
        return Err(err(format!(
            "the plan expands to more than {MAX_ROWS} rows"
        )));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(text: &str) -> Result<Plan, SweepError> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("plans/x.toml");
        Plan::from_toml_str(text, &root)
    }

    #[test]
    fn a_grid_expands_in_key_order_last_key_fastest_protocols_innermost() {
        let p = plan(
            r#"
kind = "predict"
protocols = ["../protocols/steps_1_to_10um.toml", "../protocols/ramps_8um.toml"]
[set]
"channels.realizations" = 2
[grid]
"mechanics.pressure_kpa" = [20.0, 40.0]
"channels.seed" = [1, 2, 3]
"#,
        )
        .unwrap();
        assert_eq!(p.rows.len(), 2 * 3 * 2);
        let labels: Vec<&str> = p.rows.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(
            labels[0],
            "channels.seed=1 mechanics.pressure_kpa=20.0 protocol=../protocols/steps_1_to_10um.toml"
        );
        assert_eq!(
            labels[1],
            "channels.seed=1 mechanics.pressure_kpa=20.0 protocol=../protocols/ramps_8um.toml"
        );
        assert!(labels[2].starts_with("channels.seed=1 mechanics.pressure_kpa=40.0 "));
        assert!(labels[4].starts_with("channels.seed=2 mechanics.pressure_kpa=20.0 "));
        let Job::Predict { scene, .. } = &p.rows[11].job else {
            panic!("predict rows")
        };
        assert_eq!(scene.channels.seed, 3);
        assert_eq!(scene.mechanics.pressure_kpa, 40.0);
        assert_eq!(scene.channels.realizations, 2);
        assert!(p.rows.iter().enumerate().all(|(k, r)| r.task == k));
        // Deterministic: the same text, the same rows and fingerprint.
        let again = plan(
            r#"
kind = "predict"
protocols = ["../protocols/steps_1_to_10um.toml", "../protocols/ramps_8um.toml"]
[set]
channels.realizations = 2
[grid]
"channels.seed" = [1, 2, 3]
"mechanics.pressure_kpa" = [20.0, 40.0]
"#,
        )
        .unwrap();
        assert_eq!(again.fingerprint().unwrap(), p.fingerprint().unwrap());
    }

    #[test]
    fn bad_plans_are_refused_with_what_and_where() {
        let cases = [
            ("kind = \"predict\"\nprotocols = []\n", "needs `protocols"),
            (
                "kind = \"mech\"\n[grid]\n\"mechanics.pressure_kp\" = [1.0]\n",
                "pressure_kp",
            ),
            (
                "kind = \"mech\"\n[grid]\n\"mechanics.pressure_kpa\" = 3.0\n",
                "non-empty array",
            ),
            (
                "kind = \"mech\"\n[grid]\n\"mechanics.pressure_kpa\" = [-3.0]\n",
                "pressure",
            ),
            ("kind = \"bogus\"\n", "bogus"),
            ("kind = \"mech\"\nrecordings = [\"a\"]\n", "recordings"),
            (
                "kind = \"predict\"\nprotocols = [\"../protocols/none.toml\"]\n",
                "none.toml",
            ),
            (
                "kind = \"measure\"\nrecordings = [\"nope.mcap\"]\n",
                "nope.mcap: no such file",
            ),
            ("kind = \"mech\"\nw_max_um = 100.0\n", "w_max_um = 100"),
        ];
        for (text, want) in cases {
            let e = plan(text).unwrap_err().to_string();
            assert!(e.contains("x.toml") && e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn the_grid_is_bounded() {
        let values: Vec<String> = (0..400).map(|k| k.to_string()).collect();
        let text = format!(
            "kind = \"mech\"\n[grid]\n\"channels.seed\" = [{0}]\n\"neuron.y0_um\" = [{0}]\n",
            values.join(",")
        );
        let e = plan(&text).unwrap_err().to_string();
        assert!(e.contains("more than"), "{e}");
    }

    #[test]
    fn recordings_expand_one_row_each_and_per_series_for_fits() {
        let p = plan(
            "kind = \"fit-channels\"\nrecordings = [\"../recordings/demo.mcap\"]\nseries = [\"1.1\", \"1.2\"]\n",
        )
        .unwrap();
        assert_eq!(p.rows.len(), 2);
        assert_eq!(
            p.rows[1].label,
            "recording=../recordings/demo.mcap series=1.2"
        );
    }
}
