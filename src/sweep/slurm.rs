//! The `sbatch` array script of a sweep: one array task per row, each running
//! `wormtouch sweep PLAN --out DIR --task $SLURM_ARRAY_TASK_ID` with the same binary,
//! plan, output directory and cache, every path absolute (array tasks may start in another
//! directory, on another node).

use std::path::Path;

use super::gather::shell_quote;

/// What goes into the script besides the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    /// The `wormtouch` binary the tasks run (absolute).
    pub exe: std::path::PathBuf,
    /// CPUs per array task (`--cpus-per-task`; also each task's `--threads`).
    pub cpus_per_task: usize,
    /// Extra `#SBATCH` options, one per line, as given (`--time=00:10:00`,
    /// `--partition=short`).
    pub extra: Vec<String>,
    /// The library cache shared by the tasks (`--cache`), if given.
    pub cache: Option<std::path::PathBuf>,
}

/// The script text for a plan of `tasks` rows, writing into `dir` (a path without
/// whitespace: `#SBATCH` lines do not quote).
pub fn sbatch_script(plan: &Path, dir: &Path, tasks: usize, o: &SlurmOptions) -> String {
    let q = |p: &Path| shell_quote(&p.display().to_string());
    let mut s = String::new();
    s.push_str("#!/bin/bash\n");
    s.push_str("# Written by `wormtouch sweep --slurm`: one array task per row of the plan.\n");
    s.push_str(&format!("# Plan: {}\n", plan.display()));
    s.push_str(&format!(
        "# Submit: sbatch {}\n",
        q(&dir.join("sweep.sbatch"))
    ));
    s.push_str(&format!("# Then:   wormtouch gather {}\n", q(dir)));
    s.push_str("#SBATCH --job-name=wormtouch-sweep\n");
    s.push_str(&format!("#SBATCH --array=0-{}\n", tasks.saturating_sub(1)));
    s.push_str(&format!(
        "#SBATCH --cpus-per-task={}\n",
        o.cpus_per_task.max(1)
    ));
    s.push_str("#SBATCH --ntasks=1\n");
    s.push_str(&format!("#SBATCH --chdir={}\n", dir.display()));
    s.push_str(&format!(
        "#SBATCH --output={}\n",
        dir.join("logs/%a.out").display()
    ));
    s.push_str(&format!(
        "#SBATCH --error={}\n",
        dir.join("logs/%a.err").display()
    ));
    for e in &o.extra {
        s.push_str(&format!("#SBATCH {e}\n"));
    }
    s.push_str("set -euo pipefail\n");
    s.push_str(&format!(
        "exec {} sweep {} --out {} --task \"$SLURM_ARRAY_TASK_ID\" --threads \"${{SLURM_CPUS_PER_TASK:-{}}}\"",
        q(&o.exe),
        q(plan),
        q(dir),
        o.cpus_per_task.max(1)
    ));
    if let Some(c) = &o.cache {
        s.push_str(&format!(" --cache {}", q(c)));
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_is_an_array_over_every_row_with_absolute_paths() {
        let s = sbatch_script(
            Path::new("/p/plan.toml"),
            Path::new("/out/run1"),
            4,
            &SlurmOptions {
                exe: "/bin/wormtouch".into(),
                cpus_per_task: 2,
                extra: vec!["--time=00:05:00".into()],
                cache: Some("/scratch/cache".into()),
            },
        );
        assert!(s.starts_with("#!/bin/bash\n"));
        assert!(s.contains("#SBATCH --array=0-3\n"), "{s}");
        assert!(s.contains("#SBATCH --cpus-per-task=2\n"));
        assert!(s.contains("#SBATCH --time=00:05:00\n"));
        assert!(s.contains("#SBATCH --error=/out/run1/logs/%a.err\n"));
        assert!(s.ends_with(
            "exec /bin/wormtouch sweep /p/plan.toml --out /out/run1 --task \"$SLURM_ARRAY_TASK_ID\" \
             --threads \"${SLURM_CPUS_PER_TASK:-2}\" --cache /scratch/cache\n"
        ));
    }
}
