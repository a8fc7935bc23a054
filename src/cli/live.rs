//! `wormtouch live`: follow the rig's serial stream, predict, record.
//!
//! A tokio reader ([`LiveStream`]) decodes the port and publishes sample blocks on a
//! bounded channel; a [`LiveSession`] takes them in order: each block's command channel
//! becomes depth (rig gain) and goes through the prediction ([`PredictStage`]), whose lag is
//! measured; every channel is recorded ([`McapRecorder`]). `--headless --duration SECS`
//! runs without a terminal and prints statistics (`--json`: one document); without
//! `--headless` the terminal's live view (`tui::run_live`) shows the stream.
//!
//! A port that vanishes is reopened when the board comes back (`--reconnect-timeout`): the
//! session, and its recording, go on with the span away marked as a gap.
//!
//! Exit codes: 0 when the session ran to its end (duration, SIGINT/SIGTERM, quit); 1 when
//! the port vanished mid-session and did not come back in time, or the recording failed
//! (a full disk; what was flushed before is in the file); 2 on bad input (a port that
//! cannot be opened, a bad scene, an unwritable or existing recording).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::mpsc::SyncSender;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;
use wormtouch::channels::synthetic::Dimple;
use wormtouch::predict::PredictOptions;
use wormtouch::predict::shed::{ShedConfig, ShedStatus};
use wormtouch::rig::RigSettings;
use wormtouch::scene::Scene;
use wormtouch::sources::live::resident::{peak_resident_set_mb, resident_set_mb};
use wormtouch::sources::live::{
    LiveOptions, LiveReport, LiveSession, McapRecorder, SessionRecorder, run_session_observed,
};
use wormtouch::sources::mcap_session::{SCENE_ATTACHMENT, SessionAttachment, SessionInfo};
use wormtouch::sources::serial::{
    LiveMessage, LiveStream, ReaderEnd, ReaderOptions, ReconnectOptions, packet,
};
use wormtouch::tui::live::{LiveEvent, RecordRequest, RecruitmentSnapshot, StreamEnd};
use wormtouch::tui::provider::profile_from_library;

use wormtouch::predict::live::{
    LibraryFn, PredictSetup, PredictStage, SceneChanges, SceneSink, ShedHandle, StageEvent,
    ThreadedStage,
};

/// Arguments of `wormtouch live`.
#[derive(Args, Debug)]
#[command(mut_arg("scene", |a| a.help("Scene (TOML) for the prediction; default: the paper's stiff-worm scene.")))]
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
    /// The scene (`--scene`).
    #[command(flatten)]
    pub scene: super::SceneArgs,
    /// Run without the terminal view; print statistics at the end.
    #[arg(long)]
    pub headless: bool,
    /// Stop after this long, s (default: until SIGINT, quit, or the port closes).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Print one JSON document (headless).
    #[arg(long)]
    pub json: bool,
    /// Decode and record only: no prediction.
    #[arg(long)]
    pub no_predict: bool,
    /// Predict on the analytic dimple library (`channels::synthetic`) instead of the
    /// scene's mechanics: not physics, for benchmarks and tests of the live path.
    #[arg(long)]
    pub synthetic_library: bool,
    /// Realizations of the channel ensemble (overrides the scene's).
    #[arg(long)]
    pub realizations: Option<usize>,
    /// The deformation library cache (`--cache DIR`).
    #[command(flatten)]
    pub cache: super::CacheArgs,
    /// Deepest indentation the prediction covers, µm.
    #[arg(long, default_value_t = 12.0)]
    pub max_depth_um: f64,
    /// Sample rate to build the prediction for before the stream starts, Hz (rebuilt if
    /// the board's differs).
    #[arg(long, default_value_t = 10_000.0)]
    pub sample_rate_hz: f64,
    /// Sample blocks the channel between reader and prediction holds before it drops.
    #[arg(long, default_value_t = 256)]
    pub queue: usize,
    /// Longest time between flushes of the recording, ms (what a kill can lose).
    #[arg(long, default_value_t = 500)]
    pub flush_ms: u64,
    /// When the port vanishes (board unplugged or reset), wait this long for it to come
    /// back, s: the session stays open and the recording goes on with the lost span marked
    /// as a gap. The same path is reopened, or the port with the same USB serial number.
    /// 0: end the session at once (exit 1).
    #[arg(long, default_value_t = 180.0, value_name = "S")]
    pub reconnect_timeout: f64,
    /// Report a board that sends nothing for this long as waited for, s (it streams
    /// continuously, rest included). 0: never.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    pub silence_s: f64,
    /// Overwrite the `--record` file if it exists (without it, an existing file is
    /// refused: a session in progress is never overwritten).
    #[arg(long)]
    pub force: bool,
    /// Lag budget of the prediction, ms: when a block's prediction would come later than
    /// this (a busy machine), it is made from fewer realizations, down to
    /// `--min-realizations`, then blocks are left unpredicted (counted), and the full
    /// prediction comes back when the machine keeps up again.
    #[arg(long, default_value_t = 50.0)]
    pub lag_budget_ms: f64,
    /// Fewest realizations the prediction sheds down to before leaving blocks unpredicted.
    #[arg(long, default_value_t = 4)]
    pub min_realizations: usize,
    /// Never shed load: every block is predicted from every realization, however late
    /// (the prediction then queues up behind the stream on a busy machine).
    #[arg(long)]
    pub no_shed: bool,
}

