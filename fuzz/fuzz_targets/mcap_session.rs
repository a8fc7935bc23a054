//! Fuzzes the MCAP session decoder (`read_session_bytes`): any input gives a `Recording`
//! or an error naming the file, never a panic, a hang or a huge allocation; and a
//! `Recording` it returns is well-formed (finite samples, positive intervals, every
//! warning non-empty). Seed the corpus with real sessions, e.g.
//! `mkdir -p corpus/mcap_session && cp ../recordings/demo.mcap corpus/mcap_session/`.
//!
//! The same bytes then go through the summary/index path: written to a scratch file and
//! opened with `IndexedSession` (summary, chunk index, range reads, sweep markers), which
//! must likewise give data or an error, never a panic or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wormtouch::sources::mcap_session::{IndexedSession, read_session_bytes};

fn scratch() -> std::path::PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() {
        std::path::PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    dir.join(format!("wormtouch-fuzz-{}.mcap", std::process::id()))
}

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.mcap");
    match read_session_bytes(path, data) {
        Ok(rec) => {
            for w in &rec.warnings {
                assert!(!w.is_empty());
            }
            for group in &rec.groups {
                for series in &group.series {
                    for sweep in &series.sweeps {
                        assert!(sweep.start_s.is_finite() && sweep.start_s >= 0.0);
                        for t in &sweep.traces {
                            assert!(t.sample_interval_s > 0.0 && t.sample_interval_s.is_finite());
                            assert!(t.t0_s.is_finite());
                            assert!(!t.samples.is_empty());
                            assert!(t.samples.iter().all(|v| v.is_finite()));
                        }
                    }
                }
            }
        }
        Err(e) => assert!(e.to_string().starts_with("fuzz.mcap: ")),
    }
    let file = scratch();
    if std::fs::write(&file, data).is_ok() {
        if let Ok(mut session) = IndexedSession::open(&file) {
            let range = session.time_range_ns();
            let _ = session.sweep_marks();
            let _ = session.read_range(0, u64::MAX);
            if let Some((a, b)) = range {
                let mid = a / 2 + b / 2;
                let _ = session.read_range(mid, mid.saturating_add(100_000_000));
            }
        }
    }
});
