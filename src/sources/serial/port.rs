//! The thin tokio layer: open a serial port (or pseudo-terminal) and read it without
//! blocking, then run the [`StreamDecoder`] over any `AsyncRead` and publish what it
//! decodes on a bounded channel.
//!
//! `serialport` opens and configures the port (raw mode, baud rate, exclusive access;
//! default features are off, so no libudev is needed: a path is enough). Its file
//! descriptor is then switched to non-blocking and driven by tokio's reactor
//! ([`tokio::io::unix::AsyncFd`]), so no thread blocks in `read`.

use std::collections::VecDeque;
use std::io;
use std::os::fd::{AsRawFd, BorrowedFd};
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use serde::Serialize;
use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, AsyncReadExt, ReadBuf};
use tokio::sync::{mpsc, watch};

use super::packet::{DeviceInfoPacket, MarkerPacket, end_reason};
use super::stream::{SampleBlock, StreamDecoder, StreamEvent, StreamStats};

/// Why a port could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// `serialport` refused to open or configure it.
    #[error("cannot open serial port {path} at {baud} baud: {source}")]
    Open {
        /// The path.
        path: String,
        /// The baud rate asked for.
        baud: u32,
        /// The cause.
        source: serialport::Error,
    },
    /// The descriptor could not be made non-blocking or registered with tokio.
    #[error("cannot set up serial port {path} for non-blocking reads: {source}")]
    Setup {
        /// The path.
        path: String,
        /// The cause.
        source: io::Error,
    },
}

/// An open serial port as a tokio `AsyncRead`.
pub struct SerialPortReader {
    fd: AsyncFd<serialport::TTYPort>,
}

impl std::fmt::Debug for SerialPortReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialPortReader")
            .field("fd", &self.fd.get_ref().as_raw_fd())
            .finish()
    }
}

impl SerialPortReader {
    /// Opens `path` at `baud` (ignored by pseudo-terminals and USB CDC boards) in raw mode.
    /// Must be called inside a tokio runtime.
    pub fn open(path: &str, baud: u32) -> Result<SerialPortReader, PortError> {
        let port = serialport::new(path, baud)
            .timeout(Duration::from_millis(100))
            .open_native()
            .map_err(|source| PortError::Open {
                path: path.to_string(),
                baud,
                source,
            })?;
        let setup = |source: io::Error| PortError::Setup {
            path: path.to_string(),
            source,
        };
        // SAFETY: the descriptor belongs to `port`, which outlives this borrow.
        let fd = unsafe { BorrowedFd::borrow_raw(port.as_raw_fd()) };
        let flags =
            nix::fcntl::fcntl(fd, nix::fcntl::FcntlArg::F_GETFL).map_err(|e| setup(e.into()))?;
        let flags = nix::fcntl::OFlag::from_bits_truncate(flags) | nix::fcntl::OFlag::O_NONBLOCK;
        nix::fcntl::fcntl(fd, nix::fcntl::FcntlArg::F_SETFL(flags)).map_err(|e| setup(e.into()))?;
        // SAFETY: `TTYPort` owns its descriptor, keeps it open until it is dropped, and
        // `as_raw_fd` always returns that descriptor; the `AsyncFd` owns the port.
        let fd = unsafe { AsyncFd::register(port) }.map_err(|e| setup(e.into_parts().1))?;
        Ok(SerialPortReader { fd })
    }
}

impl AsyncRead for SerialPortReader {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        loop {
            let mut guard = match this.fd.poll_read_ready(cx) {
                Poll::Ready(Ok(guard)) => guard,
                Poll::Ready(Err(e)) => return Poll::Ready(Err(e)),
                Poll::Pending => return Poll::Pending,
            };
            let unfilled = buf.initialize_unfilled();
            let result = guard.try_io(|inner| {
                // SAFETY: the descriptor belongs to the port held by `inner`.
                let fd = unsafe { BorrowedFd::borrow_raw(inner.get_ref().as_raw_fd()) };
                nix::unistd::read(fd, unfilled).map_err(io::Error::from)
            });
            match result {
                Ok(Ok(n)) => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                Ok(Err(e)) if e.kind() == io::ErrorKind::Interrupted => continue,
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
        }
    }
}