/// The JSON document of `live --headless --json`.
#[derive(Debug, Serialize)]
struct Summary<'a> {
    port: &'a str,
    recording: Option<String>,
    requested_duration_s: Option<f64>,
    wall_s: f64,
    /// `none`, `synthetic-library` or `scene`.
    prediction: &'static str,
    realizations: Option<usize>,
    /// Samples filled in (last depth held) for samples lost on the line.
    prediction_filled_samples: u64,
    /// Samples clamped to the prediction's depth range.
    prediction_clamped_samples: u64,
    /// What the load shedding did (`None` without prediction or with `--no-shed`).
    shedding: Option<ShedStatus>,
    /// Resident memory when the stream opened and at its end, MB, and the process's
    /// peak (VmHWM, including the start-up), from `/proc/self/status`.
    rss_mb_start: Option<f64>,
    rss_mb_end: Option<f64>,
    rss_mb_peak: Option<f64>,
    #[serde(flatten)]
    report: &'a LiveReport,
}

fn validate(args: &LiveArgs) -> anyhow::Result<()> {
    if let Some(d) = args.duration
        && !(d > 0.0 && d.is_finite())
    {
        bail!("--duration must be a positive number of seconds, found {d}");
    }
    if !(args.max_depth_um > 0.0 && args.max_depth_um.is_finite()) {
        bail!(
            "--max-depth-um must be positive, found {}",
            args.max_depth_um
        );
    }
    if !(args.sample_rate_hz >= 1.0 && args.sample_rate_hz <= 1e9) {
        bail!(
            "--sample-rate-hz must be in 1..=1e9 Hz, found {}",
            args.sample_rate_hz
        );
    }
    if args.realizations == Some(0) {
        bail!("--realizations must be at least 1");
    }
    if !args.headless && args.json {
        bail!("--json needs --headless");
    }
    for (flag, v) in [
        ("--reconnect-timeout", args.reconnect_timeout),
        ("--silence-s", args.silence_s),
    ] {
        if !(v >= 0.0 && v.is_finite() && v <= 1e6) {
            bail!("{flag} must be a number of seconds in 0..=1e6, found {v}");
        }
    }
    if let Some(path) = &args.record
        && path.exists()
        && !args.force
    {
        bail!(
            "--record {}: the file exists (a session in progress is never overwritten); \
             choose another name, or add --force to replace it",
            path.display()
        );
    }
    if !(args.lag_budget_ms > 0.0 && args.lag_budget_ms.is_finite()) {
        bail!(
            "--lag-budget-ms must be a positive number of ms, found {}",
            args.lag_budget_ms
        );
    }
    if args.min_realizations == 0 {
        bail!("--min-realizations must be at least 1");
    }
    Ok(())
}

