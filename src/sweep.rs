//! Sweeps: one plan (a grid of scenes × protocols, or a list of recordings) expanded into
//! rows, each row run as one task — all at once on this machine's cores, or one per task
//! of a Slurm job array — and the tasks' shards gathered into one table (`docs/sweep.md`).
//!
//! Layout of a sweep's output directory:
//!
//! ```text
//! DIR/manifest.json       the plan's rows (task, label, parameters) and its fingerprint
//! DIR/shards/K.json       task K's records, or its error (written atomically)
//! DIR/sweep.sbatch        the Slurm array script (`sweep --slurm`)
//! DIR/logs/K.out, K.err   each array task's output (Slurm)
//! DIR/gathered.json/.csv  every task's records, the failed and missing tasks (`gather`)
//! ```

pub mod gather;
pub mod plan;
pub mod record;
pub mod run;
pub mod shard;
pub mod slurm;

pub use gather::{Gathered, TaskProblem, gather};
pub use plan::{Job, LibrarySource, Param, Plan, PlanKind, Row};
pub use record::Record;
pub use shard::{Manifest, Shard, ShardStatus, TaskEntry};

use std::path::{Path, PathBuf};

/// Why a sweep could not be planned, run or gathered.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The plan file is unreadable or wrong.
    #[error("{path}: {message}")]
    Plan {
        /// The plan file.
        path: String,
        /// What is wrong, with the key.
        message: String,
    },
    /// A file of the sweep directory could not be read or written.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A task could not run its row.
    #[error("{0}")]
    Task(String),
}

impl SweepError {
    fn file(path: &Path, message: impl std::fmt::Display) -> SweepError {
        SweepError::File {
            path: path.display().to_string(),
            message: message.to_string(),
        }
    }
}

/// `DIR/manifest.json`.
pub fn manifest_path(dir: &Path) -> PathBuf {
    dir.join("manifest.json")
}

/// `DIR/shards/K.json`.
pub fn shard_path(dir: &Path, task: usize) -> PathBuf {
    dir.join("shards").join(format!("{task}.json"))
}

/// `DIR/logs/K.err`: where a Slurm array task's stderr goes.
pub fn log_path(dir: &Path, task: usize, ext: &str) -> PathBuf {
    dir.join("logs").join(format!("{task}.{ext}"))
}