/// Why the reader stopped.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "reason", rename_all = "kebab-case")]
pub enum ReaderEnd {
    /// Asked to stop (duration reached, SIGINT, quit).
    Stopped,
    /// The board sent its end-of-session packet: the protocol finished normally.
    Finished {
        /// Device time just after the board's last sample, ns.
        device_time_ns: u64,
        /// Samples per channel the board says it sent.
        samples_sent: u64,
        /// Why the board ended: `protocol finished` or `stopped on the board`.
        why: String,
    },
    /// The port reported end of file or an I/O error: unplugged, or the device closed it.
    PortLost {
        /// What the operating system said.
        message: String,
    },
    /// Every receiver of the channel was dropped.
    ConsumerGone,
}

/// What the reader publishes on its channel.
#[derive(Debug, Clone)]
pub enum LiveMessage {
    /// Samples, with the instant the bytes that completed them were read.
    Block {
        /// The samples (device-time stamped).
        block: Arc<SampleBlock>,
        /// When the read that completed the frame returned.
        arrived: Instant,
    },
    /// A marker from the device.
    Marker(MarkerPacket),
    /// Device information.
    DeviceInfo(DeviceInfoPacket),
    /// A snapshot of the statistics (about every `stats_every`).
    Stats(ReaderStats),
    /// The board is gone (the port vanished) or silent: the session stays open and the
    /// reader waits for it ([`ReaderOptions::reconnect`]).
    Waiting {
        /// What happened: `serial port lost: …` or `no data for 1.0 s`.
        why: String,
    },
    /// The board is back: bytes again, on the same open port or on the port reopened.
    Back {
        /// How long it was away (from the last byte, or from the loss of the port).
        after: Duration,
        /// The port reopened (`None`: the same open port started sending again).
        reopened: Option<String>,
    },
    /// The last message: why the reader stopped, and the final statistics.
    Ended {
        /// Why.
        end: ReaderEnd,
        /// Final statistics.
        stats: ReaderStats,
    },
}

/// The reader's counters: the stream's plus what the channel could not take.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ReaderStats {
    /// Stream counters.
    #[serde(flatten)]
    pub stream: StreamStats,
    /// Sample blocks dropped because the channel was full (a consumer too slow).
    pub dropped_blocks: u64,
    /// Samples per channel in those blocks.
    pub dropped_samples: u64,
    /// Markers or device-info messages dropped (more than [`MAX_PENDING_MESSAGES`] waiting).
    pub dropped_messages: u64,
}

/// Settings of [`read_stream`].
#[derive(Debug, Clone)]
pub struct ReaderOptions {
    /// Bytes per read.
    pub read_buffer: usize,
    /// Interval between [`LiveMessage::Stats`] snapshots.
    pub stats_every: Duration,
    /// A board that sends nothing this long is reported as waited for
    /// ([`LiveMessage::Waiting`]; it streams continuously, rest included). Zero: never.
    pub silence: Duration,
    /// What to do when the port vanishes; `None`: the stream ends
    /// ([`ReaderEnd::PortLost`]).
    pub reconnect: Option<ReconnectOptions>,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        ReaderOptions {
            read_buffer: 4096,
            stats_every: Duration::from_millis(200),
            silence: Duration::from_secs(1),
            reconnect: None,
        }
    }
}

/// Reopening a port that vanished (a board unplugged or reset).
#[derive(Debug, Clone, PartialEq)]
pub struct ReconnectOptions {
    /// Longest wait for it to come back; then the stream ends with
    /// [`ReaderEnd::PortLost`].
    pub timeout: Duration,
    /// Time between attempts to reopen it.
    pub retry_every: Duration,
}

impl Default for ReconnectOptions {
    fn default() -> Self {
        ReconnectOptions {
            timeout: Duration::from_secs(180),
            retry_every: Duration::from_millis(100),
        }
    }
}

/// Most markers and device-info messages held back while the channel is full.
pub const MAX_PENDING_MESSAGES: usize = 64;

/// The consumer dropped its receiver.
struct Closed;