/// The reader's settings from the arguments.
fn reader_options(args: &LiveArgs) -> ReaderOptions {
    ReaderOptions {
        silence: Duration::from_secs_f64(args.silence_s),
        reconnect: (args.reconnect_timeout > 0.0).then(|| ReconnectOptions {
            timeout: Duration::from_secs_f64(args.reconnect_timeout),
            ..ReconnectOptions::default()
        }),
        ..ReaderOptions::default()
    }
}

/// One line on stderr when the board goes away or comes back (headless).
fn print_link_change(msg: &LiveMessage, port: &str) {
    match msg {
        LiveMessage::Waiting { why } => {
            eprintln!("wormtouch: live: waiting for the board on {port} ({why})");
        }
        LiveMessage::Back { after, reopened } => match reopened {
            Some(path) => eprintln!(
                "wormtouch: live: the board is back after {:.1} s (reopened {path})",
                after.as_secs_f64()
            ),
            None => eprintln!(
                "wormtouch: live: the board is sending again after {:.1} s",
                after.as_secs_f64()
            ),
        },
        _ => {}
    }
}

fn prediction_setup(args: &LiveArgs, scene: &Scene) -> anyhow::Result<Option<PredictSetup>> {
    if args.no_predict {
        return Ok(None);
    }
    let library = if args.synthetic_library {
        Dimple::default().library(args.max_depth_um, 49)
    } else {
        super::library_with_progress(scene, args.max_depth_um, args.cache.dir())?.0
    };
    let library = Arc::new(library);
    // The fast settings (error budget, tabulated chain): see docs/channels.md.
    let mut options = PredictOptions {
        ensemble: wormtouch::channels::EnsembleOptions::fast(),
        ..PredictOptions::default()
    };
    options.ensemble.realizations = args.realizations;
    options.ensemble.max_depth_um = Some(args.max_depth_um);
    Ok(Some(PredictSetup {
        scene: scene.clone(),
        library,
        options,
    }))
}

