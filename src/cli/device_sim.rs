//! `wormtouch device-sim`: plays a protocol as the rig's acquisition board would, over a
//! pseudo-terminal it creates or over a given serial port, at real-time pace.
//!
//! The board streams two channels, the piezo command and the photodiode, in volts at the
//! rig's gain (0.418 V/µm by default), as samples packets of `docs/serial-protocol.md`,
//! with sweep markers and a device-info packet about once a second. It can add Gaussian
//! noise to the photodiode, bursts of line noise between frames, and corrupt frames; what
//! it did is written to `--report FILE` (JSON) so tests can compare the reader's counters.

use std::io::Write;
use std::os::fd::{AsFd, OwnedFd};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;
use wormtouch::rig::RigSettings;
use wormtouch::sources::serial::{SimConfig, SimReport, Simulator};

mod waveform;

/// Arguments of `wormtouch device-sim`.
#[derive(Args, Debug)]
pub struct DeviceSimArgs {
    /// Protocol file (TOML) to play.
    #[arg(long)]
    pub protocol: PathBuf,
    /// Create a pseudo-terminal and stream on it; its path is printed on stdout.
    #[arg(long, conflicts_with = "port", required_unless_present = "port")]
    pub pty: bool,
    /// Stream on this serial port instead.
    #[arg(long)]
    pub port: Option<String>,
    /// Baud rate for `--port` (ignored by USB CDC boards and pseudo-terminals).
    #[arg(long, default_value_t = 921_600)]
    pub baud: u32,
    /// Gaussian noise added to the photodiode, V (standard deviation).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Probability per frame of a burst of line-noise bytes after it.
    #[arg(long, default_value_t = 0.0)]
    pub garbage: f64,
    /// Probability per frame of replacing one of its bytes (the frame is then lost).
    #[arg(long, default_value_t = 0.0)]
    pub corrupt: f64,
    /// Seed of noise and corruption.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Samples per channel in each samples packet.
    #[arg(long, default_value_t = 100)]
    pub samples_per_packet: usize,
    /// Keep streaming the resting command (0 V) this long after the protocol, s.
    #[arg(long, default_value_t = 1.0)]
    pub linger: f64,
    /// Stop after this long, s, and close the port abruptly (as an unplugged board).
    #[arg(long)]
    pub stop_after: Option<f64>,
    /// After the protocol, keep the port open (sending nothing) up to this long, s, or until
    /// the reader closes it.
    #[arg(long, default_value_t = 0.0)]
    pub hold_open: f64,
    /// With `--pty`: start at once instead of waiting for a reader to open the terminal.
    #[arg(long)]
    pub no_wait: bool,
    /// Device clock at the first sample, s (boards count from their boot).
    #[arg(long, default_value_t = 0.0)]
    pub clock_start: f64,
    /// With `--pty`: also make PATH a symbolic link to the terminal, and print it instead
    /// of the terminal's own path. It is removed when the board drops off and re-pointed at
    /// the new terminal when it comes back, as `/dev/serial/by-id/…` follows a re-plugged
    /// board.
    #[arg(long, requires = "pty", value_name = "PATH")]
    pub link: Option<PathBuf>,
    /// Drop off the line this long after the start, s: the port closes as in an unplug,
    /// and the protocol plays on unheard.
    #[arg(long, value_name = "S")]
    pub drop_at: Option<f64>,
    /// Come back this long after dropping off, s: a new pseudo-terminal (found through
    /// `--link`); the samples acquired while away are lost. Without it the board stays away.
    #[arg(long, requires = "drop_at", value_name = "S")]
    pub back_after: Option<f64>,
    /// Come back rebooted: the clock restarts at `--clock-start`, the sequence at 0, and
    /// the end-of-session count covers only what was sent since.
    #[arg(long, requires = "back_after")]
    pub reboot: bool,
    /// Write what was sent and corrupted to this file (JSON) when done.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Print the same report as one JSON document on stdout when done (the terminal's
    /// path then goes to stderr only).
    #[arg(long)]
    pub json: bool,
}

