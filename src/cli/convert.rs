//! `wormtouch convert IN.dat --out OUT.mcap [--cell G] [--series S|G.S] [--json]`: a
//! Patchmaster bundle (or one cell or series of it) into an MCAP session, verified by
//! reading it back and comparing every sample bit for bit.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use wormtouch::sources::convert::{ConvertOptions, convert_patchmaster};
use wormtouch::sources::heka::{HekaOptions, ZeroLevel};
use wormtouch::sources::mcap_session::SessionCompression;

/// Zero-level policy on the command line.
#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum ZeroArg {
    /// Samples as stored (raw × scaler), the default.
    Keep,
    /// Subtract TrZeroData (HEKA's zero-subtracted trace).
    Subtract,
    /// Add TrZeroData (as the lab's MATLAB importer does).
    Add,
}

/// Arguments of `wormtouch convert`.
#[derive(Args, Debug)]
pub struct ConvertArgs {
    /// The Patchmaster bundle (`.dat`, DAT2).
    pub input: PathBuf,
    /// The MCAP session to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Convert only this cell (Patchmaster group), from 1.
    #[arg(long, alias = "group", value_name = "G")]
    pub cell: Option<usize>,
    /// Convert only this series of the cell, from 1 (or `G.S`: cell G, series S).
    #[arg(long, value_name = "S|G.S")]
    pub series: Option<String>,
    /// What to do with the traces' zero level (TrZeroData); default: keep samples as stored.
    #[arg(long, value_enum, default_value = "keep")]
    pub zero: ZeroArg,
    /// Write uncompressed chunks (default: zstd).
    #[arg(long)]
    pub no_compression: bool,
    /// Print one JSON document (the conversion report) instead of a summary.
    #[arg(long)]
    pub json: bool,
}

/// Runs `wormtouch convert`.
pub fn run(args: ConvertArgs) -> anyhow::Result<ExitCode> {
    let (cell, series) = match &args.series {
        Some(text) => {
            let a = wormtouch::sources::SeriesAddress::parse(text, args.cell.unwrap_or(1))
                .map_err(|e| anyhow::anyhow!("--series {e}"))?;
            (Some(a.cell), Some(a.series))
        }
        None => (args.cell, None),
    };
    let options = ConvertOptions {
        group: cell,
        series,
        heka: HekaOptions {
            zero: match args.zero {
                ZeroArg::Keep => ZeroLevel::Keep,
                ZeroArg::Subtract => ZeroLevel::Subtract,
                ZeroArg::Add => ZeroLevel::Add,
            },
        },
        compression: if args.no_compression {
            SessionCompression::None
        } else {
            SessionCompression::Zstd
        },
    };
    if starts_like_mcap(&args.input) {
        anyhow::bail!(
            "{}: this is already an MCAP session; convert reads Patchmaster bundles (.dat). \
             Open it as it is with `wormtouch inspect`, `qc` or `replay`",
            args.input.display()
        );
    }
    let report = convert_patchmaster(&args.input, &args.out, &options)?;
    if args.json {
        super::print_json(&report)?;
    } else {
        for w in &report.warnings {
            eprintln!("wormtouch: warning: {w}");
        }
        let count = super::inspect::count;
        println!(
            "{} → {}: {}, {}, {}, {}, {} verified bit for bit, {}",
            report.input,
            report.output.display(),
            count(report.groups, "group"),
            count(report.series, "series"),
            count(report.sweeps, "sweep"),
            count(report.traces, "trace"),
            count(report.samples as usize, "sample"),
            count(report.bytes as usize, "byte")
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// Whether a file starts with the MCAP magic (`\x89MCAP0\r\n`): unreadable or short files
/// are left to the Patchmaster reader, which says what is wrong with them.
fn starts_like_mcap(path: &std::path::Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok_and(|()| head == *b"\x89MCAP0\r\n")
}
