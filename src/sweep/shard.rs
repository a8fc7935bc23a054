//! The files a sweep writes per plan and per task: the manifest (`DIR/manifest.json`) and
//! the shards (`DIR/shards/K.json`), both written atomically and read with their sizes
//! bounded.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::record::Record;
use super::{Param, Plan, PlanKind, SweepError, manifest_path, shard_path};

/// Format tag of the manifest.
pub const MANIFEST_FORMAT: &str = "wormtouch-sweep-manifest/1";
/// Format tag of a shard.
pub const SHARD_FORMAT: &str = "wormtouch-sweep-shard/1";
/// Largest manifest or shard read back, bytes.
pub const MAX_FILE_BYTES: u64 = 512 << 20;

/// One task of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskEntry {
    /// Task number (the Slurm array index).
    pub task: usize,
    /// `key=value ...` of its parameters.
    pub label: String,
    /// Its parameters.
    pub params: Vec<Param>,
}

/// The expanded plan, as the tasks and `gather` read it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// The plan file (absolute).
    pub plan: PathBuf,
    /// What the rows compute.
    pub kind: PlanKind,
    /// [`Plan::fingerprint`].
    pub fingerprint: String,
    /// The library cache the sweep was started with (`--cache`), passed on to its tasks
    /// and to the commands that re-run one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cache: Option<PathBuf>,
    /// Every task, in order.
    pub tasks: Vec<TaskEntry>,
}

impl Manifest {
    /// The manifest of an expanded plan; `cache` is the sweep's `--cache`.
    pub fn of(plan: &Plan, cache: Option<&Path>) -> Result<Manifest, SweepError> {
        Ok(Manifest {
            format: MANIFEST_FORMAT.to_string(),
            plan: plan.path.clone(),
            kind: plan.kind,
            fingerprint: plan.fingerprint()?,
            cache: cache.map(Path::to_path_buf),
            tasks: plan
                .rows
                .iter()
                .map(|r| TaskEntry {
                    task: r.task,
                    label: r.label.clone(),
                    params: r.params.clone(),
                })
                .collect(),
        })
    }

    /// Reads `DIR/manifest.json`.
    pub fn read(dir: &Path) -> Result<Manifest, SweepError> {
        let path = manifest_path(dir);
        let m: Manifest = read_json(&path)?;
        if m.format != MANIFEST_FORMAT {
            return Err(SweepError::file(
                &path,
                format!("format {:?}, expected {MANIFEST_FORMAT:?}", m.format),
            ));
        }
        if m.tasks.iter().enumerate().any(|(k, t)| t.task != k) {
            return Err(SweepError::file(
                &path,
                "tasks are not numbered 0, 1, 2, ...",
            ));
        }
        Ok(m)
    }

    /// Writes `DIR/manifest.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), SweepError> {
        write_json(&manifest_path(dir), self)
    }

    /// Writes this manifest to `dir`, or checks that the one there is the same plan: a
    /// directory holds the shards of one plan only.
    pub fn write_or_check(&self, dir: &Path) -> Result<(), SweepError> {
        let path = manifest_path(dir);
        if path.exists() {
            let there = Manifest::read(dir)?;
            if there.fingerprint != self.fingerprint {
                return Err(SweepError::file(
                    &path,
                    format!(
                        "written for another plan ({} rows, from {}); the plan {} has changed \
                         since or is another one: use another --out, or remove the directory",
                        there.tasks.len(),
                        there.plan.display(),
                        self.plan.display()
                    ),
                ));
            }
            return Ok(());
        }
        self.write(dir)
    }
}

/// How a task ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShardStatus {
    /// Its records are complete.
    Ok,
    /// It failed; `error` says why.
    Failed,
}

/// One task's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    /// [`SHARD_FORMAT`].
    pub format: String,
    /// Task number.
    pub task: usize,
    /// Its label.
    pub label: String,
    /// The plan's fingerprint when it ran.
    pub fingerprint: String,
    /// Ok or failed.
    pub status: ShardStatus,
    /// Why it failed (one line, causes joined by `: `).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The result rows (empty when it failed).
    pub records: Vec<Record>,
    /// What varies from run to run and is not a result: wall time, host, whether the
    /// library came from the cache.
    pub info: Record,
}

impl Shard {
    /// Reads `DIR/shards/K.json`; `None` when there is none.
    pub fn read(dir: &Path, task: usize) -> Result<Option<Shard>, SweepError> {
        let path = shard_path(dir, task);
        if !path.exists() {
            return Ok(None);
        }
        let s: Shard = read_json(&path)?;
        if s.format != SHARD_FORMAT || s.task != task {
            return Err(SweepError::file(
                &path,
                format!(
                    "not the shard of task {task} (format {:?}, task {})",
                    s.format, s.task
                ),
            ));
        }
        Ok(Some(s))
    }

    /// Writes `DIR/shards/K.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), SweepError> {
        write_json(&shard_path(dir, self.task), self)
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SweepError> {
    use std::io::Read;
    let f = std::fs::File::open(path).map_err(|e| SweepError::file(path, e))?;
    let mut bytes = Vec::new();
    f.take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| SweepError::file(path, e))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(SweepError::file(
            path,
            format!("larger than {MAX_FILE_BYTES} bytes"),
        ));
    }
    serde_json::from_slice(&bytes).map_err(|e| SweepError::file(path, e))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), SweepError> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| SweepError::file(path, e))?;
    bytes.push(b'\n');
    crate::atomic::write_atomic(path, &bytes).map_err(|e| SweepError::file(path, e))
}
