//! Merging a sweep's shards: every task's records in task order, each prefixed by its task
//! number and parameters, and the tasks that failed or left no shard, each with the
//! command that re-runs it alone.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::record::Record;
use super::shard::{Manifest, Shard, ShardStatus};
use super::{PlanKind, SweepError, log_path};

/// A task without records: failed, or no shard at all.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskProblem {
    /// Task number.
    pub task: usize,
    /// Its label.
    pub label: String,
    /// Its error, or why there is no shard.
    pub error: String,
    /// The command that runs it alone.
    pub rerun: String,
}

/// Every shard of a sweep directory, merged.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gathered {
    /// The plan file.
    pub plan: PathBuf,
    /// What its rows compute.
    pub kind: PlanKind,
    /// The plan's fingerprint.
    pub fingerprint: String,
    /// Tasks in the plan.
    pub tasks: usize,
    /// Tasks whose records are here.
    pub ok: usize,
    /// Tasks that ran and failed.
    pub failed: Vec<TaskProblem>,
    /// Tasks with no shard (not run yet, still running, or killed), or a shard of another
    /// plan.
    pub missing: Vec<TaskProblem>,
    /// `task`, the task's parameters, then each of its records' values.
    pub records: Vec<Record>,
}

/// Quotes `s` for a POSIX shell where it needs quoting.
pub fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The command that runs task `task` of the sweep in `dir` alone.
pub fn rerun_command(manifest: &Manifest, dir: &Path, task: usize) -> String {
    let mut cmd = format!(
        "wormtouch sweep {} --out {} --task {task}",
        shell_quote(&manifest.plan.display().to_string()),
        shell_quote(&dir.display().to_string())
    );
    if let Some(cache) = &manifest.cache {
        cmd.push_str(&format!(
            " --cache {}",
            shell_quote(&cache.display().to_string())
        ));
    }
    cmd
}

/// The last non-empty line of a task's Slurm log, if there is one.
fn last_log_line(dir: &Path, task: usize) -> Option<String> {
    let text = std::fs::read_to_string(log_path(dir, task, "err")).ok()?;
    text.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map(|l| l.trim().chars().take(400).collect())
}

/// Reads the manifest and every shard of `dir` and merges them.
pub fn gather(dir: &Path) -> Result<Gathered, SweepError> {
    let manifest = Manifest::read(dir)?;
    let mut out = Gathered {
        plan: manifest.plan.clone(),
        kind: manifest.kind,
        fingerprint: manifest.fingerprint.clone(),
        tasks: manifest.tasks.len(),
        ok: 0,
        failed: Vec::new(),
        missing: Vec::new(),
        records: Vec::new(),
    };
    for t in &manifest.tasks {
        let problem = |error: String| TaskProblem {
            task: t.task,
            label: t.label.clone(),
            error,
            rerun: rerun_command(&manifest, dir, t.task),
        };
        let shard = match Shard::read(dir, t.task) {
            Ok(s) => s,
            Err(e) => {
                out.failed.push(problem(format!("unreadable shard: {e}")));
                continue;
            }
        };
        let Some(shard) = shard else {
            let why = match last_log_line(dir, t.task) {
                Some(line) => format!(
                    "no shard; its log {} ends: {line}",
                    log_path(dir, t.task, "err").display()
                ),
                None => "no shard (not run, still running, or killed before it wrote one)".into(),
            };
            out.missing.push(problem(why));
            continue;
        };
        if shard.fingerprint != manifest.fingerprint {
            out.missing.push(problem(
                "its shard is from another version of the plan".to_string(),
            ));
            continue;
        }
        match shard.status {
            ShardStatus::Failed => out.failed.push(problem(
                shard.error.unwrap_or_else(|| "failed (no message)".into()),
            )),
            ShardStatus::Ok => {
                out.ok += 1;
                for r in shard.records {
                    let mut row = Record::new();
                    row.push("task", t.task);
                    for p in &t.params {
                        row.0.push((p.key.clone(), p.value.clone()));
                    }
                    row.0.extend(r.flattened().0);
                    out.records.push(row);
                }
            }
        }
    }
    Ok(out)
}

impl Gathered {
    /// Whether every task has its records.
    pub fn complete(&self) -> bool {
        self.failed.is_empty() && self.missing.is_empty()
    }

