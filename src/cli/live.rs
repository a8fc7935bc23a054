//! `wormtouch live`: follow the rig's serial stream, predict, record.
//!
//! A tokio reader ([`read_stream`]) decodes the port and publishes sample blocks on a
//! bounded channel; this thread takes them in order through a [`LiveSession`]: each block's
//! command channel becomes depth (rig gain) and goes through the prediction stage, whose
//! lag is measured; every channel is recorded. `--headless --duration SECS` runs without a
//! terminal and prints statistics (`--json`: one document).
//!
//! Exit codes: 0 when the session ran to its end (duration, SIGINT/SIGTERM); 1 when the port
//! vanished mid-session (the recording is closed cleanly and the report says so); 2 on bad
//! input (a port that cannot be opened, a bad scene, an unwritable recording).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::sources::TraceKind;
use wormtouch::sources::live::{
    BlockStage, LiveError, LiveOptions, LiveReport, LiveSession, McapRecorder, SessionRecorder,
    run_session,
};
use wormtouch::sources::mcap_session::{SCENE_ATTACHMENT, SessionAttachment, SessionInfo};
use wormtouch::sources::serial::{LiveStream, ReaderEnd, ReaderOptions, SampleBlock};

/// Arguments of `wormtouch live`.
#[derive(Args, Debug)]
pub struct LiveArgs {
    /// Serial port (or pseudo-terminal) the board streams on.
    #[arg(long)]
    pub port: String,
    /// Baud rate (ignored by USB CDC boards and pseudo-terminals).
    #[arg(long, default_value_t = 921_600)]
    pub baud: u32,
    /// Record the session to this MCAP file as it comes.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Scene (TOML) for the prediction; default: the paper's stiff-worm scene.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Run without the terminal view; print statistics at the end.
    #[arg(long)]
    pub headless: bool,
    /// Stop after this long, s (headless; default: until SIGINT or the port closes).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Print one JSON document (headless).
    #[arg(long)]
    pub json: bool,
    /// Sample blocks the channel between reader and prediction holds before it drops.
    #[arg(long, default_value_t = 256)]
    pub queue: usize,
    /// Longest time between flushes of the recording, ms (what a kill can lose).
    #[arg(long, default_value_t = 500)]
    pub flush_ms: u64,
}

/// The prediction stage: command volts to depth, then the model.
struct PredictStage {
    volts_per_um: f64,
    depth_um: Vec<f64>,
}

impl BlockStage for PredictStage {
    fn process(&mut self, block: &SampleBlock) -> Result<(), LiveError> {
        let Some(command_v) = block.channel(TraceKind::Command) else {
            return Ok(());
        };
        self.depth_um.clear();
        self.depth_um
            .extend(command_v.iter().map(|v| v / self.volts_per_um));
        Ok(())
    }
}

/// The JSON document of `live --headless --json`.
#[derive(Debug, Serialize)]
struct Summary<'a> {
    port: &'a str,
    recording: Option<String>,
    requested_duration_s: Option<f64>,
    wall_s: f64,
    stage: &'static str,
    #[serde(flatten)]
    report: &'a LiveReport,
}