/// Sends `msg` without waiting. Markers and device info that find the channel full wait in
/// `pending` (bounded; the oldest is dropped and counted beyond [`MAX_PENDING_MESSAGES`]);
/// a sample block that finds the channel full, or markers still pending (order is kept), is
/// dropped and counted.
fn publish(
    tx: &mpsc::Sender<LiveMessage>,
    pending: &mut VecDeque<LiveMessage>,
    msg: LiveMessage,
    stats: &mut ReaderStats,
) -> Result<(), Closed> {
    while let Some(front) = pending.pop_front() {
        match tx.try_send(front) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(front)) => {
                pending.push_front(front);
                break;
            }
            Err(mpsc::error::TrySendError::Closed(_)) => return Err(Closed),
        }
    }
    if let LiveMessage::Block { block, .. } = &msg {
        let samples = block.len() as u64;
        if !pending.is_empty() {
            stats.dropped_blocks += 1;
            stats.dropped_samples += samples;
            return Ok(());
        }
        return match tx.try_send(msg) {
            Ok(()) => Ok(()),
            Err(mpsc::error::TrySendError::Full(_)) => {
                stats.dropped_blocks += 1;
                stats.dropped_samples += samples;
                Ok(())
            }
            Err(mpsc::error::TrySendError::Closed(_)) => Err(Closed),
        };
    }
    if pending.is_empty() {
        match tx.try_send(msg) {
            Ok(()) => return Ok(()),
            Err(mpsc::error::TrySendError::Full(msg)) => pending.push_back(msg),
            Err(mpsc::error::TrySendError::Closed(_)) => return Err(Closed),
        }
    } else {
        pending.push_back(msg);
    }
    if pending.len() > MAX_PENDING_MESSAGES {
        pending.pop_front();
        stats.dropped_messages += 1;
    }
    Ok(())
}

/// Reads `source` until it ends, fails, or `stop` turns true; decodes it and publishes the
/// events on `tx`. It never waits on a slow consumer, so the port's buffer never
/// overflows: sample blocks that do not fit in the channel are dropped and counted;
/// markers and device info wait in a small bounded queue; only the final
/// [`LiveMessage::Ended`] (after the port is done) waits for room.
/// Returns the reason it stopped and the final statistics (also sent as `Ended`).
pub async fn read_stream<R: AsyncRead + Unpin>(
    source: R,
    tx: mpsc::Sender<LiveMessage>,
    stop: watch::Receiver<bool>,
    options: ReaderOptions,
) -> (ReaderEnd, ReaderStats) {
    let no_reopen: Option<Reopen<R>> = None;
    read_stream_reopening(source, no_reopen, tx, stop, options).await
}

/// A way to reopen a vanished source: the new source and what was opened, or why not.
pub type Reopen<R> = fn() -> Result<(R, String), String>;

