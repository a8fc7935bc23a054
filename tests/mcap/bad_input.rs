//! Damaged input: truncated at every cut, zero-length, random, bit-flipped. Each gives a
//! clear error or a partial read with a warning, never a panic or a hang.

use wormtouch::sources::mcap_session::{SessionCompression, read_session_bytes, write_recording};

use crate::common::rich_recording;

fn small_session(compression: SessionCompression) -> Vec<u8> {
    let mut rec = rich_recording();
    rec.groups.truncate(1);
    for s in &mut rec.groups[0].series {
        s.sweeps.truncate(2);
        for w in &mut s.sweeps {
            for t in &mut w.traces {
                t.samples.truncate(300);
            }
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("small.mcap");
    write_recording(&path, &rec, &[], compression).unwrap();
    std::fs::read(path).unwrap()
}

fn total_samples(r: &wormtouch::sources::Recording) -> usize {
    r.groups
        .iter()
        .flat_map(|g| &g.series)
        .flat_map(|s| &s.sweeps)
        .flat_map(|w| &w.traces)
        .map(|t| t.samples.len())
        .sum()
}

#[test]
fn every_truncation_is_an_error_or_a_warned_partial_read() {
    for compression in [SessionCompression::None, SessionCompression::Zstd] {
        let bytes = small_session(compression);
        let p = std::path::Path::new("cut.mcap");
        let full = total_samples(&read_session_bytes(p, &bytes).unwrap());
        let mut partial = 0;
        let mut last = 0;
        let step = (bytes.len() / 400).max(1);
        for cut in (0..bytes.len()).step_by(step) {
            match read_session_bytes(p, &bytes[..cut]) {
                Ok(rec) => {
                    assert!(
                        !rec.warnings.is_empty(),
                        "cut at {cut}: partial read without warning"
                    );
                    let n = total_samples(&rec);
                    assert!(n <= full);
                    assert!(
                        n >= last,
                        "cut at {cut}: fewer samples ({n}) than a shorter cut ({last})"
                    );
                    last = n;
                    partial += 1;
                }
                Err(e) => {
                    let msg = e.to_string();
                    assert!(msg.starts_with("cut.mcap: "), "{msg}");
                }
            }
        }
        assert!(
            partial > 10,
            "{compression:?}: only {partial} partial reads"
        );
    }
}

#[test]
fn empty_and_random_files_are_clear_errors() {
    let p = std::path::Path::new("x.mcap");
    let msg = read_session_bytes(p, b"").unwrap_err().to_string();
    assert!(msg.contains("empty file"), "{msg}");
    let mut x: u64 = 12345;
    for len in [1usize, 7, 8, 9, 64, 1000, 100_000] {
        let bytes: Vec<u8> = (0..len)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 33) as u8
            })
            .collect();
        let msg = read_session_bytes(p, &bytes).unwrap_err().to_string();
        assert!(msg.contains("not an MCAP file"), "{msg}");
        // Random bytes after a valid magic.
        let mut with_magic = mcap::MAGIC.to_vec();
        with_magic.extend_from_slice(&bytes);
        assert!(read_session_bytes(p, &with_magic).is_err());
    }
}

#[test]
fn bit_flips_never_panic_and_crc_catches_sample_damage() {
    let bytes = small_session(SessionCompression::None);
    let p = std::path::Path::new("flip.mcap");
    let original = read_session_bytes(p, &bytes).unwrap();
    let mut errors = 0;
    let mut silent_changes = 0;
    let step = (bytes.len() / 600).max(1);
    for pos in (8..bytes.len()).step_by(step) {
        for bit in [0u8, 3, 7] {
            let mut b = bytes.clone();
            b[pos] ^= 1 << bit;
            match read_session_bytes(p, &b) {
                Err(_) => errors += 1,
                Ok(rec) => {
                    if rec.warnings.is_empty() && rec.groups != original.groups {
                        silent_changes += 1;
                    }
                }
            }
        }
    }
    assert!(errors > 0);
    // Chunks carry CRCs; a flip inside sample data must never pass silently.
    assert_eq!(
        silent_changes, 0,
        "{silent_changes} bit flips changed samples without notice"
    );
}