/// Most end-of-session packets sent: the simulator repeats the packet (each with its own
/// sequence number) until one leaves intact, as a board on a lossy line may.
const MAX_END_PACKETS: usize = 8;

/// After the end packet, how long the simulator waits at most for the reader to close the
/// pseudo-terminal before it closes it, s.
const END_GRACE_S: f64 = 2.0;

/// What `--report` holds.
#[derive(Debug, Serialize)]
struct Report<'a> {
    port: &'a str,
    protocol: String,
    sample_rate_hz: f64,
    sweeps: usize,
    /// Why streaming ended: `done`, `stop-after`, `reader-closed`, `signal`, `dropped`
    /// (dropped off the line for good).
    ended: &'static str,
    wall_s: f64,
    /// The drop off the line (`--drop-at`), when there was one.
    outage: Option<OutageReport>,
    #[serde(flatten)]
    sim: &'a SimReport,
}

/// What happened while the board was off the line.
#[derive(Debug, Clone, Default, Serialize)]
struct OutageReport {
    /// Stream time at which it dropped off, s.
    dropped_at_s: f64,
    /// Stream time at which it was heard again (a reader had the new terminal open), s.
    back_at_s: Option<f64>,
    /// Where it came back.
    back_on: Option<String>,
    /// Samples per channel acquired while away, never sent.
    lost_samples: u64,
    /// Samples per channel sent before it dropped off.
    samples_before: u64,
    /// Whether it came back rebooted.
    rebooted: bool,
}

/// Where the board stands with respect to `--drop-at`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Line {
    /// Not dropped yet (or never will).
    Up,
    /// Back on a new terminal, discarding what was acquired before this stream time.
    CatchingUp(Duration),
    /// Back and streaming (or no drop asked for).
    Done,
}

static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: nix::libc::c_int) {
    SIGNALLED.store(true, Ordering::SeqCst);
}

fn install_signal_handlers() -> anyhow::Result<()> {
    use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};
    let action = SigAction::new(
        SigHandler::Handler(on_signal),
        SaFlags::empty(),
        SigSet::empty(),
    );
    for sig in [Signal::SIGINT, Signal::SIGTERM] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe { sigaction(sig, &action) }.context("installing signal handler")?;
    }
    Ok(())
}

/// Where the frames go.
enum Sink {
    Pty {
        master: OwnedFd,
    },
    Port(Box<dyn serialport::SerialPort>),
    /// Off the line (dropped).
    Closed,
}

impl Sink {
    fn write_all(&mut self, mut bytes: &[u8]) -> std::io::Result<()> {
        match self {
            Sink::Pty { master } => {
                while !bytes.is_empty() {
                    match nix::unistd::write(master.as_fd(), bytes) {
                        Ok(n) => bytes = &bytes[n..],
                        Err(nix::errno::Errno::EINTR) => {}
                        Err(e) => return Err(e.into()),
                    }
                }
                Ok(())
            }
            Sink::Port(port) => port.write_all(bytes),
            Sink::Closed => Err(std::io::Error::new(
                std::io::ErrorKind::NotConnected,
                "off the line",
            )),
        }
    }

    /// Waits until what was written has left (a serial port); nothing for a pty.
    fn drain(&mut self) {
        if let Sink::Port(port) = self {
            let _ = port.flush();
        }
    }

    /// For a pty: whether no process has the terminal open (poll reports a hang-up).
    fn reader_absent(&self) -> bool {
        use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
        match self {
            Sink::Pty { master } => {
                let mut fds = [PollFd::new(master.as_fd(), PollFlags::POLLOUT)];
                poll(&mut fds, PollTimeout::ZERO).is_ok()
                    && fds[0]
                        .revents()
                        .is_some_and(|r| r.contains(PollFlags::POLLHUP))
            }
            Sink::Port(_) | Sink::Closed => false,
        }
    }
}

