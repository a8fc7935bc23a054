//! MCAP session tests: conformance files, round trips, damaged input, the Python reader.
//!
//! The conformance files live in `../shared/mcap_samples/` beside the repository and are
//! read in place; a missing file fails the test with the path it tried.

mod bad_input;
mod cli;
mod common;
mod conformance;
mod python;
mod round_trip;