/// [`read_stream`], and when the source ends or fails and `reopen` is given with
/// [`ReaderOptions::reconnect`] set, the stream stays open: the reader says
/// [`LiveMessage::Waiting`], calls `reopen` (the new source and what it opened) every
/// `retry_every` until it succeeds, then says [`LiveMessage::Back`] and decodes on: the
/// sequence and the clock are followed across the break, so what the board sent meanwhile
/// is a counted gap. Past `timeout` it ends with [`ReaderEnd::PortLost`]. A silence of
/// [`ReaderOptions::silence`] is reported the same way, without reopening.
pub async fn read_stream_reopening<R, F>(
    source: R,
    mut reopen: Option<F>,
    tx: mpsc::Sender<LiveMessage>,
    mut stop: watch::Receiver<bool>,
    options: ReaderOptions,
) -> (ReaderEnd, ReaderStats)
where
    R: AsyncRead + Unpin,
    F: FnMut() -> Result<(R, String), String>,
{
    let mut source = Some(source);
    let mut decoder = StreamDecoder::new();
    let mut buf = vec![0u8; options.read_buffer.max(64)];
    let mut events = Vec::new();
    let mut stats = ReaderStats::default();
    let mut last_stats = Instant::now();
    let mut pending = VecDeque::new();
    let mut last_byte = Instant::now();
    // Since when the board is waited for (silent or gone).
    let mut waiting: Option<Instant> = None;
    let silence = options.silence;
    let end = 'read: loop {
        if *stop.borrow() {
            break ReaderEnd::Stopped;
        }
        let Some(port) = source.as_mut() else {
            break ReaderEnd::PortLost {
                message: "no port".into(),
            };
        };
        let read = tokio::select! {
            read = port.read(&mut buf) => match read {
                Ok(0) => Err("end of file (the device closed the port)".to_string()),
                Ok(n) => Ok(n),
                Err(e) => Err(e.to_string()),
            },
            changed = stop.changed() => {
                if changed.is_err() || *stop.borrow() {
                    break ReaderEnd::Stopped;
                }
                continue;
            }
            () = tokio::time::sleep_until((last_byte + silence).into()),
                if waiting.is_none() && !silence.is_zero() =>
            {
                waiting = Some(last_byte);
                let why = format!("no data for {:.1} s", silence.as_secs_f64());
                if let Err(Closed) = publish(&tx, &mut pending, LiveMessage::Waiting { why }, &mut stats) {
                    break ReaderEnd::ConsumerGone;
                }
                continue;
            }
        };
        let n = match read {
            Ok(n) => n,
            Err(message) => {
                let (Some(reopen), Some(policy)) = (reopen.as_mut(), options.reconnect.as_ref())
                else {
                    break ReaderEnd::PortLost { message };
                };
                if policy.timeout.is_zero() {
                    break ReaderEnd::PortLost { message };
                }
                // Close it first: the port is opened for exclusive access.
                source = None;
                let since = *waiting.get_or_insert_with(Instant::now);
                let lost_at = Instant::now();
                let why = format!("serial port lost: {message}");
                if let Err(Closed) =
                    publish(&tx, &mut pending, LiveMessage::Waiting { why }, &mut stats)
                {
                    break ReaderEnd::ConsumerGone;
                }
                loop {
                    if lost_at.elapsed() >= policy.timeout {
                        break 'read ReaderEnd::PortLost {
                            message: format!(
                                "{message}; the board did not come back within {} s",
                                (policy.timeout.as_secs_f64() * 1e3).round() / 1e3
                            ),
                        };
                    }
                    if tx.is_closed() {
                        break 'read ReaderEnd::ConsumerGone;
                    }
                    tokio::select! {
                        () = tokio::time::sleep(policy.retry_every) => {}
                        changed = stop.changed() => {
                            if changed.is_err() || *stop.borrow() {
                                break 'read ReaderEnd::Stopped;
                            }
                        }
                    }
                    if let Ok((port, what)) = reopen() {
                        source = Some(port);
                        decoder.restart();
                        waiting = None;
                        last_byte = Instant::now();
                        let back = LiveMessage::Back {
                            after: since.elapsed(),
                            reopened: Some(what),
                        };
                        if let Err(Closed) = publish(&tx, &mut pending, back, &mut stats) {
                            break 'read ReaderEnd::ConsumerGone;
                        }
                        break;
                    }
                }
                continue;
            }
        };
        let arrived = Instant::now();
        last_byte = arrived;
        if let Some(since) = waiting.take() {
            let back = LiveMessage::Back {
                after: since.elapsed(),
                reopened: None,
            };
            if let Err(Closed) = publish(&tx, &mut pending, back, &mut stats) {
                break ReaderEnd::ConsumerGone;
            }
        }
        decoder.feed_at(&buf[..n], arrived, &mut events);
        let mut finished = None;
        for event in events.drain(..) {
            let msg = match event {
                StreamEvent::Samples(block) => LiveMessage::Block {
                    block: Arc::new(block),
                    arrived,
                },
                StreamEvent::Marker(m) => LiveMessage::Marker(m),
                StreamEvent::DeviceInfo(d) => LiveMessage::DeviceInfo(d),
                StreamEvent::End(e) => {
                    // The board's last packet: whatever follows it is not this session.
                    finished = Some(ReaderEnd::Finished {
                        device_time_ns: e.t_ns,
                        samples_sent: e.samples_sent,
                        why: match e.reason {
                            end_reason::STOPPED_ON_BOARD => "stopped on the board".into(),
                            _ => "protocol finished".into(),
                        },
                    });
                    break;
                }
            };
            if let Err(Closed) = publish(&tx, &mut pending, msg, &mut stats) {
                break 'read ReaderEnd::ConsumerGone;
            }
        }
        if let Some(end) = finished {
            events.clear();
            break 'read end;
        }
        if last_stats.elapsed() >= options.stats_every {
            last_stats = Instant::now();
            stats.stream = decoder.stats();
            // A snapshot is advisory: skip it when the channel is full.
            let _ = tx.try_send(LiveMessage::Stats(stats.clone()));
        }
    };
    drop(source);
    stats.stream = decoder.stats();
    // The reader is done: now it may wait for room.
    for msg in pending.drain(..) {
        if tx.send(msg).await.is_err() {
            break;
        }
    }
    let _ = tx
        .send(LiveMessage::Ended {
            end: end.clone(),
            stats: stats.clone(),
        })
        .await;
    (end, stats)
}