    /// The records as CSV: one column per key, in the order keys first appear; a value
    /// absent from a record is empty, arrays are written as JSON.
    pub fn csv(&self) -> String {
        let mut columns: Vec<&str> = Vec::new();
        for r in &self.records {
            for (k, _) in &r.0 {
                if !columns.contains(&k.as_str()) {
                    columns.push(k);
                }
            }
        }
        let mut out = String::new();
        out.push_str(
            &columns
                .iter()
                .map(|c| csv_field(c))
                .collect::<Vec<_>>()
                .join(","),
        );
        out.push('\n');
        for r in &self.records {
            let line: Vec<String> = columns
                .iter()
                .map(|c| match r.get(c) {
                    None | Some(serde_json::Value::Null) => String::new(),
                    Some(serde_json::Value::String(s)) => csv_field(s),
                    Some(v) => csv_field(&v.to_string()),
                })
                .collect();
            out.push_str(&line.join(","));
            out.push('\n');
        }
        out
    }

    /// Writes `DIR/gathered.json` and `DIR/gathered.csv` (atomically); returns their paths.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, SweepError> {
        let json_path = dir.join("gathered.json");
        let csv_path = dir.join("gathered.csv");
        let mut json =
            serde_json::to_vec_pretty(self).map_err(|e| SweepError::file(&json_path, e))?;
        json.push(b'\n');
        crate::atomic::write_atomic(&json_path, &json)
            .map_err(|e| SweepError::file(&json_path, e))?;
        crate::atomic::write_atomic(&csv_path, self.csv().as_bytes())
            .map_err(|e| SweepError::file(&csv_path, e))?;
        Ok(vec![json_path, csv_path])
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::{Param, TaskEntry};

    #[test]
    fn shell_quote_leaves_plain_paths_and_quotes_the_rest() {
        assert_eq!(shell_quote("/a/b-c_d.toml"), "/a/b-c_d.toml");
        assert_eq!(shell_quote("my plan.toml"), "'my plan.toml'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }

    #[test]
    fn csv_has_the_union_of_columns_and_quotes_what_needs_it() {
        let mut a = Record::new();
        a.push("task", 0);
        a.push("x", 1.5);
        let mut b = Record::new();
        b.push("task", 1);
        b.push("y", "a,b");
        b.push("z", vec![1, 2]);
        let g = Gathered {
            plan: "p".into(),
            kind: PlanKind::Mech,
            fingerprint: String::new(),
            tasks: 2,
            ok: 2,
            failed: vec![],
            missing: vec![],
            records: vec![a, b],
        };
        assert_eq!(g.csv(), "task,x,y,z\n0,1.5,,\n1,,\"a,b\",\"[1,2]\"\n");
    }

    #[test]
    fn gather_lists_failed_missing_and_foreign_shards() {
        let dir = tempfile::tempdir().unwrap();
        let task = |k: usize| TaskEntry {
            task: k,
            label: format!("seed={k}"),
            params: vec![Param {
                key: "seed".into(),
                value: k.into(),
            }],
        };
        let m = Manifest {
            format: crate::sweep::shard::MANIFEST_FORMAT.into(),
            plan: "/plans/p.toml".into(),
            kind: PlanKind::Mech,
            fingerprint: "f1".into(),
            cache: None,
            tasks: (0..4).map(task).collect(),
        };
        m.write(dir.path()).unwrap();
        let shard = |k: usize, status, fp: &str| {
            let mut r = Record::new();
            r.push("value", k * 10);
            Shard {
                format: crate::sweep::shard::SHARD_FORMAT.into(),
                task: k,
                label: format!("seed={k}"),
                fingerprint: fp.into(),
                status,
                error: (status == ShardStatus::Failed).then(|| "boom: at the root".into()),
                records: if status == ShardStatus::Ok {
                    vec![r]
                } else {
                    vec![]
                },
                info: Record::new(),
            }
        };
        shard(0, ShardStatus::Ok, "f1").write(dir.path()).unwrap();
        shard(1, ShardStatus::Failed, "f1")
            .write(dir.path())
            .unwrap();
        shard(3, ShardStatus::Ok, "f0").write(dir.path()).unwrap();
        let g = gather(dir.path()).unwrap();
        assert_eq!(g.ok, 1);
        assert!(!g.complete());
        assert_eq!(g.records.len(), 1);
        assert_eq!(
            serde_json::to_string(&g.records[0]).unwrap(),
            r#"{"task":0,"seed":0,"value":0}"#
        );
        assert_eq!(g.failed.len(), 1);
        assert_eq!(g.failed[0].task, 1);
        assert_eq!(g.failed[0].error, "boom: at the root");
        assert_eq!(
            g.failed[0].rerun,
            format!(
                "wormtouch sweep /plans/p.toml --out {} --task 1",
                dir.path().display()
            )
        );
        let missing: Vec<usize> = g.missing.iter().map(|p| p.task).collect();
        assert_eq!(missing, [2, 3]);
        assert!(g.missing[1].error.contains("another version"));
    }
}
