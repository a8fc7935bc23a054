//! The `wormtouch` command line: parse, dispatch, exit codes.
//!
//! Exit codes (DESIGN.md, Interfaces): 0 success, 1 a failed check (e.g. `qc --strict`),
//! 2 bad input, with a message that names the file and what is wrong. A broken pipe on
//! stdout counts as success.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

/// wormtouch — companion and stimulus planner for C. elegans touch-neuron patch-clamp rigs.
///
/// Reads recorded sessions (MCAP, Patchmaster), protocol files and live serial streams,
/// runs the mechanics-plus-channels model of Sanzeni et al. 2019, and shows the predicted
/// current beside the recorded one. Every headless command prints a summary, or with
/// `--json` one JSON document on stdout (progress goes to stderr).
#[derive(Parser, Debug)]
#[command(name = "wormtouch", version, about, long_about)]
struct Cli {
    /// Threads of the model's parallel work (the mechanics' assembly and factorization,
    /// the channel realizations, the fits' Jacobian columns), given before the command:
    /// `wormtouch --threads 4 predict ...`. Default: one per core. With 1 everything runs
    /// on the calling thread; results do not depend on the count (docs/ARCHITECTURE.md).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=1024))]
    threads: Option<u16>,
    /// Without a subcommand: the replay view of the demo session (recordings/demo.mcap).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Replay a recorded session in the terminal: traces, prediction, profile, QC.
    Replay(cli::replay::ReplayArgs),
    /// Preview a protocol's sweeps and predicted currents; edit segments and scenes.
    Preview(cli::preview::PreviewArgs),
    /// Follow the rig's serial stream live: decode, predict, record.
    Live(cli::live::LiveArgs),
    /// Predict the current for a protocol or a recording's sweeps: mean, SD, on/off peaks.
    Predict(cli::predict::PredictArgs),
    /// Solve the mechanics of a scene: geometry, force–indentation, profiles, library.
    Mech(cli::mech::MechArgs),
    /// Show a protocol file: sweeps, segments, duration, deepest point; --csv the waveform.
    Protocol(cli::protocol::ProtocolArgs),
    /// Show the structure of a recording: groups, series, sweeps, traces, amplifier state.
    Inspect(cli::inspect::InspectArgs),
    /// Check recordings against the inclusion criteria: holding current, Rs, holding potential.
    Qc(cli::qc::QcArgs),
    /// Measure every stimulus's response as the lab does: peak, kinetics, charge, per cell, pooled.
    Measure(cli::measure::MeasureArgs),
    /// Convert a Patchmaster bundle (or one group/series) into an MCAP session, verified bit for bit.
    Convert(cli::convert::ConvertArgs),
    /// Export recordings of one cell or worm to NWB 2.x (icephys tables, metadata, analyses).
    Export(cli::export::ExportArgs),
    /// Fit the photodiode calibration (µm per volt) from a series of known steps.
    Calibrate(cli::calibrate::CalibrateArgs),
    /// Play a protocol as the rig's acquisition board would, over a pseudo-terminal or port.
    DeviceSim(cli::device_sim::DeviceSimArgs),
    /// Write the synthetic demo session (recordings/demo.mcap).
    Demo(cli::demo::DemoArgs),
    /// Regenerate the paper's figures (PNG, SVG, captions) from the model.
    Figures(cli::figures::FiguresArgs),
    /// Work–precision benchmarks of the mechanics and channels; writes the plots.
    Bench(cli::bench::BenchArgs),
    /// Print a scene with all defaults filled in, and its cache keys.
    Scene(cli::scene::SceneArgs),
    /// Fit the model to measurements: `fit pressure DATA` (p, optionally E, per worm).
    Fit(cli::fit::FitArgs),
    /// Run a plan's grid of scenes × protocols, or list of recordings: locally on every
    /// core, one --task, or as a Slurm job array (--slurm); docs/sweep.md.
    Sweep(cli::sweep::SweepArgs),
    /// Merge a sweep's shards into one JSON/CSV table and plot; list failed tasks.
    Gather(cli::gather::GatherArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(n) = cli.threads
        && let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(usize::from(n))
            .build_global()
    {
        eprintln!("wormtouch: error: --threads {n}: {e}");
        return ExitCode::from(2);
    }
    let Some(command) = cli.command else {
        return finish(cli::replay::run_demo());
    };
    let result = match command {
        Command::Scene(args) => cli::scene::run(args),
        Command::Convert(args) => cli::convert::run(args),
        Command::Export(args) => cli::export::run(args),
        Command::Protocol(args) => cli::protocol::run(args),
        Command::Qc(args) => cli::qc::run(args),
        Command::Measure(args) => cli::measure::run(args),
        Command::Calibrate(args) => cli::calibrate::run(args),
        Command::DeviceSim(args) => cli::device_sim::run(args),
        Command::Live(args) => cli::live::run(args),
        Command::Inspect(args) => cli::inspect::run(args),
        Command::Demo(args) => cli::demo::run(args),
        Command::Mech(args) => cli::mech::run(args),
        Command::Predict(args) => cli::predict::run(args),
        Command::Replay(args) => cli::replay::run(args),
        Command::Preview(args) => cli::preview::run(args),
        Command::Figures(args) => cli::figures::run(args),
        Command::Bench(args) => cli::bench::run(args),
        Command::Fit(args) => cli::fit::run(args),
        Command::Sweep(args) => cli::sweep::run(args),
        Command::Gather(args) => cli::gather::run(args),
    };
    finish(result)
}

/// The exit code of a command's result: its own, or 2 with the message on stderr.
fn finish(result: anyhow::Result<ExitCode>) -> ExitCode {
    match result {
        Ok(code) => code,
        Err(err) => {
            if is_broken_pipe(&err) {
                return ExitCode::SUCCESS;
            }
            eprintln!("wormtouch: error: {}", cli::one_line(&err));
            ExitCode::from(2)
        }
    }
}

fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