/// A running reader: the receiving end of its channel, a stop switch and its task.
///
/// What a live view consumes: `rx` yields [`LiveMessage`]s in stream order, ending with
/// [`LiveMessage::Ended`]; [`LiveStream::stop`] asks the reader to finish.
#[derive(Debug)]
pub struct LiveStream {
    /// Decoded blocks, markers, device info and statistics, in order.
    pub rx: mpsc::Receiver<LiveMessage>,
    /// The reader task; yields why it stopped and the final statistics.
    pub task: tokio::task::JoinHandle<(ReaderEnd, ReaderStats)>,
    stop: watch::Sender<bool>,
}

impl LiveStream {
    /// Opens the serial port at `path` and starts reading it on the current tokio runtime;
    /// the channel holds up to `capacity` messages.
    ///
    /// With [`ReaderOptions::reconnect`], a port that vanishes is reopened when it comes
    /// back: the same path, or else the port of the same USB serial number where the
    /// system names one (`/sys/class/tty`, see [`super::usb`]).
    pub fn open(
        path: &str,
        baud: u32,
        capacity: usize,
        options: ReaderOptions,
    ) -> Result<LiveStream, PortError> {
        let reader = SerialPortReader::open(path, baud)?;
        let serial = super::usb::usb_serial_number(
            std::path::Path::new(path),
            std::path::Path::new(super::usb::SYS_ROOT),
        );
        let path = path.to_string();
        let reopen = move || -> Result<(SerialPortReader, String), String> {
            match SerialPortReader::open(&path, baud) {
                Ok(r) => Ok((r, path.clone())),
                Err(e) => {
                    let by_serial = serial.as_deref().and_then(|s| {
                        super::usb::find_by_usb_serial(
                            s,
                            std::path::Path::new(super::usb::SYS_ROOT),
                            std::path::Path::new("/dev"),
                        )
                    });
                    let Some(other) = by_serial else {
                        return Err(e.to_string());
                    };
                    let other = other.display().to_string();
                    SerialPortReader::open(&other, baud)
                        .map(|r| (r, other))
                        .map_err(|e| e.to_string())
                }
            }
        };
        let (tx, rx) = mpsc::channel(capacity.max(1));
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(read_stream_reopening(
            reader,
            Some(reopen),
            tx,
            stop_rx,
            options,
        ));
        Ok(LiveStream { rx, task, stop })
    }

    /// Starts reading any byte source (a pty, a file, a socket) on the current runtime.
    pub fn spawn<R: AsyncRead + Unpin + Send + 'static>(
        source: R,
        capacity: usize,
        options: ReaderOptions,
    ) -> LiveStream {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(read_stream(source, tx, stop_rx, options));
        LiveStream { rx, task, stop }
    }

    /// A handle that stops the reader when `send(true)` is called on it (for a timer or a
    /// signal task).
    pub fn stopper(&self) -> watch::Sender<bool> {
        self.stop.clone()
    }

    /// Asks the reader to stop; it then sends [`LiveMessage::Ended`].
    pub fn stop(&self) {
        let _ = self.stop.send(true);
    }
}