/// Runs `wormtouch live`.
pub fn run(args: LiveArgs) -> anyhow::Result<ExitCode> {
    if !args.headless {
        bail!("the interactive live view is not available in this build; use --headless");
    }
    if let Some(d) = args.duration
        && !(d > 0.0 && d.is_finite())
    {
        bail!("--duration must be a positive number of seconds, found {d}");
    }
    let scene = match &args.scene {
        Some(path) => Scene::from_file(path)?,
        None => Scene::default(),
    };
    let rig: RigSettings = scene.rig.clone();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let mut stream = runtime.block_on(async {
        LiveStream::open(&args.port, args.baud, args.queue, ReaderOptions::default())
    })?;

    let mut recorder = match &args.record {
        Some(path) => Some(open_recorder(path, &args, &rig)?),
        None => None,
    };

    let stop_tx = stream.stopper();
    let duration = args.duration.map(Duration::from_secs_f64);
    runtime.spawn(async move {
        let timer = async {
            match duration {
                Some(d) => tokio::time::sleep(d).await,
                None => std::future::pending().await,
            }
        };
        let mut term =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
        let sigterm = async {
            match term.as_mut() {
                Some(s) => {
                    s.recv().await;
                }
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            () = timer => {}
            _ = tokio::signal::ctrl_c() => {}
            () = sigterm => {}
        }
        let _ = stop_tx.send(true);
    });

    let started = Instant::now();
    let mut stage = PredictStage {
        volts_per_um: rig.volts_per_um,
        depth_um: Vec::new(),
    };
    let options = LiveOptions {
        flush_every: Duration::from_millis(args.flush_ms.max(1)),
    };
    let report = {
        let recorder_ref = recorder
            .as_deref_mut()
            .map(|r| r as &mut dyn SessionRecorder);
        let mut session = LiveSession::new(&mut stage, recorder_ref, options);
        run_session(&mut session, &mut stream.rx, runtime.handle())
    };
    let _ = runtime.block_on(stream.task);
    runtime.shutdown_timeout(Duration::from_millis(100));

    let summary = Summary {
        port: &args.port,
        recording: args.record.as_ref().map(|p| p.display().to_string()),
        requested_duration_s: args.duration,
        wall_s: started.elapsed().as_secs_f64(),
        stage: "depth (command V → µm)",
        report: &report,
    };
    if args.json {
        super::print_json(&summary)?;
    } else {
        print_human(&summary);
    }
    if let Some(err) = &report.recording_error {
        eprintln!("wormtouch: live: recording failed: {err}");
    }
    Ok(match &report.end {
        Some(ReaderEnd::PortLost { message }) => {
            eprintln!(
                "wormtouch: live: serial port {} lost mid-session ({message}); recording {}",
                args.port,
                if report.recording_closed {
                    "closed cleanly"
                } else {
                    "not open"
                }
            );
            ExitCode::from(1)
        }
        _ => ExitCode::SUCCESS,
    })
}

fn print_human(s: &Summary<'_>) {
    let r = s.report;
    let st = &r.stats.stream;
    println!("port {}: {:.1} s", s.port, s.wall_s);
    println!(
        "frames {}  samples {}  crc errors {}  malformed {}  gaps {} ({} packets, {} samples lost)  resyncs {}",
        st.frame.frames,
        st.samples,
        st.frame.crc_errors,
        st.frame.malformed,
        st.gaps,
        st.lost_packets,
        st.lost_samples,
        st.frame.resyncs
    );
    println!("dropped samples (queue full) {}", r.stats.dropped_samples);
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3} ms"));
    println!(
        "prediction lag p50 {}  p99 {}  max {}",
        ms(r.lag.p50_ms),
        ms(r.lag.p99_ms),
        ms(r.lag.max_ms)
    );
    if let Some(path) = &s.recording {
        println!(
            "recorded {} samples in {} blocks, {} sweeps to {path}{}",
            r.recorded_samples,
            r.recorded_blocks,
            r.recorded_sweeps,
            if r.recording_closed {
                ""
            } else {
                " (not closed)"
            }
        );
    }
}

fn open_recorder(
    path: &std::path::Path,
    args: &LiveArgs,
    rig: &RigSettings,
) -> anyhow::Result<Box<dyn SessionRecorder>> {
    let mut info = SessionInfo::for_rig(rig);
    info.metadata.insert("source".into(), "serial".into());
    info.metadata.insert("port".into(), args.port.clone());
    info.metadata.insert(
        "recorder".into(),
        format!("wormtouch {} live", env!("CARGO_PKG_VERSION")),
    );
    if let Some(scene) = &args.scene {
        let text = std::fs::read_to_string(scene)
            .with_context(|| format!("reading scene {}", scene.display()))?;
        info.attachments
            .push(SessionAttachment::toml(SCENE_ATTACHMENT, &text));
    }
    Ok(Box::new(McapRecorder::create(path, &info)?))
}