/// Runs `wormtouch live`.
pub fn run(args: LiveArgs) -> anyhow::Result<ExitCode> {
    validate(&args)?;
    if !args.headless {
        wormtouch::tui::ensure_terminal()?;
    }
    let scene = match &args.scene.file {
        Some(path) => Scene::from_file(path)?,
        None => Scene::default(),
    };
    let rig: RigSettings = scene.rig.clone();
    let setup = prediction_setup(&args, &scene)?;
    let prediction = match (&setup, args.synthetic_library) {
        (None, _) => "none",
        (Some(_), true) => "synthetic-library",
        (Some(_), false) => "scene",
    };
    let mut stage = PredictStage::new(rig.clone(), setup);
    stage
        .prepare((1e9 / args.sample_rate_hz).round() as u64)
        .context("building the prediction")?;

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let mut stream = runtime.block_on(async {
        LiveStream::open(&args.port, args.baud, args.queue, reader_options(&args))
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
    let rss_mb_start = resident_set_mb();
    let shed_config = shed_config(&args);
    let options = LiveOptions {
        flush_every: Duration::from_millis(args.flush_ms.max(1)),
    };
    let (report, shedding) = if args.headless {
        let recorder_ref = recorder
            .as_deref_mut()
            .map(|r| r as &mut dyn SessionRecorder);
        // The prediction on its own thread: it never holds up the recording.
        let placeholder = PredictStage::new(rig.clone(), None);
        let mut threaded = spawn_stage(std::mem::replace(&mut stage, placeholder), &shed_config);
        let shed = threaded.shed_handle();
        let mut session = LiveSession::new(&mut threaded, recorder_ref, options);
        let stopping = Some(stream.stopper().subscribe());
        let report = run_session_observed(
            &mut session,
            &mut stream.rx,
            runtime.handle(),
            stopping,
            &mut |msg, _| print_link_change(msg, &args.port),
        );
        drop(session);
        if let Some(back) = threaded.into_inner() {
            stage = back;
        }
        (report, shed.map(|h| h.status()))
    } else {
        run_interactive(
            &args,
            &scene,
            &mut stage,
            recorder.as_deref_mut(),
            &mut stream,
            options,
            runtime.handle(),
        )?
    };
    let rss_mb_end = resident_set_mb();
    let _ = runtime.block_on(stream.task);
    runtime.shutdown_timeout(Duration::from_millis(100));

    let summary = Summary {
        port: &args.port,
        recording: args.record.as_ref().map(|p| p.display().to_string()),
        requested_duration_s: args.duration,
        wall_s: started.elapsed().as_secs_f64(),
        prediction,
        realizations: (prediction != "none")
            .then(|| args.realizations.unwrap_or(scene.channels.realizations)),
        prediction_filled_samples: stage.filled_samples,
        prediction_clamped_samples: stage.clamped_samples,
        shedding: shedding.filter(|_| prediction != "none"),
        rss_mb_start,
        rss_mb_end,
        rss_mb_peak: peak_resident_set_mb(),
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
    if let Some(err) = &report.stage_error {
        eprintln!("wormtouch: live: prediction stopped: {err}");
    }
    let end_code = match &report.end {
        Some(ReaderEnd::Finished { why, .. }) => {
            eprintln!("wormtouch: live: {why}: the board ended the session");
            ExitCode::SUCCESS
        }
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
    };
    // A recording that failed (a full disk) is a failed session, whatever the stream did:
    // what was flushed before the failure is in the file.
    Ok(if report.recording_error.is_some() {
        ExitCode::from(1)
    } else {
        end_code
    })
}

/// The load shedding `args` ask for (`None` with `--no-shed`).
fn shed_config(args: &LiveArgs) -> Option<ShedConfig> {
    (!args.no_shed).then(|| ShedConfig {
        budget_s: args.lag_budget_ms * 1e-3,
        floor_realizations: args.min_realizations,
        ..ShedConfig::default()
    })
}

/// The prediction on its own thread, shedding load when `shed` is given.
fn spawn_stage(stage: PredictStage, shed: &Option<ShedConfig>) -> ThreadedStage {
    match shed {
        Some(config) => ThreadedStage::spawn_shedding(stage, config.clone()),
        None => ThreadedStage::spawn(stage),
    }
}

/// The terminal view: the session runs on a scoped thread and feeds `tui::run_live`
/// through a bounded channel (`try_send`: a slow screen never holds up the recording);
/// quitting the view stops the reader, and the session then closes the recording.
fn run_interactive(
    args: &LiveArgs,
    scene: &Scene,
    stage: &mut PredictStage,
    recorder: Option<&mut (dyn SessionRecorder + Send + 'static)>,
    stream: &mut LiveStream,
    options: LiveOptions,
    runtime: &tokio::runtime::Handle,
) -> anyhow::Result<(LiveReport, Option<ShedStatus>)> {
    let shed_config = &shed_config(args);
    let (events, view_rx) = std::sync::mpsc::sync_channel::<LiveEvent>(4096);
    // Recording started and stopped from the view (its key): the session opens and
    // closes the files, so a stop closes the file cleanly between two blocks.
    let (record_tx, record_rx) = std::sync::mpsc::channel::<RecordRequest>();
    let mut recording_now = args.record.clone().filter(|_| recorder.is_some());
    if let Some(path) = &recording_now {
        let _ = events.try_send(LiveEvent::Recording {
            file: Some(path.display().to_string()),
            note: format!("recording to {}", path.display()),
        });
    }
    let view_tx = events.clone();
    stage.on_prediction = Some(Box::new(move |block, p, resting_pa| {
        let _ = view_tx.try_send(LiveEvent::Prediction {
            t0_s: block.t0_ns as f64 * 1e-9,
            dt_s: block.dt_ns as f64 * 1e-9,
            mean_pa: p.current_mean_pa.clone(),
            sd_pa: p.current_sd_pa.clone(),
            resting_pa,
        });
    }));
    // Scene edits in the view reach the predictor: prepared in the background, swapped in.
    let (scene_tx, scene_rx) = std::sync::mpsc::channel::<Scene>();
    let scene_changes = stage.library().is_some().then(|| {
        let status_tx = events.clone();
        let status: SceneSink = Arc::new(move |ev| match ev {
            StageEvent::SceneProgress { stage, fraction } => {
                let _ = status_tx.try_send(LiveEvent::SceneProgress { stage, fraction });
            }
            StageEvent::SceneApplied {
                what,
                from_t_s,
                library,
                neuron_angle_rad,
            } => {
                let _ = status_tx.try_send(LiveEvent::SceneApplied { what, from_t_s });
                // The profile panel follows the new scene's mechanics.
                let table = profile_from_library(&library, neuron_angle_rad);
                let _ = status_tx.try_send(LiveEvent::Profile(Arc::new(table)));
            }
            StageEvent::SceneFailed(why) => {
                let _ = status_tx.try_send(LiveEvent::SceneFailed(why));
            }
        });
        let synthetic = args
            .synthetic_library
            .then(|| stage.library().cloned())
            .flatten();
        let (max_depth_um, cache) = (args.max_depth_um, args.cache.dir.clone());
        let library: LibraryFn = Arc::new(move |scene, progress| {
            if let Some(lib) = &synthetic {
                return Ok(lib.clone()); // --synthetic-library: one library for every scene
            }
            scene_library(scene, max_depth_um, cache.as_deref(), progress)
        });
        SceneChanges::new(scene_rx, library, status)
    });
    let scene_tx = scene_changes.is_some().then_some(scene_tx);
    stage.scene_changes = scene_changes;
    if let Some(library) = stage.library() {
        // Once, before the stream: the profile panel reads it at each snapshot's depth.
        let table = profile_from_library(library, scene.neuron.angle_deg.to_radians());
        let _ = events.try_send(LiveEvent::Profile(Arc::new(table)));
        let snap_tx = events.clone();
        stage.on_snapshot = Some(Box::new(move |t_s, depth_um, channels| {
            let _ = snap_tx.try_send(LiveEvent::Snapshot(RecruitmentSnapshot {
                t_s,
                depth_um,
                channel_y_um: channels.iter().map(|c| c.y_um).collect(),
                open_fraction: channels.iter().map(|c| c.open_fraction as f32).collect(),
            }));
        }));
    }
    let stopper = stream.stopper();
    let stopping = Some(stopper.subscribe());
    let rx = &mut stream.rx;
    let mut files: Vec<String> = Vec::new();
    let name = format!("live {}", args.port);
    std::thread::scope(|s| {
        let stage_rig = stage.rig().clone();
        let files = &mut files;
        let session_thread = s.spawn(move || {
            let recorder = recorder.map(|r| r as &mut dyn SessionRecorder);
            let placeholder = PredictStage::new(stage.rig().clone(), None);
            let mut threaded = spawn_stage(std::mem::replace(stage, placeholder), shed_config);
            let shed = threaded.shed_handle();
            let shed_view = shed.clone();
            let mut session = LiveSession::new(&mut threaded, recorder, options);
            let mut last_stats = Instant::now();
            let rig = stage_rig;
            let report =
                run_session_observed(&mut session, rx, runtime, stopping, &mut |msg, session| {
                    while let Ok(RecordRequest::Toggle) = record_rx.try_recv() {
                        let event =
                            toggle_recording(session, &mut recording_now, args, &rig, files);
                        let _ = events.try_send(event);
                    }
                    forward(&events, msg);
                    if last_stats.elapsed() >= Duration::from_millis(250) {
                        last_stats = Instant::now();
                        let shed_now = shed_view.as_ref().map(ShedHandle::status);
                        let _ = events.try_send(LiveEvent::Stats(stats_lines(
                            &session.report(),
                            shed_now.as_ref(),
                        )));
                    }
                });
            drop(session);
            if let Some(back) = threaded.into_inner() {
                *stage = back;
            }
            (report, shed.map(|h| h.status()))
        });
        let shown = wormtouch::tui::run_live(
            &name,
            view_rx,
            scene.clone(),
            None,
            scene_tx,
            Some(record_tx),
        );
        let _ = stopper.send(true);
        let (report, shed_status) = session_thread
            .join()
            .map_err(|_| anyhow::anyhow!("the live session thread panicked"))?;
        shown?;
        Ok((report, shed_status))
    })
    .inspect(|_| {
        for f in &files {
            eprintln!("wormtouch: live: recorded from the view to {f}");
        }
    })
}

/// The view's recording key: stops the recording open now (its file closed cleanly), or
/// starts one into a new file named by the time in the current directory. Returns what
/// the view should show.
fn toggle_recording(
    session: &mut LiveSession<'_>,
    recording_now: &mut Option<PathBuf>,
    args: &LiveArgs,
    rig: &RigSettings,
    files: &mut Vec<String>,
) -> LiveEvent {
    if session.is_recording() {
        let error = session.stop_recording();
        let path = recording_now
            .take()
            .map_or_else(String::new, |p| p.display().to_string());
        let note = match error {
            Some(e) => format!("recording stopped: {e}"),
            None => format!("recording saved: {path}"),
        };
        return LiveEvent::Recording { file: None, note };
    }
    if session.ended() {
        return LiveEvent::Recording {
            file: None,
            note: "the stream has ended: nothing to record".into(),
        };
    }
    let path = timestamped_path(std::time::SystemTime::now());
    match open_recorder(&path, args, rig) {
        Ok(recorder) => {
            session.start_recording(recorder);
            let shown = path.display().to_string();
            files.push(shown.clone());
            *recording_now = Some(path);
            LiveEvent::Recording {
                note: format!("recording to {shown}"),
                file: Some(shown),
            }
        }
        Err(e) => LiveEvent::Recording {
            file: None,
            note: format!("cannot record: {e:#}"),
        },
    }
}

/// `wormtouch-live-YYYYMMDD-HHMMSS.mcap` (UTC) in the current directory, with `-2`, `-3`, …
/// added when that name is taken.
fn timestamped_path(now: std::time::SystemTime) -> PathBuf {
    let secs = now
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    let stem = format!(
        "wormtouch-live-{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    );
    let mut path = PathBuf::from(format!("{stem}.mcap"));
    let mut k = 2;
    while path.exists() {
        path = PathBuf::from(format!("{stem}-{k}.mcap"));
        k += 1;
    }
    path
}

/// The library of `scene` from the mechanics cache (solved there if missing), with
/// progress as (fraction, stage): the background half of a scene edit in the live view.
fn scene_library(
    scene: &Scene,
    max_depth_um: f64,
    cache: Option<&std::path::Path>,
    progress: &mut dyn FnMut(f64, &str),
) -> Result<Arc<wormtouch::mechanics::DeformationLibrary>, String> {
    use wormtouch::mechanics::{Control, Progress, cache::cache_dir, load_or_build};
    let dir = cache_dir(cache);
    let mut observer = |p: Progress| {
        let f = if p.stage == "indent" {
            (p.load / max_depth_um).clamp(0.0, 1.0)
        } else {
            0.0
        };
        progress(f, p.stage);
        Control::Continue
    };
    load_or_build(&scene.mechanics, max_depth_um, &dir, &mut observer)
        .map(|(lib, _)| Arc::new(lib))
        .map_err(|e| format!("mechanics: {e}"))
}

/// Turns a reader message into the view's events.
fn forward(events: &SyncSender<LiveEvent>, msg: &LiveMessage) {
    match msg {
        LiveMessage::Block { block, .. } => {
            for ch in &block.channels {
                let _ = events.try_send(LiveEvent::Samples {
                    kind: ch.kind,
                    t0_s: block.t0_ns as f64 * 1e-9,
                    dt_s: block.dt_ns as f64 * 1e-9,
                    values: ch.values.clone(),
                });
            }
        }
        LiveMessage::Marker(m) if m.code == packet::marker_code::SWEEP_START => {
            let _ = events.try_send(LiveEvent::SweepStart {
                sweep: u32::from(m.sweep),
                t_s: m.t_ns as f64 * 1e-9,
            });
        }
        LiveMessage::Waiting { why } => {
            let _ = events.try_send(LiveEvent::Link(Some(why.clone())));
        }
        LiveMessage::Back { .. } => {
            let _ = events.try_send(LiveEvent::Link(None));
        }
        LiveMessage::Ended { end, .. } => {
            let _ = events.try_send(LiveEvent::Ended(stream_end(end)));
        }
        _ => {}
    }
}

/// How a stream ended, for the view.
fn stream_end(end: &ReaderEnd) -> StreamEnd {
    match end {
        ReaderEnd::Finished { why, .. } => StreamEnd::Finished(why.clone()),
        ReaderEnd::PortLost { message } => StreamEnd::PortLost(message.clone()),
        ReaderEnd::Stopped => StreamEnd::Stopped,
        ReaderEnd::ConsumerGone => StreamEnd::Stopped,
    }
}

/// The samples line: received, lost, and the board's count when it sent one.
fn samples_text(st: &wormtouch::sources::serial::StreamStats) -> String {
    let lost = format!(
        "{} received, {} lost ({} packets in {} gaps)",
        st.samples, st.lost_samples, st.lost_packets, st.gaps
    );
    match st.samples_sent {
        Some(sent) => format!("{sent} sent by the board = {lost}"),
        None => lost,
    }
}

/// The status panel's line for the load shedding: what the prediction runs from now.
fn shedding_text(s: &ShedStatus) -> String {
    let now = if s.skipping {
        format!(
            "{} of {} realizations, skipping late blocks",
            s.realizations_now, s.realizations_full
        )
    } else if s.realizations_now < s.realizations_full {
        format!(
            "{} of {} realizations (machine busy)",
            s.realizations_now, s.realizations_full
        )
    } else {
        format!("all {} realizations", s.realizations_full)
    };
    format!(
        "{now}; {} blocks unpredicted, {} changes, budget {:.0} ms",
        s.unpredicted_blocks + s.queue_full_blocks,
        s.changes,
        s.lag_budget_ms
    )
}

/// The statistics panel's lines.
fn stats_lines(r: &LiveReport, shed: Option<&ShedStatus>) -> Vec<(String, String)> {
    let st = &r.stats.stream;
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2} ms"));
    let mut lines = vec![
        ("frames".into(), st.frame.frames.to_string()),
        ("samples".into(), st.samples.to_string()),
        ("lost".into(), st.lost_samples.to_string()),
        ("crc_errors".into(), st.frame.crc_errors.to_string()),
        ("malformed".into(), st.frame.malformed.to_string()),
        (
            "gaps".into(),
            format!("{} ({} lost)", st.gaps, st.lost_samples),
        ),
        ("resyncs".into(), st.frame.resyncs.to_string()),
        (
            "board".into(),
            match r.status {
                wormtouch::sources::live::LinkStatus::Waiting => "waiting for the board".into(),
                wormtouch::sources::live::LinkStatus::Streaming if r.outages > 0 => {
                    format!("streaming (away {}×, {:.1} s)", r.outages, r.waited_s)
                }
                wormtouch::sources::live::LinkStatus::Streaming => "streaming".into(),
            },
        ),
        (
            "dropped_samples".into(),
            r.stats.dropped_samples.to_string(),
        ),
        ("lag p50".into(), ms(r.lag.p50_ms)),
        ("lag p99".into(), ms(r.lag.p99_ms)),
        (
            "recording".into(),
            match &r.recording_error {
                Some(e) => format!("failed: {e}"),
                None => format!("{} samples", r.recorded_samples),
            },
        ),
    ];
    if let Some(s) = shed {
        lines.push(("prediction".into(), shedding_text(s)));
    }
    lines
}

fn print_human(s: &Summary<'_>) {
    let r = s.report;
    let st = &r.stats.stream;
    let end = match &r.end {
        Some(ReaderEnd::Finished { why, .. }) => why.clone(),
        Some(ReaderEnd::PortLost { .. }) => "serial port lost mid-session".into(),
        Some(ReaderEnd::Stopped) => "stopped".into(),
        Some(ReaderEnd::ConsumerGone) | None => "stopped".into(),
    };
    println!("port {}: {:.1} s, {end}", s.port, s.wall_s);
    println!("samples per channel: {}", samples_text(st));
    println!(
        "frames {}  crc errors {}  malformed {}  resyncs {}",
        st.frame.frames, st.frame.crc_errors, st.frame.malformed, st.frame.resyncs
    );
    println!("dropped samples (queue full) {}", r.stats.dropped_samples);
    if r.outages > 0 {
        println!(
            "board away {} time(s), {:.1} s in all; port reopened {} time(s); {} samples lost \
             ({} of them measured on this computer's clock after a board reboot)",
            r.outages, r.waited_s, r.reconnects, st.lost_samples, st.estimated_lost_samples
        );
    }
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3} ms"));
    println!(
        "prediction ({}) lag p50 {}  p99 {}  max {}",
        s.prediction,
        ms(r.lag.p50_ms),
        ms(r.lag.p99_ms),
        ms(r.lag.max_ms)
    );
    if let Some(shed) = &s.shedding {
        println!("load shedding: {}", shedding_text(shed));
    }
    if let (Some(a), Some(b)) = (s.rss_mb_start, s.rss_mb_end) {
        println!("resident memory {a:.1} MB at the start, {b:.1} MB at the end");
    }
    if let Some(path) = &s.recording {
        println!(
            "recorded {} samples in {} blocks, {} sweeps, {} gaps ({} samples) to {path}{}",
            r.recorded_samples,
            r.recorded_blocks,
            r.recorded_sweeps,
            r.recorded_gaps,
            r.recorded_gap_samples,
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
) -> anyhow::Result<Box<dyn SessionRecorder + Send>> {
    let mut info = SessionInfo::for_rig(rig);
    info.metadata.insert("source".into(), "serial".into());
    info.metadata.insert("port".into(), args.port.clone());
    info.metadata.insert(
        "recorder".into(),
        format!("wormtouch {} live", env!("CARGO_PKG_VERSION")),
    );
    if let Some(scene) = &args.scene.file {
        let text = std::fs::read_to_string(scene)
            .with_context(|| format!("reading scene {}", scene.display()))?;
        info.attachments
            .push(SessionAttachment::toml(SCENE_ATTACHMENT, &text));
    }
    Ok(Box::new(McapRecorder::create(path, &info)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_line_says_what_the_shedding_does() {
        let mut s = ShedStatus {
            realizations_now: 64,
            realizations_full: 64,
            lag_budget_ms: 50.0,
            ..ShedStatus::default()
        };
        assert_eq!(
            shedding_text(&s),
            "all 64 realizations; 0 blocks unpredicted, 0 changes, budget 50 ms"
        );
        s.realizations_now = 16;
        s.level = 2;
        s.changes = 1;
        s.unpredicted_blocks = 30;
        s.queue_full_blocks = 2;
        assert_eq!(
            shedding_text(&s),
            "16 of 64 realizations (machine busy); 32 blocks unpredicted, 1 changes, budget 50 ms"
        );
        s.skipping = true;
        assert!(shedding_text(&s).starts_with("16 of 64 realizations, skipping late blocks"));
        let lines = stats_lines(
            &LiveSession::new(
                &mut wormtouch::sources::live::NoStage,
                None,
                LiveOptions::default(),
            )
            .report(),
            Some(&s),
        );
        assert_eq!(lines.last().map(|l| l.0.as_str()), Some("prediction"));
    }
}
