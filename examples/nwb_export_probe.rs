//! Time and peak memory of exporting a large MCAP session to NWB (docs/nwb.md,
//! "Memory and time").
//!
//! ```sh
//! cargo run --release --example nwb_export_probe -- [MB]      # default 100
//! ```
//!
//! Writes a synthetic session file of about MB megabytes (4 traces at 20 kHz, 2 s sweeps,
//! 16-bit quantized noise so zstd cannot shrink it much) into a temporary directory, then
//! exports it in a child process (this program again, `--export IN OUT`), which reports its
//! own peak resident memory (`VmHWM` of `/proc/self/status`, the high-water mark of the
//! address space the child got at exec), so the number is the export's alone. (The
//! children's `getrusage` maximum is not: the kernel folds the spawning address space's
//! high-water mark, the parent's while it built the session, into it at exec.) Prints
//! the session's size, samples, the NWB file's size, wall time and the child's peak RSS.

// Test, bench and probe code may panic: a failed expectation is the report.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wormtouch::export::nwb::{ExportOptions, export_nwb};
use wormtouch::sources::mcap_session::{SessionCompression, write_recording};
use wormtouch::sources::{
    AmplifierState, Group, Recording, Series, SourceFormat, Sweep, Trace, TraceKind,
};

const RATE_HZ: f64 = 20_000.0;
const SWEEP_S: f64 = 2.0;

fn session(megabytes: f64) -> Recording {
    let n = (RATE_HZ * SWEEP_S) as usize;
    // 4 traces × 8 bytes per sample before compression; zstd keeps about 1 byte in 3.3 of
    // this 16-bit quantized noise, so the file comes out near `megabytes`.
    let sweeps = ((3.3 * megabytes * 1e6) / (4.0 * 8.0 * n as f64)).ceil() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let noise: Normal<f64> = Normal::new(0.0, 300.0).unwrap_or_else(|_| unreachable!());
    let mut trace = |label: &str, unit: &str, kind: TraceKind, scale: f64| Trace {
        label: label.into(),
        unit: unit.into(),
        kind,
        sample_interval_s: 1.0 / RATE_HZ,
        t0_s: 0.0,
        samples: (0..n)
            .map(|_| noise.sample(&mut rng).round() * scale)
            .collect(),
    };
    let sweeps: Vec<Sweep> = (0..sweeps)
        .map(|k| Sweep {
            label: format!("sweep {}", k + 1),
            start_s: k as f64 * (SWEEP_S + 0.5),
            traces: vec![
                trace("stim", "V", TraceKind::Command, 3.05e-4),
                trace("PD", "V", TraceKind::Photodiode, 3.05e-4),
                trace("Imon", "A", TraceKind::Current, 1e-14),
                trace("Vmon", "V", TraceKind::Voltage, 3.05e-6),
            ],
            rebuilt: Vec::new(),
            gaps: Vec::new(),
        })
        .collect();
    Recording {
        path: "probe".into(),
        format: SourceFormat::Synthetic,
        groups: vec![Group {
            label: "cell 1".into(),
            series: vec![Series {
                label: "probe noise".into(),
                sweeps,
                amplifier: AmplifierState {
                    series_resistance_mohm: Some(150.0),
                    c_slow_pf: Some(1.0),
                    holding_mv: Some(-60.0),
                },
                metadata: BTreeMap::new(),
            }],
        }],
        metadata: BTreeMap::new(),
        warnings: Vec::new(),
    }
}

/// This process's peak resident memory, kB (`VmHWM`).
fn peak_rss_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status")
        .unwrap_or_else(|e| panic!("/proc/self/status: {e}"));
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or_else(|| panic!("no VmHWM in /proc/self/status"))
}

fn export_child(input: &Path, out: &Path) {
    let started = Instant::now();
    match export_nwb(&[input.to_path_buf()], out, ExportOptions::default()) {
        Ok(r) => println!(
            "child: {} sweeps, {} samples, {} bytes of NWB ({:?} TimeSeries by stored type) \
             in {:.2} s\npeak_rss_kb {}",
            r.sweeps,
            r.written.samples,
            r.written.bytes,
            r.written.stored_types,
            started.elapsed().as_secs_f64(),
            peak_rss_kb()
        ),
        Err(e) => {
            eprintln!("export failed: {e}");
            std::process::exit(2);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--export") {
        export_child(Path::new(&args[2]), Path::new(&args[3]));
        return;
    }
    let megabytes: f64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(100.0);
    let dir = std::env::temp_dir().join(format!("wormtouch-nwb-probe-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let input: PathBuf = dir.join("session.mcap");
    let out: PathBuf = dir.join("session.nwb");
    {
        let rec = session(megabytes);
        write_recording(&input, &rec, &[], SessionCompression::Zstd)
            .unwrap_or_else(|e| panic!("writing the session: {e}"));
    }
    let size = std::fs::metadata(&input).map(|m| m.len()).unwrap_or(0);
    println!("session: {} ({:.1} MB)", input.display(), size as f64 / 1e6);
    let exe = std::env::current_exe().unwrap_or_else(|e| panic!("current_exe: {e}"));
    let started = Instant::now();
    let child = std::process::Command::new(exe)
        .arg("--export")
        .arg(&input)
        .arg(&out)
        .output()
        .unwrap_or_else(|e| panic!("running the export: {e}"));
    let wall = started.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&child.stdout);
    assert!(
        child.status.success(),
        "the export failed: {}",
        String::from_utf8_lossy(&child.stderr)
    );
    print!("{stdout}");
    let peak_kb: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("peak_rss_kb "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("the child did not report its peak RSS"));
    let nwb = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
    println!(
        "export: {:.2} s wall, peak RSS {:.0} MB (child), NWB {:.1} MB",
        wall,
        peak_kb / 1024.0,
        nwb as f64 / 1e6
    );
    let _ = std::fs::remove_dir_all(&dir);
}