/// Points `link` at `target` (replacing what was there in one rename).
fn relink(link: &std::path::Path, target: &str) -> anyhow::Result<()> {
    let tmp = link.with_extension(format!("link-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp)
        .with_context(|| format!("linking {} to {target}", tmp.display()))?;
    std::fs::rename(&tmp, link).with_context(|| format!("linking {}", link.display()))
}

fn open_pty() -> anyhow::Result<(OwnedFd, String)> {
    use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
    let pty = nix::pty::openpty(None, None).context("creating a pseudo-terminal")?;
    let path = nix::unistd::ttyname(pty.slave.as_fd())
        .context("naming the pseudo-terminal")?
        .to_string_lossy()
        .into_owned();
    let mut termios = tcgetattr(pty.slave.as_fd()).context("reading terminal settings")?;
    cfmakeraw(&mut termios);
    tcsetattr(pty.slave.as_fd(), SetArg::TCSANOW, &termios).context("setting the terminal raw")?;
    // The slave end is the reader's; closing ours lets poll tell when a reader opens it.
    drop(pty.slave);
    Ok((pty.master, path))
}

/// Runs `wormtouch device-sim`.
pub fn run(args: DeviceSimArgs) -> anyhow::Result<ExitCode> {
    let rig = RigSettings::default();
    let plan = waveform::load(&args.protocol, &rig)?;
    let dt_ns = (1e9 / plan.sample_rate_hz).round();
    if !(1.0..=f64::from(u32::MAX)).contains(&dt_ns) {
        bail!(
            "{}: sample_rate_hz {} gives no usable sample interval",
            args.protocol.display(),
            plan.sample_rate_hz
        );
    }
    if !(args.clock_start >= 0.0 && args.clock_start.is_finite()) {
        bail!(
            "--clock-start must be a non-negative number of seconds, found {}",
            args.clock_start
        );
    }
    if !(args.linger >= 0.0 && args.linger.is_finite()) {
        bail!(
            "--linger must be a non-negative number of seconds, found {}",
            args.linger
        );
    }
    let mut sim = Simulator::new(SimConfig {
        dt_ns: dt_ns as u32,
        samples_per_packet: args.samples_per_packet,
        corrupt_rate: args.corrupt,
        garbage_rate: args.garbage,
        noise_v: args.noise,
        seed: args.seed,
        info_every: (plan.sample_rate_hz / args.samples_per_packet.max(1) as f64).ceil() as u32,
        clock_start_ns: (args.clock_start * 1e9) as u64,
        ..SimConfig::default()
    })?;
    install_signal_handlers()?;

    let (mut sink, port_name) = if let Some(path) = &args.port {
        let port = serialport::new(path, args.baud)
            .open()
            .with_context(|| format!("opening serial port {path} at {} baud", args.baud))?;
        (Sink::Port(port), path.clone())
    } else {
        let (master, path) = open_pty()?;
        match &args.link {
            Some(link) => {
                relink(link, &path)?;
                (Sink::Pty { master }, link.display().to_string())
            }
            None => (Sink::Pty { master }, path),
        }
    };
    for (flag, v) in [
        ("--drop-at", args.drop_at),
        ("--back-after", args.back_after),
    ] {
        if let Some(v) = v
            && !(v >= 0.0 && v.is_finite())
        {
            bail!("{flag} must be a non-negative number of seconds, found {v}");
        }
    }
    let drop_at = args.drop_at.map(Duration::from_secs_f64);
    let back_after = args.back_after.map(Duration::from_secs_f64);
    let mut line = if drop_at.is_some() {
        Line::Up
    } else {
        Line::Done
    };
    let mut outage: Option<OutageReport> = None;
    // Samples of the simulator's account already either written or discarded.
    let mut accounted = 0u64;
    if !args.json {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{port_name}")?;
        out.flush()?;
    }
    eprintln!(
        "device-sim: {} sweep(s) at {} Hz on {port_name}",
        plan.sweeps.len(),
        plan.sample_rate_hz
    );

    if args.pty && !args.no_wait {
        while sink.reader_absent() {
            if SIGNALLED.load(Ordering::SeqCst) {
                return Ok(ExitCode::SUCCESS);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        // Give the reader time to put the terminal in raw mode, as a board boots.
        std::thread::sleep(Duration::from_millis(100));
    }

    let started = Instant::now();
    let stop_after = args.stop_after.map(Duration::from_secs_f64);
    // Stream time of a sample: its device time less this (moved when the board reboots).
    let clock0 = std::cell::Cell::new(i128::from(sim.device_time_ns()));
    let mut ended = "done";
    let mut buf = Vec::new();
    let spp = args.samples_per_packet;
    // What has left the board: the simulator's account as of the last completed write
    // (bytes still in the buffer when streaming stops were never sent).
    let mut sent = SimReport::default();
    let mut send =
        |sim: &mut Simulator, buf: &mut Vec<u8>| -> anyhow::Result<Option<&'static str>> {
            if buf.is_empty() {
                return Ok(None);
            }
            // Pace: bytes leave when the last sample in them has been acquired.
            let due_ns = i128::from(sim.device_time_ns()) - clock0.get();
            let due = Duration::from_nanos(u64::try_from(due_ns.max(0)).unwrap_or(u64::MAX));
            if let Some(limit) = stop_after
                && due > limit
            {
                return Ok(Some("stop-after"));
            }
            if line == Line::Up && drop_at.is_some_and(|d| due > d) {
                // Off the line: the port closes; the protocol plays on unheard.
                let samples_before = accounted;
                sink = Sink::Closed;
                if let Some(link) = &args.link {
                    let _ = std::fs::remove_file(link);
                }
                let mut report = OutageReport {
                    dropped_at_s: started.elapsed().as_secs_f64(),
                    samples_before,
                    rebooted: args.reboot,
                    ..OutageReport::default()
                };
                eprintln!(
                    "device-sim: dropped off the line at {:.2} s",
                    report.dropped_at_s
                );
                let Some(back) = back_after else {
                    outage = Some(report);
                    return Ok(Some("dropped"));
                };
                let away = Instant::now();
                while away.elapsed() < back {
                    if SIGNALLED.load(Ordering::SeqCst) {
                        outage = Some(report);
                        return Ok(Some("signal"));
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                let (master, path) = open_pty()?;
                if let Some(link) = &args.link {
                    relink(link, &path)?;
                }
                sink = Sink::Pty { master };
                eprintln!("device-sim: back on {path}");
                let waiting = Instant::now();
                while !args.no_wait && sink.reader_absent() {
                    if SIGNALLED.load(Ordering::SeqCst) {
                        outage = Some(report);
                        return Ok(Some("signal"));
                    }
                    if waiting.elapsed() > Duration::from_secs(60) {
                        outage = Some(report);
                        return Ok(Some("reader-closed"));
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                std::thread::sleep(Duration::from_millis(100));
                report.back_on = Some(path);
                outage = Some(report);
                line = Line::CatchingUp(started.elapsed());
            }
            if let Line::CatchingUp(until) = line {
                if due < until {
                    // Acquired while away: never heard.
                    if let Some(o) = outage.as_mut() {
                        o.lost_samples += sim.report().samples_sent - accounted;
                    }
                    accounted = sim.report().samples_sent;
                    buf.clear();
                    return Ok(None);
                }
                if let Some(o) = outage.as_mut() {
                    o.back_at_s = Some(due.as_secs_f64());
                    o.lost_samples += sim.report().samples_sent - accounted;
                }
                accounted = sim.report().samples_sent;
                buf.clear();
                line = Line::Done;
                if args.reboot {
                    // It comes back rebooted: a new clock from here on.
                    sim.reboot();
                    clock0.set(i128::from(sim.device_time_ns()) - due_ns);
                }
                return Ok(None);
            }
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
            if SIGNALLED.load(Ordering::SeqCst) {
                return Ok(Some("signal"));
            }
            if args.pty && sink.reader_absent() {
                return Ok(Some("reader-closed"));
            }
            if let Err(e) = sink.write_all(buf) {
                if args.pty {
                    return Ok(Some("reader-closed"));
                }
                return Err(e).context(format!("writing to {port_name}"));
            }
            buf.clear();
            sent = sim.report().clone();
            accounted = sent.samples_sent;
            Ok(None)
        };

    'play: {
        sim.start(&mut buf);
        let dt = dt_ns as u64;
        for (k, sweep) in plan.sweeps.iter().enumerate() {
            // Rest at 0 V until the sweep is due (sweeps never overlap).
            let now_ns =
                u64::try_from(i128::from(sim.device_time_ns()) - clock0.get()).unwrap_or(0);
            let due_ns = (sweep.t0_s * 1e9).round() as u64;
            let rest = (due_ns.saturating_sub(now_ns) / dt) as usize;
            if let Some(why) = play_rest(&mut sim, rest, spp, &mut buf, &mut send)? {
                ended = why;
                break 'play;
            }
            sim.sweep_start(k as u16, &mut buf);
            for (cmd, pd) in sweep
                .command_v
                .chunks(spp)
                .zip(sweep.photodiode_v.chunks(spp))
            {
                sim.push_samples(cmd, pd, &mut buf);
                if let Some(why) = send(&mut sim, &mut buf)? {
                    ended = why;
                    break 'play;
                }
            }
            sim.sweep_end(k as u16, &mut buf);
        }
        let linger = (args.linger * plan.sample_rate_hz).round() as usize;
        if let Some(why) = play_rest(&mut sim, linger, spp, &mut buf, &mut send)? {
            ended = why;
            break 'play;
        }
        sim.flush_samples(&mut buf);
        if let Some(why) = send(&mut sim, &mut buf)? {
            ended = why;
            break 'play;
        }
        // The protocol is over: say so, with the count of samples sent.
        for _ in 0..MAX_END_PACKETS {
            let intact = sim.end_session(&mut buf);
            if let Some(why) = send(&mut sim, &mut buf)? {
                ended = why;
                break 'play;
            }
            if intact {
                break;
            }
        }
    }
    if ended == "done" {
        // Let the reader take the end packet before the port closes: a pseudo-terminal
        // discards what is still unread when its master closes (a reader that got the
        // end packet closes its end, which ends this wait), a serial port drains.
        sink.drain();
        let hold = Instant::now();
        let hold_s = args.hold_open.max(END_GRACE_S);
        while hold.elapsed().as_secs_f64() < hold_s
            && !SIGNALLED.load(Ordering::SeqCst)
            && !(args.pty && sink.reader_absent())
        {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    let report = Report {
        port: &port_name,
        protocol: args.protocol.display().to_string(),
        sample_rate_hz: plan.sample_rate_hz,
        sweeps: plan.sweeps.len(),
        ended,
        wall_s: started.elapsed().as_secs_f64(),
        outage,
        sim: &sent,
    };
    eprintln!(
        "device-sim: {ended}: sent {} samples per channel in {} frames ({} samples in {} \
         corrupted frames), {} line-noise bursts",
        report.sim.samples_sent,
        report.sim.frames_sent,
        report.sim.corrupted_samples,
        report.sim.corrupted_frames,
        report.sim.garbage_bursts
    );
    if let Some(path) = &args.report {
        let text = serde_json::to_string_pretty(&report)?;
        std::fs::write(path, text + "\n")
            .with_context(|| format!("writing report {}", path.display()))?;
    }
    if args.json {
        super::print_json(&report)?;
    }
    drop(sink);
    if let Some(link) = &args.link {
        let _ = std::fs::remove_file(link);
    }
    Ok(ExitCode::SUCCESS)
}

type SendFn<'a> =
    dyn FnMut(&mut Simulator, &mut Vec<u8>) -> anyhow::Result<Option<&'static str>> + 'a;

/// Streams `samples` samples of the resting command (0 V) in packets of `spp`.
fn play_rest(
    sim: &mut Simulator,
    samples: usize,
    spp: usize,
    buf: &mut Vec<u8>,
    send: &mut SendFn<'_>,
) -> anyhow::Result<Option<&'static str>> {
    let zeros = vec![0.0; spp.max(1)];
    let mut left = samples;
    while left > 0 {
        let n = left.min(zeros.len());
        sim.push_samples(&zeros[..n], &zeros[..n], buf);
        left -= n;
        if let Some(why) = send(sim, buf)? {
            return Ok(Some(why));
        }
    }
    Ok(None)
}
