//! Fuzz target for the Patchmaster decoder: any bytes give a recording or an error, never a
//! panic, and a recording never holds more samples than the input has bytes (no traces that
//! claim data the file does not have).
#![no_main]

use libfuzzer_sys::fuzz_target;
use wormtouch::sources::heka::{self, HekaOptions};

fuzz_target!(|data: &[u8]| {
    // Seed inputs are real bundles; give the fuzzer a DAT2 prefix half of the time so it
    // reaches the trees instead of failing on the signature.
    let mut owned;
    let bytes = if data.first().is_some_and(|b| b & 1 == 1) {
        owned = b"DAT2".to_vec();
        owned.extend_from_slice(&data[1..]);
        &owned[..]
    } else {
        data
    };
    if let Ok(rec) = heka::read_bundle(bytes, "fuzz.dat", &HekaOptions::default()) {
        let samples: usize = rec
            .all_series()
            .flat_map(|(_, s)| s.sweeps.iter())
            .flat_map(|w| w.traces.iter())
            .map(|t| t.samples.len())
            .sum();
        assert!(samples <= bytes.len());
        for (_, s) in rec.all_series() {
            for w in &s.sweeps {
                for t in &w.traces {
                    assert!(t.samples.iter().all(|v| v.is_finite()));
                }
            }
        }
    }
    let _ = heka::stimulations(bytes, "fuzz.dat");
});
